"""The time integrators alone: the energy error against dt at fixed particles, over dt halvings.

The set-up and the error measure are the energy case's (verification/cases/energy.py): a standing
sound wave in a 2-D periodic box of 20 x 20 particles, monaghan formulation without viscosity (a
Hamiltonian system), error = mean |E(t) - E(0)| / E_kin(0) over the samples in a fixed window of
simulated time. Here the window is fixed (WINDOW_STEPS steps of the largest dt, about six wave
periods) and dt halves three times, so the order comes from a least-squares fit over four dt and
from each consecutive pair, instead of from dt and dt/2 alone.
"""

from __future__ import annotations

import math

import numpy as np

from sph.driver.plotting import pyplot
from sph.verification.case import (Check, Context, Outcome, markdown_table, order_fit, pairwise_orders,
                                   save_figure, single_thread)
from sph.verification.cases import energy

NAME = "integrator_order"
TITLE = "Time integrators alone: observed order of the energy error against dt (symplectic Euler 1, leapfrog 2)"
WHAT = ("The energy case's standing sound wave (20 x 20 particles, periodic, monaghan, no viscosity, "
        "U/c0 = 1e-3), run with dt = dt0, dt0/2, dt0/4, dt0/8 (dt0 = 0.25 h/c0, omega dt0 ~ 0.1) over the same "
        "window of simulated time, 400 dt0 (about six wave periods). Error: mean |E(t) - E(0)| / E_kin(0) over "
        "that window. Backward error analysis of a linear mode gives the mean error omega dt / pi for "
        "symplectic Euler (order 1) and (omega dt)^2 / 8 for leapfrog (order 2) (Hairer, Lubich & Wanner "
        "2006, Geometric Numerical Integration, ch. IX; the closed forms in energy.py). Check: the "
        "least-squares order within 0.3 of 1 and of 2.")

DT0 = energy.CFL * energy.L / energy.N_SIDE * 1.3 / energy.C0   # 0.25 h / c0, the acoustic bound
WINDOW_STEPS = 400                                                # window = WINDOW_STEPS * DT0
HALVINGS = 4
ORDER_TOL = 0.3
# integrator: (expected order, source)
EXPECTED = {
    "symplectic_euler": (1.0, "backward error analysis: mean |dE|/E0 = omega dt / pi (energy.py; Hairer, "
                              "Lubich & Wanner 2006, ch. IX)"),
    "leapfrog": (2.0, "backward error analysis: mean |dE|/E0 = (omega dt)^2 / 8 (energy.py; Hairer, Lubich & "
                      "Wanner 2006, ch. IX)"),
}
# what ``sph converge integrators`` reports for a point (measure)
ERRORS = {"energy": f"mean |E(t) - E(0)| / E_kin(0) over {WINDOW_STEPS * DT0:.3g} s"}


def energy_error(engine: str, integrator: str, dt: float, window: float = WINDOW_STEPS * DT0) -> dict:
    """Mean |dE|/E0 over ``window`` seconds at step dt (the energy case's run and measure), sampled
    every energy.SAMPLE * DT0 seconds whatever dt is, so that every dt sees the same instants."""
    if not 0 < dt <= DT0 * (1 + 1e-9):
        raise ValueError(f"dt = {dt:g} s: must be > 0 and at most the acoustic bound 0.25 h/c0 = {DT0:.4g} s")
    every = max(1, round(energy.SAMPLE * DT0 / dt))
    steps = math.ceil(window / dt * (1 - 1e-9))
    with single_thread():
        r = energy.run_wave(engine, integrator, dt, steps, every)  # the energy case's runner and measure
    return {"energy": energy.mean_error(r, window), "steps": steps, "particles": energy.N_SIDE**2}


def measure(point: dict) -> dict:
    """A study point (engine, integrator, dt): its errors (ERRORS), steps and particles."""
    out = energy_error(point["engine"], point["integrator"], point["dt"])
    return {"errors": {"energy": out["energy"]}, "steps": out["steps"], "particles": out["particles"]}


def expected_order(point: dict, error: str) -> tuple[float | None, str]:
    """The order EXPECTED for the point's integrator, and its source (None: no order to expect)."""
    return EXPECTED.get(point["integrator"], (None, ""))


def plot(ctx: Context, rows: list[dict]) -> str:
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(6.2, 4.4))
    for r in rows:
        dt, e = np.array(r["dt"]), np.array(r["error"])
        ax.loglog(dt, e, "o-", label=f"{r['integrator'].replace('_', ' ')}: order {r['order']:.2f}")
        ax.loglog(dt, e[0] * (dt / dt[0]) ** r["expected"], "k:", lw=0.8)
    ax.set_xlabel("dt [s]")
    ax.set_ylabel("mean |E(t) - E(0)| / E_kin(0)")
    ax.set_title("energy error against dt (dotted: expected slopes 1 and 2)", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, ctx, "integrator_order.png")


def run(ctx: Context) -> Outcome:
    dts = [DT0 / 2**k for k in range(ctx.pick(3, HALVINGS))]
    rows, checks, table = [], [], []
    for integrator, (expected, source) in EXPECTED.items():
        errors = [energy_error(ctx.engine, integrator, dt)["energy"] for dt in dts]
        order = order_fit(dts, errors)
        pairwise = pairwise_orders(dts, errors)
        rows.append({"integrator": integrator, "dt": dts, "error": errors, "order": order,
                     "pairwise": pairwise, "expected": expected, "source": source})
        checks.append(Check(f"{integrator}_order_deviation", abs(order - expected), ORDER_TOL,
                            note=f"least-squares order {order:.3f} over {len(dts)} dt (expected {expected:g}); "
                                 f"pairwise {', '.join(f'{p:.3f}' for p in pairwise)}"))
        table.append([integrator, f"{expected:g}", f"{order:.3f}", ", ".join(f"{p:.3f}" for p in pairwise)]
                     + [f"{e:.3g}" for e in errors])
    header = ["integrator", "expected", "observed (LSQ)", "pairwise"] + [f"error at dt0/{2**k}" for k in range(len(dts))]
    notes = (f"dt0 = {DT0:.4g} s (0.25 h/c0), window {WINDOW_STEPS * DT0:.4g} s; sources: "
             + "; ".join(f"{k}: {v[1]}" for k, v in EXPECTED.items())
             + ". Explicit Euler is left out: its energy grows as (1 + (omega dt)^2)^n (energy case), "
               "which is first order only once n (omega dt)^2 << 1, far below these dt over this window.")
    return Outcome(checks=checks, table=markdown_table(header, table), figures=[plot(ctx, rows)],
                   metrics={"dt0": DT0, "window": WINDOW_STEPS * DT0, "series": rows}, notes=notes)
