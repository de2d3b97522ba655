"""The stable time step (Monaghan 1992; Morris, Fox & Zhu 1997), shared by both engines.

dt <= 0.25 h / (c0 + |v|_max)     acoustic (CFL)
dt <= 0.125 h^2 / nu              viscous diffusion, nu = mu / rho0
dt <= 0.25 sqrt(h / |a|_max)      body forces
"""

from __future__ import annotations

import math

import numpy as np

from sph.core.scene import Scene, SceneError


class StepBound:
    """The scene's stable step as a function of |v|max and |a|max (the module's formulas), with the
    scene's numbers looked up once: the run driver asks at every step, where the lookups and a dict
    of named bounds cost a 1 000-particle scene half a point of its driver's share. A bound that
    does not apply is inf."""

    def __init__(self, scene: Scene):
        self.h, self.c0 = scene.discretisation.h, scene.c0
        visc = scene.effects.viscosity
        self.viscous = 0.125 * self.h**2 * scene.fluid.rho0 / visc.mu if visc is not None and visc.mu else math.inf

    def acoustic(self, v_max: float) -> float:
        return 0.25 * self.h / (self.c0 + v_max) if self.c0 > 0 or v_max > 0 else math.inf

    def body(self, a_max: float) -> float:
        return 0.25 * math.sqrt(self.h / a_max) if a_max > 0 else math.inf

    def __call__(self, v_max: float, a_max: float) -> float:
        return min(self.acoustic(v_max), self.viscous, self.body(a_max))

    def bounds(self, v_max: float, a_max: float) -> dict[str, float]:
        """Each bound that applies, by name: acoustic, viscous, body."""
        named = {"acoustic": self.acoustic(v_max), "viscous": self.viscous, "body": self.body(a_max)}
        return {name: bound for name, bound in named.items() if bound < math.inf}


def dt_bounds(scene: Scene, v_max: float, a_max: float) -> dict[str, float]:
    """Each bound that applies, by name: acoustic, viscous, body (the module's formulas)."""
    return StepBound(scene).bounds(v_max, a_max)


def stable_dt(scene: Scene, v_max: float, a_max: float) -> float:
    """The largest stable step for the scene at the given velocity and acceleration maxima."""
    return StepBound(scene)(v_max, a_max)


def initial_bound(scene: Scene, v: np.ndarray) -> float:
    """The bound at t = 0: initial velocities, and gravity as the only known acceleration."""
    g = scene.effects.gravity
    a_max = float(np.linalg.norm(g.g)) if g is not None else 0.0
    v_max = float(np.max(np.linalg.norm(v, axis=1))) if len(v) else 0.0
    return stable_dt(scene, v_max, a_max)


def check_fixed_dt(scene: Scene, v: np.ndarray) -> None:
    """Check the time step before anything runs or is written.

    An explicit dt above the stability bound is refused unless time.allow_unstable_dt is set;
    dt = "auto" is refused when no bound applies (no pressure, viscosity, velocity or force).
    """
    dt = scene.time.dt
    bound = initial_bound(scene, v)
    if isinstance(dt, str):
        if not math.isfinite(bound):
            raise SceneError("time.dt", '"auto" needs a stability bound, and none applies (no pressure, '
                             "viscosity, initial velocity or gravity): give a number")
        return
    if scene.time.allow_unstable_dt:
        return
    if dt > bound:
        raise SceneError("time.dt", f"{dt:g} s is above the stability bound {bound:.3g} s "
                         f"(min of 0.25 h/(c0+|v|), 0.125 h^2/nu, 0.25 sqrt(h/|a|)); use a smaller dt, "
                         f'"auto", or --allow-unstable-dt')
