"""Kernel gradient correction for the fast engine (Bonet & Lok 1999): the matrix L_i = M_i^(-1),
M_i = sum_j V_j (x_j - x_i) (x) gradW_ij, that the force loop builds and applies to gradW_ij in the
pressure term (docs/physics.md, remedies; fast/forces.py), and Antuono's renormalised density
gradient built on it, in the forces pass or in a pass of its own, written as Antuono's rows."""

from __future__ import annotations

import math
from typing import Callable

import numba
from numba import prange

from sph.core.registry import CORRECTION_MIN_DET
from sph.fast.flags import FASTMATH, Flags
from sph.fast.geometry import separation, unsigned
from sph.fast.jit import loop
from sph.fast.kernels import shape


# Antuono's rows: what the continuity pass's pair term reads of a neighbour j, side by side: rho_j, V_j over the
# fluid (0 for a wall, which the diffusion between fluid particles leaves out) and G_j by component. One row per
# neighbour instead of loads from four arrays and a branch on is_wall[j]: the continuity pass at N = 1e5 went
# 9.0 -> 7.4 ms (docs/architecture.md, the fast engine's performance notes).
RHO, VOLUME, GRADIENT = 0, 1, 2


def row_width(dim: int) -> int:
    """Columns of Antuono's rows in ``dim`` dimensions."""
    return GRADIENT + dim


@numba.njit(cache=True, inline="always")
def write_row(rows, i, rho_i, V_fluid_i, G_i, DIM):
    """Row i of Antuono's rows: rho_i, V_i (0 for a wall), G_i."""
    rows[i, RHO] = rho_i
    rows[i, VOLUME] = V_fluid_i
    for comp in range(DIM):
        rows[i, GRADIENT + comp] = G_i[comp]


@numba.njit(cache=True, inline="always")
def row_gradient(rows, i, DIM):
    """G_i from Antuono's rows as three components, zeros beyond DIM."""
    return (rows[i, GRADIENT], rows[i, GRADIENT + 1] if DIM > 1 else 0.0,
            rows[i, GRADIENT + 2] if DIM > 2 else 0.0)


@numba.njit(cache=True, inline="always")
def identity(DIM):
    """The DIM x DIM identity as a row-major 9-tuple (zeros beyond DIM)."""
    z = 0.0
    return (1.0, z, z, z, 1.0 if DIM > 1 else z, z, z, z, 1.0 if DIM > 2 else z)


@numba.njit(cache=True, inline="always")
def inverse(m00, m01, m02, m11, m12, m22, DIM):
    """M^(-1) of the symmetric DIM x DIM matrix M as a row-major 9-tuple if |det M| >= CORRECTION_MIN_DET,
    else the identity."""
    z = 0.0
    if DIM == 1:
        if abs(m00) >= CORRECTION_MIN_DET:
            return (1.0 / m00, z, z, z, z, z, z, z, z)
        return identity(DIM)
    if DIM == 2:
        det = m00 * m11 - m01 * m01
        if abs(det) >= CORRECTION_MIN_DET:
            return (m11 / det, -m01 / det, z, -m01 / det, m00 / det, z, z, z, z)
        return identity(DIM)
    c00 = m11 * m22 - m12 * m12
    c01 = m12 * m02 - m01 * m22
    c02 = m01 * m12 - m11 * m02
    det = m00 * c00 + m01 * c01 + m02 * c02
    if abs(det) >= CORRECTION_MIN_DET:
        c11 = m00 * m22 - m02 * m02
        c12 = m01 * m02 - m00 * m12
        c22 = m00 * m11 - m01 * m01
        return (c00 / det, c01 / det, c02 / det, c01 / det, c11 / det, c12 / det, c02 / det, c12 / det, c22 / det)
    return identity(DIM)


@numba.njit(cache=True, inline="always")
def moments_pair(M, dW_r, d0, d1, d2):
    """M_i += V_j x_ji (x) gradW_ij = -V_j W'/r x_ij (x) x_ij, its six entries; dW_r = V_j W'/r."""
    m00, m01, m02, m11, m12, m22 = M
    return (m00 - dW_r * d0 * d0, m01 - dW_r * d0 * d1, m02 - dW_r * d0 * d2,
            m11 - dW_r * d1 * d1, m12 - dW_r * d1 * d2, m22 - dW_r * d2 * d2)


@numba.njit(cache=True, inline="always")
def gradient_pair(g, difference, dW_r, d0, d1, d2):
    """g_i += (rho_j - rho_i) V_j gradW_ij = difference (V_j W'/r x_ij), dW_r = V_j W'/r: the products
    V_j W'/r x_ij are ``moments_pair``'s, which the compiler computes once for both (a multiplication
    less per pair than (difference V_j W'/r) x_ij: the forces pass with the gradient 5 % faster at
    N = 1e5, median of 5 interleaved rounds)."""
    return (g[0] + difference * (dW_r * d0), g[1] + difference * (dW_r * d1), g[2] + difference * (dW_r * d2))


@numba.njit(cache=True, inline="always")
def apply(L, g):
    """L g for a row-major 9-tuple L: Antuono's G_i = L_i g_i."""
    return (L[0] * g[0] + L[1] * g[1] + L[2] * g[2], L[3] * g[0] + L[4] * g[1] + L[5] * g[2],
            L[6] * g[0] + L[7] * g[1] + L[8] * g[2])


def compile_density_gradient(flags: Flags) -> Callable:
    """Antuono's renormalised density gradient G_i = L_i sum_j (rho_j - rho_i) gradW_ij V_j over the
    fluid neighbours, L_i = M_i^(-1) over the same neighbours (Antuono et al. 2010, eq. 8;
    reference/density.py: renormalised_gradient), as its own pass: for the integrators whose density
    rate is not at the forces' positions (leapfrog; the Euler schemes take G in the forces pass). L_i
    is constant over i's neighbours, so the sum is taken in the same loop as M_i and L_i applied after.
    Written as Antuono's rows (``write_row``), the form the continuity pass reads."""
    KERNEL, DIM = flags.kernel, flags.dim
    PX, PY, PZ = flags.periodic

    @loop(fastmath=FASTMATH)
    def density_gradient(x, V, rho, is_wall, offsets, neighbours, box, params, rows):
        """Antuono's row of every particle: G_i for the fluid, 0 for walls. M_i is symmetric: six sums, in
        registers."""
        h, norm, support2 = params.h, params.norm, params.support2
        grad_norm = norm / (h * h)
        for i in prange(len(V)):
            M = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            g = (0.0, 0.0, 0.0)
            if not is_wall[i]:
                for t in range(offsets[i], offsets[i + 1]):
                    j = neighbours[unsigned(t)]
                    if is_wall[j]:
                        continue
                    d0, d1, d2, r2 = separation(x, i, j, box, DIM, PX, PY, PZ)
                    if r2 >= support2:
                        continue
                    dW_r = V[j] * shape(math.sqrt(r2) / h, KERNEL, DIM)[1] * grad_norm  # V_j W'/r
                    M = moments_pair(M, dW_r, d0, d1, d2)
                    g = gradient_pair(g, rho[j] - rho[i], dW_r, d0, d1, d2)
            G_i = apply(inverse(M[0], M[1], M[2], M[3], M[4], M[5], DIM), g)
            write_row(rows, i, rho[i], 0.0 if is_wall[i] else V[i], G_i, DIM)

    return density_gradient
