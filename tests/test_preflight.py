"""The preflight: sizes, memory and steps refused before anything is allocated or written."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sph.cli import main
from sph.core.scene import load_scene
from sph.core.schema import SceneError
from sph.driver.engines import make_engine
from sph.driver.preflight import MAX_STEPS, available_memory, preflight

ROOT = Path(__file__).resolve().parent.parent
DAM = ROOT / "scenes" / "dam_break_2d.toml"
COLUMN = ROOT / "scenes" / "hydrostatic_2d.toml"


def one_error_line(capsys, code: int, *fragments: str, absent: tuple[str, ...] = ()) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2 and len(lines) == 1, captured.err
    assert "Traceback" not in captured.err
    for f in fragments:
        assert f in lines[0], lines[0]
    for f in absent:
        assert f not in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_a_scene_too_large_for_memory_is_refused_in_a_moment(tmp_path, capsys, engine):
    start = time.perf_counter()
    code = main(["run", str(DAM), "--engine", engine, "--quiet", "--out", str(tmp_path / "out"),
                 "--set", "discretisation.dx=1e-5"])
    line = one_error_line(capsys, code, "discretisation.dx")
    if engine == "fast":
        assert "available" in line and "--allow-large" in line and "GiB" in line
    else:  # the O(N^2) engine's own limit comes first, with the way out this command has
        assert "N <= 20,000" in line and "--engine fast" in line
    assert time.perf_counter() - start < 10
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["explain", "crosscheck"])
def test_commands_without_an_engine_option_do_not_suggest_one(capsys, command):
    code = main([command, str(DAM), "--set", "discretisation.dx=1e-3"])
    one_error_line(capsys, code, "discretisation.dx", "reference engine", absent=("--engine", "--allow-large"))


def test_an_output_grid_too_large_is_refused(tmp_path, capsys):
    code = main(["run", str(COLUMN), "--quiet", "--out", str(tmp_path / "out"), "--set", 'output.formats=["npz","vti"]',
                 "--set", "output.grid={spacing=1e-6}"])
    one_error_line(capsys, code, "output.grid.spacing", "output grid", "points")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("key, value", [("time.dt", "1e-20"), ("time.cfl", "1e-12")])
def test_a_run_of_absurdly_many_steps_is_refused(tmp_path, capsys, key, value):
    code = main(["run", str(COLUMN), "--quiet", "--out", str(tmp_path / "out"), "--set", f"{key}={value}"])
    one_error_line(capsys, code, key, "steps", f"{MAX_STEPS:.0e}", "--allow-large")
    assert not (tmp_path / "out").exists()


def test_allow_large_passes_the_limits_knowingly():
    scene = load_scene(COLUMN, {"time.dt": "1e-20"})
    with pytest.raises(SceneError):
        preflight(scene, make_engine("fast", scene))
    plan = preflight(scene, make_engine("fast", scene), allow_large=True)
    assert plan.steps > MAX_STEPS and plan.n > 0


def test_available_memory_is_a_sane_figure():
    free = available_memory()
    total = next(int(line.split()[1]) * 1024 for line in Path("/proc/meminfo").read_text().splitlines()
                 if line.startswith("MemTotal:"))
    assert 0 < free <= total


MEASURE = """
import json, os, sys, threading, time
import sph
from sph.core.state import count_particles
from sph.driver.engines import make_engine

def rss():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")

peak, done = [0], threading.Event()
def sample():  # the resident size every millisecond: the peak of the step, not of the imports
    while not done.is_set():
        peak[0] = max(peak[0], rss())
        time.sleep(0.001)

scene = sph.load_scene(sys.argv[1], {"discretisation.dx": sys.argv[3]})
eng = make_engine(sys.argv[2], scene)
base = rss()
threading.Thread(target=sample, daemon=True).start()
state = sph.make_state(scene)
eng.step(state, 1e-5)
eng.step(state, 1e-5)
done.set()
print(json.dumps({"n": state.n, "estimate": eng.memory_bytes(sum(count_particles(scene))), "grown": peak[0] - base}))
"""


@pytest.mark.parametrize("engine, dx", [("fast", "0.004"), ("reference", "0.02")])
def test_each_engine_estimates_its_own_memory(engine, dx):
    """The estimate is not below the peak a step reaches (within 10 %; measured in a fresh process
    with the compiled code cached) and not above three times it: it refuses what would not fit,
    not what would."""
    for _ in range(2):  # the first run fills Numba's cache, so that the second measures the step, not the compiler
        done = subprocess.run([sys.executable, "-c", MEASURE, str(DAM), engine, dx], capture_output=True,
                              text=True, check=True, cwd=ROOT)
    r = json.loads(done.stdout.strip().splitlines()[-1])
    assert r["grown"] <= 1.1 * r["estimate"] <= 3.3 * r["grown"], r
