"""The ``sph`` console script: Ctrl-C is answered from the very first moment, imports included.

The command's modules (Numba, SciPy, matplotlib) take seconds to import; a Ctrl-C then, or at any
moment outside a run's own signal handling, ends with one line and exit status 130, never a
traceback. ``sph.cli`` does the work.
"""

from __future__ import annotations

import sys

EXIT_INTERRUPTED = 130  # as the shell reports a Ctrl-C


def main(argv: list[str] | None = None) -> int:
    try:
        from sph.cli import main as cli_main  # the heavy imports, inside the guard
        return cli_main(argv)
    except KeyboardInterrupt:
        print("sph: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
