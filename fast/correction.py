"""Kernel gradient correction for the fast engine (Bonet & Lok 1999): per particle the matrix
L_i = M_i^(-1), M_i = sum_j V_j (x_j - x_i) (x) gradW_ij, that the force loop applies to gradW_ij in
the pressure term (docs/physics.md, remedies). Compiled only for scenes that name
[effects.kernel_correction]."""

from __future__ import annotations

import math
from typing import Callable

import numba
import numpy as np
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


def compile_correction(flags: Flags) -> Callable:
    """The correction pass for one set of flags."""
    KERNEL, DIM = flags.kernel, flags.dim
    PX, PY, PZ = flags.periodic

    @loop(fastmath=FASTMATH)
    def correction(x, V, is_wall, offsets, neighbours, box, params, L):
        """L_i for every particle (9 entries, row-major; the identity for walls and nearly empty kernels)."""
        h, norm, support2 = params.h, params.norm, params.support2
        grad_norm = norm / (h * h)
        for i in prange(len(V)):
            M = np.zeros(9)
            if not is_wall[i]:
                for t in range(offsets[i], offsets[i + 1]):
                    j = neighbours[t]
                    d0, d1, d2, r2 = separation(x, i, j, box, DIM, PX, PY, PZ)
                    if r2 >= support2:
                        continue
                    factor = -V[j] * shape(math.sqrt(r2) / h, KERNEL, DIM)[1] * grad_norm  # -V_j W'/r
                    d = (d0, d1, d2)
                    for a in range(DIM):
                        for b in range(DIM):
                            M[3 * a + b] += factor * d[a] * d[b]  # V_j x_ji (x) gradW_ij = -V_j W'/r x_ij x_ij
                invert(M, DIM, L, i)
            else:
                for k in range(9):
                    L[i, k] = 0.0
                for k in range(DIM):
                    L[i, 4 * k] = 1.0

    return correction
