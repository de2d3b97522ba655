"""Remake docs/images/animation_strip.png: five frames of `sph animate` on the shipped dam break
(scenes/dam_break_2d.toml as shipped, fast engine), side by side, coloured by pressure.

The frames are drawn by sph.driver.animate.draw_frame, the function the animation draws each frame
with, with the animation's colour limits (the 1st to 99th percentile over all outputs).

    python3 docs/make_animation_strip.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import sph
from sph.driver.animate import colour_bar, draw_frame, load_movie
from sph.driver.output import atomic_path
from sph.driver.plotting import pyplot

ROOT = Path(__file__).resolve().parent.parent
TIMES = (0.0, 0.4, 0.8, 1.2, 1.6)  # s; the nearest output of each is drawn


def draw_strip(folder: Path, out: Path) -> None:
    """The frames nearest TIMES of the run in ``folder``, in one row with one colour bar."""
    movie = load_movie(folder, field="p")
    frames = [movie.frame(p) for p in movie.paths]
    plt = pyplot()
    fig, axes = plt.subplots(1, len(TIMES), figsize=(3.1 * len(TIMES) + 0.9, 3.2), sharey=True,
                             layout="constrained")
    for ax, t in zip(axes, TIMES):
        draw_frame(ax, movie, min(frames, key=lambda f: abs(f.t - t)))
        if ax is not axes[0]:
            ax.set_ylabel("")
    colour_bar(fig, movie, ax=list(axes), shrink=0.9, pad=0.01)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)


def main() -> None:
    start = time.perf_counter()
    scene = sph.load_scene(ROOT / "scenes" / "dam_break_2d.toml")
    out = ROOT / "docs" / "images" / "animation_strip.png"
    with tempfile.TemporaryDirectory() as tmp:
        folder = sph.simulate(scene, engine="fast", out=tmp, progress=True).folder
        ran = time.perf_counter()
        draw_strip(folder, out)
    done = time.perf_counter()
    print(f"wrote {out}: run {ran - start:.0f} s, drawing {done - ran:.0f} s")


if __name__ == "__main__":
    main()
