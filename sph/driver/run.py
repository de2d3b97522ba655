"""The run driver: scene -> State -> engine time loop -> diagnostics -> run folder.

``simulate`` is the scripting API behind ``sph run``; it returns the snapshots and the
diagnostics as arrays, and writes a run folder only when ``out`` is given.
"""

from __future__ import annotations

import math
import shutil
import signal
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from tqdm import tqdm

from sph.core.files import InputError
from sph.core.protocol import RunDiverged, RunInterrupted
from sph.core.scene import Scene, SceneError, with_changes
from sph.core.state import State, make_state
from sph.core.timestep import StepBound, check_fixed_dt
from sph.driver.checkpoint import CHECKPOINT, load_checkpoint, save_checkpoint, start_run, write_scene
from sph.driver.diagnostics import budget_summary, diagnostics, energy_budget, hydrostatic_check
from sph.driver.engines import make_engine
from sph.driver.output import Writer, check_free_space, new_run_folder, write_npz, write_pvd, write_vti, write_vtu
from sph.driver.preflight import grid_count, grid_geometry, preflight
from sph.driver.probes import Probes
from sph.driver.report import write_run_report
from sph.driver.result import RunResult, Snapshot
from sph.driver.watchdog import Failure, Watchdog, check_time_step, extremes, likely_cause


def step_maxima(scene: Scene, state: State, maxima: tuple[float, float] | None = None) -> tuple[float, float]:
    """(|v|max, |a|max) over the fluid, as the time step sees them: gravity before any acceleration.
    ``maxima`` are the state's as the watchdog found them (the same pass, so the same figures)."""
    if state.a is None:
        g = scene.effects.gravity
        return state.max_fluid_speed, (float(np.linalg.norm(g.g)) if g is not None else 0.0)
    if maxima is None:
        _, ext = extremes(state)
        maxima = ext.v_max, ext.a_max
    return maxima


def time_step(scene: Scene, state: State, maxima: tuple[float, float] | None = None,
              bound: StepBound | None = None) -> float:
    """The fixed dt, or cfl times the stability bound at the current |v|max and |a|max (``maxima``:
    the watchdog's, when it has just checked this state; ``bound``: the scene's, worked out once)."""
    if not isinstance(scene.time.dt, str):
        return scene.time.dt
    dt = scene.time.cfl * (bound or StepBound(scene))(*step_maxima(scene, state, maxima))
    if not math.isfinite(dt):
        raise ValueError("no time-step bound applies (no pressure, viscosity, velocity or force): "
                         "give time.dt explicitly")
    return dt


def grid_points(scene: Scene) -> tuple[np.ndarray, np.ndarray, float, tuple[int, ...]]:
    """The regular grid of lecture step 6: (points in C order, lower corner, spacing, shape)."""
    lower, spacing, shape = grid_geometry(scene)
    axes = [lower[a] + spacing * np.arange(shape[a]) for a in range(scene.dim)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([c.ravel() for c in mesh], axis=1), lower, spacing, shape


def simulate(scene: Scene, engine: str = "reference", out: str | Path | None = None,
             t_end: float | None = None, progress: bool = False, keep_snapshots: bool = True,
             allow_large: bool = False) -> RunResult:
    """Run a scene to t_end; record diagnostics (and snapshots) at every output time.

    Outputs are taken at the first step that reaches each output time (steps are not shortened
    to land on it, so the trajectory does not depend on the output cadence); each records its t.

    With ``out`` a new run folder is made under it with snapshots, report.md, metrics.json,
    figures, scene.json and a checkpoint every ``output.checkpoint_every`` steps (and on Ctrl-C or
    SIGTERM). All checks (the preflight's particle count, memory and steps, the time step, free
    disk space) happen before anything is allocated or written; ``allow_large`` lets a run past the
    memory and step limits. Raises RunDiverged when the watchdog stops the run, RunInterrupted on a
    signal (a folder interrupted before its first checkpoint is removed).
    """
    if t_end is not None:  # the scene as used carries the end time (reports, output cadence)
        scene = with_changes(scene, scene=replace(scene.scene, t_end=t_end))
    if scene.output.every is None:  # the default t_end/20, fixed, so that --resume --t-end keeps it
        scene = with_changes(scene, output=replace(scene.output, every=scene.output_every))
    with stop_on_signals() as stop:
        eng = make_engine(engine, scene)
        plan = preflight(scene, eng, allow_large, advice="use --engine fast" if engine == "reference" else "")
        if out is not None:
            check_free_space(out, output_bytes(scene, plan.n))
        state = make_state(scene)
        check_fixed_dt(scene, state.v)
        if stop:
            raise RunInterrupted(f"{scene.scene.name}: interrupted by {stop[0]} before the run started; "
                                 f"nothing was written")
        folder = None
        if out is not None:
            folder = new_run_folder(out, scene.scene.name)
            try:
                start_run(folder, scene)
            except BaseException:  # a second Ctrl-C, a full disk: no folder without its scene and id
                shutil.rmtree(folder, ignore_errors=True)
                raise
        run = Run(scene, engine, eng, state, folder, keep_snapshots, stop)
        try:
            try:
                run.probes.sample(eng, state)
                run.record()
            except KeyboardInterrupt:  # a second Ctrl-C before the first step
                raise RunInterrupted(f"{scene.scene.name}: stopped by a second Ctrl-C before the first step; "
                                     f"{run.discard_if_empty()}") from None
            return run.advance(progress)
        finally:
            run.writer.join_quietly()  # on every way out the writer's thread ends with the run


def resume(folder: str | Path, t_end: float | None = None, progress: bool = False,
           keep_snapshots: bool = True) -> RunResult:
    """Continue a run from its folder's checkpoint, bit for bit as if it had never stopped.

    ``t_end`` may extend a run beyond the end time it was started with (then equal to a longer run
    to round-off, not bit for bit: the first run's last step was cut to land on its t_end). The
    result's records cover the whole run; its snapshots only those taken after the resume (all are
    in the folder). The checkpoint must belong to the folder's run and be whole (checked)."""
    folder = Path(folder)
    with stop_on_signals() as stop:
        cp = load_checkpoint(folder)
        scene = cp.scene
        if t_end is not None:
            if t_end < cp.state.t:
                raise SceneError("--t-end", f"{t_end:g} s is before the checkpoint's time {cp.state.t:.6g} s")
            scene = with_changes(scene, scene=replace(scene.scene, t_end=t_end))
        eng = make_engine(cp.driver["engine"], scene)  # no preflight: the run was admitted when it started
        check_free_space(folder, output_bytes(scene, cp.state.n))
        try:
            eng.restore(cp.state, cp.engine_data)
        except ValueError as e:
            raise InputError(folder / CHECKPOINT, str(e), "engine data") from None
        if t_end is not None:
            write_scene(folder, scene)
        run = Run(scene, cp.driver["engine"], eng, cp.state, folder, keep_snapshots, stop)
        run.records = cp.driver["records"]
        run.next_output = cp.driver["next_output"]
        run.dt_first = cp.driver["dt_first"]
        run.wall_before = cp.driver["wall_time"]
        run.timed = "engine_time" in cp.driver
        run.engine_time = float(cp.driver.get("engine_time", 0.0))
        run.first_before = float(cp.driver.get("first_steps", 0.0))
        run.checkpointed = cp.state.step
        try:
            if run.probes:
                run.probes.restore(cp.driver.get("probes", {}))
            eng.book.restore(np.asarray(cp.driver.get("work", ()), dtype=float))
        except (ValueError, TypeError) as e:
            raise InputError(folder / CHECKPOINT, str(e), "driver") from None
        try:
            return run.advance(progress)
        finally:
            run.writer.join_quietly()  # on every way out the writer's thread ends with the run


def output_bytes(scene: Scene, n: int) -> int:
    """A generous estimate of the run folder's size: every snapshot, two checkpoints, the figures."""
    d = scene.dim
    outputs = math.ceil(scene.scene.t_end / scene.output_every) + 2
    per_snapshot = n * (8 * (2 * d + 4) + 1)
    if "vtu" in scene.output.formats:
        per_snapshot += n * 8 * (2 * d + 8)
    per_snapshot += grid_count(scene) * 8 * (d + 4)
    return outputs * per_snapshot + 2 * n * 8 * (3 * d + 3) + 2_000_000


@contextmanager
def stop_on_signals() -> Iterator[list[str]]:
    """While the block runs, SIGINT (Ctrl-C) and SIGTERM only ask the loop to stop after the current
    step (the list gets the signal's name); a second Ctrl-C stops at once."""
    requested: list[str] = []
    if threading.current_thread() is not threading.main_thread():
        yield requested  # signal handlers can only be set from the main thread
        return

    def handler(signum, frame):
        if requested and signum == signal.SIGINT:
            raise KeyboardInterrupt
        requested.append(signal.Signals(signum).name)

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield requested
    finally:
        for sig, old in previous.items():
            if old is not None:  # None: a handler not set from Python, which cannot be put back
                signal.signal(sig, old)


class Run:
    """The time loop and everything it carries between steps (what a checkpoint saves)."""

    def __init__(self, scene: Scene, engine: str, eng, state: State, folder: Path | None,
                 keep_snapshots: bool, stop: list[str]):
        self.scene, self.engine, self.eng, self.state = scene, engine, eng, state
        self.stop = stop                      # the signals received (stop_on_signals)
        self.folder, self.keep_snapshots = folder, keep_snapshots
        self.snapshots: list[Snapshot] = []
        self.records: list[dict] = []
        self.next_output = scene.output_every
        self.dt_first: float | None = None
        self.wall_before = 0.0      # wall time spent before a resume
        self.engine_time = 0.0      # wall time inside the engine's steps (the rest is the driver's)
        self.first_step = 0.0       # this process's first engine step (compilation or the cache load)
        self.first_before = 0.0     # the first steps of the processes before a resume
        self.timed = True           # engine_time covers the whole run (not so for an older checkpoint)
        self.checkpointed: int | None = None  # step of the last checkpoint written
        self.watchdog = Watchdog(scene)
        self.bound = StepBound(scene)         # the stable time step's bound
        self.probes = Probes(scene)           # [[output.probe]]: sample times and series
        self.writer = Writer()                # the run folder's outputs, written beside the steps

    def record(self) -> None:
        """An output at the current state: its densities and snapshot are taken now (the state moves on);
        its diagnostics, and its files when the run has a folder, are worked out from the snapshot on the
        writer's thread while the next steps run (below the engine's parallel size its loops leave that
        core idle: 1.3-2.3 points of the hydrostatic column's driver share). The record is in ``records``
        at once with its t and step and is filled in by that job; whatever reads the records (a
        checkpoint's job, the report, the result) comes after it."""
        scene, state = self.scene, self.state
        rho, p, fill = self.eng.densities(state)  # not the forces: no diagnostic reads them
        order = np.argsort(state.id, kind="stable")
        snap, fill = snapshot(state, rho, p, order), fill.take(order)
        if self.keep_snapshots:
            self.snapshots.append(snap)
        else:  # only the latest (for the report's pictures)
            self.snapshots = [snap]
        rec = {"t": float(state.t), "step": int(state.step)}
        first = self.records[0] if self.records else None  # None: this is the run's first record
        self.records.append(rec)
        work = dict(self.eng.book.work)
        files = None
        if self.folder is not None:  # what the files hold is taken now
            folder, formats, times = self.folder, scene.output.formats, [r["t"] for r in self.records]
            files = snapshot_files(folder, scene, self.eng, state, snap, len(self.records) - 1)
            samples = self.probes.copy_samples()

        def job() -> None:
            rec.update(output_figures(scene, snap, fill, first, work))
            if files is not None:
                files()
                write_collections(folder, formats, times)
                self.probes.write(folder, samples)
        self.writer.submit(job, state.step)

    def checkpoint(self) -> None:
        """A checkpoint of the run as it is now. What it holds is copied now; it is written on the writer's
        thread after every output before it (so it never names an output, or a record, not yet worked
        out), and ``checkpointed`` names it once it is on the disk."""
        folder, state, step = self.folder, self.state.copy(), self.state.step
        engine_data = {k: v.copy() for k, v in self.eng.checkpoint_data().items()}
        driver = {"engine": self.engine, "next_output": self.next_output, "dt_first": self.dt_first,
                  "wall_time": self.wall_before + time.perf_counter() - self.start, "records": list(self.records),
                  "engine_time": self.engine_time, "first_steps": self.first_before + self.first_step}
        if self.probes:
            driver["probes"] = self.probes.state()
        driver["work"] = self.eng.book.state().tolist()  # the energy budget (JSON floats round-trip exactly)

        def job() -> None:
            save_checkpoint(folder, state, engine_data, driver)
            self.checkpointed = step
        self.writer.submit(job, step)

    def advance(self, progress: bool) -> RunResult:
        """Step to t_end under the watchdog; checkpoint; stop cleanly on a signal or a write error."""
        scene, state = self.scene, self.state
        t_end, every = scene.scene.t_end, scene.output_every
        eps = 1e-9 * t_end
        k = scene.output.checkpoint_every if self.folder is not None else 0
        self.watchdog.keep(state)  # the last good state before the first step: the start (and the pass loaded)
        self.start = time.perf_counter()
        steps_before = state.step
        bar = tqdm(total=t_end, initial=state.t, unit="s", disable=not progress or not sys.stderr.isatty(),
                   dynamic_ncols=True, mininterval=0.5,
                   bar_format="{l_bar}{bar}| t={n:.4g}/{total:.4g} s [{elapsed}<{remaining}{postfix}]")
        stop = self.stop
        try:
            while state.t < t_end - eps:
                if stop:  # a signal, also one before the first step: checkpoint and stop
                    if self.folder is not None:
                        self.checkpoint()
                    self.stopped(f"interrupted by {stop[0]}" + (" before the first step" if state.step == 0 else ""))
                dt = time_step(scene, state, self.watchdog.maxima, self.bound)
                self.dt_first = self.dt_first or dt
                self.take_step(land_on(dt, self.probes.next_time() - state.t), t_end)
                self.probes.sample(self.eng, state)
                bar.update(state.t - bar.n)
                if state.step % 20 == 0:
                    rate = (state.step - steps_before) / (time.perf_counter() - self.start)
                    bar.set_postfix_str(f"{rate:.0f} steps/s")
                if state.t >= self.next_output - eps or state.t >= t_end - eps:
                    self.record()
                    self.next_output += every * max(1, math.floor((state.t - self.next_output) / every
                                                                  + 1 + 1e-9))
                if k and state.step % k == 0:
                    self.checkpoint()
            if self.folder is not None and k:
                self.checkpoint()  # the end state too, so that --resume --t-end can extend the run
            self.writer.wait()
        except OSError as e:
            self.writer.join_quietly()
            raise OSError(e.errno, self.write_failure(e)) from e
        except KeyboardInterrupt:  # a second Ctrl-C: stop at once, mid-step, without writing
            raise RunInterrupted(f"{scene.scene.name}: stopped at once by a second Ctrl-C in step "
                                 f"{state.step + 1}; {self.discard_if_empty()}") from None
        except BaseException:  # a divergence, an interruption, a defect: the pending output first
            self.writer.join_quietly()
            raise
        finally:
            bar.close()
        return self.finish("complete")

    def take_step(self, dt: float, t_end: float) -> None:
        """One engine step between two watchdog checks; on failure, diagnose and stop."""
        state = self.state
        failure = check_time_step(state, dt, self.dt_first)
        good = state
        if failure is None:
            good = self.watchdog.good  # the state before this step (the watchdog kept it at the last check)
            dt = min(dt, t_end - state.t)
            try:
                start = time.perf_counter()
                self.eng.step(state, dt)
                spent = time.perf_counter() - start
                self.engine_time += spent
                self.first_step = self.first_step or spent
                failure = self.watchdog.check(state, self.eng.last_rho)
            except RunDiverged as e:  # raised inside the engine (e.g. the cell grid met non-finite x)
                failure = self.watchdog.check(state, None, keep=False) or Failure(state.step, state.t, str(e))
                failure.step = good.step + 1  # the engine stopped inside this step
        if failure is not None:
            self.diverged(failure, good, dt)

    def diverged(self, failure: Failure, good: State, dt: float) -> None:
        """Write the last good state and a report naming the step, the particle and the likely cause."""
        failure.cause = likely_cause(self.scene, good, failure, dt)
        self.failure = failure
        message = failure.message(self.scene.scene.name)
        if self.folder is not None:
            bad = self.state
            self.state = good
            try:
                self.record()  # the last good state as the final output
                write_npz(self.folder / "snapshots" / "diverged.npz", t=np.array(bad.t),
                          step=np.array(bad.step), id=bad.id, x=bad.x, v=bad.v)
                self.finish("diverged")
                message += f". Last good state (step {good.step}) and report: {self.folder}"
            except OSError as e:  # the diagnosis matters more than the files
                self.writer.join_quietly()
                failed = self.writer.failed_at
                what = f"the output of step {failed}" if failed is not None else "the last good state and report"
                message += f". Writing {what} failed: {e.strerror or e}"
        raise RunDiverged(message, failure=failure, folder=self.folder)

    def stopped(self, why: str) -> None:
        self.finish("interrupted")
        where = (f"; checkpoint at step {self.checkpointed} in {self.folder}: continue with "
                 f"`sph run --resume {self.folder}`" if self.folder is not None else "")
        raise RunInterrupted(f"{self.scene.scene.name}: {why} at step {self.state.step}, "
                             f"t = {self.state.t:.6g} s{where}")

    def discard_if_empty(self) -> str:
        """Remove a run folder that holds no checkpoint (nothing to resume); say what is left."""
        self.writer.join_quietly()  # a checkpoint being written counts; a write running would make the folder again
        if self.folder is not None and self.checkpointed is None:
            shutil.rmtree(self.folder, ignore_errors=True)
            return f"no checkpoint had been written yet, so the run folder {self.folder} was removed"
        return self.last_checkpoint()

    def last_checkpoint(self) -> str:
        if self.folder is None:
            return "no run folder, so no checkpoint"
        if self.checkpointed is None:
            return "no checkpoint had been written yet"
        return (f"the last checkpoint (step {self.checkpointed}) is intact: continue with "
                f"`sph run --resume {self.folder}`")

    def write_failure(self, error: OSError) -> str:
        failed = self.writer.failed_at  # an output is written beside the steps after it
        where = (f"at step {failed} (the run stopped at step {self.state.step})"
                 if failed is not None and failed != self.state.step else f"at step {self.state.step}")
        return (f"writing the run folder failed {where} ({error.strerror or error}); "
                f"the run stopped; {self.last_checkpoint()} (after freeing space or fixing the folder)")

    def finish(self, status: str) -> RunResult:
        self.writer.close()
        state = self.state
        wall = self.wall_before + time.perf_counter() - self.start
        result = RunResult(scene=self.scene, engine=self.engine, snapshots=self.snapshots, records=self.records,
                           state=state, wall_time=wall, steps=state.step, folder=self.folder, status=status,
                           failure=getattr(self, "failure", None))
        result.summary = {
            "status": status, "steps": state.step, "wall_time_s": wall,
            "steps_per_second": state.step / wall if wall > 0 else float("nan"),
            "ns_per_particle_step": 1e9 * wall / max(1, state.step) / state.n,
            "particles": state.n, "fluid_particles": state.n_fluid,
        }
        # the driver's share: everything but the engine's steps (watchdog, time step, diagnostics, output),
        # over the engine's step time; this process's first step (compilation) counts for neither
        first = self.first_before + self.first_step
        engine = self.engine_time - first
        if engine > 0 and self.timed:
            result.summary.update(engine_step_s=engine, driver_s=wall - self.engine_time,
                                  driver_share=(wall - self.engine_time) / engine)
        result.summary["energy_budget"] = budget_summary(self.records)
        if self.probes:
            result.probes = self.probes.arrays()
            result.summary["probes"] = self.probes.summary()
            if self.folder is not None:
                self.probes.write(self.folder)
        if "hydrostatic_bottom_pressure" in self.records[-1]:
            result.summary["hydrostatic"] = settled_average(self.records, self.scene.scene.t_end)
        if self.folder is not None:
            write_run_report(result)
        return result


def land_on(dt: float, gap: float) -> float:
    """The step that lands on a sample time ``gap`` ahead: dt while two or more steps remain, then the
    gap in two equal steps (or one), so that no step is shortened to a sliver."""
    if not gap > 0 or gap >= 2 * dt:
        return dt
    return gap / math.ceil(gap / dt - 1e-9)


def snapshot(state: State, rho: np.ndarray, p: np.ndarray, order: np.ndarray) -> Snapshot:
    """The state with its density and pressure as a Snapshot, ordered by particle id (``order``: the
    state's argsort by id). take() makes the copies (row masks and indexing cost more)."""
    return Snapshot(t=state.t, step=state.step, id=state.id.take(order), x=state.x.take(order, axis=0),
                    v=state.v.take(order, axis=0), m=state.m.take(order), rho=rho.take(order),
                    p=p.take(order), is_wall=state.is_wall.take(order))


def output_figures(scene: Scene, snap: Snapshot, fill: np.ndarray, first: dict | None,
                   work: dict[str, float]) -> dict:
    """An output's record from its snapshot (``fill`` in id order like it): the diagnostics, the energy
    budget against the run's ``first`` record (None: this is the first) with the ``work`` booked so far,
    and with ``output.hydrostatic_check`` the hydrostatic figures."""
    state = State(x=snap.x, v=snap.v, m=snap.m, is_wall=snap.is_wall, id=snap.id, t=snap.t, step=snap.step)
    rec = diagnostics(scene, state, snap.rho, snap.p, fill)
    rec.update(energy_budget(rec, rec if first is None else first, work))
    hydro = hydrostatic_check(scene, state, snap.p) if scene.output.hydrostatic_check else None
    if hydro is not None:
        rec.update({f"hydrostatic_{k}": v for k, v in hydro.items()})
    return rec


def settled_average(records: list[dict], t_end: float) -> dict[str, float]:
    """The hydrostatic figures averaged over the outputs of the second half of the run.

    A column started near balance keeps a small standing acoustic oscillation (period ~ 4 H / c0);
    its time mean over the second half is the settled value, the spread its amplitude.
    """
    late = [r for r in records if r["t"] >= 0.5 * t_end] or records[-1:]
    out = {}
    for key in ("bottom_pressure", "rho0_g_H", "bottom_pressure_ratio", "slope_ratio", "surface_height"):
        values = np.array([r[f"hydrostatic_{key}"] for r in late])
        out[key] = float(values.mean())
        out[f"{key}_spread"] = float(values.max() - values.min())
    out["outputs_averaged"] = len(late)
    out["from_t"] = float(late[0]["t"])
    return out


# format -> (the name of output k in snapshots/, the ParaView collection of the series beside it)
SERIES = {"vtu": ("{:05d}.vtu", "particles.pvd"), "vti": ("grid_{:05d}.vti", "grid.pvd")}


def snapshot_files(folder: Path, scene: Scene, eng, state: State, snap: Snapshot, index: int) -> Callable[[], None]:
    """The writing of output ``index``: snapshots/NNNNN.npz always; .vtu particles and the step-6 .vti
    grid where the scene asks. The grid is interpolated now (the state moves on); the returned
    function writes the files from the snapshot's own arrays."""
    formats = scene.output.formats
    grid = None
    if "vti" in formats:
        points, lower, spacing, shape = grid_points(scene)
        grid = lower, spacing, shape, eng.interpolate(state, points, scene.output.grid.shepard)

    def write() -> None:
        write_npz(folder / "snapshots" / f"{index:05d}.npz", **snap.arrays())
        if "vtu" in formats:
            write_vtu(folder / "snapshots" / SERIES["vtu"][0].format(index), snap.x,
                      {"velocity": snap.v, "density": snap.rho, "pressure": snap.p, "id": snap.id.astype(float),
                       "is_wall": snap.is_wall.astype(float)})
        if grid is not None:
            write_vti(folder / "snapshots" / SERIES["vti"][0].format(index), *grid)
    return write


def write_collections(folder: Path, formats: tuple[str, ...], times: list[float]) -> None:
    """snapshots/particles.pvd and grid.pvd: every .vtu and .vti output so far with its simulated time.

    Built from the run's records (output k at times[k]), which a checkpoint carries: a resumed run
    rewrites the entries after its checkpoint, so the collection equals that of an unbroken run."""
    for fmt in ("vtu", "vti"):
        if fmt in formats:
            name, collection = SERIES[fmt]
            write_pvd(folder / "snapshots" / collection, [(t, name.format(k)) for k, t in enumerate(times)])
