"""Lecture step 2 for the fast engine: the Tait equation of state and its inverse
(docs/physics.md, Equation of state and time step)."""

from __future__ import annotations

import math
from typing import Callable

import numba
from numba import prange

from sph.fast.flags import SERIES_TERMS, Flags
from sph.fast.jit import loop


@numba.njit(cache=True, inline="always")
def tait_pressure(rho, rho0, k, gamma, background):
    """p = k ((rho/rho0)^gamma - 1) + p_b (lecture step 2), gamma = 7 as multiplications."""
    ratio = rho / rho0
    if gamma == 7.0:
        r2 = ratio * ratio
        power = r2 * r2 * r2 * ratio
    else:
        power = ratio**gamma
    return k * (power - 1.0) + background


@numba.njit(cache=True, inline="always")
def tait_density(p, rho0, k, gamma, background):
    """The inverse, rho = rho0 ((p - p_b)/k + 1)^(1/gamma), floored at 1e-12 (Adami wall densities)."""
    return rho0 * max((p - background) / k + 1.0, 1e-12) ** (1.0 / gamma)


@numba.njit(cache=True, inline="always")
def next_coefficient(c_n, inv_gamma, n, ratio):
    """c_(n+1) from c_n: binom(a, n+1) = binom(a, n) (a - n) / (n + 1), times ratio = rho0 / k."""
    return c_n * ((inv_gamma - n) / (n + 1) * ratio)


@numba.njit(cache=True, inline="always")
def hydrostatic_coefficients(rho0, k, inv_gamma):
    """c_n = rho0 binom(1/gamma, n) (rho0 / k)^n, n = 1..SERIES_TERMS: rho^H(z) = sum_n c_n z^n, once per pass
    (in registers: no allocation on a pass's call)."""
    ratio = rho0 / k if k > 0.0 else 0.0  # k = 0: a scene without pressure, no series read
    c1 = next_coefficient(rho0, inv_gamma, 0, ratio)
    c2 = next_coefficient(c1, inv_gamma, 1, ratio)
    c3 = next_coefficient(c2, inv_gamma, 2, ratio)
    c4 = next_coefficient(c3, inv_gamma, 3, ratio)
    c5 = next_coefficient(c4, inv_gamma, 4, ratio)
    c6 = next_coefficient(c5, inv_gamma, 5, ratio)
    c7 = next_coefficient(c6, inv_gamma, 6, ratio)
    return (c1, c2, c3, c4, c5, c6, c7, next_coefficient(c7, inv_gamma, 7, ratio))


assert SERIES_TERMS == 8, "hydrostatic_coefficients returns eight coefficients"


@numba.njit(cache=True, inline="always")
def hydrostatic_density_step(z, c, TERMS, rho0, k, inv_gamma):
    """rho^H(z) = rho0 ((1 + rho0 z / k)^(1/gamma) - 1) without the cancellation of the bracket as written:
    the series z (c_1 + z (c_2 + ...)) to TERMS terms in Horner form (c: ``hydrostatic_coefficients``),
    or with TERMS = 0 rho0 expm1(log1p(rho0 z / k) / gamma). TERMS is a compile-time constant of the pass
    (fast/flags.py: hydrostatic_terms): no branch per pair, and no call, whose saved registers had cost
    Fourtakas's forces pass 8 %."""
    if TERMS == 0:
        return rho0 * math.expm1(math.log1p(rho0 * z / k) * inv_gamma)
    s = c[TERMS - 1]
    for n in range(TERMS - 2, -1, -1):
        s = c[n] + z * s
    return z * s


def compile_pressure(flags: Flags) -> Callable:
    """The EOS pass for one set of flags (the clamp at zero compiled in where the scene asks)."""
    CLAMP = flags.clamp

    @loop
    def pressure(rho, params, p):
        """p_i from rho_i for every particle; clamp_negative: p_i <- max(p_i, 0)."""
        rho0, k, gamma, background = params.rho0, params.k, params.gamma, params.background
        for i in prange(len(rho)):
            value = tait_pressure(rho[i], rho0, k, gamma, background)
            if CLAMP and value < 0.0:
                value = 0.0
            p[i] = value

    return pressure
