"""Remake docs/images/dam_break.png and dam_break_front.png: the shipped dam break at dx = 0.02 m
(a/dx = 50) on the fast engine, and its surge front against Martin & Moyce (1952).

    python3 docs/make_readme_figure.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import sph  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    scene = sph.load_scene(ROOT / "scenes" / "dam_break_2d.toml",
                           {"discretisation.dx": "0.02", "output.every": "0.01"})
    result = sph.simulate(scene, engine="fast", progress=True)
    times = (0.0, 0.4, 0.8, 1.2, 1.6, 1.916)
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.0), sharex=True, sharey=True, layout="constrained")
    vmax = 2 * scene.fluid.rho0 * 9.81 * 2.0  # twice the initial bottom pressure; impact peaks saturate
    for ax, t in zip(axes.ravel(), times):
        snap = min(result.snapshots, key=lambda s: abs(s.t - t))
        fluid = ~snap.is_wall
        ax.scatter(snap.x[snap.is_wall, 0], snap.x[snap.is_wall, 1], s=0.5, c="0.6", lw=0)
        sc = ax.scatter(snap.x[fluid, 0], snap.x[fluid, 1], s=1.5, c=snap.p[fluid], cmap="viridis",
                        vmin=0, vmax=vmax, lw=0)
        ax.set(aspect="equal", title=f"t = {snap.t:.2f} s")
    fig.colorbar(sc, ax=axes, label="pressure [Pa]", shrink=0.8, extend="max")
    fig.suptitle(f"Dam break (scenes/dam_break_2d.toml at dx = 0.02 m), {result.state.n_fluid:,} fluid "
                 "particles, fast engine, coloured by pressure")
    out = ROOT / "docs" / "images" / "dam_break.png"
    fig.savefig(out, dpi=90)
    print(f"wrote {out}")

    # the surge front, measured as the verification case does (verification/cases/dam_break.py)
    from sph.verification.cases import dam_break
    dx = scene.discretisation.dx
    g = float(np.linalg.norm(scene.effects.gravity.g))
    t, x = dam_break.front(result.snapshots, dx)
    data = dam_break.measurements()
    err, _ = dam_break.front_error(t, x, g, data["martin_moyce_n2_2"])
    fig = dam_break.plot(t * np.sqrt(2 * g / dam_break.A), x / dam_break.A, data, dx)
    fig.axes[0].set_title(f"Dam break: surge front (mean error over 1 <= T <= 3: {100 * err:.1f} %)")
    out = ROOT / "docs" / "images" / "dam_break_front.png"
    fig.savefig(out, dpi=90)
    print(f"wrote {out}; front error {100 * err:.2f} % over 1 <= T <= 3, {result.steps} steps")


if __name__ == "__main__":
    main()
