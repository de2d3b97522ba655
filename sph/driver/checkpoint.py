"""Checkpoints: everything a run needs to continue bit for bit, in one atomically written file.

``checkpoint.npz`` in the run folder holds the State (x, v, m, is_wall, id, a, t, step, and rho
with continuity density) in its current particle order, the engine's own cached data (the fast
engine's neighbour list is rebuilt from the positions it was built at, so a resumed run sums pairs
in the same order), and the driver's loop state (next output time, first dt, the diagnostics
recorded so far) as JSON. The scene as used is beside it in ``scene.json``, and ``run.json`` holds the run's id.

A checkpoint carries that id and a SHA-256 over all its arrays: ``sph run --resume`` takes it
only if it belongs to the folder's run and is whole, and checks every array (finite, lengths that
agree, ids a permutation) before an engine sees it.
"""

from __future__ import annotations

import hashlib
import json
import math
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sph.core.files import Array, InputError, parse_json, read_json, read_npz, text_item
from sph.core.scene import Scene, scene_table
from sph.core.schema import SceneError, build
from sph.core.state import State
from sph.driver.engines import ENGINES
from sph.driver.output import json_default, write_json, write_npz

CHECKPOINT = "checkpoint.npz"
SCENE = "scene.json"
RUN = "run.json"
ENGINE_PREFIX = "engine_"

LAYOUT = {
    "x": Array("real", ("N", "d")), "v": Array("real", ("N", "d")), "m": Array("real", ("N",)),
    "is_wall": Array("bool", ("N",)), "id": Array("int", ("N",)),
    "a": Array("real", ("N", "d"), optional=True),
    "rho": Array("real", ("N",), optional=True),
    "t": Array("real", ()), "step": Array("int", ()),
    "driver": Array("text", ()), "run_id": Array("text", ()), "checksum": Array("text", ()),
}
DRIVER_KEYS = {"engine": str, "next_output": float, "dt_first": (float, type(None)), "wall_time": float,
               "records": list}
TIMING_KEYS = ("engine_time", "first_steps")  # seconds, checked when present (older checkpoints lack them)


@dataclass
class Checkpoint:
    scene: Scene
    state: State
    engine_data: dict[str, np.ndarray]
    driver: dict


def write_scene(folder: Path, scene: Scene) -> None:
    """The scene as used (every default filled in), for --resume."""
    write_json(folder / SCENE, scene_table(scene))


def start_run(folder: Path, scene: Scene) -> None:
    """A new run folder's scene.json and run.json (the id its checkpoints carry)."""
    write_json(folder / RUN, {"run_id": uuid.uuid4().hex})
    write_scene(folder, scene)


def checksum(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 over every array's name, dtype, shape and bytes, in name order."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        digest.update(a.tobytes())
    return digest.hexdigest()


def run_id(folder: Path) -> str:
    table = read_json(folder / RUN, "run.json (the run's id)")
    if not isinstance(table.get("run_id"), str):
        raise InputError(folder / RUN, "has no run_id: not written by sph run", "run_id")
    return table["run_id"]


def save_checkpoint(folder: Path, state: State, engine_data: dict[str, np.ndarray], driver: dict) -> None:
    arrays = {**state.arrays(), "t": np.array(state.t), "step": np.array(state.step),
              "driver": np.array(json.dumps(driver, default=json_default)), "run_id": np.array(run_id(folder))}
    arrays.update({ENGINE_PREFIX + k: v for k, v in engine_data.items()})
    arrays["checksum"] = np.array(checksum(arrays))
    write_npz(folder / CHECKPOINT, **arrays)


def load_checkpoint(folder: str | Path) -> Checkpoint:
    """Read a run folder's scene and checkpoint, every item checked; InputError (exit status 2)
    naming the file and the item for anything missing, damaged or from another run."""
    folder = Path(folder)
    if not folder.is_dir():
        raise SceneError("--resume", f"{folder} is not a folder (give the run folder that `sph run` wrote)")
    scene_file, checkpoint_file = folder / SCENE, folder / CHECKPOINT
    for f in (scene_file, checkpoint_file):
        if not f.is_file():
            raise SceneError("--resume", f"{folder} has no {f.name}: not a run folder with a checkpoint "
                             f"(checkpoints are written every output.checkpoint_every steps and on Ctrl-C)")
    if not (folder / RUN).is_file():
        raise SceneError("--resume", f"{folder} has no {RUN}: its checkpoint cannot be tied to the run (a "
                         f"folder written before run ids existed, or a copied checkpoint); start the run again")
    try:
        scene = build(Scene, read_json(scene_file, "scene as used (scene.json)"))
    except InputError:
        raise
    except SceneError as e:
        raise InputError(scene_file, str(e)) from None
    arrays = read_npz(checkpoint_file, "checkpoint", LAYOUT, sizes={"d": scene.dim}, extra=ENGINE_PREFIX)
    stored = text_item(checkpoint_file, "checksum", arrays.pop("checksum"))
    if checksum(arrays) != stored:
        raise InputError(checkpoint_file, "its arrays do not match the checksum written with them "
                         "(the file was changed after it was written)", "checksum")
    if text_item(checkpoint_file, "run_id", arrays["run_id"]) != run_id(folder):
        raise InputError(checkpoint_file, f"belongs to another run than {folder} (its run id differs "
                         f"from {RUN}'s): copy a checkpoint only with its own run folder", "run_id")
    state = _state(checkpoint_file, arrays, scene)
    driver = _driver(checkpoint_file, arrays["driver"], state)
    engine_data = {k[len(ENGINE_PREFIX):]: v for k, v in arrays.items() if k.startswith(ENGINE_PREFIX)}
    return Checkpoint(scene, state, engine_data, driver)


def _state(path: Path, a: dict[str, np.ndarray], scene: Scene) -> State:
    n = len(a["m"])
    if n == 0:
        raise InputError(path, "holds no particles", "m")
    if not np.all(a["m"] > 0):
        raise InputError(path, "every mass must be > 0", "m")
    if not np.array_equal(np.sort(a["id"]), np.arange(n)):
        raise InputError(path, f"the ids are not 0..{n - 1}, each once", "id")
    t, step = float(a["t"]), int(a["step"])
    if not (0 <= t <= scene.scene.t_end * (1 + 1e-9)) or step < 0:
        raise InputError(path, f"time {t!r} s and step {step} are not those of a run to "
                         f"t_end = {scene.scene.t_end:g} s", "t")
    continuity = scene.discretisation.density == "continuity"
    if continuity != ("rho" in a):
        raise InputError(path, f"the scene uses {scene.discretisation.density} density, but the checkpoint "
                         f"{'lacks' if continuity else 'carries'} the evolved density", "rho")
    if continuity and not np.all(a["rho"] > 0):
        raise InputError(path, "every density must be > 0", "rho")
    return State(x=a["x"], v=a["v"], m=a["m"], is_wall=a["is_wall"], id=a["id"], t=t, step=step, a=a.get("a"),
                 rho=a.get("rho"))


def _driver(path: Path, text: np.ndarray, state: State) -> dict:
    driver = parse_json(text_item(path, "driver", text), path, "driver state", "driver")
    for key, kind in DRIVER_KEYS.items():
        value = driver.get(key)
        if isinstance(value, int) and not isinstance(value, bool) and kind is float:
            value = driver[key] = float(value)
        if not isinstance(value, kind) or (isinstance(value, float) and not math.isfinite(value)):
            raise InputError(path, f"driver state: {key} is missing or wrong ({value!r})", "driver")
    for key in TIMING_KEYS:
        value = driver.get(key, 0.0)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0):
            raise InputError(path, f"driver state: {key} is wrong ({value!r})", "driver")
    if driver["engine"] not in ENGINES:
        raise InputError(path, f"driver state: unknown engine {driver['engine']!r}", "driver")
    if not driver["records"] or not all(isinstance(r, dict) and isinstance(r.get("t"), (int, float))
                                        for r in driver["records"]):
        raise InputError(path, "driver state: the diagnostics recorded so far are damaged", "driver")
    return driver
