"""Kernel gradient correction for the fast engine (Bonet & Lok 1999): per particle the matrix
L_i = M_i^(-1), M_i = sum_j V_j (x_j - x_i) (x) gradW_ij, that the force loop applies to gradW_ij in
the pressure term (docs/physics.md, remedies), and Antuono's renormalised density gradient built on
it. Compiled only for scenes that name [effects.kernel_correction] or Antuono's diffusion."""

from __future__ import annotations

import math
from typing import Callable

import numba
from numba import prange

from sph.core.registry import CORRECTION_MIN_DET
from sph.fast.flags import FASTMATH, Flags
from sph.fast.geometry import separation
from sph.fast.jit import loop
from sph.fast.kernels import shape


@numba.njit(cache=True, inline="always")
def invert(M, DIM, L, i):
    """L[i] = M^(-1) (row-major DIM x DIM in a 9-vector) if |det M| >= CORRECTION_MIN_DET, else I."""
    for k in range(9):
        L[i, k] = 0.0
    if DIM == 1:
        det = M[0]
        if abs(det) >= CORRECTION_MIN_DET:
            L[i, 0] = 1.0 / det
            return
    elif DIM == 2:
        det = M[0] * M[4] - M[1] * M[3]
        if abs(det) >= CORRECTION_MIN_DET:
            L[i, 0], L[i, 1] = M[4] / det, -M[1] / det
            L[i, 3], L[i, 4] = -M[3] / det, M[0] / det
            return
    else:
        c00 = M[4] * M[8] - M[5] * M[7]
        c01 = M[5] * M[6] - M[3] * M[8]
        c02 = M[3] * M[7] - M[4] * M[6]
        det = M[0] * c00 + M[1] * c01 + M[2] * c02
        if abs(det) >= CORRECTION_MIN_DET:
            L[i, 0], L[i, 3], L[i, 6] = c00 / det, c01 / det, c02 / det
            L[i, 1] = (M[2] * M[7] - M[1] * M[8]) / det
            L[i, 4] = (M[0] * M[8] - M[2] * M[6]) / det
            L[i, 7] = (M[1] * M[6] - M[0] * M[7]) / det
            L[i, 2] = (M[1] * M[5] - M[2] * M[4]) / det
            L[i, 5] = (M[2] * M[3] - M[0] * M[5]) / det
            L[i, 8] = (M[0] * M[4] - M[1] * M[3]) / det
            return
    for k in range(DIM):
        L[i, 4 * k] = 1.0


def compile_correction(flags: Flags, gradient: bool = False) -> Callable:
    """The correction pass for one set of flags; with ``gradient`` Antuono's variant, over the fluid
    neighbours only, which also gives the renormalised density gradient G_i = L_i sum_j (rho_j - rho_i)
    gradW_ij V_j (Antuono et al. 2010, eq. 8; reference/density.py: renormalised_gradient): L_i is
    constant over i's neighbours, so the sum is taken in the same loop as M_i and L_i applied after."""
    KERNEL, DIM = flags.kernel, flags.dim
    PX, PY, PZ = flags.periodic
    GRADIENT = gradient

    @loop(fastmath=FASTMATH)
    def correction(x, V, rho, is_wall, offsets, neighbours, box, params, L, G):
        """L_i for every particle (9 entries, row-major; the identity for walls and nearly empty
        kernels) and, with GRADIENT, G_i (0 for walls). M_i is symmetric: six sums, in registers."""
        h, norm, support2 = params.h, params.norm, params.support2
        grad_norm = norm / (h * h)
        for i in prange(len(V)):
            m00 = m01 = m02 = m11 = m12 = m22 = 0.0
            g0 = g1 = g2 = 0.0
            if not is_wall[i]:
                for t in range(offsets[i], offsets[i + 1]):
                    j = neighbours[t]
                    if GRADIENT and is_wall[j]:
                        continue
                    d0, d1, d2, r2 = separation(x, i, j, box, DIM, PX, PY, PZ)
                    if r2 >= support2:
                        continue
                    dW_r = V[j] * shape(math.sqrt(r2) / h, KERNEL, DIM)[1] * grad_norm  # V_j W'/r
                    # V_j x_ji (x) gradW_ij = -V_j W'/r x_ij (x) x_ij
                    m00 -= dW_r * d0 * d0
                    m01 -= dW_r * d0 * d1
                    m02 -= dW_r * d0 * d2
                    m11 -= dW_r * d1 * d1
                    m12 -= dW_r * d1 * d2
                    m22 -= dW_r * d2 * d2
                    if GRADIENT:  # (rho_j - rho_i) V_j gradW_ij, gradW_ij = W'/r x_ij
                        f = (rho[j] - rho[i]) * dW_r
                        g0 += f * d0
                        g1 += f * d1
                        g2 += f * d2
                invert((m00, m01, m02, m01, m11, m12, m02, m12, m22), DIM, L, i)
            else:
                for k in range(9):
                    L[i, k] = 0.0
                for k in range(DIM):
                    L[i, 4 * k] = 1.0
            if GRADIENT:
                G[i, 0] = L[i, 0] * g0 + L[i, 1] * g1 + L[i, 2] * g2
                G[i, 1] = L[i, 3] * g0 + L[i, 4] * g1 + L[i, 5] * g2
                G[i, 2] = L[i, 6] * g0 + L[i, 7] * g1 + L[i, 8] * g2

    return correction
