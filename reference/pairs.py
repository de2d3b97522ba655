"""All neighbour pairs by brute force, O(N^2), in row chunks so that memory stays bounded.

The lecture sums over "each other particle" j; this module finds the j that matter (closer than
the kernel support) for every i, and keeps the kernel values of each pair once, so that every
term below is a plain vectorised sum over pairs.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from sph.reference.kernels import Kernel

CHUNK_BYTES = 256 * 2**20  # working memory of one chunk of the all-pairs distance matrix


def minimum_image(dx: np.ndarray, box: np.ndarray | None, axis: int) -> np.ndarray:
    """Separations along ``axis`` shifted to the nearest periodic image: dx - L round(dx / L).

    ``box`` holds the period of each axis, 0 where the axis is not periodic (or is None).
    """
    if box is None or box[axis] == 0:
        return dx
    return dx - box[axis] * np.round(dx / box[axis])


class Pairs:
    """Ordered pairs (i, j), i != j, with r_ij = |x_i - x_j| < support; both (i, j) and (j, i) appear.

    ``dx`` is x_i - x_j (minimum image), ``r`` its length, ``n`` the number of particles. Kernel
    values are computed on first use only, so a term that a scene does not call for costs nothing
    (e.g. lapW without viscosity). ``find_pairs`` finds them; ``subset`` keeps some of them.
    """

    def __init__(self, n: int, kernel: Kernel, i: np.ndarray, j: np.ndarray, dx: np.ndarray, r: np.ndarray):
        self.n, self.kernel = n, kernel
        self.i, self.j, self.dx, self.r = i, j, dx, r

    def __len__(self) -> int:
        return len(self.i)

    def subset(self, keep: np.ndarray) -> Pairs:
        """The pairs selected by ``keep`` (a mask or indices), e.g. those of one particle with its wall
        neighbours; the force terms take them like all pairs (sums over the kept pairs only)."""
        return Pairs(self.n, self.kernel, self.i[keep], self.j[keep], self.dx[keep], self.r[keep])

    @cached_property
    def W(self) -> np.ndarray:
        return self.kernel.W(self.r)

    @cached_property
    def gradW(self) -> np.ndarray:
        """grad_i W(|x_i - x_j|) = W'(r)/r (x_i - x_j), shape (pairs, d)."""
        return self.kernel.gradW(self.dx, self.r)

    @cached_property
    def lapW(self) -> np.ndarray:
        """Laplacian of W in d dimensions: W'' + (d - 1) W'/r (slip 3, docs/physics.md)."""
        return self.kernel.lapW(self.r)

    def sum_j(self, values: np.ndarray) -> np.ndarray:
        """sum_j values_ij for every particle i; values of shape (pairs,) or (pairs, d)."""
        if values.ndim == 1:
            return np.bincount(self.i, weights=values, minlength=self.n)
        return np.stack([np.bincount(self.i, weights=values[:, k], minlength=self.n)
                         for k in range(values.shape[1])], axis=1)


def find_pairs(x: np.ndarray, kernel: Kernel, box: np.ndarray | None = None,
               chunk_bytes: int = CHUNK_BYTES) -> Pairs:
    """Every pair of the positions ``x`` (n, d) closer than the kernel's support, by brute force.

    The n x n distance matrix is searched ``rows`` rows at a time, so that one chunk takes about
    ``chunk_bytes``; ``box`` holds the periods of the periodic axes (minimum image), as in ``minimum_image``.
    """
    n, d = x.shape
    rows = max(1, chunk_bytes // (8 * max(n, 1) * 3))
    cutoff2 = kernel.support**2
    found_i, found_j = [np.zeros(0, np.intp)], [np.zeros(0, np.intp)]  # n = 0: no pairs
    for start in range(0, n, rows):  # rows [start, stop) of the n x n distance matrix
        stop = min(n, start + rows)
        r2 = np.zeros((stop - start, n))
        for k in range(d):
            dx_k = minimum_image(x[start:stop, k, None] - x[None, :, k], box, k)
            r2 += dx_k * dx_k
        r2[np.arange(stop - start), np.arange(start, stop)] = np.inf  # no self pair
        i, j = np.nonzero(r2 < cutoff2)
        found_i.append(i + start)
        found_j.append(j)
    i, j = np.concatenate(found_i), np.concatenate(found_j)
    dx = np.stack([minimum_image(x[i, k] - x[j, k], box, k) for k in range(d)], axis=1)
    return Pairs(n, kernel, i, j, dx, np.sqrt(np.einsum("pk,pk->p", dx, dx)))
