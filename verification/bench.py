"""``sph bench``: what a step costs, on the dam break at growing N, for both engines.

Each size runs in a fresh worker process, so that its peak memory and its start-up are its own:
it builds the scene at the dx that gives N particles, times the first step (compilation, or
loading the on-disk cache), then a few warm steps (median), one neighbour-list rebuild (median of
three) and counts the interacting pairs. The list is rebuilt only when a particle has moved half
the skin, which at fixed dt/h happens every ``interval`` steps independent of N; the interval is
measured once on a full small dam break, and the effective cost per step is
step + rebuild / interval. The reference engine is timed in-process at N <= 8 000.

Where the time goes: each warm step is also timed pass by pass (``PassClock``: the engine's
compiled passes and its list build, wrapped), the rest being the integrator's loops, the energy
budget's sums and the Python between them. The remedies are priced in one process, the plain step
and every remedy in alternating batches (``remedies_worker``), so that a machine whose speed drifts
between processes prices them all at the same speed. ``--repeat K`` runs every size K times (fresh processes);
the half-range of the K medians is the figure's noise, and ``--against FILE`` says which figures
moved by more than the noise of both runs (verification/bench_baseline.json is the committed one,
rewritten by ``--update-baseline``).
"""

from __future__ import annotations

import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

import sph
from sph.core.files import InputError, read_json, read_toml
from sph.core.schema import SceneError
from sph.driver.engines import make_engine
from sph.driver.environment import environment
from sph.driver.output import atomic_path, check_out, new_run_folder, write_json, write_text
from sph.driver.plotting import pyplot
from sph.driver.preflight import MEMORY_SHARE, available_memory, preflight
from sph.driver.run import time_step

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "scenes" / "dam_break_2d.toml"
SIZES = {2: (1e4, 3e4, 1e5, 3e5, 1e6), 3: (1e4, 3e4, 1e5, 3e5)}
REFERENCE_SIZES = (1000, 2000, 4096, 8000)
BASELINE = ROOT / "verification" / "bench_baseline.json"
NOISE_FLOOR = 0.02  # a figure within 2 % of the baseline never counts as moved (clock and frequency jitter)
OTHER = "other"  # the breakdown's rest: integrator loops, energy-budget sums, Python between the passes


# The remedies of docs/physics.md on the same dam break, each timed against the plain "flowing" step.
REMEDIES = {
    "continuity": {"discretisation": {"density": "continuity"}},
    "continuity+fourtakas": {"discretisation": {"density": "continuity"},
                             "effects": {"density_diffusion": {"model": "fourtakas", "delta": 0.1}}},
    "continuity+antuono": {"discretisation": {"density": "continuity"},
                           "effects": {"density_diffusion": {"model": "antuono", "delta": 0.1}}},
    "kernel_correction": {"effects": {"kernel_correction": {"model": "bonet_lok"}}},
    "velocity_damping": {"effects": {"damped_start": {"model": "velocity", "duration": 1.0, "rate": 10.0}}},
    "particle_shifting": {"effects": {"particle_shifting": {"model": "sun2017"}}},
}
VARIANTS = ("default", "no_viscosity", "zero_viscosity", "flowing", *REMEDIES)


def dam_break_table(dim: int, variant: str = "default") -> dict:
    """The shipped 2-D dam break with the plain method (summation density, no diffusion: the
    remedies are variants timed against it), or its 3-D extension (1 m deep column in a 1 m deep tank).

    Variants for the effects check: without the viscosity effect, or with it and alpha = 0 (both
    timed from random fluid velocities of 1 m/s rms, a flowing state)."""
    table = read_toml(SCENE, "scene file")
    table["discretisation"].pop("density", None)
    table["effects"].pop("density_diffusion", None)
    if variant == "no_viscosity":
        del table["effects"]["viscosity"]
    elif variant == "zero_viscosity":
        table["effects"]["viscosity"]["alpha"] = 0.0
    for section, changes in REMEDIES.get(variant, {}).items():
        table[section].update(changes)
    if dim == 3:
        table["scene"].update(name="dam_break_3d", dimension=3)
        table["domain"] = {"lower": [-0.3, -0.3, -0.3], "upper": [4.3, 3.3, 1.3]}
        table["fluid"]["block"][0].update(lower=[0.0, 0.0, 0.0], upper=[1.0, 2.0, 1.0])
        table["walls"]["container"] = {"lower": [0.0, 0.0, 0.0], "upper": [4.0, 3.0, 1.0]}
        table["effects"]["gravity"]["g"] = [0.0, -9.81, 0.0]
    return table


def particles_at(dx: float, dim: int, layers: int = 3) -> int:
    """Fluid + wall particles of the dam break at spacing dx (lattice counts, closed tank)."""
    fluid = round(1 / dx) * round(2 / dx) * (round(1 / dx) if dim == 3 else 1)
    tank = [round(4 / dx), round(3 / dx)] + ([round(1 / dx)] if dim == 3 else [])
    return fluid + int(np.prod([n + 2 * layers for n in tank]) - np.prod(tank))


DX_RANGE = (1e-6, 0.5)  # the spacings dx_for searches [m]


def dx_for(n: float, dim: int) -> float:
    """The dx whose dam break has about n particles."""
    return brentq(lambda dx: math.log(particles_at(dx, dim)) - math.log(n), *DX_RANGE, xtol=1e-12)


# ---- worker: one size in its own process --------------------------------------------------------

class PassClock:
    """Wall time of each of a fast engine's compiled passes and of its list build, summed over the
    calls it sees. The callables are wrapped, not changed, so the arithmetic is the engine's own."""

    def __init__(self, engine):
        self.seconds: dict[str, float] = {}
        engine.passes = engine.passes._replace(
            **{name: self._timed(name, f) for name, f in engine.passes._asdict().items()})
        engine._build = self._timed("list rebuild", engine._build)

    def _timed(self, name: str, f):
        def call(*args):
            start = time.perf_counter()
            try:
                return f(*args)
            finally:
                self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start
        return call


def breakdown(eng, state, dt: float, steps: int) -> dict[str, float]:
    """Seconds per step in each pass over ``steps`` more steps, and the rest as ``OTHER``; a list
    rebuild that falls among them is left out (the bench prices rebuilds on their own)."""
    clock = PassClock(eng)
    start = time.perf_counter()
    for _ in range(steps):
        eng.step(state, dt)
    total = time.perf_counter() - start - clock.seconds.pop("list rebuild", 0.0)
    per_step = {name: s / steps for name, s in sorted(clock.seconds.items(), key=lambda kv: -kv[1])}
    per_step[OTHER] = max(0.0, total / steps - sum(per_step.values()))
    return per_step


def worker(engine: str, dim: int, n: float, steps: int, variant: str = "default") -> dict:
    t0 = time.perf_counter()
    import numba  # imported here on purpose: its import is part of the start-up time measured

    scene = sph.parse_scene(dam_break_table(dim, variant), {"discretisation.dx": repr(dx_for(n, dim))})
    state = sph.make_state(scene)
    if variant != "default":  # a flowing state, so that the viscosity's v_ij . x_ij < 0 branch is taken
        rng = np.random.default_rng(0)
        state.v[state.fluid] = rng.normal(scale=1.0, size=state.v[state.fluid].shape)
    t_setup = time.perf_counter()
    eng = make_engine(engine, scene)
    dt = time_step(scene, state)
    eng.step(state, dt)
    t_first = time.perf_counter()
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        eng.step(state, dt)
        times.append(time.perf_counter() - start)
    out = {"engine": engine, "variant": variant, "dim": dim, "particles": state.n, "dx": scene.discretisation.dx,
           "threads": numba.get_num_threads(), "step_s": float(np.median(times)),
           "first_step_s": t_first - t_setup, "start_to_first_step_s": t_first - t0,
           "setup_s": t_setup - t0}
    if engine == "fast":
        rebuilds = []
        for _ in range(3):
            start = time.perf_counter()
            eng._build(state)
            rebuilds.append(time.perf_counter() - start)
        out["rebuild_s"] = float(np.median(rebuilds))
        out["breakdown_s"] = breakdown(eng, state, dt, steps)
    out["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    out["pairs"] = int(eng.evaluate(state).pairs)
    return out


PLAIN = "flowing"  # the plain step the remedies are priced against
# Batches of each variant in one remedies worker, and the timed steps of a batch. Short batches in many rounds:
# this machine's speed changes by up to a factor 2 within seconds, and a batch's ratio to the plain batch beside
# it only holds while both run at one speed (5 rounds of 10 steps: Antuono's overhead +23 % and +38 % in two runs
# of the same code; 25 rounds of 2: +25, +26, +25 % in three).
ROUNDS = 25
BATCH = 2


def remedies_worker(dim: int, n: float, steps: int = BATCH, rounds: int = ROUNDS) -> dict:
    """The plain step and every remedy of REMEDIES in one process, timed in alternating batches: each
    round runs every variant once more (a step to bring its arrays back into the caches, then ``steps``
    timed steps), so that a machine that slows down or speeds up between runs (seen here: a factor 1.8
    within an hour) slows all of them alike. Steps with a list rebuild are left out. Per variant: the
    median step, the overhead over the plain step (the median over the rounds of the ratio of the two
    batches' medians) and the seconds per step in each pass (``PassClock``) over the timed steps."""
    runs = {}
    for variant in (PLAIN, *REMEDIES):
        scene = sph.parse_scene(dam_break_table(dim, variant), {"discretisation.dx": repr(dx_for(n, dim))})
        state = sph.make_state(scene)
        state.v[state.fluid] = np.random.default_rng(0).normal(scale=1.0, size=state.v[state.fluid].shape)
        eng = make_engine("fast", scene)
        dt = time_step(scene, state)
        for _ in range(2):  # compilation, then a warm step
            eng.step(state, dt)
        runs[variant] = {"eng": eng, "state": state, "dt": dt, "clock": PassClock(eng), "times": [], "rounds": [],
                         "passes": {}}
    for _ in range(rounds):
        for r in runs.values():
            eng, state, dt, clock = r["eng"], r["state"], r["dt"], r["clock"]
            eng.step(state, dt)
            batch = []
            for _ in range(steps):
                before, rebuilds = dict(clock.seconds), eng.rebuilds
                start = time.perf_counter()
                eng.step(state, dt)
                seconds = time.perf_counter() - start
                if eng.rebuilds == rebuilds:
                    batch.append(seconds)
                    for name, total in clock.seconds.items():
                        r["passes"][name] = r["passes"].get(name, 0.0) + total - before.get(name, 0.0)
            r["times"] += batch
            r["rounds"].append(float(np.median(batch)) if batch else math.nan)
    plain = np.array(runs[PLAIN]["rounds"])
    out = {"particles": runs[PLAIN]["state"].n, "threads": numba_threads(), "variants": {}}
    for variant, r in runs.items():
        count = len(r["times"])
        per_step = {name: t / count for name, t in sorted(r["passes"].items(), key=lambda kv: -kv[1])}
        step = float(np.median(r["times"]))
        per_step[OTHER] = max(0.0, step - sum(per_step.values()))
        out["variants"][variant] = {"step_s": step, "breakdown_s": per_step,
                                    "overhead": float(np.nanmedian(np.array(r["rounds"]) / plain)) - 1.0}
    return out


def numba_threads() -> int:
    import numba  # heavy: only in a worker
    return numba.get_num_threads()


def run_worker(engine: str, dim: int, n: float, steps: int, env: dict, variant: str = "default") -> dict:
    """``worker`` (or, with the variant "remedies", ``remedies_worker``) in a fresh process."""
    cmd = [sys.executable, "-m", "sph.verification.bench", "--worker", engine, str(dim), repr(n), str(steps),
           variant]
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"bench worker failed ({' '.join(cmd)}):\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def measure_remedies(dim: int, n: float, steps: int, env: dict, repeat: int = 1) -> dict:
    """``remedies_worker`` ``repeat`` times in fresh processes, combined by ``combine_remedy_runs``."""
    return combine_remedy_runs([run_worker("fast", dim, n, steps, env, "remedies") for _ in range(repeat)])


def combine_remedy_runs(runs: list[dict]) -> dict:
    """Per variant the median of the runs' step and overhead, each run's overhead (``overhead_runs``) and
    the noise of each (half the range of the runs over their median; for the overhead, in points of
    the plain step)."""
    out = {"particles": runs[0]["particles"], "threads": runs[0]["threads"], "variants": {}}
    for variant in runs[0]["variants"]:
        rows = [r["variants"][variant] for r in runs]
        steps_s = np.array([row["step_s"] for row in rows])
        overheads = np.array([row["overhead"] for row in rows])
        middle = sorted(rows, key=lambda row: row["step_s"])[len(rows) // 2]
        out["variants"][variant] = {"step_s": float(np.median(steps_s)), "overhead": float(np.median(overheads)),
                                    "overhead_runs": [float(o) for o in overheads],
                                    "noise": float((steps_s.max() - steps_s.min()) / (2 * np.median(steps_s))),
                                    "overhead_noise": float((overheads.max() - overheads.min()) / 2),
                                    "breakdown_s": middle["breakdown_s"]}
    return out


def measure(engine: str, dim: int, n: float, steps: int, env: dict, variant: str = "default", repeat: int = 1,
            interval: float | None = None) -> dict:
    """One size, ``repeat`` times in fresh processes: the median run's figures, the effective step
    (with the list rebuild every ``interval`` steps, fast engine) and its noise, the half-range of
    the repeats over their median (0 for one run)."""
    runs = [run_worker(engine, dim, n, steps, env, variant) for _ in range(repeat)]
    for r in runs:
        r["effective_step_s"] = r["step_s"] + (r["rebuild_s"] / interval if interval and "rebuild_s" in r else 0.0)
    times = np.array([r["effective_step_s"] for r in runs])
    row = dict(sorted(runs, key=lambda r: r["effective_step_s"])[len(runs) // 2])
    row["effective_step_s"] = float(np.median(times))
    row["step_s"] = float(np.median([r["step_s"] for r in runs]))
    row["noise"] = float((times.max() - times.min()) / (2 * np.median(times)))
    row["repeats_s"] = times.tolist()
    row["ns_per_particle_step"] = 1e9 * row["effective_step_s"] / row["particles"]
    return row


def rebuild_interval(dim: int) -> float:
    """Mean steps between list rebuilds over a whole small dam break (the interval does not depend
    on N: dt and the skin both scale with h)."""
    scene = sph.parse_scene(dam_break_table(dim), {"discretisation.dx": repr(dx_for(3000, dim))})
    state = sph.make_state(scene)
    eng = make_engine("fast", scene)
    while state.t < scene.scene.t_end:
        eng.step(state, min(time_step(scene, state), scene.scene.t_end - state.t))
    return state.step / max(1, eng.rebuilds)


def scaling_exponent(n: list[float], t: list[float]) -> float:
    """Least-squares slope of log(time per step) against log(N)."""
    return float(np.polyfit(np.log(n), np.log(t), 1)[0])


def pass_table(rows: list[dict], interval: float) -> list[str]:
    """Where a step's time goes: ns per particle-step in each pass (columns: the sizes), the list
    rebuild amortised over its interval, and the share of the largest size's step."""
    names = list(dict.fromkeys(name for r in rows for name in r["breakdown_s"]))
    names = [name for name in names if name != OTHER] + [OTHER]
    last = rows[-1]
    lines = [f"{'pass':>22} " + " ".join(f"{r['particles']:>10,}" for r in rows) + f" {'share':>6}"]
    for name in [*names, "list rebuild"]:
        per_step = [r["rebuild_s"] / interval if name == "list rebuild" else r["breakdown_s"].get(name, 0.0)
                    for r in rows]
        share = per_step[-1] / last["effective_step_s"]
        lines.append(f"{name:>22} " + " ".join(f"{1e9 * t / r['particles']:>10.1f}" for t, r in zip(per_step, rows))
                     + f" {100 * share:>5.1f}%")
    return lines


def figures(results: dict) -> dict[str, dict]:
    """The figures a baseline holds and ``--against`` compares: each with its value, unit and noise."""
    out = {}
    for r in results["fast"]:
        out[f"{results['dim']}-D fast, N = {r['requested']:g}: ns per particle-step"] = {
            "value": r["ns_per_particle_step"], "unit": "ns", "noise": r["noise"]}
    rem = results["remedies"]
    for name, r in {"plain (flowing)": rem["plain"], **rem["variants"]}.items():
        out[f"{results['dim']}-D {name}, N = {rem['requested']:g}: step"] = {
            "value": 1e3 * r["step_s"], "unit": "ms", "noise": r["noise"]}
    return out


def compare(now: dict[str, dict], baseline: dict, log=print, threads: int | None = None) -> list[str]:
    """Print every figure beside the baseline's; returns the names of those that got slower by more
    than the noise of both runs (and at least NOISE_FLOOR)."""
    base = baseline["figures"]
    slower = []
    machine = baseline.get("machine") if isinstance(baseline.get("machine"), dict) else {}
    log(f"against the baseline of {baseline.get('recorded', '?')} ({machine.get('cpu', '?')}, "
        f"{machine.get('numba_threads', '?')} threads):")
    if threads is not None and machine.get("numba_threads") not in (None, threads):
        log(f"note: this run used {threads} threads, the baseline {machine['numba_threads']}: the figures differ for that")
    log(f"{'figure':>52} {'baseline':>10} {'now':>10} {'change':>8} {'noise':>7}  verdict")
    for name, fig in now.items():
        old = base.get(name)
        if not isinstance(old, dict) or not all(isinstance(old.get(k), (int, float)) for k in ("value", "noise")):
            log(f"{name:>52} {'-':>10} {fig['value']:>10.3g} {'':>8} {'':>7}  not in the baseline")
            continue
        if not (math.isfinite(old["value"]) and old["value"] > 0):
            log(f"{name:>52} {old['value']!r:>10} {fig['value']:>10.3g} {'':>8} {'':>7}  baseline value unusable")
            continue
        change = fig["value"] / old["value"] - 1
        noise = max(NOISE_FLOOR, fig["noise"] + old["noise"])
        verdict = "within noise" if abs(change) <= noise else ("SLOWER" if change > 0 else "faster")
        if verdict == "SLOWER":
            slower.append(name)
        log(f"{name:>52} {old['value']:>10.3g} {fig['value']:>10.3g} {100 * change:>+7.1f}% {100 * noise:>6.1f}%  {verdict}")
    return slower


def load_baseline(path: str | Path) -> dict:
    """A baseline written by ``--update-baseline``: a JSON object with a 'figures' object."""
    baseline = read_json(path, "bench baseline")
    if not isinstance(baseline.get("figures"), dict):
        raise InputError(path, "a bench baseline holds a 'figures' object (sph bench --update-baseline writes one)")
    return baseline


def scaling(results: dict, dim: int, sizes: tuple[float, ...], steps: int, env: dict, repeat: int, interval: float,
            n_effects: float, reference: bool, log) -> None:
    """The figures of the sizes (into ``results``): compilation, ns per particle-step with noise, where
    the time goes, the reference engine beside the fast one, what leaving the viscosity out saves, the
    scaling exponent."""
    with tempfile.TemporaryDirectory() as cache:  # an empty Numba cache: the first run compiles
        env_cold = dict(env, NUMBA_CACHE_DIR=cache)
        cold = run_worker("fast", dim, sizes[0], 1, env_cold)
        warm = run_worker("fast", dim, sizes[0], 1, env_cold)
    results["compile_s"] = cold["first_step_s"]
    results["cached_start_to_first_step_s"] = warm["start_to_first_step_s"]
    log(f"compile (empty cache, N = {cold['particles']:,}): {cold['first_step_s']:.1f} s; cached run, process "
        f"start to first step done: {warm['start_to_first_step_s']:.2f} s")
    log(f"{'engine':>9} {'N':>9} {'ns/step/particle':>17} {'incl. rebuild':>14} {'noise':>6} {'pairs/s':>10} "
        f"{'peak MB':>8} {'B/particle':>10}")
    for n in sizes:
        r = measure("fast", dim, n, steps, env, repeat=repeat, interval=interval)
        r["requested"] = n
        r["ns_per_particle_step_no_rebuild"] = 1e9 * r["step_s"] / r["particles"]
        r["pairs_per_second"] = r["pairs"] / r["effective_step_s"]
        results["fast"].append(r)
        log(f"{'fast':>9} {r['particles']:>9,} {r['ns_per_particle_step_no_rebuild']:>17.0f} "
            f"{r['ns_per_particle_step']:>14.0f} {100 * r['noise']:>5.1f}% {r['pairs_per_second']:>10.2e} "
            f"{r['peak_rss_bytes'] / 2**20:>8.0f} {r['peak_rss_bytes'] / r['particles']:>10.0f}")
    log("where the time goes (ns per particle-step; share of the largest size's step, rebuild included):")
    for line in pass_table(results["fast"], interval):
        log(line)
    if reference:
        results["speedup"] = {}
        for n in REFERENCE_SIZES:
            ref = measure("reference", dim, n, 3, env)
            fast = measure("fast", dim, n, steps, env, interval=interval)
            results["reference"].append(ref)
            results.setdefault("fast_small", []).append(fast)
            results["speedup"][ref["particles"]] = ref["effective_step_s"] / fast["effective_step_s"]
            log(f"{'reference':>9} {ref['particles']:>9,} {ref['ns_per_particle_step']:>17.0f}   "
                f"fast {fast['ns_per_particle_step']:.0f}: {results['speedup'][ref['particles']]:.0f} x faster")
    effects = {v: run_worker("fast", dim, n_effects, 2 * steps, env, v) for v in ("no_viscosity", "zero_viscosity")}
    results["effects"] = {"particles": effects["no_viscosity"]["particles"],
                          "no_viscosity_step_s": effects["no_viscosity"]["step_s"],
                          "zero_viscosity_step_s": effects["zero_viscosity"]["step_s"],
                          "saving": 1 - effects["no_viscosity"]["step_s"] / effects["zero_viscosity"]["step_s"]}
    log(f"N = {results['effects']['particles']:,}: no viscosity effect {1e3 * effects['no_viscosity']['step_s']:.2f} ms "
        f"per step, the effect with alpha = 0 {1e3 * effects['zero_viscosity']['step_s']:.2f} ms: "
        f"{100 * results['effects']['saving']:.0f} % saved")
    big = [r for r in results["fast"] if r["particles"] >= 0.9e4]
    if len(big) >= 2:
        results["scaling_exponent"] = scaling_exponent([r["particles"] for r in big],
                                                       [r["effective_step_s"] for r in big])
        log(f"scaling exponent of time per step against N ({big[0]['particles']:,} to "
            f"{big[-1]['particles']:,}): {results['scaling_exponent']:.3f}")


def bench(dim: int = 2, sizes: tuple[float, ...] | None = None, threads: int | None = None,
          steps: int = 10, out: str | Path | None = "reports", reference: bool = True, repeat: int = 1,
          remedies_only: bool = False, against: str | Path | None = None, update_baseline: bool = False,
          log=print) -> dict:
    """Run the benchmark; print its tables and (with ``out``) write a run folder. Returns the figures;
    with ``against``, ``results["slower"]`` names the figures that got slower than the baseline's."""
    sizes = tuple(sizes or ((1e5,) if remedies_only else SIZES[dim]))
    if remedies_only and len(sizes) != 1:
        raise SceneError("--sizes", f"--remedies times one size, got {len(sizes)}")
    if update_baseline and (remedies_only or repeat < 3):
        raise SceneError("--update-baseline", "a baseline holds every figure with its noise: run it without "
                         "--remedies and with --repeat 3 or more")
    baseline = load_baseline(against) if against is not None else None  # a bad file stops us before any run
    if out is not None:
        check_out(out)
    smallest, largest = particles_at(DX_RANGE[1], dim), particles_at(DX_RANGE[0], dim)
    for n in sizes:  # every size fits, before the first worker starts
        if not smallest <= n <= largest:
            raise SceneError("--sizes", f"{n:g}: the {dim}-D dam break takes {smallest} to {largest:.2g} particles")
        scene = sph.parse_scene(dam_break_table(dim), {"discretisation.dx": repr(dx_for(n, dim))})
        try:
            preflight(scene, make_engine("fast", scene), way_out="choose smaller --sizes", steps=False)
        except SceneError as e:
            raise SceneError("--sizes", f"N = {n:g}: {e}") from None
    n_effects = min(sizes, key=lambda n: abs(math.log(n / 1e5)))
    variants = [sph.parse_scene(dam_break_table(dim, v), {"discretisation.dx": repr(dx_for(n_effects, dim))})
                for v in (PLAIN, *REMEDIES)]
    try:
        need = sum(preflight(v, make_engine("fast", v), way_out="choose smaller --sizes", steps=False).memory
                   for v in variants)
    except SceneError as e:
        raise SceneError("--sizes", f"N = {n_effects:g}: {e}") from None
    if need > MEMORY_SHARE * available_memory():  # the remedies worker holds them all at once
        raise SceneError("--sizes", f"N = {n_effects:g}: the plain step and the {len(REMEDIES)} remedies, timed in "
                         f"one process, need about {need / 2**30:.1f} GiB; choose a smaller size")
    env = dict(os.environ)
    if threads:
        env["NUMBA_NUM_THREADS"] = str(threads)
    results: dict = {"dim": dim, "sizes": list(sizes), "repeat": repeat, "fast": [], "reference": []}
    interval = rebuild_interval(dim)
    results["rebuild_interval_steps"] = interval
    log(f"neighbour-list rebuild every {interval:.1f} steps (mean over a full dam break)")
    if not remedies_only:
        scaling(results, dim, sizes, steps, env, repeat, interval, n_effects, reference, log)
    remedies = measure_remedies(dim, n_effects, steps, env, repeat=repeat)
    flowing = remedies["variants"].pop(PLAIN)
    results["remedies"] = {"particles": remedies["particles"], "requested": n_effects, "variants": {},
                           "plain": {k: flowing[k] for k in ("step_s", "noise", "breakdown_s")}}
    log(f"remedies at N = {remedies['particles']:,} (one process, {ROUNDS} alternating batches of {BATCH} steps "
        f"without rebuilds; the plain method {1e3 * flowing['step_s']:.2f} ms, noise {100 * flowing['noise']:.1f} %):")
    for name, r in remedies["variants"].items():
        extra = {k: t - flowing["breakdown_s"].get(k, 0.0) for k, t in r["breakdown_s"].items()}
        where = ", ".join(f"{k} {1e3 * t:+.2f}" for k, t in sorted(extra.items(), key=lambda kv: -abs(kv[1]))[:3])
        results["remedies"]["variants"][name] = r
        runs = f"; runs {' '.join(f'{100 * o:+.0f}' for o in r['overhead_runs'])} %" if repeat > 1 else ""
        log(f"  {name:22} {1e3 * r['step_s']:.2f} ms per step: {100 * r['overhead']:+.0f} % "
            f"+- {100 * r['overhead_noise']:.0f}{runs} (ms: {where})")
    results["figures"] = figures(results)
    if baseline is not None:
        results["slower"] = compare(results["figures"], baseline, log, threads=remedies["threads"])
        if repeat == 1:
            log("note: with --repeat 1 this run's noise is not measured (0); only the baseline's counts")
        log(f"{len(results['slower'])} figure(s) slower than the baseline by more than their noise"
            + (": " + "; ".join(results["slower"]) if results["slower"] else ""))
    if update_baseline:
        record = {"recorded": time.strftime("%Y-%m-%d"),
                  "machine": dict(environment(), numba_threads=remedies["threads"]),  # the workers' count
                  "options": {"dim": dim, "sizes": list(sizes), "threads": threads, "steps": steps, "repeat": repeat,
                              "remedies_only": remedies_only},
                  "figures": results["figures"]}
        write_json(BASELINE, record)
        log(f"baseline written: {BASELINE}")
    if out is not None:
        folder = write_report(results, out)
        log(f"report: {folder / 'report.md'}")
        results["folder"] = str(folder)
    return results


def write_report(results: dict, out: str | Path) -> Path:
    """A run folder with report.md, metrics.json and (with sizes timed) the log-log plot of both engines."""
    folder = new_run_folder(out, f"bench_{results['dim']}d")
    lines = [f"# Benchmark: dam break {results['dim']}-D\n",
             "Wendland C2, h/dx = 1.3, gravity + pressure + artificial viscosity + Adami walls; medians "
             f"of warm steps after compilation, each size in its own process ({results['repeat']} run(s) each; "
             "noise: half the range of the runs' medians over their median).\n",
             f"- neighbour-list rebuild every {results['rebuild_interval_steps']:.1f} steps (full small dam break)"]
    if results["fast"]:
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for key, label, style in (("fast", "fast (incl. rebuilds)", "o-"), ("reference", "reference", "s-")):
            rows = results.get(key) or []
            if rows:
                ax.loglog([r["particles"] for r in rows], [r["effective_step_s"] for r in rows], style, label=label)
        n0, t0 = results["fast"][0]["particles"], results["fast"][0]["effective_step_s"]
        ns = np.array([n0, results["fast"][-1]["particles"]])
        ax.loglog(ns, t0 * ns / n0, "k:", label="O(N)")
        ax.set(xlabel="particles N", ylabel="wall time per step [s]",
               title=f"dam break {results['dim']}-D, {results['fast'][0]['threads']} threads")
        ax.legend()
        fig.tight_layout()
        with atomic_path(folder / "figures" / "scaling.png") as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)
        lines += [f"- compile with an empty cache: {results['compile_s']:.1f} s; a cached run reaches its first "
                  f"step {results['cached_start_to_first_step_s']:.2f} s after the process starts",
                  f"- scaling exponent of time per step against N: {results.get('scaling_exponent', float('nan')):.3f}",
                  f"- effects: at N = {results['effects']['particles']:,} a step without the viscosity effect takes "
                  f"{1e3 * results['effects']['no_viscosity_step_s']:.2f} ms, with it and alpha = 0 "
                  f"{1e3 * results['effects']['zero_viscosity_step_s']:.2f} ms ({100 * results['effects']['saving']:.0f} % "
                  "saved; rebuilds excluded)\n",
                  "| N | ns per particle-step | without rebuilds | noise | pair interactions/s | peak memory [MB] | bytes/particle |",
                  "|---|---|---|---|---|---|---|"]
        for r in results["fast"]:
            lines.append(f"| {r['particles']:,} | {r['ns_per_particle_step']:.0f} | "
                         f"{r['ns_per_particle_step_no_rebuild']:.0f} | {100 * r['noise']:.1f} % | {r['pairs_per_second']:.3g} | "
                         f"{r['peak_rss_bytes'] / 2**20:.0f} | {r['peak_rss_bytes'] / r['particles']:.0f} |")
        lines += ["\nWhere the time goes (ns per particle-step):\n", "```", *pass_table(results["fast"],
                  results["rebuild_interval_steps"]), "```"]
    if results.get("speedup"):
        lines += ["\n| N | reference ns/particle-step | fast ns/particle-step | fast / reference |", "|---|---|---|---|"]
        for ref, fast in zip(results["reference"], results["fast_small"]):
            lines.append(f"| {ref['particles']:,} | {ref['ns_per_particle_step']:.0f} | "
                         f"{fast['ns_per_particle_step']:.0f} | {results['speedup'][ref['particles']]:.0f} x |")
    rem = results["remedies"]
    lines += [f"\nRemedies at N = {rem['particles']:,} (one process, the plain step and every remedy in {ROUNDS} "
              f"alternating batches of steps without rebuilds; against the plain step of "
              f"{1e3 * rem['plain']['step_s']:.2f} ms):\n",
              "| remedy | ms per step | over the plain step | each run's | its noise (points) | step noise |",
              "|---|---|---|---|---|---|"]
    lines += [f"| {name} | {1e3 * r['step_s']:.2f} | {100 * r['overhead']:+.0f} % | "
              f"{' '.join(f'{100 * o:+.0f}' for o in r['overhead_runs'])} % | {100 * r['overhead_noise']:.0f} | "
              f"{100 * r['noise']:.1f} % |" for name, r in rem["variants"].items()]
    if results["fast"]:
        lines += ["\n![scaling](figures/scaling.png)\n"]
    if "slower" in results:
        lines += [f"\nAgainst the baseline: {len(results['slower'])} figure(s) slower by more than their noise"
                  + ("".join(f"\n- {name}" for name in results["slower"]) if results["slower"] else ".")]
    write_text(folder / "report.md", "\n".join(lines) + "\n")
    write_json(folder / "metrics.json", dict(results, environment=environment()))
    return folder


if __name__ == "__main__":
    if sys.argv[1:2] == ["--worker"]:
        engine, dim, n, steps = sys.argv[2], int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
        if sys.argv[6] == "remedies":
            print(json.dumps(remedies_worker(dim, n)))
        else:
            print(json.dumps(worker(engine, dim, n, steps, sys.argv[6])))
