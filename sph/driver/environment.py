"""What ran where: versions, CPU, threads and the git revision, recorded in every metrics.json."""

from __future__ import annotations

import os
import platform
import sys
from importlib import metadata

from sph.driver.output import git_revision


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def environment() -> dict[str, object]:
    sha, dirty = git_revision()
    versions = {}
    for package in ("numpy", "scipy", "numba", "matplotlib", "pyevtk", "tqdm"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    try:
        import numba  # optional here: only the fast engine needs it, and it is heavy to import
        threads = numba.get_num_threads()
    except ImportError:
        threads = None
    return {"python": sys.version.split()[0], "platform": platform.platform(), "cpu": _cpu_model(),
            "cores": os.cpu_count(), "numba_threads": threads, "packages": versions,
            "git_sha": sha, "git_dirty": dirty}
