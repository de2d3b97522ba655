"""``sph explain``: one time step of a tiny scene on the reference engine, step by step (lecture 14.3).

The scene is shrunk to about ``--particles`` fluid particles (a coarser dx), advanced ``--step``
steps, and for the next step one particle is followed through the lecture's six steps: its
neighbours and its density sum (1), its pressure (2), every force term as an acceleration, split
into the parts from fluid and from wall neighbours and pair by pair (3), the velocity and position
update of the scene's integrator (4, 5) and the interpolated velocity at its new position (6).

Nothing here re-implements the physics: the pieces come from the reference engine's own steps
(``find_pairs``, ``density_and_pressure``, ``walls``, ``accelerations`` called on all pairs, on the
pairs of one particle and on single pairs; ``tait_pressure``; the scene's integrator, run on a copy
of the state, reporting each update it makes), and every piece is checked against the engine: the
density sum against ``evaluate``, the terms' sum against its acceleration, the integrator's last
updates against ``step``. See docs/guide.md.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from sph.core.protocol import RunDiverged
from sph.core.scene import Scene, load_scene, with_changes
from sph.core.state import State, lattice_count, make_state
from sph.core.timestep import check_fixed_dt, dt_bounds
from sph.driver import options
from sph.driver.preflight import preflight
from sph.driver.run import step_maxima, time_step
from sph.reference import forces
from sph.reference.engine import ReferenceEngine, Term
from sph.reference.eos import tait_pressure
from sph.reference.forces import Fields
from sph.reference.pairs import Pairs

DEFAULT_PARTICLES = 200
# factors on the scene's dx tried when shrinking (or growing) a scene to about N fluid particles
DX_FACTORS = tuple(1.0 / m for m in range(8, 1, -1)) + tuple(float(k) for k in range(1, 33))
# the printed pieces must reproduce the engine to round-off: relative to the largest piece
TOLERANCE = 1e-10


# ---- shrinking a scene ---------------------------------------------------------------------------

def _fluid_count(scene: Scene, dx: float) -> int:
    """Fluid particles the scene's lattice blocks hold at spacing dx."""
    return sum(lattice_count(b.lower, b.upper, dx) for b in scene.fluid.block)


def _fits(scene: Scene, dx: float) -> bool:
    """Whether dx divides every block, container and periodic length (so that lattices line up)."""
    lengths = [hi - lo for b in scene.fluid.block for lo, hi in zip(b.lower, b.upper)]
    walls = scene.walls
    if walls is not None:
        if walls.container is not None:
            lengths += [hi - lo for lo, hi in zip(walls.container.lower, walls.container.upper)]
        lengths += [hi - lo for b in walls.block for lo, hi in zip(b.lower, b.upper)]
    lengths += [scene.domain.upper[a] - scene.domain.lower[a] for a in range(scene.dim) if scene.periodic[a]]
    return all(abs(n - round(n)) < 1e-6 for n in (length / dx for length in lengths))


def shrink(path: str | Path, particles: int = DEFAULT_PARTICLES,
           overrides: dict[str, str] | None = None) -> tuple[Scene, State]:
    """The scene at a dx (a multiple or fraction of its own) that gives about ``particles`` fluid particles.

    Spacings that divide every block and container length are preferred (the lattices of fluid and
    walls then line up as at the scene's own dx); a candidate that the scene's validation refuses
    (e.g. a periodic box shorter than two kernel supports) is skipped. An explicit
    ``discretisation.dx`` override, or a scene given as a particle file, is used as it is.
    """
    overrides = dict(overrides or {})
    if particles < 1:
        raise ValueError(f"--particles must be at least 1, got {particles}")
    base = load_scene(path, overrides)
    if "discretisation.dx" in overrides or not base.fluid.block:
        return base, _built(base)
    dx0 = base.discretisation.dx
    candidates = sorted(DX_FACTORS, key=lambda f: (not _fits(base, f * dx0),
                                                   abs(math.log(_fluid_count(base, f * dx0) / particles))))
    for factor in candidates:
        if _fluid_count(base, factor * dx0) > ReferenceEngine.MAX_PARTICLES:
            continue
        if factor == 1.0:
            scene = base
        else:
            try:
                scene = load_scene(path, {**overrides, "discretisation.dx": repr(factor * dx0)})
            except ValueError:  # SceneError: refused at this dx (periodic box too short, ...)
                continue
        try:
            state = make_state(scene)
        except ValueError:  # e.g. fluid overlapping the walls at this dx
            continue
        if state.n <= ReferenceEngine.MAX_PARTICLES:
            return scene, state
    return base, _built(base)


def _built(scene: Scene) -> State:
    """The scene's state, after the preflight (explain runs the reference engine, whatever its size)."""
    way_out = "choose a coarser discretisation.dx, or leave it out and explain picks one"
    preflight(scene, ReferenceEngine(scene), advice="explain runs the reference engine; " + way_out,
              way_out=way_out, steps=False)
    return make_state(scene)


# ---- one step, piece by piece --------------------------------------------------------------------

def _where(term: Term) -> str:
    """'reference/forces.py: pressure_lecture' for a term (its function is a partial of that one)."""
    func = term.function.func
    folder = func.__module__.removeprefix("sph.")  # sph.reference is the checkout's reference/ folder
    return f"{folder.replace('.', '/')}.py: {func.__name__}"


# ---- the lecture beside the scene's choices ---------------------------------------------------------

THE_LECTURES = "the lecture's"
NO_COUNTERPART = "no lecture counterpart"


def lecture_choices(scene: Scene) -> tuple[list[str], list[str]]:
    """(the scene's choices that are the lecture's, the others with what the lecture has instead).

    The force terms are judged by lecture_counterpart, so that the header and the terms agree."""
    disc, effects, walls, grid = scene.discretisation, scene.effects, scene.walls, scene.output.grid
    pressure = effects.pressure
    ours, others = [], []
    if disc.kernel == "gaussian":
        ours.append("kernel gaussian")
    else:
        others.append(f"kernel {disc.kernel} (the lecture's is the Gaussian)")
    if disc.formulation == "lecture":
        ours.append("formulation lecture")
    else:
        others.append(f"formulation {disc.formulation}"
                      + (" (the lecture's form is printed beside its terms)" if pressure is not None else ""))
    if effects.viscosity is not None:
        function, note = lecture_counterpart(scene, "viscosity")
        name = f"viscosity {effects.viscosity.model}"
        if function is None and note.startswith(THE_LECTURES):
            ours.append(name)
        else:
            others.append(name + (" (the lecture's mu/2 Laplacian form is printed beside it)" if function
                                  else f" ({NO_COUNTERPART}: a numerical viscosity)"))
    if disc.density != "summation":
        others.append(f"density {disc.density} (the lecture sums rho_i = sum_j m_j W_ij at every step)")
    if effects.density_diffusion is not None:
        others.append(f"density diffusion {effects.density_diffusion.model} (delta-SPH; {NO_COUNTERPART})")
    if effects.kernel_correction is not None:
        others.append(f"kernel correction {effects.kernel_correction.model} of the pressure term (L_i gradW_ij; "
                      f"the lecture's plain form is printed beside it)")
    if effects.damped_start is not None:
        others.append(f"damped start {effects.damped_start.model} until t = {effects.damped_start.duration:g} s "
                      f"({NO_COUNTERPART})")
    if effects.particle_shifting is not None:
        others.append(f"particle shifting {effects.particle_shifting.model} after each step ({NO_COUNTERPART}; "
                      f"the shift is printed with steps 4-5)")
    if scene.time.integrator == "symplectic_euler":
        ours.append("integrator symplectic_euler")
    else:
        others.append(f"integrator {scene.time.integrator} (the lecture's is symplectic_euler)")
    if walls is not None:
        others.append(f"walls {walls.model} (the lecture names no walls"
                      + (": fixed particles that take part in the sums like fluid, docs/guide.md)"
                         if walls.model == "dummy" else f"; {NO_COUNTERPART})"))
    if pressure is not None and pressure.clamp_negative:
        others.append("pressure clamped at 0 (clamp_negative: the lecture's Tait law leaves p < 0, a tension "
                      "at free surfaces)")
    if pressure is not None and pressure.gamma != 7:
        others.append(f"Tait exponent gamma = {pressure.gamma:g} (the lecture's is 7)")
    if pressure is not None and pressure.background:
        others.append(f"background pressure {pressure.background:g} Pa (the lecture's Tait law has none)")
    if grid is not None and grid.shepard:
        others.append("output grid Shepard-normalised (output.grid.shepard; the lecture's step 6 is the plain sum)")
    if any(scene.periodic):
        others.append("periodic axes " + ", ".join("xyz"[a] for a, on in enumerate(scene.periodic) if on)
                      + " (the lecture's domain is unbounded)")
    return ours, others


def lecture_counterpart(scene: Scene, term: str) -> tuple[partial | None, str]:
    """The lecture's own form of a force term (by its effect's name), as a reference/forces.py function
    to evaluate on the same particles, or None with the reason (the term is the lecture's, or it has no
    counterpart)."""
    disc, visc = scene.discretisation, scene.effects.viscosity
    if term == "gravity":
        return None, f"{THE_LECTURES} term"
    if term == "damped_start":
        return None, f"{NO_COUNTERPART}: a damping that fades out by effects.damped_start.duration"
    if term == "pressure":
        if scene.effects.kernel_correction is not None:
            return partial(forces.pressure_lecture), (f"{THE_LECTURES} averaged form with the plain gradW_ij, "
                                                      "on the same particles")
        if disc.formulation == "lecture":
            return None, f"{THE_LECTURES} term"
        return partial(forces.pressure_lecture), f"{THE_LECTURES} averaged form on the same particles"
    if visc.model == "laplacian" and disc.formulation == "lecture":
        return None, f"{THE_LECTURES} term"
    if visc.model == "artificial":
        return None, (f"{NO_COUNTERPART}: a numerical viscosity for impacts (Monaghan 1992), not the fluid's "
                      "mu Laplacian(v)")
    return (partial(forces.viscosity_laplacian, mu=visc.mu),
            f"{THE_LECTURES} mu/2 (v_j V_j - v_i V_i) lapW_ij with the same mu")


def _why_zero(scene: Scene, name: str) -> str:
    """Why every pair of a term can be zero at a particle (printed when they all are)."""
    visc = scene.effects.viscosity
    if name == "viscosity" and visc.model == "artificial":
        if not visc.alpha:
            return "alpha = 0"
        return "the artificial viscosity acts only on approaching pairs (v_ij . x_ij < 0), and none approaches"
    if name == "viscosity" and visc.model == "laplacian" and scene.discretisation.formulation == "lecture":
        return "the lecture's form needs v_j V_j to differ from v_i V_i, and here they are equal"
    if name == "viscosity":
        return "a viscous force needs a velocity difference, and i moves as its neighbours do"
    return "p_i and every p_j are 0 (clamped, or the fluid at its rest density)"


@dataclass
class Neighbour:
    """One neighbour j of particle i: geometry, kernel values, its fields and its pair contributions."""
    id: int
    wall: bool
    r: float
    W: float
    gradW: float                      # |grad_i W_ij|
    m: float
    rho: float
    p: float
    terms: dict[str, np.ndarray] = field(default_factory=dict)  # a_ij per pair term [m/s^2]


@dataclass
class Explanation:
    """Every number ``sph explain`` prints, and the checks against the engine (``checks``: name -> error)."""
    scene: Scene
    source: str
    particles: int                    # the fluid particle count asked for
    scene_dx: float
    index: int                        # position of the particle in the state arrays
    id: int
    step: int
    t: float
    dt: float
    n_fluid: int
    n_wall: int
    x: np.ndarray
    v: np.ndarray
    m: float
    neighbours: list[Neighbour]
    W0: float
    rho_sum: float
    rho_engine: float
    p_eos: float
    p_engine: float
    terms: dict[str, dict[str, np.ndarray]]   # term -> {"all"} or {"fluid", "walls"} accelerations
    term_engine: dict[str, np.ndarray]
    a_sum: np.ndarray
    a_engine: np.ndarray
    update: list[tuple[str, np.ndarray, str]]  # (equation, value, unit) as the integrator made them
    x_new: np.ndarray
    v_new: np.ndarray
    x_engine: np.ndarray
    v_engine: np.ndarray
    v_interpolated: np.ndarray
    v_shepard: np.ndarray
    shepard: float
    term_info: dict[str, tuple[str, str]] = field(default_factory=dict)  # term -> (file: function, equation)
    lecture: dict[str, tuple[np.ndarray | None, str]] = field(default_factory=dict)  # term -> (lecture's a_i, note)
    bounds: dict[str, float] = field(default_factory=dict)  # the time step's bounds by name [s]
    depth: float | None = None        # below the top of the fluid along g [m], for rho0 |g| (H - y)
    rho_state: float | None = None    # continuity density: the state's rho_i, which the EOS takes
    drho: dict[str, float] = field(default_factory=dict)  # continuity density: d rho_i/dt by part
    drho_engine: float | None = None
    shift: np.ndarray | None = None   # particle shifting: dr_i after the integrator's update
    x_moved: np.ndarray | None = None  # x_new plus the shift, wrapped on periodic axes: what the step gives
    checks: dict[str, float] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(e <= TOLERANCE for e in self.checks.values())


def _relative(a, b, floor: float = 0.0) -> float:
    """max |a - b| / max(|a|, |b|, floor): ``floor`` is the quantity's physical scale, for values that
    are zero up to round-off (the pressure of a lattice at rest is k times round-off)."""
    a, b = np.atleast_1d(np.asarray(a, float)), np.atleast_1d(np.asarray(b, float))
    scale = max(float(np.max(np.abs(a))), float(np.max(np.abs(b))), floor)
    return float(np.max(np.abs(a - b)) / scale) if scale > 0 else 0.0


def _by_id(state: State, pid: int) -> int:
    """The position in the state's arrays of the particle with id ``pid``."""
    return int(np.flatnonzero(state.id == pid)[0])


def _choose(scene: Scene, state: State, particle: int | None) -> int:
    """The id to follow: ``particle``, checked, or the fluid particle nearest the centre of the fluid."""
    if particle is None:
        fluid = np.flatnonzero(state.fluid)
        centre = state.x[fluid].mean(axis=0)
        return int(state.id[fluid[np.argmin(np.linalg.norm(state.x[fluid] - centre, axis=1))]])
    if not 0 <= particle < state.n:
        raise ValueError(f"--particle {particle}: no such particle; at dx = {scene.discretisation.dx:g} m the "
                         f"scene has {state.n} particles, ids 0 to {state.n - 1} (fluid 0 to {state.n_fluid - 1})")
    if state.is_wall[_by_id(state, particle)]:
        raise ValueError(f"--particle {particle} is a wall particle, and walls do not move; choose a fluid "
                         f"particle, id 0 to {state.n_fluid - 1}")
    return particle


def _neighbours(engine: ReferenceEngine, state: State, pairs: Pairs, fields: Fields, i: int) -> list[Neighbour]:
    """The neighbours j of particle i, nearest first, each with the pair's contribution to every pair
    term: the engine's step 3 called on the single pair (i, j)."""
    mine = np.flatnonzero(pairs.i == i)
    pair_terms = [term.name for term in engine.terms if term.pairwise]
    out = []
    for k in mine[np.argsort(pairs.r[mine], kind="stable")]:
        j = int(pairs.j[k])
        a_ij = engine.accelerations(pairs.subset(np.array([k])), fields)
        out.append(Neighbour(id=int(state.id[j]), wall=bool(state.is_wall[j]), r=float(pairs.r[k]),
                             W=float(pairs.W[k]), gradW=float(np.linalg.norm(pairs.gradW[k])),
                             m=float(state.m[j]), rho=float(fields.rho[j]), p=float(fields.p[j]),
                             terms={name: a_ij[name][i] for name in pair_terms}))
    return out


def _terms_by_kind(engine: ReferenceEngine, state: State, pairs: Pairs, fields: Fields,
                   i: int) -> dict[str, dict[str, np.ndarray]]:
    """Each force term at particle i: a body force whole, the pair terms from fluid and from wall
    neighbours (the engine's step 3 called on all pairs, and on the pairs of i with each kind)."""
    mine = pairs.i == i
    whole = engine.accelerations(pairs, fields)
    parts = {part: engine.accelerations(pairs.subset(mine & kind), fields)
             for part, kind in (("fluid", ~state.is_wall[pairs.j]), ("walls", state.is_wall[pairs.j]))
             if np.any(mine & kind)}
    return {term.name: ({part: a[term.name][i] for part, a in parts.items()} if term.pairwise
                        else {"all": whole[term.name][i]})
            for term in engine.terms}


def _traced_step(engine: ReferenceEngine, state: State, dt: float, pid: int):
    """Steps 4-5: the scene's integrator (reference/integrate.py) run on a copy of the state, with every
    update it makes at particle ``pid``: ([(equation, value, unit)], x_new, v_new), x_new and v_new
    being its last position and velocity update, then the scene's shift dr_i (or None) and x_i after it
    (wrapped by the engine: a shift may carry the particle across a periodic face)."""
    traced = state.copy()
    k = _by_id(traced, pid)
    update: list[tuple[str, np.ndarray, str]] = []
    engine.integrator(traced, dt, engine.acceleration, engine.density_rate if engine.continuity else None, engine.wrap,
                      engine.book, lambda equation, values, unit: update.append((equation, values[k].copy(), unit)))
    last = {unit: value for _, value, unit in update}
    if "m" not in last or "m/s" not in last:
        raise ValueError(f"sph explain cannot take the integrator {engine.scene.time.integrator!r} apart: "
                         "reference/integrate.py does not trace its position and velocity updates "
                         "(trace(equation, values, unit) after each)")
    if engine.scene.effects.particle_shifting is None:
        return update, last["m"], last["m/s"], None, last["m"]
    shift = engine.step_shift(traced, dt)[k]
    return update, last["m"], last["m/s"], shift, engine.wrap((last["m"] + shift)[None, :])[0]


def _density_rate_parts(engine: ReferenceEngine, state: State, pairs: Pairs, rho: np.ndarray, i: int
                        ) -> dict[str, float]:
    """d rho_i/dt of continuity density, as the engine's density_rate gives it on i's pairs: the
    continuity part (the rate without the scene's diffusion) and the diffusion's."""
    mine = pairs.subset(pairs.i == i)
    total = float(engine.pair_density_rate(mine, state, rho)[i])
    diffusion = engine.scene.effects.density_diffusion
    if diffusion is None:
        return {"continuity": total}
    plain = ReferenceEngine(with_changes(engine.scene, effects=replace(engine.scene.effects, density_diffusion=None)))
    continuity = float(plain.pair_density_rate(mine, state, rho)[i])
    return {"continuity": continuity, f"diffusion ({diffusion.model})": total - continuity}


def _lecture_value(scene: Scene, term: Term, pairs: Pairs, fields: Fields, i: int) -> tuple[np.ndarray | None, str]:
    """The lecture's form of ``term`` at particle i on the same pairs and fields, and what it is."""
    function, note = lecture_counterpart(scene, term.name)
    return (None if function is None else function(pairs, fields)[i]), note


def _depth(scene: Scene, state: State, i: int) -> float | None:
    """How far particle i lies below the top of the fluid along gravity [m]: the highest fluid
    particle plus dx/2 (where its lattice cell ends); None without gravity, or where gravity has a
    part along a periodic axis (a body force driving a flow, as in Poiseuille: no column to stand)."""
    g = scene.effects.gravity
    if g is None or not np.any(g.g) or any(p and c for p, c in zip(scene.periodic, g.g)):
        return None
    up = -np.asarray(g.g, float) / np.linalg.norm(g.g)
    height = state.x[state.fluid] @ up
    return float(height.max() + 0.5 * scene.discretisation.dx - state.x[i] @ up)


def _checks(e: Explanation, ev, pair_terms: list[str]) -> dict[str, float]:
    """Every printed piece against the engine, relative to the quantity's physical scale."""
    s = e.scene
    g = s.effects.gravity
    a_scale = max(float(np.linalg.norm(g.g)) if g is not None else 0.0,
                  s.k / (s.fluid.rho0 * s.discretisation.h))  # the body or the pressure acceleration
    size = float(np.max(np.array(s.domain.upper) - np.array(s.domain.lower)))
    i = e.index
    density = ({"density: m_i W(0) + sum_j m_j W_ij vs engine": _relative(e.rho_sum, ev.rho[i], s.fluid.rho0)}
               if e.rho_state is None else
               {"density: the state's rho_i vs engine": _relative(e.rho_state, ev.rho[i], s.fluid.rho0),
                "d rho/dt: sum of the parts vs engine": _relative(sum(e.drho.values()), ev.drho[i],
                                                                   s.fluid.rho0 * s.c0 / s.discretisation.h)})
    checks = {
        **density,
        "pressure: EOS of that density vs engine": _relative(e.p_eos, ev.p[i], s.k),
        "terms: sum of the pieces vs engine's a_i": _relative(e.a_sum, ev.a[i], a_scale),
        "velocity update vs engine's step": _relative(e.v_new, e.v_engine, e.dt * a_scale),
        "position update vs engine's step": _relative(e.x_moved, e.x_engine, size),
    }
    for name, parts in e.terms.items():
        checks[f"{name}: fluid + wall parts vs engine's term"] = _relative(sum(parts.values()),
                                                                         ev.terms[name][i], a_scale)
    for name in pair_terms:
        total = sum((nb.terms[name] for nb in e.neighbours), np.zeros(s.dim))
        checks[f"{name}: sum over the pairs vs engine's term"] = _relative(total, ev.terms[name][i], a_scale)
    return checks


def explain(path: str | Path, particles: int = DEFAULT_PARTICLES, step: int = 0, particle: int | None = None,
            overrides: dict[str, str] | None = None) -> Explanation:
    """Run the shrunk scene ``step`` steps on the reference engine and take the next step apart."""

    if step < 0:
        raise ValueError(f"--step must be >= 0, got {step}")
    scene, state = shrink(path, particles, overrides)
    check_fixed_dt(scene, state.v)
    engine = ReferenceEngine(scene)
    engine.check_size(state.n)
    pid = _choose(scene, state, particle)
    for _ in range(step):
        engine.step(state, time_step(scene, state))
        if not (np.all(np.isfinite(state.x)) and np.all(np.isfinite(state.v))):
            raise RunDiverged(f"{scene.scene.name}: the state is not finite after step {state.step} "
                              "(dt too large, c0 too low, or a broken formula)")
    dt = time_step(scene, state)
    i = _by_id(state, pid)

    pairs = engine.find_pairs(state)                                             # steps 1-3, all particles,
    rho, p = engine.density_and_pressure(pairs, state)                           # the engine's own steps
    rho, p, v = engine.walls(pairs, state, rho, p)
    fields = engine.fields(pairs, state, rho, p, v)
    ev = engine.evaluate(state)                                                  # what the pieces must give
    neighbours = _neighbours(engine, state, pairs, fields, i)
    W0 = float(engine.kernel.W(np.zeros(1))[0])
    rho_sum = state.m[i] * W0 + sum(nb.m * nb.W for nb in neighbours)            # step 1 by hand
    rho_state, drho = None, {}
    if engine.continuity:                                                        # or the state's, and its rate
        rho_state = float(state.rho[i])
        drho = _density_rate_parts(engine, state, pairs, rho, i)
    pressure = scene.effects.pressure
    p_eos = 0.0 if pressure is None else float(tait_pressure(                    # step 2
        np.array([rho_sum if rho_state is None else rho_state]), scene.fluid.rho0, scene.k, pressure.gamma,
        pressure.background, pressure.clamp_negative)[0])
    terms = _terms_by_kind(engine, state, pairs, fields, i)                      # step 3
    a_sum = sum((piece for parts in terms.values() for piece in parts.values()), np.zeros(scene.dim))

    update, x_new, v_new, shift, x_moved = _traced_step(engine, state, dt, pid)           # steps 4-5
    after = state.copy()                                                         # and the engine's step
    engine.step(after, dt)
    k = _by_id(after, pid)
    point = after.x[k][None, :]                                                  # step 6
    raw = engine.interpolate(after, point, shepard=False)
    shepard = engine.interpolate(after, point, shepard=True)

    e = Explanation(
        scene=scene, source=str(path), particles=particles,
        scene_dx=load_scene(path, overrides).discretisation.dx, index=i, id=pid, step=state.step, t=state.t,
        dt=dt, n_fluid=state.n_fluid, n_wall=state.n - state.n_fluid, x=state.x[i].copy(),
        v=state.v[i].copy(), m=float(state.m[i]), neighbours=neighbours, W0=W0, rho_sum=float(rho_sum),
        rho_engine=float(ev.rho[i]), p_eos=p_eos, p_engine=float(ev.p[i]), terms=terms,
        term_engine={name: ev.terms[name][i] for name in ev.terms}, a_sum=a_sum, a_engine=ev.a[i].copy(),
        update=update, x_new=x_new, v_new=v_new, x_engine=after.x[k].copy(),
        v_engine=after.v[k].copy(), v_interpolated=raw["velocity"][0], v_shepard=shepard["velocity"][0],
        shepard=float(raw["shepard"][0]),
        term_info={term.name: (_where(term), term.formula) for term in engine.terms},
        lecture={term.name: _lecture_value(scene, term, pairs, fields, i) for term in engine.terms},
        bounds=dt_bounds(scene, *step_maxima(scene, state)), depth=_depth(scene, state, i),
        rho_state=rho_state, drho=drho, drho_engine=None if ev.drho is None else float(ev.drho[i]), shift=shift,
        x_moved=x_moved)
    e.checks = _checks(e, ev, [term.name for term in engine.terms if term.pairwise])
    return e


# ---- printing ------------------------------------------------------------------------------------

def _vec(v: np.ndarray, digits: int = 6) -> str:
    """(+1.5, -9.81): a vector's components with their signs (negative zeros printed as +0)."""
    return "(" + ", ".join(f"{c + 0.0:+.{digits}g}" for c in np.asarray(v, float)) + ")"


def _dt_reason(s: Scene, e: Explanation) -> str:
    """Where this step's dt comes from: the fixed time.dt against the bound, or cfl x the active bound."""
    if not e.bounds:
        return "fixed (time.dt)"
    active = min(e.bounds, key=e.bounds.get)
    listed = ", ".join(f"{name} {value:.4g} s" for name, value in e.bounds.items())
    if not isinstance(s.time.dt, str):
        return f"fixed (time.dt), {e.dt / e.bounds[active]:.3g} of the stability bound ({listed}; sph/core/timestep.py)"
    return (f"auto: cfl {s.time.cfl:g} x the {active} bound, the smallest of {listed} "
            f"(sph/core/timestep.py: stable_dt)")


def render(e: Explanation) -> str:
    """The explanation as text: the lecture's six steps, with equations, functions, numbers and units."""
    s, d = e.scene, e.scene.dim
    disc, fluid = s.discretisation, s.fluid
    mass_unit = {1: "kg/m^2", 2: "kg/m", 3: "kg"}[d]
    lines: list[str] = []
    add = lines.append
    shrunk = (f" (the scene's own dx is {e.scene_dx:g} m; changed for about {e.particles} fluid particles)"
              if not math.isclose(e.scene_dx, disc.dx) else "")
    add(f"sph explain {e.source}: one time step of the reference engine, lecture section 14.3")
    add(f"  scene {s.scene.name}, {d}-D, dx = {disc.dx:g} m{shrunk}")
    add(f"  h = {disc.h_over_dx:g} dx = {disc.h:.6g} m, kernel {disc.kernel} (support {disc.support:.6g} m), "
        f"formulation {disc.formulation}, integrator {s.time.integrator}")
    walls = f"; walls: {s.walls.model}" if s.walls is not None else ""
    add(f"  {e.n_fluid} fluid + {e.n_wall} wall particles; effects: {', '.join(s.effects.active) or 'none'}{walls}")
    ours, others = lecture_choices(s)
    add("  the lecture's choices: " + (", ".join(ours) or "none"))
    add("  not the lecture's: " + (", ".join(others) or "none"))
    if s.effects.pressure is not None:
        add(f"  EOS: rho0 = {fluid.rho0:g} kg/m^3, c0 = {s.c0:.6g} m/s, gamma = {s.effects.pressure.gamma:g}, "
            f"k = rho0 c0^2 / gamma = {s.k:.6g} Pa")
    add(f"  units: SI; in {d}-D masses are {mass_unit}" + (" (per unit depth), densities kg/m^3 as in the scene"
                                                         if d < 3 else ", densities kg/m^3"))
    add(f"  state after {e.step} steps: t = {e.t:.6g} s; this step dt = {e.dt:.6g} s, " + _dt_reason(s, e))
    add(f"  particle i = id {e.id}: x_i = {_vec(e.x, 10)} m, v_i = {_vec(e.v)} m/s, m_i = {e.m:.6g} {mass_unit}")
    add("")

    if e.rho_state is not None:
        add("Step 1  density by the continuity equation (discretisation.density = \"continuity\", not the "
            "lecture's): the state carries rho_i, the integrator advances it by d rho_i/dt   "
            "[reference/density.py: continuity_rate]")
        add(f"  rho_i = {e.rho_state:.10g} kg/m^3 (the state's; engine: {e.rho_engine:.10g}; rho_i/rho0 - 1 = "
            f"{e.rho_state / fluid.rho0 - 1:+.4g}); the lecture's sum below would give {e.rho_sum:.10g}")
        add("  d rho_i/dt = sum_j m_j v_ij . gradW_ij" + (" + delta h c0 sum_j psi_ij . gradW_ij V_j (fluid j)"
                                                         if s.effects.density_diffusion else "") + ":")
        for part, value in e.drho.items():
            add(f"      {part:28} {value:+.6g} kg/m^3/s")
        add(f"      {'engine: ReferenceEngine.evaluate':28} {e.drho_engine:+.6g} kg/m^3/s")
    add("Step 1  density  rho_i = sum_j m_j W(|x_i - x_j|), self term included   "
        "[reference/density.py: summation_density]" + ("  (for comparison)" if e.rho_state is not None else ""))
    add(f"  {len(e.neighbours)} neighbours within the support {disc.support:.6g} m "
        f"(reference/pairs.py: Pairs), nearest first:")
    add(f"  {'j':>6} {'kind':5} {'r_ij [m]':>11} {'q=r/h':>7} {'W_ij [1/m^' + str(d) + ']':>14} "
        f"{'|gradW_ij| [1/m^' + str(d + 1) + ']':>20} {'m_j W_ij [kg/m^3]':>18} {'rho_j [kg/m^3]':>15} "
        f"{'p_j [Pa]':>11}")
    for nb in e.neighbours:
        add(f"  {nb.id:>6} {'wall' if nb.wall else 'fluid':5} {nb.r:11.5g} {nb.r / disc.h:7.4f} {nb.W:14.6g} "
            f"{nb.gradW:20.6g} {nb.m * nb.W:18.6g} {nb.rho:15.6g} {nb.p:11.5g}")
    by_kind = {kind: sum(nb.m * nb.W for nb in e.neighbours if nb.wall == (kind == "wall")) for kind in ("fluid", "wall")}
    add(f"  sum_j m_j W_ij over the neighbours = {sum(by_kind.values()):.6g} kg/m^3 "
        f"(fluid {by_kind['fluid']:.6g}, wall {by_kind['wall']:.6g})")
    add(f"  self term m_i W(0) = {e.m:.6g} x {e.W0:.6g} = {e.m * e.W0:.6g} kg/m^3")
    engine_rho = f"engine: {e.rho_engine:.10g}; " if e.rho_state is None else ""
    add(f"  rho_i = {e.m * e.W0:.6g} + {sum(by_kind.values()):.6g} = {e.rho_sum:.10g} kg/m^3   ({engine_rho}"
        f"rho_i/rho0 - 1 = {e.rho_sum / fluid.rho0 - 1:+.4g})")
    if s.walls is not None and s.walls.model == "adami" and any(nb.wall for nb in e.neighbours):
        add("  (wall rho_j, p_j above are the Adami values the force terms use: reference/walls.py: adami_model)")
    add("")

    pressure = s.effects.pressure
    add("Step 2  pressure  p_i = k ((rho_i/rho0)^gamma - 1) + p_background   [reference/eos.py: tait_pressure]")
    if pressure is None:
        add("  the scene has no [effects.pressure]: p = 0 and no pressure term")
    else:
        rho_i = e.rho_sum if e.rho_state is None else e.rho_state
        ratio = (rho_i / fluid.rho0) ** pressure.gamma - 1.0
        add(f"  p_i = {s.k:.6g} Pa x ({rho_i / fluid.rho0:.10g}^{pressure.gamma:g} - 1) "
            f"+ {pressure.background:g} Pa = {s.k * ratio + pressure.background:.6g} Pa"
            + (" -> clamped to 0 (clamp_negative)" if pressure.clamp_negative and ratio < 0 else ""))
        add(f"  (engine: {e.p_engine:.6g} Pa)")
        if e.depth is not None:
            g = float(np.linalg.norm(s.effects.gravity.g))
            still = fluid.rho0 * g * e.depth
            add(f"  a column of that depth at rest: rho0 |g| (H - y_i) = {fluid.rho0:g} x {g:g} x {e.depth:.6g} = "
                f"{still:.6g} Pa (H: the highest fluid particle + dx/2, along -g)"
                + (f"; p_i is {e.p_engine / still:.4g} of it" if still > 0 else ""))
            if disc.formulation == "lecture":
                add("  (the lecture formulation's averaged pressure force is half the gradient's, so its column "
                    "stands at about twice this: docs/guide.md, the averaging)")
    add("")

    add("Step 3  forces, as accelerations a_i = f_i / rho_i [m/s^2] (slip 1: the lecture's f_i are force "
        "densities, so the harness divides by rho_i where the lecture's step 4 writes m_i)")
    add("  terms from the scene's effects [reference/engine.py: force_terms]:")
    for name, parts in e.terms.items():
        where, formula = e.term_info[name]
        add(f"  {name:9} [{where}]  {formula}")
        for part, value in parts.items():
            count = sum(1 for nb in e.neighbours if nb.wall == (part == "walls"))
            label = {"all": "a_i", "fluid": f"from {count} fluid neighbours",
                     "walls": f"from {count} wall neighbours"}[part]
            add(f"      {label:28} {_vec(value)} m/s^2")
        add(f"      {'term total':28} {_vec(e.term_engine[name])} m/s^2"
            + (f"   (force density rho_i a_i = {_vec(e.rho_engine * e.term_engine[name])} N/m^3)"
               if "all" not in parts else ""))  # a body force's density rho_i g says nothing new
        value, note = e.lecture[name]
        add(f"      {THE_LECTURES + ' form':28} {_vec(value)} m/s^2   ({note})" if value is not None
            else f"      ({note})")
    if not e.terms:
        add("  the scene names no effect: a_i = 0")
    add(f"  {'sum of the pieces':34} {_vec(e.a_sum)} m/s^2")
    add(f"  {'engine: ReferenceEngine.evaluate':34} {_vec(e.a_engine)} m/s^2   "
        f"(difference {np.max(np.abs(e.a_sum - e.a_engine)):.2g} m/s^2)")
    pair_names = [name for name, parts in e.terms.items() if "all" not in parts]
    if pair_names:
        add("  pair by pair, a_ij: the term called on the single pair (i, j) [m/s^2]:")
        add(f"  {'j':>6} {'kind':5} " + " ".join(f"{name:>{14 * d}}" for name in pair_names))
        for nb in e.neighbours:
            add(f"  {nb.id:>6} {'wall' if nb.wall else 'fluid':5} "
                + " ".join(f"{_vec(nb.terms[name]):>{14 * d}}" for name in pair_names))
        for name in pair_names:
            if e.neighbours and all(not np.any(nb.terms[name]) for nb in e.neighbours):
                add(f"  ({name}: every pair is zero here: {_why_zero(s, name)})")
    add("")

    add(f"Steps 4-5  velocity and position   [reference/integrate.py: {s.time.integrator}]")
    for equation, value, unit in e.update:
        shown = _vec(value, 10 if unit == "m" else 6) if np.ndim(value) else f"{float(value):.10g}"
        add(f"  {equation:48} = {shown} {unit}")
    if e.shift is not None:
        add(f"  {'dr_i = -C h U dt phi_i sum_j w_ij V_j gradW_ij':48} = {_vec(e.shift, 10)} m   (particle "
            f"shifting, w_ij = 1 + R (W_ij/W(dx))^n; reference/shifting.py: shift_sun2017; not the lecture's)")
    add(f"  engine: ReferenceEngine.step:  v = {_vec(e.v_engine)} m/s, x = {_vec(e.x_engine, 10)} m")
    moved = e.x_engine - e.x
    add(f"  displacement x^(n+1) - x^n = {_vec(moved)} m  ({np.linalg.norm(moved) / disc.dx:.3g} dx)")
    add("")

    add("Step 6  velocity field at x_i^(n+1): v(x) = sum_j v_j (m_j/rho_j) W(|x - x_j|), fluid j   "
        "[reference/interpolate.py: interpolate]")
    add(f"  sum_j v_j V_j W = {_vec(e.v_interpolated)} m/s; sum_j V_j W = {e.shepard:.6g}; "
        f"with Shepard's normalisation {_vec(e.v_shepard)} m/s")
    add(f"  (the particle's own v_i^(n+1) = {_vec(e.v_engine)} m/s)")
    add("")

    add("Checks against the engine (relative difference, must be <= 1e-10):")
    for name, err in e.checks.items():
        add(f"  {'ok  ' if err <= TOLERANCE else 'FAIL'} {name}: {err:.2g}")
    return "\n".join(lines)


# ---- the command ---------------------------------------------------------------------------------

def cmd_explain(args: argparse.Namespace) -> int:
    """``sph explain SCENE [--particles N] [--step K] [--particle ID] [--set KEY=VALUE ...]``."""
    e = explain(args.scene, particles=args.particles, step=args.step, particle=args.particle,
                overrides=options.overrides(args))
    print(render(e))
    return 0 if e.passed else 1


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``sph explain`` on the CLI's subparsers."""
    p = sub.add_parser("explain", help="one time step of a tiny scene, step by step in the lecture's notation",
                       description="Shrink a scene to about N fluid particles, run the reference engine K steps, "
                                   "then print the next step for one particle: neighbours, density, pressure, "
                                   "each force term, the velocity and position update, the interpolated velocity "
                                   "(lecture section 14.3, steps 1-6; docs/guide.md).")
    p.add_argument("scene", help="a scene file (TOML), e.g. scenes/lecture_2d.toml")
    p.add_argument("--particles", type=options.whole(1, 10**6), default=DEFAULT_PARTICLES, metavar="N",
                   help=f"about N fluid particles, by a coarser (or finer) dx (default {DEFAULT_PARTICLES})")
    p.add_argument("--step", type=options.whole(0, 10**6), default=0, metavar="K",
                   help="advance K steps first, then explain step K -> K+1 (default 0)")
    p.add_argument("--particle", type=options.whole(0), default=None, metavar="ID",
                   help="the particle to follow (default: the fluid particle nearest the fluid's centre)")
    options.add_overrides(p, " (an explicit discretisation.dx is kept as given)")
    p.set_defaults(func=cmd_explain)
