"""Kernel gradient correction (Bonet & Lok 1999): the pressure gradient made exact for linear fields.

On particles that do not fill the kernel evenly (near walls and surfaces, or disordered), the SPH
gradient sum_j V_j (f_j - f_i) gradW_ij of a linear f is not grad f. Bonet & Lok (1999, Comput.
Methods Appl. Mech. Engrg. 180, 97, eq. 35) correct it by the matrix

    L_i = M_i^(-1),   M_i = sum_j V_j (x_j - x_i) (x) gradW_ij   (over fluid and wall neighbours)

and use L_i gradW_ij in place of gradW_ij. Where the kernel is nearly empty (|det M_i| below
registry.CORRECTION_MIN_DET: a splash, a lone particle) the inverse is not trusted and L_i = I.
The corrected pair terms are no longer antisymmetric, so momentum is conserved only to the size of
the correction (docs/physics.md, remedies).
"""

from __future__ import annotations

import numpy as np

from sph.core.registry import CORRECTION_MIN_DET
from sph.reference.pairs import Pairs


def correction_matrices(pairs: Pairs, V: np.ndarray, is_wall: np.ndarray) -> np.ndarray:
    """L_i (n, d, d) for every particle: M_i^(-1) for fluid particles with |det M_i| >= the minimum,
    the identity for the others and for walls (which are not moved by any force)."""
    n, d = pairs.n, pairs.dx.shape[1]
    outer = -(V[pairs.j, None, None] * pairs.dx[:, :, None] * pairs.gradW[:, None, :])  # V_j x_ji (x) gradW_ij
    M = np.stack([pairs.sum_j(outer[:, a, :]) for a in range(d)], axis=1)
    L = np.broadcast_to(np.eye(d), (n, d, d)).copy()
    ok = ~is_wall & (np.abs(np.linalg.det(M)) >= CORRECTION_MIN_DET)
    L[ok] = np.linalg.inv(M[ok])
    return L


def corrected_pairs(pairs: Pairs, L: np.ndarray) -> Pairs:
    """The same pairs with gradW_ij replaced by L_i gradW_ij (for the pressure term)."""
    out = pairs.subset(slice(None))
    out.gradW = np.einsum("pab,pb->pa", L[pairs.i], pairs.gradW)
    return out
