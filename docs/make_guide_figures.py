"""Remake the figures of docs/guide.md (docs/images/guide_*.png) with the harness itself.

    NUMBA_NUM_THREADS=1 python3 docs/make_guide_figures.py            # all of them, a few minutes
    NUMBA_NUM_THREADS=1 python3 docs/make_guide_figures.py kernels    # one of them
    python3 docs/make_guide_figures.py --out DIR shapes neighbours    # elsewhere (the guide test does)

Every figure prints the numbers the guide quotes. Small runs, one thread:

- shapes:        W, W' and the Laplacian of every kernel against q; the lecture's Gaussian beside the normalised one
- neighbours:    one particle's support, its neighbours and the cells the fast engine searches
- dam_break:     snapshots of scenes/lecture_2d.toml, the lecture's method (fast engine)
- kernels:       h/dx and the kernel: lattice sum, density and pressure-gradient errors (reference engine)
- c0:            the sound speed against the density variation of the dam break (fast engine)
- dt:            the time step against stability, hydrostatic column at fixed dt, and its particles (fast engine)
- formulations:  lecture and monaghan hydrostatic columns (fast engine, verification/cases/hydrostatic.py)
- momentum, energy: the verification cases' own figures (verification/cases/momentum.py, energy.py)

The experiments run on scenes of their own, docs/scenes/*.toml (frozen copies of the shipped column
and dam break), or on scenes/lecture_2d.toml, so that a change to a shipped physical scene does not
change the guide's numbers.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import sph  # noqa: E402
from sph.driver.animate import frame_strip  # noqa: E402
from sph.driver.engines import make_engine  # noqa: E402
from sph.fast.cells import make_grid  # noqa: E402
from sph.reference import forces  # noqa: E402
from sph.reference.density import summation_density  # noqa: E402
from sph.reference.forces import Fields  # noqa: E402
from sph.reference.kernels import KERNELS, make_kernel  # noqa: E402
from sph.reference.pairs import find_pairs  # noqa: E402
from sph.verification.case import Context, single_thread  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
IMAGES = ROOT / "docs" / "images"
SCENES = ROOT / "scenes"
OWN = ROOT / "docs" / "scenes"  # the guide's own scenes


def save(fig, out: Path, name: str) -> None:
    path = out / name
    fig.savefig(path, dpi=100)
    plt.close(fig)
    print(f"  wrote {path}")


# ---- the kernels' shapes ---------------------------------------------------------------------------

def shapes_figure(out: Path) -> None:
    """W, dW/dq and the Laplacian of every kernel against q = r/h (2-D, h = 1: W in units of 1/h^2),
    and the lecture's Gaussian exp(-q^2), as written, beside the normalised exp(-q^2)/pi (slip 2)."""
    q = np.linspace(0.0, 3.2, 641)
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.0))
    for name in KERNELS:
        k = make_kernel(name, 2, 1.0)
        axes[0].plot(q, k.W(q), label=name)
        axes[1].plot(q, k.dWdr(q), label=name)
        axes[2].plot(q, k.lapW(q), label=name)
        if name == "gaussian":
            axes[2].plot(q, k.d2Wdr2(q), "C0--", lw=1, label="gaussian W'' alone (the lecture)")
        zero = q[1:][np.diff(np.sign(k.lapW(q))) != 0]
        print(f"  {name:13} W(0) = {k.W(0.0):.4f} / h^2, support {k.support:g} h, lapW changes sign at q = "
              + ", ".join(f"{z:.3f}" for z in zero[:1]))
    gauss = make_kernel("gaussian", 2, 1.0)
    axes[3].plot(q, np.exp(-q**2), "k-", label="lecture: exp(-q^2), integral pi h^2")
    axes[3].plot(q, gauss.W(q), "C0-", label="normalised: exp(-q^2) / (pi h^2), integral 1")
    axes[3].axvline(3.0, color="0.5", ls=":", lw=1, label="truncation q_max = 3")
    titles = ("W(q) h^2", "dW/dr h^3", "Laplacian W'' + W'/r, h^4 (2-D; slip 3)",
              "the Gaussian: the lecture's and the normalised")
    for ax, title in zip(axes, titles):
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_xlabel("q = r / h")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, out, "guide_kernel_shapes.png")
    print(f"  the lecture's Gaussian at q = 0 is {1.0:.4f}, the normalised {gauss.W(0.0):.4f} / h^2 (1/pi)")


# ---- neighbours and cells --------------------------------------------------------------------------

def neighbours_figure(out: Path) -> None:
    """scenes/lecture_2d.toml at t = 0: one fluid particle, its support circle and neighbours, and the
    fast engine's cell grid (fast/cells.py: make_grid, cells of edge >= the support), the 3 x 3 block
    of cells its neighbour search visits shaded."""
    scene = sph.load_scene(SCENES / "lecture_2d.toml")
    state = sph.make_state(scene)
    support = scene.discretisation.support
    grid = make_grid(state.x, support, scene.periodic, np.array(scene.domain.lower), np.array(scene.domain.upper))
    i = int(np.argmin(np.linalg.norm(state.x - [0.2125, 0.1125], axis=1)))
    r = np.linalg.norm(state.x - state.x[i], axis=1)
    near = (r < support) & (np.arange(state.n) != i)
    cell = np.floor((state.x[i] - grid.lower[:2]) / grid.edge[:2]).astype(int)
    fig, ax = plt.subplots(figsize=(8.5, 6.5))
    for a, b in ((0, 1), (1, 0)):  # the cell lines of each axis
        for k in range(int(grid.count[a]) + 1):
            c = grid.lower[a] + k * grid.edge[a]
            span = (grid.lower[b], grid.lower[b] + grid.count[b] * grid.edge[b])
            ax.plot(*((c, c), span)[::1 if a == 0 else -1], color="0.75", lw=0.6)
    x0, y0 = grid.lower[:2] + (cell - 1) * grid.edge[:2]
    ax.add_patch(plt.Rectangle((x0, y0), 3 * grid.edge[0], 3 * grid.edge[1], color="C1", alpha=0.15,
                               label="the 3 x 3 cells searched"))
    ax.scatter(*state.x[state.is_wall].T, s=6, c="0.55", label="wall particles (dummy)")
    ax.scatter(*state.x[state.fluid & ~near].T, s=6, c="C0", label="fluid particles")
    ax.scatter(*state.x[near].T, s=14, c="C3", label=f"neighbours j: r_ij < {support:.4g} m ({near.sum()})")
    ax.scatter(*state.x[i], s=40, c="k", marker="x", label=f"particle i = {state.id[i]}")
    ax.add_patch(plt.Circle(state.x[i], support, fill=False, color="C3", lw=1.2))
    ax.set(aspect="equal", xlim=(-0.12, 1.12), ylim=(-0.12, 0.87), xlabel="x [m]", ylabel="y [m]")
    ax.set_title(f"lecture_2d: support 3h = {support:.4g} m, cells {grid.edge[0]:.4g} x {grid.edge[1]:.4g} m "
                 f"({grid.count[0]} x {grid.count[1]})", fontsize=10)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    save(fig, out, "guide_neighbours.png")
    inside = np.all((state.x >= [x0, y0]) & (state.x < [x0 + 3 * grid.edge[0], y0 + 3 * grid.edge[1]]), axis=1)
    print(f"  particle {state.id[i]}: {near.sum()} neighbours ({np.sum(near & state.is_wall)} wall); the 3 x 3 "
          f"cells hold {inside.sum() - 1} other particles of {state.n - 1}; cell edge {grid.edge[0]:.4g} m "
          f">= support {support:.4g} m")


# ---- the dam break, the lecture's method -----------------------------------------------------------

def dam_break_figure(out: Path) -> None:
    """scenes/lecture_2d.toml run to its end (fast engine); five snapshots drawn as sph animate draws them."""
    scene = sph.load_scene(SCENES / "lecture_2d.toml")
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp, single_thread():
        result = sph.simulate(scene, engine="fast", out=tmp, progress=False)
        frame_strip(result.folder, out / "guide_dam_break.png", (0.0, 0.2, 0.4, 0.6, 1.0))
    print(f"  wrote {out / 'guide_dam_break.png'}")
    d = result.diagnostics
    front = [float(s.x[~s.is_wall, 0].max()) for s in result.snapshots]
    print(f"  {result.steps} steps, {time.perf_counter() - start:.0f} s; front x = "
          + ", ".join(f"{x:.3f}" for x in front[::4]) + " m at t = "
          + ", ".join(f"{t:.2f}" for t in d["t"][::4]) + f" s; max compression {d['rho_max'].max() / 1000 - 1:.4f}")


# ---- h/dx and the kernel ---------------------------------------------------------------------------

def _periodic_lattice(n_side: int, jitter: float, kernel: str, h_over_dx: float, mass: str):
    """A 2-D periodic box of n_side^2 particles (dx = 1/n_side), jittered by a fraction of dx."""
    table = {
        "scene": {"name": "lattice", "dimension": 2, "t_end": 1.0},
        "discretisation": {"dx": 1.0 / n_side, "h_over_dx": h_over_dx, "kernel": kernel},
        "domain": {"lower": [0.0, 0.0], "upper": [1.0, 1.0], "periodic": [True, True]},
        "fluid": {"rho0": 1000.0, "mass": mass, "jitter": jitter, "seed": 3,
                  "block": [{"lower": [0.0, 0.0], "upper": [1.0, 1.0]}]},
        "effects": {"pressure": {"c0": 10.0}},
    }
    scene = sph.parse_scene(table)
    return scene, sph.make_state(scene)


def kernels_figure(out: Path) -> None:
    """Three errors against h/dx for each kernel, on a 32 x 32 periodic lattice (reference engine):
    (a) the density of the regular lattice with m = rho0 dx^2 ('volume' masses): S0 - 1;
    (b) the density of the lattice jittered by 0.2 dx, rest_density masses: rms of rho/rho0 - 1;
    (c) the pressure acceleration of p = P sin(2 pi x) on the jittered lattice (monaghan term), rms error
        against the exact -dp/dx / rho, relative to its amplitude 2 pi P / rho0;
    (d) that error against the neighbours per particle, which sets the cost of a step."""
    n_side, jitter, amplitude = 32, 0.2, 100.0
    ratios = np.round(np.arange(1.0, 2.51, 0.1), 2)
    results = {k: {"S0": [], "rho": [], "grad": [], "neighbours": []} for k in KERNELS}
    for kernel in KERNELS:
        for hdx in ratios:
            scene, state = _periodic_lattice(n_side, 0.0, kernel, hdx, "volume")
            box = np.array([1.0, 1.0])
            k = make_kernel(kernel, 2, scene.discretisation.h, scene.discretisation.q_max)
            rho = summation_density(find_pairs(state.x, k, box), state.m)
            results[kernel]["S0"].append(abs(rho.mean() / 1000.0 - 1))
            scene, state = _periodic_lattice(n_side, jitter, kernel, hdx, "rest_density")
            pairs = find_pairs(state.x, k, box)
            rho = summation_density(pairs, state.m)
            results[kernel]["rho"].append(float(np.sqrt(np.mean((rho / 1000.0 - 1) ** 2))))
            p = amplitude * np.sin(2 * np.pi * state.x[:, 0])
            a = forces.pressure_monaghan(pairs, Fields(state.m, rho, p, state.v))
            exact = -2 * np.pi * amplitude * np.cos(2 * np.pi * state.x[:, 0]) / rho
            results[kernel]["grad"].append(float(np.sqrt(np.mean((a[:, 0] - exact) ** 2))
                                                 / (2 * np.pi * amplitude / 1000.0)))
            results[kernel]["neighbours"].append(len(pairs) / state.n)
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5))
    axes = axes.ravel()
    titles = ("(a) regular lattice, m = rho0 dx^2: |rho/rho0 - 1| = |S0 - 1|",
              f"(b) jittered lattice ({jitter:g} dx): rms(rho/rho0 - 1)",
              "(c) jittered: rms error of -grad(p)/rho, p = P sin(2 pi x)")
    for ax, key, title in zip(axes, ("S0", "rho", "grad"), titles):
        for kernel in KERNELS:
            ax.semilogy(ratios, np.maximum(results[kernel][key], 1e-16), "o-", ms=3, label=kernel)
        ax.axvline(1.3, color="0.5", ls=":", lw=1)
        ax.set_xlabel("h / dx")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3, which="both")
    for kernel in KERNELS:  # the same errors at equal cost: neighbours per particle
        axes[3].loglog(results[kernel]["neighbours"], results[kernel]["grad"], "o-", ms=3, label=kernel)
    axes[3].set_xlabel("neighbours per particle (cost of a step ~ this)")
    axes[3].set_title("(d) = (c) against the neighbour count", fontsize=9)
    axes[3].grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    axes[0].set_ylabel("error")
    fig.suptitle(f"Kernel width and kernel, {n_side} x {n_side} periodic lattice, reference engine "
                 "(dotted: the scenes' h/dx = 1.3)", fontsize=10)
    fig.tight_layout()
    save(fig, out, "guide_kernels.png")
    for kernel in KERNELS:
        r = results[kernel]
        for hdx in (1.0, 1.3, 2.0):
            n = int(np.argmin(np.abs(ratios - hdx)))
            print(f"  {kernel:13} h/dx {hdx:.1f}: |S0-1| {r['S0'][n]:.3g}, jittered rho rms {r['rho'][n]:.3g}, "
                  f"grad rms {r['grad'][n]:.3g}, neighbours {r['neighbours'][n]:.1f}")
        best = int(np.argmin(r["grad"]))
        print(f"  {kernel:13} smallest gradient error {r['grad'][best]:.3g} at h/dx = {ratios[best]:.1f}")


# ---- c0 and the density variation ------------------------------------------------------------------

def c0_figure(out: Path) -> None:
    """The shipped dam break (dx = 0.0625 m) to t = 1 s with c0 = 2.5, 5, 10 and 20 U: the largest compression max rho/rho0 - 1 of the fluid, before the surge reaches the
    far wall (x = 4 m) and over the whole run (the impact), against (U/c0)^2 (Bernoulli: p ~ rho U^2)
    and U/c0 (an impact: p ~ rho c0 U), U = sqrt(2 g 2a) = 6.26 m/s the largest free-fall speed."""
    t_end, far_wall = 1.0, 4.0
    U = float(np.sqrt(2 * 9.81 * 2.0))
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5))
    rows = []
    for factor in (2.5, 5.0, 10.0, 20.0):
        c0 = round(factor * U, 2)
        scene = sph.load_scene(OWN / "dam_break_2d.toml", {
            "effects.pressure.c0": repr(c0), "scene.t_end": repr(t_end), "output.every": "0.01"})
        start = time.perf_counter()
        with single_thread():
            result = sph.simulate(scene, engine="fast")
        d = result.diagnostics
        compression = d["rho_max"] / scene.fluid.rho0 - 1
        front = np.array([s.x[~s.is_wall, 0].max() for s in result.snapshots])
        hit = float(d["t"][np.argmax(front >= far_wall - 1.5 * scene.discretisation.dx)])
        before = d["t"] < hit
        line, = left.plot(d["t"], compression, label=f"c0 = {c0:g} m/s (U/c0 = {U / c0:.2f})")
        left.axvline(hit, color=line.get_color(), ls=":", lw=0.8)
        rows.append((c0, float(compression[before].max()), float(compression.max()), float(compression[0]),
                     hit, float(d["max_speed"].max()), result.steps, time.perf_counter() - start))
    left.set_xlabel("t [s]")
    left.set_ylabel("max rho/rho0 - 1 over the fluid")
    left.set_yscale("log")
    left.set_title("compression of the dam break (dotted: the surge reaches the far wall)", fontsize=10)
    left.legend(fontsize=8)
    left.grid(alpha=0.3, which="both")
    c0s = np.array([r[0] for r in rows])
    right.loglog(c0s, [r[1] for r in rows], "o", label="max before the surge hits the far wall")
    right.loglog(c0s, [r[2] for r in rows], "^", label="max over the run (the impact)")
    right.loglog(c0s, [r[3] for r in rows], "s", mfc="none", label="t = 0 (hydrostatic start, g 2a / c0^2)")
    grid = np.geomspace(c0s.min() / 1.3, c0s.max() * 1.3, 30)
    right.loglog(grid, (U / grid) ** 2, "k--", lw=1, label="(U / c0)^2")
    right.loglog(grid, 0.5 * U / grid, "k:", lw=1, label="U / (2 c0)")
    right.axvline(10 * U, color="0.5", ls="-", lw=0.5)
    right.set_xlabel("c0 [m/s]")
    right.set_ylabel("max rho/rho0 - 1")
    right.set_title("density variation against c0 (grey line: c0 = 10 U)", fontsize=10)
    right.legend(fontsize=8)
    right.grid(alpha=0.3, which="both")
    fig.tight_layout()
    save(fig, out, "guide_c0.png")
    for c0, before, peak, first, hit, vmax, steps, wall in rows:
        print(f"  c0 {c0:7.4g} m/s: max compression before the impact {before:.4f} ((U/c0)^2 = {(U / c0) ** 2:.4f}), "
              f"over the run {peak:.4f} (U/c0 = {U / c0:.3f}), t = 0: {first:.4f}; far wall reached at "
              f"t = {hit:.2f} s; max |v| {vmax:.3g} m/s, {steps} steps, {wall:.0f} s")


# ---- dt and stability ------------------------------------------------------------------------------

def dt_figure(out: Path) -> None:
    """The hydrostatic column at dx = 0.05 m (200 fluid particles) with a fixed dt = f x 0.25 h / c0
    (the acoustic bound of sph/core/timestep.py at |v| = 0), symplectic Euler, to t = 0.5 s: max |v| over
    the fluid, in units of sqrt(g H), until the run blows up (non-finite, or |v| > 10 c0: this script's own
    criterion, looser than the run watchdog's |v| > c0, so that the blow-up itself is seen)."""
    factors = (0.5, 1.0, 2.0, 4.0, 6.0, 7.0, 8.0, 12.0, 16.0)
    t_end = 0.5
    pictures = {}
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.3))
    rows = []
    for f in factors:
        scene = sph.load_scene(OWN / "column_2d.toml", {"discretisation.dx": "0.05"})
        bound = 0.25 * scene.discretisation.h / scene.c0
        dt = f * bound
        state = sph.make_state(scene)
        engine = make_engine("fast", scene)
        scale = float(np.sqrt(9.81 * 1.0))
        t, speed, blown = [0.0], [0.0], None
        with single_thread():
            for n in range(1, int(round(t_end / dt)) + 1):
                last = state.copy()
                engine.step(state, dt)
                v = float(np.sqrt(np.max(np.einsum("ij,ij->i", state.v[state.fluid], state.v[state.fluid]))))
                if n % max(1, int(round(0.0025 / dt))) == 0 or not np.isfinite(v) or v > 10 * scene.c0:
                    t.append(state.t)
                    speed.append(v / scale)
                if not np.isfinite(v) or v > 10 * scene.c0:
                    blown = state.t
                    break
        if f in PICTURED:  # the particles at the end, or at the last step whose state was still finite
            pictures[f] = (state if blown is None else last, blown, scene)
        left.semilogy(t[1:], np.maximum(speed[1:], 1e-6), label=f"dt = {f:g} x bound")
        rows.append((f, dt, blown, float(np.nanmax(speed)), state.step))
    left.set_xlabel("t [s]")
    left.set_ylabel("max |v| / sqrt(g H)")
    left.set_title("hydrostatic column, dx = 0.05 m, fixed dt (bound = 0.25 h / c0)", fontsize=10)
    left.legend(fontsize=8)
    left.grid(alpha=0.3, which="both")
    fs = [r[0] for r in rows]
    right.semilogy(fs, [min(r[3], 1e4) for r in rows], "o-")
    for f, _, blown, peak, _ in rows:
        if blown is not None:
            right.annotate(f"blew up\nt = {blown:.3f} s", (f, min(peak, 1e4)), fontsize=7,
                           textcoords="offset points", xytext=(-20, -28))
    right.axvline(1.0, color="0.5", ls=":", lw=1)
    right.set_xlabel("dt / (0.25 h / c0)")
    right.set_ylabel("largest max |v| / sqrt(g H) over the run")
    right.set_title("stability against the time step (dotted: the bound)", fontsize=10)
    right.grid(alpha=0.3, which="both")
    fig.tight_layout()
    save(fig, out, "guide_dt.png")
    dt_particles_figure(out, pictures)
    for f, dt, blown, peak, steps in rows:
        print(f"  dt = {f:g} x bound = {dt:.3g} s: largest max|v|/sqrt(gH) {peak:.3g} over {steps} steps"
              + (f", blew up at t = {blown:.4f} s" if blown is not None else ", stable to t = 0.5 s"))


PICTURED = (1.0, 7.0, 8.0)  # the dt factors whose particles are drawn


def dt_particles_figure(out: Path, pictures: dict) -> None:
    """The column's particles at 1, 7 and 8 times the dt bound, coloured by |v|: at t = 0.5 s where the
    run is stable, and at the last step before the watchdog's limit where it blows up."""
    fig, axes = plt.subplots(1, len(PICTURED), figsize=(4.2 * len(PICTURED), 5.2), sharey=True)
    for ax, f in zip(axes, PICTURED):
        state, blown, scene = pictures[f]
        speed = np.linalg.norm(state.v, axis=1)
        wall = state.is_wall
        ax.scatter(*state.x[wall].T, s=5, c="0.6")
        dots = ax.scatter(*state.x[~wall].T, s=9, c=speed[~wall], cmap="viridis",
                          norm=matplotlib.colors.LogNorm(1e-3, max(10.0, float(speed[~wall].max()))))
        when = f"t = {state.t:.4f} s, step {state.step}" + (", the last before it blew up" if blown else "")
        ax.set_title(f"dt = {f:g} x bound\n{when}", fontsize=10)
        ax.set(aspect="equal", xlim=(-0.25, 0.75), ylim=(-0.25, 1.45), xlabel="x [m]")
        print(f"  dt = {f:g} x bound: {when}; max |v| {speed[~wall].max():.3g} m/s")
    axes[0].set_ylabel("y [m]")
    fig.colorbar(dots, ax=list(axes), label="|v| [m/s]", shrink=0.8)
    save(fig, out, "guide_dt_particles.png")


# ---- the two formulations --------------------------------------------------------------------------

def formulations_figure(out: Path) -> None:
    """The shipped 2-D hydrostatic column (Adami walls, 1 s) in both formulations: binned pressure
    against height, averaged over the second half, with rho0 g (H - y) and twice it
    (verification/cases/hydrostatic.py: settle and analyse)."""
    from sph.verification.cases.hydrostatic import analyse, settle

    fig, ax = plt.subplots(figsize=(6.5, 5.0))
    for formulation, marker in (("monaghan", "o"), ("lecture", "s")):
        start = time.perf_counter()
        with single_thread():
            scene, result = settle(OWN / "column_2d.toml", "adami", 1.0, formulation=formulation)
        p = analyse(f"2d_adami_{formulation}", scene, result)
        ax.plot(p.pressure / 1e3, p.height, marker, ms=4, label=f"{formulation}: fit p_floor = "
                f"{p.fit_ratio:.3f} rho0 g H")
        print(f"  {formulation}: settled bottom pressure (interior fit, 2nd-half mean) {p.fit_ratio:.4f} x rho0 g H, "
              f"surface H = {p.surface:.4f} m, {p.steps} steps, {time.perf_counter() - start:.0f} s")
        H = p.surface
    y = np.linspace(0, H, 50)
    rho0_g = 1000.0 * 9.81
    ax.plot(rho0_g * (H - y) / 1e3, y, "k-", lw=1, label="rho0 g (H - y)")
    ax.plot(2 * rho0_g * (H - y) / 1e3, y, "k--", lw=1, label="2 rho0 g (H - y)")
    ax.set_xlabel("pressure [kPa]")
    ax.set_ylabel("height above the floor [m]")
    ax.set_title("hydrostatic_2d, Adami walls, t = 0.5-1 s average", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save(fig, out, "guide_formulations.png")


def case_figure(out: Path, case: str, profile: str, name: str) -> None:
    """Run a verification case and keep its figure (and print its checks)."""
    import importlib

    module = importlib.import_module(f"sph.verification.cases.{case}")
    with tempfile.TemporaryDirectory() as tmp:
        ctx = Context(profile=profile, figures=Path(tmp), engine="fast")
        outcome = module.run(ctx)
        shutil.copyfile(Path(tmp) / outcome.figures[0], out / name)
    print(f"  wrote {out / name} ({case} case, {profile} profile)")
    for c in outcome.checks:
        print(f"  {'pass' if c.passed else 'FAIL'} {c.metric} = {c.value:.4g} (bound {c.sense} {c.bound:.4g}) {c.note}")
    print(outcome.notes)


FIGURES = {
    "shapes": shapes_figure,
    "neighbours": neighbours_figure,
    "dam_break": dam_break_figure,
    "kernels": kernels_figure,
    "c0": c0_figure,
    "dt": dt_figure,
    "formulations": formulations_figure,
    "momentum": lambda out: case_figure(out, "momentum", "default", "guide_momentum.png"),
    "energy": lambda out: case_figure(out, "energy", "default", "guide_energy.png"),
}


def main(argv: list[str]) -> None:
    out = IMAGES
    if argv[:1] == ["--out"]:
        if len(argv) < 2:
            sys.exit("--out needs a folder")
        out, argv = Path(argv[1]), argv[2:]
    unknown = [n for n in argv if n not in FIGURES]
    if unknown:
        sys.exit(f"unknown figure {unknown[0]!r}; figures: {', '.join(FIGURES)}")
    out.mkdir(parents=True, exist_ok=True)
    for name in argv or list(FIGURES):
        start = time.perf_counter()
        print(f"{name}:")
        FIGURES[name](out)
        print(f"  ({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main(sys.argv[1:])
