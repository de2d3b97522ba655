"""Lecture steps 4-5 for the fast engine: kicks and drifts as parallel loops over fluid particles.

The integrators are compositions of ``kick`` (v += c dt a) and ``drift`` (x += dt v, wrapped on
periodic axes); ``acceleration(state)`` and ``density_rate(state)`` (continuity density, else
None) may reorder the state (cell sort), so every array is read from the state again after either
is called. Why rho is advanced with the new velocity: reference/integrate.py.
"""

from __future__ import annotations

from typing import Callable

import numba
import numpy as np
from numba import prange

from sph.core import registry
from sph.core.state import State


@numba.njit(cache=True, parallel=True)
def kick(v, a, is_wall, dt):
    """v_i += dt a_i for fluid particles."""
    n, dim = v.shape
    for i in prange(n):
        if not is_wall[i]:
            for k in range(dim):
                v[i, k] += dt * a[i, k]


@numba.njit(cache=True, parallel=True)
def drift(x, v, is_wall, dt, lower, box):
    """x_i += dt v_i for fluid particles, then back into [lower, lower + box) on periodic axes."""
    n, dim = x.shape
    for i in prange(n):
        if not is_wall[i]:
            for k in range(dim):
                x[i, k] += dt * v[i, k]
                if box[k] > 0.0:
                    x[i, k] = lower[k] + np.mod(x[i, k] - lower[k], box[k])


@numba.njit(cache=True, parallel=True)
def advance_density(rho, drho, dt):
    """rho_i += dt (d rho/dt)_i for every particle (continuity density)."""
    for i in prange(len(rho)):
        rho[i] += dt * drho[i]


Acceleration = Callable[[State], np.ndarray]
DensityRate = Callable[[State], np.ndarray] | None


def _density(state: State, dt: float, density_rate: DensityRate) -> None:
    """rho += dt d rho/dt at the state as it is (the rate may re-sort the state first)."""
    if density_rate is not None:
        drho = density_rate(state)
        advance_density(state.rho, drho, dt)


def symplectic_euler(state: State, dt: float, acceleration: Acceleration, density_rate: DensityRate,
                     lower, box) -> None:
    """v^(n+1) = v^n + dt a(x^n, v^n); rho^(n+1) = rho^n + dt drho(x^n, v^(n+1)); x^(n+1) = x^n + dt v^(n+1)."""
    state.a = acceleration(state)
    kick(state.v, state.a, state.is_wall, dt)
    _density(state, dt, density_rate)
    drift(state.x, state.v, state.is_wall, dt, lower, box)


def leapfrog(state: State, dt: float, acceleration: Acceleration, density_rate: DensityRate, lower, box) -> None:
    """Kick-drift-kick with one evaluation per step (a^(n+1) kept for the next step); with continuity
    density the drift in two halves, rho advanced between them (rate at x^(n+1/2), v^(n+1/2))."""
    if state.a is None:
        state.a = acceleration(state)
    kick(state.v, state.a, state.is_wall, 0.5 * dt)
    if density_rate is None:
        drift(state.x, state.v, state.is_wall, dt, lower, box)
    else:
        drift(state.x, state.v, state.is_wall, 0.5 * dt, lower, box)
        _density(state, dt, density_rate)
        drift(state.x, state.v, state.is_wall, 0.5 * dt, lower, box)
    state.a = acceleration(state)
    kick(state.v, state.a, state.is_wall, 0.5 * dt)


def explicit_euler(state: State, dt: float, acceleration: Acceleration, density_rate: DensityRate,
                   lower, box) -> None:
    """x^(n+1) = x^n + dt v^n; v^(n+1) = v^n + dt a(x^n, v^n); rho^(n+1) = rho^n + dt drho(x^n, v^n)."""
    state.a = acceleration(state)
    _density(state, dt, density_rate)
    drift(state.x, state.v, state.is_wall, dt, lower, box)
    kick(state.v, state.a, state.is_wall, dt)


# One function per registered integrator, under its registered name (a missing one fails at import).
INTEGRATORS: dict[str, Callable[..., None]] = {name: globals()[name] for name in registry.INTEGRATORS}
