"""The ``sph run`` command and the Python API end to end, on a tiny 2-D scene (docs/architecture.md).

Bad input: exit status 2, one line on stderr "sph: error: ..." naming the scene file and the TOML
path, no traceback, nothing written. Good input: a complete run folder of its own. Every run
writes into pytest's tmp_path; the CLI is called in-process through ``sph.cli.main`` except in
one test of the installed console script.
"""

from __future__ import annotations

import copy
import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scene_files import TINY, toml_value, write_scene  # noqa: F401

import sph
from sph.cli import main

# The shared tiny column (tests/scene_files.py: 10 x 6 fluid particles, dx = 0.1, 168 in all), stepped at a fixed dt.
# c0 = 20 m/s, h = 0.13 m: the stable step is 0.25 h / c0 = 1.6 ms; with dt = 0.5 ms, t_end = 2 ms is
# four steps and the outputs (every 1 ms) fall on steps.
TINY = {**TINY, "time": {"dt": 0.0005}, "output": {"every": 0.001}}
SNAPSHOT_KEYS = {"x", "v", "m", "rho", "p", "t", "id"}


def tiny(**sections: object) -> dict:
    """TINY with some keys replaced: tiny(**{"discretisation.dx": -1.0})."""
    table = copy.deepcopy(TINY)
    for dotted, value in sections.items():
        *parents, last = dotted.split(".")
        node = table
        for key in parents:
            node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
        if value is None:
            del node[last]
        elif isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return table


def run_folders(out: Path) -> list[Path]:
    return sorted(p for p in out.iterdir() if p.is_dir()) if out.exists() else []


def assert_bad_input(capsys, code: int, scene_file: Path, *fragments: str) -> str:
    """Status 2 and exactly one stderr line naming the file and every fragment (e.g. the TOML path)."""
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, captured.err
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("sph: error: ")
    assert str(scene_file) in lines[0]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    assert "Traceback" not in captured.err + captured.out
    assert "report:" not in captured.out
    return lines[0]


# ---- bad input: status 2, one line, nothing written -------------------------------------------

BAD_SCENES = {
    "misspelt key": (tiny(**{"discretisation.dx": None, "discretisation.dxx": 0.1}),
                     ["discretisation.dxx", "did you mean 'dx'"]),
    "misspelt section": (tiny(**{"effects.gravty": {"g": [0.0, -9.81]}}), ["effects.gravty", "'gravity'"]),
    "wrong type": (tiny(**{"fluid.rho0": "water"}), ["fluid.rho0", "expected a number"]),
    "zero dx": (tiny(**{"discretisation.dx": 0.0}), ["discretisation.dx", "must be > 0"]),
    "negative dx": (tiny(**{"discretisation.dx": -0.1}), ["discretisation.dx", "must be > 0"]),
    "zero h": (tiny(**{"discretisation.h_over_dx": 0.0}), ["discretisation.h_over_dx", "must be in"]),
    "negative rho0": (tiny(**{"fluid.rho0": -1.0}), ["fluid.rho0", "must be > 0"]),
    "nan": (tiny(**{"effects.pressure.c0": math.nan}), ["effects.pressure.c0", "finite"]),
    "inf": (tiny(**{"scene.t_end": math.inf}), ["scene.t_end", "finite"]),
    "outside domain": (tiny(**{"fluid.block.0.lower": [-1.0, 0.0]}), ["fluid.block[0]", "outside the domain"]),
    "overlapping walls": (tiny(**{"fluid.block.0.upper": [1.2, 0.6]}), ["walls", "overlap"]),
    "name too long for a folder": (tiny(**{"scene.name": "n" * 400}), ["scene.name", "1 to 100 characters"]),
    "overlapping fluid blocks": (tiny(**{"fluid.block": [{"lower": [0.0, 0.0], "upper": [0.6, 0.6]},
                                                         {"lower": [0.4, 0.0], "upper": [1.0, 0.6]}]}),
                                 ["fluid.block[1]", "overlaps fluid.block[0]"]),
    "unstable dt": (tiny(**{"time.dt": 0.01}), ["time.dt", "stability bound", "--allow-unstable-dt"]),
    "auto dt without a bound": (tiny(**{"effects": {}, "walls": None, "time.dt": "auto"}), ["time.dt", '"auto"']),
    "bad expression": (tiny(**{"fluid.block.0.velocity": ["import os", 0.0]}), ["fluid.block[0].velocity[0]"]),
}


@pytest.mark.parametrize("name", sorted(BAD_SCENES))
def test_bad_scene_exits_2_naming_the_path_and_writes_nothing(tmp_path: Path, capsys, name: str) -> None:
    table, fragments = BAD_SCENES[name]
    path = write_scene(tmp_path, table)
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), "--quiet"])
    assert_bad_input(capsys, code, path, *fragments)
    assert not out.exists()


def test_bad_toml_and_missing_file(tmp_path: Path, capsys) -> None:
    path = write_scene(tmp_path, "[scene]\nname = 'x'\ndimension = \n")
    code = main(["run", str(path), "--out", str(tmp_path / "out")])
    assert_bad_input(capsys, code, path, "not valid TOML")
    missing = tmp_path / "nope.toml"
    code = main(["run", str(missing), "--out", str(tmp_path / "out")])
    assert_bad_input(capsys, code, missing, "cannot read")
    assert not (tmp_path / "out").exists()


def test_bad_particle_masses_exit_2(tmp_path: Path, capsys) -> None:
    np.savez(tmp_path / "fluid.npz", x=np.array([[0.2, 0.2], [0.3, 0.2]]), v=np.zeros((2, 2)),
             m=np.array([1.0, 0.0]))
    path = write_scene(tmp_path, tiny(**{"fluid": {"rho0": 1000.0, "particles": "fluid.npz"}, "walls": None}))
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), "--quiet"])
    assert_bad_input(capsys, code, path, "fluid.particles", "m[1] = 0.0")
    assert not out.exists()


@pytest.mark.parametrize("args, fragments", [
    (["--set", "discretisation.dx=-0.01"], ["discretisation.dx", "must be > 0"]),
    (["--set", "discretisation.dx=ten"], ["discretisation.dx", "expected a number"]),
    (["--set", "discretisaton.dx=0.01"], ["discretisaton", "did you mean 'discretisation'"]),
    (["--set", "fluid.block[0].lower=[-1.0, 0.0]"], ["fluid.block[0]", "outside the domain"]),
    (["--set", "discretisation.dx"], ["--set", "KEY=VALUE"]),
    (["--unset", "fluid.rho0"], ["fluid.rho0", "required key is missing"]),
    (["--unset", "effects.gravty"], ["effects.gravty", "no such key", "did you mean 'gravity'"]),
    (["--t-end", "-1"], ["scene.t_end", "must be > 0"]),
    (["--t-end", "inf"], ["scene.t_end", "finite"]),
])
def test_bad_overrides_exit_2_like_the_file(tmp_path: Path, capsys, args: list[str], fragments: list[str]) -> None:
    path = write_scene(tmp_path, TINY)
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), "--quiet", *args])
    assert_bad_input(capsys, code, path, *fragments)
    assert not out.exists()


@pytest.mark.parametrize("below", ["", "sub/folder"])
def test_out_that_is_a_file_is_bad_input(tmp_path: Path, capsys, below: str) -> None:
    """--out naming a file (or a folder under a file) is the user's input: status 2, said so."""
    path = write_scene(tmp_path, TINY)
    (tmp_path / "out").write_text("not a folder")
    code = main(["run", str(path), "--out", str(tmp_path / "out" / below), "--quiet"])
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2 and len(lines) == 1, captured.err
    assert lines[0].startswith(f"sph: error: --out: {tmp_path / 'out'} is a file, not a folder"), lines[0]
    assert "Traceback" not in captured.err and (tmp_path / "out").read_text() == "not a folder"


def test_console_script_exit_status(tmp_path: Path) -> None:
    exe = shutil.which("sph")
    if exe is None:
        pytest.skip("the sph console script is not installed")
    path = write_scene(tmp_path, tiny(**{"discretisation.dx": -0.1}))
    out = tmp_path / "out"
    proc = subprocess.run([exe, "run", str(path), "--out", str(out)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sph: error: ") and "discretisation.dx" in lines[0]
    assert str(path) in lines[0] and "Traceback" not in proc.stderr
    assert not out.exists()


# ---- good input: a complete run folder --------------------------------------------------------

def test_run_writes_a_complete_run_folder(tmp_path: Path, capsys) -> None:
    table = tiny(**{"output.formats": ["npz", "vtu", "vti"], "output.grid": {"spacing": 0.25}})
    path = write_scene(tmp_path, table)
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), "--quiet"])  # the default engine: fast
    captured = capsys.readouterr()
    assert code == 0, captured.err
    (folder,) = run_folders(out)
    assert f"report: {folder / 'report.md'}" in captured.out
    assert folder.name.endswith("-tiny") and folder.name[:8].isdigit()

    report = (folder / "report.md").read_text().splitlines()
    assert report[0] == "# Run report: tiny"
    opening = "\n".join(report[1:4])
    assert "engine: **fast**" in opening and "kernel: **wendland_c2**" in opening
    assert "formulation: **lecture**" in opening
    assert "active effects: **gravity, pressure**" in opening and "viscosity" not in opening
    assert "| `discretisation.h_over_dx` | `1.3` |" in report  # defaults filled in

    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["engine"] == "fast" and metrics["active_effects"] == ["gravity", "pressure"]
    env = metrics["environment"]
    assert isinstance(env["git_sha"], str) and env["git_sha"] and isinstance(env["git_dirty"], bool)
    diags = metrics["diagnostics"]
    assert [round(d["t"], 9) for d in diags] == [0.0, 0.001, 0.002]
    assert all({"kinetic", "total_energy", "momentum", "max_density_error"} <= set(d) for d in diags)
    assert metrics["summary"]["particles"] == 168
    s = metrics["summary"]  # the driver's share: what is outside the engine's steps, first step left out
    assert 0 < s["engine_step_s"] < s["wall_time_s"] and s["driver_s"] > 0
    assert s["driver_share"] == pytest.approx(s["driver_s"] / s["engine_step_s"])
    assert any(line.startswith("- the engine's steps:") and "% of the engine's" in line for line in report)

    figures = sorted((folder / "figures").glob("*.png"))
    assert figures and all(f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for f in figures)

    snaps = sorted((folder / "snapshots").glob("*.npz"))
    assert len(snaps) == len(diags)
    for k, snap in enumerate(snaps):
        with np.load(snap) as data:
            assert SNAPSHOT_KEYS <= set(data.files)
            assert np.array_equal(data["id"], np.arange(168))
            assert data["x"].shape == (168, 2) and np.all(np.isfinite(data["rho"]))
            assert float(data["t"]) == pytest.approx(diags[k]["t"])
    vtus = sorted((folder / "snapshots").glob("*.vtu"))
    vtis = sorted((folder / "snapshots").glob("*.vti"))
    assert len(vtus) == len(vtis) == len(snaps)
    assert b"UnstructuredGrid" in vtus[0].read_bytes()[:400]
    assert b"ImageData" in vtis[0].read_bytes()[:400]
    # written to temporary names and renamed: no leftovers
    assert not [p for p in folder.rglob(".*")]


def test_two_runs_never_share_a_folder(tmp_path: Path, capsys) -> None:
    path = write_scene(tmp_path, tiny(**{"scene.t_end": 0.001}))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    folders = run_folders(out)
    assert len(folders) == 2
    printed = [line for line in capsys.readouterr().out.splitlines() if line.startswith("report: ")]
    assert sorted(printed) == sorted(f"report: {f / 'report.md'}" for f in folders)
    assert all((f / "report.md").exists() and (f / "metrics.json").exists() for f in folders)


def test_set_and_t_end_override_the_scene_as_used(tmp_path: Path, capsys) -> None:
    path = write_scene(tmp_path, TINY)
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), "--quiet", "--t-end", "0.001",
                 "--set", "discretisation.dx=0.2", "--set", "scene.name=coarse",
                 "--set", "fluid.block[0].upper=[1.0, 0.4]"])
    assert code == 0, capsys.readouterr().err
    (folder,) = run_folders(out)
    assert folder.name.endswith("-coarse")
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["scene"]["discretisation"]["dx"] == 0.2
    assert metrics["scene"]["scene"]["t_end"] == 0.001  # the report shows the t_end used
    assert metrics["diagnostics"][-1]["t"] == pytest.approx(0.001)
    assert metrics["summary"]["fluid_particles"] == 5 * 2


def test_allow_unstable_dt(tmp_path: Path, capsys) -> None:
    path = write_scene(tmp_path, tiny(**{"time.dt": 0.002, "scene.t_end": 0.004, "output.every": 0.002}))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 2
    assert "time.dt" in capsys.readouterr().err and not out.exists()
    assert main(["run", str(path), "--out", str(out), "--quiet", "--allow-unstable-dt"]) == 0
    (folder,) = run_folders(out)
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["summary"]["steps"] == 2 and metrics["scene"]["time"]["allow_unstable_dt"] is True


# ---- the Python API ---------------------------------------------------------------------------

def test_simulate_in_memory_returns_snapshots_and_diagnostics(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    table = tiny(**{"fluid.jitter": 0.2, "fluid.block.0.velocity": ["0.1*y", 0.0]})
    scene = sph.parse_scene(table)
    initial = sph.make_state(scene)
    result = sph.simulate(scene, engine="reference", t_end=0.003)
    assert result.folder is None and list(tmp_path.iterdir()) == []  # nothing written without out

    assert [s.t for s in result.snapshots] == pytest.approx([0.0, 0.001, 0.002, 0.003])
    for snap in result.snapshots:
        assert np.array_equal(snap.id, np.arange(initial.n))
        assert np.array_equal(snap.is_wall, initial.is_wall) and np.array_equal(snap.m, initial.m)
        assert snap.rho.shape == snap.p.shape == (initial.n,)
    first, last = result.snapshots[0], result.snapshots[-1]
    assert np.array_equal(first.x, initial.x) and np.array_equal(first.v, initial.v)
    assert np.array_equal(last.x[last.is_wall], initial.x[initial.is_wall])  # walls stay put
    assert not np.allclose(last.x[~last.is_wall], initial.x[~initial.is_wall])  # the fluid moved

    d = result.diagnostics
    assert isinstance(d["t"], np.ndarray) and d["t"] == pytest.approx([0.0, 0.001, 0.002, 0.003])
    assert d["momentum"].shape == (4, 2)
    assert d["kinetic"][0] == pytest.approx(0.5 * np.sum(initial.m[initial.fluid]
                                                         * initial.v[initial.fluid, 0] ** 2))
    assert result.summary["particles"] == initial.n and result.summary["steps"] == result.steps >= 2


def test_simulate_refuses_bad_input_before_writing(tmp_path: Path) -> None:
    scene = sph.parse_scene(tiny(**{"time.dt": 0.05}))
    with pytest.raises(sph.SceneError) as info:
        sph.simulate(scene, out=tmp_path / "out")
    assert info.value.path == "time.dt"
    assert not (tmp_path / "out").exists()


def test_load_scene_with_overrides_then_simulate_into_a_folder(tmp_path: Path) -> None:
    path = write_scene(tmp_path, TINY)
    scene = sph.load_scene(path, {"scene.t_end": "0.001"})
    result = sph.simulate(scene, out=tmp_path / "runs")
    assert result.folder is not None and result.folder.parent == tmp_path / "runs"
    assert (result.folder / "report.md").exists()
    assert len(list((result.folder / "snapshots").glob("*.npz"))) == len(result.snapshots) == 2


def test_a_diverging_run_stops_with_status_3(tmp_path: Path, capsys) -> None:
    """An explicit dt far above the stability bound, let through with --allow-unstable-dt, blows
    up; the driver stops it with a one-line diagnosis and exit status 3 instead of running on."""
    path = write_scene(tmp_path, tiny(**{"time.dt": 0.05, "scene.t_end": 5.0}))
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--allow-unstable-dt"])
    err = capsys.readouterr().err
    assert code == 3, err
    assert err.startswith("sph: error:") and "diverged at step" in err and "Traceback" not in err


def test_the_readme_scripting_api_and_the_names_that_moved(tmp_path: Path) -> None:
    """sph.load_scene, sph.simulate, sph.make_state and sph.make_engine work as the README shows;
    the modules that moved into layers still answer at their old names, with a warning saying where."""
    import warnings

    scene = sph.load_scene(write_scene(tmp_path, TINY), {"scene.t_end": "0.001"})
    result = sph.simulate(scene, engine="fast")
    assert result.diagnostics["t"][-1] == pytest.approx(0.001, rel=0.2)
    state = sph.make_state(scene)
    ev = sph.make_engine("reference", scene).evaluate(state)
    assert ev.rho.shape == (state.n,)
    with pytest.warns(DeprecationWarning, match="sph.driver.engines"):
        old = sph.engines
    assert old.make_engine is sph.make_engine
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert sph.simulate is sph.driver.run.simulate  # the new names do not warn
    with pytest.raises(AttributeError):
        sph.no_such_name


@pytest.mark.parametrize("seed", range(5))
def test_the_hydrostatic_checks_line_is_polyfits(seed: int) -> None:
    # the closed-form least-squares line (about the means) against NumPy's SVD fit, to round-off,
    # on a pressure-like profile of 10^5 Pa over 1 m with noise
    from sph.driver.diagnostics import line_fit

    rng = np.random.default_rng(seed)
    y = rng.random(int(rng.integers(3, 3000)))
    p = 1e5 * (1 - y) + rng.normal(scale=10.0 ** rng.uniform(-3, 3), size=len(y))
    slope, intercept = line_fit(y, p)
    expected = np.polyfit(y, p, 1)
    assert slope == pytest.approx(expected[0], rel=1e-9, abs=1e-6) and intercept == pytest.approx(expected[1], rel=1e-12)


def test_the_hydrostatic_check_needs_two_layers_to_fit_a_line() -> None:
    # a column whose interior (one support from floor and surface) is a single layer: no line, no NaN
    from sph.core.state import State
    from sph.driver.diagnostics import hydrostatic_check

    scene = sph.load_scene(Path(__file__).resolve().parent.parent / "scenes" / "hydrostatic_2d.toml")
    dx, support = scene.discretisation.dx, scene.discretisation.support
    top = 2 * support + dx
    y = np.repeat([0.0, 0.5 * top, top], 4)
    x = np.column_stack([np.tile(np.arange(4) * dx, 3), y])
    state = State(x=x, v=np.zeros_like(x), m=np.ones(12), is_wall=np.zeros(12, bool), id=np.arange(12))
    assert hydrostatic_check(scene, state, 1000.0 * (top - y)) is None
    x[4:8, 1] += 0.1 * dx * np.arange(4)  # two heights inside: a line
    assert hydrostatic_check(scene, state, 1000.0 * (top - x[:, 1]))["slope_ratio"] > 0
