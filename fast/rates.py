"""The fast engine's passes over particles: density (lecture step 1), EOS (step 2), Adami walls,
forces (step 3) and the step-6 interpolation, as gather loops parallel over particles (no atomics).

``compile_passes(flags)`` builds the loops for one set of compile-time flags (kernel, dimension,
periodic axes, formulation, the effects present, wall model). Every flag is a closure constant,
so Numba/LLVM remove the branches of effects the scene does not name: a scene without viscosity
runs a loop with no viscosity code in it. Physical parameters (h, k, mu, ...) are run-time
arguments, so changing dx or c0 does not recompile. fastmath (see FASTMATH) is on in the density
and force loops, without reassociation.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import numba
from numba import prange

from sph.core import registry
from sph.fast.cells import cell_index, n_pieces, neighbour_range
from sph.fast.geometry import minimum_image, separation
from sph.fast.kernels import shape

# fastmath in the density and force loops: fused multiply-add, reciprocals, and the promise of
# finite inputs (the run driver checks finiteness outside these loops). No "reassoc": the sums keep
# the order written, so the cross-check with the reference stays near 1e-15.
FASTMATH = {"contract", "arcp", "nsz", "nnan", "ninf"}
# Viscosity models as integer codes, in the registry's order; 0 = the scene names no viscosity.
NO_VISCOSITY = 0
VISCOSITY_CODES = {None: NO_VISCOSITY, **{name: code for code, name in enumerate(registry.VISCOSITY_MODELS, 1)}}
LAPLACIAN, MORRIS, ARTIFICIAL = (VISCOSITY_CODES[name] for name in ("laplacian", "morris", "artificial"))


class Flags(NamedTuple):
    """Everything that selects code rather than numbers; one compilation per distinct value."""
    kernel: int
    dim: int
    periodic: tuple[bool, bool, bool]
    lecture: bool      # formulation: lecture (True) or monaghan
    pressure: bool
    gravity: bool
    viscosity: int
    adami: bool
    clamp: bool


@numba.njit(cache=True, inline="always")
def tait(rho, rho0, k, gamma, background):
    """p = k ((rho/rho0)^gamma - 1) + p_b, with gamma = 7 as multiplications."""
    ratio = rho / rho0
    if gamma == 7.0:
        r2 = ratio * ratio
        power = r2 * r2 * r2 * ratio
    else:
        power = ratio**gamma
    return k * (power - 1.0) + background


@lru_cache(maxsize=None)
def compile_passes(flags: Flags):
    """The specialised loops for one set of flags (compiled on first call, cached on disk)."""
    KERNEL, DIM = flags.kernel, flags.dim
    PX, PY, PZ = flags.periodic
    LECTURE, PRESSURE, GRAVITY = flags.lecture, flags.pressure, flags.gravity
    VISCOSITY, ADAMI, CLAMP = flags.viscosity, flags.adami, flags.clamp
    PIECES = n_pieces(DIM)

    @numba.njit(cache=True, parallel=True, fastmath=FASTMATH)
    def density(x, m, offsets, neighbours, box, h, norm, support2, rho):
        """Step 1: rho_i = sum_j m_j W_ij over all particles, self term included."""
        w_self = shape(0.0, KERNEL, DIM)[0] * norm
        for i in prange(len(m)):
            total = m[i] * w_self
            for t in range(offsets[i], offsets[i + 1]):
                j = neighbours[t]
                d0, d1, d2, r2 = separation(x, i, j, box, DIM, PX, PY, PZ)
                if r2 < support2:
                    total += m[j] * (shape(math.sqrt(r2) / h, KERNEL, DIM)[0] * norm)
            rho[i] = total

    @numba.njit(cache=True, parallel=True)
    def pressure(rho, rho0, k, gamma, background, p):
        """Step 2: the Tait EOS for every particle (clamped at zero where the scene asks)."""
        for i in prange(len(rho)):
            value = tait(rho[i], rho0, k, gamma, background)
            if CLAMP and value < 0.0:
                value = 0.0
            p[i] = value

    @numba.njit(cache=True, parallel=True)
    def per_particle(m, rho, p, V, p_over_rho2):
        """V_i = m_i / rho_i and p_i / rho_i^2, once per evaluation instead of once per pair."""
        for i in prange(len(m)):
            V[i] = m[i] / rho[i]
            p_over_rho2[i] = p[i] / (rho[i] * rho[i])

    @numba.njit(cache=True, parallel=True)
    def adami_walls(x, v, rho, p, is_wall, offsets, neighbours, box, h, norm, support2, g,
                    rho0, k, gamma, background, v_eff):
        """Adami et al. (2012) eqs. (22)-(23): wall p from the fluid (+ hydrostatic term), wall rho
        from the inverse EOS, wall velocity -sum_f v_f W / sum_f W (no-slip, walls at rest)."""
        for i in prange(len(rho)):
            if not is_wall[i]:
                continue
            weight = 0.0
            p_sum = 0.0
            u0 = 0.0
            u1 = 0.0
            u2 = 0.0
            for t in range(offsets[i], offsets[i + 1]):
                j = neighbours[t]
                if is_wall[j]:
                    continue
                d0, d1, d2, r2 = separation(x, i, j, box, DIM, PX, PY, PZ)
                if r2 < support2:
                    w = shape(math.sqrt(r2) / h, KERNEL, DIM)[0] * norm
                    weight += w
                    p_sum += p[j] * w + rho[j] * (d0 * g[0] + d1 * g[1] + d2 * g[2]) * w
                    u0 += v[j, 0] * w
                    if DIM > 1:
                        u1 += v[j, 1] * w
                    if DIM > 2:
                        u2 += v[j, 2] * w
            if weight > 0.0:
                pw = p_sum / weight
                v_eff[i, 0] = -u0 / weight
                if DIM > 1:
                    v_eff[i, 1] = -u1 / weight
                if DIM > 2:
                    v_eff[i, 2] = -u2 / weight
            else:
                pw = 0.0
                for a in range(DIM):
                    v_eff[i, a] = 0.0
            if PRESSURE:
                if CLAMP and pw < 0.0:
                    pw = 0.0
                p[i] = pw
                base = (pw - background) / k + 1.0
                rho[i] = rho0 * max(base, 1e-12) ** (1.0 / gamma)
            else:
                p[i] = 0.0

    @numba.njit(cache=True, parallel=True, fastmath=FASTMATH)
    def forces(x, v, m, rho, p, V, p_over_rho2, is_wall, offsets, neighbours, box, h, norm, support2, g,
               mu, alpha, c0, a):
        """Step 3: a_i = g + pressure term + viscosity term, for every fluid particle i.

        lecture:  a_i = -sum_j 1/2 (p_i V_i + p_j V_j) gradW_ij / rho_i
        monaghan: a_i = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) gradW_ij
        laplacian, lecture:  a_i = sum_j mu/2 (v_j V_j - v_i V_i) lapW_ij / rho_i
        laplacian, monaghan: a_i = sum_j mu V_j (v_j - v_i) lapW_ij / rho_i
        morris (1997):       a_i = sum_j m_j 2 mu/(rho_i rho_j) r W'(r)/(r^2 + 0.01 h^2) v_ij
        artificial (Monaghan 1992): a_i = -sum_j m_j Pi_ij gradW_ij, Pi_ij = -alpha c0 mu_ij / rho_ij
        """
        grad_norm = norm / (h * h)  # W'/r = C_d / h^(d+2) * (w'/q)
        eta2 = 0.01 * h * h
        for i in prange(len(m)):
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            if is_wall[i]:
                for comp in range(DIM):
                    a[i, comp] = 0.0
                continue
            rho_i = rho[i]
            V_i = V[i]
            pr2_i = p_over_rho2[i]
            vi0 = v[i, 0]
            vi1 = v[i, 1] if DIM > 1 else 0.0
            vi2 = v[i, 2] if DIM > 2 else 0.0
            for t in range(offsets[i], offsets[i + 1]):
                j = neighbours[t]
                d0, d1, d2, r2 = separation(x, i, j, box, DIM, PX, PY, PZ)
                if r2 >= support2:
                    continue
                q = math.sqrt(r2) / h
                w, dw_q, d2w = shape(q, KERNEL, DIM)
                dW_r = dw_q * grad_norm  # W'(r)/r
                rho_j = rho[j]
                coef = 0.0  # a_i += coef * (x_i - x_j)  (all gradW terms)
                if PRESSURE:
                    if LECTURE:
                        coef -= 0.5 * (p[i] * V_i + p[j] * V[j]) * dW_r / rho_i
                    else:
                        coef -= m[j] * (pr2_i + p_over_rho2[j]) * dW_r
                u0 = vi0 - v[j, 0]
                u1 = vi1 - v[j, 1] if DIM > 1 else 0.0
                u2 = vi2 - v[j, 2] if DIM > 2 else 0.0
                if VISCOSITY == LAPLACIAN:
                    lap = (d2w + (DIM - 1) * dw_q) * grad_norm  # W'' + (d-1) W'/r
                    V_j = V[j]
                    if LECTURE:  # the lecture's averaged form
                        factor = 0.5 * mu * lap / rho_i
                        a0 += factor * (v[j, 0] * V_j - vi0 * V_i)
                        if DIM > 1:
                            a1 += factor * (v[j, 1] * V_j - vi1 * V_i)
                        if DIM > 2:
                            a2 += factor * (v[j, 2] * V_j - vi2 * V_i)
                    else:  # symmetric in V_i V_j (Mueller et al. 2003): momentum for any masses
                        factor = -mu * V_j * lap / rho_i  # times v_ij = v_i - v_j
                        a0 += factor * u0
                        a1 += factor * u1
                        a2 += factor * u2
                elif VISCOSITY == MORRIS:
                    factor = m[j] * 2.0 * mu / (rho_i * rho_j) * (r2 * dW_r) / (r2 + eta2)
                    a0 += factor * u0
                    a1 += factor * u1
                    a2 += factor * u2
                elif VISCOSITY == ARTIFICIAL:
                    v_dot_x = u0 * d0 + u1 * d1 + u2 * d2
                    if v_dot_x < 0.0:
                        mu_ij = h * v_dot_x / (r2 + eta2)
                        pi_ij = -alpha * c0 * mu_ij / (0.5 * (rho_i + rho_j))
                        coef -= m[j] * pi_ij * dW_r
                a0 += coef * d0
                a1 += coef * d1
                a2 += coef * d2
            if GRAVITY:
                a0 += g[0]
                a1 += g[1]
                a2 += g[2]
            a[i, 0] = a0
            if DIM > 1:
                a[i, 1] = a1
            if DIM > 2:
                a[i, 2] = a2

    @numba.njit(cache=True, parallel=True)
    def interpolate(points, x, V, values, cell_lower, edge, count, start, periodic, box, h, norm,
                    support2, out, shepard):
        """Step 6: out[p] = sum_j values_j V_j W(|x_p - x_j|) (fluid particles), and sum_j V_j W."""
        n_values = values.shape[1]
        for s in prange(len(points)):
            c = cell_index(points, s, cell_lower, edge, count, DIM)
            for col in range(n_values + 1):
                out[s, col] = 0.0
            for kk in range(PIECES):
                lo, hi = neighbour_range(c, kk, start, count, periodic, DIM)
                for j in range(lo, hi):
                    d0 = minimum_image(points[s, 0] - x[j, 0], box[0], PX)
                    r2 = d0 * d0
                    if DIM > 1:
                        d1 = minimum_image(points[s, 1] - x[j, 1], box[1], PY)
                        r2 += d1 * d1
                    if DIM > 2:
                        d2 = minimum_image(points[s, 2] - x[j, 2], box[2], PZ)
                        r2 += d2 * d2
                    if r2 < support2:
                        weight = V[j] * shape(math.sqrt(r2) / h, KERNEL, DIM)[0] * norm
                        for col in range(n_values):
                            out[s, col] += values[j, col] * weight
                        out[s, n_values] += weight
            if shepard and out[s, n_values] > 0.0:
                for col in range(n_values):
                    out[s, col] /= out[s, n_values]

    return density, pressure, per_particle, adami_walls, forces, interpolate
