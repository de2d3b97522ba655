"""Lecture step 1 for the fast engine: density by summation over the neighbour list, self term
included (docs/physics.md, The method as implemented).

Without a periodic axis the pass takes each pair once, from its lower particle (the list's upper
part), and adds m_j W_ij to rho_i and m_i W_ij to rho_j: W_ij = W_ji, so half the kernel
evaluations. Two chunks that run at once must not add to the same rho_j, and the list's chunks are
cut so that chunk k's pairs reach only into chunks k and k+1 (fast/neighbours.py): the even chunks
run in parallel, then the odd ones, with no atomics, and the sums' order does not depend on the
threads. On a periodic axis (a wrapped pair spans the index range) each particle gathers its own
sum over all its candidates, in the same loop.
"""

from __future__ import annotations

import math
from typing import Callable

import numba
from numba import prange

from sph.fast.flags import FASTMATH, Flags
from sph.fast.geometry import separation, unsigned
from sph.fast.jit import loop
from sph.fast.kernels import shape
from sph.fast.neighbours import chunks_of_colour, colours, pair_symmetric


@numba.njit(cache=True, inline="always")
def summation_density(m_j, W_ij):
    """One term m_j W_ij of rho_i = m_i W(0) + sum_{j != i} m_j W_ij (lecture step 1)."""
    return m_j * W_ij


def compile_density(flags: Flags) -> Callable:
    """The density pass for one set of flags: rho_i for every particle, fluid and wall alike."""
    KERNEL, DIM = flags.kernel, flags.dim
    PX, PY, PZ = flags.periodic
    SYMMETRIC = pair_symmetric(flags.periodic)
    COLOURS = colours(flags.periodic)  # chunks of one colour run in parallel

    @loop(fastmath=FASTMATH)
    def density(x, m, offsets, upper, neighbours, chunks, box, params, rho):
        """rho_i = m_i W(0) + sum_j m_j W_ij over i's listed neighbours within the support."""
        h, norm, support2 = params.h, params.norm, params.support2
        w_self = shape(0.0, KERNEL, DIM)[0] * norm
        for i in prange(len(m)):
            rho[i] = summation_density(m[i], w_self)
        for colour in range(COLOURS):
            for c in prange(chunks_of_colour(chunks, colour, COLOURS)):
                k = COLOURS * c + colour
                for i in range(chunks[k], chunks[k + 1]):
                    m_i = m[i]
                    total = 0.0
                    for t in range(upper[i] if SYMMETRIC else offsets[i], offsets[i + 1]):
                        j = neighbours[unsigned(t)]
                        d0, d1, d2, r2 = separation(x, i, j, box, DIM, PX, PY, PZ)
                        if r2 < support2:
                            W_ij = shape(math.sqrt(r2) / h, KERNEL, DIM)[0] * norm
                            total += summation_density(m[j], W_ij)
                            if SYMMETRIC:
                                rho[j] += summation_density(m_i, W_ij)
                    rho[i] += total

    return density
