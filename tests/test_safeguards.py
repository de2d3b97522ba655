"""The run driver's safeguards (issue 5): watchdog, checkpoints and --resume, signals, disk errors.

The resume test is the issue's: 100 steps straight against 50 + resume 50, same engine and threads,
compared bit for bit (positions, velocities, every snapshot file, every recorded diagnostic).
"""

from __future__ import annotations

import errno
import functools
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scene_files import TINY, write_scene

import sph.core.scene
import sph.driver.output
import sph.driver.run
from sph.cli import main
from sph.core.protocol import RunDiverged, RunInterrupted
from sph.core.scene import parse_scene
from sph.driver.checkpoint import CHECKPOINT, load_checkpoint
from sph.driver.run import resume, simulate

# A small dam break: the 5 x 6 block of the tiny column released against the right wall, so particles
# move, the neighbour list is rebuilt and the auto dt changes from step to step.
BREAK = {**TINY, "scene": {"name": "break", "dimension": 2, "t_end": 0.1},
         "fluid": {"rho0": 1000.0, "block": [{"lower": [0.0, 0.0], "upper": [0.5, 0.6]}]},
         "time": {"dt": 0.001, "integrator": "leapfrog"},
         "effects": {"gravity": {"g": [0.0, -9.81]}, "pressure": {"c0": 20.0},
                     "viscosity": {"model": "artificial", "alpha": 0.1}},
         "output": {"every": 0.02, "checkpoint_every": 1000}}


def scene(**changes):
    table = json.loads(json.dumps(BREAK))
    for dotted, value in changes.items():
        section, key = dotted.split(".")
        table.setdefault(section, {})[key] = value
    return parse_scene(table)


def interrupt_at(monkeypatch, step: int, how: str = "signal") -> None:
    """Make the run driver receive SIGTERM (or crash hard) right after the given step."""
    original = sph.driver.run.Run.take_step

    def take_step(self, dt, t_end):
        original(self, dt, t_end)
        if self.state.step == step:
            if how == "signal":
                os.kill(os.getpid(), signal.SIGTERM)
            else:
                raise SystemExit("simulated crash (power cut): no checkpoint on the way out")

    monkeypatch.setattr(sph.driver.run.Run, "take_step", take_step)


def by_id(state):
    order = np.argsort(state.id)
    return state.x[order], state.v[order]


def assert_same_runs(straight, resumed) -> None:
    assert resumed.steps == straight.steps
    for a, b in zip(by_id(straight.state), by_id(resumed.state)):
        np.testing.assert_array_equal(a, b)  # bit for bit
    assert resumed.state.t == straight.state.t
    files = sorted(p.name for p in (straight.folder / "snapshots").glob("*.npz"))
    assert files == sorted(p.name for p in (resumed.folder / "snapshots").glob("*.npz"))
    for name in files:
        with np.load(straight.folder / "snapshots" / name) as a, np.load(resumed.folder / "snapshots" / name) as b:
            for key in a.files:
                np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name}: {key}")
    assert json.dumps(straight.records, default=float) == json.dumps(resumed.records, default=float)


@pytest.mark.parametrize("engine, dt", [("fast", 0.001), ("fast", "auto"), ("reference", 0.001)])
def test_resume_after_sigterm_is_bit_identical(tmp_path: Path, monkeypatch, engine, dt) -> None:
    s = scene(**{"time.dt": dt})
    straight = simulate(s, engine=engine, out=tmp_path / "a")
    if dt != "auto":
        assert straight.steps == 100
    interrupt_at(monkeypatch, 50)
    with pytest.raises(RunInterrupted, match="SIGTERM at step 50.*--resume"):
        simulate(s, engine=engine, out=tmp_path / "b")
    folder = next((tmp_path / "b").iterdir())
    assert load_checkpoint(folder).state.step == 50
    assert json.loads((folder / "metrics.json").read_text())["status"] == "interrupted"
    monkeypatch.undo()
    resumed = resume(folder)
    assert resumed.status == "complete" and resumed.steps == straight.steps
    assert_same_runs(straight, resumed)


def test_resume_after_a_crash_continues_from_the_last_periodic_checkpoint(tmp_path: Path, monkeypatch) -> None:
    s = scene(**{"output.checkpoint_every": 30})
    straight = simulate(s, engine="fast", out=tmp_path / "a")
    interrupt_at(monkeypatch, 73, how="crash")
    with pytest.raises(SystemExit):
        simulate(s, engine="fast", out=tmp_path / "b")
    folder = next((tmp_path / "b").iterdir())
    assert load_checkpoint(folder).state.step == 60
    monkeypatch.undo()
    assert_same_runs(straight, resume(folder))


def test_outputs_and_checkpoints_written_on_a_slow_disk_hold_the_run_as_it_was(tmp_path: Path, monkeypatch) -> None:
    """The writer's thread works out the outputs' figures and writes the checkpoints while the steps go
    on: on a slow disk (each checkpoint and each output's figures held up past the next steps) the
    checkpoint still holds the run as it was when it was taken, and its resume equals an unbroken run."""
    s = scene(**{"output.checkpoint_every": 30})
    straight = simulate(s, engine="fast", out=tmp_path / "a")
    save, figures = sph.driver.run.save_checkpoint, sph.driver.run.output_figures

    def slow(function, *args):
        time.sleep(0.1)
        return function(*args)
    monkeypatch.setattr(sph.driver.run, "save_checkpoint", functools.partial(slow, save))
    monkeypatch.setattr(sph.driver.run, "output_figures", functools.partial(slow, figures))
    interrupt_at(monkeypatch, 63, how="crash")
    with pytest.raises(SystemExit):
        simulate(s, engine="fast", out=tmp_path / "b")
    folder = next((tmp_path / "b").iterdir())
    assert load_checkpoint(folder).state.step == 60
    monkeypatch.undo()
    assert_same_runs(straight, resume(folder))


def test_resume_can_extend_a_finished_run(tmp_path: Path) -> None:
    s = scene()
    longer = simulate(scene(**{"scene.t_end": 0.15}), engine="fast", out=tmp_path / "a")
    first = simulate(s, engine="fast", out=tmp_path / "b")
    extended = resume(first.folder, t_end=0.15)
    # to round-off, not bit for bit: the first run's last step was cut to land on t_end = 0.1
    # (100 steps of 1 ms sum to 0.1 - 1e-17), a sliver the longer run does not take
    for a, b in zip(by_id(longer.state), by_id(extended.state)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    with pytest.raises(sph.SceneError, match="before the checkpoint"):
        resume(first.folder, t_end=0.05)


def test_resume_of_a_folder_without_checkpoint_is_bad_input(tmp_path: Path, capsys) -> None:
    assert main(["run", "--resume", str(tmp_path)]) == 2
    assert "no scene.json" in capsys.readouterr().err


def test_unstable_fixed_dt_is_stopped_by_the_watchdog_with_a_report(tmp_path: Path, capsys) -> None:
    path = write_scene(tmp_path, {**BREAK, "time": {"dt": 0.02},  # 12 x the bound 1.6 ms, 50 steps
                                  "scene": {**BREAK["scene"], "t_end": 1.0}})
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2  # refused before the run: nothing written
    assert not out.exists()
    assert main(["run", str(path), "--out", str(out), "--allow-unstable-dt", "--quiet"]) == 3
    err = capsys.readouterr().err
    assert "diverged at step" in err and "first offending particle id" in err and "dt too large" in err
    folder = next(out.iterdir())
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["status"] == "diverged"
    failure = metrics["failure"]
    assert failure["cause"].startswith("dt too large") and failure["particle"] is not None
    report = (folder / "report.md").read_text()
    assert "Stopped: the run diverged" in report and f"step {failure['step']}" in report
    # the last output is the last good state: finite, one step before the failure
    last = sorted((folder / "snapshots").glob("[0-9]*.npz"))[-1]
    with np.load(last) as snap:
        assert int(snap["step"]) == failure["step"] - 1
        assert np.all(np.isfinite(snap["x"])) and np.all(np.isfinite(snap["v"]))
    assert (folder / "snapshots" / "diverged.npz").is_file()


def test_low_c0_is_diagnosed(tmp_path: Path) -> None:
    """A dam break with c0 of the order of the flow speed leaves weak compressibility and is stopped
    (density above the limit or speed beyond c0), with 'c0 too low' or penetration as the cause."""
    s = parse_scene({**json.loads(json.dumps(BREAK)), "time": {"dt": "auto"},
                     "scene": {"name": "low_c0", "dimension": 2, "t_end": 2.0},
                     "effects": {"gravity": {"g": [0.0, -9.81]}, "pressure": {"c0": 0.3}}})
    with pytest.raises(RunDiverged) as info:
        simulate(s, engine="fast")
    cause = info.value.failure.cause
    assert cause.startswith(("c0 too low", "particle penetration")), cause


def test_no_room_on_the_disk_is_refused_before_the_run(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(sph.driver.output.shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(10**9, 10**9, 1000))
    path = write_scene(tmp_path, BREAK)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "need about" in err and "MB free" in err
    assert not out.exists()


@pytest.mark.parametrize("every, stopped", [(20, ""), (40, r" \(the run stopped at step 80\)")])
def test_a_full_disk_during_the_run_stops_it_with_the_checkpoint_intact(tmp_path: Path, monkeypatch, every: int,
                                                                        stopped: str) -> None:
    # outputs are written beside the steps: a failed one is found by the next checkpoint (step 60) or the
    # next output (step 80), and the message names the step of the output that failed
    s = scene(**{"output.checkpoint_every": every})
    original = sph.driver.run.write_npz

    def write_npz(path, **arrays):
        if Path(path).parent.name == "snapshots" and int(arrays["step"]) >= 60:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        original(path, **arrays)

    monkeypatch.setattr(sph.driver.run, "write_npz", write_npz)
    with pytest.raises(OSError, match=rf"failed at step 60{stopped} .*last checkpoint \(step 40\) is intact"):
        simulate(s, engine="fast", out=tmp_path / "b")
    monkeypatch.undo()
    folder = next((tmp_path / "b").iterdir())
    straight = simulate(s, engine="fast", out=tmp_path / "a")
    assert_same_runs(straight, resume(folder))


@pytest.mark.parametrize("in_memory", [True, False])
def test_an_npz_is_written_whole_or_not_at_all(tmp_path: Path, monkeypatch, in_memory: bool) -> None:
    # both ways of writing (zipped in memory for a small file, streamed for a large one) give the
    # same file, and a write that fails leaves the old file and no temporary beside it
    monkeypatch.setattr(sph.driver.output, "IN_MEMORY", 1 << 30 if in_memory else 0)
    path = tmp_path / "a.npz"
    arrays = {"x": np.arange(12.0).reshape(6, 2), "is_wall": np.arange(6) % 2 == 0, "t": np.array(0.5)}
    sph.driver.output.write_npz(path, **arrays)
    with np.load(path) as back:
        assert sorted(back.files) == sorted(arrays) and all(np.array_equal(back[k], a) for k, a in arrays.items())
    def full_disk(file, **arrays):  # half a zip, then the disk is full
        (file.write if hasattr(file, "write") else Path(file).write_bytes)(b"PK\x03\x04 half")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez", full_disk)
    with pytest.raises(OSError, match="No space"):
        sph.driver.output.write_npz(path, x=np.zeros(3))
    monkeypatch.undo()
    with np.load(path) as back:
        assert np.array_equal(back["x"], arrays["x"])
    assert [p.name for p in tmp_path.iterdir()] == ["a.npz"]


def test_an_unwritable_out_folder_is_a_clear_error(tmp_path: Path, capsys) -> None:
    """A folder the system will not create (sysfs refuses even root) is the environment's doing:
    status 1 and one line; --out naming a file is the user's (status 2, tests/test_cli.py)."""
    target = Path("/sys/sph-cannot-be-made")
    try:
        target.mkdir()
        target.rmdir()
        pytest.skip("this system lets /sys/... be created")
    except OSError:
        pass
    path = write_scene(tmp_path, BREAK)
    assert main(["run", str(path), "--out", str(target), "--quiet"]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "cannot write the run folder" in lines[0], lines


def test_ctrl_c_on_the_command_line_checkpoints_and_resumes(tmp_path: Path) -> None:
    """The real thing: SIGINT to an `sph run` process, exit status 130, then `sph run --resume`."""
    path = write_scene(tmp_path, {**BREAK, "scene": {"name": "break", "dimension": 2, "t_end": 100.0},
                                  "output": {"every": 50.0, "checkpoint_every": 50}})
    out = tmp_path / "out"
    cmd = [sys.executable, "-c", "import sys; from sph.cli import main; sys.exit(main(sys.argv[1:]))"]
    proc = subprocess.Popen(cmd + ["run", str(path), "--out", str(out), "--quiet"],
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    deadline = time.monotonic() + 120
    while not list(out.glob(f"*/{CHECKPOINT}")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted by SIGINT" in err and "--resume" in err
    folder = next(out.iterdir())
    step = load_checkpoint(folder).state.step
    assert step > 0
    done = subprocess.run(cmd + ["run", "--resume", str(folder), "--t-end", f"{(step + 5) * 0.001}", "--quiet"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert load_checkpoint(folder).state.step in (step + 5, step + 6)  # a last sliver step if t rounds low


def test_watchdog_bounds_one_particle_at_a_time() -> None:
    """check_state trips on exactly what it promises: NaN anywhere, |v| above c0 (the norm, not a
    component), rho above 2 rho0 over the fluid; it names the worst particle by id."""
    from sph.core.state import make_state
    from sph.driver.watchdog import DENSITY_LIMIT, SPEED_LIMIT, check_state

    s = scene()
    state = make_state(s)
    rho = np.full(state.n, s.fluid.rho0)
    c0 = s.c0
    assert check_state(s, state, rho) is None
    k = 7
    state.v[k] = 0.99 * SPEED_LIMIT * c0 / np.sqrt(2) * np.array([1.0, 1.0])  # |v| = 0.99 c0, each part 0.7 c0
    assert check_state(s, state, rho) is None
    state.v[k] *= 1.02 / 0.99
    failure = check_state(s, state, rho)
    assert failure is not None and failure.particle == state.id[k] and "exceeds" in failure.problem
    state.v[k] = 0.0
    state.x[k, 1] = np.nan
    failure = check_state(s, state, rho)
    assert failure is not None and failure.particle == state.id[k] and "non-finite" in failure.problem
    state.x[k, 1] = 0.3
    rho[k] = 1.01 * DENSITY_LIMIT * s.fluid.rho0
    failure = check_state(s, state, rho)
    assert failure is not None and failure.particle == state.id[k] and "rho/rho0" in failure.problem
    rho[np.flatnonzero(state.is_wall)[0]] = 10 * s.fluid.rho0  # walls are not held to it
    rho[k] = s.fluid.rho0
    assert check_state(s, state, rho) is None



def test_the_watchdog_keeps_the_last_state_that_passed_in_its_own_order() -> None:
    """Watchdog.good is a copy of the last state that passed (never one that failed), and follows a
    re-sort: m, is_wall and id are copied again when the state holds new ones, not only x, v, a, rho."""
    from sph.core.state import make_state
    from sph.driver.watchdog import Watchdog

    s = scene()
    state = make_state(s)
    dog = Watchdog(s)
    dog.keep(state)
    state.x[3] += 0.01  # a step: x, v (and a) change in place
    state.a = np.ones_like(state.x)
    assert dog.check(state, None) is None
    good = dog.good
    assert good is not state and good.step == state.step and np.array_equal(good.x, state.x)
    assert np.array_equal(good.a, state.a) and good.a is not state.a
    order = np.random.default_rng(1).permutation(state.n)  # a re-sort replaces every array
    state.permuted(order)
    assert dog.check(state, None) is None
    for name in ("x", "v", "a", "m", "is_wall", "id"):
        assert np.array_equal(getattr(dog.good, name), getattr(state, name)), name
    kept = dog.good.x.copy()
    state.x[5, 0] = np.nan  # fails: the good state stays the one before
    assert dog.check(state, None) is not None
    assert np.array_equal(dog.good.x, kept)


def test_a_fluid_particle_behind_closed_walls_stops_the_run() -> None:
    """Beyond the outer wall layer of a closed container is a failure (the particle went through the
    walls), named by particle; inside the walls' layers, or anywhere once the tank is open, is not."""
    from sph.core.state import make_state, wall_layers
    from sph.driver.watchdog import check_state

    closed = parse_scene({**json.loads(json.dumps(BREAK)), "walls": {"container": {
        "lower": [0.0, 0.0], "upper": [1.0, 1.0]}}})
    state = make_state(closed)
    k = 5
    outer = closed.walls.container.upper[0] + wall_layers(closed) * closed.discretisation.dx
    state.x[k, 0] = outer - 0.01                         # among the wall layers: penetration, not a leak
    assert check_state(closed, state, None) is None
    state.x[k, 0] = outer + 0.01
    failure = check_state(closed, state, None)
    assert failure is not None and failure.particle == state.id[k] and "through the container's walls" in failure.problem
    open_top = scene()
    assert open_top.walls.container.open == ("+y",)
    assert check_state(open_top, state, None) is None   # it may have spilled over the rim


@pytest.mark.slow
def test_a_dam_break_through_its_dummy_walls_is_stopped_not_finished() -> None:
    """The 3-D lecture dam break in a closed box at 5 particles across ran to its end with particles
    metres outside the tank; now it stops at the impact and says the walls let them through."""
    root = Path(__file__).resolve().parent.parent
    changes = {"discretisation.dx": "0.05", "time.dt": "4e-4", "domain.lower": "[-0.25, -0.25, -0.25]",
               "domain.upper": "[1.25, 1.0, 0.45]", "domain.periodic": "[false, false, false]",
               "scene.t_end": "0.6", "output.formats": '["npz"]'}
    with pytest.raises(RunDiverged, match=r"through the container's walls.*Likely cause: the walls let it through"):
        simulate(sph.core.scene.load_scene(root / "scenes" / "lecture_3d.toml", changes), engine="fast")

def test_a_signal_without_a_run_folder_stops_cleanly(monkeypatch) -> None:
    interrupt_at(monkeypatch, 10)
    with pytest.raises(RunInterrupted, match="SIGTERM at step 10"):
        simulate(scene(), engine="fast")
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handler is put back


def test_a_signal_in_the_last_step_just_finishes(tmp_path: Path, monkeypatch) -> None:
    interrupt_at(monkeypatch, 100)
    result = simulate(scene(), engine="fast", out=tmp_path)
    assert result.status == "complete" and result.steps == 100


def test_a_second_ctrl_c_stops_at_once_and_names_the_checkpoint(tmp_path: Path, monkeypatch) -> None:
    original = sph.driver.run.Run.take_step

    def take_step(self, dt, t_end):
        if self.state.step == 45:
            raise KeyboardInterrupt  # what the handler raises on a second SIGINT
        original(self, dt, t_end)

    monkeypatch.setattr(sph.driver.run.Run, "take_step", take_step)
    with pytest.raises(RunInterrupted, match=r"second Ctrl-C in step 46; the last checkpoint \(step 40\)"):
        simulate(scene(**{"output.checkpoint_every": 20}), engine="fast", out=tmp_path)


def test_a_divergence_keeps_its_diagnosis_when_the_report_cannot_be_written(tmp_path: Path, monkeypatch) -> None:
    s = scene(**{"time.dt": 0.02, "time.allow_unstable_dt": True, "scene.t_end": 1.0})
    original = sph.driver.run.write_npz

    def write_npz(path, **arrays):
        if Path(path).name == "diverged.npz":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        original(path, **arrays)

    monkeypatch.setattr(sph.driver.run, "write_npz", write_npz)
    with pytest.raises(RunDiverged, match="dt too large.*Writing the last good state and report failed"):
        simulate(s, engine="fast", out=tmp_path)


def test_the_default_output_interval_is_fixed_in_the_scene_as_used(tmp_path: Path) -> None:
    table = json.loads(json.dumps(BREAK))
    del table["output"]["every"]
    first = simulate(parse_scene(table), engine="fast", out=tmp_path)
    assert json.loads((first.folder / "scene.json").read_text())["output"]["every"] == pytest.approx(0.1 / 20)
    extended = resume(first.folder, t_end=0.2)
    t = [r["t"] for r in extended.records]
    assert len(t) == 41 and np.allclose(np.diff(t), 0.005, atol=1.1e-3)  # outputs on the first step past each


def slow_writes(monkeypatch, seconds: float) -> None:
    """Every snapshot's write takes ``seconds`` longer (a slow disk): the run steps on meanwhile."""
    original = sph.driver.run.write_npz

    def write_npz(path, **arrays):
        time.sleep(seconds)
        original(path, **arrays)

    monkeypatch.setattr(sph.driver.run, "write_npz", write_npz)


def writers_alive() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "sph-writer" and t.is_alive()]


@pytest.mark.parametrize("slow", [0.0, 0.5])
def test_a_second_ctrl_c_before_any_checkpoint_leaves_no_folder(tmp_path: Path, monkeypatch, slow: float) -> None:
    # also while the first output is still being written: the write ends before the folder goes
    original = sph.driver.run.Run.take_step

    def take_step(self, dt, t_end):
        if self.state.step == 5:
            raise KeyboardInterrupt
        original(self, dt, t_end)

    monkeypatch.setattr(sph.driver.run.Run, "take_step", take_step)
    slow_writes(monkeypatch, slow)
    with pytest.raises(RunInterrupted, match="no checkpoint had been written yet, so the run folder .* was removed"):
        simulate(scene(**{"output.checkpoint_every": 20}), engine="fast", out=tmp_path)
    assert writers_alive() == []
    assert list(tmp_path.iterdir()) == []


def test_a_signal_before_the_first_step_leaves_a_resumable_folder_that_says_so(tmp_path: Path, monkeypatch) -> None:
    """A Ctrl-C while the run starts (the first output, a Numba compilation) stops before step 1:
    the folder has a checkpoint at step 0 and a report saying it was interrupted."""
    original = sph.driver.run.Run.record

    def record(self):
        original(self)
        if self.state.step == 0:
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(sph.driver.run.Run, "record", record)
    with pytest.raises(RunInterrupted, match="before the first step") as info:
        simulate(scene(), engine="fast", out=tmp_path)
    (folder,) = tmp_path.iterdir()
    assert str(folder) in str(info.value)
    assert load_checkpoint(folder).state.step == 0
    assert json.loads((folder / "metrics.json").read_text())["summary"]["status"] == "interrupted"
    monkeypatch.undo()
    assert resume(folder).status == "complete"


@settings(max_examples=300, deadline=None)
@given(values=st.lists(st.floats(allow_infinity=True) | st.just(-0.0), max_size=6), data=st.data())
def test_masked_max_is_the_masked_reduction(values, data):
    """The watchdog's and the time step's shortcut (the maximum of all first) gives NumPy's masked max."""
    from sph.core.state import masked_max

    v = np.array(values, dtype=float)
    where = np.array(data.draw(st.lists(st.booleans(), min_size=len(v), max_size=len(v))), dtype=bool)
    old, new = float(np.max(v, where=where, initial=0.0)), masked_max(v, where)
    assert (math.isnan(old) and math.isnan(new)) or old == new


@given(seed=st.integers(0, 2**31), poison=st.sampled_from(["", "a", "rho", "x", "v", "wall_rho", "x_inf", "v_inf", "huge"]),
       dim=st.sampled_from([1, 2, 3]))
@settings(max_examples=60, deadline=None)
def test_the_watchdogs_one_pass_finds_what_numpy_finds(seed: int, poison: str, dim: int) -> None:
    """extremes: finiteness over every particle (NaN and inf); the fluid's bounding box, max |v|, max |a|
    and max rho as the NumPy reductions give them (exactly: max is exact); a NaN in a or rho of a fluid
    particle is the maximum, one in a wall particle's rho is not seen; coordinates whose sum overflows
    are still finite; in 1-D, 2-D and 3-D."""
    from sph.core.state import State
    from sph.driver.watchdog import extremes

    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 300))
    is_wall = np.arange(n) >= n - int(rng.integers(1, n))  # fluid first, at least one of each
    state = State(x=rng.normal(size=(n, dim)), v=rng.normal(size=(n, dim)), m=np.ones(n), is_wall=is_wall,
                  id=np.arange(n), a=rng.normal(size=(n, dim)))
    rho = 1000.0 + rng.normal(size=state.n)
    fluid, wall = np.flatnonzero(state.fluid), np.flatnonzero(state.is_wall)
    k = int(rng.choice(fluid))
    if poison == "wall_rho":
        rho[wall[0]] = np.nan
    elif poison == "rho":
        rho[k] = np.nan
    elif poison == "huge":  # finite, though their sum overflows
        state.x[k] = 1e308
        state.v[k] = 1e308
    elif poison:
        getattr(state, poison[0])[k, -1] = np.inf if poison.endswith("inf") else np.nan
    passed, ext = extremes(state, rho)
    assert passed == (ext.finite and not math.isnan(ext.rho_max))  # no bounds but finiteness (and a NaN rho)
    assert ext.finite == (poison[:1] not in ("x", "v"))
    if not ext.finite:
        return
    f = state.fluid
    assert ext.low == tuple(state.x[f].min(axis=0)) and ext.high == tuple(state.x[f].max(axis=0))

    def squares(u):  # summed over the components left to right, as the pass does (1e308 squared: inf)
        with np.errstate(over="ignore"):
            return functools.reduce(lambda s, k: s + u[:, k] * u[:, k], range(1, dim), u[:, 0] * u[:, 0])

    assert ext.v_max == math.sqrt(np.max(squares(state.v)[f]))
    a_max = math.sqrt(np.max(squares(state.a)[f]))
    assert math.isnan(ext.a_max) if poison == "a" else ext.a_max == a_max
    assert math.isnan(ext.rho_max) if poison == "rho" else ext.rho_max == np.max(rho[f])


def test_the_writer_writes_in_order_and_hands_its_error_to_the_run() -> None:
    # one job at a time, in the order submitted; a job's error is raised once, by the next submit or
    # wait, with the step of the output that failed; the writer goes on after it
    writer = sph.driver.output.Writer()
    done = []
    for k in range(5):
        writer.submit(lambda k=k: done.append(k), step=10 * k)
    writer.wait()
    assert done == list(range(5)) and writer.failed_at is None

    def full() -> None:
        raise OSError(errno.ENOSPC, "No space left on device")
    writer.submit(full, step=70)
    with pytest.raises(OSError, match="No space left"):
        writer.submit(lambda: done.append("after"), step=80)
    assert writer.failed_at == 70 and done[-1] == 4
    writer.wait()  # raised once only
    writer.submit(lambda: done.append("later"), step=90)
    writer.wait()
    assert done[-1] == "later"
    assert len(writers_alive()) == 1  # one thread served every job
    writer.close()
    assert writers_alive() == []


def test_no_write_outlives_a_run_stopped_by_another_error(tmp_path: Path, monkeypatch) -> None:
    # an error that is not the writer's (here an exit raised after step 45) ends the run only once the
    # pending output (step 40) is on the disk
    interrupt_at(monkeypatch, 45, how="crash")
    slow_writes(monkeypatch, 0.3)
    with pytest.raises(SystemExit):
        simulate(scene(), engine="fast", out=tmp_path)
    assert writers_alive() == []
    [folder] = list(tmp_path.iterdir())
    assert sorted(p.name for p in (folder / "snapshots").glob("*.npz")) == [f"0000{k}.npz" for k in range(3)]
