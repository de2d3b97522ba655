"""Global diagnostics of a state: energies, momentum, velocity and density extremes.

Energies are sums over fluid particles: kinetic 1/2 m |v|^2, gravitational -m g . x, and the
internal energy of the Tait EOS, e(rho) = integral p/rho^2 drho with e(rho0) = 0:
e = k [rho^(gamma-1) / ((gamma-1) rho0^gamma) + 1/rho] - k gamma / ((gamma-1) rho0)  (docs/physics.md).
"""

from __future__ import annotations

import numpy as np

from sph.core.scene import Scene
from sph.core.state import State


def tait_internal_energy(rho: np.ndarray, rho0: float, k: float, gamma: float,
                         background: float = 0.0) -> np.ndarray:
    """Specific internal energy e(rho) of the Tait EOS (plus background p_b: p_b (1/rho0 - 1/rho))."""
    e = k * (rho ** (gamma - 1) / ((gamma - 1) * rho0**gamma) + 1.0 / rho) - k * gamma / ((gamma - 1) * rho0)
    return e + background * (1.0 / rho0 - 1.0 / rho)


def diagnostics(scene: Scene, state: State, rho: np.ndarray, p: np.ndarray) -> dict[str, float | list]:
    """The figures recorded at every output (plain floats, ready for JSON)."""
    f = state.fluid
    m, v, x, rho_f = state.m[f], state.v[f], state.x[f], rho[f]
    speed = np.linalg.norm(v, axis=1)
    kinetic = 0.5 * float(np.sum(m * speed**2))
    g = scene.effects.gravity
    gravitational = -float(np.sum(m * (x @ np.asarray(g.g)))) if g is not None else 0.0
    pressure = scene.effects.pressure
    internal = 0.0
    if pressure is not None:
        internal = float(np.sum(m * tait_internal_energy(rho_f, scene.fluid.rho0, scene.k,
                                                          pressure.gamma, pressure.background)))
    rho0 = scene.fluid.rho0
    return {
        "t": float(state.t), "step": int(state.step),
        "kinetic": kinetic, "gravitational": gravitational, "internal": internal,
        "total_energy": kinetic + gravitational + internal,
        "momentum": (m[:, None] * v).sum(axis=0).tolist(),
        "max_speed": float(speed.max()) if len(speed) else 0.0,
        "rho_min": float(rho_f.min()), "rho_max": float(rho_f.max()),
        "max_density_error": float(np.max(np.abs(rho_f / rho0 - 1.0))),
        "p_min": float(p[f].min()), "p_max": float(p[f].max()),
    }


def hydrostatic_check(scene: Scene, state: State, p: np.ndarray) -> dict[str, float] | None:
    """Pressure against depth for a scene under gravity: the fitted line p = p_bottom - slope * height.

    The height axis points against gravity; the floor is the lowest fluid layer minus dx/2 and H the
    free surface (top layer + dx/2). The fit uses the interior only, one kernel support away from
    floor and surface, where the kernel sees full support; extrapolated to the floor it gives the
    bottom pressure, to be compared with rho0 |g| H, and its slope with rho0 |g| (both for p << k).
    """
    g = scene.effects.gravity
    if g is None or not np.any(np.asarray(g.g)):
        return None
    f = state.fluid
    g_vec = np.asarray(g.g, dtype=float)
    g_abs = float(np.linalg.norm(g_vec))
    height = -(state.x[f] @ g_vec) / g_abs
    dx, support = scene.discretisation.dx, scene.discretisation.support
    floor, top = height.min() - 0.5 * dx, height.max() + 0.5 * dx
    interior = (height > floor + support) & (height < top - support)
    if np.count_nonzero(interior) < 3:
        return None
    slope, intercept = np.polyfit(height[interior] - floor, p[f][interior], 1)
    rho0_g_H = scene.fluid.rho0 * g_abs * (top - floor)
    return {"surface_height": float(top - floor), "bottom_pressure": float(intercept),
            "rho0_g_H": float(rho0_g_H), "bottom_pressure_ratio": float(intercept / rho0_g_H),
            "slope_ratio": float(-slope / (scene.fluid.rho0 * g_abs))}
