"""Random scenes within the validated ranges never give silent garbage (the property test as a case).

Each scene is drawn from a seed: dimension 1-3, any kernel and formulation, h/dx in [1.0, 2.0],
jitter up to 0.4 dx, symplectic Euler or leapfrog, any subset of the effects (gravity; pressure with
c0 in [5, 50] m/s and clamping or not; laplacian, morris or artificial viscosity), a walled box
(dummy or Adami walls) or a periodic one, and either ``auto`` dt (cfl in [0.2, 1]) or a fixed dt
of 0.1 to 1 times the stability bound. One scene in four is deliberately unstable: a fixed dt of 5
to 30 times the bound with ``allow_unstable_dt``. Each runs 40 steps on the fast engine.

Every outcome must be one of: completed with every output finite; stopped by the watchdog
(RunDiverged, with a diagnosis); refused before the run (SceneError or ValueError). Anything else,
a NaN or Inf in an output or any other exception, is silent garbage and fails the case.
tests/test_hard_cases.py draws the seeds with hypothesis.
"""

from __future__ import annotations

import math

import numpy as np

import sph
from sph.core.protocol import RunDiverged
from sph.core.registry import FORMULATIONS, KERNELS
from sph.core.timestep import initial_bound
from sph.verification.case import Check, Context, Outcome, markdown_table, single_thread

NAME = "random_scenes"
TITLE = "Random scenes in the validated ranges: completed and finite, stopped by the watchdog, or refused"
WHAT = ("Scenes drawn at random from a seed (dimension, kernel, formulation, h/dx, jitter, integrator, effects, "
        "walls, dt; one in four with a fixed dt of 5-30 times the stability bound and allow_unstable_dt), 40 "
        "steps each on the fast engine. Each must complete with finite outputs, be stopped by the watchdog, or "
        "be refused before the run; a NaN or Inf in any output (silent garbage) or any other error fails the case.")

COUNT = {"quick": 6, "default": 40, "full": 200}
STEPS = 40
SIDE = {1: 30, 2: 10, 3: 5}  # fluid particles per side


def random_table(seed: int) -> dict:
    """A scene table drawn from the seed (plain data: the hypothesis test draws the seeds)."""
    rng = np.random.default_rng(seed)
    dim = int(rng.integers(1, 4))
    dx = 0.1
    n = SIDE[dim]
    walled = bool(rng.random() < 0.6)
    margin = 6 * dx
    fluid_upper = [n * dx] * dim
    lower = [-margin if walled else 0.0] * dim
    upper = [(n + (6 if walled else 0)) * dx + (margin if walled else 0.0)] * dim
    effects: dict = {}
    pressure = bool(rng.random() < 0.85)
    if pressure:
        effects["pressure"] = {"c0": float(rng.uniform(5.0, 50.0)), "clamp_negative": bool(rng.random() < 0.5)}
    gravity = bool(rng.random() < 0.5) or not pressure
    if gravity:
        effects["gravity"] = {"g": [0.0] * (dim - 1) + [-9.81]}
    models = ["laplacian", "morris"] + (["artificial"] if pressure else [])
    choice = int(rng.integers(0, len(models) + 1))
    if choice < len(models):
        model = models[choice]
        effects["viscosity"] = ({"model": model, "alpha": float(rng.uniform(0.0, 0.5))} if model == "artificial"
                                else {"model": model, "mu": float(10 ** rng.uniform(-3, 0))})
    table = {
        "scene": {"name": f"random_{seed}", "dimension": dim, "t_end": 1.0},
        "discretisation": {"dx": dx, "h_over_dx": float(rng.uniform(1.0, 2.0)),
                           "kernel": list(KERNELS)[int(rng.integers(len(KERNELS)))],
                           "formulation": list(FORMULATIONS)[int(rng.integers(len(FORMULATIONS)))]},
        "time": {"integrator": ["symplectic_euler", "leapfrog"][int(rng.integers(2))]},
        "domain": {"lower": lower, "upper": upper, **({} if walled else {"periodic": [True] * dim})},
        "fluid": {"rho0": 1000.0, "block": [{"lower": [0.0] * dim, "upper": fluid_upper}],
                  "jitter": float(rng.uniform(0.0, 0.4)), "seed": int(rng.integers(1000))},
        "effects": effects,
    }
    if walled:
        table["walls"] = {"model": ["dummy", "adami"][int(rng.integers(2))],
                          "container": {"lower": [0.0] * dim, "upper": [(n + 6) * dx] * dim}}
    kind = rng.random()
    if kind < 0.25:
        table["time"].update(dt=float(rng.uniform(5.0, 30.0)), allow_unstable_dt=True)  # x bound, set below
    elif kind < 0.6:
        table["time"]["dt"] = float(rng.uniform(0.1, 1.0))  # x bound, set below
    else:
        table["time"].update(dt="auto", cfl=float(rng.uniform(0.2, 1.0)))
    return table


def run_scene(seed: int, engine: str = "fast") -> tuple[str, str]:
    """(outcome, detail): outcome "finite", "stopped", "refused" or "garbage"."""
    table = random_table(seed)
    try:
        factor = table["time"]["dt"]
        probe = sph.parse_scene({**table, "time": {**table["time"], "dt": "auto"}})
        bound = initial_bound(probe, sph.make_state(probe).v)
        if not math.isfinite(bound):
            return "refused", "no stability bound applies"
        dt = (probe.time.cfl if factor == "auto" else factor) * bound
        t_end = STEPS * dt
        time = {**table["time"]} if factor == "auto" else {**table["time"], "dt": dt}
        scene = sph.parse_scene({**table, "time": time, "scene": {**table["scene"], "t_end": t_end},
                                 "output": {"every": t_end / 4}})
        with single_thread():
            result = sph.simulate(scene, engine=engine)
    except RunDiverged as e:
        return "stopped", str(e.failure.problem if e.failure else e)
    except (sph.SceneError, ValueError) as e:
        return "refused", str(e)
    except Exception as e:  # anything else is a defect
        return "garbage", f"{type(e).__name__}: {e}"
    finite = all(np.all(np.isfinite(getattr(s, k))) for s in result.snapshots for k in ("x", "v", "rho", "p"))
    finite = finite and all(np.all(np.isfinite(np.asarray(v, dtype=float))) for r in result.records for v in r.values())
    return ("finite", f"{result.steps} steps") if finite else ("garbage", "NaN or Inf in an output")


def run(ctx: Context) -> Outcome:
    count = ctx.pick(COUNT["quick"], COUNT["default"], COUNT["full"])
    outcomes = {seed: run_scene(seed, ctx.engine) for seed in range(count)}
    tally = {k: sum(1 for o, _ in outcomes.values() if o == k) for k in ("finite", "stopped", "refused", "garbage")}
    garbage = [f"seed {s}: {d}" for s, (o, d) in outcomes.items() if o == "garbage"]
    checks = [Check("silent_garbage", float(tally["garbage"]), 0.0,
                    note="; ".join(garbage) or f"{count} scenes: none gave a NaN/Inf output or an unexpected error")]
    rows = []
    for seed, (outcome, detail) in outcomes.items():
        t = random_table(seed)
        d = t["discretisation"]
        rows.append([seed, t["scene"]["dimension"], d["kernel"], d["formulation"], f"{d['h_over_dx']:.2f}",
                     ", ".join(t["effects"]) or "none", t.get("walls", {}).get("model", "periodic"),
                     t["time"]["dt"] if isinstance(t["time"]["dt"], str) else f"{t['time']['dt']:.2f} x bound",
                     outcome, detail[:80]])
    table = (f"{tally['finite']} completed and finite, {tally['stopped']} stopped by the watchdog, "
             f"{tally['refused']} refused, {tally['garbage']} silent garbage.\n\n"
             + markdown_table(["seed", "d", "kernel", "formulation", "h/dx", "effects", "walls", "dt", "outcome",
                               "detail"], rows))
    return Outcome(checks=checks, table=table, metrics={"tally": tally, "count": count})
