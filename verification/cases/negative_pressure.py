"""Free surface with negative pressure: clumping without clamp_negative, a regular surface with it.

Summation density rho_i = sum_j m_j W_ij misses the part of the kernel outside the fluid, so a
free-surface particle has rho < rho0 and the Tait equation gives p < 0: a tension that pulls
surface particles together (the tensile instability; Swegle et al. 1995, Monaghan 2000), and they
clump into pairs and strings. Clamping p to >= 0 (``effects.pressure.clamp_negative``) removes the
tension at the surface.

The dam break (scenes/dam_break_2d.toml) with the plain method (summation density, whose deficit
the clamp is about, at alpha = 0.1; the shipped scene runs delta-SPH) is run twice, clamped and
unclamped. The measure of particle disorder is the smallest distance between two fluid particles
over all outputs, in dx (a lattice has 1; clumping drives it towards 0). Checks: the clamped run
stays above 0.25 dx; the unclamped run falls below 0.1 dx (the instability is real and the measure
sees it).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from sph.driver.plotting import pyplot
from sph.verification.case import SCENES, Check, Context, Outcome, markdown_table, save_figure, timed_simulation
from sph.verification.cases.dam_break import PLAIN

NAME = "negative_pressure"
TITLE = "Negative pressure at the free surface: clumping unclamped, a regular surface clamped"
WHAT = ("The dam break (scenes/dam_break_2d.toml, fast engine, plain: summation density, alpha = 0.1) run with "
        "and without clamp_negative. "
        "Summation density is deficient at the free surface, so unclamped surface particles get p < 0 and "
        "clump. The disorder measure is the smallest fluid pair distance over all outputs, in dx: the "
        "clamped run must stay above 0.25 dx, the unclamped run must fall below 0.1 dx.")

SCENE = SCENES / "dam_break_2d.toml"
PROFILES = {"quick": (0.1, 1.0), "default": (0.05, 1.916), "full": (0.025, 1.916)}  # dx, t_end
BOUNDS = {"clamped": 0.25, "unclamped": 0.1}


def min_pair_distance(x: np.ndarray) -> float:
    distance, _ = cKDTree(x).query(x, k=2)
    return float(distance[:, 1].min())


def run(ctx: Context) -> Outcome:
    dx, t_end = ctx.pick(PROFILES["quick"], PROFILES["default"], PROFILES["full"])
    checks, rows, metrics, finals = [], [], {}, {}
    for clamp in (True, False):
        tag = "clamped" if clamp else "unclamped"
        scene, result, seconds = timed_simulation(
            SCENE, {**PLAIN, "discretisation.dx": repr(dx), "scene.t_end": repr(t_end), "output.every": "0.02",
                    "effects.pressure.clamp_negative": "true" if clamp else "false"}, ctx.engine)
        history = np.array([min_pair_distance(s.x[~s.is_wall]) / dx for s in result.snapshots])
        p_min = min(float(s.p[~s.is_wall].min()) for s in result.snapshots)
        finals[tag] = result.snapshots[-1]
        worst = int(np.argmin(history))
        sense = ">=" if clamp else "<="
        checks.append(Check(f"{tag}_min_pair_distance", float(history.min()), BOUNDS[tag], sense=sense,
                            note=f"smallest fluid pair distance / dx over the outputs (at t = "
                                 f"{result.snapshots[worst].t:.3g} s); min p = {p_min:.3g} Pa"))
        rows.append([tag, f"{history.min():.3f}", f"{history[-1]:.3f}", f"{p_min:.4g}", result.steps, f"{seconds:.1f}"])
        metrics[tag] = {"min_pair_distance_dx": float(history.min()), "final_min_pair_distance_dx": float(history[-1]),
                        "p_min": p_min, "steps": result.steps, "seconds": seconds,
                        "history": history.tolist(), "t": [s.t for s in result.snapshots]}
    table = markdown_table(["run", "min pair distance / dx (all outputs)", "at the end", "min p [Pa]", "steps",
                            "wall time [s]"], rows)
    return Outcome(checks=checks, table=table, metrics=metrics,
                   figures=[save_figure(plot(finals, dx), ctx, "negative_pressure.png")])


def plot(finals, dx):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    for ax, (tag, snap) in zip(axes, finals.items()):
        fluid = ~snap.is_wall
        size = max(1.0, 3000.0 / fluid.sum())
        ax.scatter(snap.x[snap.is_wall, 0], snap.x[snap.is_wall, 1], s=size, c="0.7", lw=0)
        sc = ax.scatter(snap.x[fluid, 0], snap.x[fluid, 1], s=size, c=snap.p[fluid], cmap="coolwarm", lw=0)
        ax.set(aspect="equal", title=f"{tag}, t = {snap.t:.3g} s, dx = {dx:g} m", xlabel="x [m]")
        fig.colorbar(sc, ax=ax, label="p [Pa]", shrink=0.8)
    axes[0].set_ylabel("y [m]")
    fig.tight_layout()
    return fig
