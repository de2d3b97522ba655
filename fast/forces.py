"""Lecture step 3 for the fast engine: one inlined pair function per force term, named as in
reference/forces.py, and the loop that composes them under the compile-time flags.

Notation (docs/physics.md): x_ij = x_i - x_j, v_ij = v_i - v_j, V_j = m_j / rho_j,
gradW_ij = (W'(r)/r) x_ij, lapW_ij = W'' + (d-1) W'/r (slip 3). Accelerations a_i = f_i / rho_i
(slip 1). A term along gradW_ij returns the scalar c_ij of its share a_i += c_ij x_ij; a term along
the velocities returns its share of a_i by component. The loop adds them in one fixed order (the
velocity terms, then all c_ij through one coefficient times x_ij); fastmath fuses multiply-adds, so
another grouping of the same sums would change the last bits (docs/architecture.md, the fast
engine's performance notes).
"""

from __future__ import annotations

import math
from typing import Callable

import numba
from numba import prange

from sph.fast.continuity import DIFFUSION_SCALE, difference_velocity_free
from sph.fast.correction import apply, gradient_pair, inverse, moments_pair, write_row
from sph.fast.eos import hydrostatic_coefficients
from sph.fast.flags import ARTIFICIAL, FASTMATH, LAPLACIAN, MORRIS, Flags
from sph.fast.geometry import components, separation, unsigned
from sph.fast.jit import loop
from sph.fast.kernels import shape
from sph.fast.shifting import SUMS, shift_pair


def gravity_ramp(t: float, duration: float | None) -> float:
    """The damped start's factor on g, once per evaluation (not per particle):
    (1 + sin(pi (t/T - 1/2)))/2 for t < T, then 1 (Adami, Hu & Adams 2012, section 4.1)."""
    if duration is None or t >= duration:
        return 1.0
    return 0.5 * (1.0 + math.sin(math.pi * (t / duration - 0.5)))


def velocity_damping_rate(t: float, rate: float, duration: float) -> float:
    """zeta(t) = rate (1 + cos(pi t/T))/2 for t < T, then 0: the damped start's velocity model, whose
    term a_i = -zeta v_i the force loop adds (``velocity_damping``)."""
    return 0.5 * rate * (1.0 + math.cos(math.pi * t / duration)) if t < duration else 0.0


@numba.njit(cache=True, inline="always")
def velocity_damping(zeta, v_i):
    """a_i = -zeta(t) v_i, the damped start's velocity model (docs/physics.md, remedies)."""
    return -zeta * v_i[0], -zeta * v_i[1], -zeta * v_i[2]


@numba.njit(cache=True, inline="always")
def gravity(g):
    """f_i = rho_i g, so a_i = g (lecture step 3, first term)."""
    return g[0], g[1], g[2]


@numba.njit(cache=True, inline="always")
def pressure_lecture(p_i, V_i, p_j, V_j, rho_i, dW_r):
    """f_i = -sum_j 1/2 (p_i V_i + p_j V_j) gradW_ij (lecture step 3); a_i = f_i / rho_i. Returns c_ij."""
    return -(0.5 * (p_i * V_i + p_j * V_j) * dW_r / rho_i)


@numba.njit(cache=True, inline="always")
def pressure_monaghan(m_j, p_over_rho2_i, p_over_rho2_j, dW_r):
    """a_i = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) gradW_ij (Monaghan 1992, eq. 3.3). Returns c_ij."""
    return -(m_j * (p_over_rho2_i + p_over_rho2_j) * dW_r)


@numba.njit(cache=True, inline="always")
def viscosity_laplacian(mu, lapW, rho_i, V_i, V_j, v_i, v_j):
    """f_i = sum_j mu/2 (v_j V_j - v_i V_i) lapW_ij (lecture step 3, last term); a_i = f_i / rho_i."""
    factor = 0.5 * mu * lapW / rho_i
    return (factor * (v_j[0] * V_j - v_i[0] * V_i), factor * (v_j[1] * V_j - v_i[1] * V_i),
            factor * (v_j[2] * V_j - v_i[2] * V_i))


@numba.njit(cache=True, inline="always")
def viscosity_laplacian_symmetric(mu, lapW, rho_i, V_j, v_ij):
    """a_i = mu/rho_i sum_j V_j (v_j - v_i) lapW_ij: the monaghan formulation's Laplacian viscosity
    (Mueller, Charypar & Gross 2003, Proc. SCA), pair force antisymmetric for any masses."""
    factor = -mu * V_j * lapW / rho_i  # times v_ij = v_i - v_j
    return factor * v_ij[0], factor * v_ij[1], factor * v_ij[2]


@numba.njit(cache=True, inline="always")
def viscosity_morris(m_j, mu, rho_i, rho_j, r2, dW_r, eta2, v_ij):
    """a_i = sum_j m_j (mu_i + mu_j)/(rho_i rho_j) (x_ij . gradW_ij)/(r_ij^2 + 0.01 h^2) v_ij
    (Morris, Fox & Zhu 1997, J. Comput. Phys. 136, 214, eq. 8; constant mu); eta2 = 0.01 h^2."""
    # x_ij . gradW_ij = r^2 W'/r; one division
    factor = m_j * 2.0 * mu * (r2 * dW_r) / ((rho_i * rho_j) * (r2 + eta2))
    return factor * v_ij[0], factor * v_ij[1], factor * v_ij[2]


@numba.njit(cache=True, inline="always")
def viscosity_artificial(m_j, alpha, c0, h, eta2, rho_i, rho_j, r2, dW_r, v_ij, x_ij):
    """a_i = -sum_j m_j Pi_ij gradW_ij, Pi_ij = -alpha c0 mu_ij / rho_ij for v_ij . x_ij < 0 (else 0),
    mu_ij = h v_ij . x_ij / (r_ij^2 + 0.01 h^2), rho_ij = (rho_i + rho_j)/2 (Monaghan 1992, Annu. Rev.
    Astron. Astrophys. 30, 543, eq. 4.1 with beta = 0 and c0 as the sound speed). Returns c_ij.

    Written without a branch: min(v_ij . x_ij, 0) makes a receding pair's term an exact zero. In a
    flowing state the sign is a coin toss per pair, and the mispredicted branch cost the force pass a
    third of its time (1e5 particles, random velocities: 172 -> 116 ns per particle, same bits).
    mu_ij / rho_ij is one division, not two: the force pass 0.93-0.98 of its time (N = 1e5, every
    remedy, medians of 21 interleaved calls)."""
    v_dot_x = min(v_ij[0] * x_ij[0] + v_ij[1] * x_ij[1] + v_ij[2] * x_ij[2], 0.0)
    pi_ij = -alpha * c0 * (h * v_dot_x) / ((r2 + eta2) * (0.5 * (rho_i + rho_j)))  # -alpha c0 mu_ij / rho_ij
    return -(m_j * pi_ij * dW_r)


@numba.njit(cache=True, inline="always")
def share_dot(s, u, DIM):
    """s . u over the first DIM components, in component order (as the budget's power_sums)."""
    out = s[0] * u[0]
    if DIM > 1:
        out += s[1] * u[1]
    if DIM > 2:
        out += s[2] * u[2]
    return out


# The forces pass reads a particle's values from one row of a packed array, not from six arrays: all of a
# neighbour's values in one or two cache lines. With the packing, the plain step's per-particle and forces passes
# at N = 1e5 take 0.81-0.92 of their time on six arrays (docs/architecture.md, the fast engine's performance
# notes). The columns, each present only where a term of the flags reads it: X and VEL (DIM each), RHO, MASS,
# WALL (1.0 for a wall particle), P_RHO2 (p/rho^2: the monaghan pressure), VOLUME (m/rho), PRESSURE.
ROW_COLUMNS = ("X", "VEL", "RHO", "MASS", "WALL", "P_RHO2", "VOLUME", "PRESSURE")


def row_columns(flags: Flags) -> tuple[tuple[int, ...], int]:
    """Where each of ROW_COLUMNS starts in a packed row (-1: not read for these flags), and the row's width."""
    lecture_pressure = flags.pressure and flags.lecture
    volume = (lecture_pressure or flags.viscosity == LAPLACIAN or flags.correction or flags.gradient_at_forces
              or flags.term_at_forces)
    widths = {"X": flags.dim, "VEL": flags.dim, "RHO": 1, "MASS": 1, "WALL": 1,
              "P_RHO2": 1 if flags.pressure and not flags.lecture else 0, "VOLUME": 1 if volume else 0,
              "PRESSURE": 1 if lecture_pressure else 0}
    starts, width = [], 0
    for name in ROW_COLUMNS:
        starts.append(width if widths[name] else -1)
        width += widths[name]
    return tuple(starts), width


def compile_per_particle(flags: Flags) -> Callable:
    """The pass that packs each particle's row for the forces pass, for one set of flags."""
    DIM = flags.dim
    X, VEL, RHO, MASS, WALL, P_RHO2, VOLUME, PRESSURE_COL = row_columns(flags)[0]

    @loop
    def per_particle(x, v, m, rho, p, is_wall, V, P):
        """V_i = m_i / rho_i and p_i / rho_i^2, once per evaluation instead of once per pair, and row i
        of the packed rows P (``row_columns``; ``v`` the velocities the wall model gives the walls)."""
        for i in prange(len(m)):
            V[i] = m[i] / rho[i]
            for comp in range(DIM):
                P[i, X + comp] = x[i, comp]
                P[i, VEL + comp] = v[i, comp]
            P[i, RHO] = rho[i]
            P[i, MASS] = m[i]
            P[i, WALL] = 1.0 if is_wall[i] else 0.0
            if P_RHO2 >= 0:
                P[i, P_RHO2] = p[i] / (rho[i] * rho[i])
            if VOLUME >= 0:
                P[i, VOLUME] = V[i]
            if PRESSURE_COL >= 0:
                P[i, PRESSURE_COL] = p[i]

    return per_particle


def compile_forces(flags: Flags) -> Callable:
    """The force pass for one set of flags: only the terms of the effects the scene names."""
    KERNEL, DIM = flags.kernel, flags.dim
    PX, PY, PZ = flags.periodic
    LECTURE, PRESSURE, GRAVITY, VISCOSITY = flags.lecture, flags.pressure, flags.gravity, flags.viscosity
    DAMPING, CORRECTION, WALLS, SHIFT = flags.damping, flags.correction, flags.walls, flags.shifting
    DIFFUSION, GRADIENT, TERM = flags.diffusion, flags.gradient_at_forces, flags.term_at_forces
    TERMS = flags.hydrostatic_terms  # Fourtakas's series (fast/eos.py)
    _, VEL, RHO, MASS, WALL, P_RHO2, VOLUME, PRESSURE_COL = row_columns(flags)[0]  # X = 0: separation(P, ...)

    @loop(fastmath=FASTMATH)
    def forces(P, offsets, neighbours, box, g, params, a, shift_sums, rows, D):
        """a_i = gravity + pressure term + viscosity term for every fluid particle i, 0 for walls, from the
        particles' packed rows P (``row_columns``; a wall's velocity is the one its model gives it); with
        CORRECTION the pressure term along L_i gradW_ij, L_i = M_i^(-1) taken here (below). Returns the
        energy budget's (sum_i m_i s_i . v_i, sum_i m_i s_i . a_i) over the fluid (sph/core/budget.py: power_sums) for
        the viscosity's share s_i of a_i and for the walls' own share of the pressure term (zeros for a
        term the scene lacks): summed here, the shares are never stored. With SHIFT, ``shift_sums`` the particle
        shift's sums at these positions (fast/shifting.py), which saves the shift its own pass; with
        GRADIENT, Antuono's ``rows``, with the renormalised density gradient over the fluid neighbours
        (fast/correction.py), and with TERM, ``D`` Molteni's or Fourtakas's diffusion term D_i
        (fast/continuity.py), which save the density rate at these positions a pass or its diffusion.

        The kernel correction's L_i is i's own, the same for all its neighbours, so
        sum_j c_ij L_i x_ij = L_i sum_j c_ij x_ij: the loop sums c_ij x_ij and M_i = sum_j V_j x_ji (x)
        gradW_ij together and applies L_i after them, which saves the correction its own pass."""
        h, norm, support2 = params.h, params.norm, params.support2
        mu, alpha, c0 = params.mu, params.alpha, params.c0
        grad_norm = norm / (h * h)  # W'/r = C_d / h^(d+2) * (w'/q)
        eta2 = 0.01 * h * h
        inv_rho0 = 1.0 / params.rho0
        w_self = shape(0.0, KERNEL, DIM)[0] * norm
        scale = DIFFUSION_SCALE * params.delta * h * c0  # the diffusion's -2 delta h c0 (fast/continuity.py)
        rho0, k, inv_gamma = params.rho0, params.k, 1.0 / params.gamma
        series = hydrostatic_coefficients(rho0, k, inv_gamma)
        visc_power = 0.0  # the budget's sums (prange reductions)
        visc_drift = 0.0
        wall_power = 0.0
        wall_drift = 0.0
        for i in prange(len(P)):
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            s0 = 0.0  # the viscosity's share
            s1 = 0.0
            s2 = 0.0
            w0 = 0.0  # the walls' own share of the pressure term
            w1 = 0.0
            w2 = 0.0
            q0 = 0.0  # the shift's weighted gradient and completeness
            q1 = 0.0
            q2 = 0.0
            fill = P[i, MASS] * inv_rho0 * w_self if SHIFT else 0.0
            b0 = 0.0  # the pressure term's sum_j c_ij x_ij, before L_i (CORRECTION)
            b1 = 0.0
            b2 = 0.0
            M_c = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # the correction's moments M_i, every neighbour
            M_f = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # Antuono's moments and gradient sum, fluid neighbours
            g_f = (0.0, 0.0, 0.0)
            diffusion = 0.0  # Molteni's or Fourtakas's sum, fluid neighbours
            if P[i, WALL] != 0.0:
                if GRADIENT:
                    write_row(rows, i, P[i, RHO], 0.0, (0.0, 0.0, 0.0), DIM)
                if TERM:
                    D[i] = 0.0
                if SHIFT:
                    for comp in range(SUMS):
                        shift_sums[i, comp] = 0.0
                for comp in range(DIM):
                    a[i, comp] = 0.0
                continue
            rho_i = P[i, RHO]
            V_i = P[i, VOLUME] if VOLUME >= 0 else 0.0  # read by the terms that have the column
            v_i = components(P, i, DIM, VEL)
            for t in range(offsets[i], offsets[i + 1]):
                j = neighbours[unsigned(t)]
                d0, d1, d2, r2 = separation(P, i, j, box, DIM, PX, PY, PZ)
                if r2 >= support2:
                    continue
                w, dw_q, d2w = shape(math.sqrt(r2) / h, KERNEL, DIM)
                dW_r = dw_q * grad_norm  # W'(r)/r
                rho_j = P[j, RHO]
                v_j = components(P, j, DIM, VEL)
                v_ij = (v_i[0] - v_j[0], v_i[1] - v_j[1], v_i[2] - v_j[2])
                coef = 0.0  # a_i += coef x_ij: the terms along gradW_ij
                along_v = (0.0, 0.0, 0.0)  # a_i += along_v: the terms along the velocities
                if PRESSURE:
                    if LECTURE:
                        c_p = pressure_lecture(P[i, PRESSURE_COL], V_i, P[j, PRESSURE_COL], P[j, VOLUME], rho_i, dW_r)
                    else:
                        c_p = pressure_monaghan(P[j, MASS], P[i, P_RHO2], P[j, P_RHO2], dW_r)
                    if CORRECTION:  # gradW_ij -> L_i gradW_ij: L_i applied to the sum after the loop
                        b0 += c_p * d0
                        b1 += c_p * d1
                        b2 += c_p * d2
                        M_c = moments_pair(M_c, P[j, VOLUME] * dW_r, d0, d1, d2)
                    else:
                        coef += c_p
                    if WALLS and P[j, WALL] != 0.0:  # the p_j half alone (reference/forces.py: wall_pressure)
                        if LECTURE:
                            c_w = pressure_lecture(0.0, V_i, P[j, PRESSURE_COL], P[j, VOLUME], rho_i, dW_r)
                        else:
                            c_w = pressure_monaghan(P[j, MASS], 0.0, P[j, P_RHO2], dW_r)
                        w0 += c_w * d0  # with CORRECTION, L_i applied after the loop
                        w1 += c_w * d1
                        w2 += c_w * d2
                if VISCOSITY == LAPLACIAN:
                    lapW = (d2w + (DIM - 1) * dw_q) * grad_norm  # W'' + (d-1) W'/r
                    if LECTURE:
                        along_v = viscosity_laplacian(mu, lapW, rho_i, V_i, P[j, VOLUME], v_i, v_j)
                    else:
                        along_v = viscosity_laplacian_symmetric(mu, lapW, rho_i, P[j, VOLUME], v_ij)
                elif VISCOSITY == MORRIS:
                    along_v = viscosity_morris(P[j, MASS], mu, rho_i, rho_j, r2, dW_r, eta2, v_ij)
                elif VISCOSITY == ARTIFICIAL:
                    c_v = viscosity_artificial(P[j, MASS], alpha, c0, h, eta2, rho_i, rho_j, r2, dW_r, v_ij,
                                               (d0, d1, d2))
                    coef += c_v
                    s0 += c_v * d0
                    s1 += c_v * d1
                    s2 += c_v * d2
                if VISCOSITY == LAPLACIAN or VISCOSITY == MORRIS:  # compile-time: no adds of zeros otherwise
                    a0 += along_v[0]
                    a1 += along_v[1]
                    a2 += along_v[2]
                    s0 += along_v[0]
                    s1 += along_v[1]
                    s2 += along_v[2]
                a0 += coef * d0
                a1 += coef * d1
                a2 += coef * d2
                if SHIFT:
                    c_s, f_s = shift_pair(w * norm, dW_r, params.w_dx, P[j, MASS] * inv_rho0)
                    q0 += c_s * d0
                    q1 += c_s * d1
                    q2 += c_s * d2
                    fill += f_s
                if GRADIENT and P[j, WALL] == 0.0:
                    dW_V = P[j, VOLUME] * dW_r
                    M_f = moments_pair(M_f, dW_V, d0, d1, d2)
                    g_f = gradient_pair(g_f, rho_j - rho_i, dW_V, d0, d1, d2)
                if TERM and P[j, WALL] == 0.0:
                    diffusion += difference_velocity_free(DIFFUSION, TERMS, rho_i, rho_j, d0, d1, d2, g, series, rho0,
                                                          k, inv_gamma) * (dW_r * P[j, VOLUME])
            if CORRECTION:
                L_i = inverse(M_c[0], M_c[1], M_c[2], M_c[3], M_c[4], M_c[5], DIM)
                c_0, c_1, c_2 = apply(L_i, (b0, b1, b2))
                a0 += c_0
                a1 += c_1
                a2 += c_2
                if WALLS:
                    w0, w1, w2 = apply(L_i, (w0, w1, w2))
            if GRADIENT:
                G_i = apply(inverse(M_f[0], M_f[1], M_f[2], M_f[3], M_f[4], M_f[5], DIM), g_f)
                write_row(rows, i, rho_i, V_i, G_i, DIM)
            if TERM:
                D[i] = scale * diffusion
            if GRAVITY:
                g0, g1, g2 = gravity(g)
                a0 += g0
                a1 += g1
                a2 += g2
            if DAMPING:
                z0, z1, z2 = velocity_damping(params.zeta, v_i)
                a0 += z0
                a1 += z1
                a2 += z2
            a[i, 0] = a0
            if DIM > 1:
                a[i, 1] = a1
            if DIM > 2:
                a[i, 2] = a2
            if VISCOSITY != 0:
                visc_power += P[i, MASS] * share_dot((s0, s1, s2), v_i, DIM)
                visc_drift += P[i, MASS] * share_dot((s0, s1, s2), (a0, a1, a2), DIM)
            if WALLS:
                wall_power += P[i, MASS] * share_dot((w0, w1, w2), v_i, DIM)
                wall_drift += P[i, MASS] * share_dot((w0, w1, w2), (a0, a1, a2), DIM)
            if SHIFT:
                shift_sums[i, 0] = q0
                shift_sums[i, 1] = q1
                shift_sums[i, 2] = q2
                shift_sums[i, 3] = fill
        return visc_power, visc_drift, wall_power, wall_drift

    return forces
