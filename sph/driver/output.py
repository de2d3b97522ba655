"""Run folders and files that are never half-written (docs/architecture.md, outputs).

Every file goes to a temporary name in the same folder and is renamed into place, so an
interrupted run leaves either the old file or the new one, never a torn one.
"""

from __future__ import annotations

import datetime as _dt
import errno
import io
import json
import os
import queue
import re
import shutil
import subprocess
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator
from xml.sax.saxutils import quoteattr

import numpy as np
from pyevtk.hl import imageToVTK, pointsToVTK

from sph.core.schema import SceneError

REPO = Path(__file__).resolve().parents[2]  # the checkout: sph/driver/output.py
_UMASK = os.umask(0o022)
os.umask(_UMASK)


def git_revision() -> tuple[str, bool]:
    """(short sha or "nogit", dirty flag) of the checkout this package runs from."""
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                             text=True, timeout=5, check=True).stdout.strip()
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO,
                                    capture_output=True, text=True, timeout=5).stdout.strip())
        return sha or "nogit", dirty
    except (OSError, subprocess.SubprocessError):
        return "nogit", False


def check_out(root: str | Path) -> Path:
    """The nearest existing folder at or above ``root`` (--out), which must be a folder, not a file."""
    root = Path(root)
    probe = next((p for p in (root, *root.parents) if p.exists()), Path("."))
    if not probe.is_dir():
        raise SceneError("--out", f"{probe} is a file, not a folder: give a folder for the run folders "
                         f"(it is created if it does not exist)")
    return probe


def new_run_folder(root: str | Path, name: str) -> Path:
    """Create reports/<UTC yyyymmdd-hhmmss>-<sha>-<name>/, never reusing an existing folder."""
    root = Path(root)
    check_out(root)
    root.mkdir(parents=True, exist_ok=True)
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d-%H%M%S")
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "run"
    base = f"{stamp}-{git_revision()[0]}-{slug}"
    for k in range(1, 1000):
        folder = root / (base if k == 1 else f"{base}-{k}")
        try:
            folder.mkdir()
            return folder
        except FileExistsError:
            continue
    raise RuntimeError(f"could not create a new run folder under {root}")


def check_free_space(root: str | Path, needed: int) -> None:
    """Refuse to start a run whose outputs would not fit on the disk holding ``root``."""
    probe = check_out(root)
    free = shutil.disk_usage(probe).free
    if needed > free:
        raise OSError(errno.ENOSPC, f"the run's outputs need about {needed / 1e6:.0f} MB and {probe} has "
                      f"{free / 1e6:.0f} MB free; free space, choose another --out, or write fewer outputs "
                      f"(output.every, output.formats)")


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it into place when the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp makes 0600; the final file gets the usual mode
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as fh:  # on the disk before the rename, so a power cut leaves
            os.fsync(fh.fileno())          # the old file or the new one, never an empty one
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json(path: str | Path, data: object) -> None:
    write_text(path, json.dumps(data, indent=2, default=json_default) + "\n")


def json_default(obj: object) -> object:
    """NumPy scalars and arrays as plain JSON values (json.dumps' ``default``)."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


IN_MEMORY = 1 << 24  # bytes: an .npz up to this size is zipped in memory and written at once


def write_npz(path: str | Path, **arrays: np.ndarray) -> None:
    """An uncompressed .npz, never half-written. NumPy's zip writer makes a small write and a seek
    per header and array; on a file that cost a 1 200-particle snapshot 1.2 ms, in memory 0.4 ms,
    so files up to IN_MEMORY bytes are built in memory (a large checkpoint streams to the file)."""
    with atomic_path(path) as tmp:
        if sum(np.asarray(a).nbytes for a in arrays.values()) <= IN_MEMORY:
            buffer = io.BytesIO()
            np.savez(buffer, **arrays)
            tmp.write_bytes(buffer.getbuffer())
        else:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)


def _vtk_fields(point_data: dict[str, np.ndarray], shape: tuple[int, ...]) -> dict[str, object]:
    """pyevtk's form: scalars as arrays, vectors as 3 padded components, each reshaped to ``shape``."""
    out: dict[str, object] = {}
    for name, values in point_data.items():
        values = np.asarray(values, dtype=float)
        if values.ndim == 2:
            comps = [values[:, a] if a < values.shape[1] else np.zeros(len(values)) for a in range(3)]
            out[name] = tuple(np.ascontiguousarray(c.reshape(shape)) for c in comps)
        else:
            out[name] = np.ascontiguousarray(values.reshape(shape))
    return out


def write_vtu(path: str | Path, x: np.ndarray, point_data: dict[str, np.ndarray]) -> None:
    """Particles as a VTK unstructured grid of points (ParaView), through pyevtk."""
    coords = [np.ascontiguousarray(x[:, a]) if a < x.shape[1] else np.zeros(len(x)) for a in range(3)]
    with atomic_path(path) as tmp:
        pointsToVTK(str(tmp.with_suffix("")), *coords, data=_vtk_fields(point_data, (len(x),)))


def write_vti(path: str | Path, lower: np.ndarray, spacing: float, shape: tuple[int, ...],
              point_data: dict[str, np.ndarray]) -> None:
    """The step-6 grid as a VTK image (ParaView). Arrays are (M,) or (M, d), grid points in C order."""

    full = tuple(shape) + (1,) * (3 - len(shape))
    origin = tuple(float(lower[a]) if a < len(lower) else 0.0 for a in range(3))
    with atomic_path(path) as tmp:
        imageToVTK(str(tmp.with_suffix("")), origin=origin, spacing=(spacing,) * 3,
                   pointData=_vtk_fields(point_data, full))


def pvd_text(entries: list[tuple[float, str]]) -> str:
    """ParaView's collection XML: one DataSet per (simulated time, file relative to the .pvd)."""
    rows = "".join(f'    <DataSet timestep="{float(t)!r}" part="0" file={quoteattr(name)}/>\n'
                   for t, name in entries)
    return ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
            f"  <Collection>\n{rows}  </Collection>\n</VTKFile>\n")


def write_pvd(path: str | Path, entries: list[tuple[float, str]]) -> None:
    """A .pvd collection, rewritten whole and renamed into place: it always lists files that exist."""
    write_text(path, pvd_text(entries))


class Writer:
    """A run's outputs and checkpoints worked out and written on a thread of their own while the run steps
    on: the diagnostics and the durable write (the fsync alone about 1 ms an output) overlap the next
    steps, whose compiled loops release the GIL. One job at a time, in order: ``submit`` first waits for
    the job before it, so at most one output's arrays are held, and a checkpoint, itself a job, is
    written after every output it names. A job's error (a full disk) is raised by the next ``submit`` or
    ``wait``, in the run's thread, as if the write had been made there; the driver waits before its
    report and on any other way out of the run (``join_quietly``), so that no write outlives it.

    The thread serves every output of the run and ends with ``close`` (``join_quietly`` closes too): a
    thread started per output cost the run 0.3 ms an output to start, a point of the driver's share on
    the hydrostatic column."""

    def __init__(self) -> None:
        self._thread: threading.Thread | None = None
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._idle = threading.Event()
        self._idle.set()
        self._error: BaseException | None = None
        self._step = 0
        self.failed_at: int | None = None  # the step of the output whose writing failed

    def submit(self, job: Callable[[], None], step: int) -> None:
        """Write ``job`` (the output of ``step``) once the job before it is written."""
        self.wait()
        self._step = step
        if self._thread is None:
            self._thread = threading.Thread(target=self._serve, name="sph-writer", daemon=True)
            self._thread.start()
        self._idle.clear()
        self._jobs.put(job)

    def _serve(self) -> None:
        while (job := self._jobs.get()) is not None:
            try:
                job()
            except BaseException as e:  # handed to the run's thread by wait()
                self._error = e
            finally:
                self._idle.set()

    def close(self) -> None:
        """Wait for the pending job (raising its error) and end the thread."""
        try:
            self.wait()
        finally:
            if self._thread is not None:
                self._jobs.put(None)
                self._thread.join()
                self._thread = None

    def join_quietly(self) -> None:
        """Block until the pending job is written, dropping its error, and end the thread: for a run
        that stops on another error (or a second Ctrl-C), which is the one to report; no write
        outlives the run."""
        try:
            self.close()
        except BaseException:
            pass

    def wait(self) -> None:
        """Block until the pending job is written; raise its error, if it had one."""
        self._idle.wait()
        if self._error is not None:
            error, self._error = self._error, None
            self.failed_at = self._step
            raise error
