"""A long hydrostatic run on the fast engine: 10^5 steps, no drift of the column, no growth of energy.

The shipped column (scenes/hydrostatic_2d.toml: 0.5 m x 1 m, Adami walls, c0 = 30 m/s, artificial
viscosity alpha = 0.1) at dx = 0.05 m, stepped 10^5 times (10^4 in the quick profile) at a fixed
dt of 0.9 times the acoustic bound. A column at rest must stay at rest: its surface height and
centre of mass must not drift, and the kinetic energy (the standing acoustic mode left by the
start, damped by the viscosity) must not grow. Figures:

- surface drift: |H(t_end) - H(t_half)| / H, H the mean surface height over columns of particles;
- centre-of-mass drift: the largest |x_cm(t) - x_cm(t_half)| / H over the second half;
- energy growth: the mean kinetic energy of the last tenth of the run against that of the second
  tenth (<= 1 when nothing pumps energy in).
"""

from __future__ import annotations

import math

import numpy as np

import sph
from sph.core.timestep import initial_bound
from sph.driver.plotting import pyplot
from sph.verification.case import SCENES, Check, Context, Outcome, markdown_table, save_figure, timed_simulation
from sph.verification.cases.hydrostatic import column_surface

NAME = "long_hydrostatic"
TITLE = "Long hydrostatic run (10^5 steps, fast engine): no drift of the column, no growth of kinetic energy"
WHAT = ("The column of scenes/hydrostatic_2d.toml at dx = 0.05 m, 10^5 steps (quick: 10^4) at a fixed dt of "
        "0.9 times the acoustic bound. Checks that the surface height drifts by less than 0.5 % of H over the "
        "second half, the centre of mass by less than 0.5 % of H, and that the mean kinetic energy of the last "
        "tenth of the run is no more than that of the second tenth.")

SCENE = SCENES / "hydrostatic_2d.toml"
DX = 0.05
STEPS = {"quick": 10_000, "default": 100_000, "full": 100_000}
BOUNDS = {"surface_drift": 0.005, "centre_drift": 0.005, "energy_growth": 1.0}


def run(ctx: Context) -> Outcome:
    steps = ctx.pick(STEPS["quick"], STEPS["default"], STEPS["full"])
    probe = sph.load_scene(SCENE, {"discretisation.dx": repr(DX)})
    dt = 0.9 * initial_bound(probe, sph.make_state(probe).v)
    t_end = steps * dt
    scene, result, seconds = timed_simulation(
        SCENE, {"discretisation.dx": repr(DX), "time.dt": repr(dt), "scene.t_end": repr(t_end),
                "output.every": repr(t_end / 100)}, ctx.engine)
    snaps = result.snapshots
    fluid = ~snaps[0].is_wall
    box = scene.walls.container
    t = np.array([s.t for s in snaps])
    H = np.array([column_surface(s.x[fluid][:, :1], s.x[fluid, 1] - box.lower[1], np.array(box.lower[:1]), DX)
                  for s in snaps])
    centre = np.array([np.average(s.x[fluid], axis=0, weights=s.m[fluid]) for s in snaps])
    kinetic = np.array([r["kinetic"] for r in result.records])
    half = len(snaps) // 2
    H0 = float(H[0])
    surface_drift = abs(float(H[-1] - H[half])) / H0
    centre_drift = float(np.max(np.linalg.norm(centre[half:] - centre[half], axis=1))) / H0
    tenth = max(1, len(kinetic) // 10)
    early, late = float(np.mean(kinetic[tenth:2 * tenth])), float(np.mean(kinetic[-tenth:]))
    growth = late / early if early > 0 else (0.0 if late == 0 else math.inf)
    checks = [
        Check("steps", float(result.steps), float(steps), sense=">=", note=f"dt = {dt:.4g} s, t_end = {t_end:.4g} s"),
        Check("surface_drift", surface_drift, BOUNDS["surface_drift"],
              note=f"|H(end) - H(t = {t[half]:.3g} s)| / H0, H0 = {H0:.4g} m"),
        Check("centre_drift", centre_drift, BOUNDS["centre_drift"],
              note="max |x_cm(t) - x_cm(t_half)| / H0 over the second half"),
        Check("energy_growth", growth, BOUNDS["energy_growth"],
              note=f"mean kinetic energy, last tenth / second tenth ({late:.3g} / {early:.3g} J/m)"),
    ]
    table = markdown_table(["figure", "value"], [
        ["steps", result.steps], ["fluid particles", result.summary["fluid_particles"]],
        ["wall time [s]", f"{seconds:.1f}"], ["ns per particle-step", f"{1e9 * seconds / result.steps / result.state.n:.0f}"],
        ["surface height H0 -> H(end) [m]", f"{H0:.5f} -> {H[-1]:.5f}"],
        ["kinetic energy, second tenth -> last tenth [J/m]", f"{early:.3g} -> {late:.3g}"]])
    metrics = {"steps": result.steps, "dt": dt, "seconds": seconds, "surface_drift": surface_drift,
               "centre_drift": centre_drift, "energy_growth": growth, "t": t.tolist(), "H": H.tolist(),
               "kinetic": kinetic.tolist()}
    return Outcome(checks=checks, table=table, metrics=metrics,
                   figures=[save_figure(plot(t, H, kinetic), ctx, "long_hydrostatic.png")])


def plot(t, H, kinetic):
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].plot(t, H / H[0] - 1.0)
    ax[0].set(xlabel="t [s]", ylabel="H(t) / H(0) - 1", title="surface height")
    ax[1].semilogy(t[1:], np.maximum(kinetic[1:], 1e-30))
    ax[1].set(xlabel="t [s]", ylabel="kinetic energy [J/m]", title="kinetic energy")
    fig.tight_layout()
    return fig
