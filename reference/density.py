"""Lecture step 1: density by summation, rho_i = sum_j m_j W(|x_i - x_j|), self term included."""

from __future__ import annotations

import numpy as np

from sph.reference.pairs import Pairs


def summation_density(pairs: Pairs, m: np.ndarray) -> np.ndarray:
    """rho_i = m_i W(0) + sum_{j != i} m_j W_ij over fluid and wall particles alike."""
    self_term = m * pairs.kernel.W(np.zeros(1))[0]
    return self_term + pairs.sum_j(m[pairs.j] * pairs.W)
