"""Near-coincident particles: finite forces at r -> 0, no NaN, and the particles separate.

A periodic 2-D box of fluid at rest (16 x 16 particles, c0 = 10 m/s, artificial viscosity 0.1, no
gravity). Two starts, each built from the lattice and given as fluid.particles:

- a pair: one particle moved to 1e-8 dx from its neighbour (its own site left empty);
- a random cluster: four neighbouring particles moved to random points within 0.05 dx of their
  centre (seeded).

At r -> 0 every kernel here has W'(0) = 0, so grad W_ij -> 0 and the pair force vanishes linearly
in r rather than blowing up; the artificial viscosity's denominator r^2 + 0.01 h^2 stays finite. The
coincident particles sit at a density peak; the pressure gradient around them pushes them apart, the
separation growing exponentially from 1e-8 dx. Checks: finite accelerations at the start, no NaN (the
run completes under the watchdog), and, for the Wendland kernels, the smallest distance among the moved
particles at the end above 0.5 dx. The cubic spline and Gaussian are run too (default profile) and
reported: they keep the particles paired (see the case's notes).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

import sph
from sph.driver.engines import make_engine
from sph.driver.plotting import pyplot
from sph.verification.case import Check, Context, Outcome, markdown_table, save_figure, single_thread

NAME = "coincident"
TITLE = "Near-coincident particles: finite forces, no NaN, they separate"
WHAT = ("A periodic box of fluid at rest (16 x 16, c0 = 10 m/s, alpha = 0.1, no gravity) started with two "
        "particles 1e-8 dx apart, and with a random cluster of four particles within 0.05 dx (fast engine). "
        "Checks: finite accelerations at t = 0, the run completes under the watchdog (no NaN) for every kernel, "
        "and with the Wendland kernels the smallest distance among the moved particles at the end is above 0.5 dx.")

DX, N_SIDE, C0 = 0.1, 16, 10.0
T_END = {"quick": 2.0, "default": 2.0, "full": 4.0}
KERNELS = {"quick": ("wendland_c2",), "default": ("wendland_c2", "wendland_c4", "cubic_spline", "gaussian")}
SEPARATING = ("wendland_c2", "wendland_c4")  # the kernels held to the separation bound (see the notes)
BOUND_SEPARATION = 0.5  # dx


def lattice() -> np.ndarray:
    g = (np.arange(N_SIDE) + 0.5) * DX
    return np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)


def starts(seed: int = 1) -> dict[str, tuple[np.ndarray, list[int]]]:
    """Positions and the indices of the moved particles, for the pair and the cluster."""
    x = lattice()
    i = (N_SIDE // 2) * N_SIDE + N_SIDE // 2
    pair = x.copy()
    pair[i + 1] = pair[i] + [1e-8 * DX, 0.0]
    rng = np.random.default_rng(seed)
    k = (N_SIDE // 3) * N_SIDE + N_SIDE // 3
    members = [k, k + 1, k + N_SIDE, k + N_SIDE + 1]
    cluster = x.copy()
    centre = x[members].mean(axis=0)
    angle = rng.uniform(0.0, 2 * np.pi, len(members))
    radius = 0.05 * DX * np.sqrt(rng.uniform(size=len(members)))
    cluster[members] = centre + np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
    return {"pair": (pair, [i, i + 1]), "cluster": (cluster, members)}


def scene(particles: Path, kernel: str, t_end: float) -> sph.Scene:
    return sph.parse_scene({
        "scene": {"name": f"coincident_{particles.stem}", "dimension": 2, "t_end": t_end},
        "discretisation": {"dx": DX, "kernel": kernel},
        "domain": {"lower": [0.0, 0.0], "upper": [N_SIDE * DX] * 2, "periodic": [True, True]},
        "fluid": {"rho0": 1000.0, "particles": str(particles)},
        "effects": {"pressure": {"c0": C0}, "viscosity": {"model": "artificial", "alpha": 0.1}},
        "output": {"every": t_end / 40}})


def min_distance(x: np.ndarray, members: list[int]) -> float:
    """Smallest distance among the given particles (by id), with the periodic minimum image."""
    p = x[members]
    box = N_SIDE * DX
    diff = p[:, None] - p[None]
    diff -= box * np.round(diff / box)
    d = np.linalg.norm(diff, axis=-1)
    return float(np.min(d[~np.eye(len(members), dtype=bool)]))


def run(ctx: Context) -> Outcome:
    t_end = ctx.pick(T_END["quick"], T_END["default"], T_END["full"])
    checks, rows, metrics, histories = [], [], {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for kernel in ctx.pick(KERNELS["quick"], KERNELS["default"]):
            for start, (x, members) in starts().items():
                path = Path(tmp) / f"{start}.npz"
                np.savez(path, x=x, v=np.zeros_like(x), m=np.full(len(x), 1000.0 * DX**2))
                s = scene(path, kernel, t_end)
                a0 = make_engine(ctx.engine, s).evaluate(sph.make_state(s)).a
                with single_thread():
                    result = sph.simulate(s, engine=ctx.engine)
                d = np.array([min_distance(snap.x, members) for snap in result.snapshots]) / DX
                t = np.array([snap.t for snap in result.snapshots])
                histories[(kernel, start)] = (t, d)
                tag = f"{kernel}_{start}"
                a_max = float(np.max(np.linalg.norm(a0, axis=1)))
                checks.append(Check(f"{tag}_finite_forces", 1.0 if np.all(np.isfinite(a0)) else 0.0, 1.0,
                                    sense=">=", note=f"all accelerations finite at t = 0 (max |a| = {a_max:.3g} m/s^2)"))
                if kernel in SEPARATING:
                    checks.append(Check(f"{tag}_separation", float(d[-1]), BOUND_SEPARATION, sense=">=",
                                        note=f"smallest distance among the moved particles at t = {t[-1]:.3g} s, "
                                             f"in dx (start {d[0]:.2g})"))
                half = d >= BOUND_SEPARATION
                t_sep = float(t[np.argmax(half)]) if half.any() else float("nan")
                rows.append([kernel, start, f"{d[0]:.2g}", f"{a_max:.3g}", f"{t_sep:.3g}", f"{d[-1]:.3f}",
                             f"{result.records[-1]['max_density_error']:.3g}"])
                metrics[tag] = {"start_distance_dx": float(d[0]), "end_distance_dx": float(d[-1]),
                                "time_to_half_dx": t_sep, "a_max_start": a_max, "steps": result.steps}
    table = markdown_table(["kernel", "start", "d0 / dx", "max abs(a) at t = 0 [m/s^2]",
                            "first t with d >= 0.5 dx [s]", "d(t_end) / dx", "max abs(rho/rho0 - 1) at t_end"], rows)
    notes = ("Finite forces and no NaN are required of every kernel; the separation bound of the Wendland "
             "kernels only. Measured: with the cubic spline and the (truncated) Gaussian at h/dx = 1.3 the pair "
             "and the cluster stay within a few thousandths of dx for the whole run: their W'(r) ~ W''(0) r "
             "repulsion near r = 0 is too weak against the surrounding pressure to pull them apart, the "
             "pairing the Wendland kernels were chosen to resist (Dehnen & Aly 2012, MNRAS 425, 1068: kernels "
             "with a non-negative Fourier transform are stable against pairing). The shipped scenes use "
             "wendland_c2.")
    return Outcome(checks=checks, table=table, figures=[save_figure(plot(histories), ctx, "coincident.png")],
                   metrics=metrics, notes=notes)


def plot(histories):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for (kernel, start), (t, d) in histories.items():
        ax.semilogy(t, d, "-" if start == "pair" else "--", label=f"{kernel}, {start}")
    ax.axhline(BOUND_SEPARATION, color="k", lw=0.8, ls=":")
    ax.set(xlabel="t [s]", ylabel="smallest distance among the moved particles / dx",
           title="Near-coincident particles separate")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
