"""High-speed impact: a droplet hits a wall at Mach 0.1 and the momentum balances the wall force.

A 2-D droplet (radius R, lattice points within the circle, rho0 = 1000 kg/m^3) moves at
v0 = 0.1 c0 (c0 = 10 m/s) towards a floor of wall particles (Adami walls, 3 layers), no gravity,
artificial viscosity alpha = 0.1, negative pressure clamped. The impact sends a pressure wave
through the drop (Joukowsky: p ~ rho0 c0 v0 at first contact) and it spreads along the floor.

Momentum balance (reference engine, where every force term is kept per particle): with the
monaghan formulation every pair force is antisymmetric, so the fluid's momentum can change only
through the wall particles: P_fluid(t) - P_fluid(0) = -sum_n dt F_walls^n, F_walls = sum over wall
particles j of m_j a_j (the force the fluid exerts on the walls, from the same evaluations the
integrator used; symplectic Euler takes one evaluation per step). Checks: the run completes under
the watchdog, no fluid particle ends up inside the floor, the balance holds to round-off (1e-10 of
|P0|), and the largest compression stays below 2 v0/c0 (twice the Joukowsky estimate).
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np

import sph
from sph.driver.engines import make_engine
from sph.driver.plotting import pyplot
from sph.driver.run import time_step
from sph.driver.watchdog import check_state
from sph.verification.case import Check, Context, Outcome, markdown_table, save_figure

NAME = "droplet_impact"
TITLE = "Droplet impact at Mach 0.1: stable, and the fluid's momentum balances the wall force"
WHAT = ("A 2-D droplet at v0 = 0.1 c0 hits a floor of Adami wall particles (no gravity, alpha = 0.1, reference "
        "engine). Checks that the run completes under the watchdog, that no fluid particle ends inside the floor, "
        "that the change of the fluid's momentum equals minus the impulse the fluid gives the walls to 1e-10 of "
        "|P0| (antisymmetric pair forces), and that the largest compression stays below 2 v0 / c0.")

C0, MACH, RHO0 = 10.0, 0.1, 1000.0
RADIUS = 0.1  # m
PROFILES = {"quick": 6, "default": 10, "full": 16}  # particles across the radius
BOUNDS = {"balance": 1e-10, "inside_floor": 0, "compression_over_mach": 2.0}


def droplet(dx: float) -> np.ndarray:
    """Lattice points within the circle of radius RADIUS centred at (0, RADIUS + 2 dx)."""
    n = int(math.ceil(RADIUS / dx)) + 1
    g = (np.arange(-n, n) + 0.5) * dx
    x = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    x = x[np.linalg.norm(x, axis=1) <= RADIUS]
    return x + [0.0, RADIUS + 2 * dx]


def scene(particles: Path, dx: float, t_end: float) -> sph.Scene:
    half = 3 * RADIUS
    return sph.parse_scene({
        "scene": {"name": "droplet_impact", "dimension": 2, "t_end": t_end},
        "discretisation": {"dx": dx, "formulation": "monaghan"},
        "time": {"integrator": "symplectic_euler"},
        "domain": {"lower": [-half - 4 * dx, -4 * dx], "upper": [half + 4 * dx, 3 * RADIUS]},
        "fluid": {"rho0": RHO0, "particles": str(particles)},
        "walls": {"model": "adami", "block": [{"lower": [-half, -3 * dx], "upper": [half, 0.0]}]},
        "effects": {"pressure": {"c0": C0, "clamp_negative": True},
                    "viscosity": {"model": "artificial", "alpha": 0.1}}})


def wall_force(state, ev) -> np.ndarray:
    """sum over wall particles of m_j a_j: the force the fluid exerts on the walls (terms unmasked)."""
    a = sum(ev.terms.values())
    return (state.m[state.is_wall, None] * a[state.is_wall]).sum(axis=0)


def run(ctx: Context) -> Outcome:
    across = ctx.pick(PROFILES["quick"], PROFILES["default"], PROFILES["full"])
    dx = RADIUS / across
    v0 = MACH * C0
    t_end = 3 * RADIUS / v0
    with tempfile.TemporaryDirectory() as tmp:
        x = droplet(dx)
        path = Path(tmp) / "droplet.npz"
        np.savez(path, x=x, v=np.tile([0.0, -v0], (len(x), 1)), m=np.full(len(x), RHO0 * dx**2))
        s = scene(path, dx, t_end)
        state = sph.make_state(s)
    eng = make_engine("reference", s)
    forces: list[np.ndarray] = []

    def acceleration(st):  # the engine's own evaluation, with the wall reaction recorded
        ev = eng.evaluate(st)
        eng.last_rho = ev.rho
        forces.append(wall_force(st, ev))
        history["p_wall_max"] = max(history["p_wall_max"], float(ev.p[st.is_wall].max()))
        history["compression"] = max(history["compression"], float(np.max(ev.rho[~st.is_wall]) / RHO0 - 1.0))
        return ev.a

    history = {"p_wall_max": 0.0, "compression": 0.0}
    eng.acceleration = acceleration
    fluid = ~state.is_wall
    P0 = (state.m[fluid, None] * state.v[fluid]).sum(axis=0)
    impulse = np.zeros(2)
    worst, times, momenta = 0.0, [0.0], [P0[1]]
    start = time.perf_counter()
    stopped = ""
    while state.t < t_end * (1 - 1e-9):
        dt = min(time_step(s, state), t_end - state.t)
        eng.step(state, dt)
        impulse += dt * forces[-1]
        failure = check_state(s, state, eng.last_rho)
        if failure is not None:
            stopped = failure.message(s.scene.name)
            break
        P = (state.m[fluid, None] * state.v[fluid]).sum(axis=0)
        worst = max(worst, float(np.linalg.norm(P - P0 + impulse)) / float(np.linalg.norm(P0)))
        times.append(state.t)
        momenta.append(P[1])
    seconds = time.perf_counter() - start
    inside = int(np.count_nonzero(state.x[fluid, 1] < 0.0))
    joukowsky = RHO0 * C0 * v0
    checks = [
        Check("completed", 0.0 if stopped else 1.0, 1.0, sense=">=", note=stopped or f"{state.step} steps to t = {t_end:g} s"),
        Check("momentum_balance", worst, BOUNDS["balance"],
              note="max over steps of |P(t) - P0 + impulse on the walls| / |P0|"),
        Check("particles_inside_floor", float(inside), BOUNDS["inside_floor"], note="fluid particles below y = 0 at the end"),
        Check("compression_over_mach", history["compression"] / MACH, BOUNDS["compression_over_mach"],
              note=f"max (rho/rho0 - 1) / (v0/c0) over the run = {history['compression']:.3g} / {MACH}"),
    ]
    rebound = momenta[-1] / P0[1]
    table = markdown_table(["figure", "value"], [
        ["fluid particles", int(fluid.sum())], ["steps", state.step], ["wall time [s]", f"{seconds:.1f}"],
        ["max momentum balance error / abs(P0)", f"{worst:.2e}"],
        ["P_y(end) / P_y(0)", f"{rebound:.3f}"],
        ["max wall pressure / (rho0 c0 v0)", f"{history['p_wall_max'] / joukowsky:.3f}"],
        ["max compression (rho/rho0 - 1)", f"{history['compression']:.4f}"]])
    metrics = {"dx": dx, "particles": int(fluid.sum()), "steps": state.step, "seconds": seconds,
               "balance": worst, "rebound": rebound, "p_wall_max_over_joukowsky": history["p_wall_max"] / joukowsky,
               "compression": history["compression"]}
    return Outcome(checks=checks, table=table, metrics=metrics,
                   figures=[save_figure(plot(times, momenta, P0[1], state, dx), ctx, "droplet_impact.png")])


def plot(times, momenta, p0, state, dx):
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].plot(times, np.array(momenta) / p0)
    ax[0].set(xlabel="t [s]", ylabel="P_y(t) / P_y(0)", title="fluid momentum (the wall reverses it)")
    fluid = ~state.is_wall
    ax[1].scatter(state.x[state.is_wall, 0], state.x[state.is_wall, 1], s=2, c="0.6", lw=0)
    ax[1].scatter(state.x[fluid, 0], state.x[fluid, 1], s=3, lw=0)
    ax[1].set(aspect="equal", xlabel="x [m]", ylabel="y [m]", title=f"t = {state.t:.3g} s")
    fig.tight_layout()
    return fig
