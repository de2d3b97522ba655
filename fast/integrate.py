"""Lecture steps 4-5 for the fast engine: kicks and drifts as parallel loops over fluid particles.

The integrators are compositions of ``kick`` (v += c dt a) and ``drift`` (x += dt v, wrapped on
periodic axes); ``acceleration(state)`` may reorder the state (cell sort), so every array is read
from the state again after it is called.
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


Acceleration = Callable[[State], np.ndarray]


def symplectic_euler(state: State, dt: float, acceleration: Acceleration, lower, box) -> None:
    """v^(n+1) = v^n + dt a(x^n, v^n); x^(n+1) = x^n + dt v^(n+1)."""
    state.a = acceleration(state)
    kick(state.v, state.a, state.is_wall, dt)
    drift(state.x, state.v, state.is_wall, dt, lower, box)


def leapfrog(state: State, dt: float, acceleration: Acceleration, lower, box) -> None:
    """Kick-drift-kick with one evaluation per step (a^(n+1) kept for the next step)."""
    if state.a is None:
        state.a = acceleration(state)
    kick(state.v, state.a, state.is_wall, 0.5 * dt)
    drift(state.x, state.v, state.is_wall, dt, lower, box)
    state.a = acceleration(state)
    kick(state.v, state.a, state.is_wall, 0.5 * dt)


def explicit_euler(state: State, dt: float, acceleration: Acceleration, lower, box) -> None:
    """x^(n+1) = x^n + dt v^n; v^(n+1) = v^n + dt a(x^n, v^n)."""
    state.a = acceleration(state)
    drift(state.x, state.v, state.is_wall, dt, lower, box)
    kick(state.v, state.a, state.is_wall, dt)


# One function per registered integrator, under its registered name (a missing one fails at import).
INTEGRATORS: dict[str, Callable[..., None]] = {name: globals()[name] for name in registry.INTEGRATORS}
