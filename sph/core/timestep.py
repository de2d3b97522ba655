"""The stable time step (Monaghan 1992; Morris, Fox & Zhu 1997), shared by both engines.

dt <= 0.25 h / (c0 + |v|_max)     acoustic (CFL)
dt <= 0.125 h^2 / nu              viscous diffusion, nu = mu / rho0
dt <= 0.25 sqrt(h / |a|_max)      body forces
"""

from __future__ import annotations

import math

import numpy as np

from sph.core.scene import Scene, SceneError


def acoustic_bound(h: float, c0: float, v_max: float) -> float:
    return 0.25 * h / (c0 + v_max)


def viscous_bound(h: float, rho0: float, mu: float) -> float:
    return 0.125 * h**2 * rho0 / mu


def body_bound(h: float, a_max: float) -> float:
    return 0.25 * math.sqrt(h / a_max)


def dt_bounds(scene: Scene, v_max: float, a_max: float) -> dict[str, float]:
    """Each bound that applies, by name: acoustic, viscous, body (the module's formulas)."""
    h = scene.discretisation.h
    bounds = {}
    if scene.c0 > 0 or v_max > 0:
        bounds["acoustic"] = acoustic_bound(h, scene.c0, v_max)
    visc = scene.effects.viscosity
    if visc is not None and visc.mu:
        bounds["viscous"] = viscous_bound(h, scene.fluid.rho0, visc.mu)
    if a_max > 0:
        bounds["body"] = body_bound(h, a_max)
    return bounds


def stable_dt(scene: Scene, v_max: float, a_max: float) -> float:
    """The largest stable step for the scene at the given velocity and acceleration maxima."""
    return min(dt_bounds(scene, v_max, a_max).values(), default=math.inf)


class StepBound:
    """``stable_dt`` of one scene with its numbers looked up once: the run driver asks at every step,
    and the lookups and the dict of named bounds cost a 1 000-particle scene half a point of its
    driver's share."""

    def __init__(self, scene: Scene):
        self.h, self.c0 = scene.discretisation.h, scene.c0
        visc = scene.effects.viscosity
        self.viscous = viscous_bound(self.h, scene.fluid.rho0, visc.mu) if visc is not None and visc.mu else math.inf

    def __call__(self, v_max: float, a_max: float) -> float:
        dt = self.viscous
        if self.c0 > 0 or v_max > 0:
            dt = min(dt, acoustic_bound(self.h, self.c0, v_max))
        if a_max > 0:
            dt = min(dt, body_bound(self.h, a_max))
        return dt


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
