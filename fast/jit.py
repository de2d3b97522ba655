"""How the fast engine's loops are compiled: each loop over particles two ways, the build chosen by
the loop's length at each call (docs/architecture.md, the fast engine's performance notes).

A parallel loop (Numba ``prange`` over the threads) pays a thread launch at every call, and with
another job on a core it waits for that core. Below ``PARALLEL_FROM`` items the launch costs more
than the threads save, so the loop runs its serial build (``prange`` as ``range``). Measured on the
shipped dam break (2 cores, OpenMP threading layer, medians of 5 x 100 steps), parallel against
serial per step: N = 1 220: 0.69 against 0.60-0.68 ms; N = 2 336: 1.21 against 1.75 ms; N = 3 645:
1.50 against 2.25 ms. With another process holding one core: N = 1 220: 1.33 against 0.89 ms,
N = 2 336: 4.2 against 1.9 ms. The serial build also compiles in about 0.4 of the parallel one's time
(the dam break's first step with an empty cache: 9.3 against 24 s), which a small scene's first run
and the test suite feel most.

Both builds release the GIL (``nogil``): the run driver writes its outputs on a thread of its own
while the steps run (sph/driver/output.py: Writer).

Both builds give the same particle-by-particle arithmetic; only a reduction over particles (the
energy budget's sums) may differ in its last bits, and a run of N particles always takes the same
build, so a resumed run stays bit-identical.
"""

from __future__ import annotations

import hashlib
from functools import update_wrapper
from pathlib import Path
from types import FunctionType
from typing import Any, Callable

import numba

PARALLEL_FROM = 2000  # loops over at least this many items run in parallel (measured above)


def source_digest() -> str:
    """Eight hex digits of the fast engine's source. Numba's disk cache checks only the file that
    defines a loop, not the helpers it inlines from other files (numba/numba#1833): after an edit to
    kernels.py a cached loop in forces.py would keep the old kernel. The digest in every build's name
    makes any edit to this package a new cache entry."""
    text = b"".join(path.read_bytes() for path in sorted(Path(__file__).parent.glob("*.py")))
    return hashlib.sha256(text).hexdigest()[:8]


SOURCE = source_digest()


def _renamed(func: FunctionType, suffix: str) -> FunctionType:
    """A copy of ``func`` under another qualified name. Numba's disk cache files a function by its
    name and code, not by its compile options (numba/numba#6845: a parallel and a serial build of
    one function would load each other's machine code), so each build gets its own name, and the
    name carries the source digest."""
    copy = FunctionType(func.__code__, func.__globals__, func.__name__, func.__defaults__, func.__closure__)
    copy.__kwdefaults__, copy.__module__ = func.__kwdefaults__, func.__module__
    copy.__qualname__ = f"{func.__qualname__}_{suffix}"
    return copy


class Loop:
    """A loop over particles (or points), compiled on first use as a parallel and a serial build,
    both cached on disk; a call runs the parallel build when its first argument has at least
    ``PARALLEL_FROM`` rows."""

    def __init__(self, func: FunctionType, fastmath: Any = False):
        self.parallel = numba.njit(cache=True, parallel=True, nogil=True, fastmath=fastmath)(
            _renamed(func, f"parallel_{SOURCE}"))
        self.serial = numba.njit(cache=True, nogil=True, fastmath=fastmath)(_renamed(func, f"serial_{SOURCE}"))
        update_wrapper(self, func)

    def __call__(self, *args):
        build = self.parallel if len(args[0]) >= PARALLEL_FROM else self.serial
        return build(*args)


def loop(func: FunctionType | None = None, *, fastmath: Any = False) -> Loop | Callable[[FunctionType], Loop]:
    """Decorator: ``@loop`` or ``@loop(fastmath=FASTMATH)`` for a function whose loops are ``prange``
    over its first argument's rows (or over chunks of them, fast/density.py): the build follows that
    length."""
    if func is None:
        return lambda f: Loop(f, fastmath)
    return Loop(func, fastmath)
