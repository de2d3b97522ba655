"""``sph bench``: what a step costs, on the dam break at growing N, for both engines.

Each size runs in a fresh worker process, so that its peak memory and its start-up are its own:
it builds the scene at the dx that gives N particles, times the first step (compilation, or
loading the on-disk cache), then a few warm steps (median), one neighbour-list rebuild (median of
three) and counts the interacting pairs. The list is rebuilt only when a particle has moved half
the skin, which at fixed dt/h happens every ``interval`` steps independent of N; the interval is
measured once on a full small dam break, and the effective cost per step is
step + rebuild / interval. The reference engine is timed in-process at N <= 8 000.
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
from sph.core.files import read_toml
from sph.core.schema import SceneError
from sph.driver.engines import make_engine
from sph.driver.environment import environment
from sph.driver.output import atomic_path, check_out, new_run_folder, write_json, write_text
from sph.driver.plotting import pyplot
from sph.driver.preflight import preflight
from sph.driver.run import time_step

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "scenes" / "dam_break_2d.toml"
SIZES = {2: (1e4, 3e4, 1e5, 3e5, 1e6), 3: (1e4, 3e4, 1e5, 3e5)}
REFERENCE_SIZES = (1000, 2000, 4096, 8000)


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
    out["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    out["pairs"] = int(eng.evaluate(state).pairs)
    return out


def run_worker(engine: str, dim: int, n: float, steps: int, env: dict, variant: str = "default") -> dict:
    cmd = [sys.executable, "-m", "sph.verification.bench", "--worker", engine, str(dim), repr(n), str(steps),
           variant]
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"bench worker failed ({' '.join(cmd)}):\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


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


def bench(dim: int = 2, sizes: tuple[float, ...] | None = None, threads: int | None = None,
          steps: int = 10, out: str | Path | None = "reports", reference: bool = True,
          log=print) -> dict:
    """Run the benchmark; print a table and (with ``out``) write a run folder. Returns the figures."""
    sizes = tuple(sizes or SIZES[dim])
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
    env = dict(os.environ)
    if threads:
        env["NUMBA_NUM_THREADS"] = str(threads)
    results: dict = {"dim": dim, "sizes": list(sizes), "fast": [], "reference": []}
    with tempfile.TemporaryDirectory() as cache:  # an empty Numba cache: the first run compiles
        env_cold = dict(env, NUMBA_CACHE_DIR=cache)
        cold = run_worker("fast", dim, sizes[0], 1, env_cold)
        warm = run_worker("fast", dim, sizes[0], 1, env_cold)
    results["compile_s"] = cold["first_step_s"]
    results["cached_start_to_first_step_s"] = warm["start_to_first_step_s"]
    log(f"compile (empty cache): {cold['first_step_s']:.1f} s; cached run, process start to first "
        f"step done: {warm['start_to_first_step_s']:.2f} s")
    interval = rebuild_interval(dim)
    results["rebuild_interval_steps"] = interval
    log(f"neighbour-list rebuild every {interval:.1f} steps (mean over a full dam break)")
    log(f"{'engine':>9} {'N':>9} {'ns/step/particle':>17} {'incl. rebuild':>14} {'pairs/s':>10} "
        f"{'peak MB':>8} {'B/particle':>10}")
    for n in sizes:
        r = run_worker("fast", dim, n, steps, env)
        r["effective_step_s"] = r["step_s"] + r["rebuild_s"] / interval
        r["ns_per_particle_step"] = 1e9 * r["effective_step_s"] / r["particles"]
        r["ns_per_particle_step_no_rebuild"] = 1e9 * r["step_s"] / r["particles"]
        r["pairs_per_second"] = r["pairs"] / r["effective_step_s"]
        results["fast"].append(r)
        log(f"{'fast':>9} {r['particles']:>9,} {r['ns_per_particle_step_no_rebuild']:>17.0f} "
            f"{r['ns_per_particle_step']:>14.0f} {r['pairs_per_second']:>10.2e} "
            f"{r['peak_rss_bytes'] / 2**20:>8.0f} {r['peak_rss_bytes'] / r['particles']:>10.0f}")
    if reference:
        results["speedup"] = {}
        for n in REFERENCE_SIZES:
            ref = run_worker("reference", dim, n, 3, env)
            fast = run_worker("fast", dim, n, steps, env)
            ref["effective_step_s"] = ref["step_s"]
            fast["effective_step_s"] = fast["step_s"] + fast["rebuild_s"] / interval
            for r in (ref, fast):
                r["ns_per_particle_step"] = 1e9 * r["effective_step_s"] / r["particles"]
            results["reference"].append(ref)
            results.setdefault("fast_small", []).append(fast)
            results["speedup"][ref["particles"]] = ref["effective_step_s"] / fast["effective_step_s"]
            log(f"{'reference':>9} {ref['particles']:>9,} {ref['ns_per_particle_step']:>17.0f}   "
                f"fast {fast['ns_per_particle_step']:.0f}: {results['speedup'][ref['particles']]:.0f} x faster")
    n_effects = min(sizes, key=lambda n: abs(math.log(n / 1e5)))
    effects = {v: run_worker("fast", dim, n_effects, 2 * steps, env, v) for v in VARIANTS[1:]}
    results["effects"] = {"particles": effects["no_viscosity"]["particles"],
                          "no_viscosity_step_s": effects["no_viscosity"]["step_s"],
                          "zero_viscosity_step_s": effects["zero_viscosity"]["step_s"],
                          "saving": 1 - effects["no_viscosity"]["step_s"] / effects["zero_viscosity"]["step_s"]}
    log(f"N = {results['effects']['particles']:,}: no viscosity effect {1e3 * effects['no_viscosity']['step_s']:.2f} ms "
        f"per step, the effect with alpha = 0 {1e3 * effects['zero_viscosity']['step_s']:.2f} ms: "
        f"{100 * results['effects']['saving']:.0f} % saved")
    flowing = run_worker("fast", dim, n_effects, 2 * steps, env, "flowing")["step_s"]
    results["remedies"] = {"particles": effects["no_viscosity"]["particles"], "plain_step_s": flowing}
    for name in REMEDIES:
        step = run_worker("fast", dim, n_effects, 2 * steps, env, name)["step_s"]
        results["remedies"][name] = {"step_s": step, "overhead": step / flowing - 1}
        log(f"  remedy {name:22} {1e3 * step:.2f} ms per step: {100 * (step / flowing - 1):+.0f} % over the plain "
            f"method ({1e3 * flowing:.2f} ms)")
    big = [r for r in results["fast"] if r["particles"] >= 0.9e4]
    if len(big) >= 2:
        results["scaling_exponent"] = scaling_exponent([r["particles"] for r in big],
                                                       [r["effective_step_s"] for r in big])
        log(f"scaling exponent of time per step against N ({big[0]['particles']:,} to "
            f"{big[-1]['particles']:,}): {results['scaling_exponent']:.3f}")
    if out is not None:
        folder = write_report(results, out)
        log(f"report: {folder / 'report.md'}")
        results["folder"] = str(folder)
    return results


def write_report(results: dict, out: str | Path) -> Path:
    """A run folder with report.md, metrics.json and the log-log plot of both engines."""
    plt = pyplot()


    folder = new_run_folder(out, f"bench_{results['dim']}d")
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for key, label, style in (("fast", "fast (incl. rebuilds)", "o-"), ("reference", "reference", "s-")):
        rows = results.get(key) or []
        if rows:
            ax.loglog([r["particles"] for r in rows], [r["effective_step_s"] for r in rows], style, label=label)
    if results["fast"]:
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
    lines = [f"# Benchmark: dam break {results['dim']}-D\n",
             "Wendland C2, h/dx = 1.3, gravity + pressure + artificial viscosity + Adami walls; medians "
             "of warm steps after compilation, each size in its own process.\n",
             f"- compile with an empty cache: {results['compile_s']:.1f} s; a cached run reaches its first "
             f"step {results['cached_start_to_first_step_s']:.2f} s after the process starts",
             f"- neighbour-list rebuild every {results['rebuild_interval_steps']:.1f} steps (full small dam break)",
             f"- scaling exponent of time per step against N: {results.get('scaling_exponent', float('nan')):.3f}",
             f"- effects: at N = {results['effects']['particles']:,} a step without the viscosity effect takes "
             f"{1e3 * results['effects']['no_viscosity_step_s']:.2f} ms, with it and alpha = 0 "
             f"{1e3 * results['effects']['zero_viscosity_step_s']:.2f} ms ({100 * results['effects']['saving']:.0f} % saved; "
             "rebuilds excluded)\n",
             f"- remedies at N = {results['remedies']['particles']:,} (steps without rebuilds, against the plain step "
             f"of {1e3 * results['remedies']['plain_step_s']:.2f} ms): " + "; ".join(
                 f"{name} {100 * r['overhead']:+.0f} %" for name, r in results["remedies"].items()
                 if isinstance(r, dict)) + "\n",
             "| N | ns per particle-step | without rebuilds | pair interactions/s | peak memory [MB] | bytes/particle |",
             "|---|---|---|---|---|---|"]
    for r in results["fast"]:
        lines.append(f"| {r['particles']:,} | {r['ns_per_particle_step']:.0f} | "
                     f"{r['ns_per_particle_step_no_rebuild']:.0f} | {r['pairs_per_second']:.3g} | "
                     f"{r['peak_rss_bytes'] / 2**20:.0f} | {r['peak_rss_bytes'] / r['particles']:.0f} |")
    if results.get("speedup"):
        lines += ["\n| N | reference ns/particle-step | fast ns/particle-step | fast / reference |", "|---|---|---|---|"]
        for ref, fast in zip(results["reference"], results["fast_small"]):
            lines.append(f"| {ref['particles']:,} | {ref['ns_per_particle_step']:.0f} | "
                         f"{fast['ns_per_particle_step']:.0f} | {results['speedup'][ref['particles']]:.0f} x |")
    lines += ["\n![scaling](figures/scaling.png)\n"]
    write_text(folder / "report.md", "\n".join(lines) + "\n")
    write_json(folder / "metrics.json", dict(results, environment=environment()))
    return folder


if __name__ == "__main__":
    if sys.argv[1:2] == ["--worker"]:
        engine, dim, n, steps = sys.argv[2], int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
        print(json.dumps(worker(engine, dim, n, steps, sys.argv[6])))
