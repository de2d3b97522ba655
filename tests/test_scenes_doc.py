"""docs/scenes.md, the reference of every scene key: generated from the specs in sph/core/scene.py
(sph/core/scene_doc.py), and it names every key of the schema and of the shipped scenes."""

from __future__ import annotations

import dataclasses
import re
import tomllib
import typing
from pathlib import Path

import pytest

import sph.core.scene
from sph.core import registry
from sph.core.scene_doc import scene_reference
from sph.core.scene import Scene
from sph.core.schema import spec

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "scenes.md"
SCENES = sorted((ROOT / "scenes").glob("*.toml"))


def rows(text: str) -> dict[str, list[str]]:
    """The key rows of the doc's tables: {key: [type, unit, default, allowed, meaning]}."""
    out = {}
    for line in text.splitlines():
        if line.startswith("| `"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            assert len(cells) == 6, line
            out[cells[0].strip("`")] = cells[1:]
    return out


def toml_keys(table: dict, path: str = "") -> list[str]:
    """Every key of a TOML table, tables within included, as the doc writes them (fluid.block[].lower)."""
    out = []
    for key, value in table.items():
        where = f"{path}.{key}" if path else key
        out.append(where)
        if isinstance(value, dict):
            out += toml_keys(value, where)
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for item in value:
                out += toml_keys(item, f"{where}[]")
    return out


def schema_keys(cls: type, path: str = "") -> list[tuple[str, typing.Any]]:
    """(key, annotated type) of every public field of the Scene tree, walked apart from the generator."""
    out = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.metadata.get("internal"):
            continue
        key, tp = f"{path}.{f.name}" if path else f.name, hints[f.name]
        out.append((key, tp))
        for arg in (tp, *typing.get_args(tp)):
            if dataclasses.is_dataclass(arg):
                out += schema_keys(arg, key + "[]" if typing.get_origin(tp) is tuple else key)
    return out


def test_doc_is_what_the_generator_makes_now() -> None:
    assert DOC.read_text() == scene_reference(), \
        "docs/scenes.md is out of date with the scene specs: run `python3 docs/make_scenes_doc.py`"


def test_doc_explains_the_overrides() -> None:
    intro = DOC.read_text().split("\n## ")[0]
    for text in ("--set KEY=VALUE", "--set 'effects.viscosity={model=\"laplacian\", mu=1e-3}'", "--unset KEY"):
        assert text in intro


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_every_key_of_a_shipped_scene_is_documented(path: Path) -> None:
    documented = rows(DOC.read_text())
    keys = toml_keys(tomllib.loads(path.read_text()))
    assert "fluid.block[].lower" in keys  # the walk reaches into arrays of tables
    assert [k for k in keys if k not in documented] == []


def test_every_public_field_of_the_schema_is_documented() -> None:
    documented = rows(DOC.read_text())
    keys = schema_keys(Scene)
    assert len(keys) > 50 and "walls.container.open" in dict(keys)
    assert sorted(documented) == sorted(k for k, _ in keys)  # nothing missing, nothing internal
    for key, tp in keys:
        kind, unit, default, _, meaning = documented[key]
        assert meaning and default, f"{key} has no meaning or default in docs/scenes.md"
        if "number" in kind:
            assert unit, f"{key} is a number without a unit"
    assert "source" not in documented


def test_grid_keys_and_the_vti_format_are_documented() -> None:
    text = DOC.read_text()
    documented = rows(text)
    assert "## `[output.grid]`" in text
    for f in dataclasses.fields(sph.core.scene.Grid):
        assert f"output.grid.{f.name}" in documented
    assert documented["output.grid.spacing"][1] == "m"
    assert '`"vti"`' in documented["output.formats"][3]


def test_methods_of_the_registry_are_listed_under_their_keys() -> None:
    text = DOC.read_text()
    for category in (registry.KERNELS, registry.FORMULATIONS, registry.VISCOSITY_MODELS,
                     registry.WALL_MODELS, registry.INTEGRATORS):
        for name, method in category.items():
            assert f"- `{name}`: {method.source}" in text


def test_units_come_from_the_doc_and_a_number_without_one_is_refused() -> None:
    @dataclasses.dataclass(frozen=True)
    class Good:
        ratio: float = spec(doc="a ratio [-]")
        length: float = spec(1.0, doc="a length [m]")

    @dataclasses.dataclass(frozen=True)
    class Bad:
        length: float = spec(1.0, doc="a length")

    assert rows(scene_reference(Good))["length"] == ["number", "m", "`1.0`", "", "a length"]
    assert rows(scene_reference(Good))["ratio"][1:3] == ["-", "required"]
    with pytest.raises(ValueError, match="length: the doc of a number ends in its unit"):
        scene_reference(Bad)
