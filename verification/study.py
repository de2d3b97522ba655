"""What ``sph converge`` and ``sph cost`` share: the study cases, sweep points and their evaluation,
the executors that run them, and the files that make a sweep resumable.

A *point* is a plain dict naming one run (``{"case": "hydrostatic", "engine": "fast", "dx": 0.025,
"kernel": "wendland_c2", ...}``). ``evaluate(point)`` is a top-level function of plain data in,
plain data out, so the same call runs in this process, in a ``ProcessPoolExecutor`` or on a Dask
cluster, and both the point list (``points.json``) and the results (``results.jsonl``, one line a
point) are JSON in the run folder: a sweep that stops can be resumed without recomputing what
finished. Each point runs on one Numba thread; sweeps get their parallelism from running points
side by side.

Every error measure is the verification case's own (hydrostatic.analyse, poiseuille.errors,
taylor_green.rates, energy._run/_mean_error, kernel_convergence.operator_errors), so a study and
its case can never disagree on what "error" means.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import multiprocessing
import os
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np

FINISHED = ("ok", "diverged")  # statuses a resumed sweep does not run again


# ---- observed orders ---------------------------------------------------------------------------

def order_fit(x: Iterable[float], error: Iterable[float]) -> float:
    """Observed order: the least-squares slope of log(error) against log(x) (x = dx or dt)."""
    return float(np.polyfit(np.log(np.asarray(list(x), float)), np.log(np.asarray(list(error), float)), 1)[0])


def pairwise_orders(x: Iterable[float], error: Iterable[float]) -> list[float]:
    """Observed order between consecutive resolutions (Richardson-style): log(e_k/e_k+1) / log(x_k/x_k+1)."""
    x, e = np.asarray(list(x), float), np.asarray(list(error), float)
    return [float(v) for v in np.log(e[:-1] / e[1:]) / np.log(x[:-1] / x[1:])]


# ---- the study cases ---------------------------------------------------------------------------

@dataclass(frozen=True)
class StudyCase:
    """One case as the studies see it: what its error is and the sweeps it runs by default."""
    name: str
    title: str
    kind: str                          # "kernel", "integrator" or "simulation"
    variable: str                      # what the convergence sweep refines: "dx" or "dt"
    resolutions: tuple[float, ...]     # its default values, coarsest first (halving)
    h_sweep: tuple[float, ...]         # h/dx values of the fixed-dx sweep (empty: none)
    errors: dict[str, str]             # error name -> what it is; the first is the cost study's
    defaults: dict = field(default_factory=dict)        # the knobs every point starts from
    variants: tuple[dict, ...] = ({},)                  # run side by side in ``converge``
    cost_resolutions: tuple[float, ...] = ()
    cost_h: tuple[float, ...] = ()

    @property
    def primary(self) -> str:
        return next(iter(self.errors))


_SIM = {"q_max": 3.0, "cfl": 1.0, "engine": "fast"}
CASES: dict[str, StudyCase] = {c.name: c for c in (
    StudyCase("kernel_interpolation", "kernel approximation of a smooth periodic field (value, gradient, Laplacian)",
              "kernel", "dx", (1 / 16, 1 / 32, 1 / 64, 1 / 128), (1.0, 1.2, 1.4, 1.6, 1.8, 2.0),
              {"value": "Shepard-normalised interpolation", "gradient": "difference-form gradient",
               "gradient_corrected": "first-moment corrected gradient (Bonet & Lok 1999)",
               "laplacian": "Brookshaw / Morris Laplacian",
               "laplacian_corrected": "Brookshaw Laplacian renormalised on |x - x_i|^2"},
              {"h_over_dx": 1.3, "q_max": 3.0}),
    StudyCase("integrators", "time integrators alone: energy error of a standing sound wave at fixed particles",
              "integrator", "dt", tuple(0.001625 / 2**k for k in range(4)), (),  # integrator_order.DT0
              {"energy": "mean |E(t) - E(0)| / E_kin(0) over 0.65 s"}, {"engine": "fast"},
              ({"integrator": "symplectic_euler"}, {"integrator": "leapfrog"})),
    StudyCase("hydrostatic", "hydrostatic column, 2-D, Adami walls, t_end = 1 s (verification/cases/hydrostatic.py)",
              "simulation", "dx", (0.05, 0.025, 0.0125, 0.00625), (1.0, 1.2, 1.4, 1.6, 1.8, 2.0),
              {"p_l2": "||p - p_exact||_2 / ||p_exact||_2, second-half mean profile",
               "p_max": "max |p - p_exact| / p_exact(floor)"},
              {**_SIM, "kernel": "wendland_c2", "h_over_dx": 1.3, "integrator": "symplectic_euler"},
              cost_resolutions=(0.05, 0.025, 0.0125), cost_h=(1.3, 1.6, 2.0)),
    StudyCase("poiseuille", "Poiseuille start-up, Adami walls, t_end = 0.5 s (verification/cases/poiseuille.py)",
              "simulation", "dx", (1e-4, 5e-5, 2.5e-5, 1.25e-5), (1.0, 1.2, 1.4, 1.6, 1.8, 2.0),
              {"l2_end": "L2 / u_max against the series at t = 0.5 s (near steady)",
               "l2_t1": "L2 / u_max at t = 0.0225 s", "l2_t2": "L2 / u_max at t = 0.045 s",
               "l2_t3": "L2 / u_max at t = 0.1125 s"},
              {**_SIM, "kernel": "wendland_c2", "h_over_dx": 1.5, "integrator": "leapfrog"},
              ({"viscosity": "morris"}, {"viscosity": "laplacian"}),
              cost_resolutions=(1e-4, 5e-5, 2.5e-5), cost_h=(1.3, 1.5, 2.0)),
    StudyCase("taylor_green", "Taylor-Green vortex, Re = 100, t_end = 0.2 s (verification/cases/taylor_green.py)",
              "simulation", "dx", (1 / 16, 1 / 32, 1 / 64, 1 / 128), (1.5, 2.0, 2.5, 3.0),
              {"ke_rate": "|fitted KE decay rate / exact - 1|", "vmax_rate": "|fitted max|v| decay rate / exact - 1|"},
              {**_SIM, "kernel": "wendland_c2", "h_over_dx": 2.5, "integrator": "leapfrog"},
              ({"viscosity": "morris"}, {"viscosity": "laplacian"}),
              cost_resolutions=(1 / 16, 1 / 32, 1 / 64), cost_h=(2.0, 2.5, 3.0)),
)}

# Expected orders of the simulated cases against dx at fixed h/dx, with their reasons. None: no
# order to expect (a floor). Reported beside the observed order; the studies do not fail on them.
SIMULATION_EXPECTED: dict[tuple[str, str | None], tuple[float | None, str]] = {
    # The settled column balances gravity with the discrete pressure gradient, which keeps the
    # lattice first moment of a fixed h/dx (S1/S0 = 0.964 for Wendland C2 at 1.3, kernel_interpolation's
    # "gradient"): an error floor, order 0 once reached (Quinlan et al. 2006). Before that, the wall and
    # free-surface layers (one support, 2h, thick, a share ~h/H of the column) add a first-order part.
    ("hydrostatic", None): (0.0, "asymptotically a floor: the discrete pressure gradient keeps the lattice first "
                                 "moment S1/S0 of a fixed h/dx (Quinlan et al. 2006); ~1 while the wall and "
                                 "surface layers (2h thick) dominate"),
    # The laplacian viscosity is exact for the steady parabola in the interior but for its lattice
    # second moment (1.004 at h/dx = 1.5), and second order for the decaying modes; the Adami wall
    # velocity (a kernel-weighted mean of the fluid, not the exact mirror) leaves an O(dx) slip at the
    # wall (poiseuille.py): at least first order, between 1 and 2 while both matter.
    ("poiseuille", "laplacian"): (1.0, "at least 1: the Adami wall velocity leaves an O(dx) slip (poiseuille.py); "
                                       "the interior operator is 2nd order, so 1 to 2 is expected"),
    # Morris's eta^2 = 0.01 h^2 regularisation and the lattice leave a second moment of 0.980 at h/dx =
    # 1.5: the flow runs ~2 % fast at any dx, a floor (poiseuille.py).
    ("poiseuille", "morris"): (0.0, "floor: Morris's eta^2 = 0.01 h^2 and the lattice moment 0.980 at h/dx 1.5"),
    # The decay rates are limited by the kernel's smoothing of the sin(2 pi x) modes, O(h^2) at fixed
    # h/dx; morris adds its eta^2 floor (lattice moment 0.985 at h/dx = 2.5; taylor_green.py).
    ("taylor_green", "laplacian"): (2.0, "smoothing of the sin(2 pi x) modes by the kernel, O(h^2)"),
    ("taylor_green", "morris"): (0.0, "floor ~1.5 %: Morris's eta^2 regularisation (taylor_green.py)"),
}


def study_case(name: str) -> StudyCase:
    """The named study case, or a ValueError with a did-you-mean."""
    if name not in CASES:
        from sph.core.schema import did_you_mean
        raise ValueError(f"unknown case {name!r}{did_you_mean(name, CASES)}; cases: {', '.join(CASES)}")
    return CASES[name]


def expected_order(point: dict, error: str) -> tuple[float | None, str]:
    """The order the theory expects for a series of points like ``point``, and its source."""
    case = point["case"]
    if case == "kernel_interpolation":
        from sph.verification.cases.kernel_convergence import EXPECTED
        return EXPECTED[(point["lattice"], error)]
    if case == "integrators":
        from sph.verification.cases.integrator_order import EXPECTED
        return EXPECTED.get(point["integrator"], (None, ""))
    return SIMULATION_EXPECTED.get((case, point.get("viscosity")), (None, ""))


# ---- points ------------------------------------------------------------------------------------

def point_id(point: dict) -> str:
    """A stable, readable name of a point: its items in a fixed order (the resume key)."""
    def text(v):
        if isinstance(v, dict):
            return "{" + ",".join(f"{k}={v[k]}" for k in sorted(v)) + "}"
        return repr(v) if isinstance(v, float) else str(v)
    return ",".join(f"{k}={text(point[k])}" for k in sorted(point))


def knob_overrides(point: dict) -> dict[str, str]:
    """The point's knobs as ``--set`` style scene overrides (values are TOML)."""
    keys = {"dx": "discretisation.dx", "h_over_dx": "discretisation.h_over_dx", "kernel": "discretisation.kernel",
            "q_max": "discretisation.q_max", "integrator": "time.integrator", "cfl": "time.cfl",
            "viscosity": "effects.viscosity.model"}
    return {keys[k]: json.dumps(v) if isinstance(v, str) else repr(float(v))
            for k, v in point.items() if k in keys}


def support(point: dict) -> float:
    """Kernel support of the point: q_max h for the Gaussian, 2 h for the compact kernels."""
    q = point.get("q_max", 3.0) if point.get("kernel") == "gaussian" else 2.0
    return q * point["h_over_dx"] * point["dx"]


def scene_for(point: dict):
    """The scene a simulation point runs: the case's own scene and overrides, then the point's knobs
    and its ``set`` (user overrides). Raises SceneError for an impossible combination."""
    import sph
    from sph.verification.case import SCENES
    from sph.verification.cases import hydrostatic, poiseuille, taylor_green
    case, dx = point["case"], point["dx"]
    if case == "hydrostatic":
        path, base = SCENES / "hydrostatic_2d.toml", hydrostatic.case_overrides("adami", 1.0, dx)
    elif case == "poiseuille":
        path = poiseuille.SCENE
        base = {**poiseuille.CASE, "scene.t_end": "0.5", "output.every": repr(poiseuille.OUTPUT_EVERY),
                **poiseuille_width(dx, support(point))}
    elif case == "taylor_green":
        path, base = taylor_green.SCENE, dict(taylor_green.CASE)
    else:
        raise ValueError(f"{case!r} is not a simulation case")
    return sph.load_scene(path, {**base, **knob_overrides(point), **point.get("set", {})})


def poiseuille_width(dx: float, reach: float) -> dict[str, str]:
    """The shipped channel is 0.5 mm long (periodic in x); a coarse dx or a wide kernel needs two
    supports along the period, so the channel is made longer there (a whole number of dx). The flow
    does not depend on x, so the length changes the particle count, not the answer."""
    length = 0.5e-3
    if length < 2 * reach * (1 + 1e-9):
        length = dx * math.ceil(2 * reach * (1 + 1e-9) / dx)
    if length == 0.5e-3:
        return {}
    return {"domain.upper": f"[{length!r}, 1.5e-3]", "fluid.block[0].upper": f"[{length!r}, 1e-3]",
            "walls.container.upper": f"[{length!r}, 1e-3]"}


# ---- evaluating one point ------------------------------------------------------------------------

def evaluate(point: dict) -> dict:
    """Run one point on one Numba thread; plain dict in, plain dict out (picklable, JSON-able).

    status "ok" with ``errors`` (name -> value), ``wall_s`` (the run's own time: the time loop of a
    simulation, after a warm-up that loads the compiled kernels), ``steps``, ``particles``, ``pairs``
    (interacting ordered pairs at the end) and ``pair_steps``; "diverged" when the run blew up
    (an answer: that configuration does not work); "error" with the message otherwise.
    """
    from sph.core.protocol import RunDiverged
    from sph.verification.case import single_thread

    start = time.perf_counter()
    result = {"id": point_id(point), "point": point}
    try:
        with single_thread():
            measure = {"kernel": _measure_kernel, "integrator": _measure_integrator,
                       "simulation": _measure_simulation}[study_case(point["case"]).kind]
            result.update(measure(point), status="ok")
    except RunDiverged as e:
        result.update(status="diverged", message=" ".join(str(e).split())[:500])
    except Exception as e:  # a failed point is reported, not a crashed sweep
        result.update(status="error", message=f"{type(e).__name__}: {' '.join(str(e).split())[:500]}")
    result["seconds"] = time.perf_counter() - start
    return result


def _measure_kernel(point: dict) -> dict:
    from sph.verification.cases.kernel_convergence import LATTICES, operator_errors
    n = round(1.0 / point["dx"])
    start = time.perf_counter()
    errors = operator_errors(point["kernel"], point["dim"], n, point["h_over_dx"], LATTICES[point["lattice"]],
                             point.get("q_max", 3.0))
    return {"errors": errors, "wall_s": time.perf_counter() - start, "steps": 0, "particles": n ** point["dim"]}


def _measure_integrator(point: dict) -> dict:
    from sph.verification.cases.integrator_order import energy_error
    start = time.perf_counter()
    out = energy_error(point["engine"], point["integrator"], point["dt"])
    return {"errors": {"energy": out["energy"]}, "wall_s": time.perf_counter() - start, "steps": out["steps"],
            "particles": out["particles"]}


def _measure_simulation(point: dict) -> dict:
    import sph
    from sph.core.protocol import RunDiverged
    from sph.driver.engines import make_engine
    scene = scene_for(point)
    engine = point["engine"]
    warm_up(scene, engine)
    result = sph.simulate(scene, engine=engine)
    if getattr(result, "status", "complete") != "complete":
        raise RunDiverged(f"the run stopped early ({result.status}) at step {result.steps}")
    errors = ANALYSES[point["case"]](scene, result)
    pairs = int(make_engine(engine, scene).evaluate(result.state).pairs)
    return {"errors": errors, "wall_s": result.wall_time, "steps": result.steps,
            "particles": int(result.summary["particles"]), "pairs": pairs, "pair_steps": pairs * result.steps}


def warm_up(scene, engine: str) -> None:
    """Two steps of the same configuration first, so that compiling (or loading the compiled
    kernels from the cache) is not charged to the timed run."""
    from sph.core.state import make_state
    from sph.core.timestep import initial_bound
    from sph.driver.engines import make_engine
    state = make_state(scene)
    eng = make_engine(engine, scene)
    eng.check_size(state.n)
    dt = scene.time.dt if not isinstance(scene.time.dt, str) else scene.time.cfl * initial_bound(scene, state.v)
    for _ in range(2):
        eng.step(state, dt)


def _hydrostatic_errors(scene, result) -> dict:
    from sph.verification.cases.hydrostatic import analyse
    p = analyse("study", scene, result)
    return {"p_l2": p.l2, "p_max": p.max_err}


def _poiseuille_errors(scene, result) -> dict:
    from sph.verification.cases.poiseuille import TIMES, errors
    err = errors(scene, result, TIMES + (scene.scene.t_end,))
    return {"l2_end": err["l2"][-1], **{f"l2_t{k + 1}": v for k, v in enumerate(err["l2"][:-1])}}


def _taylor_green_errors(scene, result) -> dict:
    from sph.verification.cases.taylor_green import rates
    r = rates(result)
    return {"ke_rate": abs(r["ke_error"]), "vmax_rate": abs(r["vmax_error"])}


ANALYSES: dict[str, Callable] = {"hydrostatic": _hydrostatic_errors, "poiseuille": _poiseuille_errors,
                                 "taylor_green": _taylor_green_errors}


# ---- executors -------------------------------------------------------------------------------------

class SerialExecutor(cf.Executor):
    """Runs each call at once in this process (one worker: no pool, no pickling)."""

    def submit(self, fn, /, *args, **kwargs):
        future: cf.Future = cf.Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as e:
            future.set_exception(e)
        return future


def connect(address: str):
    """A Dask client on the scheduler at ``address`` (Dask is imported only here)."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise ValueError('--scheduler needs Dask (dask.distributed), an optional extra: '
                         'pip install -e ".[cluster]"') from None
    try:
        return Client(address, timeout="20s")
    except (OSError, TimeoutError) as e:
        raise ValueError(f"--scheduler: cannot reach a Dask scheduler at {address!r}: {e}") from None


@contextmanager
def open_study(command: str, the_plan: dict, folder: Path | None, out: str | Path, workers: int | None,
               scheduler: str | None) -> Iterator[tuple[tuple[cf.Executor, int], Path]]:
    """((executor, slots), run folder) for a new study (a new folder with points.json) or a resumed one
    (``folder``); a resumed study with nothing left to run gets no pool, only its report is rewritten."""
    if folder is not None and not unfinished(the_plan["points"], read_results(folder)):
        workers, scheduler = 1, None
    with open_executor(workers, scheduler) as executor:
        if folder is None:
            from sph.driver.output import new_run_folder
            folder = new_run_folder(out, f"{command}_{the_plan['case']}")
            write_plan(folder, the_plan)
        yield executor, folder


@contextmanager
def open_executor(workers: int | None = None, scheduler: str | None = None) -> Iterator[tuple[cf.Executor, int]]:
    """(executor, points in flight): a Dask cluster with ``scheduler``, else a process pool over the
    local cores (``workers``, default all), or this process alone for one worker."""
    if scheduler:
        client = connect(scheduler)
        try:
            slots = workers or max(1, sum(client.nthreads().values()))
            yield client.get_executor(pure=False), slots
        finally:
            client.close()
        return
    workers = workers or os.cpu_count() or 1
    if workers <= 1:
        yield SerialExecutor(), 1
        return
    # spawn, not fork: the parent may already run Numba's thread pool
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        yield pool, workers


def run_points(points: list[dict], executor: cf.Executor, slots: int, on_result: Callable[[dict], None],
               admit: Callable[[dict], str | None] | None = None) -> None:
    """Evaluate points in the given order, at most ``slots`` at a time. ``admit(point)`` is asked just
    before a point is submitted (so it can use what the finished points taught it) and returns a
    reason to skip it, or None; a skipped point is reported with status "skipped"."""
    queue = list(points)
    running: dict[cf.Future, dict] = {}
    while queue or running:
        while queue and len(running) < slots:
            point = queue.pop(0)
            reason = admit(point) if admit else None
            if reason:
                on_result({"id": point_id(point), "point": point, "status": "skipped", "message": reason})
                continue
            try:
                running[executor.submit(evaluate, point)] = point
            except cf.BrokenExecutor as e:  # a worker process died (killed, out of memory)
                raise RuntimeError(f"the worker pool broke ({e}); the finished points are saved: resume the "
                                   "study with --resume RUN_DIR") from None
        if not running:
            continue
        done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
        for future in done:
            point = running.pop(future)
            try:
                result = future.result()
            except Exception as e:  # the worker itself died (e.g. out of memory)
                result = {"id": point_id(point), "point": point, "status": "error",
                          "message": f"worker failed: {type(e).__name__}: {e}"}
            on_result(result)


# ---- the sweep's files -------------------------------------------------------------------------------

def write_plan(folder: Path, plan: dict) -> None:
    """points.json: the command, case, options and the full point list of a sweep."""
    from sph.driver.output import write_json
    write_json(folder / "points.json", plan)


def read_plan(folder: str | Path) -> dict:
    path = Path(folder) / "points.json"
    if not path.is_file():
        raise ValueError(f"--resume: {folder} holds no points.json (not a converge or cost run folder)")
    return json.loads(path.read_text())


def read_results(folder: Path) -> dict[str, dict]:
    """results.jsonl by point id; a torn last line (an interrupted write elsewhere) is ignored."""
    path = Path(folder) / "results.jsonl"
    out: dict[str, dict] = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue
            out[r["id"]] = r
    return out


def resumed_plan(folder: str | Path, command: str, case_name: str | None) -> dict:
    """The plan of the study in ``folder`` (for --resume), checked to be a ``command`` study of the case."""
    the_plan = read_plan(Path(folder))
    if the_plan.get("command") != command:
        raise ValueError(f"--resume: {folder} is a {the_plan.get('command')} study, not a {command} one")
    if case_name and case_name != the_plan["case"]:
        raise ValueError(f"--resume: {folder} holds a study of {the_plan['case']!r}, not {case_name!r}")
    return the_plan


def write_results(folder: Path, results: Iterable[dict]) -> None:
    """Rewrite results.jsonl (atomically: a temporary file renamed into place)."""
    from sph.driver.output import json_default, write_text
    write_text(Path(folder) / "results.jsonl", "".join(json.dumps(r, default=json_default) + "\n" for r in results))


class Progress:
    """A tqdm bar on a terminal, else one line per finished point."""

    def __init__(self, total: int, log: Callable[[str], None] = print):
        self.total, self.count, self.log = total, 0, log
        self.bar = None
        if sys.stderr.isatty() and total:
            from tqdm import tqdm
            self.bar = tqdm(total=total, unit="point", dynamic_ncols=True)

    def update(self, result: dict, primary: str | None = None) -> None:
        self.count += 1
        line = describe(result, primary)
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(line[-60:])
        else:
            self.log(f"[{self.count}/{self.total}] {line}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def describe(result: dict, primary: str | None = None) -> str:
    """One line about a finished point."""
    p = {k: v for k, v in result["point"].items() if k != "case"}
    name = " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in p.items())
    if result["status"] != "ok":
        return f"{name}: {result['status']}: {result.get('message', '')}"
    errors = result["errors"]
    shown = {primary: errors[primary]} if primary in errors else errors
    return f"{name}: " + ", ".join(f"{k} {v:.3g}" for k, v in shown.items()) + f" in {result['wall_s']:.2f} s"


def run_sweep(folder: Path, points: list[dict], executor: tuple[cf.Executor, int],
              admit: Callable[[dict], str | None] | None = None, primary: str | None = None,
              log: Callable[[str], None] = print,
              on_result: Callable[[dict], None] | None = None) -> dict[str, dict]:
    """Evaluate every point of ``points`` that has no finished result in folder/results.jsonl yet,
    on ``executor`` (from ``open_executor``), writing each result as it arrives; returns all results
    by point id. ``on_result`` sees every result (the cost study's budget learns from it)."""
    results = read_results(folder)
    pending = unfinished(points, results)
    if len(pending) < len(points):
        log(f"{len(points) - len(pending)} of {len(points)} points already finished in {folder}; running the rest")
    progress = Progress(len(pending), log)

    def record(result: dict) -> None:
        results[result["id"]] = result
        write_results(folder, results.values())
        progress.update(result, primary)
        if on_result is not None:
            on_result(result)

    try:
        run_points(pending, *executor, record, admit)
    finally:
        progress.close()
    return results


def unfinished(points: list[dict], results: dict[str, dict]) -> list[dict]:
    """The points without a finished result (skipped and failed points run again)."""
    return [p for p in points if results.get(point_id(p), {}).get("status") not in FINISHED]


def unique(points: Iterable[dict]) -> list[dict]:
    """The points without repeats (by id), in their first order."""
    seen: dict[str, dict] = {}
    for p in points:
        seen.setdefault(point_id(p), p)
    return list(seen.values())


def check_resolutions(values: Iterable[float], what: str = "--resolutions", minimum: int = 2) -> tuple[float, ...]:
    """Positive, finite, distinct values, coarsest first; a ValueError naming the bad one otherwise."""
    values = [float(v) for v in values]
    for v in values:
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{what}: every value must be a finite number > 0, got {v!r}")
    if len(set(values)) != len(values):
        raise ValueError(f"{what}: values repeat ({', '.join(f'{v:g}' for v in values)})")
    if len(values) < minimum:
        raise ValueError(f"{what}: give at least {minimum} values (an order needs two resolutions)")
    return tuple(sorted(values, reverse=True))
