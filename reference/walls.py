"""Wall particles: fixed, inside the density sum; their pressure and velocity as the model sets.

``dummy``: a wall particle is like a fluid particle that does not move: summation density,
the EOS, zero velocity. ``adami``: Adami, Hu & Adams (2012), J. Comput. Phys. 231, 7057,
eqs. (22)-(23): pressure extrapolated from the fluid with the hydrostatic term, density from the
inverse EOS, and the no-slip velocity 2 v_wall - v~_w for the viscous terms (walls at rest).
"""

from __future__ import annotations

import numpy as np

from sph.core.scene import Pressure
from sph.reference.eos import tait_density
from sph.reference.pairs import Pairs


def at_rest(is_wall: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The velocities with every wall particle's set to zero: the walls do not move (both models)."""
    return np.where(is_wall[:, None], 0.0, v)


def adami_walls(pairs: Pairs, is_wall: np.ndarray, rho: np.ndarray, p: np.ndarray,
                v: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Wall pressures and velocities from the fluid around each wall particle w.

    p_w = [sum_f p_f W_wf + g . sum_f rho_f (x_w - x_f) W_wf] / sum_f W_wf   (a_w = 0: walls at rest)
    v_w = -sum_f v_f W_wf / sum_f W_wf                                       (v_wall = 0)
    A wall particle with no fluid in reach gets p_w = 0 and v_w = 0. Returns (p, v) for all
    particles with the wall entries replaced.
    """
    w_f = is_wall[pairs.i] & ~is_wall[pairs.j]  # pairs (wall i, fluid j)
    W = pairs.W * w_f
    weight = pairs.sum_j(W)
    hydrostatic = rho[pairs.j] * np.einsum("pk,k->p", pairs.dx, g)  # rho_f (x_w - x_f) . g
    wall = is_wall & (weight > 0)
    safe = np.where(wall, weight, 1.0)
    p_wall = (pairs.sum_j(p[pairs.j] * W) + pairs.sum_j(hydrostatic * W)) / safe
    v_wall = -pairs.sum_j(v[pairs.j] * W[:, None]) / safe[:, None]
    p_out, v_out = p.copy(), v.copy()
    p_out[is_wall] = np.where(wall, p_wall, 0.0)[is_wall]
    v_out[is_wall] = np.where(wall[:, None], v_wall, 0.0)[is_wall]
    return p_out, v_out


def adami_model(pairs: Pairs, is_wall: np.ndarray, rho: np.ndarray, p: np.ndarray, v: np.ndarray,
                g: np.ndarray, pressure: Pressure | None, rho0: float, k: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Adami model on the wall particles: (rho, p, v) for all particles, the fluid's unchanged.

    The no-slip velocities and the extrapolated pressures of ``adami_walls``; the pressures clamped at
    0 where the fluid's are (clamp_negative), and the wall densities from the inverse EOS,
    rho_w = rho0 ((p_w - p_background)/k + 1)^(1/gamma). Without a pressure effect p stays 0 (no
    hydrostatic term either) and rho the summation density; only the velocities are set.
    """
    p_adami, v = adami_walls(pairs, is_wall, rho, p, v, g)
    if pressure is None:
        return rho, p, v
    if pressure.clamp_negative:
        p_adami = np.maximum(p_adami, 0.0)
    rho = np.where(is_wall, tait_density(p_adami, rho0, k, pressure.gamma, pressure.background), rho)
    return rho, p_adami, v
