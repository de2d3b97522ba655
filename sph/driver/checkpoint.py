"""Checkpoints: everything a run needs to continue bit for bit, in one atomically written file.

``checkpoint.npz`` in the run folder holds the State (x, v, m, is_wall, id, a, t, step) in its
current particle order, the engine's own cached data (the fast engine's neighbour list is rebuilt
from the positions it was built at, so a resumed run sums pairs in the same order), and the
driver's loop state (next output time, first dt, the diagnostics recorded so far) as JSON.
The scene as used is beside it in ``scene.json``. ``sph run --resume RUN_DIR`` reads both.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sph.core.scene import Scene, scene_table
from sph.core.schema import SceneError, build
from sph.core.state import State
from sph.driver.output import json_default, write_json, write_npz

CHECKPOINT = "checkpoint.npz"
SCENE = "scene.json"
ENGINE_PREFIX = "engine_"


@dataclass
class Checkpoint:
    scene: Scene
    state: State
    engine_data: dict[str, np.ndarray]
    driver: dict


def write_scene(folder: Path, scene: Scene) -> None:
    """The scene as used (every default filled in), for --resume."""
    write_json(folder / SCENE, scene_table(scene))


def save_checkpoint(folder: Path, state: State, engine_data: dict[str, np.ndarray], driver: dict) -> None:
    arrays = {"x": state.x, "v": state.v, "m": state.m, "is_wall": state.is_wall, "id": state.id,
              "t": np.array(state.t), "step": np.array(state.step),
              "driver": np.array(json.dumps(driver, default=json_default))}
    if state.a is not None:
        arrays["a"] = state.a
    arrays.update({ENGINE_PREFIX + k: v for k, v in engine_data.items()})
    write_npz(folder / CHECKPOINT, **arrays)


def load_checkpoint(folder: str | Path) -> Checkpoint:
    """Read a run folder's scene and checkpoint; SceneError (exit status 2) if either is missing."""
    folder = Path(folder)
    scene_file, checkpoint_file = folder / SCENE, folder / CHECKPOINT
    for f in (scene_file, checkpoint_file):
        if not f.is_file():
            raise SceneError("--resume", f"{folder} has no {f.name}: not a run folder with a checkpoint "
                             f"(checkpoints are written every output.checkpoint_every steps and on Ctrl-C)")
    scene = build(Scene, json.loads(scene_file.read_text()))
    with np.load(checkpoint_file) as data:
        state = State(x=data["x"], v=data["v"], m=data["m"], is_wall=data["is_wall"], id=data["id"],
                      t=float(data["t"]), step=int(data["step"]), a=data["a"] if "a" in data else None)
        engine_data = {k[len(ENGINE_PREFIX):]: data[k] for k in data.files if k.startswith(ENGINE_PREFIX)}
        driver = json.loads(str(data["driver"]))
    return Checkpoint(scene, state, engine_data, driver)
