"""Remake docs/images/animation_strip.png: five frames of `sph animate` on the shipped dam break
(scenes/dam_break_2d.toml as shipped, fast engine), side by side, coloured by pressure.

The frames are drawn by sph.driver.animate.frame_strip, with draw_frame, the function the animation
draws each frame with, and the animation's colour limits (the 1st to 99th percentile over all outputs).

    python3 docs/make_animation_strip.py [OUT_DIR]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import sph
from sph.driver.animate import frame_strip

ROOT = Path(__file__).resolve().parent.parent
TIMES = (0.0, 0.4, 0.8, 1.2, 1.6)  # s; the nearest output of each is drawn


def main(out_dir: Path) -> None:
    start = time.perf_counter()
    scene = sph.load_scene(ROOT / "scenes" / "dam_break_2d.toml")
    out = out_dir / "animation_strip.png"
    with tempfile.TemporaryDirectory() as tmp:
        folder = sph.simulate(scene, engine="fast", out=tmp, progress=True).folder
        ran = time.perf_counter()
        frame_strip(folder, out, TIMES)
    done = time.perf_counter()
    print(f"wrote {out}: run {ran - start:.0f} s, drawing {done - ran:.0f} s")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "images")
