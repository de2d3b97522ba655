"""Physics tests of the reference engine (reference/*.py) against theory.

Every bound below says where it comes from: round-off, a closed form, or a *lattice error*, i.e.
the amount by which a kernel sum over a regular lattice misses its continuous value
(docs/physics.md, "Kernels", lattice sums). Lattice errors are computed here independently, as plain
sums of the (separately tested) kernel over lattice offsets, never read back from the engine.

Systems are tiny (at most a few hundred particles), 2-D, Wendland C2 at h/dx = 1.3 unless said.
"""

from __future__ import annotations

import numpy as np
import pytest

import sph
from sph.reference import forces
from sph.reference.density import summation_density
from sph.reference.engine import ReferenceEngine, TooManyParticles
from sph.reference.forces import Fields
from sph.reference.interpolate import interpolate
from sph.reference.kernels import make_kernel
from sph.reference.pairs import find_pairs
from sph.reference.walls import adami_walls

RHO0 = 1000.0
DX = 0.1
HDX = 1.3
H = HDX * DX
N_SIDE = 12                 # 12 x 12 = 144 particles; a periodic side of 1.2 > two supports (0.52)
L = N_SIDE * DX
EPS = np.finfo(float).eps
VISCOSITY = {"laplacian": {"model": "laplacian", "mu": 20.0},
             "morris": {"model": "morris", "mu": 20.0},
             "artificial": {"model": "artificial", "alpha": 1.0}}
VISCOSITY_FUNCTIONS = ("viscosity_laplacian", "viscosity_laplacian_symmetric",
                       "viscosity_morris", "viscosity_artificial")


# ---- scenes and lattices ---------------------------------------------------------------------

def table(*, formulation: str = "lecture", mass: str = "rest_density", jitter: float = 0.0,
          periodic: tuple[bool, bool] = (True, True), upper: tuple[float, float] = (L, L),
          fluid_upper: tuple[float, float] | None = None, velocity=None, effects: dict | None = None,
          walls: dict | None = None, integrator: str = "symplectic_euler", dt: float | str = "auto",
          domain: tuple[tuple[float, float], tuple[float, float]] | None = None,
          kernel: str = "wendland_c2", hydrostatic: bool = False) -> dict:
    """A 2-D scene table: one lattice block of fluid in a box, effects as given."""
    block = {"lower": [0.0, 0.0], "upper": list(fluid_upper or upper)}
    if velocity is not None:
        block["velocity"] = list(velocity)
    if hydrostatic:
        block["hydrostatic"] = True
    lower, up = domain or ((0.0, 0.0), upper)
    t = {"scene": {"name": "test", "dimension": 2, "t_end": 1.0},
         "discretisation": {"dx": DX, "h_over_dx": HDX, "kernel": kernel, "formulation": formulation},
         "time": {"integrator": integrator, "dt": dt},
         "domain": {"lower": list(lower), "upper": list(up), "periodic": list(periodic)},
         "fluid": {"rho0": RHO0, "mass": mass, "jitter": jitter, "seed": 7, "block": [block]},
         "effects": effects or {}}
    if walls is not None:
        t["walls"] = walls
    return t


def scene_and_state(**kw):
    scene = sph.parse_scene(table(**kw))
    return scene, sph.make_state(scene)


def lattice_offsets(reach: int = 4) -> np.ndarray:
    """Offsets o = x_j - x_i of a square lattice of spacing DX, the origin excluded."""
    k = np.arange(-reach, reach + 1) * DX
    o = np.stack(np.meshgrid(k, k, indexing="ij"), axis=-1).reshape(-1, 2)
    return o[np.any(o != 0, axis=1)]


def wendland():
    return make_kernel("wendland_c2", 2, H)


def lattice_sum_S0(kernel) -> float:
    """S0 = sum_j dx^2 W(|x_i - x_j|), self term included: the partition of unity on the lattice."""
    o = lattice_offsets()
    return float(DX**2 * (kernel.W(0.0) + kernel.W(np.linalg.norm(o, axis=1)).sum()))


def interior(x: np.ndarray, axes=(0, 1), margin: float | None = None) -> np.ndarray:
    """Particles at least one kernel support (plus a spacing) away from the box faces along ``axes``."""
    margin = 2 * H + DX if margin is None else margin
    keep = np.ones(len(x), bool)
    for a in axes:
        keep &= (x[:, a] > margin) & (x[:, a] < L - margin)
    return keep


# ---- 1. density of a lattice -----------------------------------------------------------------

def test_lattice_density_is_rho0_times_the_kernel_lattice_sum():
    kernel = wendland()
    s0 = lattice_sum_S0(kernel)
    # docs/physics.md quotes the 2-D Wendland C2 lattice sum at h/dx = 1.3 as 1.0105 (4 digits).
    assert abs(s0 - 1.0105) < 1e-4
    scene, state = scene_and_state(mass="volume")
    rho = ReferenceEngine(scene).evaluate(state).rho
    # m = rho0 dx^2, so rho_i = rho0 S0 exactly on a periodic lattice: only round-off of a sum of
    # ~20 terms (1e-13) separates them ...
    np.testing.assert_allclose(rho / RHO0, s0, rtol=1e-13, atol=0)
    # ... and rho0 is missed by exactly the lattice-identity error |S0 - 1| (1.05 %), no more.
    assert np.max(np.abs(rho / RHO0 - 1)) <= abs(s0 - 1) + 1e-13
    # mass = "rest_density" divides the mass by S0: rho0 to round-off.
    scene, state = scene_and_state(mass="rest_density")
    rho = ReferenceEngine(scene).evaluate(state).rho
    assert np.max(np.abs(rho / RHO0 - 1)) <= 1e-12


@pytest.mark.parametrize("dim, n_side", [(1, 12), (3, 6)])
def test_rest_density_lattice_in_1d_and_3d(dim, n_side):
    side = n_side * DX  # >= two supports (0.52)
    scene = sph.parse_scene({
        "scene": {"name": "t", "dimension": dim, "t_end": 1.0}, "discretisation": {"dx": DX},
        "domain": {"lower": [0.0] * dim, "upper": [side] * dim, "periodic": [True] * dim},
        "fluid": {"rho0": RHO0, "block": [{"lower": [0.0] * dim, "upper": [side] * dim}]}})
    state = sph.make_state(scene)
    assert state.n == n_side**dim
    rho = ReferenceEngine(scene).evaluate(state).rho
    assert np.max(np.abs(rho / RHO0 - 1)) <= 1e-12  # round-off, as in 2-D


# ---- 2. pairwise antisymmetry of the pressure force -------------------------------------------

def random_particles(seed: int = 1, n_side: int = 6, jitter: float = 0.3):
    """A jittered lattice with random unequal masses, densities and pressures (not from the EOS)."""
    rng = np.random.default_rng(seed)
    k = (np.arange(n_side) + 0.5) * DX
    x = np.stack(np.meshgrid(k, k, indexing="ij"), axis=-1).reshape(-1, 2)
    x = x + rng.uniform(-jitter, jitter, x.shape) * DX
    n = len(x)
    m = RHO0 * DX**2 * rng.uniform(0.8, 1.2, n)
    rho = RHO0 * rng.uniform(0.9, 1.1, n)
    p = rng.uniform(-2e3, 5e3, n)
    v = rng.normal(size=(n, 2))
    return x, m, rho, p, v


def two_particle_terms(term, x, m, rho, p, v, i, j, **kw):
    """The term evaluated on the 2-particle system {i, j} alone: (a_i, a_j) are the pair's shares."""
    sub = [i, j]
    pairs = find_pairs(x[sub], wendland())
    return term(pairs, Fields(m[sub], rho[sub], p[sub], v[sub]), **kw)


def neighbour_pairs(x):
    pairs = find_pairs(x, wendland())
    keep = pairs.i < pairs.j
    return list(zip(pairs.i[keep], pairs.j[keep]))


def test_pressure_pair_terms_are_antisymmetric_in_both_formulations():
    x, m, rho, p, v = random_particles()
    V = m / rho
    pairs = neighbour_pairs(x)
    assert len(pairs) > 100
    worst_mon = worst_lec = 0.0
    drift_lec = 0.0
    for i, j in pairs:
        a = two_particle_terms(forces.pressure_monaghan, x, m, rho, p, v, i, j)
        assert np.any(a != 0)  # inside the support: the pair does interact
        # monaghan: m_i a_i(from j) = -m_j a_j(from i); round-off of a product of 4 factors.
        force = m[[i, j], None] * a
        worst_mon = max(worst_mon, np.max(np.abs(force[0] + force[1])) / np.max(np.abs(force)))
        # lecture: the force DENSITY f_ij = rho_i a_i = -1/2 (p_i V_i + p_j V_j) gradW_ij is
        # antisymmetric (f_ij = -f_ji); the force V_i f_ij is not, since V_i != V_j.
        a = two_particle_terms(forces.pressure_lecture, x, m, rho, p, v, i, j)
        fd = rho[[i, j], None] * a
        worst_lec = max(worst_lec, np.max(np.abs(fd[0] + fd[1])) / np.max(np.abs(fd)))
        # and it is exactly the lecture's expression (gradW_ji = -gradW_ij)
        kernel = wendland()
        d = x[i] - x[j]
        grad = kernel.gradW(d[None], np.array([np.linalg.norm(d)]))[0]
        np.testing.assert_allclose(fd[0], -0.5 * (p[i] * V[i] + p[j] * V[j]) * grad,
                                   rtol=1e-13, atol=1e-13 * np.abs(fd).max())
        f_force = V[[i, j], None] * fd
        drift_lec = max(drift_lec, np.max(np.abs(f_force[0] + f_force[1])) / np.max(np.abs(f_force)))
    assert worst_mon <= 1e-14
    assert worst_lec <= 1e-14
    # The lecture's pair FORCES do not cancel with +-20 % volumes (drift of order |V_i - V_j| / V).
    assert drift_lec > 1e-3
    # The same, summed over the whole random set at once (all pairs in one evaluation).
    all_pairs = find_pairs(x, wendland())
    fields = Fields(m, rho, p, v)
    a = forces.pressure_monaghan(all_pairs, fields)
    assert np.abs((m[:, None] * a).sum(0)).max() <= 1e-13 * (m[:, None] * np.abs(a)).sum()
    a = forces.pressure_lecture(all_pairs, fields)
    assert np.abs((rho[:, None] * a).sum(0)).max() <= 1e-13 * (rho[:, None] * np.abs(a)).sum()


# ---- 3. momentum -----------------------------------------------------------------------------

def momentum_scene(formulation: str, model: str, jitter: float):
    effects = {"pressure": {"c0": 10.0}, "viscosity": VISCOSITY[model]}
    return scene_and_state(formulation=formulation, jitter=jitter, effects=effects,
                           integrator="symplectic_euler", dt=1e-3)


def randomise(state, seed: int, masses: bool):
    rng = np.random.default_rng(seed)
    if masses:
        state.m *= rng.uniform(0.8, 1.2, state.n)
    state.v[:] = rng.normal(scale=0.5, size=state.v.shape)


def momentum_balance(ev, state) -> float:
    """|sum_i m_i a_i| / sum_i m_i |a_i|: zero for pairwise antisymmetric forces, up to round-off."""
    force = state.m[:, None] * ev.a
    return float(np.abs(force.sum(0)).max() / np.abs(force).sum())


@pytest.mark.parametrize("model", list(VISCOSITY))
def test_monaghan_conserves_momentum_for_unequal_masses(model):
    scene, state = momentum_scene("monaghan", model, jitter=0.3)
    randomise(state, 3, masses=True)
    eng = ReferenceEngine(scene)
    ev = eng.evaluate(state)
    assert set(ev.terms) == {"pressure", "viscosity"}
    assert np.abs(ev.terms["viscosity"]).max() > 1e-2 * np.abs(ev.terms["pressure"]).max()  # it matters
    # every pair term is antisymmetric in force: the sum cancels to round-off
    assert momentum_balance(ev, state) <= 1e-12
    p0 = (state.m[:, None] * state.v).sum(0)
    scale = float((state.m * np.linalg.norm(state.v, axis=1)).sum())
    for _ in range(100):
        eng.step(state, 1e-3)
    p1 = (state.m[:, None] * state.v).sum(0)
    # 100 symplectic Euler kicks each change P by dt sum m a = round-off: |dP| is round-off of sum m v
    assert np.abs(p1 - p0).max() <= 1e-12 * scale
    assert np.abs(state.v).max() < 10  # the run stayed sane (c0 = 10 m/s)


@pytest.mark.parametrize("model", list(VISCOSITY))
def test_lecture_conserves_momentum_for_equal_volumes(model):
    scene, state = momentum_scene("lecture", model, jitter=0.0)
    randomise(state, 4, masses=False)
    ev = ReferenceEngine(scene).evaluate(state)
    V = state.m / ev.rho
    assert np.ptp(V) <= 1e-14 * V.max()  # equal masses on a periodic lattice: equal volumes
    assert np.abs(ev.terms["viscosity"]).max() > 0
    # f_ij antisymmetric and V_i = V_j: m_i a_i = V f_i cancels pairwise to round-off
    assert momentum_balance(ev, state) <= 1e-12
    # ... only while the volumes stay equal: once the particles move off the lattice they differ and
    # the lecture's form no longer conserves momentum (measured |dP| / sum m|v| ~ 1e-4 .. 1e-3)
    eng = ReferenceEngine(scene)
    p0 = (state.m[:, None] * state.v).sum(0)
    scale = float((state.m * np.linalg.norm(state.v, axis=1)).sum())
    for _ in range(100):
        eng.step(state, 1e-3)
    assert np.abs((state.m[:, None] * state.v).sum(0) - p0).max() > 1e-8 * scale


@pytest.mark.parametrize("model", list(VISCOSITY))
def test_lecture_momentum_drifts_for_unequal_volumes(model):
    scene, state = momentum_scene("lecture", model, jitter=0.0)
    randomise(state, 5, masses=True)
    ev = ReferenceEngine(scene).evaluate(state)
    # The lecture's form is antisymmetric in force density, not in force: sum_i rho_i a_i = 0 for
    # the pressure term, but sum_i m_i a_i = 1/2 sum_ij (V_i - V_j) f_ij != 0 when volumes differ.
    fd = ev.rho[:, None] * ev.terms["pressure"]
    assert np.abs(fd.sum(0)).max() <= 1e-12 * np.abs(fd).sum()
    assert momentum_balance(ev, state) > 1e-8


# ---- 4. effects: only what the scene names is computed -----------------------------------------

def _refuse(*args, **kwargs):
    raise AssertionError("this term was computed although the scene does not call for it")


def effects_scene(**effects):
    effects = {"pressure": {"c0": 10.0}, **effects}
    return scene_and_state(jitter=0.2, velocity=["sin(2*pi*y/1.2)", "0.0"], effects=effects, dt=1e-3)


def test_no_viscosity_term_is_called_without_the_effect(monkeypatch):
    for name in VISCOSITY_FUNCTIONS:
        monkeypatch.setattr(forces, name, _refuse)
    scene, state = effects_scene()
    eng = ReferenceEngine(scene)
    eng.step(state, 1e-3)
    eng.step(state, 1e-3)
    assert set(eng.evaluate(state).terms) == {"pressure"}


@pytest.mark.parametrize("formulation", ["lecture", "monaghan"])
@pytest.mark.parametrize("model", list(VISCOSITY))
def test_the_viscosity_term_is_called_with_the_effect(monkeypatch, model, formulation):
    for name in VISCOSITY_FUNCTIONS:
        monkeypatch.setattr(forces, name, _refuse)
    scene = sph.parse_scene(table(formulation=formulation,
                                  effects={"pressure": {"c0": 10.0}, "viscosity": VISCOSITY[model]}))
    state = sph.make_state(scene)
    with pytest.raises(AssertionError, match="computed although"):
        ReferenceEngine(scene).step(state, 1e-3)


def test_gravity_is_called_only_with_the_effect(monkeypatch):
    monkeypatch.setattr(forces, "gravity", _refuse)
    scene, state = effects_scene()
    ReferenceEngine(scene).step(state, 1e-3)
    scene, state = effects_scene(gravity={"g": [0.0, -9.81]})
    with pytest.raises(AssertionError, match="computed although"):
        ReferenceEngine(scene).step(state, 1e-3)


@pytest.mark.parametrize("formulation", ["lecture", "monaghan"])
@pytest.mark.parametrize("viscosity", [{"model": "laplacian", "mu": 0.0}, {"model": "morris", "mu": 0.0},
                                       {"model": "artificial", "alpha": 0.0}])
def test_zero_viscosity_gives_the_numbers_of_no_viscosity(viscosity, formulation):
    runs = []
    for effects in ({"gravity": {"g": [0.0, -9.81]}},
                    {"gravity": {"g": [0.0, -9.81]}, "viscosity": viscosity}):
        scene, state = scene_and_state(formulation=formulation, jitter=0.2, dt=1e-3,
                                       velocity=["sin(2*pi*y/1.2)", "0.0"],
                                       effects={"pressure": {"c0": 10.0}, **effects})
        eng = ReferenceEngine(scene)
        for _ in range(5):
            eng.step(state, 1e-3)
        runs.append((state.x.copy(), state.v.copy(), eng.evaluate(state).a))
    # a zero viscosity term adds exact zeros: the same numbers, to round-off (in fact bit for bit)
    for a, b in zip(*runs):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-14 * np.abs(b).max())


# ---- 5. the lecture's averaging halves the pressure force and the viscous force ---------------

def lattice_moments(kernel) -> dict[str, float]:
    """Lattice sums (V = dx^2) that the gradient and Laplacian estimates reduce to on a lattice:

    S1 = sum_j V (x_j - x_i)_x (gradW_ij)_x   -> 1  (sum V (x_j - x_i) (x) gradW = +I)
    S2 = sum_j V (y_j - y_i)^2 lapW_ij         -> 2  (integral y^2 lapW = 2)
    S3 = -sum_j V (W'/r) r^2/(r^2 + 0.01 h^2) (y_j - y_i)^2  -> 1 (integral -(W'/r) y^2 = 1; Morris's
         0.01 h^2 regulariser lowers it slightly)
    with gradW_ij = (W'/r)(x_i - x_j) = -(W'/r) o for the offset o = x_j - x_i.
    """
    o = lattice_offsets()
    r = np.linalg.norm(o, axis=1)
    w_r = kernel.dW_over_r(r)
    V = DX**2
    return {"S1": float(-V * np.sum(w_r * o[:, 0] ** 2)),
            "S2": float(V * np.sum(kernel.lapW(r) * o[:, 1] ** 2)),
            "S3": float(-V * np.sum(w_r * r**2 / (r**2 + 0.01 * H**2) * o[:, 1] ** 2))}


def lattice_fields(p=None, v=None):
    scene, state = scene_and_state(mass="volume")
    n = state.n
    rho = np.full(n, RHO0)
    fields = Fields(state.m, rho, np.zeros(n) if p is None else p(state.x),
                    np.zeros((n, 2)) if v is None else v(state.x))
    box = np.array([L, L])
    return state, find_pairs(state.x, wendland(), box), fields


def test_lecture_pressure_averaging_halves_the_force():
    G = 3.0e4  # Pa/m
    mom = lattice_moments(wendland())
    # the lattice errors of the identities, a few % at h/dx = 1.3
    assert abs(mom["S1"] - 1) < 0.03
    state, pairs, fields = lattice_fields(p=lambda x: G * (x[:, 0] - 0.5 * L))
    far = interior(state.x, axes=(0,))  # the linear p jumps at the seam x = 0 = L
    assert far.sum() >= 24
    a_mon = forces.pressure_monaghan(pairs, fields)[far]
    a_lec = forces.pressure_lecture(pairs, fields)[far]
    # monaghan: a = -grad p / rho to the lattice error: exactly -G S1 / rho on the lattice
    exact = -G / RHO0
    assert np.max(np.abs(a_mon[:, 0] / exact - 1)) <= abs(mom["S1"] - 1) + 1e-12
    np.testing.assert_allclose(a_mon[:, 0], exact * mom["S1"], rtol=1e-12)
    # lecture: -1/2 (p_i V_i sum gradW + sum p_j V_j gradW) = -G S1 / (2 rho), because
    # sum_j V_j gradW_ij = 0 on a lattice: HALF the pressure force
    np.testing.assert_allclose(a_lec[:, 0], 0.5 * exact * mom["S1"], rtol=1e-12)
    np.testing.assert_allclose(a_lec[:, 0] / a_mon[:, 0], 0.5, rtol=1e-12)
    # no force across the pressure gradient (lattice symmetry), to round-off
    assert np.abs(a_mon[:, 1]).max() <= 1e-12 * abs(exact)
    assert np.abs(a_lec[:, 1]).max() <= 1e-12 * abs(exact)


def test_lecture_viscosity_averaging_halves_the_laplacian():
    mu = 0.5
    mom = lattice_moments(wendland())
    # the Laplacian identity is the poorest on a lattice: S2 = 2.173 (8.7 %) at h/dx = 1.3; S3 = 0.963
    assert abs(mom["S2"] / 2 - 1) < 0.10 and abs(mom["S3"] - 1) < 0.05
    # u = (y - y_c)^2 along x: laplacian(u) = 2; the field jumps at the seam y = 0 = L
    state, pairs, fields = lattice_fields(v=lambda x: np.stack([(x[:, 1] - 0.5 * L) ** 2,
                                                                 np.zeros(len(x))], axis=1))
    far = interior(state.x, axes=(1,))
    full = mu * 2.0 / RHO0  # mu laplacian(u) / rho
    lecture = forces.viscosity_laplacian(pairs, fields, mu=mu)[far]
    morris = forces.viscosity_morris(pairs, fields, mu=mu, h=H)[far]
    symmetric = forces.viscosity_laplacian_symmetric(pairs, fields, mu=mu)[far]
    # lecture's mu/2 (v_j V_j - v_i V_i) lapW with equal V: mu/2 * V sum (u_j - u_i) lapW
    # = mu S2 / (2 rho) -> half of mu laplacian(u)/rho, to the lattice error of S2
    assert np.max(np.abs(lecture[:, 0] / (0.5 * full) - 1)) <= abs(mom["S2"] / 2 - 1) + 1e-10
    np.testing.assert_allclose(lecture[:, 0], mu * mom["S2"] / (2 * RHO0), rtol=1e-10)
    # Morris: 2 mu / rho * S3 -> the full mu laplacian(u)/rho (within S3's lattice error)
    assert np.max(np.abs(morris[:, 0] / full - 1)) <= abs(mom["S3"] - 1) + 1e-10
    np.testing.assert_allclose(morris[:, 0], 2 * mu * mom["S3"] / RHO0, rtol=1e-10)
    # the momentum-conserving Laplacian form of the monaghan formulation: full, mu S2 / rho
    np.testing.assert_allclose(symmetric[:, 0], mu * mom["S2"] / RHO0, rtol=1e-10)
    ratio = lecture[:, 0] / morris[:, 0]
    # ratio = S2 / (4 S3) = 0.5 (1 + e2)/(1 - e3) at worst, e2 = |S2/2 - 1|, e3 = |S3 - 1|
    e2, e3 = abs(mom["S2"] / 2 - 1), abs(mom["S3"] - 1)
    assert np.all(np.abs(ratio - 0.5) <= 0.5 * (e2 + e3) / (1 - e3) + 1e-10)
    for a in (lecture, morris, symmetric):
        assert np.abs(a[:, 1]).max() == 0.0  # v_y = 0 everywhere


# ---- 6. slip 1: gravity gives a = g ----------------------------------------------------------

def test_gravity_alone_gives_a_equal_g_exactly():
    g = [0.3, -9.81]
    scene, state = scene_and_state(jitter=0.3, effects={"gravity": {"g": g}})
    state.m *= np.random.default_rng(0).uniform(0.5, 2.0, state.n)  # rho_i and m_i all differ
    ev = ReferenceEngine(scene).evaluate(state)
    assert np.ptp(ev.rho) > 0.1 * RHO0  # so rho g / m would be visibly wrong
    assert set(ev.terms) == {"gravity"}
    # f_i = rho_i g is a force density; a_i = f_i / rho_i = g, exactly (no arithmetic on it)
    assert np.array_equal(ev.a, np.broadcast_to(g, ev.a.shape))


# ---- 7. periodic minimum image ---------------------------------------------------------------

def test_periodic_pair_across_the_seam_is_half_a_spacing_apart():
    box = np.array([L, L])
    x = np.array([[0.2 * DX, 0.5 * L], [L - 0.3 * DX, 0.5 * L]])
    pairs = find_pairs(x, wendland(), box)
    assert len(pairs) == 2  # both (0, 1) and (1, 0)
    np.testing.assert_allclose(pairs.r, 0.5 * DX, rtol=1e-12)
    np.testing.assert_allclose(pairs.dx[pairs.i == 0][0], [0.5 * DX, 0.0], rtol=1e-12, atol=1e-15)
    assert len(find_pairs(x, wendland(), None)) == 0  # without periodicity they are L apart
    # through the engine: the pair across the seam has the density and pressure force of the same
    # pair 0.5 dx apart in the middle of the box (to round-off of x ~ L: 1e-12 relative)
    scene = sph.parse_scene(table(effects={"pressure": {"c0": 10.0}, "gravity": {"g": [0.0, 0.0]}}))
    eng = ReferenceEngine(scene)

    def two(xs):
        return sph.State(x=np.array(xs), v=np.zeros((2, 2)), m=np.full(2, RHO0 * DX**2),
                         is_wall=np.zeros(2, bool), id=np.arange(2))
    seam = eng.evaluate(two(x))
    middle = eng.evaluate(two([[0.5 * L + 0.25 * DX, 0.5 * L], [0.5 * L - 0.25 * DX, 0.5 * L]]))
    np.testing.assert_allclose(seam.rho, middle.rho, rtol=1e-12)
    assert np.all(seam.rho > 1.5 * wendland().W(0.0) * RHO0 * DX**2)  # each sees the other
    np.testing.assert_allclose(seam.a, middle.a, rtol=1e-12, atol=1e-12 * np.abs(middle.a).max())
    # two lone particles are far below rho0, p < 0: they pull each other across the seam
    # (particle 1, at x = L - 0.3 dx, is the image at -0.3 dx, to the left of particle 0)
    assert np.all(seam.p < 0)
    assert seam.a[0, 0] < 0 < seam.a[1, 0]


def test_chunked_pair_search_finds_the_same_pairs():
    x, *_ = random_particles(n_side=8)
    box = np.array([8 * DX, 8 * DX])
    whole = find_pairs(x, wendland(), box)
    rows = find_pairs(x, wendland(), box, chunk_bytes=8 * len(x) * 3 * 5)  # 5 rows a chunk
    assert len(whole) > 0
    key = lambda p: np.lexsort((p.j, p.i))  # noqa: E731
    for name in ("i", "j", "r"):
        np.testing.assert_array_equal(getattr(whole, name)[key(whole)], getattr(rows, name)[key(rows)])
    # every pair once in each order, and inside the support
    assert np.all(whole.r < wendland().support)
    forward = set(zip(whole.i.tolist(), whole.j.tolist()))
    assert forward == {(j, i) for i, j in forward}
    # brute force without the engine's machinery: all minimum-image distances below the support
    d = x[:, None] - x[None]
    d -= box * np.round(d / box)
    r = np.linalg.norm(d, axis=2)
    np.fill_diagonal(r, np.inf)
    assert len(whole) == np.count_nonzero(r < wendland().support)


def test_periodic_lattice_density_is_uniform_through_the_seam():
    scene, state = scene_and_state(mass="volume")
    rho = ReferenceEngine(scene).evaluate(state).rho
    seam = ~interior(state.x)
    assert seam.sum() > state.n / 2  # most particles see the seam at h/dx = 1.3 on a 12 x 12 box
    # minimum image: every particle has the same neighbourhood, so one density to round-off
    assert np.ptp(rho) <= 1e-12 * rho.mean()


# ---- 8. walls --------------------------------------------------------------------------------

CHANNEL_H = 0.6  # fluid depth; x periodic, walls below y = 0 and above y = CHANNEL_H


def channel(model: str = "dummy", mass: str = "rest_density", effects: dict | None = None,
            hydrostatic: bool = False, top: bool = True, depth: float = CHANNEL_H):
    walls = {"model": model, "container": {"lower": [0.0, 0.0], "upper": [L, depth],
                                           "open": [] if top else ["+y"]}}
    return scene_and_state(mass=mass, periodic=(True, False), fluid_upper=(L, depth),
                           domain=((0.0, -0.5), (L, depth + 0.5)), walls=walls,
                           effects=effects, hydrostatic=hydrostatic, dt=1e-3)


def test_dummy_walls_complete_the_density_sum_of_the_fluid_next_to_them():
    s0 = lattice_sum_S0(wendland())
    scene, state = channel(mass="volume")
    assert state.is_wall.sum() == 2 * 3 * N_SIDE  # 3 layers fill the support 2.6 dx
    rho = ReferenceEngine(scene).evaluate(state).rho[state.fluid]
    # every fluid particle, the first layer included, sees a full lattice (fluid + walls): rho0 S0
    np.testing.assert_allclose(rho / RHO0, s0, rtol=1e-13)
    # with rest-density masses: rho0 to round-off
    scene, state = channel()
    rho = ReferenceEngine(scene).evaluate(state).rho[state.fluid]
    assert np.max(np.abs(rho / RHO0 - 1)) <= 1e-12
    # without the walls' share, the layer next to the wall misses a large part of its support
    # (about the outer half-plane's kernel mass beyond dx/2: 21 % at h/dx = 1.3)
    fluid_only = state.x[state.fluid]
    pairs = find_pairs(fluid_only, wendland(), np.array([L, 0.0]))
    rho_alone = summation_density(pairs, state.m[state.fluid])
    assert np.min(rho_alone) < 0.85 * RHO0


def test_adami_wall_pressure_equals_constant_fluid_pressure_without_gravity():
    background = 500.0
    scene, state = channel(model="adami", effects={"pressure": {"c0": 10.0, "background": background}})
    ev = ReferenceEngine(scene).evaluate(state)
    fluid, wall = state.fluid, state.is_wall
    # fluid at rho0 to round-off, so p_f = background up to k 7 (rho/rho0 - 1) ~ 1e-10 Pa
    np.testing.assert_allclose(ev.p[fluid], background, rtol=1e-12)
    # walls within a support of the fluid: Shepard average of a constant = the constant
    gap = np.min(np.linalg.norm(state.x[wall][:, None] - state.x[fluid][None], axis=2), axis=1)
    reach = gap < 2 * H
    assert reach.sum() == 2 * 2 * N_SIDE  # two of the three layers on each side
    np.testing.assert_allclose(ev.p[wall][reach], background, rtol=1e-12)
    # and the wall density is the inverse EOS of it: rho0
    np.testing.assert_allclose(ev.rho[wall][reach], RHO0, rtol=1e-12)


def test_adami_extrapolates_an_exactly_hydrostatic_field_exactly():
    # Adami, Hu & Adams (2012): p_w = sum_f W_wf (p_f + rho_f g . (x_w - x_f)) / sum_f W_wf.
    # With rho_f = rho0 and p_f = rho0 |g| (H - y_f), each summand is rho0 |g| (H - y_w): the exact
    # hydrostatic pressure at the wall particle, i.e. p_f plus rho0 |g| times the wall's depth below
    # the fluid particle. The Shepard average of equal summands is that value to round-off.
    g0, depth = 9.81, CHANNEL_H
    scene, state = channel(model="adami", top=False)
    pairs = find_pairs(state.x, wendland(), np.array([L, 0.0]))
    y = state.x[:, 1]
    rho = np.full(state.n, RHO0)
    p = np.where(state.is_wall, 0.0, RHO0 * g0 * (depth - y))
    u = np.array([1.5, -0.25])
    v = np.where(state.is_wall[:, None], 0.0, u)
    p_out, v_out = adami_walls(pairs, state.is_wall, rho, p, v, np.array([0.0, -g0]))
    wall = state.is_wall
    gap = np.min(np.abs(y[wall][:, None] - y[~wall][None]), axis=1)
    reach = gap < 2 * H
    assert reach.sum() == 2 * N_SIDE
    np.testing.assert_allclose(p_out[wall][reach], RHO0 * g0 * (depth - y[wall][reach]), rtol=1e-12)
    assert np.all(p_out[wall][~reach] == 0)  # no fluid in reach: p_w = 0
    np.testing.assert_array_equal(p_out[~wall], p[~wall])  # fluid pressures untouched
    # no-slip at a wall at rest: v_w = 2 * 0 - <v_f>_W = -u for a uniform fluid velocity u
    np.testing.assert_allclose(v_out[wall][reach], np.broadcast_to(-u, (reach.sum(), 2)), rtol=1e-12)
    assert np.all(v_out[wall][~reach] == 0)
    np.testing.assert_array_equal(v_out[~wall], v[~wall])


def test_adami_walls_without_a_pressure_effect_keep_p_zero():
    scene, state = channel(model="adami", top=False, effects={"gravity": {"g": [0.0, -9.81]}})
    ev = ReferenceEngine(scene).evaluate(state)
    assert np.all(ev.p == 0)  # no EOS, no pressure: not even the hydrostatic wall term
    assert np.array_equal(ev.a[state.fluid], np.broadcast_to([0.0, -9.81], (state.n_fluid, 2)))


def tait_hydrostatic(scene, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact Tait column (docs/physics.md): (1 + p/k)^(1-1/gamma) = 1 + (1-1/gamma) rho0 g (H-y)/k.

    Returns (p, rho) at the given depths H - y, rho = rho0 (1 + p/k)^(1/gamma)."""
    k, gamma = scene.k, scene.effects.pressure.gamma
    e = 1 - 1 / gamma
    p = k * ((1 + e * RHO0 * 9.81 * depth / k) ** (1 / e) - 1)
    return p, RHO0 * (1 + p / k) ** (1 / gamma)


def test_adami_wall_pressure_of_a_hydrostatic_column():
    # a 1.2 m column started in hydrostatic Tait balance (x periodic, floor only, free surface on top)
    depth, g0 = 1.2, 9.81
    scene, state = channel(model="adami", top=False, hydrostatic=True, depth=depth,
                           effects={"gravity": {"g": [0.0, -g0]}, "pressure": {"c0": 30.0}})
    ev = ReferenceEngine(scene).evaluate(state)
    wall, fluid = state.is_wall, state.fluid
    y = state.x[:, 1]
    gap = np.min(np.abs(y[wall][:, None] - y[fluid][None]), axis=1)
    reach = gap < 2 * H
    p_exact_w, _ = tait_hydrostatic(scene, depth - y[wall][reach])
    # p_w = <p_f + rho_f g (y_f - y_w)>_W (Shepard average over the fluid in reach). For the exact
    # fluid field each summand is p_exact(y_w) up to the Tait profile's curvature over 2h,
    # (g^2 rho0 / c0^2)(2h)^2 / 2 ~ 1e-3 Pa here (the previous test: exactly so for rho_f = rho0).
    # Hence |p_w - p_exact(y_w)| <= max |p_f - p_exact| + max |rho_f - rho_exact| g 2h + curvature,
    # the maxima over the fluid within reach of the walls: the walls add no error of their own.
    near = fluid & (y < 2 * H + DX)
    p_f, rho_f = tait_hydrostatic(scene, depth - y[near])
    e_p, e_rho = np.abs(ev.p[near] - p_f).max(), np.abs(ev.rho[near] - rho_f).max()
    err_w = np.abs(ev.p[wall][reach] - p_exact_w)
    assert np.max(err_w) <= e_p + e_rho * g0 * 2 * H + 1e-2
    # the wall pressure exceeds that of the first fluid layer by about rho0 g times their distance
    # (dx, +- the same inherited error)
    first = fluid & (y < DX)
    rise = ev.p[wall][reach & (y[wall] > -DX)].mean() - ev.p[first].mean()
    assert abs(rise - RHO0 * g0 * DX) <= e_p + e_rho * g0 * 2 * H + 1e-2


# ---- 9. integrators --------------------------------------------------------------------------

G_VEC = np.array([0.5, -9.81])
X0, V0 = np.array([0.05, 0.05]), np.array([1.0, 2.0])


def free_particle(integrator: str):
    scene = sph.parse_scene(table(integrator=integrator, dt=0.01, periodic=(False, False),
                                  fluid_upper=(DX, DX), upper=(L, L), velocity=list(V0),
                                  effects={"gravity": {"g": list(G_VEC)}}))
    state = sph.make_state(scene)
    assert state.n == 1
    np.testing.assert_array_equal(state.x[0], X0)
    return ReferenceEngine(scene), state


@pytest.mark.parametrize("integrator, x_closed_form", [
    # leapfrog (kick-drift-kick) is exact for constant acceleration
    ("leapfrog", lambda n, dt: X0 + V0 * n * dt + 0.5 * G_VEC * (n * dt) ** 2),
    # symplectic Euler: x_n = x0 + sum_{k=1..n} dt v_k = x0 + v0 t + g dt^2 n(n+1)/2
    ("symplectic_euler", lambda n, dt: X0 + V0 * n * dt + G_VEC * dt**2 * n * (n + 1) / 2),
    # explicit Euler: x_n = x0 + sum_{k=0..n-1} dt v_k = x0 + v0 t + g dt^2 n(n-1)/2
    ("explicit_euler", lambda n, dt: X0 + V0 * n * dt + G_VEC * dt**2 * n * (n - 1) / 2),
])
def test_integrators_on_a_free_particle_under_gravity(integrator, x_closed_form):
    eng, state = free_particle(integrator)
    dt = 0.01
    for n in range(1, 101):
        eng.step(state, dt)
        # round-off of n additions of O(|x|) numbers: n eps |x|
        scale = np.abs(x_closed_form(n, dt)).max() + np.abs(V0).max() * n * dt
        np.testing.assert_allclose(state.x[0], x_closed_form(n, dt), rtol=0, atol=4 * n * EPS * scale)
        np.testing.assert_allclose(state.v[0], V0 + G_VEC * n * dt, rtol=0,
                                   atol=4 * n * EPS * np.abs(V0 + G_VEC * n * dt).max())
    assert state.step == 100 and abs(state.t - 1.0) <= 100 * EPS


def test_the_three_integrators_differ_as_their_closed_forms_say():
    # so that the test above can fail: after 10 steps the three positions differ by g dt^2 n
    xs = {}
    for integrator in ("leapfrog", "symplectic_euler", "explicit_euler"):
        eng, state = free_particle(integrator)
        for _ in range(10):
            eng.step(state, 0.01)
        xs[integrator] = state.x[0].copy()
    np.testing.assert_allclose(xs["symplectic_euler"] - xs["leapfrog"], 0.5 * G_VEC * 0.01**2 * 10, rtol=1e-8)
    np.testing.assert_allclose(xs["leapfrog"] - xs["explicit_euler"], 0.5 * G_VEC * 0.01**2 * 10, rtol=1e-8)


@pytest.mark.parametrize("integrator", ["leapfrog", "symplectic_euler", "explicit_euler"])
def test_wall_particles_never_move(integrator):
    scene = sph.parse_scene(table(
        integrator=integrator, dt=1e-3, periodic=(True, False), fluid_upper=(L, CHANNEL_H),
        domain=((0.0, -0.5), (L, CHANNEL_H + 0.5)), velocity=["0.0", "-1.0"],
        walls={"model": "dummy", "container": {"lower": [0.0, 0.0], "upper": [L, CHANNEL_H]}},
        effects={"gravity": {"g": [0.0, -9.81]}, "pressure": {"c0": 10.0},
                 "viscosity": {"model": "morris", "mu": 1.0}}))
    state = sph.make_state(scene)
    state.v[state.is_wall] = 3.0  # even a stray stored wall velocity must not move a wall
    v_wall = state.v[state.is_wall].copy()
    x_wall = state.x[state.is_wall].copy()
    x_fluid = state.x[state.fluid].copy()
    eng = ReferenceEngine(scene)
    for _ in range(20):
        eng.step(state, 1e-3)
        assert np.abs(eng.evaluate(state).a[state.is_wall]).max() == 0
    np.testing.assert_array_equal(state.x[state.is_wall], x_wall)
    np.testing.assert_array_equal(state.v[state.is_wall], v_wall)
    assert np.abs(state.x[state.fluid] - x_fluid).max() > 1e-3  # while the fluid moved (v = 1 m/s)


# ---- 10. step 6: interpolation ---------------------------------------------------------------

def interpolation_setup(seed: int = 2, count: int = 60):
    """A non-periodic lattice block [0, L]^2 (V = dx^2) and random points one support inside it."""
    scene, state = scene_and_state(mass="volume", periodic=(False, False))
    rng = np.random.default_rng(seed)
    lo, hi = 2 * H + DX, L - 2 * H - DX
    points = rng.uniform(lo, hi, size=(count, 2))
    return state.x, np.full(state.n, DX**2), points


def point_lattice_errors(x, V, points, kernel):
    """Independent sums at each point: S(y) = sum V W(y - x_j) and M(y) = sum V (x_j - y) W."""
    d = x[None, :, :] - points[:, None, :]
    w = V * kernel.W(np.linalg.norm(d, axis=2))
    return w.sum(1), np.einsum("mj,mjk->mk", w, d)


def test_interpolation_reproduces_a_linear_field_to_the_lattice_error():
    x, V, points = interpolation_setup()
    kernel = wendland()
    a0, b = 2.0, np.array([3.0, -1.5])
    field = lambda y: a0 + y @ b  # noqa: E731
    S, M = point_lattice_errors(x, V, points, kernel)
    eps_S, eps_M = np.abs(S - 1).max(), np.linalg.norm(M, axis=1).max()
    # the lattice errors at arbitrary interior points: a few % in S, a fraction of dx in M
    assert eps_S < 0.03 and eps_M < 0.05 * DX
    exact = field(points)
    # sum V A_j W = A(y) S(y) + b . M(y): off by |A| |S - 1| + |b| |M| at most
    raw = interpolate(points, x, V, {"A": field(x)}, kernel, shepard=False)["A"]
    bound = np.abs(exact) * np.abs(S - 1) + np.linalg.norm(b) * np.linalg.norm(M, axis=1) + 1e-12
    assert np.all(np.abs(raw - exact) <= bound)
    # Shepard: A(y) + b . M/S: only the first-moment error remains
    out = interpolate(points, x, V, {"A": field(x)}, kernel, shepard=True)
    np.testing.assert_allclose(out["shepard"], S, rtol=1e-12)
    bound = np.linalg.norm(b) * eps_M / (1 - eps_S) + 1e-12
    assert np.max(np.abs(out["A"] - exact)) <= bound
    # at lattice nodes M = 0 by symmetry and S = S0: Shepard is exact, the raw sum is S0 A
    nodes = x[interior(x)]
    s0 = lattice_sum_S0(kernel)
    out = interpolate(nodes, x, V, {"A": field(x)}, kernel, shepard=True)["A"]
    np.testing.assert_allclose(out, field(nodes), rtol=1e-12)
    raw = interpolate(nodes, x, V, {"A": field(x)}, kernel, shepard=False)["A"]
    np.testing.assert_allclose(raw, s0 * field(nodes), rtol=1e-12)


def test_shepard_restores_a_constant_field_at_a_free_surface():
    u = (1.5, -0.5)
    scene, state = scene_and_state(periodic=(False, False), velocity=[str(c) for c in u],
                                   upper=(L, L), fluid_upper=(L, L), effects={"pressure": {"c0": 10.0}})
    eng = ReferenceEngine(scene)
    # points across the free surface x = L: inside, on it and just outside (within the support)
    xs = np.linspace(L - 3 * DX, L + 0.2 * DX, 17)
    points = np.stack([xs, np.full_like(xs, 0.5 * L)], axis=1)
    with_shepard = eng.interpolate(state, points, shepard=True)
    np.testing.assert_allclose(with_shepard["velocity"], np.broadcast_to(u, points.shape), rtol=1e-12)
    without = eng.interpolate(state, points, shepard=False)
    error = np.abs(without["velocity"][:, 0] / u[0] - 1)
    # the missing part of the support: near half of it at the surface, more beyond
    assert error[np.argmin(np.abs(xs - L))] > 0.3
    assert error.max() > 0.3
    # (the density, m/rho with summation density near the surface, is what Shepard divides by)
    np.testing.assert_allclose(without["velocity"][:, 0] / with_shepard["velocity"][:, 0],
                               without["shepard"], rtol=1e-12)


# ---- 11. size limit --------------------------------------------------------------------------

def test_reference_refuses_too_many_particles():
    scene = sph.parse_scene(table())
    eng = ReferenceEngine(scene)
    eng.check_size(20_000)  # the limit itself is allowed
    with pytest.raises(TooManyParticles) as info:
        eng.check_size(25_000)
    message = str(info.value)
    # the way out is the caller's to give (sph run: --engine fast; explain has no such option)
    assert "GiB" in message and "25,000" in message and "--engine" not in message
