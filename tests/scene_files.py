"""Test helper: write scene tables as TOML files (shared by test_scene.py and test_cli.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

# A tiny 2-D column: fluid block 10 x 6 at dx = 0.1 in a container open at the top.
TINY = {
    "scene": {"name": "tiny", "dimension": 2, "t_end": 0.002},
    "discretisation": {"dx": 0.1},
    "domain": {"lower": [-0.4, -0.4], "upper": [1.4, 1.4]},
    "fluid": {"rho0": 1000.0, "block": [{"lower": [0.0, 0.0], "upper": [1.0, 0.6]}]},
    "walls": {"container": {"lower": [0.0, 0.0], "upper": [1.0, 1.0], "open": ["+y"]}},
    "effects": {"gravity": {"g": [0.0, -9.81]}, "pressure": {"c0": 20.0}},
}


def toml_value(value: object) -> str:
    """A Python value as TOML text (tables inline), enough for the scenes of these tests."""
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {toml_value(v)}" for k, v in value.items()) + " }"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, (int, float)):
        return repr(value)
    return json.dumps(value)


def write_scene(folder: Path, scene: dict | str, name: str = "scene.toml") -> Path:
    """Write a scene (a dict, or TOML text as is) to folder/name and return its path."""
    path = folder / name
    text = scene if isinstance(scene, str) else "".join(f"{json.dumps(k)} = {toml_value(v)}\n"
                                                        for k, v in scene.items())
    path.write_text(text)
    return path
