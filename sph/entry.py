"""The ``sph`` console script: Ctrl-C is answered from the very first moment, imports included.

The command's modules (NumPy, Numba, SciPy, matplotlib) take seconds to import. A Ctrl-C then must
not raise: a KeyboardInterrupt that lands inside a C extension's own import is turned into an
``ImportError`` by that extension (NumPy's ``PyCapsule_Import`` does) and would reach the user as a
traceback. So while they import, SIGINT ends the process at once with one line and exit status 130
(nothing has been written yet); afterwards, and at any moment outside a run's own signal handling,
the KeyboardInterrupt is caught below. ``sph.cli`` does the work.
"""

from __future__ import annotations

import sys

EXIT_INTERRUPTED = 130  # as the shell reports a Ctrl-C

try:
    import os
    import signal
except KeyboardInterrupt:  # a Ctrl-C in the millisecond before the handler below is set (a hostile test found it)
    print("sph: interrupted", file=sys.stderr, flush=True)
    sys.exit(EXIT_INTERRUPTED)


def _interrupted() -> int:
    print("sph: interrupted", file=sys.stderr, flush=True)
    return EXIT_INTERRUPTED


def _exit_at_once(signum: int, frame: object) -> None:
    """SIGINT during the imports: no state to save, so end now rather than raise inside an import."""
    os._exit(_interrupted())


# Set when this module is imported, not when main() is called: the console script that pip writes
# imports main and then runs a regular expression over sys.argv[0] before calling it, and a Ctrl-C in
# that moment raised a KeyboardInterrupt in the wrapper, with a traceback (a hostile test met it).
_PYTHON_HANDLER = signal.signal(signal.SIGINT, _exit_at_once)


def main(argv: list[str] | None = None) -> int:
    signal.signal(signal.SIGINT, _exit_at_once)  # again, for a second call in one process
    try:
        from sph.cli import main as cli_main  # the heavy imports, under the handler above
    finally:
        signal.signal(signal.SIGINT, _PYTHON_HANDLER if _PYTHON_HANDLER is not None else signal.SIG_DFL)
    try:
        return cli_main(argv)
    except KeyboardInterrupt:
        return _interrupted()


if __name__ == "__main__":
    sys.exit(main())
