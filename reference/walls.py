"""Wall particles: fixed, inside the density sum; their pressure and velocity as the model sets.

``dummy``: a wall particle is like a fluid particle that does not move: summation density,
the EOS, zero velocity. ``adami``: Adami, Hu & Adams (2012), J. Comput. Phys. 231, 7057,
eqs. (22)-(23): pressure extrapolated from the fluid with the hydrostatic term, density from the
inverse EOS, and the no-slip velocity 2 v_wall - v~_w for the viscous terms (walls at rest).
"""

from __future__ import annotations

import numpy as np

from sph.reference.pairs import Pairs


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
