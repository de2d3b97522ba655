"""Separations between particles: the minimum image on periodic axes (docs/physics.md, Walls and
periodic axes). Shared by the neighbour list and every pass over pairs."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def unsigned(k):
    """A list position or particle index k (never negative) as an unsigned index. Numba tests every
    signed index for a negative value (Python's wraparound), so each load at k would carry a test:
    the list build at N = 1e6 0.87 of its time without them, the forces pass 0.93-0.94, the same bits
    (docs/architecture.md, the fast engine's performance notes)."""
    return np.uint64(k)


@numba.njit(cache=True, inline="always")
def minimum_image(d, box, periodic):
    """Separation on one axis, shifted to the nearest periodic image (positions kept in the box)."""
    if periodic:
        if d > 0.5 * box:
            return d - box
        if d < -0.5 * box:
            return d + box
    return d


@numba.njit(cache=True, inline="always")
def separation(x, i, j, box, dim, px, py, pz):
    """x_ij = x_i - x_j by component (minimum image) and its squared length r_ij^2."""
    d0 = minimum_image(x[i, 0] - x[j, 0], box[0], px)
    d1 = 0.0
    d2 = 0.0
    if dim > 1:
        d1 = minimum_image(x[i, 1] - x[j, 1], box[1], py)
    if dim > 2:
        d2 = minimum_image(x[i, 2] - x[j, 2], box[2], pz)
    return d0, d1, d2, d0 * d0 + d1 * d1 + d2 * d2


@numba.njit(cache=True, inline="always")
def components(u, i, dim, col=0):
    """Row i of an (N, dim) array as three components, zeros beyond dim (the loops' 3-vectors); or
    columns col .. col + dim - 1 of a wider row (the forces pass's packed rows)."""
    return u[i, col], u[i, col + 1] if dim > 1 else 0.0, u[i, col + 2] if dim > 2 else 0.0
