"""Dam break in 2-D against Martin & Moyce (1952): a hard case through wall impact and overturning.

A water column of width a = 1 m and height 2a is released in a 4a x 3a tank (scenes/dam_break_2d.toml:
Adami walls, c0 = 20 sqrt(2 g 2a), delta-SPH: continuity density with Fourtakas et al. (2019)
diffusion, delta = 0.2, and artificial viscosity alpha = 0.05, half what the plain method needs;
negative pressure clamped).
The run goes to t = 6 sqrt(a/g): the surge reaches the far wall near T = t sqrt(2 g/a) = 3.3, runs
up it and falls back as an overturning wave. Checks:

- the run completes (the watchdog would stop it with a diagnosis);
- max (rho/rho0 - 1) over the fluid at every output below 3 %: the compression weak compressibility
  allows (c0 >= 10 U gives (U/c0)^2 = 1 % in steady flow; the impacts add water-hammer peaks
  ~ U/c0 for a few particles). Only rho > rho0 counts: a density below rho0 (at the free surface
  with summation density, from the kernel's missing support) is not compression;
- no fluid particle ever outside the tank (particle penetration);
- the surge front Z = x_front/a against the measured T = t sqrt(2 g / a): the mean relative error over
  the measurements with 1 <= T <= 3, below 10 % (the bound in the data file). x_front is the
  largest x of a fluid particle plus dx/2 (each particle stands for a dx-wide slice of water);
- the energy budget closes: from t = 0.1 s on, |E(t) - E(0) - W_viscosity(t) - W_walls(t) - W_diffusion(t)|
  (sph/core/budget.py: the artificial viscosity's, the wall particles' pressure's and the density
  diffusion's booked work) at every output below 1 % of the potential energy released over the run.
  The viscosity takes most of it; the residual is the time integration's error.

Data: verification/data/martin_moyce_1952.toml (Martin & Moyce 1952, Phil. Trans. R. Soc. A 244, 312,
n^2 = 2; Koshizuka & Oka 1996 beside it for the plot), copied from the project brief with its header.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sph.core.files import InputError, read_toml
from sph.driver.plotting import pyplot
from sph.verification.case import SCENES, Check, Context, Outcome, markdown_table, save_figure, timed_simulation

NAME = "dam_break"
TITLE = "Dam break 2-D: stable through impact and overturning, surge front against Martin & Moyce (1952)"
WHAT = ("Water column a x 2a (a = 1 m) released in a 4a x 3a tank (scenes/dam_break_2d.toml, fast engine: "
        "delta-SPH with Fourtakas diffusion, alpha = 0.05) to t = 6 sqrt(a/g). Checks that the run completes, "
        "that the compression max(rho/rho0 - 1) stays below 3 % at every output, that no fluid particle "
        "leaves the tank, and that the surge-front position x/a follows Martin & Moyce's measurements (mean "
        "relative error over 1 <= T <= 3 below 10 %, T = t sqrt(2 g / a)), and that the energy budget closes: "
        "from t = 0.1 s on, E(t) - E(0) less the booked work (viscosity, walls, diffusion) within 1 % of the "
        "potential energy released over the run.")

SCENE = SCENES / "dam_break_2d.toml"
DATA = Path(__file__).resolve().parents[1] / "data" / "martin_moyce_1952.toml"
A = 1.0                                                 # column width [m] in the shipped scene
PROFILES = {"quick": 0.1, "default": 0.05, "full": 0.025}  # dx: a/dx = 10, 20, 40 particles across
T_RANGE = (1.0, 3.0)
BOUNDS = {"front_error": 0.10, "compression": 0.03, "outside": 0, "budget": 0.01}
BUDGET_FROM = 0.1  # [s]: the budget is checked from here on
# The shipped scene runs delta-SPH (continuity density, Fourtakas diffusion) at alpha = 0.05; the plain
# method (the lecture's summation density) needs alpha = 0.1 to keep the compression below 3 %.
PLAIN = {"discretisation.density": None, "effects.density_diffusion": None, "effects.viscosity.alpha": "0.1"}


def measurements() -> dict[str, dict[str, np.ndarray]]:
    data = read_toml(DATA, "measured data file")
    out = {}
    for name, table in data.items():
        try:
            t, z = (np.array(table[k], dtype=float) for k in ("T", "Z"))
        except (KeyError, TypeError, ValueError):
            raise InputError(DATA, "each series needs T and Z as lists of numbers", name) from None
        if t.ndim != 1 or t.shape != z.shape or not (np.all(np.isfinite(t)) and np.all(np.isfinite(z))):
            raise InputError(DATA, f"T and Z must be finite and of one length, got {t.shape} and {z.shape}", name)
        out[name] = {"T": t, "Z": z}
    return out


def front(snapshots, dx: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, x_front) at every output: the largest fluid x plus half a particle spacing."""
    t = np.array([s.t for s in snapshots])
    x = np.array([s.x[~s.is_wall, 0].max() + 0.5 * dx for s in snapshots])
    return t, x


def front_error(t: np.ndarray, x: np.ndarray, g: float, measured: dict[str, np.ndarray]) -> tuple[float, np.ndarray]:
    """Mean |Z_sim - Z_exp| / Z_exp over the measurements with T in T_RANGE, and the per-point errors."""
    T_sim, Z_sim = t * math.sqrt(2 * g / A), x / A
    use = (measured["T"] >= T_RANGE[0]) & (measured["T"] <= T_RANGE[1])
    Z_at = np.interp(measured["T"][use], T_sim, Z_sim)
    rel = (Z_at - measured["Z"][use]) / measured["Z"][use]
    return float(np.mean(np.abs(rel))), rel


def run(ctx: Context) -> Outcome:
    dx = ctx.pick(PROFILES["quick"], PROFILES["default"], PROFILES["full"])
    scene, result, seconds = timed_simulation(SCENE, {"discretisation.dx": repr(dx), "output.every": "0.01"},
                                              ctx.engine)
    g = float(np.linalg.norm(scene.effects.gravity.g))
    rho0 = scene.fluid.rho0
    box = scene.walls.container
    lower, upper = np.array(box.lower), np.array(box.upper)
    compression = max(float(np.max(s.rho[~s.is_wall] / rho0 - 1.0)) for s in result.snapshots)
    outside = max(int(np.count_nonzero(np.any((s.x[~s.is_wall] < lower) | (s.x[~s.is_wall] > upper), axis=1)))
                  for s in result.snapshots)
    finite = all(np.all(np.isfinite(s.x)) and np.all(np.isfinite(s.v)) for s in result.snapshots)
    t, x = front(result.snapshots, dx)
    data = measurements()
    err, rel = front_error(t, x, g, data["martin_moyce_n2_2"])
    mach = max(float(np.max(np.linalg.norm(s.v[~s.is_wall], axis=1))) for s in result.snapshots) / scene.c0
    d = result.diagnostics
    released = float(d["gravitational"][0] - d["gravitational"][-1])
    budget = float(np.max(np.abs(d["budget_residual"][d["t"] >= BUDGET_FROM]))) / released
    viscous = float(-d["work_viscosity"][-1])

    checks = [
        Check("completed", 1.0 if finite and result.state.t >= scene.scene.t_end * (1 - 1e-9) else 0.0, 1.0,
              sense=">=", note=f"reached t = {result.state.t:.4g} s = {result.state.t * math.sqrt(g / A):.3g} "
                               "sqrt(a/g) with finite positions and velocities"),
        Check("compression", compression, BOUNDS["compression"],
              note="max over the outputs (every 0.01 s) and fluid particles of rho/rho0 - 1"),
        Check("particles_outside_tank", float(outside), BOUNDS["outside"],
              note="largest number of fluid particles outside the tank at any output"),
        Check("front_error", err, BOUNDS["front_error"],
              note=f"mean |Z - Z_exp| / Z_exp over Martin & Moyce's {len(rel)} points with 1 <= T <= 3"),
        Check("energy_budget", budget, BOUNDS["budget"],
              note=f"max |E - E(0) - sum W| from t = {BUDGET_FROM:g} s, of the {released:.0f} J/m released; the "
                   f"viscosity took {viscous:.0f} J/m ({100 * viscous / released:.1f} %)"),
    ]
    m = data["martin_moyce_n2_2"]
    use = (m["T"] >= T_RANGE[0]) & (m["T"] <= T_RANGE[1])
    T_sim = t * math.sqrt(2 * g / A)
    rows = [[f"{T:.2f}", f"{Z:.2f}", f"{np.interp(T, T_sim, x / A):.3f}", f"{100 * r:+.1f}"]
            for T, Z, r in zip(m["T"][use], m["Z"][use], rel)]
    table = (f"a/dx = {A / dx:.0f}: {result.summary['fluid_particles']} fluid particles, {result.steps} steps, "
             f"{seconds:.1f} s; max Mach {mach:.3f}\n\n"
             + markdown_table(["T", "Z measured", "Z simulated", "error %"], rows))
    figures = [save_figure(plot(T_sim, x / A, data, dx), ctx, "dam_break_front.png")]
    metrics = {"dx": dx, "a_over_dx": A / dx, "steps": result.steps, "seconds": seconds,
               "fluid_particles": result.summary["fluid_particles"], "front_error": err,
               "front_relative_errors": rel.tolist(), "compression": compression, "max_mach": mach,
               "front_T": T_sim.tolist(), "front_Z": (x / A).tolist(), "released": released,
               "work_viscosity": -viscous, "budget_residual_fraction": budget}
    notes = ("The simulated front leads the measurement at early times (T < 1): the experiment's gate took "
             "time to lift and the plate had friction; the data file's advice is to compare from T = 1.")
    return Outcome(checks=checks, table=table, figures=figures, metrics=metrics, notes=notes)


def plot(T_sim, Z_sim, data, dx):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(T_sim, Z_sim, "C0-", label=f"SPH, a/dx = {A / dx:.0f}")
    ax.plot(data["martin_moyce_n2_2"]["T"], data["martin_moyce_n2_2"]["Z"], "ks", ms=5,
            label="Martin & Moyce (1952), n^2 = 2")
    ax.plot(data["koshizuka_oka_1996"]["T"], data["koshizuka_oka_1996"]["Z"], "C3^", ms=5,
            label="Koshizuka & Oka (1996), experiment")
    ax.axvspan(*T_RANGE, color="0.9", zorder=0, label="compared (1 <= T <= 3)")
    ax.set(xlabel="T = t sqrt(2 g / a)", ylabel="Z = x_front / a", xlim=(0, 4), ylim=(1, 4.2),
           title="Dam break: surge front")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
