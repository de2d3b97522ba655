"""The watchdog: a cheap check after every step, and a diagnosis when it fails (docs/architecture.md, outputs).

Weakly compressible SPH is designed for Mach <= 0.1 and density variations of a few per cent.
A state far outside that is no longer physics, so the run stops at once and says why, rather
than writing garbage:

- non-finite positions or velocities;
- a fluid particle outside a closed container's walls (beyond their outer layer, on an axis that is
  not periodic): it can only have got there through them (found when a 3-D dam break with dummy walls
  at 5 particles across ran to its end with particles metres outside the tank). Fluid that leaves an
  open tank or a scene without a container is free to go;
- max |v| > SPEED_LIMIT c0 (Mach 1, ten times the design Mach number: the EOS no longer keeps the
  density near rho0, and at 10 c0, the first choice, a dam break at 12 times its stable dt ran on
  at Mach 2.8 for 100 steps without tripping it);
- max rho/rho0 > DENSITY_LIMIT over the fluid (twice the rest density: Tait pressure 127 k at
  gamma = 7; a constructed start such as a few coincident particles may reach 1.5 and recover);
- an ``auto`` time step that collapsed below DT_COLLAPSE times the first one (the force bound exploded).

``likely_cause`` compares the last good state with the failure: a fixed dt above the stability
bound, a fluid particle inside a wall (penetration), particles stacked on one another, a flow that had already left weak
compressibility (c0 too low), or none of these (a too large cfl or a broken formula).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from sph.core.scene import Scene
from sph.core.state import State, wall_layers
from sph.core.timestep import stable_dt

SPEED_LIMIT = 1.0      # in units of c0
DENSITY_LIMIT = 2.0    # max rho / rho0 over the fluid
DT_COLLAPSE = 1e-4     # auto dt against the first step
MACH_WEAK = 0.1        # the design Mach number of weak compressibility
CROWDED = 0.1          # fluid particles closer than this many dx are stacked, not flowing
LEAKED = "a fluid particle went through the container's walls"  # the problem, as likely_cause knows it


@dataclass
class Failure:
    """What the watchdog found: the problem, the worst particle (by id) and, later, the likely cause."""
    step: int
    t: float
    problem: str
    particle: int | None = None      # id of the worst offending particle
    position: tuple[float, ...] = ()
    offenders: int = 0               # how many particles break the same bound
    cause: str = ""

    def message(self, name: str) -> str:
        where = (f"; first offending particle id {self.particle} at x = ({', '.join(f'{c:.4g}' for c in self.position)})"
                 f"{f' (of {self.offenders})' if self.offenders > 1 else ''}" if self.particle is not None else "")
        return (f"{name}: the run diverged at step {self.step}, t = {self.t:.6g} s: {self.problem}{where}. "
                f"Likely cause: {self.cause or 'unknown'}")

    def as_dict(self) -> dict:
        return {"step": self.step, "t": self.t, "problem": self.problem, "particle": self.particle,
                "position": list(self.position), "offenders": self.offenders, "cause": self.cause}


def squared_speeds(v: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", v, v)


def check_time_step(state: State, dt: float, dt_first: float) -> Failure | None:
    """Before a step: has the auto time step collapsed?"""
    if dt < DT_COLLAPSE * dt_first:
        return Failure(state.step, state.t, f"the auto time step collapsed to {dt:.3g} s "
                       f"(first step {dt_first:.3g} s)")
    return None


class Extremes(NamedTuple):
    """What one pass over a state finds: whether every x and v is finite, and over the fluid the
    lowest and highest coordinate per axis, max |v|, max |a| (0 without a) and max rho (0 without)."""
    finite: bool
    low: tuple[float, ...]
    high: tuple[float, ...]
    v_max: float
    a_max: float
    rho_max: float


def _compile_extremes(dim: int):
    """The one pass behind ``extremes`` for states of ``dim`` dimensions, compiled (the dimension is a
    constant of the loop: a loop over a run-time d ran at half the speed). Each particle's coordinates
    are held as scalars; the sum of x * 0 over the components is NaN exactly where one is not finite
    (each product first: a sum of large finite coordinates could overflow); a NaN in |a|^2 or rho stays
    the maximum once met.

    ``bounds`` holds the watchdog's: the walls' outer layer per axis (lower, upper; +-inf where none),
    SPEED_LIMIT c0 and DENSITY_LIMIT rho0 (not checked without rho). The pass says whether the state
    passes them and whether it is finite, and writes the fluid's lowest and highest coordinates, max |v|,
    max |a| and max rho into ``out`` (9). While it reads the state it also copies x, v, a and the state's
    own rho into ``keep_*`` (empty arrays: no copy), the watchdog's spare copy, which becomes the last good
    state if the state passes: the copy costs the loop its stores only.

    The pass keeps the GIL (no ``nogil``): it takes microseconds, and releasing and taking back the GIL
    around it (the writer thread may run in between) cost the hydrostatic column about a point of its
    driver's share (10.0 -> 9.1 %, nine runs of each, alternating processes)."""
    import numba  # heavy: loaded (and the pass compiled or read from its cache) at the first check, not with the driver
    D = dim

    def extremes_pass(x, v, a, rho, is_wall, bounds, out, keep_x, keep_v, keep_a, state_rho, keep_rho):
        poison = 0.0
        l0 = l1 = l2 = np.inf
        h0 = h1 = h2 = -np.inf
        v2 = a2 = rho_max = 0.0
        has_a, has_rho = len(a) > 0, len(rho) > 0
        copy, copy_a, copy_rho = len(keep_x) > 0, len(keep_a) > 0, len(keep_rho) > 0
        for i in range(len(x)):
            x0, u0 = x[i, 0], v[i, 0]
            x1, u1 = (x[i, 1], v[i, 1]) if D > 1 else (0.0, 0.0)
            x2, u2 = (x[i, 2], v[i, 2]) if D > 2 else (0.0, 0.0)
            poison += x0 * 0.0 + x1 * 0.0 + x2 * 0.0 + u0 * 0.0 + u1 * 0.0 + u2 * 0.0
            s = 0.0
            if has_a:
                for k in range(D):
                    s += a[i, k] * a[i, k]
            if copy:
                for k in range(D):
                    keep_x[i, k], keep_v[i, k] = x[i, k], v[i, k]
                if copy_a:
                    for k in range(D):
                        keep_a[i, k] = a[i, k]
                if copy_rho:
                    keep_rho[i] = state_rho[i]
            if is_wall[i]:
                continue
            l0, h0 = min(l0, x0), max(h0, x0)
            l1, h1 = min(l1, x1), max(h1, x1)
            l2, h2 = min(l2, x2), max(h2, x2)
            v2 = max(v2, u0 * u0 + u1 * u1 + u2 * u2)
            if s > a2 or s != s:
                a2 = s
            if has_rho and (rho[i] > rho_max or rho[i] != rho[i]):
                rho_max = rho[i]
        v_max, a_max = math.sqrt(v2), math.sqrt(a2)
        out[0], out[1], out[2], out[3], out[4], out[5] = l0, l1, l2, h0, h1, h2
        out[6], out[7], out[8] = v_max, a_max, rho_max
        finite = poison == 0.0
        passed = (finite and l0 >= bounds[0] and l1 >= bounds[1] and l2 >= bounds[2] and h0 <= bounds[3]
                  and h1 <= bounds[4] and h2 <= bounds[5] and v_max <= bounds[6]
                  and (not has_rho or rho_max <= bounds[7]))
        return passed, finite

    return numba.njit(cache=True)(extremes_pass)


compiled_extremes = lru_cache(maxsize=None)(_compile_extremes)  # one build per dimension

NO_BOUNDS = np.array([-np.inf] * 3 + [np.inf] * 5)
NONE = np.empty(0)
NONE_2D = np.empty((0, 3))


def extremes(state: State, rho: np.ndarray | None = None, bounds: np.ndarray = NO_BOUNDS) -> tuple[bool, Extremes]:
    """One compiled pass over the state for everything the watchdog and the time step bound
    need (a dozen NumPy reductions cost a 1 000-particle dam break a quarter of its engine time):
    whether the state passes ``bounds``, and the extremes (``_compile_extremes``)."""
    out = np.empty(9)
    passed, finite = _run_pass(state, rho, bounds, out, None)
    return passed, _extremes_of(finite, out, state.dim)


def _run_pass(state: State, rho: np.ndarray | None, bounds: np.ndarray, out: np.ndarray,
              into: State | None) -> tuple[bool, bool]:
    """(passed, finite) of the compiled pass, its extremes in ``out``; the state copied into ``into``
    (a state of the same shapes) unless None."""
    a = state.a if state.a is not None else NONE_2D
    rho = rho if rho is not None else NONE
    if into is None:
        return compiled_extremes(state.dim)(state.x, state.v, a, rho, state.is_wall, bounds, out,
                                            NONE_2D, NONE_2D, NONE_2D, NONE, NONE)
    return compiled_extremes(state.dim)(state.x, state.v, a, rho, state.is_wall, bounds, out, into.x, into.v,
                                        into.a if into.a is not None else NONE_2D, state.rho if state.rho is not None
                                        else NONE, into.rho if into.rho is not None else NONE)


def _extremes_of(finite: bool, out: np.ndarray, d: int) -> Extremes:
    """The pass's ``out`` as Extremes of a d-dimensional state."""
    return Extremes(bool(finite), tuple(out[:d].tolist()), tuple(out[3:3 + d].tolist()), float(out[6]),
                    float(out[7]), float(out[8]))


class Kept:
    """The last good state, and a spare of the same shapes that the watchdog's pass copies the state
    being checked into; when that state passes, the two change places (no copy of their own). They
    share one copy of m, is_wall and id: a step never writes into those (the fast engine's re-sort
    replaces them), so they are copied again only when the state holds new ones."""

    def __init__(self, state: State):
        self.state = state.copy()
        self.spare = replace(self.state, **{k: getattr(self.state, k).copy() for k in ("x", "v", "a", "rho")
                                           if getattr(self.state, k) is not None})
        self.sources = (state.m, state.is_wall, state.id)

    def fits(self, state: State) -> bool:
        """Has the copy the state's shapes (the same arrays present)?"""
        kept = self.state
        return (kept.x.shape == state.x.shape and (kept.a is None) == (state.a is None)
                and (kept.rho is None) == (state.rho is None))

    def swap(self, state: State) -> None:
        """The spare, which holds ``state``'s x, v, a and rho, becomes the last good state."""
        self.state, self.spare = self.spare, self.state
        into = self.state
        m, is_wall, ids = self.sources
        if state.m is not m or state.is_wall is not is_wall or state.id is not ids:
            np.copyto(into.m, state.m)
            np.copyto(into.is_wall, state.is_wall)
            np.copyto(into.id, state.id)
            self.sources = (state.m, state.is_wall, state.id)
        into.t, into.step = state.t, state.step


class Watchdog:
    """The after-step checks of one scene, with their bounds worked out once (they run every step),
    and the last good state, the one before the step being taken, for the diagnosis.

    ``check(state, rho)`` returns a Failure or None; ``rho`` is the density of the step's last force
    evaluation, in the state's order (or None): for leapfrog that is the new state's, for the Euler
    schemes the step's start (one step behind). Only on failure is the offending particle looked up.
    ``maxima`` keeps (max |v|, max |a|) of the state last checked, for the next time step.

    ``good`` is a copy of the last state that passed (or was given to ``keep``): the check's pass copies
    the state into a spare as it reads it, and the spare becomes ``good`` only if the state passes, so
    a state that fails never overwrites it (``Kept``). On a 1 000-particle scene, where the run
    driver's fixed costs per step count most, this cut the check's time by a third or more."""

    def __init__(self, scene: Scene):
        self.scene = scene
        self.speed_limit = SPEED_LIMIT * scene.c0 if scene.c0 > 0 else math.inf
        self.rho_limit = DENSITY_LIMIT * scene.fluid.rho0 if scene.effects.pressure is not None else math.inf
        box = scene.walls.container if scene.walls is not None else None
        self.walls: list[tuple[int, float, float]] = []  # (axis, lower, upper) of the walls' outer layer
        if box is not None and not box.open:
            thick = wall_layers(scene) * scene.discretisation.dx
            self.walls = [(a, lo - thick, hi + thick) for a, (lo, hi, periodic)
                          in enumerate(zip(box.lower, box.upper, scene.periodic)) if not periodic]
        self.maxima: tuple[float, float] | None = None
        self._good: Kept | None = None
        lower, upper = [-math.inf] * 3, [math.inf] * 3
        for a, lo, hi in self.walls:
            lower[a], upper[a] = lo, hi
        self._bounds = np.array(lower + upper + [self.speed_limit, self.rho_limit])  # extremes' bounds
        self._out = np.empty(9)  # the pass's extremes

    @property
    def good(self) -> State | None:
        """The last state that passed the check, or was given to ``keep``."""
        return self._good.state if self._good is not None else None

    def keep(self, state: State) -> None:
        """Take ``state`` as the last good one (a copy): a state that passed, or a run's start."""
        if self._good is None or not self._good.fits(state):
            self._good = Kept(state)
        _run_pass(state, None, NO_BOUNDS, self._out, self._good.spare)  # the copy (this also loads the pass)
        self._good.swap(state)

    def check(self, state: State, rho: np.ndarray | None, keep: bool = True) -> Failure | None:
        """The checks on the state after a step; with ``keep`` a state that passes becomes ``good``.
        The pass itself says whether the state passes, and copies it into the spare as it reads it;
        only a state that does not pass is judged in Python."""
        kept = self._good if keep and self._good is not None and self._good.fits(state) else None
        out = self._out
        passed, finite = _run_pass(state, rho, self._bounds, out, kept.spare if kept is not None else None)
        self.maxima = float(out[6]), float(out[7])
        if not passed:
            failure = self._verdict(state, rho, _extremes_of(finite, out, state.dim))
            if failure is not None:
                return failure
        if kept is not None:
            kept.swap(state)
        elif keep:
            self.keep(state)
        return None

    def _verdict(self, state: State, rho: np.ndarray | None, ext: Extremes) -> Failure | None:
        """The failure the extremes show, with its worst particle looked up (None if none)."""
        if not ext.finite:
            bad = ~(np.all(np.isfinite(state.x), axis=1) & np.all(np.isfinite(state.v), axis=1))
            return _failure(state, bad, int(np.flatnonzero(bad)[0]), "non-finite positions or velocities")
        if any(ext.low[a] < lower or ext.high[a] > upper for a, lower, upper in self.walls):
            return self._through_walls(state)
        if ext.v_max > self.speed_limit:
            speed2 = np.where(state.fluid, squared_speeds(state.v), -1.0)
            return _failure(state, speed2 > self.speed_limit**2, int(np.argmax(speed2)),
                            f"max |v| = {ext.v_max:.3g} m/s exceeds {SPEED_LIMIT:g} c0 = {self.speed_limit:.3g} m/s")
        if rho is not None and not ext.rho_max <= self.rho_limit:  # also catches NaN
            rho0 = self.scene.fluid.rho0
            ratio = np.where(state.fluid, rho, 0.0) / rho0
            return _failure(state, ~(ratio <= DENSITY_LIMIT) & state.fluid,
                            int(np.argmax(np.where(np.isnan(ratio), np.inf, ratio))),
                            f"max rho/rho0 = {ext.rho_max / rho0:.4g} exceeds {DENSITY_LIMIT:g}")
        return None

    def _through_walls(self, state: State) -> Failure:
        """The first fluid particle beyond the walls' outer layer on a closed axis, named."""
        axes = [a for a, _, _ in self.walls]
        lower, upper = np.array([lo for _, lo, _ in self.walls]), np.array([hi for _, _, hi in self.walls])
        x = state.x[:, axes]
        out = state.fluid & np.any((x < lower) | (x > upper), axis=1)
        worst = int(np.flatnonzero(out)[0])
        b = int(np.flatnonzero((x[worst] < lower) | (x[worst] > upper))[0])
        return _failure(state, out, worst, f"{LEAKED}: {'xyz'[axes[b]]} = {x[worst, b]:.4g} m, outside the walls' "
                        f"outer layer at [{lower[b]:.4g}, {upper[b]:.4g}] m")


def check_state(scene: Scene, state: State, rho: np.ndarray | None) -> Failure | None:
    """After a step: finite, inside a closed container's walls, below SPEED_LIMIT c0 and below
    DENSITY_LIMIT rho0 (fluid particles); see Watchdog.check."""
    return Watchdog(scene).check(state, rho, keep=False)


def _failure(state: State, bad: np.ndarray, worst: int, problem: str) -> Failure:
    return Failure(state.step, state.t, problem, particle=int(state.id[worst]),
                   position=tuple(float(c) for c in state.x[worst]), offenders=int(np.count_nonzero(bad)))


def crowding(scene: Scene, state: State) -> str:
    """Fluid particles within CROWDED dx of another: a layout (or particle file) that stacks them."""
    dx = scene.discretisation.dx
    fluid = np.flatnonzero(state.fluid)
    pairs = cKDTree(state.x[fluid]).query_pairs(CROWDED * dx, output_type="ndarray")
    if not len(pairs):
        return ""
    k = fluid[pairs[0, 0]]
    return (f"crowded particles: {len(np.unique(pairs))} fluid particles lie within {CROWDED:g} dx of another "
            f"(e.g. id {int(state.id[k])} at {state.x[k].tolist()}), so their density and pressure explode; "
            f"lay the particles at least dx/2 apart")


def likely_cause(scene: Scene, good: State, failure: Failure, dt: float) -> str:
    """The most likely reason, judged on the last good state (before the failing step)."""
    fluid = good.fluid
    v_max = math.sqrt(float(np.max(squared_speeds(good.v), where=fluid, initial=0.0)))
    g = scene.effects.gravity
    a_max = (math.sqrt(float(np.max(squared_speeds(good.a), where=fluid, initial=0.0))) if good.a is not None
             else float(np.linalg.norm(g.g)) if g is not None else 0.0)  # as sph.driver.run.time_step at t = 0
    bound = stable_dt(scene, v_max, a_max)
    if not isinstance(scene.time.dt, str) and dt > bound:
        return (f"dt too large: the fixed dt = {dt:.3g} s is above the stability bound {bound:.3g} s at the "
                f"last good state; use a smaller dt or \"auto\"")
    if failure.particle is not None and np.any(good.is_wall):
        k = int(np.flatnonzero(good.id == failure.particle)[0])
        gap = float(np.min(np.linalg.norm(good.x[good.is_wall] - good.x[k], axis=1)))
        if gap < 0.5 * scene.discretisation.dx:
            return (f"particle penetration: fluid particle {failure.particle} was {gap / scene.discretisation.dx:.2g} "
                    f"dx from a wall particle; use more wall layers, the adami wall model or a larger c0")
    if failure.problem.startswith(LEAKED):
        return ("the walls let it through: a fast particle slipped between the wall particles (more particles "
                "across the flow, a larger c0, or walls.model = \"adami\" hold it)")
    crowded = crowding(scene, good)
    if crowded:
        return crowded
    if scene.c0 > 0 and v_max > 3 * MACH_WEAK * scene.c0:
        return (f"c0 too low: the flow had reached Mach {v_max / scene.c0:.2g} (max |v| = {v_max:.3g} m/s, "
                f"c0 = {scene.c0:.3g} m/s); weak compressibility needs c0 >= 10 max|v|")
    if isinstance(scene.time.dt, str):
        return (f"the step is too large for the forces (time.cfl = {scene.time.cfl:g}; try 0.5 of it) or a "
                f"formula is broken")
    return "a formula is broken or the initial state is far from balance (dt was within its bound)"
