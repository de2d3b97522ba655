"""Lecture step 1 for the fast engine: density by summation over the neighbour list, self term
included (docs/physics.md, The method as implemented)."""

from __future__ import annotations

import math
from typing import Callable

import numba
from numba import prange

from sph.fast.flags import FASTMATH, Flags
from sph.fast.geometry import separation
from sph.fast.jit import loop
from sph.fast.kernels import shape


@numba.njit(cache=True, inline="always")
def summation_density(m_j, W_ij):
    """One term m_j W_ij of rho_i = m_i W(0) + sum_{j != i} m_j W_ij (lecture step 1)."""
    return m_j * W_ij


def compile_density(flags: Flags) -> Callable:
    """The density pass for one set of flags: rho_i for every particle, fluid and wall alike."""
    KERNEL, DIM = flags.kernel, flags.dim
    PX, PY, PZ = flags.periodic

    @loop(fastmath=FASTMATH)
    def density(x, m, offsets, neighbours, box, params, rho):
        """rho_i = m_i W(0) + sum_j m_j W_ij over i's listed neighbours within the support."""
        h, norm, support2 = params.h, params.norm, params.support2
        w_self = shape(0.0, KERNEL, DIM)[0] * norm
        for i in prange(len(m)):
            total = summation_density(m[i], w_self)
            for t in range(offsets[i], offsets[i + 1]):
                j = neighbours[t]
                d0, d1, d2, r2 = separation(x, i, j, box, DIM, PX, PY, PZ)
                if r2 < support2:
                    total += summation_density(m[j], shape(math.sqrt(r2) / h, KERNEL, DIM)[0] * norm)
            rho[i] = total

    return density
