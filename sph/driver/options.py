"""Command-line options checked like scene keys: each converter refuses a bad value with one line.

argparse calls these as ``type=``; a refusal becomes ``sph <command>: error: argument --x: ...``
with exit status 2 (``Parser.error``), before anything runs.
"""

from __future__ import annotations

import argparse
import math
import os
from typing import Callable, NoReturn

from sph.core.scene import parse_overrides


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (and a pointer to --help), exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def whole(minimum: int, maximum: int | None = None, what: str = "") -> Callable[[str], int]:
    """A whole number in [minimum, maximum]."""
    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < minimum or (maximum is not None and value > maximum):
            limit = f"from {minimum} to {maximum}" if maximum is not None else f">= {minimum}"
            raise argparse.ArgumentTypeError(f"must be {limit}{what}, got {value}")
        return value
    return convert


def real(lo: float = 0.0, hi: float = math.inf, lo_open: bool = True, hi_open: bool = False) -> Callable[[str], float]:
    """A finite real number in the interval (lo, hi] (ends open or closed as given)."""
    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        inside = (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
        if not (math.isfinite(value) and inside):
            ends = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open or math.isinf(hi) else ']'}"
            raise argparse.ArgumentTypeError(f"must be a finite number in {ends}, got {text}")
        return value
    return convert


def max_threads() -> int:
    """NUMBA_NUM_THREADS as Numba reads it (the cores, unless the environment says fewer)."""
    try:
        return max(1, int(os.environ["NUMBA_NUM_THREADS"]))
    except (KeyError, ValueError):
        return os.cpu_count() or 1


def threads(text: str) -> int:
    return whole(1, max_threads(), " (NUMBA_NUM_THREADS)")(text)


positive = real()
workers = whole(1)
steps = whole(1)


def add_overrides(parser: argparse.ArgumentParser, note: str = "") -> None:
    """``--set KEY=VALUE`` and ``--unset KEY``, the scene overrides of every command that reads a scene."""
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scene key, validated like the file: --set discretisation.dx=0.01; an "
                             "inline table replaces a whole table: --set 'effects.viscosity={model=\"laplacian\", "
                             "mu=1e-3}'" + note)
    parser.add_argument("--unset", action="append", default=[], metavar="KEY",
                        help="remove a scene key or a whole table (its default applies), e.g. "
                             "--unset effects.viscosity; applied before --set")


def overrides(args: argparse.Namespace) -> dict[str, str | None]:
    """The scene overrides of ``add_overrides`` as parse_scene takes them (None: remove the key)."""
    return parse_overrides(args.set, args.unset)
