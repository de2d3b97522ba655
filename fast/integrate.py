"""Lecture steps 4-5 for the fast engine: kicks and drifts as parallel loops over fluid particles.

The integrators are compositions of ``kick`` (v += c dt a) and ``drift`` (x += dt v, wrapped on
periodic axes); ``acceleration(state)`` and ``density_rate(state)`` (continuity density, else
None) may reorder the state (cell sort), so every array is read from the state again after either
is called. Before every kick and density update the engine's energy budget is told of it
(sph/core/budget.py). Why rho is advanced with the new velocity: reference/integrate.py.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from numba import prange

from sph.core import registry
from sph.core.budget import WorkBook
from sph.core.state import State
from sph.fast.jit import loop


@loop
def kick(v, a, is_wall, dt):
    """v_i += dt a_i for fluid particles."""
    n, dim = v.shape
    for i in prange(n):
        if not is_wall[i]:
            for k in range(dim):
                v[i, k] += dt * a[i, k]


@loop
def drift(x, v, is_wall, dt, lower, box):
    """x_i += dt v_i for fluid particles, then back into [lower, lower + box) on periodic axes."""
    n, dim = x.shape
    for i in prange(n):
        if not is_wall[i]:
            for k in range(dim):
                x[i, k] += dt * v[i, k]
                if box[k] > 0.0:
                    x[i, k] = lower[k] + np.mod(x[i, k] - lower[k], box[k])


@loop
def advance_density(rho, drho, dt):
    """rho_i += dt (d rho/dt)_i for every particle (continuity density)."""
    for i in prange(len(rho)):
        rho[i] += dt * drho[i]


Acceleration = Callable[[State], np.ndarray]
DensityRate = Callable[[State], np.ndarray] | None


def _kick(state: State, c_dt: float, book: WorkBook) -> None:
    """v += c_dt a with the latest acceleration, booked first."""
    book.kicked(c_dt)
    kick(state.v, state.a, state.is_wall, c_dt)


def _density(state: State, dt: float, density_rate: DensityRate, book: WorkBook) -> None:
    """rho += dt d rho/dt at the state as it is (the rate may re-sort the state first)."""
    if density_rate is not None:
        drho = density_rate(state)
        book.advanced(dt)
        advance_density(state.rho, drho, dt)


def symplectic_euler(state: State, dt: float, acceleration: Acceleration, density_rate: DensityRate,
                     lower, box, book: WorkBook) -> None:
    """v^(n+1) = v^n + dt a(x^n, v^n); rho^(n+1) = rho^n + dt drho(x^n, v^(n+1)); x^(n+1) = x^n + dt v^(n+1)."""
    state.a = acceleration(state)
    _kick(state, dt, book)
    _density(state, dt, density_rate, book)
    drift(state.x, state.v, state.is_wall, dt, lower, box)


def leapfrog(state: State, dt: float, acceleration: Acceleration, density_rate: DensityRate, lower, box,
             book: WorkBook) -> None:
    """Kick-drift-kick with one evaluation per step (a^(n+1) kept for the next step); with continuity
    density the drift in two halves, rho advanced between them (rate at x^(n+1/2), v^(n+1/2)). The
    evaluation of a^(n+1) is the step's last, at its end positions: the engine's particle shift takes
    its sums from it (with the Euler schemes from a(x^n))."""
    if state.a is None:
        state.a = acceleration(state)
    _kick(state, 0.5 * dt, book)
    if density_rate is None:
        drift(state.x, state.v, state.is_wall, dt, lower, box)
    else:
        drift(state.x, state.v, state.is_wall, 0.5 * dt, lower, box)
        _density(state, dt, density_rate, book)
        drift(state.x, state.v, state.is_wall, 0.5 * dt, lower, box)
    state.a = acceleration(state)
    _kick(state, 0.5 * dt, book)


def explicit_euler(state: State, dt: float, acceleration: Acceleration, density_rate: DensityRate,
                   lower, box, book: WorkBook) -> None:
    """x^(n+1) = x^n + dt v^n; v^(n+1) = v^n + dt a(x^n, v^n); rho^(n+1) = rho^n + dt drho(x^n, v^n)."""
    state.a = acceleration(state)
    _density(state, dt, density_rate, book)
    drift(state.x, state.v, state.is_wall, dt, lower, box)
    _kick(state, dt, book)


# One function per registered integrator, under its registered name (a missing one fails at import).
INTEGRATORS: dict[str, Callable[..., None]] = {name: globals()[name] for name in registry.INTEGRATORS}
# The schemes that take the density rate where their one force evaluation was (same positions and
# densities, before any drift): there the forces pass can take Antuono's gradients for it
# (fast/flags.py: gradient_fused). Leapfrog takes its rate at the half step.
RATE_AT_FORCES = frozenset({"symplectic_euler", "explicit_euler"})
assert RATE_AT_FORCES <= set(INTEGRATORS)
