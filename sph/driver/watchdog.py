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
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sph.core.scene import Scene
from sph.core.state import State, masked_max, wall_layers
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


def check_state(scene: Scene, state: State, rho: np.ndarray | None) -> Failure | None:
    """After a step: finite, below SPEED_LIMIT c0 and below DENSITY_LIMIT rho0 (fluid particles).

    ``rho`` is the density of the step's last force evaluation, in the state's order (or None): for
    leapfrog that is the new state's, for the Euler schemes the step's start (one step behind).
    O(N) array reductions only; the offending particle is looked up only on failure.
    """
    fluid = state.fluid
    v, limit = state.v, SPEED_LIMIT * scene.c0
    # cheap first: max |v_k| over components bounds |v| within sqrt(d); NaN fails every comparison
    v_inf = max(-float(v.min()), float(v.max())) if v.size else 0.0
    if not (math.isfinite(v_inf) and math.isfinite(float(state.x.sum()))):
        speed2 = squared_speeds(v)
        bad = ~(np.isfinite(speed2) & np.all(np.isfinite(state.x), axis=1))
        return _failure(state, bad, int(np.flatnonzero(bad)[0]), "non-finite positions or velocities")
    leaked = _through_walls(scene, state)
    if leaked is not None:
        return leaked
    if scene.c0 > 0 and math.sqrt(state.dim) * v_inf > limit:
        speed2 = squared_speeds(v)
        v_max = math.sqrt(float(np.max(speed2, where=fluid, initial=0.0)))
        if v_max > limit:
            return _failure(state, fluid & (speed2 > limit**2), int(np.argmax(np.where(fluid, speed2, -1.0))),
                            f"max |v| = {v_max:.3g} m/s exceeds {SPEED_LIMIT:g} c0 = {limit:.3g} m/s")
    if rho is not None and scene.effects.pressure is not None:
        rho0 = scene.fluid.rho0
        rho_max = masked_max(rho, fluid)
        if not rho_max <= DENSITY_LIMIT * rho0:  # also catches NaN
            ratio = np.where(fluid, rho, 0.0) / rho0
            return _failure(state, ~(ratio <= DENSITY_LIMIT) & fluid,
                            int(np.argmax(np.where(np.isnan(ratio), np.inf, ratio))),
                            f"max rho/rho0 = {rho_max / rho0:.4g} exceeds {DENSITY_LIMIT:g}")
    return None


def _through_walls(scene: Scene, state: State) -> Failure | None:
    """A fluid particle beyond the outer wall layer of a closed container (no open face) on a
    non-periodic axis, if any: two reductions per axis."""
    box = scene.walls.container if scene.walls is not None else None
    if box is None or box.open:
        return None
    thick = wall_layers(scene) * scene.discretisation.dx
    lower, upper = np.array(box.lower) - thick, np.array(box.upper) + thick
    closed = ~np.array(scene.periodic)
    # first every particle against the bounds of the closed axes (a masked reduction along axis 0 costs
    # ten times more): the wall particles lie inside their own outer layer, so only fluid can fail this
    if not (np.any(state.x < np.where(closed, lower, -math.inf)) or np.any(state.x > np.where(closed, upper, math.inf))):
        return None
    fluid = state.fluid[:, None]
    low = np.min(state.x, axis=0, where=fluid, initial=math.inf)
    high = np.max(state.x, axis=0, where=fluid, initial=-math.inf)
    if not np.any(closed & ((low < lower) | (high > upper))):
        return None
    out = state.fluid & np.any(closed & ((state.x < lower) | (state.x > upper)), axis=1)
    worst = int(np.flatnonzero(out)[0])
    a = int(np.flatnonzero(closed & ((state.x[worst] < lower) | (state.x[worst] > upper)))[0])
    return _failure(state, out, worst, f"{LEAKED}: {'xyz'[a]} = {state.x[worst, a]:.4g} m, outside the walls' "
                    f"outer layer at [{lower[a]:.4g}, {upper[a]:.4g}] m")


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
