"""Continuity density for the fast engine: d rho_i/dt from the continuity equation, with the
scene's density diffusion (delta-SPH), as one loop over the neighbour list's pairs, each taken once
like the density pass's (docs/physics.md, remedies; fast/density.py). Compiled only for scenes with
``discretisation.density = "continuity"``."""

from __future__ import annotations

import math
from typing import Callable

import numba
from numba import prange

from sph.fast.correction import RHO, VOLUME, row_gradient
from sph.fast.eos import hydrostatic_coefficients, hydrostatic_density_step, tait_pressure
from sph.fast.flags import ANTUONO, FASTMATH, MOLTENI, Flags
from sph.fast.geometry import components, separation, unsigned
from sph.fast.jit import loop
from sph.fast.kernels import shape
from sph.fast.neighbours import chunks_of_colour, colours, pair_symmetric


@numba.njit(cache=True, inline="always")
def continuity_rate(m_j, v_dot_x, dW_r):
    """m_j v_ij . gradW_ij = m_j (v_ij . x_ij) W'/r: one term of d rho_i/dt (Monaghan 1992, eq. 2.17)."""
    return m_j * v_dot_x * dW_r


# D_i = delta h c0 sum_j psi_ij . gradW_ij V_j with psi_ij . gradW_ij = -2 difference_ij W'/r: the loops sum
# difference_ij (W'/r) V_j and multiply by DIFFUSION_SCALE delta h c0 once per particle (reference/density.py).
DIFFUSION_SCALE = -2.0


@numba.njit(cache=True, inline="always")
def difference_molteni(rho_i, rho_j):
    """rho_j - rho_i: Molteni & Colagrossi's (2009) psi_ij = 2 (rho_j - rho_i) x_ji / r^2."""
    return rho_j - rho_i


@numba.njit(cache=True, inline="always")
def difference_fourtakas(rho_i, rho_j, g_dot_x, c, TERMS, rho0, k, inv_gamma):
    """Molteni's difference less rho^H_ij = rho0 ((1 + rho0 (-g . x_ij)/k)^(1/gamma) - 1), its hydrostatic
    part (Fourtakas et al. 2019, eqs. 15-17), by fast/eos.py's series c of TERMS terms (or its closed form)."""
    return rho_j - rho_i - hydrostatic_density_step(-g_dot_x, c, TERMS, rho0, k, inv_gamma)


@numba.njit(cache=True, inline="always")
def difference_velocity_free(DIFFUSION, TERMS, rho_i, rho_j, d0, d1, d2, g, c, rho0, k, inv_gamma):
    """Molteni's or Fourtakas's difference (DIFFUSION, a compile-time code; TERMS and c: Fourtakas's
    series), the two that need only positions and densities: the continuity pass takes it, or the
    forces pass for the Euler schemes."""
    if DIFFUSION == MOLTENI:
        return difference_molteni(rho_i, rho_j)
    return difference_fourtakas(rho_i, rho_j, g[0] * d0 + g[1] * d1 + g[2] * d2, c, TERMS, rho0, k, inv_gamma)


@numba.njit(cache=True, inline="always")
def difference_antuono(rho_i, rho_j, G_sum_dot_x):
    """Molteni's difference less 1/2 (grad rho_i^L + grad rho_j^L) . x_ji, the part a linear density
    field explains (Antuono et al. 2010, eq. 8); G_sum_dot_x = (G_i + G_j) . x_ij = -(...) . x_ji."""
    return rho_j - rho_i + 0.5 * G_sum_dot_x


def compile_continuity(flags: Flags) -> Callable:
    """The continuity pass for one set of flags."""
    KERNEL, DIM = flags.kernel, flags.dim
    PX, PY, PZ = flags.periodic
    DIFFUSION, ADAMI, CLAMP, TERMS = flags.diffusion, flags.adami, flags.clamp, flags.hydrostatic_terms
    GIVEN = flags.term_at_forces  # D_i taken by the forces pass
    SUMS_D = DIFFUSION != 0 and not GIVEN  # this pass sums the diffusion
    SYMMETRIC = pair_symmetric(flags.periodic)
    COLOURS = colours(flags.periodic)  # chunks of one colour run in parallel (fast/density.py)

    @loop(fastmath=FASTMATH)
    def continuity(x, v, m, rho, V, is_wall, offsets, upper, neighbours, chunks, box, g, params, rows, drho, D):
        """d rho_i/dt = sum_j m_j v_ij . gradW_ij + delta h c0 sum_{j fluid} psi_ij . gradW_ij V_j for
        every particle (walls at rest; the diffusion between fluid particles only); 0 for Adami
        walls, whose density the wall model sets. With diffusion ``D`` gets its term D_i alone, or
        holds it where the forces pass took it at these positions and densities (GIVEN: the Euler
        schemes, Molteni's and Fourtakas's terms, which do not depend on the velocities); Antuono's
        reads the renormalised density gradients, with rho_j and V_j, from Antuono's ``rows``
        (fast/correction.py; density_gradient, or the forces pass), where a wall's V_j = 0 leaves it out.

        Returns the energy budget's diffusion power sum_i m_i (p_i / rho_i^2) D_i over the fluid, p_i
        from rho_i by the scene's EOS (0 without diffusion; sph/core/budget.py).

        Pair-symmetric like the density pass (fast/density.py): a pair is taken once, by its lower
        particle, in chunks of one colour at a time. v_ji . gradW_ji = v_ij . gradW_ij, so j's rate
        term is i's with m_i; Antuono's difference changes sign from j's side (rows[:, RHO] is rho);
        Molteni's and Fourtakas's are taken again from j's side (Fourtakas's hydrostatic part is not
        odd in x_ij to the last bit)."""
        h, norm, support2 = params.h, params.norm, params.support2
        grad_norm = norm / (h * h)  # W'/r = C_d / h^(d+2) * (w'/q)
        scale = DIFFUSION_SCALE * params.delta * h * params.c0
        rho0, k, inv_gamma = params.rho0, params.k, 1.0 / params.gamma
        series = hydrostatic_coefficients(rho0, k, inv_gamma)  # Fourtakas's series
        gamma, background = params.gamma, params.background
        for i in prange(len(m)):  # the sums, added to from both sides of a pair
            drho[i] = 0.0
            if SUMS_D:
                D[i] = 0.0
        for colour in range(COLOURS):
            for c in prange(chunks_of_colour(chunks, colour, COLOURS)):
                chunk = COLOURS * c + colour
                for i in range(chunks[chunk], chunks[chunk + 1]):
                    rate = 0.0
                    diffusion = 0.0
                    m_i = m[i]
                    rho_i = rho[i]
                    v_i = components(v, i, DIM)
                    fluid_i = not is_wall[i]
                    G_i = row_gradient(rows, i, DIM) if DIFFUSION == ANTUONO else (0.0, 0.0, 0.0)
                    V_fluid_i = rows[i, VOLUME] if DIFFUSION == ANTUONO else 0.0
                    for t in range(upper[i] if SYMMETRIC else offsets[i], offsets[i + 1]):
                        j = neighbours[unsigned(t)]
                        d0, d1, d2, r2 = separation(x, i, j, box, DIM, PX, PY, PZ)
                        if r2 >= support2:
                            continue
                        dW_r = shape(math.sqrt(r2) / h, KERNEL, DIM)[1] * grad_norm
                        v_j = components(v, j, DIM)
                        v_dot_x = (v_i[0] - v_j[0]) * d0 + (v_i[1] - v_j[1]) * d1 + (v_i[2] - v_j[2]) * d2
                        rate += continuity_rate(m[j], v_dot_x, dW_r)
                        if SYMMETRIC:
                            drho[j] += continuity_rate(m_i, v_dot_x, dW_r)
                        if SUMS_D and DIFFUSION == ANTUONO and fluid_i:  # a wall i: V_i = 0, no sum of its own
                            G_j = row_gradient(rows, j, DIM)
                            difference = difference_antuono(rho_i, rows[j, RHO], (G_i[0] + G_j[0]) * d0
                                                            + (G_i[1] + G_j[1]) * d1 + (G_i[2] + G_j[2]) * d2)
                            flux = difference * dW_r
                            diffusion += flux * rows[j, VOLUME]
                            if SYMMETRIC:  # a wall j's sum is dropped below
                                D[j] -= flux * V_fluid_i
                        elif SUMS_D and fluid_i and not is_wall[j]:
                            difference = difference_velocity_free(DIFFUSION, TERMS, rho_i, rho[j], d0, d1, d2, g,
                                                                  series, rho0, k, inv_gamma)
                            diffusion += difference * (dW_r * V[j])
                            if SYMMETRIC:
                                D[j] += difference_velocity_free(DIFFUSION, TERMS, rho[j], rho_i, -d0, -d1, -d2, g,
                                                                 series, rho0, k, inv_gamma) * (dW_r * V[i])
                    drho[i] += rate
                    if SUMS_D and fluid_i:
                        D[i] += diffusion
        power = 0.0  # a prange reduction
        for i in prange(len(m)):
            if SUMS_D and is_wall[i]:  # the diffusion is between fluid particles
                D[i] = 0.0
            if ADAMI and is_wall[i]:
                drho[i] = 0.0
            elif SUMS_D:
                D[i] = scale * D[i]
                drho[i] += D[i]
            elif GIVEN:
                drho[i] += D[i]
            if DIFFUSION != 0:  # D_i = 0 for a wall
                p_i = tait_pressure(rho[i], rho0, k, gamma, background)
                if CLAMP and p_i < 0.0:
                    p_i = 0.0
                power += m[i] * p_i / (rho[i] * rho[i]) * D[i]
        return power

    return continuity
