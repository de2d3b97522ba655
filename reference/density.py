"""Lecture step 1: density by summation, rho_i = sum_j m_j W(|x_i - x_j|), self term included."""

from __future__ import annotations

import numpy as np

from sph.reference.correction import correction_matrices
from sph.reference.pairs import Pairs


def summation_density(pairs: Pairs, m: np.ndarray) -> np.ndarray:
    """rho_i = m_i W(0) + sum_{j != i} m_j W_ij over fluid and wall particles alike."""
    self_term = m * pairs.kernel.W(np.zeros(1))[0]
    return self_term + pairs.sum_j(m[pairs.j] * pairs.W)


def continuity_rate(pairs: Pairs, m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """d rho_i/dt = sum_j m_j v_ij . gradW_ij, v_ij = v_i - v_j (Monaghan 1992, Annu. Rev. Astron.
    Astrophys. 30, 543, eq. 2.17): the SPH form of d rho/dt = -rho div v, for fluid and walls alike
    (a wall particle, at rest, is compressed by the fluid that approaches it)."""
    v_ij = v[pairs.i] - v[pairs.j]
    return pairs.sum_j(m[pairs.j] * np.einsum("pk,pk->p", v_ij, pairs.gradW))


def _fluid_pairs(pairs: Pairs, is_wall: np.ndarray) -> np.ndarray:
    """Mask of the pairs between two fluid particles: the diffusion acts in the fluid only."""
    return ~is_wall[pairs.i] & ~is_wall[pairs.j]


def diffusion_molteni(pairs: Pairs, rho: np.ndarray, V: np.ndarray, is_wall: np.ndarray,
                      delta: float, h: float, c0: float) -> np.ndarray:
    """D_i = delta h c0 sum_j psi_ij . gradW_ij V_j, psi_ij = 2 (rho_j - rho_i) x_ji / r_ij^2
    (Molteni & Colagrossi 2009, Comput. Phys. Commun. 180, 861, eq. 9), over fluid pairs.

    With gradW_ij = (W'/r) x_ij, psi_ij . gradW_ij = -2 (rho_j - rho_i) W'/r: a Laplacian of rho,
    finite at r -> 0. The pair terms V_i V_j (...) are antisymmetric, so sum_i V_i D_i = 0."""
    return _diffusion(pairs, rho[pairs.j] - rho[pairs.i], V, is_wall, delta, h, c0)


def diffusion_fourtakas(pairs: Pairs, rho: np.ndarray, V: np.ndarray, is_wall: np.ndarray,
                        delta: float, h: float, c0: float, g: np.ndarray, rho0: float, k: float,
                        gamma: float) -> np.ndarray:
    """Molteni's term with rho_j - rho_i less its hydrostatic part rho^H_ij
    = rho0 ((1 + rho0 (-g . x_ij) / k)^(1/gamma) - 1), the density step of the Tait column between
    the two heights (Fourtakas et al. 2019, Comput. Fluids 190, 346, eqs. 15-17): a column at rest
    in Tait balance is not diffused, where Molteni's term pulls it towards uniform density.
    Written as expm1(log1p(u)/gamma), u = rho0 (-g . x_ij)/k ~ 1e-4: (1 + u)^(1/gamma) - 1 would cancel
    all but the last few digits."""
    hydrostatic = rho0 * np.expm1(np.log1p(rho0 * -(pairs.dx @ g) / k) / gamma)
    return _diffusion(pairs, rho[pairs.j] - rho[pairs.i] - hydrostatic, V, is_wall, delta, h, c0)


def renormalised_gradient(pairs: Pairs, rho: np.ndarray, V: np.ndarray, L: np.ndarray) -> np.ndarray:
    """grad rho_i^L = sum_j (rho_j - rho_i) L_i gradW_ij V_j, L_i the Bonet & Lok matrix
    (reference/correction.py) of the same neighbours: exact for a linear density field (Antuono et al.
    2010). The diffusion passes V = 0 for walls, so both sums run over fluid neighbours."""
    terms = ((rho[pairs.j] - rho[pairs.i]) * V[pairs.j])[:, None] * np.einsum("pab,pb->pa", L[pairs.i], pairs.gradW)
    return pairs.sum_j(terms)


def diffusion_antuono(pairs: Pairs, rho: np.ndarray, V: np.ndarray, is_wall: np.ndarray,
                      delta: float, h: float, c0: float) -> np.ndarray:
    """Molteni's term with rho_j - rho_i less 1/2 (grad rho_i^L + grad rho_j^L) . x_ji, the part of the
    difference a linear density field explains (Antuono et al. 2010, Comput. Phys. Commun. 181, 532,
    eq. 8): a smooth field is left alone to second order, and the hydrostatic column's linear density
    step too, without naming gravity. Over fluid pairs, like the others; the gradient and its matrix L_i
    over fluid neighbours (the wall particles' density is the wall model's, not the fluid's)."""
    V_fluid = np.where(is_wall, 0.0, V)
    G = renormalised_gradient(pairs, rho, V_fluid, correction_matrices(pairs, V_fluid, is_wall))
    linear = 0.5 * np.einsum("pk,pk->p", G[pairs.i] + G[pairs.j], -pairs.dx)  # . x_ji
    return _diffusion(pairs, rho[pairs.j] - rho[pairs.i] - linear, V, is_wall, delta, h, c0)


def _diffusion(pairs: Pairs, difference: np.ndarray, V: np.ndarray, is_wall: np.ndarray,
               delta: float, h: float, c0: float) -> np.ndarray:
    """delta h c0 sum_j 2 difference_ij (-W'/r) V_j over fluid pairs, 0 for wall particles."""
    dW_r = pairs.kernel.dW_over_r(pairs.r)
    terms = np.where(_fluid_pairs(pairs, is_wall), -2.0 * difference * dW_r * V[pairs.j], 0.0)
    return delta * h * c0 * pairs.sum_j(terms)
