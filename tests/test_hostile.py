"""Tests that attack: corrupted files, drawn option values, Ctrl-C at random moments.

The rule under test: a user's input never produces a traceback or a crash. A structural corruption
(truncated, resized, retyped, a key dropped, a checkpoint from another run) is refused with a
SceneError naming the file (exit status 2 at the CLI); a corruption that the reader accepts must
have changed nothing that is read (e.g. a zip timestamp). The default profile draws a few dozen
cases per attack and stays under a minute; ``-m slow`` draws many more.
"""

from __future__ import annotations

import io
import json
import math
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scene_files import TINY, write_scene
from sph.core.files import InputError
from sph.core.scene import load_scene
from sph.core.schema import SceneError
from sph.core.state import read_particles
from sph.driver.checkpoint import CHECKPOINT, RUN, SCENE, checksum, load_checkpoint
from sph.driver.run import simulate

ROOT = Path(__file__).resolve().parent.parent
QUICK = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
LONG = settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


# ---- corruptions of an .npz ----------------------------------------------------------------------

def arrays_of(data: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


BAD_DTYPES = ("complex128", "<U8", "bool", "object")
OPTIONAL = ("a",)  # a checkpoint of an integrator that keeps no acceleration has none


@st.composite
def structural(draw, good: bytes, keys: tuple[str, ...], reseal=None):
    """A corruption that must be refused: truncate, resize an array, retype one, drop one.
    ``reseal`` (for checkpoints) recomputes the checksum, so that the deeper checks are reached."""
    kind = draw(st.sampled_from(("truncate", "resize", "retype", "drop")))
    if kind == "truncate":
        return kind, good[:draw(st.integers(0, len(good) - 1))]
    arrays = arrays_of(good)
    key = draw(st.sampled_from(keys))
    if kind == "resize":
        a = arrays[key]
        if a.ndim == 0:
            arrays[key] = np.stack([a, a])
        else:
            new = draw(st.integers(0, 2 * len(a)).filter(lambda k: k != len(a)))
            arrays[key] = np.resize(a, (new,) + a.shape[1:])
    elif kind == "retype":
        a = arrays[key]  # same shape, another kind of dtype (a text cannot become complex: zeros)
        dtype = draw(st.sampled_from([d for d in BAD_DTYPES if np.dtype(d).kind != a.dtype.kind]))
        arrays[key] = np.array(a.tolist(), dtype=object) if dtype == "object" else np.zeros(a.shape, dtype)
    else:
        del arrays[draw(st.sampled_from([k for k in keys if k not in OPTIONAL]))]
    if reseal is not None:
        arrays = reseal(arrays)
    return kind, npz_bytes(arrays)  # an object array is pickled, which the readers must refuse


@st.composite
def flipped(draw, good: bytes):
    """Some bytes of the file changed."""
    data = bytearray(good)
    for _ in range(draw(st.integers(1, 4))):
        data[draw(st.integers(0, len(data) - 1))] ^= draw(st.integers(1, 255))
    return bytes(data)


def same_arrays(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


# ---- particle files ------------------------------------------------------------------------------

XY = np.stack(np.meshgrid(0.25 + 0.1 * np.arange(5), 0.25 + 0.1 * np.arange(4)), -1).reshape(-1, 2)
PARTICLES = {"x": XY, "v": np.zeros_like(XY), "m": np.full(len(XY), 10.0)}
GOOD_PARTICLES = npz_bytes(PARTICLES)


@pytest.fixture
def particle_scene(tmp_path):
    table = {**TINY, "fluid": {"rho0": 1000.0, "particles": "p.npz"}, "walls": None}
    table = {k: v for k, v in table.items() if v is not None}
    return load_scene(write_scene(tmp_path, table)), tmp_path / "p.npz"


def check_particles(scene, path: Path, data: bytes, must_refuse: bool) -> None:
    path.write_bytes(data)
    try:
        x, v, m = read_particles(scene)
    except SceneError as e:
        assert str(path) in str(e) and "\n" not in str(e)
        return
    assert not must_refuse, "a structurally corrupt particle file was accepted"
    assert np.array_equal(x, XY) and np.array_equal(m, PARTICLES["m"]), "a damaged particle file was read as data"


@QUICK
@given(data=st.data())
def test_corrupt_particle_files_are_refused(particle_scene, data):
    scene, path = particle_scene
    _, bad = data.draw(structural(GOOD_PARTICLES, ("x", "v", "m")))
    check_particles(scene, path, bad, must_refuse=True)
    check_particles(scene, path, data.draw(flipped(GOOD_PARTICLES)), must_refuse=False)


@pytest.mark.slow
@LONG
@given(data=st.data())
def test_corrupt_particle_files_are_refused_long(particle_scene, data):
    test_corrupt_particle_files_are_refused.hypothesis.inner_test(particle_scene, data)


def test_a_hostile_npy_header_is_refused_before_allocating(particle_scene):
    """A header that claims 2e14 values (1.6 PB) is refused from the header and the member's size,
    never by trying to allocate it."""
    scene, path = particle_scene
    header = b"'shape': (20, 2), }"
    huge = b"'shape': (100000000000000, 2), }"
    assert GOOD_PARTICLES.count(header) == 2  # x and v
    start = GOOD_PARTICLES.index(header)
    end = GOOD_PARTICLES.index(b"\n", start)  # the header's padding (spaces) up to its newline
    padding = end - start - len(header)
    assert padding > len(huge) - len(header)
    patched = GOOD_PARTICLES[:start] + huge + b" " * (padding - len(huge) + len(header)) + GOOD_PARTICLES[end:]
    assert len(patched) == len(GOOD_PARTICLES)
    check_particles(scene, path, patched, must_refuse=True)


# ---- checkpoints ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    scene = load_scene(write_scene(tmp_path_factory.mktemp("scene"), {**TINY, "time": {"dt": 0.0005},
                                                                      "output": {"checkpoint_every": 2}}))
    result = simulate(scene, engine="reference", out=tmp_path_factory.mktemp("runs"))
    return result.folder


def reseal(arrays: dict) -> dict:
    """The checkpoint's checksum recomputed over the changed arrays (an adversary who knows it)."""
    body = {k: v for k, v in arrays.items() if k != "checksum"}
    if any(a.dtype == object for a in body.values()):
        return arrays
    return {**body, "checksum": np.array(checksum(body))}


def check_checkpoint(folder: Path, data: bytes, good: dict, must_refuse: bool) -> None:
    (folder / CHECKPOINT).write_bytes(data)
    try:
        cp = load_checkpoint(folder)
    except SceneError as e:
        assert "\n" not in str(e) and (CHECKPOINT in str(e) or SCENE in str(e) or RUN in str(e)), str(e)
        return
    assert not must_refuse, "a structurally corrupt checkpoint was accepted"
    assert np.array_equal(cp.state.x, good["x"]) and cp.state.step == int(good["step"])


def copy_of(folder: Path) -> Path:
    target = Path(tempfile.mkdtemp()) / "run"
    shutil.copytree(folder, target)
    return target


@QUICK
@given(data=st.data())
def test_corrupt_checkpoints_are_refused(run_folder, data):
    folder = copy_of(run_folder)
    try:
        good_bytes = (folder / CHECKPOINT).read_bytes()
        good = arrays_of(good_bytes)
        keys = tuple(k for k in good if k != "checksum")  # "a" may be dropped (optional), not resized
        _, bad = data.draw(structural(good_bytes, keys, reseal=reseal if data.draw(st.booleans()) else None))
        check_checkpoint(folder, bad, good, must_refuse=True)
        check_checkpoint(folder, data.draw(flipped(good_bytes)), good, must_refuse=False)
    finally:
        shutil.rmtree(folder.parent)


@pytest.mark.slow
@LONG
@given(data=st.data())
def test_corrupt_checkpoints_are_refused_long(run_folder, data):
    test_corrupt_checkpoints_are_refused.hypothesis.inner_test(run_folder, data)


@pytest.mark.parametrize("change, fragment", [
    (lambda a: {**a, "id": np.zeros_like(a["id"])}, "ids"),
    (lambda a: {**a, "x": np.where(np.arange(len(a["x"]))[:, None] == 3, np.nan, a["x"])}, "not finite"),
    (lambda a: {**a, "t": np.array(1e9)}, "t_end"),
    (lambda a: {**a, "driver": np.array("[1, 2]")}, "driver"),
    (lambda a: {**a, "driver": np.array(json.dumps({**json.loads(str(a["driver"])), "engine": "gpu"}))}, "engine"),
    (lambda a: {**a, "driver": np.array(json.dumps({**json.loads(str(a["driver"])), "engine_time": "x"}))},
     "engine_time"),
    (lambda a: {**a, "driver": np.array(json.dumps({**json.loads(str(a["driver"])), "first_steps": -1.0}))},
     "first_steps"),
    (lambda a: {**a, "m": -a["m"]}, "mass"),
    (lambda a: {**a, "engine_extra": a["x"][:3]}, "engine_extra"),
])
def test_resealed_nonsense_is_refused_by_the_item_checks(run_folder, change, fragment):
    folder = copy_of(run_folder)
    try:
        good = arrays_of((folder / CHECKPOINT).read_bytes())
        bad = reseal(change(good))
        with pytest.raises(InputError, match=fragment):
            (folder / CHECKPOINT).write_bytes(npz_bytes(bad))
            load_checkpoint(folder)
        (folder / CHECKPOINT).write_bytes(npz_bytes(change(good)))  # without the new checksum
        with pytest.raises(InputError):
            load_checkpoint(folder)
    finally:
        shutil.rmtree(folder.parent)


def test_a_checkpoint_from_another_run_is_refused(run_folder, tmp_path):
    other = copy_of(run_folder)
    try:
        (other / RUN).write_text(json.dumps({"run_id": "0" * 32}))
        with pytest.raises(InputError, match="another run"):
            load_checkpoint(other)
    finally:
        shutil.rmtree(other.parent)


@QUICK
@given(data=st.data())
def test_corrupt_scene_json_is_refused(run_folder, data):
    folder = copy_of(run_folder)
    try:
        text = (folder / SCENE).read_bytes()
        (folder / SCENE).write_bytes(data.draw(st.one_of(flipped(text), st.builds(lambda k: text[:k],
                                                                                 st.integers(0, len(text) - 1)))))
        try:
            load_checkpoint(folder)
        except SceneError as e:
            assert SCENE in str(e) and "\n" not in str(e)
    finally:
        shutil.rmtree(folder.parent)


# ---- scene files ---------------------------------------------------------------------------------

SHIPPED = sorted((ROOT / "scenes").glob("*.toml"))


@QUICK
@given(data=st.data())
def test_corrupt_scene_files_give_scene_errors_only(tmp_path, data):
    from sph.driver.engines import make_engine
    from sph.driver.preflight import preflight

    text = data.draw(st.sampled_from(SHIPPED)).read_bytes()
    path = tmp_path / "scene.toml"
    path.write_bytes(data.draw(st.one_of(flipped(text), st.builds(lambda k: text[:k], st.integers(0, len(text))))))
    try:
        scene = load_scene(path)
        preflight(scene, make_engine("fast", scene), steps=True)
    except SceneError as e:
        assert "\n" not in str(e)


# ---- options -------------------------------------------------------------------------------------

NUMBERS = st.one_of(st.sampled_from(["nan", "inf", "-inf", "-2", "0", "-0.5", "1e400", "x", "", "1.5", "3",
                                     "1e9", "1e10", "100", "99", "2"]),
                    st.integers(-10, 10**6).map(str), st.floats(allow_nan=True).map(repr))
OPTIONS = {  # command -> (positional arguments, option -> the check a parsed value passes)
    "bench": ([], {"--sizes": lambda v: all(100 <= n <= 1e9 for n in v), "--threads": lambda v: 1 <= v,
                   "--steps": lambda v: v >= 1}),
    "crosscheck": (["scenes/hydrostatic_2d.toml"], {"--steps": lambda v: v >= 1}),
    "explain": (["scenes/hydrostatic_2d.toml"], {"--particles": lambda v: v >= 1, "--step": lambda v: v >= 0,
                                                  "--particle": lambda v: v >= 0}),
    "converge": (["hydrostatic"], {"--resolutions": lambda v: all(0 < x < math.inf for x in v),
                                   "--h-over-dx": lambda v: all(0 < x < math.inf for x in v),
                                   "--workers": lambda v: v >= 1}),
    "cost": (["hydrostatic"], {"--budget": lambda v: 0 < v < math.inf, "--cfl": lambda v: all(0 < x <= 1 for x in v),
                               "--q-max": lambda v: all(0 < x < math.inf for x in v),
                               "--workers": lambda v: v >= 1}),
}


@QUICK
@given(command=st.sampled_from(sorted(OPTIONS)), data=st.data())
def test_drawn_option_values_are_refused_in_one_line_or_valid(capsys, command, data):
    from sph.cli import parser

    positional, checks = OPTIONS[command]
    option = data.draw(st.sampled_from(sorted(checks)))
    value = data.draw(NUMBERS)
    try:
        args = parser().parse_args([command, *positional, option, value])
    except SystemExit as e:
        lines = capsys.readouterr().err.strip().splitlines()
        assert e.code == 2 and len(lines) == 1 and option in lines[0], lines
        return
    parsed = getattr(args, option.lstrip("-").replace("-", "_"))
    assert checks[option](parsed), f"{command} {option} {value!r} was accepted as {parsed!r}"


# ---- signals -------------------------------------------------------------------------------------

def sph_command() -> list[str]:
    exe = shutil.which("sph")
    return [exe] if exe else [sys.executable, "-m", "sph.entry"]


def interrupt_run(tmp: Path, delay: float) -> None:
    scene = write_scene(tmp, {**TINY, "scene": {**TINY["scene"], "t_end": 0.3}})
    out = tmp / "out"
    proc = subprocess.Popen([*sph_command(), "run", str(scene), "--out", str(out), "--quiet",
                             "--engine", "reference"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=tmp)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 1 and "init_import_site" in err:
        # the signal came while CPython itself was importing `site`, before a line of ours ran: CPython
        # reports "Fatal Python error: init_import_site" and exits 1; no program can catch that
        return
    # -SIGINT: the signal came before Python's own handler was up (interpreter start): the process
    # ends as the default disposition says, silently, and the shell shows 130 for it as well
    assert proc.returncode in (0, 130, -signal.SIGINT), err
    assert "Traceback" not in err, err
    assert len(err.strip().splitlines()) <= 1, err
    folders = [p for p in out.iterdir()] if out.exists() else []
    assert len(folders) <= 1
    for folder in folders:  # a folder left behind says how the run ended and can be resumed
        metrics = json.loads((folder / "metrics.json").read_text())
        assert metrics["summary"]["status"] in ("interrupted", "complete")
        assert (folder / CHECKPOINT).is_file() and (folder / "report.md").is_file()
        if proc.returncode == 130:
            assert str(folder) in err and "--resume" in err


@settings(max_examples=4, deadline=None)
@given(delay=st.floats(0.0, 4.0))
def test_ctrl_c_at_any_moment_ends_cleanly(delay):
    with tempfile.TemporaryDirectory() as tmp:
        interrupt_run(Path(tmp), delay)


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(delay=st.floats(0.0, 6.0))
def test_ctrl_c_at_any_moment_ends_cleanly_long(delay):
    with tempfile.TemporaryDirectory() as tmp:
        interrupt_run(Path(tmp), delay)


# ---- the committed baselines ---------------------------------------------------------------------

@pytest.mark.parametrize("bad, item", [
    ('[quick.momentum."made_up"]\nvalue = "small"\n', "quick.momentum.made_up"),
    ('[quick.momentum."made_up"]\nrtol = 0.1\n', "quick.momentum.made_up"),
    ('[quick.momentum."made_up"]\nvalue = nan\n', "quick.momentum.made_up"),
    ('[quick.momentum."made_up"]\nvalue = 1.0\nrtol = -1.0\n', "quick.momentum.made_up"),
    ('[nightly.momentum."made_up"]\nvalue = 1.0\n', "nightly.momentum.made_up"),
    ('[quick]\nnot_a_case = 3\n', "quick.not_a_case"),
    ('[quick.momentum\n', ""),
])
def test_a_damaged_baselines_file_is_refused_naming_the_entry(tmp_path, bad, item):
    from sph.verification.verify import BASELINES, load_baselines

    path = tmp_path / "baselines.toml"
    path.write_text(bad + "\n" + BASELINES.read_text())
    with pytest.raises(InputError) as info:
        load_baselines(path)
    assert str(path) in str(info.value) and item in str(info.value)


@pytest.mark.parametrize("offset, flip", [(10, 99), (8, 1), (10, 12), (10, 14)],
                         ids=["unknown compression", "encrypted flag", "bzip2", "lzma"])
def test_flipped_zip_directory_fields_are_refused(particle_scene, offset, flip):
    """Found by the long profile: a flipped compression method or "encrypted" flag in the zip's
    central directory made zipfile raise NotImplementedError or RuntimeError, which escaped."""
    scene, path = particle_scene
    data = bytearray(GOOD_PARTICLES)
    data[data.index(b"PK\x01\x02") + offset] ^= flip
    check_particles(scene, path, bytes(data), must_refuse=True)
