"""``sph animate RUN_DIR``: a GIF (or MP4) of a run folder's snapshots, one frame per output.

It reads only what ``sph run`` leaves in the folder (scene.json and snapshots/NNNNN.npz, each
through the checked readers), so a finished, diverged or interrupted run can be watched, and a
damaged file is a one-line error, never a traceback. Every snapshot is read twice: once to fix the
colour limits over the whole run (and to find any damaged file before anything is written), once
to draw, so memory stays at one snapshot whatever the length of the run.

A 3-D run is shown as a slice (the particles within h of a plane) or a projection along an axis.
``draw_frame`` draws one frame; the animation and docs/make_animation_strip.py both use it.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from sph.core.files import InputError, read_json, read_npz
from sph.core.scene import Scene
from sph.core.schema import SceneError, build, did_you_mean
from sph.driver import options
from sph.driver.checkpoint import SCENE
from sph.driver.output import atomic_path
from sph.driver.plotting import pyplot
from sph.driver.result import SNAPSHOT_LAYOUT

AXES = "xyz"
# field -> colour bar label with its unit; the velocity components are signed
FIELDS = {"p": "p [Pa]", "rho": "rho [kg/m^3]", "speed": "|v| [m/s]", "vx": "v_x [m/s]", "vy": "v_y [m/s]",
          "vz": "v_z [m/s]"}
SIGNED = ("vx", "vy", "vz")
WRITERS = (".gif", ".mp4")
SNAPSHOT_NAME = re.compile(r"\d+\.npz")  # NNNNN.npz; not diverged.npz (the failed state has no p)
LIMIT_SAMPLE = 100_000  # fluid values per frame that enter the colour limits (a regular subsample)
PERCENTILES = (1.0, 99.0)


@dataclass(frozen=True)
class View:
    """Which particles a frame shows and which two coordinates it draws them at."""
    axes: tuple[int, int]          # (across, up) of the picture
    cut: int | None = None         # 3-D: the axis sliced through or projected along
    at: float | None = None        # a slice: the plane x[cut] = at; None with a cut: a projection
    half: float = 0.0              # a slice: particles within this distance of the plane
    near_high: bool = False        # a projection: the particles at high x[cut] are nearest (drawn last)

    def describe(self) -> str:
        if self.cut is None:
            return ""
        a = AXES[self.cut]
        if self.at is None:
            return f"projection along {a}"
        return f"slice {a} = {self.at:.4g} m (particles within h = {self.half:.3g} m)"

    def select(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(indices of the particles shown, in drawing order; their (n, 2) picture coordinates)."""
        if self.cut is None:
            index = np.arange(len(x))
        elif self.at is not None:
            index = np.flatnonzero(np.abs(x[:, self.cut] - self.at) <= self.half)
        else:
            depth = x[:, self.cut]
            index = np.argsort(depth if self.near_high else -depth, kind="stable")
        return index, x[index][:, list(self.axes)]


@dataclass
class Frame:
    """One snapshot as drawn: the particles shown, their picture coordinates and field values."""
    t: float
    xy: np.ndarray
    values: np.ndarray
    is_wall: np.ndarray


@dataclass
class Movie:
    """Everything fixed over the frames: the run, the field, the view, the colour limits."""
    folder: Path
    scene: Scene
    field: str
    view: View
    paths: list[Path]
    limits: tuple[float, float] = (0.0, 1.0)
    bounds: tuple[tuple[float, float], ...] = ((0.0, 1.0), (0.0, 1.0))  # the picture's (across, up) extent

    @property
    def cmap(self) -> str:
        return "RdBu_r" if self.field in SIGNED else "viridis"

    def frame(self, path: Path) -> Frame:
        """One snapshot read through the checked reader and cut down to the view."""
        a = read_npz(path, "snapshot", SNAPSHOT_LAYOUT, sizes={"d": self.scene.dim}, extra="*")
        index, xy = self.view.select(a["x"])
        return Frame(t=float(a["t"]), xy=xy, values=field_values(a, self.field)[index],
                     is_wall=a["is_wall"][index])


def field_values(arrays: dict[str, np.ndarray], field: str) -> np.ndarray:
    if field in ("p", "rho"):
        return arrays[field]
    v = arrays["v"]
    if field == "speed":
        return np.sqrt(np.einsum("ij,ij->i", v, v))
    return v[:, AXES.index(field[1])]


def read_scene(folder: Path) -> Scene:
    """The run folder's scene as used; SceneError (exit status 2) if ``folder`` is not a run folder."""
    if not folder.is_dir():
        raise SceneError("RUN_DIR", f"{folder} is not a folder (give a run folder that `sph run` wrote, "
                         f"e.g. reports/<stamp>-<sha>-<scene>)")
    if not (folder / SCENE).is_file():
        raise SceneError("RUN_DIR", f"{folder} has no {SCENE}: not a run folder written by `sph run`")
    try:
        return build(Scene, read_json(folder / SCENE, f"scene as used ({SCENE})"))
    except InputError:  # names its file already
        raise
    except SceneError as e:
        raise InputError(folder / SCENE, str(e)) from None


def snapshot_paths(folder: Path) -> list[Path]:
    """snapshots/NNNNN.npz in output order; SceneError if there are none (saying what there is)."""
    snaps = folder / "snapshots"
    found = sorted(p for p in snaps.glob("*.npz") if SNAPSHOT_NAME.fullmatch(p.name)) if snaps.is_dir() else []
    if found:
        return found
    others = sorted({p.suffix.lstrip(".") for p in snaps.iterdir() if p.is_file()}) if snaps.is_dir() else []
    held = (f"its snapshots/ holds only {', '.join(others)} files" if others else
            "it has no snapshots" if snaps.is_dir() else "it has no snapshots/ folder")
    raise SceneError("RUN_DIR", f"{folder}: {held}; animate needs the .npz snapshots (snapshots/NNNNN.npz) "
                     f"that `sph run` writes at every output")


def vertical_axis(scene: Scene) -> int:
    """The axis gravity acts along (the largest component), else the last axis."""
    g = scene.effects.gravity
    if g is not None and np.any(g.g):
        return int(np.argmax(np.abs(g.g)))
    return scene.dim - 1


def choose_view(scene: Scene, first: dict[str, np.ndarray], slice_at: str | None, project: str | None) -> View:
    """The view a 2-D run always has; for a 3-D run --slice AXIS=VALUE, --project AXIS, or by default
    a slice through the middle of the fluid, normal to the horizontal axis along which the domain is
    shortest (the picture shows the longer one and the vertical)."""
    d = scene.dim
    if d == 2:
        if slice_at is not None or project is not None:
            raise SceneError("--slice" if slice_at is not None else "--project",
                             "is for 3-D runs; this run is 2-D and is drawn as it is")
        return View(axes=(0, 1))
    if slice_at is not None and project is not None:
        raise SceneError("--slice", "give --slice or --project, not both")
    up = vertical_axis(scene)
    lower, upper = scene.domain.lower, scene.domain.upper
    if project is not None:
        cut = _axis("--project", project, d)
        at = None
    elif slice_at is not None:
        name, _, value = slice_at.partition("=")
        try:
            at = float(value)
        except ValueError:
            at = math.nan
        if not math.isfinite(at):
            raise SceneError("--slice", f"expected AXIS=VALUE, e.g. y=0.2, got {slice_at!r}")
        cut = _axis("--slice", name.strip(), d)
        if not lower[cut] <= at <= upper[cut]:
            raise SceneError("--slice", f"{AXES[cut]} = {at:g} m is outside the domain, which spans {AXES[cut]} "
                             f"from {lower[cut]:g} to {upper[cut]:g} m")
    else:
        across = [a for a in range(d) if a != up]
        cut = min(reversed(across), key=lambda a: upper[a] - lower[a])  # the later axis on a tie
        fluid = first["x"][~first["is_wall"], cut]
        at = 0.5 * float(fluid.min() + fluid.max()) if len(fluid) else 0.5 * (lower[cut] + upper[cut])
    rest = [a for a in range(d) if a != cut]
    axes = (rest[0], rest[1]) if rest[0] != up else (rest[1], rest[0])
    return View(axes=axes, cut=cut, at=at, half=scene.discretisation.h if at is not None else 0.0,
                near_high=cut == up)


def _axis(option: str, name: str, d: int) -> int:
    if name not in AXES[:d]:
        raise SceneError(option, f"unknown axis {name!r}; one of {', '.join(AXES[:d])}")
    return AXES.index(name)


def colour_limits(values: list[np.ndarray], field: str) -> tuple[float, float]:
    """The 1st and 99th percentile of the fluid values shown over all frames (a few extreme
    particles, e.g. an impact's pressure spike, do not wash out the rest); symmetric about 0 for a
    velocity component, so that white is at rest; widened a little if the field is uniform."""
    lo, hi = (float(q) for q in np.percentile(np.concatenate(values), PERCENTILES))
    if field in SIGNED:
        lo, hi = -max(abs(lo), abs(hi)), max(abs(lo), abs(hi))
    if hi <= lo:
        pad = 1e-6 * max(abs(lo), 1.0)
        lo, hi = lo - pad, hi + pad
    return lo, hi


def load_movie(run_dir: str | Path, field: str = "p", every: int = 1, slice_at: str | None = None,
               project: str | None = None) -> Movie:
    """Check the run folder and the options, read every frame's snapshot once (checked) and fix the
    colour limits and the picture's extent; SceneError / InputError (exit status 2) on bad input."""
    folder = Path(run_dir)
    if not isinstance(every, int) or every < 1:
        raise SceneError("--every", f"must be a whole number >= 1, got {every!r}")
    scene = read_scene(folder)
    if scene.dim == 1:
        raise SceneError("RUN_DIR", f"{folder} is a 1-D run: animate draws 2-D and 3-D runs")
    fields = [f for f in FIELDS if f not in SIGNED or AXES.index(f[1]) < scene.dim]
    if field in FIELDS and field not in fields:
        raise SceneError("--field", f"{field!r}: a {scene.dim}-D run has no velocity along {field[1]}; its "
                         f"snapshots give {', '.join(fields)}")
    if field not in fields:
        raise SceneError("--field", f"unknown field {field!r}{did_you_mean(field, fields)}; a {scene.dim}-D run's "
                         f"snapshots give {', '.join(fields)}")
    paths = snapshot_paths(folder)[::every]
    movie = Movie(folder, scene, field, View(axes=(0, 1)), paths)
    first = read_npz(paths[0], "snapshot", SNAPSHOT_LAYOUT, sizes={"d": scene.dim}, extra="*")
    movie.view = view = choose_view(scene, first, slice_at, project)
    sample = []
    for path in paths:
        f = movie.frame(path)
        fluid = f.values[~f.is_wall]
        sample.append(fluid[::max(1, len(fluid) // LIMIT_SAMPLE)])
    if not sum(len(s) for s in sample):
        if view.at is None:
            raise SceneError("RUN_DIR", f"{folder}: the snapshots hold no fluid particle to colour")
        fluid = first["x"][~first["is_wall"], view.cut]
        raise SceneError("--slice", f"no fluid particle lies within h = {view.half:.3g} m of {AXES[view.cut]} = "
                         f"{view.at:g} m in any frame (at t = 0 the fluid spans {AXES[view.cut]} from "
                         f"{fluid.min():.4g} to {fluid.max():.4g} m)")
    movie.limits = colour_limits(sample, field)
    x = first["x"]
    movie.bounds = tuple((min(scene.domain.lower[a], float(x[:, a].min())),
                          max(scene.domain.upper[a], float(x[:, a].max()))) for a in view.axes)
    return movie


def draw_frame(ax: Any, movie: Movie, frame: Frame) -> None:
    """One frame on ``ax`` (replacing the previous frame's particles): walls in grey, the fluid
    coloured by the field with the movie's fixed limits, each particle a disc of diameter dx in data
    units (so that the fluid looks continuous at any figure size), equal aspect, titled with the
    scene's name and the time."""
    plt = pyplot()
    from matplotlib.collections import EllipseCollection  # heavy, after pyplot()
    for old in list(ax.collections):  # the previous frame's particles (not ax.clear(): the axes and
        old.remove()                   # their ticks stay, which makes a frame several times faster)
    dx = movie.scene.discretisation.dx
    for part, style in ((frame.is_wall, {"facecolors": "0.6"}),
                        (~frame.is_wall, {"array": frame.values[~frame.is_wall], "cmap": movie.cmap,
                                          "norm": plt.Normalize(*movie.limits)})):
        n = int(np.count_nonzero(part))
        if n:
            ax.add_collection(EllipseCollection(np.full(n, dx), np.full(n, dx), np.zeros(n), units="xy",
                                                offsets=frame.xy[part], offset_transform=ax.transData,
                                                linewidths=0, **style))
    (x0, x1), (y0, y1) = movie.bounds
    ax.set(xlim=(x0, x1), ylim=(y0, y1), aspect="equal", xlabel=f"{AXES[movie.view.axes[0]]} [m]",
           ylabel=f"{AXES[movie.view.axes[1]]} [m]")
    digits = max(3, -math.floor(math.log10(movie.scene.output_every)))
    view = movie.view.describe()
    ax.set_title(f"{movie.scene.scene.name}   t = {frame.t:.{digits}f} s" + (f"\n{view}" if view else ""),
                 fontsize=10)


def colour_bar(fig: Any, movie: Movie, **where: Any) -> Any:
    """The colour bar of the movie's fixed limits, labelled with the field and its unit; ``where`` is
    matplotlib's ``ax=`` (the axes to take room from) or ``cax=`` (the axes to draw it in)."""
    plt = pyplot()
    mappable = plt.cm.ScalarMappable(norm=plt.Normalize(*movie.limits), cmap=movie.cmap)
    return fig.colorbar(mappable, label=FIELDS[movie.field], **where)


def frame_strip(run_dir: str | Path, out: str | Path, times: tuple[float, ...], field: str = "p",
                dpi: int = 90) -> Path:
    """The frames nearest ``times`` [s] of a run, side by side in one PNG with one colour bar (for
    pages, where a GIF does not print); drawn by draw_frame with the animation's colour limits."""
    movie = load_movie(run_dir, field=field)
    frames = [movie.frame(p) for p in movie.paths]
    plt = pyplot()
    fig, axes = plt.subplots(1, len(times), figsize=(3.1 * len(times) + 0.9, 3.2), sharey=True,
                             layout="constrained", squeeze=False)
    for ax, t in zip(axes[0], times):
        draw_frame(ax, movie, min(frames, key=lambda f: abs(f.t - t)))
        if ax is not axes[0][0]:
            ax.set_ylabel("")
    colour_bar(fig, movie, ax=list(axes[0]), shrink=0.9, pad=0.01)
    out = Path(out)
    try:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return out


def check_out(out: Path) -> None:
    """A .gif or .mp4 name, and for .mp4 an ffmpeg matplotlib can run; SceneError otherwise."""
    if out.suffix.lower() not in WRITERS:
        raise SceneError("--out", f"{out}: give a file name ending in .gif (Pillow) or .mp4 (ffmpeg)")
    if out.is_dir():
        raise SceneError("--out", f"{out} is a folder; give a file name ending in .gif or .mp4")
    if out.suffix.lower() == ".mp4":
        pyplot()
        from matplotlib.animation import FFMpegWriter  # heavy, after pyplot()
        if not FFMpegWriter.isAvailable():
            raise SceneError("--out", f"{out}: writing .mp4 needs ffmpeg, which is not on PATH; install "
                             f"it, or write a .gif (e.g. --out {out.with_suffix('.gif')})")


def write_movie(movie: Movie, out: Path, fps: float = 10.0, progress: bool = True) -> Path:
    """Draw every frame into ``out`` (.gif through Pillow, .mp4 through ffmpeg), written atomically."""
    plt = pyplot()
    from matplotlib.animation import FFMpegWriter, PillowWriter  # heavy, after pyplot()
    (x0, x1), (y0, y1) = movie.bounds
    dpi, left, right, bottom, top = 100, 0.8, 1.3, 0.6, 0.7  # margins in inches: labels, colour bar, title
    width = 4.8
    height = min(6.5, max(2.0, width * (y1 - y0) / (x1 - x0)))
    width = min(width, height * (x1 - x0) / (y1 - y0))  # the axes fit the picture's aspect
    fw, fh = (2 * math.ceil(s * dpi / 2) / dpi for s in (left + width + right, bottom + height + top))
    # fixed axes, no layout engine: every frame has the same layout, and is drawn once (not twice)
    fig = plt.figure(figsize=(fw, fh), dpi=dpi)
    ax = fig.add_axes((left / fw, bottom / fh, width / fw, height / fh))
    cax = fig.add_axes(((left + width + 0.15) / fw, bottom / fh, 0.18 / fw, height / fh))
    try:
        colour_bar(fig, movie, cax=cax)
        first = movie.frame(movie.paths[0])
        writer = PillowWriter(fps=fps) if out.suffix.lower() == ".gif" else FFMpegWriter(fps=fps)
        with (tqdm(total=len(movie.paths), unit="frame", disable=not progress or not sys.stderr.isatty(),
                   dynamic_ncols=True, mininterval=0.5) as bar,
              atomic_path(out) as tmp, writer.saving(fig, str(tmp), dpi)):
            for k, path in enumerate(movie.paths):
                draw_frame(ax, movie, first if k == 0 else movie.frame(path))
                writer.grab_frame()
                bar.update()
    finally:
        plt.close(fig)
    return out


def animate(run_dir: str | Path, field: str = "p", out: str | Path | None = None, fps: float = 10.0,
            every: int = 1, slice_at: str | None = None, project: str | None = None,
            progress: bool = True) -> Path:
    """Write an animation of a run folder's snapshots and return its path.

    ``field``: p, rho, speed (|v|), vx, vy (, vz); ``out``: a .gif (default RUN_DIR/animation.gif) or
    .mp4 (needs ffmpeg); ``every``: every K-th snapshot; 3-D runs: ``slice_at`` "AXIS=VALUE" (the
    particles within h of the plane) or ``project`` "AXIS", by default a slice through the middle of
    the fluid. Bad input raises SceneError or InputError (the CLI's exit status 2)."""
    out = Path(run_dir) / "animation.gif" if out is None else Path(out)
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise SceneError("--fps", f"must be a finite number > 0, got {fps!r}")
    check_out(out)
    movie = load_movie(run_dir, field, every, slice_at, project)
    return write_movie(movie, out, fps, progress)


def cmd_animate(args: argparse.Namespace) -> int:
    out = animate(args.run_dir, args.field, args.out, args.fps, args.every, args.slice, args.project,
                  progress=not args.quiet)
    print(f"animation: {out}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``sph animate`` on the CLI's subparsers."""
    p = sub.add_parser("animate", help="an animation (GIF or MP4) of a run folder's snapshots",
                       description="Draw every output of a run folder (finished, diverged or interrupted) as "
                                   "one frame: fluid coloured by a field with colour limits fixed over the run "
                                   "(the 1st to 99th percentile of all frames; symmetric about 0 for a velocity "
                                   "component), walls in grey. A 3-D run is shown as a slice or a projection.")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run folder that `sph run` wrote")
    p.add_argument("--field", default="p", help=f"the colour: {', '.join(FIELDS)} (vz in 3-D; speed is |v|; "
                   f"default p)")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="a .gif (Pillow) or .mp4 (needs ffmpeg) file (default RUN_DIR/animation.gif)")
    p.add_argument("--fps", type=options.positive, default=10.0, help="frames per second (default 10)")
    p.add_argument("--every", type=options.whole(1), default=1, metavar="K",
                   help="every K-th snapshot only (default 1: all)")
    view = p.add_mutually_exclusive_group()
    view.add_argument("--slice", default=None, metavar="AXIS=VALUE",
                      help="3-D: the particles within h of the plane AXIS = VALUE, e.g. y=0.2 (default: a slice "
                           "through the middle of the fluid, normal to the shorter horizontal axis of the domain)")
    view.add_argument("--project", default=None, choices=tuple(AXES), metavar="AXIS",
                      help="3-D: all particles, projected along AXIS (x, y or z)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_animate)
