"""Lecture step 6: fields on arbitrary points (e.g. a regular grid), A(x) = sum_j A_j V_j W(|x - x_j|).

With Shepard normalisation the sum is divided by sum_j V_j W(|x - x_j|), which restores the
value of a constant field near free surfaces and walls where the kernel support is not full.
"""

from __future__ import annotations

import numpy as np

from sph.reference.kernels import Kernel
from sph.reference.pairs import minimum_image

CHUNK_BYTES = 256 * 2**20


def interpolate(points: np.ndarray, x: np.ndarray, V: np.ndarray, fields: dict[str, np.ndarray],
                kernel: Kernel, box: np.ndarray | None = None, shepard: bool = True) -> dict[str, np.ndarray]:
    """Interpolate each per-particle field (shape (N,) or (N, d)) onto ``points`` (M, d).

    Also returns "shepard" = sum_j V_j W, the kernel's partition of unity at each point.
    """
    m, d = points.shape
    rows = max(1, CHUNK_BYTES // (8 * max(len(x), 1) * 3))
    out = {name: np.zeros((m,) + f.shape[1:]) for name, f in fields.items()}
    out["shepard"] = np.zeros(m)
    for start in range(0, m, rows):
        stop = min(m, start + rows)
        r2 = np.zeros((stop - start, len(x)))
        for k in range(d):
            r2 += minimum_image(points[start:stop, k, None] - x[None, :, k], box, k) ** 2
        weight = kernel.W(np.sqrt(r2)) * V  # V_j W(|x - x_j|)
        out["shepard"][start:stop] = weight.sum(axis=1)
        for name, f in fields.items():
            out[name][start:stop] = weight @ f
    if shepard:
        norm = np.where(out["shepard"] > 0, out["shepard"], 1.0)
        for name in fields:
            out[name] = out[name] / (norm if out[name].ndim == 1 else norm[:, None])
    return out
