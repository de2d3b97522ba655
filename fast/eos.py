"""Lecture step 2 for the fast engine: the Tait equation of state and its inverse
(docs/physics.md, Equation of state and time step)."""

from __future__ import annotations

import math
from typing import Callable

import numba
from numba import prange

from sph.fast.flags import Flags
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
def binomial_series(u, a, terms):
    """(1 + u)^a - 1 = a u (1 + (a-1)/2 u (1 + (a-2)/3 u (...))) to u^terms, in Horner form."""
    s = 1.0
    for n in range(terms - 1, 0, -1):  # (a - n)/(n + 1): the ratio of the terms in u^(n+1) and u^n
        s = 1.0 + (a - n) / (n + 1) * u * s
    return a * u * s


@numba.njit(cache=True, inline="always")
def tait_density_step(u, inv_gamma):
    """(1 + u)^(1/gamma) - 1, the relative density step of the Tait column across a pressure step
    u k, without the cancellation and the pow of the direct form: the binomial series to u^4 for
    |u| < 1e-4 and to u^8 for |u| < 1e-2 (either remainder below 1e-16 of the result), otherwise
    expm1(log1p(u)/gamma). Between neighbours u = rho0 g dz / k is 1e-5 to 1e-3, so the pair loop
    never calls a transcendental function (the pow cost Fourtakas's diffusion more than the rest of
    its pass)."""
    if abs(u) < 1e-4:
        return binomial_series(u, inv_gamma, 4)
    if abs(u) < 1e-2:
        return binomial_series(u, inv_gamma, 8)
    return math.expm1(math.log1p(u) * inv_gamma)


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
