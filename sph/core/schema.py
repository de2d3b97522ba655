"""Typed, validated configuration sections built from plain TOML tables.

A scene section is a frozen dataclass whose fields carry their own checks (``spec``). ``build``
turns a TOML table into that dataclass: unknown keys get a did-you-mean, wrong types and
out-of-range values an error naming the TOML path (``fluid.block[0].lower``) and what is allowed.
Defaults are filled in, so the built object is the scene *as used*.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from typing import Any, Callable


class SceneError(ValueError):
    """A scene file or override that cannot be used. ``path`` is the TOML path at fault."""

    def __init__(self, path: str, message: str):
        self.path = path
        super().__init__(f"{path}: {message}" if path else message)


REQUIRED = dataclasses.MISSING


def spec(default: Any = REQUIRED, *, check: Callable[[Any], str | None] | None = None,
         choices: tuple | None = None, doc: str = "", internal: bool = False) -> Any:
    """A dataclass field with a validation rule: ``check(value)`` returns an error text or None.

    ``doc`` is one line for docs/scenes.md; a number's doc ends in its SI unit in brackets, ``[m]``,
    or ``[-]`` if dimensionless. An ``internal`` field is set by the program, not by scene files: it
    is never suggested or listed as an allowed key (the caller refuses it in user input).
    """
    meta = {"check": check, "choices": choices, "doc": doc, "internal": internal}
    return dataclasses.field(default=default, metadata=meta)


# ---- reusable checks -------------------------------------------------------------------------

# Each carries ``allowed``, the values it accepts in words, for docs/scenes.md (sph.core.scene_doc).

def positive(x: Any) -> str | None:
    values = x if isinstance(x, tuple) else (x,)
    return None if all(v > 0 for v in values) else "must be > 0"


def non_negative(x: Any) -> str | None:
    values = x if isinstance(x, tuple) else (x,)
    return None if all(v >= 0 for v in values) else "must be >= 0"


positive.allowed = "> 0"  # type: ignore[attr-defined]
non_negative.allowed = ">= 0"  # type: ignore[attr-defined]


def in_range(lo: float, hi: float, *, lo_open: bool = False) -> Callable[[Any], str | None]:
    interval = f"{'(' if lo_open else '['}{lo}, {hi}]"

    def check(x: Any) -> str | None:
        ok = (lo < x if lo_open else lo <= x) and x <= hi
        return None if ok else f"must be in {interval}"
    check.allowed = interval  # type: ignore[attr-defined]
    return check


# ---- the builder -----------------------------------------------------------------------------

def edit_distance(a: str, b: str) -> int:
    """Optimal-string-alignment distance: insertions, deletions, substitutions, adjacent swaps."""
    prev2: list[int] = []
    prev = list(range(len(b) + 1))
    for i in range(1, len(a) + 1):
        row = [i] + [0] * len(b)
        for j in range(1, len(b) + 1):
            cost = a[i - 1] != b[j - 1]
            row[j] = min(prev[j] + 1, row[j - 1] + 1, prev[j - 1] + cost)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                row[j] = min(row[j], prev2[j - 2] + 1)
        prev2, prev = prev, row
    return prev[-1]


def closest(word: str, allowed: typing.Iterable[str]) -> str | None:
    """The allowed word nearest to ``word``: fewest edits (up to a third of its length, at least
    one), ties and longer distances settled by difflib's similarity; None if nothing is close."""
    allowed = [str(a) for a in allowed]
    if not allowed:
        return None
    folded = word.lower()
    dist = {a: edit_distance(folded, a.lower()) for a in allowed}
    ratio = {a: difflib.SequenceMatcher(None, folded, a.lower()).ratio() for a in allowed}
    best = min(dist.values())
    if best <= max(1, len(word) // 3):
        return max((a for a in allowed if dist[a] == best), key=ratio.get)  # first of equals
    nearest = max(allowed, key=ratio.get)
    return nearest if ratio[nearest] >= 0.6 else None


def did_you_mean(word: str, allowed: typing.Iterable[str]) -> str:
    close = closest(word, allowed)
    return f" (did you mean '{close}'?)" if close else ""


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None))
    if origin is tuple:
        return f"array of {_type_name(typing.get_args(tp)[0])}"
    if dataclasses.is_dataclass(tp):
        return "table"
    return {float: "number", int: "integer", str: "string", bool: "boolean"}.get(tp, str(tp))


def _same_kind(value: Any, tp: Any) -> bool:
    """Whether a TOML value is of the broad kind of the annotated type (number, string, array...)."""
    if typing.get_origin(tp) is tuple:
        return isinstance(value, (list, tuple))
    if dataclasses.is_dataclass(tp):
        return isinstance(value, dict)
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, tp)


def _convert(value: Any, tp: Any, path: str) -> Any:
    """Convert a TOML value to the annotated type ``tp`` or raise SceneError."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in typing.get_args(tp):
            return None
        # convert with the member of the kind the value has, so that its own error (a bad key
        # in a table, a non-finite number) is reported rather than a vague "expected A or B"
        for arg in typing.get_args(tp):
            if arg is not type(None) and _same_kind(value, arg):
                return _convert(value, arg, path)
        raise SceneError(path, f"expected {_type_name(tp)}, got {type(value).__name__} {value!r}")
    if origin is tuple:
        (item,) = [a for a in typing.get_args(tp) if a is not Ellipsis]
        if isinstance(value, dict) and dataclasses.is_dataclass(item):
            raise SceneError(path, f"expected an array of tables, [[{path}]], got a single table [{path}]")
        if not isinstance(value, (list, tuple)):
            raise SceneError(path, f"expected {_type_name(tp)}, got {type(value).__name__} {value!r}")
        return tuple(_convert(v, item, f"{path}[{k}]") for k, v in enumerate(value))
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise SceneError(path, f"expected a table, got {type(value).__name__} {value!r}")
        return build(tp, value, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise SceneError(path, f"expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SceneError(path, f"expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(path, f"expected a number, got {type(value).__name__} {value!r}")
        if not math.isfinite(value):
            raise SceneError(path, f"must be a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise SceneError(path, f"expected a string, got {type(value).__name__} {value!r}")
        return value
    raise TypeError(f"unsupported field type {tp!r} at {path}")


def build(cls: type, table: dict, path: str = "") -> Any:
    """Build the dataclass ``cls`` from a TOML ``table``, validating every key (see module doc)."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    public = [name for name, f in fields.items() if not f.metadata.get("internal")]
    prefix = f"{path}." if path else ""
    for key in table:
        if key not in fields:
            raise SceneError(f"{prefix}{key}", "unknown key" + did_you_mean(str(key), public)
                             + f"; allowed: {', '.join(public)}")
    values = {}
    for name, f in fields.items():
        where = f"{prefix}{name}"
        if name in table:
            value = _convert(table[name], hints[name], where)
        elif f.default is not REQUIRED:
            value = f.default
        else:
            raise SceneError(where, f"required key is missing ({_type_name(hints[name])})")
        if value is not None and name in table:
            choices = f.metadata.get("choices")
            for item in (value if isinstance(value, tuple) else (value,)):
                if choices is not None and item not in choices:
                    hint = did_you_mean(item, map(str, choices)) if isinstance(item, str) else ""
                    raise SceneError(where, f"{item!r} is not allowed{hint}; allowed: {', '.join(map(str, choices))}")
            check = f.metadata.get("check")
            message = check(value) if check else None
            if message:
                raise SceneError(where, f"{message}, got {value!r}")
        values[name] = value
    obj = cls(**values)
    validate = getattr(obj, "validate", None)
    if validate is not None:
        validate(path)
    return obj


def as_table(obj: Any) -> Any:
    """The inverse of ``build``: a dataclass tree back to plain TOML-like data (for reports)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: as_table(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if f.init and getattr(obj, f.name) is not None}
    if isinstance(obj, tuple):
        return [as_table(v) for v in obj]
    return obj
