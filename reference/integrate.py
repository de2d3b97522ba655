"""Lecture steps 4 and 5: advance velocities and positions of the fluid particles by dt.

Each integrator takes the state, dt, a function ``acceleration(state)`` (steps 1-3 at the current
x, v and rho), ``density_rate(state)`` (d rho/dt of the continuity equation at the current x, v and
rho; None with summation density), ``wrap(x)`` (periodic axes) and the engine's energy budget
``book`` (sph/core/budget.py; None books nothing), told of every kick and density update before it is
made. Wall particles never move.

With continuity density rho is a position-like variable: the continuity equation and the pressure
force form an acoustic oscillator, as x and v do, and the scheme must treat (x, rho) alike to keep
it stable. Symplectic Euler advances rho with the new velocity, like x; leapfrog drifts rho with
the half-step velocity, its rate taken at the mid-step positions. (Advancing rho with the old
velocity, as explicit Euler does, makes the acoustic modes grow: the hydrostatic column's pressure
error grew tenfold in 0.1 s when tried.) Every update is also handed to
``trace(equation, values, unit)`` with the updated array of all particles, in the order made;
``sph explain`` prints them, a run passes nothing (``untraced``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sph.core import registry
from sph.core.budget import WorkBook
from sph.core.state import State

Acceleration = Callable[[State], np.ndarray]
DensityRate = Callable[[State], np.ndarray] | None
Wrap = Callable[[np.ndarray], np.ndarray]
Trace = Callable[[str, np.ndarray, str], None]


def untraced(equation: str, values: np.ndarray, unit: str) -> None:
    """The trace of an ordinary step: the updates are not recorded."""


def kick(state: State, c_dt: float, book: WorkBook | None, trace: Trace, equation: str) -> None:
    """v_i += c_dt a_i for the fluid particles, with the latest acceleration ``state.a``."""
    if book is not None:
        book.kicked(c_dt)
    fluid = state.fluid
    state.v[fluid] += c_dt * state.a[fluid]
    trace(equation, state.v, "m/s")


def advance_density(state: State, dt: float, density_rate: DensityRate, book: WorkBook | None, trace: Trace,
                    equation: str) -> None:
    """rho_i += dt (d rho/dt)_i for every particle at the state as it is, with continuity density."""
    if density_rate is not None:
        rate = density_rate(state)
        if book is not None:
            book.advanced(dt)
        state.rho += dt * rate
        trace(equation, state.rho, "kg/m^3")


def symplectic_euler(state: State, dt: float, acceleration: Acceleration, density_rate: DensityRate, wrap: Wrap,
                     book: WorkBook | None = None, trace: Trace = untraced) -> None:
    """v^(n+1) = v^n + dt a(x^n, v^n);  x^(n+1) = x^n + dt v^(n+1)  (the lecture's scheme, 1st order);
    with continuity density rho^(n+1) = rho^n + dt (d rho/dt)(x^n, v^(n+1)), like x."""
    fluid = state.fluid
    state.a = acceleration(state)
    kick(state, dt, book, trace, "v_i^(n+1) = v_i^n + dt a_i^n")
    advance_density(state, dt, density_rate, book, trace, "rho_i^(n+1) = rho_i^n + dt (d rho/dt)_i(x^n, v^(n+1))")
    state.x[fluid] += dt * state.v[fluid]
    state.x[:] = wrap(state.x)
    trace("x_i^(n+1) = x_i^n + dt v_i^(n+1)", state.x, "m")


def leapfrog(state: State, dt: float, acceleration: Acceleration, density_rate: DensityRate, wrap: Wrap,
             book: WorkBook | None = None, trace: Trace = untraced) -> None:
    """Kick-drift-kick, 2nd order: v += dt/2 a^n; x += dt v; a^(n+1) = a(x^(n+1)); v += dt/2 a^(n+1).

    One force evaluation per step: a^(n+1) is kept in ``state.a`` for the next step's first kick.
    With continuity density the drift goes in two halves, and between them rho takes the whole step
    with its rate at the mid-step positions and the half-step velocity (a midpoint rule, 2nd order).
    Velocity-dependent terms (viscosity) see the half-step velocity v^(n+1/2).
    """
    fluid = state.fluid
    if state.a is None:
        state.a = acceleration(state)
    else:
        trace("a_i^n = a(x^n, v^(n-1/2)), kept from step n-1", state.a, "m/s^2")
    kick(state, 0.5 * dt, book, trace, "v_i^(n+1/2) = v_i^n + dt/2 a_i^n")
    if density_rate is None:
        state.x[fluid] += dt * state.v[fluid]
    else:
        state.x[fluid] += 0.5 * dt * state.v[fluid]
        state.x[:] = wrap(state.x)
        trace("x_i^(n+1/2) = x_i^n + dt/2 v_i^(n+1/2)", state.x, "m")
        advance_density(state, dt, density_rate, book, trace,
                        "rho_i^(n+1) = rho_i^n + dt (d rho/dt)_i(x^(n+1/2), v^(n+1/2))")
        state.x[fluid] += 0.5 * dt * state.v[fluid]
    state.x[:] = wrap(state.x)
    trace("x_i^(n+1) = x_i^n + dt v_i^(n+1/2)", state.x, "m")
    state.a = acceleration(state)
    trace("a_i^(n+1) = a(x^(n+1), v^(n+1/2))", state.a, "m/s^2")
    kick(state, 0.5 * dt, book, trace, "v_i^(n+1) = v_i^(n+1/2) + dt/2 a_i^(n+1)")


def explicit_euler(state: State, dt: float, acceleration: Acceleration, density_rate: DensityRate, wrap: Wrap,
                   book: WorkBook | None = None, trace: Trace = untraced) -> None:
    """x^(n+1) = x^n + dt v^n;  v^(n+1) = v^n + dt a(x^n, v^n); rho^(n+1) = rho^n + dt (d rho/dt)(x^n, v^n).
    For teaching: its energy drifts (and with continuity density its acoustic modes grow)."""
    fluid = state.fluid
    state.a = acceleration(state)
    advance_density(state, dt, density_rate, book, trace, "rho_i^(n+1) = rho_i^n + dt (d rho/dt)_i(x^n, v^n)")
    state.x[fluid] += dt * state.v[fluid]
    state.x[:] = wrap(state.x)
    trace("x_i^(n+1) = x_i^n + dt v_i^n", state.x, "m")
    kick(state, dt, book, trace, "v_i^(n+1) = v_i^n + dt a_i^n")


# the integrators of sph.core.registry.INTEGRATORS, each the function above of the name registered there
INTEGRATORS: dict[str, Callable[..., None]] = {name: globals()[name] for name in registry.INTEGRATORS
                                               if name in globals()}
