"""Verlet neighbour lists: every particle's candidates within support + skin, reused over steps.

Built from the cell list (cells of edge >= support + skin) in two parallel passes (count, then
fill) into CSR arrays: particle i's candidates are ``neighbours[offsets[i]:offsets[i+1]]``, those
below i first (up to ``upper[i]``), then those above it, each part in the cells' order. The passes
then test only those (~30 in 2-D instead of ~60 from 3 x 3 cells), and the list stays valid until
some particle has moved more than skin/2 since it was built (docs/architecture.md, the fast engine).

The upper part is the half list of the pair-symmetric density and continuity passes
(fast/density.py, fast/continuity.py): each pair once, from its lower particle, which adds to both.
``chunks`` cuts the particles into ranges those passes can run in parallel without atomics: with no
periodic axis, chunk k's upper neighbours all lie in chunks k and k+1, so the even chunks run
together, then the odd ones. On a periodic axis a wrapped pair spans the whole index range, so
those passes gather there, and the chunks are equal blocks.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import numpy as np
import numba
from numba import prange

from sph.fast.cells import cell_coords, n_pieces, neighbour_range
from sph.fast.geometry import minimum_image, separation, unsigned
from sph.fast.jit import loop


@lru_cache(maxsize=None)
def compile_list(dim: int, periodic: tuple[bool, bool, bool]):
    """The two passes that build the list and the count of the interacting pairs in it, specialised
    for the dimension and the periodic axes (as run-time arguments they made a pass ten times slower)."""
    DIM = dim
    PX, PY, PZ = periodic
    PIECES = n_pieces(dim)

    @loop
    def count(x, cell, start, cell_count, cell_periodic, box, reach2, counts, below):
        """How many candidates of each particle lie within reach, and how many of them below it: i
        itself among them once (r = 0, not below), so the sums run without a branch and i is taken
        off after them."""
        for i in prange(len(cell)):
            cx, cy, cz = cell_coords(cell[i], cell_count)
            found = 0
            lower = 0
            for k in range(PIECES):
                lo, hi = neighbour_range(cx, cy, cz, k, start, cell_count, cell_periodic, DIM)
                for j in range(lo, hi):
                    hit = separation(x, i, unsigned(j), box, DIM, PX, PY, PZ)[3] < reach2
                    found += hit
                    lower += hit & (j < i)
            counts[i] = found - 1
            below[i] = lower

    @loop
    def fill(x, cell, start, cell_count, cell_periodic, box, reach2, offsets, upper, neighbours, highest):
        """The candidates below i from offsets[i], those above from upper[i]; ``highest`` gets the
        largest of them (i if none is above), for the pair-symmetric passes' chunks."""
        for i in prange(len(cell)):
            cx, cy, cz = cell_coords(cell[i], cell_count)
            at_lower = offsets[i]
            at_upper = upper[i]
            top = i
            for k in range(PIECES):
                lo, hi = neighbour_range(cx, cy, cz, k, start, cell_count, cell_periodic, DIM)
                for j in range(lo, hi):
                    if j != i and separation(x, i, unsigned(j), box, DIM, PX, PY, PZ)[3] < reach2:
                        if j < i:
                            neighbours[unsigned(at_lower)] = j
                            at_lower += 1
                        else:
                            neighbours[unsigned(at_upper)] = j
                            at_upper += 1
                            top = max(top, j)
            highest[i] = top

    @loop
    def within(x, offsets, neighbours, box, reach2):
        """How many listed pairs lie closer than sqrt(reach2), minimum image (the interacting ones)."""
        counts = np.empty(len(x), dtype=np.int64)
        for i in prange(len(x)):
            found = 0
            for t in range(offsets[i], offsets[i + 1]):
                found += separation(x, i, neighbours[unsigned(t)], box, DIM, PX, PY, PZ)[3] < reach2
            counts[i] = found
        return counts.sum()

    return count, fill, within


class NeighbourList(NamedTuple):
    """The CSR list of all pairs within reach: i's candidates ``neighbours[offsets[i]:offsets[i+1]]``,
    those above i from ``upper[i]``; ``chunks`` the bounds of the pair-symmetric passes' particle ranges
    (equal blocks on a periodic axis, where those passes gather)."""
    offsets: np.ndarray     # (N + 1,) int64
    neighbours: np.ndarray  # (pairs,) uint32: an unsigned index needs no wraparound test (build_list)
    upper: np.ndarray       # (N,) int64
    chunks: np.ndarray      # (chunks + 1,) int64: chunk k is particles chunks[k] to chunks[k+1] - 1


CHUNK = 256  # the pair-symmetric passes' smallest chunk of particles


def pair_symmetric(periodic: tuple[bool, bool, bool]) -> bool:
    """Do the density and continuity passes take each pair once (no periodic axis), or gather (module
    docstring)? The list's chunks follow the same rule."""
    return not any(periodic)


def colours(periodic: tuple[bool, bool, bool]) -> int:
    """How many colours of chunks those passes run one after another: 2 where they take each pair once
    (chunks of one colour never add to the same particle), 1 where they gather."""
    return 2 if pair_symmetric(periodic) else 1


@numba.njit(cache=True, inline="always")
def chunks_of_colour(chunks, colour, COLOURS):
    """How many of the list's chunks have ``colour``: chunk k = COLOURS c + colour, c = 0, 1, ..."""
    return (len(chunks) - 1 - colour + COLOURS - 1) // COLOURS


@numba.njit(cache=True, nogil=True)
def colour_chunks(highest, smallest):
    """Bounds b_0 = 0 < b_1 < ... < b_K = N such that every particle of chunk k = [b_k, b_k+1) has its
    highest upper neighbour below b_k+2: then chunks of one parity never write to the same particle.
    Each chunk has at least ``smallest`` particles (the last may have fewer)."""
    n = len(highest)
    bounds = [0]
    reach = 0  # the highest neighbour of every particle below the last bound
    i = 0
    while bounds[-1] < n:
        b = bounds[-1]
        while i < b:
            reach = max(reach, highest[i])
            i += 1
        nxt = b + smallest if b == 0 else max(reach + 1, b + smallest)
        bounds.append(min(nxt, n))
    return np.array(bounds, dtype=np.int64)


def build_list(x, cell, start, grid, reach: float, dim: int, periodic: tuple[bool, bool, bool]) -> NeighbourList:
    """The neighbour list of all pairs closer than ``reach``, i != j."""
    count, fill, _ = compile_list(dim, periodic)
    n = len(cell)
    counts, below = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    reach2 = reach * reach
    count(x, cell, start, grid.count, grid.periodic, grid.box, reach2, counts, below)
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    upper = offsets[:-1] + below
    # Unsigned, so that a pass's loads x[j], m[j], ... carry no test for a negative index (Numba's wraparound):
    # the continuity pass at N = 1e5 0.85 of its time, the walls' 0.90, the same bits (docs/architecture.md).
    neighbours = np.empty(offsets[-1], dtype=np.uint32)
    highest = np.empty(n, dtype=np.int64)
    fill(x, cell, start, grid.count, grid.periodic, grid.box, reach2, offsets, upper, neighbours, highest)
    if pair_symmetric(periodic):
        chunks = colour_chunks(highest, CHUNK)
    else:
        chunks = np.unique(np.append(np.arange(0, n, CHUNK), n)).astype(np.int64)
    return NeighbourList(offsets, neighbours, upper, chunks)


@loop
def max_displacement2(x, x_built, box):
    """max_i |x_i - x_i(built)|^2, the minimum image on periodic axes (box > 0: a particle wrapped
    into the box has moved by its step, not by the period): the list is stale once this exceeds
    (skin/2)^2. A non-finite position counts as infinitely far, so the rebuild meets it (and
    make_grid names it)."""
    n, dim = x.shape
    largest = 0.0
    for i in prange(n):
        s = 0.0
        for k in range(dim):
            d = minimum_image(x[i, k] - x_built[i, k], box[k], box[k] > 0.0)
            s += d * d
        largest = max(largest, s if s == s else math.inf)  # a prange reduction; Numba's max drops a NaN
    return largest


def pairs_within(x, lst: NeighbourList, box, reach: float, dim: int, periodic: tuple[bool, bool, bool]) -> int:
    """How many of the list's pairs lie closer than ``reach`` (the list holds support + skin)."""
    return int(compile_list(dim, periodic)[2](x, lst.offsets, lst.neighbours, box, reach * reach))
