"""The fast engine against the reference: same numbers, by id, on every shipped scene and on
random states (hypothesis), plus its cell list and its independence from reference/."""

from __future__ import annotations

import ast
import copy
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sph
from sph.core import registry
from sph.core.protocol import RunDiverged
from sph.driver.engines import make_engine
from sph.fast.cells import cell_coords, cell_of, counting_sort, make_grid, n_pieces, neighbour_range
from sph.fast.correction import GRADIENT, VOLUME
from sph.verification.cases.crosscheck import QUICK, REMEDY_FACTORS, remedy_allowed, remedy_name, remedy_rows, remedy_scene
from sph.verification.covering import covered, pairwise
from sph.verification.crosscheck import RTOL_EVALUATION, RTOL_POSITIONS, crosscheck

ROOT = Path(__file__).resolve().parent.parent
SCENES = sorted((ROOT / "scenes").glob("*.toml"))


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_crosscheck_on_every_shipped_scene(path):
    """One evaluation to rtol 1e-10 and 50 steps to 1e-8 in positions (the issue's bounds); the largest
    scenes at the quick profile's coarser dx (verification/cases/crosscheck.py: QUICK)."""
    result = crosscheck(sph.load_scene(path, QUICK.get(path.stem)))
    assert result.evaluation <= RTOL_EVALUATION, result.as_dict()
    assert result.positions <= RTOL_POSITIONS, result.as_dict()


@pytest.mark.parametrize("row", remedy_rows(), ids=remedy_name)
def test_crosscheck_of_the_remedies_pairwise(row):
    """The remedy flags, swept pairwise with the wall model and the integrator on the dam break (the
    quick profile's a/dx = 8): one evaluation with d rho/dt to rtol 1e-10, 50 steps to 1e-8 in positions
    and in the evolved density (of rho0)."""
    result = crosscheck(remedy_scene(row, quick=True))
    assert result.passed, result.as_dict()


@given(levels=st.lists(st.integers(1, 4), min_size=2, max_size=5))
@settings(max_examples=30, deadline=None)
def test_covering_design_meets_every_pair(levels):
    """Every two factors meet in every allowed combination, with a constraint refusing some rows, and
    the design is much smaller than the product when there are many factors."""
    factors = {f"f{k}": tuple(range(n)) for k, n in enumerate(levels)}
    allowed = lambda row: not (row["f0"] == 1 and row["f1"] == 1)  # noqa: E731  (like diffusion without continuity)
    rows = pairwise(factors, allowed)
    assert covered(rows, factors, allowed)
    assert all(allowed(row) for row in rows)
    assert len(rows) <= math.prod(levels)


def test_remedy_sweep_covers_its_factors():
    rows = remedy_rows()
    assert covered(rows, REMEDY_FACTORS, remedy_allowed)
    assert len(rows) < math.prod(len(v) for v in REMEDY_FACTORS.values()) / 5


def _table(dim: int, kernel: str, formulation: str, periodic: bool, viscosity: str | None,
           walls: str | None, gravity: bool, diffusion: str | None = None, shifting: bool = False) -> dict:
    """A small box of fluid (about 150-400 particles) with the named choices."""
    dx = {1: 0.05, 2: 0.1, 3: 0.2}[dim]
    n_side = {1: 20, 2: 12, 3: 6}[dim]
    if periodic:  # a periodic box must hold two kernel supports (the Gaussian's is 3 h, not 2 h)
        n_side = max(n_side, math.ceil(2 * registry.support(kernel, 1.3 * dx, 3.0) / dx))
    size = n_side * dx
    table = {
        "scene": {"name": "prop", "dimension": dim, "t_end": 1.0},
        "discretisation": {"dx": dx, "kernel": kernel, "formulation": formulation, "h_over_dx": 1.3},
        "domain": {"lower": [-1.0] * dim, "upper": [size + 1.0] * dim},
        "fluid": {"rho0": 1000.0, "block": [{"lower": [0.0] * dim, "upper": [size] * dim}]},
        "effects": {"pressure": {"c0": 20.0}},
        "time": {"integrator": "leapfrog"},
    }
    if periodic:
        table["domain"] = {"lower": [0.0] * dim, "upper": [size] * dim, "periodic": [True] * dim}
    if walls and not periodic:
        table["walls"] = {"model": walls, "container": {"lower": [0.0] * dim, "upper": [size] * dim}}
    if gravity:
        table["effects"]["gravity"] = {"g": [0.0] * (dim - 1) + [-9.81]}
    if viscosity == "artificial":
        table["effects"]["viscosity"] = {"model": "artificial", "alpha": 0.1}
    elif viscosity:
        table["effects"]["viscosity"] = {"model": viscosity, "mu": 1.0}
    if diffusion is not None:  # continuity density, with diffusion unless "none"
        table["discretisation"]["density"] = "continuity"
        if diffusion != "none":
            table["effects"]["density_diffusion"] = {"model": diffusion, "delta": 0.1}
    if shifting:
        table["effects"]["particle_shifting"] = {"model": "sun2017"}
    return table


# The configurations the default suite compiles: the shipped scenes' variants compile anyway;
# these few more cover every kernel, dimension, formulation, viscosity model and wall model once.
# The full combinatorial sweep is test_crosscheck_sweep (-m slow).
CONFIGS = [
    dict(dim=2, kernel="wendland_c2", formulation="monaghan", periodic=True, viscosity="morris", walls=None, gravity=False),
    dict(dim=2, kernel="gaussian", formulation="lecture", periodic=True, viscosity="laplacian", walls=None, gravity=False),
    dict(dim=1, kernel="cubic_spline", formulation="lecture", periodic=True, viscosity=None, walls=None, gravity=False),
    dict(dim=3, kernel="wendland_c4", formulation="monaghan", periodic=True, viscosity="artificial", walls=None, gravity=False),
    dict(dim=2, kernel="wendland_c2", formulation="lecture", periodic=False, viscosity="artificial", walls="dummy", gravity=True),
    dict(dim=2, kernel="wendland_c4", formulation="monaghan", periodic=False, viscosity="laplacian", walls="adami", gravity=True),
    dict(dim=2, kernel="wendland_c2", formulation="monaghan", periodic=False, viscosity="artificial", walls="dummy",
         gravity=True, diffusion="fourtakas"),
    dict(dim=3, kernel="cubic_spline", formulation="lecture", periodic=True, viscosity=None, walls=None, gravity=False,
         diffusion="molteni"),
    # particle shifting in 1-D and 3-D (the remedy sweep and the vortex variant are 2-D), one with walls
    dict(dim=3, kernel="wendland_c2", formulation="monaghan", periodic=True, viscosity="morris", walls=None,
         gravity=False, shifting=True),
    dict(dim=1, kernel="wendland_c4", formulation="monaghan", periodic=False, viscosity="artificial", walls="adami",
         gravity=True, diffusion="none", shifting=True),
]


def _random_state(scene, jitter: float, mass_spread: float, speed: float, seed: int):
    """The scene's lattice with jitter (fraction of dx), masses +-spread, random velocities."""
    rng = np.random.default_rng(seed)
    state = sph.make_state(scene)
    fluid = state.fluid
    dx = scene.discretisation.dx
    state.x[fluid] += rng.uniform(-jitter, jitter, size=state.x[fluid].shape) * dx
    lo, hi = np.array(scene.domain.lower), np.array(scene.domain.upper)
    periodic = np.array(scene.periodic)
    state.x[:, periodic] = lo[periodic] + np.mod(state.x[:, periodic] - lo[periodic], (hi - lo)[periodic])
    state.m[fluid] *= rng.uniform(1 - mass_spread, 1 + mass_spread, size=int(fluid.sum()))
    state.v[fluid] = rng.normal(scale=speed, size=state.v[fluid].shape)
    if state.rho is not None:  # a disturbed evolved density
        state.rho *= rng.uniform(0.99, 1.01, size=state.n)
    return state


@settings(max_examples=24, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(config=st.sampled_from(CONFIGS), jitter=st.floats(0.0, 0.4), mass_spread=st.floats(0.0, 0.2),
       speed=st.floats(0.0, 1.0), seed=st.integers(0, 2**16))
def test_crosscheck_property(config, jitter, mass_spread, speed, seed):
    scene = sph.parse_scene(_table(**config))
    state = _random_state(scene, jitter, mass_spread, speed, seed)
    result = crosscheck(scene, state, steps=50)
    assert result.evaluation <= RTOL_EVALUATION, result.as_dict()
    assert result.positions <= RTOL_POSITIONS, result.as_dict()


@pytest.mark.parametrize("config", [c for c in CONFIGS if c.get("shifting")], ids=["3d_periodic", "1d_walls"])
def test_the_shift_agrees_on_disordered_particles(config):
    """Every drawn shifting configuration, always: a jittered state moves every particle by a shift."""
    scene = sph.parse_scene(_table(**config))
    result = crosscheck(scene, _random_state(scene, 0.3, 0.2, 0.5, seed=7), steps=20)
    assert result.passed and result.shift <= RTOL_EVALUATION, result.as_dict()


@pytest.mark.parametrize("config", [c for c in CONFIGS if c.get("shifting")], ids=["3d_periodic", "1d_walls"])
def test_the_forces_pass_takes_the_same_shift_sums_as_their_own_pass(config):
    """The shift's sums come from the forces pass (at the step's last force evaluation); they are the
    sums the shift's own pass takes at the same positions, to round-off."""
    scene = sph.parse_scene(_table(**config))
    engine = make_engine("fast", scene)
    state = _random_state(scene, 0.3, 0.2, 0.5, seed=11)
    engine.acceleration(state)  # sorts the state into cell order, takes the sums
    fused = engine._fused.shift_sums
    alone = engine._sums(state, engine._neighbours(state))
    assert np.any(fused[:, :scene.dim] != 0.0) and np.all(fused[~state.is_wall, 3] > 0.0)
    np.testing.assert_allclose(fused, alone, rtol=1e-12, atol=1e-12 * np.abs(alone).max())


@pytest.mark.parametrize("integrator", ["symplectic_euler", "explicit_euler", "leapfrog"])
def test_a_step_shifts_by_the_sums_of_its_last_force_evaluation(integrator):
    """A step's shift is taken at the positions of its last force evaluation: x^n for the Euler schemes,
    x^(n+1) for leapfrog's a^(n+1) (the reference engine, against its shift of given pairs); the fast
    engine's step lands the particles at the same places."""
    config = next(c for c in CONFIGS if c.get("shifting") and not c["periodic"])
    table = _table(**config)
    table["time"]["integrator"] = integrator
    scene = sph.parse_scene(table)
    start = _random_state(scene, 0.3, 0.2, 0.5, seed=17)
    dt = 0.5 * scene.discretisation.h / scene.c0
    ref = make_engine("reference", scene)
    start.a = ref.acceleration(start)  # leapfrog's a^n, from the step before
    unshifted, stepped = start.copy(), start.copy()
    ref.integrator(unshifted, dt, ref.acceleration, ref.density_rate if ref.continuity else None, ref.wrap, ref.book)
    ref.step(stepped, dt)
    dr = stepped.x - unshifted.x
    at = unshifted if integrator == "leapfrog" else start
    expected = ref.shift(unshifted, dt, ref.find_pairs(at))
    assert np.abs(dr).max() > 1e-4 * scene.discretisation.dx  # the shift moved the particles
    np.testing.assert_allclose(dr, expected, rtol=1e-12, atol=1e-15)
    if integrator != "leapfrog":  # not the shift of the end positions: that differs by far more than round-off
        assert np.abs(ref.shift(unshifted, dt) - expected).max() > 1e-6 * np.abs(expected).max()
    fast, moved = make_engine("fast", scene), start.copy()
    fast.step(moved, dt)
    np.testing.assert_allclose(moved.x[np.argsort(moved.id)], stepped.x[np.argsort(stepped.id)], rtol=1e-12,
                               atol=1e-12 * scene.discretisation.dx)


ANTUONO_EULER = [dict(dim=2, kernel="wendland_c2", formulation="monaghan", periodic=False, viscosity="artificial",
                      walls="adami", gravity=True, diffusion="antuono"),
                 dict(dim=3, kernel="wendland_c2", formulation="monaghan", periodic=True, viscosity="morris", walls=None,
                      gravity=False, diffusion="antuono")]


@pytest.mark.parametrize("integrator", ["symplectic_euler", "explicit_euler"])
@pytest.mark.parametrize("config", ANTUONO_EULER, ids=["2d_adami", "3d_periodic"])
def test_the_forces_pass_takes_antuonos_gradients_for_the_euler_schemes(config, integrator):
    """With the Euler schemes the density rate is taken at the forces' positions and densities, so
    Antuono's renormalised gradients come from the forces pass (Flags.diffusion_at_forces): the gradients of
    their own pass to round-off, and the engines still agree over 20 steps (leapfrog keeps the pass)."""
    table = _table(**config)
    table["time"]["integrator"] = integrator
    scene = sph.parse_scene(table)
    engine = make_engine("fast", scene)
    assert engine.flags.diffusion_at_forces
    state = _random_state(scene, 0.3, 0.2, 0.5, seed=13)
    state.rho = state.m / (scene.discretisation.dx ** scene.dim) * (1 + 0.01 * np.sin(7 * state.x[:, -1]))
    engine.acceleration(state)  # sorts the state into cell order, takes the gradients
    fused = engine._fused.rows  # Antuono's rows: rho, V (0 for walls), G
    lst = engine._neighbours(state)
    offsets, neighbours = lst.offsets, lst.neighbours
    alone = np.empty_like(fused)
    rates = engine._rates(state, lst)  # the densities and volumes the forces pass saw
    V = state.m / rates[0]
    engine.passes.density_gradient(state.x, V, rates[0], state.is_wall, offsets, neighbours, engine.box,
                                   engine.params, alone)
    G_fused, G_alone = fused[:, GRADIENT:], alone[:, GRADIENT:]
    assert np.any(G_alone[~state.is_wall] != 0.0)
    np.testing.assert_allclose(G_fused, G_alone, rtol=1e-12, atol=1e-12 * np.abs(G_alone).max())
    np.testing.assert_array_equal(fused[:, :GRADIENT], alone[:, :GRADIENT])  # rho and the fluid volumes
    assert np.all(fused[state.is_wall, VOLUME] == 0.0)
    leapfrog = {**table, "time": {**table["time"], "integrator": "leapfrog"}}
    assert not make_engine("fast", sph.parse_scene(leapfrog)).flags.diffusion_at_forces
    result = crosscheck(scene, _random_state(scene, 0.3, 0.2, 0.5, seed=7), steps=20)
    assert result.passed, result.as_dict()


@pytest.mark.parametrize("model", ["molteni", "fourtakas"])
@pytest.mark.parametrize("config", ANTUONO_EULER, ids=["2d_adami", "3d_periodic"])
def test_the_forces_pass_takes_the_diffusion_term_for_the_euler_schemes(config, model):
    """Molteni's and Fourtakas's diffusion terms do not depend on the velocities, so with the Euler
    schemes the forces pass takes D_i (Flags.diffusion_at_forces) and the continuity pass only the
    velocity's rate: d rho/dt equals the one of leapfrog's engine, which takes D in the continuity pass,
    to round-off, and the engines still agree over 20 steps."""
    table = _table(**{**config, "diffusion": model, "gravity": True})  # Fourtakas's needs gravity
    table["time"]["integrator"] = "symplectic_euler"
    scene = sph.parse_scene(table)
    engine = make_engine("fast", scene)
    assert engine.flags.diffusion_at_forces
    leapfrog = make_engine("fast", sph.parse_scene({**table, "time": {**table["time"], "integrator": "leapfrog"}}))
    assert not leapfrog.flags.diffusion_at_forces
    state = _random_state(scene, 0.3, 0.2, 0.5, seed=13)
    state.rho = state.m / (scene.discretisation.dx ** scene.dim) * (1 + 0.01 * np.sin(7 * state.x[:, -1]))
    fused, alone = engine.evaluate(state).drho, leapfrog.evaluate(state).drho
    at_rest = state.copy()
    at_rest.v[:] = 0.0
    at_rest = engine.evaluate(at_rest).drho  # D alone
    assert np.abs(at_rest[~state.is_wall]).max() > 1e-3 * np.abs(alone).max()  # the diffusion is there
    np.testing.assert_allclose(fused, alone, rtol=1e-12, atol=1e-12 * np.abs(alone).max())
    result = crosscheck(scene, _random_state(scene, 0.3, 0.2, 0.5, seed=7), steps=20)
    assert result.passed, result.as_dict()


@pytest.mark.parametrize("u_max,terms", [(5e-5, 4), (1e-3, 6), (5e-3, 8), (4e-2, 0)])
@pytest.mark.parametrize("integrator", ["leapfrog", "symplectic_euler"])
def test_fourtakas_at_every_series_length_agrees_with_the_reference(u_max, terms, integrator):
    """Fourtakas's hydrostatic step at each length the scene can compile (fast/flags.py: hydrostatic_terms,
    here chosen through c0, u_max = gamma |g| support / c0^2), in the continuity pass (leapfrog) and in the
    forces pass (the Euler schemes): the engines agree as for every configuration."""
    from sph.fast.flags import hydrostatic_reach
    table = _table(**next(c for c in CONFIGS if c.get("diffusion") == "fourtakas"))
    table["time"]["integrator"] = integrator
    support = sph.parse_scene(table).discretisation.support
    table["effects"]["pressure"]["c0"] = math.sqrt(7.0 * 9.81 * support / u_max)
    scene = sph.parse_scene(table)
    engine = make_engine("fast", scene)
    assert hydrostatic_reach(scene) == pytest.approx(u_max) and engine.flags.hydrostatic_terms == terms
    assert engine.flags.diffusion_at_forces == (integrator != "leapfrog")
    result = crosscheck(scene, _random_state(scene, 0.3, 0.2, 0.5, seed=5), steps=20)
    assert result.passed, result.as_dict()


@pytest.mark.slow
@pytest.mark.parametrize("dim,kernel,formulation,periodic,viscosity,walls", [
    case for case in itertools.product((1, 2, 3), tuple(registry.KERNELS), tuple(registry.FORMULATIONS),
                                       (True, False), (None,) + tuple(registry.VISCOSITY_MODELS),
                                       (None,) + tuple(registry.WALL_MODELS))
    if not (case[3] and case[5])])  # walls are laid on non-periodic faces only: no such case is drawn
def test_crosscheck_sweep(dim, kernel, formulation, periodic, viscosity, walls):
    scene = sph.parse_scene(_table(dim, kernel, formulation, periodic, viscosity, walls, gravity=not periodic))
    result = crosscheck(scene, _random_state(scene, 0.3, 0.2, 0.5, seed=dim), steps=20)
    assert result.passed, result.as_dict()


def test_no_viscosity_equals_reference_without_it_and_mu_zero():
    """Without [effects.viscosity] the fast engine gives what the reference gives without it, and
    what it gives itself with the effect present and mu = 0 (to round-off)."""
    base = _table(**CONFIGS[0])
    without = copy.deepcopy(base)
    del without["effects"]["viscosity"]
    zero = copy.deepcopy(base)
    zero["effects"]["viscosity"]["mu"] = 0.0
    s_without, s_zero = sph.parse_scene(without), sph.parse_scene(zero)
    state = _random_state(s_without, 0.3, 0.2, 0.5, seed=3)
    fast_without = make_engine("fast", s_without).evaluate(state)
    ref_without = make_engine("reference", s_without).evaluate(state)
    fast_zero = make_engine("fast", s_zero).evaluate(state)
    scale = np.abs(ref_without.a).max()
    assert np.abs(fast_without.a - ref_without.a).max() <= 1e-10 * scale
    assert np.abs(fast_without.a - fast_zero.a).max() <= 1e-12 * scale


@given(seed=st.integers(0, 2**16), n=st.integers(1, 300), dim=st.integers(1, 3),
       periodic=st.lists(st.booleans(), min_size=3, max_size=3))
@settings(max_examples=40, deadline=None)
def test_cell_list_finds_exactly_the_brute_force_pairs(seed, n, dim, periodic):
    """Every pair closer than the support, periodic images included, and no pair twice."""
    rng = np.random.default_rng(seed)
    periodic = tuple(periodic[:dim])
    lower, upper = np.zeros(dim), np.full(dim, 1.0)
    x = rng.uniform(0, 1, size=(n, dim))
    support = rng.uniform(0.05, 0.3)
    grid = make_grid(x, support, periodic, lower, upper)
    cells = np.empty(n, dtype=np.int64)
    cell_of(x, grid.lower, grid.edge, grid.count, cells)
    order, start = counting_sort(cells, grid.cells)
    assert np.all(np.diff(cells[order]) >= 0)  # sorted by cell
    xs, cs = x[order], cells[order]
    found = set()
    for i in range(n):
        for k in range(n_pieces(dim)):
            lo, hi = neighbour_range(*cell_coords(cs[i], grid.count), k, start, grid.count, grid.periodic, dim)
            for j in range(lo, hi):
                d = xs[i] - xs[j]
                d = np.where(periodic, d - np.round(d), d)
                if j != i and d @ d < support**2:
                    assert (i, j) not in found, "a pair was visited twice"
                    found.add((i, j))
    d = xs[:, None, :] - xs[None, :, :]
    d = np.where(np.array(periodic), d - np.round(d), d)
    r2 = np.einsum("ijk,ijk->ij", d, d)
    np.fill_diagonal(r2, np.inf)
    brute = set(zip(*np.nonzero(r2 < support**2)))
    assert found == {(int(i), int(j)) for i, j in brute}


def _listed_points(seed: int, n: int, dim: int, periodic: tuple[bool, ...], reach: float):
    """n random points in the unit box, sorted into cell order, and their neighbour list."""
    from sph.fast.neighbours import build_list
    x = np.random.default_rng(seed).uniform(0, 1, size=(n, dim))
    grid = make_grid(x, reach, periodic, np.zeros(dim), np.ones(dim))
    cells = np.empty(n, dtype=np.int64)
    cell_of(x, grid.lower, grid.edge, grid.count, cells)
    order, start = counting_sort(cells, grid.cells)
    x = np.ascontiguousarray(x[order])
    return x, grid, build_list(x, cells[order], start, grid, reach, dim, periodic + (False,) * (3 - dim))


@given(seed=st.integers(0, 2**16), n=st.integers(1, 1500), dim=st.integers(1, 3),
       periodic=st.lists(st.booleans(), min_size=3, max_size=3), reach=st.floats(0.02, 0.3))
@settings(max_examples=40, deadline=None)
def test_the_list_holds_each_particles_lower_then_upper_neighbours_and_colourable_chunks(seed, n, dim, periodic,
                                                                                         reach):
    """fast/neighbours.py: i's candidates below i come first (up to upper[i]), then those above; the
    pairs are the brute-force ones; without a periodic axis every chunk's upper neighbours lie in it or
    the next chunk (so chunks of one parity never add to the same density), chunks of >= CHUNK particles."""
    from sph.fast.neighbours import CHUNK, pair_symmetric
    periodic = tuple(periodic[:dim])
    x, grid, lst = _listed_points(seed, n, dim, periodic, reach)
    offsets, upper, neighbours, chunks = lst.offsets, lst.upper, lst.neighbours, lst.chunks
    found = set()
    for i in range(n):
        below, above = neighbours[offsets[i]:upper[i]], neighbours[upper[i]:offsets[i + 1]]
        assert np.all(below < i) and np.all(above > i)
        found.update((i, int(j)) for j in neighbours[offsets[i]:offsets[i + 1]])
    assert len(found) == len(neighbours)  # no pair twice
    d = x[:, None, :] - x[None, :, :]
    d = np.where(np.array(periodic), d - np.round(d), d)
    r2 = np.einsum("ijk,ijk->ij", d, d)
    np.fill_diagonal(r2, np.inf)
    assert found == {(int(i), int(j)) for i, j in zip(*np.nonzero(r2 < reach**2))}
    assert chunks[0] == 0 and chunks[-1] == n and np.all(np.diff(chunks) > 0)
    assert np.all(np.diff(chunks)[:-1] >= CHUNK)
    if pair_symmetric(periodic + (False,) * (3 - dim)):
        for k in range(len(chunks) - 1):
            ends = [neighbours[upper[i]:offsets[i + 1]].max() for i in range(chunks[k], chunks[k + 1])
                    if offsets[i + 1] > upper[i]]
            assert not ends or max(ends) < chunks[min(k + 2, len(chunks) - 1)]


def _pair_pass_setup(n: int = 5000, h: float = 0.012, seed: int = 3):
    """A dense random 2-D state for one pair pass at N = 5000 (its parallel build), its list, a scene's
    flags and params with this h, and 20 % of the particles walls."""
    from sph.fast.flags import flags_for, params_for
    table = _table(2, "wendland_c2", "monaghan", False, None, None, True, diffusion="molteni")
    scene = sph.parse_scene(table)
    norm = params_for(scene).norm * (scene.discretisation.h / h) ** 2  # C_2 / h^2
    params = params_for(scene)._replace(h=h, support2=(2 * h) ** 2, norm=norm)
    x, grid, lst = _listed_points(seed, n, 2, (False, False), 2 * h * 1.15)
    rng = np.random.default_rng(seed + 1)
    fields = {"m": rng.uniform(0.5, 1.5, n), "v": rng.normal(size=(n, 2)), "rho": rng.uniform(900, 1100, n),
              "is_wall": rng.random(n) < 0.2}
    return flags_for(scene), params, x, grid, lst, fields


@pytest.mark.parametrize("periodic", [(False, False), (True, True)], ids=["pair-symmetric", "gathered"])
def test_the_density_pass_is_the_brute_force_sum_in_both_builds(periodic):
    """fast/density.py at N = 5000 (the parallel build) and in its serial build: the same bits (the
    chunks fix the sums' order, whatever the threads), and sum_j m_j W_ij over all pairs to round-off.
    The gathering build (periodic flags) runs over the same non-periodic list (box 0: no image)."""
    from sph.fast.density import compile_density
    from sph.fast.kernels import shape
    flags, params, x, grid, lst, fields = _pair_pass_setup()
    m, n, h = fields["m"], len(x), params.h
    density = compile_density(flags._replace(periodic=periodic + (False,)))
    args = (x, m, lst.offsets, lst.upper, lst.neighbours, lst.chunks, grid.box, params)
    rho_parallel, rho_serial = np.empty(n), np.empty(n)
    density.parallel(*args, rho_parallel)
    density.serial(*args, rho_serial)
    np.testing.assert_array_equal(rho_parallel, rho_serial)
    d = x[:, None, :] - x[None, :, :]
    q = np.sqrt(np.einsum("ijk,ijk->ij", d, d)) / h
    w = np.where(q < 2, np.vectorize(lambda q: shape(q, flags.kernel, 2)[0])(np.minimum(q, 2)), 0.0) * params.norm
    np.testing.assert_allclose(rho_parallel, w @ m, rtol=1e-13)


@pytest.mark.parametrize("diffusion", [None, "molteni", "fourtakas", "antuono", "given"])
@pytest.mark.parametrize("adami", [False, True])
def test_the_pair_symmetric_continuity_pass_is_the_gathered_one(diffusion, adami):
    """fast/continuity.py: each pair taken once (no periodic axis) gives the rate and the diffusion term
    that each particle's own sum gives (the periodic build, over the same list), to round-off; the
    parallel and serial builds agree to the bit. Walls mixed in, with and without Adami's model;
    "given": Molteni's D_i taken by the forces pass (the Euler schemes), added to the rate. The
    returned power is sum_i m_i (p_i / rho_i^2) D_i over the fluid, p_i clamped at 0."""
    from sph.fast.continuity import compile_continuity
    from sph.fast.correction import RHO, row_width
    from sph.fast.flags import DIFFUSION_CODES
    from sph.fast.eos import tait_pressure
    from sph.fast.flags import hydrostatic_terms
    flags, params, x, grid, lst, f = _pair_pass_setup()
    given = diffusion == "given"
    flags = flags._replace(diffusion=DIFFUSION_CODES["molteni" if given else diffusion], diffusion_at_forces=given,
                           adami=adami, clamp=True)
    if diffusion == "fourtakas":  # the series its scene would compile (fast/flags.py: hydrostatic_reach)
        flags = flags._replace(hydrostatic_terms=hydrostatic_terms(params.rho0 * 9.81 * 2 * params.h / params.k))
        assert flags.hydrostatic_terms > 0
    assert flags.term_at_forces == given
    n, rng = len(x), np.random.default_rng(9)
    D_given = np.where(f["is_wall"], 0.0, rng.normal(size=n))  # the forces pass's D_i: 0 for walls
    V = f["m"] / f["rho"]
    rows = np.zeros((n, row_width(2)))  # Antuono's rows: rho, V over the fluid, G
    rows[:, RHO], rows[:, VOLUME] = f["rho"], np.where(f["is_wall"], 0.0, V)
    rows[~f["is_wall"], GRADIENT:] = rng.normal(scale=1e3, size=(int((~f["is_wall"]).sum()), 2))
    g = np.array([0.0, -9.81, 0.0])
    out = {}
    for name, periodic, build in [("pair", (False, False, False), "parallel"), ("pair serial", (False,) * 3, "serial"),
                                  ("gathered", (True, True, False), "parallel")]:
        drho, D = np.empty(n), D_given.copy()
        continuity = getattr(compile_continuity(flags._replace(periodic=periodic)), build)
        power = continuity(x, f["v"], f["m"], f["rho"], V, f["is_wall"], lst.offsets, lst.upper, lst.neighbours,
                           lst.chunks, grid.box, g, params, rows, drho, D)
        out[name] = (drho, D if diffusion else np.zeros(n), power)
    for k in range(2):  # the power is a reduction over particles: its last bits follow the threads (fast/jit.py)
        np.testing.assert_array_equal(out["pair"][k], out["pair serial"][k])
        scale = np.abs(out["gathered"][k]).max()
        np.testing.assert_allclose(out["pair"][k], out["gathered"][k], rtol=0, atol=1e-12 * max(scale, 1e-300))
    assert out["pair"][2] == pytest.approx(out["pair serial"][2], rel=1e-13)
    drho, D, power = out["pair"]
    assert np.any(drho != 0.0) and (diffusion is None or np.any(D[~f["is_wall"]] != 0.0))
    assert np.all(D[f["is_wall"]] == 0.0)
    if given:
        np.testing.assert_array_equal(D, D_given)
    if adami:
        assert np.all(drho[f["is_wall"]] == 0.0)
    p = np.maximum([tait_pressure(r, params.rho0, params.k, params.gamma, params.background) for r in f["rho"]], 0.0)
    expected = np.sum(np.where(f["is_wall"], 0.0, f["m"] * p / f["rho"] ** 2 * D)) if diffusion else 0.0
    assert power == pytest.approx(expected, rel=1e-12, abs=1e-12 * np.sum(np.abs(f["m"] * p / f["rho"] ** 2 * D)))
    assert diffusion is None or np.any(p[~f["is_wall"]] == 0.0) and np.any(p > 0.0)  # the clamp was met


def test_fast_imports_no_physics_from_reference():
    """docs/architecture.md, the two engines: the engines share only the scene, the state and the constants."""
    for path in (ROOT / "fast").glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            assert not any(n == "reference" or n.startswith("reference.") for n in names), path


def test_fast_engine_runs_through_the_driver(tmp_path):
    """sph.simulate with engine="fast" writes the same kind of run folder as the reference."""
    scene = sph.parse_scene(_table(**CONFIGS[0]), {"scene.t_end": "0.01"})
    result = sph.simulate(scene, engine="fast", out=tmp_path)
    assert (result.folder / "report.md").read_text().count("engine: **fast**") == 1
    ref = sph.simulate(scene, engine="reference")
    assert np.allclose(result.snapshots[-1].x, ref.snapshots[-1].x, rtol=0, atol=1e-8)
    assert np.array_equal(result.snapshots[-1].id, ref.snapshots[-1].id)


@pytest.mark.parametrize("shepard", [True, False])
@pytest.mark.parametrize("config", [0, 4], ids=["periodic", "walls"])
def test_step6_interpolation_matches_the_reference(shepard, config):
    """Lecture step 6 on a grid: both engines give the same velocity, density, pressure and
    kernel sum at every point, periodic seam and free surface included (rtol 1e-10 of the scale)."""
    scene = sph.parse_scene(_table(**CONFIGS[config]))
    state = _random_state(scene, 0.3, 0.2, 0.5, seed=5)
    lo, hi = np.array(scene.domain.lower), np.array(scene.domain.upper)
    axes = [np.linspace(lo[a], hi[a], 17) for a in range(scene.dim)]
    points = np.stack([c.ravel() for c in np.meshgrid(*axes, indexing="ij")], axis=1)
    ref = make_engine("reference", scene).interpolate(state, points, shepard)
    fast = make_engine("fast", scene).interpolate(state, points, shepard)
    for name in ("velocity", "density", "pressure", "shepard"):
        scale = max(np.abs(ref[name]).max(), 1e-300)
        assert np.abs(ref[name] - fast[name]).max() <= 1e-10 * scale, name


def test_particles_flung_apart_keep_the_cell_grid_small():
    """A blown-up state (two particles 1e9 m apart) must not allocate a cell per support length;
    the grid is capped at 4 N cells, and the pair search stays exact."""
    x = np.array([[0.0, 0.0], [1e9, 0.0], [1e9 + 0.01, 0.0]])
    grid = make_grid(x, 0.1, (False, False), np.zeros(2), np.ones(2))
    assert grid.cells <= 64 and np.all(grid.edge[:2] >= 0.1)
    with pytest.raises(RunDiverged):
        make_grid(np.array([[0.0, np.nan]]), 0.1, (False, False), np.zeros(2), np.ones(2))


@pytest.mark.parametrize("n", [10, 5000], ids=["serial", "parallel"])  # either side of fast/jit.py: PARALLEL_FROM
def test_a_nan_position_makes_the_neighbour_list_stale(n):
    """Numba's max drops a NaN; the list check must not, or a diverged state would step on over the old
    list instead of meeting the rebuild, whose grid names it (RunDiverged)."""
    from sph.fast.neighbours import max_displacement2
    x = np.random.default_rng(0).random((n, 2))
    built = x.copy()
    assert max_displacement2(x, built, np.zeros(3)) == 0.0
    x[n // 2, 1] = np.nan
    assert not max_displacement2(x, built, np.zeros(3)) < 1e300


def test_a_nan_position_stops_the_fast_engine_at_its_next_step():
    scene = sph.load_scene(ROOT / "scenes" / "lecture_2d.toml")
    state = sph.make_state(scene)
    engine = make_engine("fast", scene)
    engine.step(state, 1e-4)
    state.x[np.flatnonzero(state.fluid)[0], 0] = np.nan
    with pytest.raises(RunDiverged, match="non-finite particle positions"):
        engine.step(state, 1e-4)


@pytest.mark.parametrize("n", [10, 5000], ids=["serial", "parallel"])
def test_the_shifts_velocity_scale_is_the_states_max_fluid_speed(n):
    """fast/shifting.py: max_fluid_speed is State.max_fluid_speed compiled: the same value, walls left
    out, 0 without fluid, NaN when a fluid velocity is NaN (not the largest finite speed)."""
    from sph.core.state import max_norm
    from sph.fast.shifting import max_fluid_speed
    rng = np.random.default_rng(1)
    for dim in (2, 3):
        v = rng.normal(size=(n, dim))
        walls = rng.random(n) < 0.3
        assert max_fluid_speed(v, walls) == max_norm(v, ~walls)
        v[np.flatnonzero(walls)[0]] = np.nan  # a wall's velocity is not the fluid's
        assert max_fluid_speed(v, walls) == max_norm(v, ~walls)
        assert max_fluid_speed(v, np.ones(n, dtype=bool)) == 0.0
        v[np.flatnonzero(~walls)[-1], 0] = np.nan
        assert math.isnan(max_fluid_speed(v, walls)) and math.isnan(max_norm(v, ~walls))
    assert max_fluid_speed(np.zeros((0, 2)), np.zeros(0, dtype=bool)) == 0.0


@given(u=st.floats(-0.05, 0.05).filter(lambda u: u == 0 or abs(u) > 1e-12),
       gamma=st.sampled_from([1.0, 3.0, 7.0, 10.0]))
@settings(max_examples=300, deadline=None)
def test_hydrostatic_density_step_is_exact_to_round_off(u: float, gamma: float) -> None:
    """rho^H = rho0 ((1 + u)^(1/gamma) - 1), u = rho0 z / k, by every series whose reach holds |u| (the one
    hydrostatic_terms picks among them) and by the closed form, against 60 digits (enough for u down
    to 1e-12: 1 + u keeps 48 of them)."""
    from decimal import Decimal, localcontext

    from sph.fast.eos import hydrostatic_coefficients, hydrostatic_density_step
    from sph.fast.flags import SERIES_REACH, hydrostatic_terms
    rho0, k = 1000.0, 2.24e6
    z = u * k / rho0
    with localcontext() as ctx:
        ctx.prec = 60
        step = ((1 + Decimal(rho0) * Decimal(z) / Decimal(k)).ln() / Decimal(gamma)).exp() - 1
        exact = float(Decimal(rho0) * step)
    c = hydrostatic_coefficients(rho0, k, 1.0 / gamma)
    series = [terms for terms, reach in SERIES_REACH.items() if abs(u) < reach]
    assert hydrostatic_terms(abs(u)) == (min(series) if series else 0)
    for terms in series + [0]:
        got = hydrostatic_density_step(z, c, terms, rho0, k, 1.0 / gamma)
        assert abs(got - exact) <= 2e-15 * abs(exact) + 1e-300, terms


@pytest.mark.parametrize("engine", ["fast", "reference"])
@pytest.mark.parametrize("density", ["summation", "continuity"])
def test_densities_are_evaluates_fields_without_the_forces(engine: str, density: str) -> None:
    """An output's diagnostics take rho, p and fill from ``densities``, which runs evaluate's passes
    but not its forces pass: the same numbers to the last bit, over the run's own list and over a
    new one, Adami walls and gravity included; the state is left as it was."""
    from sph.driver.run import time_step

    table = _table(2, "wendland_c2", "monaghan", False, "artificial", "adami", True)
    table["discretisation"]["density"] = density
    scene = sph.parse_scene(table)
    state = _random_state(scene, 0.2, 0.1, 0.3, seed=5)
    eng = make_engine(engine, scene)
    for _ in range(3):
        eng.step(state, time_step(scene, state))
    before = state.copy()
    for evaluator in (eng, make_engine(engine, scene)):  # the run's own list, then a new one
        ev = evaluator.evaluate(state)
        rho, p, fill = evaluator.densities(state)
        np.testing.assert_array_equal(rho, ev.rho)
        np.testing.assert_array_equal(p, ev.p)
        np.testing.assert_array_equal(fill, ev.fill)
    assert np.any(p[state.is_wall] != 0.0) and np.any(fill < 0.9)  # the walls' model and a surface are in it
    assert all(np.array_equal(a, b) for a, b in zip(state.arrays().values(), before.arrays().values()))


@pytest.mark.parametrize("name", ["dam_break_2d", "taylor_green_2d"])
def test_evaluate_over_the_runs_own_list_equals_a_fresh_one(name: str) -> None:
    """The run's outputs evaluate its state over the list its steps use (no list build); the result
    is the evaluation over a new list of a sorted copy to round-off, with the same pair count, and
    the state is left as it was."""
    from sph.core.state import make_state
    from sph.driver.run import time_step

    scene = sph.load_scene(ROOT / "scenes" / f"{name}.toml", QUICK.get(name))
    state = make_state(scene)
    eng = make_engine("fast", scene)
    for _ in range(5):
        eng.step(state, time_step(scene, state))
    assert eng._list_holds(state)
    before = state.copy()
    own, fresh = eng.evaluate(state), make_engine("fast", scene).evaluate(state)
    assert own.pairs == fresh.pairs > 0
    for key in ("rho", "p", "a", "fill", "drho"):
        if getattr(fresh, key, None) is not None:
            scale = np.max(np.abs(getattr(fresh, key)))
            assert np.allclose(getattr(own, key), getattr(fresh, key), rtol=0, atol=1e-12 * scale), key
    assert all(np.array_equal(a, b) for a, b in zip(state.arrays().values(), before.arrays().values()))
