"""``sph animate``: a GIF of a run folder's snapshots, one frame each; bad input is one line, status 2.

Two tiny runs on the fast engine (tests/scene_files.py's 2-D column, and a 3-D one) are made once
per module; the tests animate them and read the GIFs back with Pillow.
"""

from __future__ import annotations

import copy
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scene_files import TINY, write_scene

import sph
from sph.cli import main
from sph.core.schema import SceneError
from sph.driver import animate as anim

# The 2-D column starts at p = 0 and settles under gravity: pressure and velocity change frame to
# frame. Seven outputs (t = 0, 0.01, ..., 0.06 s); vtu too, for the test of a folder without npz.
TINY_2D = {**copy.deepcopy(TINY), "output": {"every": 0.01, "formats": ["npz", "vtu"]}}
TINY_2D["scene"] = {**TINY["scene"], "t_end": 0.06}
# A 3-D column of 4 x 4 x 3 fluid particles in a box open at the top; three outputs.
TINY_3D = {
    "scene": {"name": "tiny_3d", "dimension": 3, "t_end": 0.02},
    "discretisation": {"dx": 0.1},
    "domain": {"lower": [-0.4, -0.4, -0.4], "upper": [0.8, 0.8, 1.0]},
    "fluid": {"rho0": 1000.0, "block": [{"lower": [0.0, 0.0, 0.0], "upper": [0.4, 0.4, 0.3]}]},
    "walls": {"container": {"lower": [0.0, 0.0, 0.0], "upper": [0.4, 0.4, 0.6], "open": ["+z"]}},
    "effects": {"gravity": {"g": [0.0, 0.0, -9.81]}, "pressure": {"c0": 20.0}},
    "output": {"every": 0.01},
}


def make_run(folder: Path, table: dict) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    scene = sph.load_scene(write_scene(folder, table))
    return sph.simulate(scene, engine="fast", out=folder / "runs", progress=False).folder


@pytest.fixture(scope="module")
def run2d(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory.mktemp("animate2d"), TINY_2D)


@pytest.fixture(scope="module")
def run3d(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory.mktemp("animate3d"), TINY_3D)


def snapshots(run: Path) -> list[Path]:
    return sorted((run / "snapshots").glob("0*.npz"))


def frames(gif: Path) -> list[np.ndarray]:
    """Every frame of a GIF as an RGB array."""
    with Image.open(gif) as im:
        out = []
        for k in range(im.n_frames):
            im.seek(k)
            out.append(np.asarray(im.convert("RGB"), dtype=float))
        return out


def assert_bad_input(capsys, code: int, *fragments: str) -> str:
    """Status 2 and exactly one line on stderr holding every fragment; no traceback."""
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, captured.err
    assert len(lines) == 1, captured.err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    assert "Traceback" not in captured.err + captured.out
    return lines[0]


def run_cli(argv: list[str]) -> int:
    """sph.cli.main, with argparse's refusals (SystemExit) as their exit status."""
    try:
        return main(argv)
    except SystemExit as e:
        return int(e.code)


# ---- good input -------------------------------------------------------------------------------

def test_a_gif_with_one_frame_per_snapshot_that_changes_over_time(run2d: Path, capsys) -> None:
    assert run_cli(["animate", str(run2d), "--quiet"]) == 0
    gif = run2d / "animation.gif"
    assert f"animation: {gif}" in capsys.readouterr().out
    pictures = frames(gif)
    assert len(snapshots(run2d)) == 7 and len(pictures) == 7
    top = 80  # pixels: the title (the time) is above; compare only the particles and the axes
    change = np.abs(pictures[-1][top:] - pictures[0][top:]).mean(axis=2)
    assert np.count_nonzero(change > 30) > 200, "the particles look the same at the first and last output"


def test_every_k_th_snapshot_and_the_output_name(run2d: Path, tmp_path: Path) -> None:
    out = anim.animate(run2d, field="speed", out=tmp_path / "speed.gif", every=3, progress=False)
    assert out == tmp_path / "speed.gif"
    assert Image.open(out).n_frames == 3  # outputs 0, 3, 6 of 7
    assert [p.name for p in anim.load_movie(run2d, every=3).paths] == ["00000.npz", "00003.npz", "00006.npz"]


def test_the_failed_state_of_a_diverged_run_is_not_a_frame(run2d: Path, tmp_path: Path) -> None:
    """snapshots/diverged.npz (x and v of the state the watchdog refused) is not an output."""
    copy_ = tmp_path / "diverged"
    shutil.copytree(run2d, copy_)
    np.savez(copy_ / "snapshots" / "diverged.npz", x=np.zeros((3, 2)), v=np.zeros((3, 2)))
    assert len(anim.load_movie(copy_).paths) == 7


def test_colour_limits_are_the_percentiles_over_all_frames(run2d: Path) -> None:
    loaded = [np.load(p) for p in snapshots(run2d)]
    p = np.concatenate([z["p"][~z["is_wall"]] for z in loaded])
    assert anim.load_movie(run2d, "p").limits == pytest.approx(tuple(np.percentile(p, [1, 99])))
    vy = np.concatenate([z["v"][~z["is_wall"], 1] for z in loaded])
    edge = np.abs(np.percentile(vy, [1, 99])).max()
    assert edge > 0 and anim.load_movie(run2d, "vy").limits == pytest.approx((-edge, edge))


def test_3d_default_slice_through_the_middle_of_the_fluid(run3d: Path, tmp_path: Path) -> None:
    movie = anim.load_movie(run3d)
    view = movie.view
    h = 1.3 * 0.1
    assert (view.cut, view.axes, view.half) == (1, (0, 2), pytest.approx(h))  # normal y; x across, z up
    assert view.at == pytest.approx(0.2)  # fluid particles at y = 0.05 ... 0.35
    frame = movie.frame(movie.paths[0])
    x = np.load(movie.paths[0])["x"]
    assert 0 < len(frame.xy) < len(x)
    assert len(frame.xy) == np.count_nonzero(np.abs(x[:, 1] - 0.2) <= h)
    out = anim.animate(run3d, out=tmp_path / "slice.gif", progress=False)
    assert Image.open(out).n_frames == 3


@pytest.mark.parametrize("option", [["--slice", "x=0.15"], ["--project", "z"], ["--project", "y"]])
def test_3d_slice_and_projection(run3d: Path, tmp_path: Path, option: list[str], capsys) -> None:
    out = tmp_path / "view.gif"
    assert run_cli(["animate", str(run3d), *option, "--field", "vz", "--out", str(out), "--quiet"]) == 0
    assert Image.open(out).n_frames == 3
    movie = anim.load_movie(run3d, slice_at=option[1] if option[0] == "--slice" else None,
                            project=option[1] if option[0] == "--project" else None)
    n = len(np.load(movie.paths[0])["x"])
    shown = len(movie.frame(movie.paths[0]).xy)
    assert shown < n if option[0] == "--slice" else shown == n


def test_the_strip_and_the_animation_draw_with_the_same_function(run2d: Path) -> None:
    """draw_frame replaces the particles of the previous frame rather than adding to them."""
    plt = anim.pyplot()
    movie = anim.load_movie(run2d)
    fig, ax = plt.subplots()
    try:
        for path in movie.paths[:3]:
            anim.draw_frame(ax, movie, movie.frame(path))
        assert len(ax.collections) == 2  # walls and fluid of the last frame only
        t = float(np.load(movie.paths[2])["t"])
        assert f"t = {t:.3f} s" in ax.get_title() and "tiny" in ax.get_title()
        assert ax.get_aspect() == 1.0
    finally:
        plt.close(fig)


# ---- bad input: status 2, one line, nothing written -------------------------------------------

def damaged_copy(run: Path, tmp_path: Path) -> Path:
    copy_ = tmp_path / "damaged"
    shutil.copytree(run, copy_)
    snap = copy_ / "snapshots" / "00003.npz"
    data = bytearray(snap.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 16] = bytes(b ^ 0xFF for b in data[middle:middle + 16])  # flipped bits
    snap.write_bytes(bytes(data))
    return copy_


def npz_removed(run: Path, tmp_path: Path) -> Path:
    copy_ = tmp_path / "vtu_only"
    shutil.copytree(run, copy_)
    for p in (copy_ / "snapshots").glob("*.npz"):
        p.unlink()
    return copy_


@pytest.mark.parametrize("case, fragments", [
    ("missing", ["RUN_DIR", "is not a folder"]),
    ("not a run folder", ["no scene.json", "not a run folder"]),
    ("vtu only", ["holds only", "vtu files", "needs the .npz snapshots"]),
    ("damaged", ["00003.npz", "damaged"]),
    ("unknown field", ["--field", "'sped'", "did you mean 'speed'", "p, rho, speed, vx, vy"]),
    ("vz in 2-D", ["--field", "'vz'", "2-D run has no velocity along z"]),
    ("every 0", ["--every", "must be >= 1"]),
    ("slice in 2-D", ["--slice", "3-D runs"]),
    ("project in 2-D", ["--project", "3-D runs"]),
    ("slice outside", ["--slice", "y = 5 m is outside the domain", "-0.4 to 0.8"]),
    ("slice without fluid", ["--slice", "no fluid particle", "z = 0.9"]),
    ("slice syntax", ["--slice", "AXIS=VALUE"]),
    ("slice axis", ["--slice", "unknown axis 'w'"]),
    ("not a gif", ["--out", ".gif", ".mp4"]),
    ("mp4 without ffmpeg", ["--out", "ffmpeg", "not on PATH", ".gif"]),
])
def test_bad_input_is_one_line_and_status_2(case: str, fragments: list[str], run2d: Path, run3d: Path,
                                            tmp_path: Path, capsys, monkeypatch) -> None:
    from matplotlib.animation import FFMpegWriter  # only this test needs it
    monkeypatch.setattr(FFMpegWriter, "isAvailable", classmethod(lambda cls: False))
    argv = {
        "missing": [str(tmp_path / "nowhere")],
        "not a run folder": [str(tmp_path)],
        "vtu only": [str(npz_removed(run2d, tmp_path))],
        "damaged": [str(damaged_copy(run2d, tmp_path))],
        "unknown field": [str(run2d), "--field", "sped"],
        "vz in 2-D": [str(run2d), "--field", "vz"],
        "every 0": [str(run2d), "--every", "0"],
        "slice in 2-D": [str(run2d), "--slice", "y=0.5"],
        "project in 2-D": [str(run2d), "--project", "y"],
        "slice outside": [str(run3d), "--slice", "y=5"],
        "slice without fluid": [str(run3d), "--slice", "z=0.9"],
        "slice syntax": [str(run3d), "--slice", "y:0.2"],
        "slice axis": [str(run3d), "--slice", "w=0.2"],
        "not a gif": [str(run2d), "--out", str(tmp_path / "a.png")],
        "mp4 without ffmpeg": [str(run2d), "--out", str(tmp_path / "a.mp4")],
    }[case]
    before = {p for p in tmp_path.rglob("*") if p.suffix in (".gif", ".mp4")}
    assert_bad_input(capsys, run_cli(["animate", *argv, "--out", str(tmp_path / "x.gif")]
                                     if "--out" not in argv else ["animate", *argv]), *fragments)
    after = {p for p in tmp_path.rglob("*") if p.suffix in (".gif", ".mp4")}
    assert after == before and not any(p.name.startswith(".") for p in after)
    assert not (run2d / "snapshots" / "animation.gif").exists()


def test_the_python_api_refuses_bad_options(run2d: Path) -> None:
    with pytest.raises(SceneError, match="--every"):
        anim.animate(run2d, every=0, progress=False)
    with pytest.raises(SceneError, match="--fps"):
        anim.animate(run2d, fps=0.0, progress=False)


def test_the_snapshot_layout_is_what_a_run_writes():
    """animate reads snapshots through SNAPSHOT_LAYOUT, declared beside Snapshot.arrays, their writer."""
    from sph.driver.result import SNAPSHOT_LAYOUT, Snapshot

    n = 3
    snap = Snapshot(t=0.0, step=0, id=np.arange(n), x=np.zeros((n, 2)), v=np.zeros((n, 2)), m=np.ones(n),
                    rho=np.ones(n), p=np.zeros(n), is_wall=np.zeros(n, bool))
    assert set(snap.arrays()) == set(SNAPSHOT_LAYOUT)
