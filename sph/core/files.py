"""Checked readers: every file the tool reads is opened here, one reader per format.

A user's file never reaches the engines unchecked. Each reader validates the container (a zip
with .npy members, UTF-8 text, TOML, JSON), then every item: array names, dtypes (real and
finite where numbers are meant), shapes whose lengths agree, and turns any failure into an
``InputError`` naming the file and the item, which the CLI reports in one line with exit status 2.

An .npz is read member by member from the zip: the .npy header (dtype and shape) is checked
against the declared layout and the member's size *before* any array is allocated, so a corrupt
or hostile header cannot ask for terabytes, and every member is read to its end so that the
zip's CRC-32 catches flipped bytes.
"""

from __future__ import annotations

import json
import math
import tomllib
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib import format as npy_format

from sph.core.schema import SceneError

TEXT_LIMIT = 64 * 2**20  # a scene or a JSON file larger than this is not one of ours


class InputError(SceneError):
    """A file handed to the tool that cannot be used; ``path`` names the file and the item."""

    def __init__(self, file: str | Path, message: str, item: str = ""):
        self.file = str(file)
        super().__init__(f"{file}" + (f" ({item})" if item else ""), message)


@dataclass(frozen=True)
class Array:
    """The layout of one array: its kind and shape. A shape entry is a fixed size or a name
    ("N", "d") that must take the same value in every array of the file."""
    kind: str                  # "real" (cast to float64), "int" (int64), "bool", "text" (a str scalar)
    shape: tuple[int | str, ...]
    finite: bool = True
    optional: bool = False


_KINDS = {"real": "fiu", "int": "iu", "bool": "b", "text": "U"}


def read_text(path: str | Path, what: str) -> str:
    """A UTF-8 text file, whole."""
    path = Path(path)
    try:
        if path.is_dir():
            raise InputError(path, f"is a folder, not a {what}")
        size = path.stat().st_size
        if size > TEXT_LIMIT:
            raise InputError(path, f"is {size / 2**20:.0f} MiB: too large for a {what}")
        return path.read_text(encoding="utf-8")
    except OSError as e:
        raise InputError(path, f"cannot read the {what}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise InputError(path, f"not a text (UTF-8) file, so not a {what}") from None


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    try:
        return tomllib.loads(read_text(path, what))
    except tomllib.TOMLDecodeError as e:
        raise InputError(path, f"not valid TOML: {e}") from None


def read_json(path: str | Path, what: str) -> dict[str, Any]:
    """A JSON object (a dict); anything else is refused."""
    return parse_json(read_text(path, what), path, what)


def parse_json(text: str, path: str | Path, what: str, item: str = "") -> dict[str, Any]:
    try:
        value = json.loads(text)
    except (ValueError, RecursionError) as e:
        raise InputError(path, f"not valid JSON, so not a {what}: {e}", item) from None
    if not isinstance(value, dict):
        raise InputError(path, f"a {what} holds a JSON object, this holds a {type(value).__name__}", item)
    return value


def _header(member, path: Path, name: str) -> tuple[tuple[int, ...], bool, np.dtype]:
    try:
        version = npy_format.read_magic(member)
        if version == (1, 0):
            return npy_format.read_array_header_1_0(member)
        if version == (2, 0):
            return npy_format.read_array_header_2_0(member)
    except (ValueError, OSError, EOFError, SyntaxError, zipfile.BadZipFile) as e:
        raise InputError(path, f"not a readable .npy array: {e}", name) from None
    raise InputError(path, f"unsupported .npy format version {version}", name)


def _read_member(z: zipfile.ZipFile, path: Path, name: str, layout: Array, sizes: dict[str, int]) -> np.ndarray:
    info = z.getinfo(name + ".npy")
    try:
        with z.open(info) as member:
            shape, fortran, dtype = _header(member, path, name)
            if dtype.hasobject or dtype.kind not in _KINDS[layout.kind]:
                raise InputError(path, f"has dtype {dtype}; expected {layout.kind} values", name)
            _check_shape(path, name, shape, layout, sizes)
            count = math.prod(shape)
            nbytes = count * dtype.itemsize
            if info.file_size - member.tell() != nbytes:
                raise InputError(path, f"holds {info.file_size - member.tell()} bytes of data where its "
                                 f"shape {shape} needs {nbytes} (truncated or resized)", name)
            data = member.read(nbytes)
            member.read()  # to the end, so that the CRC-32 is checked
    except InputError:
        raise
    except Exception as e:  # noqa: BLE001 - the zip layer of a damaged file raises many kinds: BadZipFile
        # ("Bad CRC-32"), zlib and lzma errors, NotImplementedError (a flipped compression method),
        # RuntimeError (a flipped "encrypted" flag); each is the file's fault, never the program's
        raise InputError(path, f"damaged: {type(e).__name__}: {e}", name) from None
    array = np.frombuffer(data, dtype=dtype, count=count).reshape(shape, order="F" if fortran else "C")
    return array


def _check_shape(path: Path, name: str, shape: tuple[int, ...], layout: Array, sizes: dict[str, int]) -> None:
    want = "(" + ", ".join(str(s) for s in layout.shape) + ")"
    if len(shape) != len(layout.shape):
        raise InputError(path, f"has shape {shape}; expected {want}", name)
    for got, expected in zip(shape, layout.shape):
        if isinstance(expected, int):
            if got != expected:
                raise InputError(path, f"has shape {shape}; expected {want}", name)
        elif sizes.setdefault(expected, got) != got:
            raise InputError(path, f"has shape {shape}; expected {want} with {expected} = {sizes[expected]} "
                             f"as in the other arrays", name)


def read_npz(path: str | Path, what: str, layout: dict[str, Array], sizes: dict[str, int] | None = None,
             extra: str | None = None) -> dict[str, np.ndarray]:
    """The arrays of an .npz laid out as ``layout`` says, each checked, as writable copies.

    ``sizes`` fixes named dimensions in advance (e.g. d = the scene's dimension). Members not in
    the layout are refused unless their name starts with ``extra`` (then read as real (N, d)
    arrays) or ``extra`` is "*" (ignored: a user's file may carry more)."""
    path = Path(path)
    sizes = dict(sizes or {})
    try:
        z = zipfile.ZipFile(path)
    except FileNotFoundError:
        raise InputError(path, f"no such file (expected a {what})") from None
    except IsADirectoryError:
        raise InputError(path, f"is a folder, not a {what}") from None
    except Exception as e:  # noqa: BLE001 - as in _read_member: whatever the zip layer makes of it
        raise InputError(path, f"not an .npz archive, so not a {what} ({e})") from None
    with z:
        members = [n[:-4] for n in z.namelist() if n.endswith(".npy")]
        unknown = [n for n in z.namelist() if not n.endswith(".npy")]
        if unknown:
            raise InputError(path, f"holds {unknown[0]!r}, which is not an .npy array: not a {what}")
        layout = dict(layout)
        for name in members:
            if name not in layout:
                if extra == "*":
                    continue
                if extra is not None and name.startswith(extra):
                    layout[name] = Array("real", ("N", "d"))
                else:
                    raise InputError(path, f"unexpected array {name!r} (a {what} holds "
                                     f"{', '.join(layout)})", name)
        missing = [n for n, a in layout.items() if n not in members and not a.optional]
        if missing:
            raise InputError(path, f"has no array {', '.join(missing)} (it has {', '.join(members) or 'none'}): "
                             f"not a {what}")
        out = {}
        for name, a in layout.items():
            if name in members:
                out[name] = _convert(path, name, _read_member(z, path, name, a, sizes), a)
    return out


def _convert(path: Path, name: str, raw: np.ndarray, layout: Array) -> np.ndarray:
    if layout.kind == "text":
        return raw.copy()
    dtype = {"real": np.float64, "int": np.int64, "bool": np.bool_}[layout.kind]
    if layout.kind == "int" and raw.dtype.kind == "u" and raw.size and int(raw.max()) > np.iinfo(np.int64).max:
        raise InputError(path, "values beyond int64", name)
    values = np.array(raw, dtype=dtype)  # a writable, aligned copy
    if layout.kind == "real" and layout.finite and not np.all(np.isfinite(values)):
        bad = ~np.isfinite(values)
        first = ", ".join(str(int(i)) for i in np.unravel_index(int(np.argmax(bad)), values.shape))
        raise InputError(path, f"{int(bad.sum())} of {values.size} values are not finite, e.g. {name}[{first}] = "
                         f"{float(values.flat[int(np.argmax(bad))])!r}", name)
    return values


def text_item(path: str | Path, name: str, array: np.ndarray) -> str:
    """A str scalar written with the arrays (e.g. JSON, an id)."""
    if array.shape != ():
        raise InputError(path, f"expected a text scalar, got shape {array.shape}", name)
    return str(array)
