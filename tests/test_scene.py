"""Scene validation (docs/architecture.md): every bad input gets a SceneError naming the TOML path.

The scenes here are tiny (2-D, dx = 0.1, about 170 particles) and are built in memory or written
into pytest's tmp_path; nothing runs an engine except through make_state's geometry checks.
"""

from __future__ import annotations

import copy
import typing
import dataclasses
import math
import string
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scene_files import TINY, toml_value, write_scene  # noqa: F401

import sph
import sph.core.scene
from sph.core.scene import Scene, load_scene, parse_scene
from sph.core.schema import SceneError, edit_distance
from sph.core.state import make_state

SCENES = sorted((Path(__file__).resolve().parent.parent / "scenes").glob("*.toml"))
HYPOTHESIS = settings(max_examples=60, deadline=None, database=None,
                      suppress_health_check=[HealthCheck.function_scoped_fixture])

# A tiny 2-D column: fluid block 10 x 6 at dx = 0.1 in a container open at the top.

# The same scene with every section and every key given (all valid), for the key-level tests.
FULL = {
    "scene": {"name": "full", "dimension": 2, "t_end": 0.002, "description": "all keys"},
    "discretisation": {"dx": 0.1, "h_over_dx": 1.3, "kernel": "wendland_c2", "formulation": "lecture",
                       "q_max": 3.0, "density": "continuity"},
    "time": {"integrator": "leapfrog", "dt": "auto", "cfl": 0.9, "allow_unstable_dt": False},
    "domain": {"lower": [-0.4, -0.4], "upper": [1.4, 1.4], "periodic": [False, False]},
    "fluid": {"rho0": 1000.0, "mass": "rest_density", "jitter": 0.0, "seed": 1,
              "block": [{"lower": [0.0, 0.0], "upper": [1.0, 0.6], "velocity": ["0.1*y", 0.0],
                         "hydrostatic": True}]},
    "walls": {"model": "adami", "layers": 3,
              "container": {"lower": [0.0, 0.0], "upper": [1.0, 1.0], "open": ["+y"]},
              "block": [{"lower": [1.05, 0.0], "upper": [1.35, 0.3]}]},
    "effects": {"gravity": {"g": [0.0, -9.81]},
                "pressure": {"c0": 20.0, "gamma": 7.0, "background": 0.0, "clamp_negative": True},
                "viscosity": {"model": "laplacian", "mu": 1e-3},
                "density_diffusion": {"model": "fourtakas", "delta": 0.1},
                "kernel_correction": {"model": "bonet_lok"},
                "damped_start": {"model": "velocity", "duration": 0.001, "rate": 100.0},
                "particle_shifting": {"model": "sun2017", "coefficient": 4.0}},
    "output": {"every": 0.001, "formats": ["npz", "vtu", "vti"],
               "grid": {"spacing": 0.2, "lower": [0.0, 0.0], "upper": [1.0, 1.0], "shepard": True},
               "hydrostatic_check": True, "checkpoint_every": 500,
               "probe": [{"point": [0.5, 0.3], "every": 0.001, "fields": ["p", "v"], "name": "middle"}]},
}


def changed(base: dict, dotted: str, value: object) -> dict:
    """A copy of ``base`` with one key set (``fluid.block.0.lower``: list items by index)."""
    table = copy.deepcopy(base)
    *parents, last = dotted.split(".")
    node = table
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return table


def removed(base: dict, dotted: str) -> dict:
    table = copy.deepcopy(base)
    *parents, last = dotted.split(".")
    node = table
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node[key]
    del node[last]
    return table


def toml_path(dotted: str) -> str:
    """``fluid.block.0.lower`` -> ``fluid.block[0].lower``, as the errors write it."""
    out = ""
    for part in dotted.split("."):
        out += f"[{part}]" if part.isdigit() else (f".{part}" if out else part)
    return out


def error_of(table: dict, overrides: dict[str, str] | None = None) -> SceneError:
    with pytest.raises(SceneError) as info:
        make_state(parse_scene(table, overrides))
    return info.value


# ---- valid scenes -----------------------------------------------------------------------------

@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_shipped_scene_loads_and_builds_a_state(path: Path) -> None:
    scene = load_scene(path)
    state = make_state(scene)
    assert scene.source == str(path)
    assert scene.scene.name == path.stem
    # fluid first: one particle per dx^d cell of each block (hydrostatic blocks are only compressed)
    expected = sum(math.prod(round((hi - lo) / scene.discretisation.dx) for lo, hi in zip(b.lower, b.upper))
                   for b in scene.fluid.block)
    assert state.n_fluid == expected
    assert not state.is_wall[:state.n_fluid].any() and state.is_wall[state.n_fluid:].all()
    assert np.array_equal(state.id, np.arange(state.n))
    assert np.all(np.isfinite(state.x)) and np.all(state.m > 0)
    assert np.all((state.x[state.fluid] >= scene.domain.lower) & (state.x[state.fluid] <= scene.domain.upper))


def test_shipped_scenes_are_all_there() -> None:
    assert {p.stem for p in SCENES} >= {"dam_break_2d", "hydrostatic_2d", "hydrostatic_3d",
                                        "poiseuille_2d", "taylor_green_2d"}


def test_tiny_scene_fills_in_defaults() -> None:
    scene = parse_scene(TINY)
    assert scene.discretisation.h_over_dx == 1.3
    assert scene.discretisation.kernel == "wendland_c2"
    assert scene.time.dt == "auto" and scene.time.integrator == "symplectic_euler"
    assert scene.effects.active == ("gravity", "pressure")
    assert scene.periodic == (False, False)
    assert scene.output_every == pytest.approx(0.002 / 20)
    state = make_state(scene)
    assert state.n_fluid == 60 and state.n < 200


def test_full_scene_is_valid_and_covers_every_key() -> None:
    scene = parse_scene(FULL)
    make_state(scene)
    # every key a scene file may use appears in FULL, so the key-level tests below cover them all
    def keys(cls: type, table: dict, path: str) -> None:
        for f in dataclasses.fields(cls):
            if f.metadata.get("internal"):
                continue
            assert f.name in table, f"FULL lacks {path}{f.name}"
    for section, cls in [("", Scene), ("scene.", sph.core.scene.SceneInfo), ("time.", sph.core.scene.Time),
                         ("domain.", sph.core.scene.Domain), ("output.", sph.core.scene.Output)]:
        keys(cls, FULL[section[:-1]] if section else FULL, section)
    keys(sph.core.scene.Discretisation, FULL["discretisation"], "discretisation.")
    keys(sph.core.scene.Block, FULL["fluid"]["block"][0], "fluid.block[0].")
    keys(sph.core.scene.Container, FULL["walls"]["container"], "walls.container.")
    keys(sph.core.scene.Grid, FULL["output"]["grid"], "output.grid.")
    keys(sph.core.scene.Probe, FULL["output"]["probe"][0], "output.probe[0].")
    keys(sph.core.scene.Effects, FULL["effects"], "effects.")
    for name in ("density_diffusion", "kernel_correction", "damped_start", "particle_shifting"):
        cls = typing.get_args(typing.get_type_hints(sph.core.scene.Effects)[name])[0]
        keys(cls, FULL["effects"][name], f"effects.{name}.")


# ---- unknown and misspelt keys ----------------------------------------------------------------

def tables(value: object, path: str = "") -> list[tuple[str, dict]]:
    """Every table in a scene dict with its dotted path (list items by index)."""
    out = []
    if isinstance(value, dict):
        out.append((path, value))
        for k, v in value.items():
            out += tables(v, f"{path}.{k}" if path else k)
    elif isinstance(value, list):
        for k, v in enumerate(value):
            out += tables(v, f"{path}.{k}")
    return out


FULL_TABLES = tables(FULL)
LETTERS = string.ascii_lowercase + string.digits + "_"


@st.composite
def misspelling(draw: st.DrawFn) -> tuple[str, str, str]:
    """(table path, key, a one-edit misspelling nearer to that key than to any other of its table)."""
    path, table = draw(st.sampled_from(FULL_TABLES))
    key = draw(st.sampled_from(sorted(table)))
    i = draw(st.integers(0, len(key)))
    c = draw(st.sampled_from(LETTERS))
    edit = draw(st.sampled_from(["delete", "insert", "replace", "swap"]))
    if edit == "insert":
        typo = key[:i] + c + key[i:]
    elif edit == "delete":
        typo = key[:i] + key[i + 1:]
    elif edit == "replace":
        typo = key[:i] + c + key[i + 1:]
    else:
        typo = key[:i] + key[i + 1:i + 2] + key[i:i + 1] + key[i + 2:]
    others = [k for k in table if k != key]
    assume(typo and typo != key and typo not in table)
    assume(all(edit_distance(typo, k) > edit_distance(typo, key) for k in others))
    return path, key, typo


@HYPOTHESIS
@given(misspelling())
def test_misspelt_key_at_any_level_suggests_the_right_one(case: tuple[str, str, str]) -> None:
    path, key, typo = case
    table = copy.deepcopy(FULL)
    node = table
    for part in path.split(".") if path else []:
        node = node[int(part)] if isinstance(node, list) else node[part]
    node[typo] = node.pop(key)
    with pytest.raises(SceneError) as info:
        parse_scene(table)
    where = f"{toml_path(path)}.{typo}" if path else typo
    assert info.value.path == where
    assert str(info.value).startswith(f"{where}: unknown key (did you mean '{key}'?)")


def test_unknown_key_lists_the_allowed_ones() -> None:
    e = error_of(changed(TINY, "discretisation.smoothing", 1.0))
    assert e.path == "discretisation.smoothing"
    assert "allowed: dx, h_over_dx, kernel, formulation, q_max" in str(e)
    assert "source" not in str(e)  # internal, not a scene key


def test_unknown_section_and_the_internal_source_key_are_refused() -> None:
    assert error_of(changed(TINY, "effects.surface_tension", {"sigma": 1.0})).path == "effects.surface_tension"
    e = error_of(changed(TINY, "sorce", "x.toml"))
    assert "allowed: scene, discretisation, domain, fluid, time, walls, effects, output" in str(e)
    assert "source" not in str(e)
    assert error_of(changed(TINY, "source", "x.toml")).path == "source"


def test_misspelt_choice_suggests_the_allowed_value() -> None:
    e = error_of(changed(TINY, "discretisation.kernel", "wendland_c3"))
    assert e.path == "discretisation.kernel"
    assert "did you mean 'wendland_c2'" in str(e) and "allowed: gaussian, cubic_spline" in str(e)
    e = error_of(changed(TINY, "walls.container.open", ["+q"]))
    assert e.path == "walls.container.open" and "'+q' is not allowed" in str(e)
    e = error_of(changed(TINY, "scene.dimension", 4))
    assert e.path == "scene.dimension" and "allowed: 1, 2, 3" in str(e) and "did you mean" not in str(e)


def test_missing_required_key_is_named() -> None:
    for dotted in ("discretisation.dx", "fluid.rho0", "scene.t_end", "domain.upper", "fluid.block.0.lower"):
        e = error_of(removed(TINY, dotted))
        assert e.path == toml_path(dotted) and "required key is missing" in str(e)


def test_single_table_where_an_array_of_tables_is_needed() -> None:
    e = error_of(changed(TINY, "fluid.block", {"lower": [0.0, 0.0], "upper": [1.0, 0.6]}))
    assert e.path == "fluid.block" and "[[fluid.block]]" in str(e)


# ---- out-of-range, non-finite and mistyped values ---------------------------------------------

POSITIVE_FLOATS = ["scene.t_end", "discretisation.dx", "discretisation.h_over_dx", "fluid.rho0",
                   "effects.pressure.c0", "output.every", "output.grid.spacing", "time.dt", "time.cfl"]


@HYPOTHESIS
@given(dotted=st.sampled_from(POSITIVE_FLOATS),
       value=st.one_of(st.just(0.0), st.just(-0.0), st.integers(-10**6, 0),
                       st.floats(max_value=0.0, allow_nan=False, allow_infinity=False)))
def test_non_positive_value_of_a_positive_field(dotted: str, value: float) -> None:
    with pytest.raises(SceneError) as info:
        parse_scene(changed(FULL | {"time": dict(FULL["time"], dt=0.0005)}, dotted, value))
    assert info.value.path == dotted
    assert "must be" in str(info.value)


@pytest.mark.parametrize("dotted", ["walls.layers", "fluid.seed"])
def test_non_positive_integers(dotted: str) -> None:
    e = error_of(changed(FULL, dotted, -1))
    assert e.path == dotted and "must be" in str(e)
    assert error_of(changed(FULL, "walls.layers", 0)).path == "walls.layers"


def test_stiffness_k_instead_of_c0_must_be_positive_and_alone() -> None:
    with_k = changed(TINY, "effects.pressure", {"k": 0.0})
    assert error_of(with_k).path == "effects.pressure.k"
    assert error_of(changed(TINY, "effects.pressure", {"k": 1e5, "c0": 20.0})).path == "effects.pressure.c0"
    assert parse_scene(changed(TINY, "effects.pressure", {"k": 1e5})).c0 == pytest.approx(math.sqrt(7 * 1e5 / 1000))


FLOAT_FIELDS = POSITIVE_FLOATS + ["discretisation.q_max", "effects.pressure.gamma",
                                  "effects.pressure.background", "effects.viscosity.mu", "fluid.jitter",
                                  "domain.lower.0", "domain.upper.1", "fluid.block.0.lower.0",
                                  "fluid.block.0.velocity.1", "effects.gravity.g.1", "walls.container.upper.0",
                                  "output.grid.lower.1"]


@HYPOTHESIS
@given(dotted=st.sampled_from(FLOAT_FIELDS), value=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_numbers_are_refused(dotted: str, value: float) -> None:
    with pytest.raises(SceneError) as info:
        parse_scene(changed(FULL | {"time": dict(FULL["time"], dt=0.0005)}, dotted, value))
    assert info.value.path == toml_path(dotted)
    assert "finite" in str(info.value)


# (field, a valid value's kind): wrong kinds are drawn from everything else
TYPED_FIELDS = {
    "scene.name": "str", "scene.dimension": "int", "scene.t_end": "float", "discretisation.dx": "float",
    "discretisation.kernel": "str", "time.allow_unstable_dt": "bool", "domain.lower": "list",
    "domain.periodic.0": "bool", "fluid.rho0": "float", "fluid.block": "list", "fluid.block.0.hydrostatic": "bool",
    "fluid.seed": "int", "walls": "table", "walls.layers": "int", "walls.container": "table",
    "effects.gravity.g": "list", "effects.pressure.clamp_negative": "bool", "output.formats": "list",
    "output.grid": "table", "discretisation": "table", "time.dt": "float-or-str",
}
VALUES = {
    "str": st.text(string.ascii_letters, min_size=1, max_size=5),
    "int": st.integers(2, 3),
    "float": st.floats(1.5, 2.5),
    "bool": st.booleans(),
    "list": st.lists(st.floats(0.1, 0.9), min_size=2, max_size=2),
    "table": st.fixed_dictionaries({"a": st.integers()}),
}
# what each kind of field accepts besides its own kind (TOML integers are numbers)
ACCEPTS = {"float": {"float", "int"}, "float-or-str": {"float", "int", "str"}, "str": {"str"},
           "int": {"int"}, "bool": {"bool"}, "list": {"list"}, "table": {"table"}}


@st.composite
def wrong_type(draw: st.DrawFn) -> tuple[str, object]:
    dotted = draw(st.sampled_from(sorted(TYPED_FIELDS)))
    kind = draw(st.sampled_from(sorted(set(VALUES) - ACCEPTS[TYPED_FIELDS[dotted]])))
    return dotted, draw(VALUES[kind])


@HYPOTHESIS
@given(wrong_type())
def test_wrong_types_are_refused_naming_the_path(case: tuple[str, object]) -> None:
    dotted, value = case
    with pytest.raises(SceneError) as info:
        parse_scene(changed(FULL, dotted, value))
    where = toml_path(dotted)
    assert info.value.path == where or info.value.path.startswith(where + "[") \
        or info.value.path.startswith(where + ".")
    assert "expected" in str(info.value) or "unknown key" in str(info.value)


def test_wrong_type_inside_a_table_names_the_inner_key() -> None:
    # the table matches the (optional) section type: its own error is reported, not "expected a table"
    e = error_of(changed(TINY, "walls.model", 3))
    assert e.path == "walls.model" and "expected a string" in str(e)
    e = error_of(changed(TINY, "walls", {"model": "dummy"}))
    assert e.path == "walls" and "needs a container" in str(e)
    e = error_of(changed(TINY, "time", {"dt": math.nan}))
    assert e.path == "time.dt" and "finite" in str(e)
    e = error_of(changed(TINY, "time", {"dt": "fast"}))
    assert e.path == "time.dt" and '"auto"' in str(e)


def test_vectors_need_one_component_per_dimension() -> None:
    for dotted in ("domain.lower", "fluid.block.0.upper", "effects.gravity.g", "walls.container.lower"):
        e = error_of(changed(TINY, dotted, [0.5, 0.5, 0.5]))
        assert e.path == toml_path(dotted) and "needs 2 components" in str(e)


def test_inverted_boxes_are_refused() -> None:
    assert error_of(changed(TINY, "domain.upper", [1.4, -0.5])).path == "domain.upper"
    assert error_of(changed(TINY, "fluid.block.0.upper", [-0.1, 0.6])).path == "fluid.block[0].upper"
    assert error_of(changed(TINY, "walls.container.upper", [-0.1, 1.0])).path == "walls.container.upper"
    e = error_of(changed(FULL, "output.grid.upper", [1.0, -1.0]))
    assert e.path == "output.grid.upper"


# ---- geometry: domain, walls ------------------------------------------------------------------

def test_fluid_block_outside_the_domain() -> None:
    e = error_of(changed(TINY, "fluid.block.0.upper", [1.5, 0.6]))
    assert e.path == "fluid.block[0]" and "outside the domain" in str(e)


def test_fluid_overlapping_the_walls() -> None:
    e = error_of(changed(TINY, "fluid.block.0.lower", [-0.2, 0.0]))
    assert e.path == "walls" and "overlap" in str(e)
    e = error_of(changed(TINY, "walls.block", [{"lower": [0.2, 0.2], "upper": [0.4, 0.4]}]))
    assert e.path == "walls" and "overlap" in str(e)


def test_wall_blocks_cannot_move_or_be_hydrostatic() -> None:
    base = changed(TINY, "walls.block", [{"lower": [1.05, 0.0], "upper": [1.35, 0.3]}])
    assert error_of(changed(base, "walls.block.0.velocity", [1.0, 0.0])).path == "walls.block[0].velocity"
    assert error_of(changed(base, "walls.block.0.hydrostatic", True)).path == "walls.block[0].hydrostatic"


def test_hydrostatic_block_needs_gravity_and_pressure() -> None:
    table = changed(removed(TINY, "effects.pressure"), "fluid.block.0.hydrostatic", True)
    assert error_of(table).path == "fluid.block[0].hydrostatic"


def test_periodic_axis_must_hold_a_whole_number_of_dx() -> None:
    table = changed(removed(TINY, "walls"), "domain", {"lower": [0.0, 0.0], "upper": [1.05, 1.0],
                                                      "periodic": [True, False]})
    table = changed(table, "fluid.block.0.upper", [1.0, 0.6])
    assert error_of(table).path == "discretisation.dx"
    short = changed(table, "domain.upper", [0.4, 1.0])
    short = changed(short, "fluid.block.0.upper", [0.4, 0.6])
    assert error_of(short).path == "domain.periodic"


def test_vti_needs_a_grid() -> None:
    e = error_of(changed(TINY, "output", {"formats": ["npz", "vti"]}))
    assert e.path == "output.formats" and "[output.grid]" in str(e)


# ---- velocity expressions ---------------------------------------------------------------------

@pytest.mark.parametrize("expression, fragment", [
    ("__import__('os')", "unknown name"), ("x.real", "Attribute"), ("sin(x, y)", "argument"),
    ("x(1)", "can be called"), ("sin", "call it"), ("w * 2", "unknown name 'w'"), ("1 +", "not a valid"),
    ("'a'", "only numbers"),
])
def test_bad_velocity_expressions(expression: str, fragment: str) -> None:
    e = error_of(changed(TINY, "fluid.block.0.velocity", [expression, 0.0]))
    assert e.path == "fluid.block[0].velocity[0]" and fragment in str(e)


@pytest.mark.parametrize("expression", ["1/0", "1/(x - 0.05)", "10**10**10", "log(x - x)"])
def test_non_finite_initial_velocity_is_refused(expression: str) -> None:
    e = error_of(changed(TINY, "fluid.block.0.velocity", [0.0, expression]))
    assert e.path == "fluid.block[0].velocity" and "not finite" in str(e)


def test_velocity_expressions_are_evaluated_per_particle() -> None:
    state = make_state(parse_scene(changed(TINY, "fluid.block.0.velocity", ["2*y", "-cos(pi*x)"])))
    x, v = state.x[state.fluid], state.v[state.fluid]
    assert np.allclose(v[:, 0], 2 * x[:, 1]) and np.allclose(v[:, 1], -np.cos(np.pi * x[:, 0]))
    assert np.all(state.v[state.is_wall] == 0)


# ---- overrides (--set) ------------------------------------------------------------------------

def test_overrides_change_any_key_and_are_validated() -> None:
    scene = parse_scene(TINY, {"discretisation.dx": "0.05", "discretisation.kernel": "cubic_spline",
                               "effects.viscosity.model": "artificial", "effects.viscosity.alpha": "0.1",
                               "scene.name": "renamed run", "fluid.block[0].upper": "[1.0, 0.3]"})
    assert scene.discretisation.dx == 0.05 and scene.discretisation.kernel == "cubic_spline"
    assert scene.effects.active == ("gravity", "pressure", "viscosity")
    assert scene.scene.name == "renamed run"
    assert make_state(scene).n_fluid == 20 * 6
    assert TINY["discretisation"]["dx"] == 0.1  # the table given is not modified


@pytest.mark.parametrize("key, raw, path, fragment", [
    ("discretisation.dx", "-0.01", "discretisation.dx", "must be > 0"),
    ("discretisation.dx", "abc", "discretisation.dx", "expected a number"),
    ("discretisation.dx", "nan", "discretisation.dx", "finite"),
    ("discretisation.dxx", "0.01", "discretisation.dxx", "did you mean 'dx'"),
    ("scene.t_end.x", "1", "scene.t_end.x", "not a table"),
    ("fluid.block.lower", "[0, 0]", "fluid.block.lower", "block[0]"),
    ("fluid.block[3].lower", "[0, 0]", "fluid.block[3].lower", "no fluid.block[3]"),
    (".dx", "1", ".dx", "not a key"),
])
def test_bad_overrides_name_the_path(key: str, raw: str, path: str, fragment: str) -> None:
    e = error_of(TINY, {key: raw})
    assert e.path == path and fragment in str(e), str(e)



def test_an_inline_table_replaces_a_whole_table_and_unset_removes_one() -> None:
    whole = parse_scene(FULL, {"effects.viscosity": '{model = "artificial", alpha = 0.05}'})
    assert whole.effects.viscosity == sph.core.scene.Viscosity(model="artificial", alpha=0.05)
    assert parse_scene(FULL, {"effects.viscosity": None}).effects.active == (
        "gravity", "pressure", "density_diffusion", "kernel_correction", "damped_start", "particle_shifting")
    assert parse_scene(FULL, {"walls": None}).walls is None
    # a key removed takes its default; --unset runs before --set, so a table can be emptied and refilled
    assert parse_scene(FULL, {"time.cfl": None}).time.cfl == 1.0
    refilled = parse_scene(FULL, sph.core.scene.parse_overrides(
        ["effects.viscosity.model=morris", "effects.viscosity.mu=0.5"], ["effects.viscosity"]))
    assert refilled.effects.viscosity == sph.core.scene.Viscosity(model="morris", mu=0.5)
    assert len(parse_scene(FULL, {"walls.block[0]": None}).walls.block) == 0


@pytest.mark.parametrize("overrides, path, fragments", [
    ({"effects.viscosity.alpha": None}, "effects.viscosity.alpha", ["no such key"]),
    ({"effects.viscosity.mue": None}, "effects.viscosity.mue", ["did you mean 'mu'"]),
    ({"effects.surface.sigma": None}, "effects.surface.sigma", ["no table effects.surface"]),
    ({"effects.viscosity.model": "artificial"}, "effects.viscosity.alpha",
     ["needs alpha", "--set 'effects.viscosity={model=\"artificial\", alpha=0.1}'"]),
    ({"effects.viscosity.model": "laplacian", "effects.viscosity.alpha": "0.1"}, "effects.viscosity.alpha",
     ["not used by the laplacian model", "--unset effects.viscosity.alpha", "{model=\"laplacian\", mu=1e-3}"]),
])
def test_unset_and_model_changes_say_what_to_do(overrides: dict, path: str, fragments: list[str]) -> None:
    e = error_of(FULL, overrides)
    assert e.path == path and all(f in str(e) for f in fragments), str(e)


def test_unset_arguments_are_keys() -> None:
    with pytest.raises(SceneError, match="expected a KEY"):
        sph.core.scene.parse_overrides([], ["effects.viscosity=1"])

# ---- files ------------------------------------------------------------------------------------

def test_load_scene_reads_toml_and_records_its_source(tmp_path: Path) -> None:
    path = write_scene(tmp_path, TINY)
    scene = load_scene(path, {"discretisation.dx": "0.05"})
    assert scene.source == str(path) and scene.discretisation.dx == 0.05
    assert scene == parse_scene(TINY, {"discretisation.dx": "0.05"}, source=str(path))


def test_nan_and_inf_written_in_toml_are_refused(tmp_path: Path) -> None:
    text = write_scene(tmp_path, TINY).read_text().replace('"dx" = 0.1', '"dx" = nan')
    assert "nan" in text
    with pytest.raises(SceneError) as info:
        load_scene(write_scene(tmp_path, text))
    assert info.value.path == "discretisation.dx"
    text = text.replace('"dx" = nan', '"dx" = 0.1').replace('"rho0" = 1000.0', '"rho0" = inf')
    with pytest.raises(SceneError) as info:
        load_scene(write_scene(tmp_path, text))
    assert info.value.path == "fluid.rho0"


@pytest.mark.parametrize("content, fragment", [
    ("[scene\nname = 1", "not valid TOML"), (b"\xff\xfe\x00", "not a text"), (None, "cannot read")])
def test_unreadable_scene_files(tmp_path: Path, content: str | bytes | None, fragment: str) -> None:
    path = tmp_path / "bad.toml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert fragment in str(info.value) and str(path) in str(info.value)


def particle_scene(tmp_path: Path, m: np.ndarray, **arrays: np.ndarray) -> Path:
    """A scene whose fluid comes from particles.npz beside it (3 particles in the open)."""
    x = arrays.get("x", np.array([[0.2, 0.2], [0.3, 0.2], [0.2, 0.3]]))
    v = arrays.get("v", np.zeros((3, 2)))
    np.savez(tmp_path / "particles.npz", x=x, v=v, m=m)
    table = changed(removed(TINY, "walls"), "fluid", {"rho0": 1000.0, "particles": "particles.npz"})
    return write_scene(tmp_path, table)


def test_particles_file_gives_positions_velocities_and_masses(tmp_path: Path, monkeypatch) -> None:
    m = np.array([1.0, 2.0, 3.0])
    path = particle_scene(tmp_path, m, v=np.ones((3, 2)))
    monkeypatch.chdir(tmp_path.parent)  # the file is found beside the scene, not in the cwd
    state = make_state(load_scene(path))
    assert np.array_equal(state.m, m) and np.array_equal(state.v, np.ones((3, 2)))


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_particles_file_with_a_bad_mass_is_refused(tmp_path: Path, bad: float) -> None:
    path = particle_scene(tmp_path, np.array([1.0, bad, 1.0]))
    with pytest.raises(SceneError) as info:
        make_state(load_scene(path))
    assert info.value.path == "fluid.particles" and "m[1]" in str(info.value)


@pytest.mark.parametrize("arrays, fragment", [
    ({"x": np.zeros((3, 3))}, "shape"), ({"v": np.full((3, 2), np.nan)}, "v[0, 0] = nan"),
    ({"x": np.array([[0.2, 0.2], [0.3, 0.2], [2.0, 0.3]])}, "outside the domain"),
])
def test_particles_file_with_bad_arrays_is_refused(tmp_path: Path, arrays: dict, fragment: str) -> None:
    path = particle_scene(tmp_path, np.ones(3), **arrays)
    with pytest.raises(SceneError) as info:
        make_state(load_scene(path))
    assert info.value.path in ("fluid.particles", "fluid") and fragment in str(info.value)


def test_particles_file_missing_arrays_or_not_npz(tmp_path: Path) -> None:
    path = particle_scene(tmp_path, np.ones(3))
    np.savez(tmp_path / "particles.npz", x=np.zeros((3, 2)), v=np.zeros((3, 2)))
    with pytest.raises(SceneError, match="no array m"):
        make_state(load_scene(path))
    np.save(tmp_path / "particles.npz.npy", np.zeros(3))
    (tmp_path / "particles.npz.npy").rename(tmp_path / "particles.npz")
    with pytest.raises(SceneError, match="not an .npz"):
        make_state(load_scene(path))
    np.savez(tmp_path / "particles.npz", x=np.zeros((0, 2)), v=np.zeros((0, 2)), m=np.zeros(0))
    with pytest.raises(SceneError, match="no particles"):
        make_state(load_scene(path))
    (tmp_path / "particles.npz").unlink()
    with pytest.raises(SceneError) as info:
        make_state(load_scene(path))
    assert info.value.path == "fluid.particles"


def test_blocks_and_particles_are_exclusive() -> None:
    table = changed(TINY, "fluid.particles", "p.npz")
    assert error_of(table).path == "fluid.particles"
    assert error_of(changed(TINY, "fluid.block", [])).path == "fluid.block"


def test_artificial_viscosity_needs_a_sound_speed() -> None:
    """Monaghan's Pi_ij scales with c0; without [effects.pressure] it would silently vanish."""
    table = removed(changed(TINY, "effects.viscosity", {"model": "artificial", "alpha": 0.1}),
                    "effects.pressure")
    error = error_of(table, {"time.dt": "1e-4"})
    assert error.path == "effects.viscosity.model" and "pressure" in str(error)


# ---- wall shells laid directly, particles counted without building them (the preflight) ----------

def brute_force_shell(scene: Scene) -> np.ndarray:
    """The container's shell as the full lattice of the grown box minus the container's inside."""
    from sph.core.state import _container_shell, _product

    axes, inside = _container_shell(scene)
    mesh = np.meshgrid(*[np.arange(len(q)) for q in axes], indexing="ij")
    within = np.all([m[k.ravel()] for m, k in zip(inside, mesh)], axis=0)
    return _product(axes)[~within]


@settings(max_examples=40, deadline=None)
@given(dim=st.integers(1, 3), open_faces=st.sets(st.sampled_from(["-x", "+x", "-y", "+y", "-z", "+z"])),
       periodic_x=st.booleans(), layers=st.integers(1, 3), cells=st.integers(2, 6))
def test_container_walls_are_the_lattice_shell_in_lattice_order(dim, open_faces, periodic_x, layers, cells):
    from sph.core.state import container_walls, count_particles

    axes = "xyz"[:dim]
    dx = 0.1
    size = [cells * dx] * dim
    table = {"scene": {"name": "shell", "dimension": dim, "t_end": 0.01}, "discretisation": {"dx": dx},
             "domain": {"lower": [-1.0] * dim, "upper": [s + 1.0 for s in size],
                        **({"periodic": ["x"]} if periodic_x else {})},
             "fluid": {"rho0": 1000.0, "block": [{"lower": [0.0] * dim, "upper": size}]},
             "walls": {"layers": layers, "container": {"lower": [0.0] * dim, "upper": size,
                                                       "open": sorted(f for f in open_faces if f[1] in axes)}},
             "effects": {"pressure": {"c0": 10.0}}}
    if periodic_x:
        table["domain"]["lower"][0], table["domain"]["upper"][0] = 0.0, 3.0  # a whole number of dx, > 2 supports
        table["fluid"]["block"][0]["upper"][0] = 3.0
        table["walls"]["container"]["upper"][0] = 3.0
    try:
        scene = parse_scene(copy.deepcopy(table))
    except SceneError:
        assume(False)
    walls = container_walls(scene)
    assert np.array_equal(walls, brute_force_shell(scene))
    fluid, n_walls = count_particles(scene)
    assert n_walls == len(walls)


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parent.parent / "scenes").glob("*.toml")),
                         ids=lambda p: p.stem)
def test_counted_particles_are_the_built_ones(path):
    from sph.core.state import count_particles

    scene = load_scene(path)
    state = make_state(scene)
    assert count_particles(scene) == (state.n_fluid, state.n - state.n_fluid)


@pytest.mark.parametrize("name", sorted(p.stem for p in (Path(__file__).parents[1] / "scenes").glob("*.toml")))
@pytest.mark.parametrize("v_max,a_max", [(0.0, 0.0), (0.0, 9.81), (2.5, 0.0), (1e3, 1e5)])
def test_the_drivers_step_bound_is_the_stable_dt(name: str, v_max: float, a_max: float) -> None:
    """StepBound, worked out once per run, gives the module's three bounds, written out here from their
    formulas (0.25 h / (c0 + |v|), 0.125 h^2 rho0 / mu, 0.25 sqrt(h / |a|)), for every shipped scene."""
    from sph.core.scene import load_scene
    from sph.core.timestep import StepBound, dt_bounds, stable_dt

    scene = load_scene(Path(__file__).parents[1] / "scenes" / f"{name}.toml")
    h, visc = scene.discretisation.h, scene.effects.viscosity
    expected = {"acoustic": 0.25 * h / (scene.c0 + v_max)} if scene.c0 > 0 or v_max > 0 else {}
    if visc is not None and visc.mu:
        expected["viscous"] = 0.125 * h**2 * scene.fluid.rho0 / visc.mu
    if a_max > 0:
        expected["body"] = 0.25 * math.sqrt(h / a_max)
    assert dt_bounds(scene, v_max, a_max) == pytest.approx(expected, rel=1e-15)
    assert StepBound(scene)(v_max, a_max) == stable_dt(scene, v_max, a_max) == pytest.approx(min(expected.values()))
