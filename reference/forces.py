"""Lecture step 3: the force terms, one function each, returned as accelerations dv_i/dt.

The lecture writes f_i as a sum of force *densities* (N/m^3) and then divides by m_i; the
dimensionally consistent acceleration is a_i = f_i / rho_i (slip 1, docs/physics.md). Terms of the
``lecture`` formulation therefore build f_i exactly as step 3 writes it and divide by rho_i.
Notation: V_j = m_j / rho_j, gradW_ij = grad_i W(|x_i - x_j|), lapW_ij its d-dimensional Laplacian.
"""

from __future__ import annotations

import numpy as np

from sph.reference.pairs import Pairs


class Fields:
    """Per-particle inputs of step 3: masses, densities, pressures and velocities as the terms see them.

    ``v`` holds the fluid velocities and, for wall particles, the velocity the wall model assigns
    (zero for dummy walls, the no-slip extrapolation for Adami walls).
    """

    def __init__(self, m: np.ndarray, rho: np.ndarray, p: np.ndarray, v: np.ndarray, t: float = 0.0):
        self.m, self.rho, self.p, self.v, self.t = m, rho, p, v, t
        self.V = m / rho  # particle volume V_i = m_i / rho_i
        self.L: np.ndarray | None = None  # kernel correction matrices L_i (n, d, d), where the scene asks


def gravity_ramp(t: float, duration: float | None) -> float:
    """The damped start's factor on g: (1 + sin(pi (t/T - 1/2)))/2 for t < T, then 1 (Adami, Hu &
    Adams 2012, J. Comput. Phys. 231, 7057, section 4.1). 1 without a damped start (T None)."""
    if duration is None or t >= duration:
        return 1.0
    return 0.5 * (1.0 + np.sin(np.pi * (t / duration - 0.5)))


def gravity(pairs: Pairs, f: Fields, g: np.ndarray, ramp: float | None = None) -> np.ndarray:
    """f_i = rho_i g, so a_i = g (lecture step 3, first term); times the ramp's factor during a
    damped start of duration ``ramp``."""
    return np.broadcast_to(gravity_ramp(f.t, ramp) * g, f.v.shape).copy()


def velocity_damping(pairs: Pairs, f: Fields, rate: float, duration: float) -> np.ndarray:
    """a_i = -zeta(t) v_i, zeta(t) = rate (1 + cos(pi t/T))/2 for t < T, then 0: the velocity model of
    the damped start, a dynamic relaxation that drains the energy of a start out of balance and
    switches itself off smoothly (docs/physics.md, remedies)."""
    zeta = 0.5 * rate * (1.0 + np.cos(np.pi * f.t / duration)) if f.t < duration else 0.0
    return -zeta * f.v


def pressure_lecture(pairs: Pairs, f: Fields) -> np.ndarray:
    """f_i = -sum_j 1/2 (p_i V_i + p_j V_j) gradW_ij (lecture step 3); a_i = f_i / rho_i.

    Antisymmetric in force density; the total force sum_i V_i f_i vanishes only when all V are
    equal. Note the 1/2 of the lecture's averaging: on a regular lattice this term tends to
    -grad(p)/2, not -grad(p), because sum_j V_j gradW_ij -> 0 (see docs/guide.md).
    """
    i, j = pairs.i, pairs.j
    coefficient = 0.5 * (f.p[i] * f.V[i] + f.p[j] * f.V[j])
    force_density = -pairs.sum_j(coefficient[:, None] * pairs.gradW)
    return force_density / f.rho[:, None]


def pressure_monaghan(pairs: Pairs, f: Fields) -> np.ndarray:
    """a_i = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) gradW_ij (Monaghan 1992, eq. 3.3).

    Exactly antisymmetric in force (m_i a_i = -m_j a_j pairwise), so momentum is conserved for any
    masses; with summation density it is the Hamiltonian form (energy with the EOS's e(rho)).
    """
    i, j = pairs.i, pairs.j
    p_over_rho2 = f.p / f.rho**2
    coefficient = f.m[j] * (p_over_rho2[i] + p_over_rho2[j])
    return -pairs.sum_j(coefficient[:, None] * pairs.gradW)


def wall_pressure(pairs: Pairs, f: Fields, is_wall: np.ndarray, lecture: bool) -> np.ndarray:
    """The wall particles' own share of the pressure term (the energy budget's ``walls``, sph/core/budget.py):
    a_i = -sum_{j wall} m_j p_j/rho_j^2 gradW_ij (monaghan), -sum_{j wall} 1/2 p_j V_j gradW_ij / rho_i
    (lecture); ``pairs`` as the pressure term sees them (corrected where the scene corrects the kernel)."""
    j = pairs.j
    if lecture:
        coefficient = np.where(is_wall[j], 0.5 * f.p[j] * f.V[j] / f.rho[pairs.i], 0.0)
    else:
        coefficient = np.where(is_wall[j], f.m[j] * f.p[j] / f.rho[j] ** 2, 0.0)
    return -pairs.sum_j(coefficient[:, None] * pairs.gradW)


def viscosity_laplacian(pairs: Pairs, f: Fields, mu: float) -> np.ndarray:
    """f_i = sum_j mu/2 (v_j V_j - v_i V_i) lapW_ij (lecture step 3, last term); a_i = f_i / rho_i."""
    i, j = pairs.i, pairs.j
    difference = f.v[j] * f.V[j, None] - f.v[i] * f.V[i, None]
    force_density = pairs.sum_j(0.5 * mu * difference * pairs.lapW[:, None])
    return force_density / f.rho[:, None]


def viscosity_laplacian_symmetric(pairs: Pairs, f: Fields, mu: float) -> np.ndarray:
    """a_i = mu/rho_i sum_j V_j (v_j - v_i) lapW_ij: the Laplacian-of-kernel viscosity of the
    ``monaghan`` formulation (Mueller, Charypar & Gross 2003, Proc. SCA, viscosity force
    f_i = mu sum_j m_j (v_j - v_i)/rho_j lapW_ij, divided by rho_i).

    The lecture's mu/2 (v_j V_j - v_i V_i) conserves momentum only for equal volumes; here the pair
    force m_i a_i = mu V_i V_j (v_j - v_i) lapW_ij is antisymmetric for any masses, as the
    formulation promises (docs/physics.md). On a lattice it tends to mu lap(v)/rho, not half of it.
    """
    i, j = pairs.i, pairs.j
    coefficient = mu * f.V[j] * pairs.lapW / f.rho[i]
    return pairs.sum_j(coefficient[:, None] * (f.v[j] - f.v[i]))


def viscosity_morris(pairs: Pairs, f: Fields, mu: float, h: float) -> np.ndarray:
    """a_i = sum_j m_j (mu_i + mu_j)/(rho_i rho_j) (x_ij . gradW_ij)/(r_ij^2 + 0.01 h^2) v_ij.

    Morris, Fox & Zhu (1997), J. Comput. Phys. 136, 214, eq. (8); x_ij = x_i - x_j, v_ij = v_i - v_j,
    constant mu. A first derivative of W only, so it stays diffusive on disordered particles.
    """
    i, j = pairs.i, pairs.j
    x_dot_grad = np.einsum("pk,pk->p", pairs.dx, pairs.gradW)
    coefficient = f.m[j] * 2.0 * mu / (f.rho[i] * f.rho[j]) * x_dot_grad / (pairs.r**2 + 0.01 * h**2)
    return pairs.sum_j(coefficient[:, None] * (f.v[i] - f.v[j]))


def viscosity_artificial(pairs: Pairs, f: Fields, alpha: float, c0: float, h: float) -> np.ndarray:
    """a_i = -sum_j m_j Pi_ij gradW_ij, Pi_ij = -alpha c0 mu_ij / rho_ij for v_ij . x_ij < 0 (else 0).

    Monaghan (1992), Annu. Rev. Astron. Astrophys. 30, 543, eq. (4.1) with beta = 0 and the mean
    sound speed taken as c0; mu_ij = h v_ij . x_ij / (r_ij^2 + 0.01 h^2), rho_ij = (rho_i + rho_j)/2.
    """
    i, j = pairs.i, pairs.j
    v_dot_x = np.einsum("pk,pk->p", f.v[i] - f.v[j], pairs.dx)
    mu_ij = h * np.minimum(v_dot_x, 0.0) / (pairs.r**2 + 0.01 * h**2)
    pi_ij = -alpha * c0 * mu_ij / (0.5 * (f.rho[i] + f.rho[j]))
    return -pairs.sum_j((f.m[j] * pi_ij)[:, None] * pairs.gradW)
