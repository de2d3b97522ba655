"""Lecture steps 4 and 5: advance velocities and positions of the fluid particles by dt.

Each integrator takes the state, dt, a function ``acceleration(state)`` (steps 1-3 at the current
x and v) and ``wrap(x)`` (periodic axes). Wall particles never move.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from sph.core.state import State

Acceleration = Callable[[State], np.ndarray]
Wrap = Callable[[np.ndarray], np.ndarray]


def symplectic_euler(state: State, dt: float, acceleration: Acceleration, wrap: Wrap) -> None:
    """v^(n+1) = v^n + dt a(x^n, v^n);  x^(n+1) = x^n + dt v^(n+1)  (the lecture's scheme, 1st order)."""
    fluid = state.fluid
    state.a = acceleration(state)
    state.v[fluid] += dt * state.a[fluid]
    state.x[fluid] += dt * state.v[fluid]
    state.x[:] = wrap(state.x)


def leapfrog(state: State, dt: float, acceleration: Acceleration, wrap: Wrap) -> None:
    """Kick-drift-kick, 2nd order: v += dt/2 a^n; x += dt v; a^(n+1) = a(x^(n+1)); v += dt/2 a^(n+1).

    One force evaluation per step: a^(n+1) is kept in ``state.a`` for the next step's first kick.
    Velocity-dependent terms (viscosity) see the half-step velocity v^(n+1/2).
    """
    fluid = state.fluid
    if state.a is None:
        state.a = acceleration(state)
    state.v[fluid] += 0.5 * dt * state.a[fluid]
    state.x[fluid] += dt * state.v[fluid]
    state.x[:] = wrap(state.x)
    state.a = acceleration(state)
    state.v[fluid] += 0.5 * dt * state.a[fluid]


def explicit_euler(state: State, dt: float, acceleration: Acceleration, wrap: Wrap) -> None:
    """x^(n+1) = x^n + dt v^n;  v^(n+1) = v^n + dt a(x^n, v^n). For teaching: its energy drifts."""
    fluid = state.fluid
    state.a = acceleration(state)
    state.x[fluid] += dt * state.v[fluid]
    state.v[fluid] += dt * state.a[fluid]
    state.x[:] = wrap(state.x)


INTEGRATORS = {"symplectic_euler": symplectic_euler, "leapfrog": leapfrog, "explicit_euler": explicit_euler}
