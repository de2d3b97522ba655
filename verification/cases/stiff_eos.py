"""Stiff equation of state: the hydrostatic column with c0 ten times what it needs.

The shipped column (scenes/hydrostatic_2d.toml) has c0 = 30 m/s, about 10 sqrt(g H). Ten times
that, c0 = 300 m/s, makes the pressure k = rho0 c0^2 / gamma a hundred times stiffer and the
acoustic bound dt <= 0.25 h / c0 ten times smaller. Three runs:

- ``auto`` dt: the column stays in balance (bottom pressure within 5 % of rho0 g H, residual
  speeds small against sqrt(g H)) and the run completes;
- a fixed dt of twice the bound is refused before the run (a SceneError naming time.dt);
- with ``allow_unstable_dt``, a dt of 12 times the bound: the watchdog stops the run within 500
  steps, naming "dt too large" as the cause. The bound keeps a safety factor: the default profile
  also runs 2, 4, 6 and 8 times the bound for 2000 steps and reports which survive.
"""

from __future__ import annotations

import math

import numpy as np

import sph
from sph.core.protocol import RunDiverged
from sph.core.timestep import initial_bound
from sph.verification.case import SCENES, Check, Context, Outcome, markdown_table, single_thread, timed_simulation

NAME = "stiff_eos"
TITLE = "Stiff EOS: c0 ten times the needed value; auto dt stays stable, an unstable fixed dt is stopped"
WHAT = ("The hydrostatic column (scenes/hydrostatic_2d.toml) with c0 = 300 m/s instead of 30 (k a hundred "
        "times stiffer, the stable step ten times smaller). With dt = \"auto\" the column must stay in "
        "balance (bottom pressure within 5 % of rho0 g H, max |v| below 0.05 sqrt(g H) at the end); a "
        "fixed dt of twice the stability bound must be refused before the run, and with "
        "allow_unstable_dt a dt of 12 times the bound must be stopped by the watchdog within 500 steps with "
        "the cause \"dt too large\" (the default profile also reports 2-8 times the bound over 2000 steps).")

SCENE = SCENES / "hydrostatic_2d.toml"
C0 = 300.0
PROFILES = {"quick": (0.05, 0.1), "default": (0.025, 0.25), "full": (0.0125, 0.5)}  # dx, t_end
BOUNDS = {"bottom_pressure": 0.05, "residual_speed": 0.05, "steps_to_stop": 500}
UNSTABLE = 12.0                   # x the bound: measured to blow up within ~10 steps (symplectic Euler)
FACTORS = (2.0, 4.0, 6.0, 8.0, 12.0)
SWEEP_STEPS = 2000


def run(ctx: Context) -> Outcome:
    dx, t_end = ctx.pick(PROFILES["quick"], PROFILES["default"], PROFILES["full"])
    base = {"discretisation.dx": repr(dx), "scene.t_end": repr(t_end), "effects.pressure.c0": repr(C0),
            "output.every": repr(t_end / 10)}
    scene, result, seconds = timed_simulation(SCENE, base, ctx.engine)
    g = float(np.linalg.norm(scene.effects.gravity.g))
    H = result.summary["hydrostatic"]["rho0_g_H"] / (scene.fluid.rho0 * g)
    bottom = abs(result.summary["hydrostatic"]["bottom_pressure_ratio"] - 1.0)
    speed = result.records[-1]["max_speed"] / math.sqrt(g * H)

    bound = initial_bound(scene, sph.make_state(scene).v)
    fixed = {**base, "time.dt": repr(2 * bound)}
    try:
        with single_thread():
            sph.simulate(sph.load_scene(SCENE, fixed), engine=ctx.engine)
        refused = 0.0
    except RunDiverged:  # ran (and was stopped): not refused
        refused = 0.0
    except sph.SceneError as e:
        refused = 1.0 if e.path == "time.dt" else 0.0
    # with allow_unstable_dt: how far beyond the bound the scheme goes (the bound keeps a safety
    # factor), and the watchdog's stop where it does not
    outcomes = {}
    for factor in ctx.pick((UNSTABLE,), FACTORS):
        dt = factor * bound
        table = {**base, "time.dt": repr(dt), "time.allow_unstable_dt": "true",
                 "scene.t_end": repr(SWEEP_STEPS * dt), "output.every": repr(SWEEP_STEPS * dt / 4)}
        try:
            with single_thread():
                sph.simulate(sph.load_scene(SCENE, table), engine=ctx.engine)
            outcomes[factor] = (math.inf, f"survived {SWEEP_STEPS} steps")
        except RunDiverged as e:
            outcomes[factor] = (float(e.failure.step), e.failure.cause)
    stopped_at, cause = outcomes[UNSTABLE]
    checks = [
        Check("bottom_pressure_error", bottom, BOUNDS["bottom_pressure"],
              note="|p_bottom / (rho0 g H) - 1|, averaged over the second half of the run, auto dt"),
        Check("residual_speed", speed, BOUNDS["residual_speed"], note="max |v| / sqrt(g H) at the end, auto dt"),
        Check("fixed_dt_refused", refused, 1.0, sense=">=",
              note=f"dt = 2 x bound = {2 * bound:.3g} s refused before the run (SceneError at time.dt)"),
        Check("steps_to_stop", stopped_at, BOUNDS["steps_to_stop"],
              note=f"dt = {UNSTABLE:g} x bound with allow_unstable_dt: the step the watchdog stopped; cause: {cause}"),
        Check("cause_named", 1.0 if cause.startswith("dt too large") else 0.0, 1.0, sense=">=",
              note="the diagnosis names the time step"),
    ]
    table = markdown_table(["run", "figure", "value"], [
        ["auto dt", "steps", result.steps], ["auto dt", "wall time [s]", seconds],
        ["auto dt", "bottom pressure / rho0 g H", result.summary["hydrostatic"]["bottom_pressure_ratio"]],
        ["auto dt", "max |v| / sqrt(g H) at the end", speed],
        ["dt = 2 x bound", "refused before the run", bool(refused)],
    ] + [[f"dt = {f:g} x bound, allowed", "outcome", f"stopped at step {n:.0f}" if math.isfinite(n) else why]
         for f, (n, why) in outcomes.items()])
    metrics = {"dx": dx, "t_end": t_end, "c0": C0, "steps": result.steps, "seconds": seconds,
               "dt_bound": bound, "stopped_at": stopped_at, "cause": cause,
               "sweep": {f"{f:g}": {"stopped_at": n, "outcome": why} for f, (n, why) in outcomes.items()}}
    return Outcome(checks=checks, table=table, metrics=metrics)
