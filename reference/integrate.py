"""Lecture steps 4 and 5: advance velocities and positions of the fluid particles by dt.

Each integrator takes the state, dt, a function ``acceleration(state)`` (steps 1-3 at the current
x and v) and ``wrap(x)`` (periodic axes). Wall particles never move. Every update it makes is also
handed to ``trace(equation, values, unit)`` with the updated array of all particles, in the order
made; ``sph explain`` prints them, a run passes nothing (``untraced``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sph.core import registry
from sph.core.state import State

Acceleration = Callable[[State], np.ndarray]
Wrap = Callable[[np.ndarray], np.ndarray]
Trace = Callable[[str, np.ndarray, str], None]


def untraced(equation: str, values: np.ndarray, unit: str) -> None:
    """The trace of an ordinary step: the updates are not recorded."""


def symplectic_euler(state: State, dt: float, acceleration: Acceleration, wrap: Wrap,
                     trace: Trace = untraced) -> None:
    """v^(n+1) = v^n + dt a(x^n, v^n);  x^(n+1) = x^n + dt v^(n+1)  (the lecture's scheme, 1st order)."""
    fluid = state.fluid
    state.a = acceleration(state)
    state.v[fluid] += dt * state.a[fluid]
    trace("v_i^(n+1) = v_i^n + dt a_i^n", state.v, "m/s")
    state.x[fluid] += dt * state.v[fluid]
    state.x[:] = wrap(state.x)
    trace("x_i^(n+1) = x_i^n + dt v_i^(n+1)", state.x, "m")


def leapfrog(state: State, dt: float, acceleration: Acceleration, wrap: Wrap, trace: Trace = untraced) -> None:
    """Kick-drift-kick, 2nd order: v += dt/2 a^n; x += dt v; a^(n+1) = a(x^(n+1)); v += dt/2 a^(n+1).

    One force evaluation per step: a^(n+1) is kept in ``state.a`` for the next step's first kick.
    Velocity-dependent terms (viscosity) see the half-step velocity v^(n+1/2).
    """
    fluid = state.fluid
    if state.a is None:
        state.a = acceleration(state)
    else:
        trace("a_i^n = a(x^n, v^(n-1/2)), kept from step n-1", state.a, "m/s^2")
    state.v[fluid] += 0.5 * dt * state.a[fluid]
    trace("v_i^(n+1/2) = v_i^n + dt/2 a_i^n", state.v, "m/s")
    state.x[fluid] += dt * state.v[fluid]
    state.x[:] = wrap(state.x)
    trace("x_i^(n+1) = x_i^n + dt v_i^(n+1/2)", state.x, "m")
    state.a = acceleration(state)
    trace("a_i^(n+1) = a(x^(n+1), v^(n+1/2))", state.a, "m/s^2")
    state.v[fluid] += 0.5 * dt * state.a[fluid]
    trace("v_i^(n+1) = v_i^(n+1/2) + dt/2 a_i^(n+1)", state.v, "m/s")


def explicit_euler(state: State, dt: float, acceleration: Acceleration, wrap: Wrap,
                   trace: Trace = untraced) -> None:
    """x^(n+1) = x^n + dt v^n;  v^(n+1) = v^n + dt a(x^n, v^n). For teaching: its energy drifts."""
    fluid = state.fluid
    state.a = acceleration(state)
    state.x[fluid] += dt * state.v[fluid]
    state.x[:] = wrap(state.x)
    trace("x_i^(n+1) = x_i^n + dt v_i^n", state.x, "m")
    state.v[fluid] += dt * state.a[fluid]
    trace("v_i^(n+1) = v_i^n + dt a_i^n", state.v, "m/s")


# the integrators of sph.core.registry.INTEGRATORS, each the function above of the name registered there
INTEGRATORS: dict[str, Callable[..., None]] = {name: globals()[name] for name in registry.INTEGRATORS
                                               if name in globals()}
