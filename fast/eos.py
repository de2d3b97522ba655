"""Lecture step 2 for the fast engine: the Tait equation of state and its inverse
(docs/physics.md, Equation of state and time step)."""

from __future__ import annotations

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
