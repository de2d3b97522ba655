"""Effective viscosity of a configuration: a decaying shear wave run with a scene's discretisation,
sound speed, viscosity and density remedies, its decay rate turned into a kinematic viscosity.

A periodic box of side L carries u_x = U sin(k y), k = 2 pi / L. The Navier-Stokes equations keep
the shape and decay it as exp(-nu k^2 t), with no pressure gradient and no density change, so the
fitted rate of the wave's amplitude A(t) = (2 / N) sum_i u_x,i sin(k y_i) gives nu = rate / k^2. A
physical viscosity (laplacian, morris) must come back as mu / rho0; Monaghan's artificial viscosity,
which the lecture does not have, is a numerical one whose size this case measures. Monaghan (2005,
Rep. Prog. Phys. 68, 1703, sec. 4.2) gives its continuum limit as alpha h c0 / (2 (d + 2)) (alpha h c0 / 8
in 2-D) when every pair is viscous; the form here acts only on approaching pairs (v_ij . x_ij < 0), so
a shear flow feels a part of it: the ratio to Monaghan's figure is what the case reports.

The wave runs the scene's own dx, h/dx, kernel, formulation, integrator, c0, viscosity, density
method and particle shifting; Fourtakas's diffusion has no hydrostatic part without gravity and runs as Molteni's (the
same delta). Gravity, walls and a damped start are left out: they are not part of the viscosity.
"""

from __future__ import annotations

import math

import numpy as np

import sph
from sph.core.scene import Scene, parse_scene, scene_table
from sph.driver.plotting import pyplot
from sph.driver.result import RunResult
from sph.verification.case import SCENES, Check, Context, Outcome, markdown_table, save_figure, single_thread
from sph.verification.cases.dam_break import PLAIN
from sph.verification.cases.taylor_green import PLAIN as TAYLOR_GREEN_PLAIN

NAME = "effective_viscosity"
TITLE = "Effective viscosity: a decaying shear wave at a scene's settings, its decay rate as a viscosity"
WHAT = ("A shear wave u_x = U sin(2 pi y / L) in a periodic box of side L = 32 dx (U = c0 / 100), run with a "
        "scene's discretisation, c0, viscosity, density remedies and particle shifting (no gravity, no walls), until the exact "
        "amplitude would have fallen to exp(-1/2). The amplitude A(t) = (2/N) sum_i u_x,i sin(k y_i) is fitted by "
        "least squares, log A = log A0 - rate t, and nu_eff = rate / k^2. Physical viscosities (morris, laplacian) "
        "must return mu / rho0 within 5 %; the artificial viscosity's nu_eff is reported against Monaghan's "
        "(2005) continuum figure alpha h c0 / (2 (d + 2)) and against the committed baseline.")

PER_SIDE = 32          # particles along the box: L = 32 dx, the wave spans 32 dx (about 12 supports at h/dx 1.3)
MACH = 0.01            # U / c0: the flow stays incompressible to 1e-4
DECAY = 0.5            # run until the exact amplitude has fallen by exp(-DECAY)
OUTPUTS = 20
BOUND_PHYSICAL = 0.05  # |nu_eff / (mu / rho0) - 1| for a physical viscosity

# the configurations measured: (tag, scene file, overrides)
QUICK = (("dam_break_2d", "dam_break_2d.toml", {}),
         ("taylor_green_2d", "taylor_green_2d.toml", {}))
DEFAULT = QUICK + (
    ("dam_break_2d_dx0.025", "dam_break_2d.toml", {"discretisation.dx": "0.025"}),
    ("dam_break_2d_plain", "dam_break_2d.toml", PLAIN),  # summation density at the alpha = 0.1 it needs
    ("taylor_green_2d_plain", "taylor_green_2d.toml", TAYLOR_GREEN_PLAIN),  # summation density, morris, no shift
)


def shear_wave(scene: Scene) -> Scene:
    """The shear wave at ``scene``'s settings (see the module docstring)."""
    t = scene_table(scene)
    d, dx = scene.dim, scene.discretisation.dx
    side = PER_SIDE * dx
    c0 = scene.effects.pressure.c0
    nu = scene.kinematic_viscosity
    if nu is None:
        raise ValueError(f"{scene.scene.name}: no viscosity to measure")
    k = 2 * math.pi / side
    t_end = DECAY / (nu * k * k)
    effects = {"pressure": {**t["effects"]["pressure"], "clamp_negative": False},
               "viscosity": t["effects"]["viscosity"]}
    diffusion = t["effects"].get("density_diffusion")
    if diffusion:
        effects["density_diffusion"] = {**diffusion, "model": "molteni"}  # no gravity: Fourtakas = Molteni
    if "particle_shifting" in t["effects"]:
        effects["particle_shifting"] = t["effects"]["particle_shifting"]
    velocity = [f"{MACH * c0!r} * sin(2 * pi * y / {side!r})"] + ["0"] * (d - 1)
    table = {"scene": {"name": f"{scene.scene.name}_shear_wave", "dimension": d, "t_end": t_end,
                       "description": f"shear wave at the settings of {scene.scene.name}"},
             "discretisation": t["discretisation"], "time": t["time"],
             "domain": {"lower": [0.0] * d, "upper": [side] * d, "periodic": [True] * d},
             "fluid": {"rho0": scene.fluid.rho0, "block": [{"lower": [0.0] * d, "upper": [side] * d,
                                                            "velocity": velocity}]},
             "effects": effects, "output": {"every": t_end / OUTPUTS}}
    return parse_scene(table, source=f"shear wave of {scene.source}")


def amplitude(wave: Scene, snap) -> float:
    """A = (2 / N) sum_i u_x,i sin(k y_i) over the particles."""
    k = 2 * math.pi / wave.domain.upper[1]
    return float(2.0 * np.mean(snap.v[:, 0] * np.sin(k * snap.x[:, 1])))


def measure(wave: Scene, result: RunResult) -> dict:
    """The fitted decay rate and nu_eff = rate / k^2, with the amplitude series."""
    k = 2 * math.pi / wave.domain.upper[1]
    t = np.array([s.t for s in result.snapshots])
    a = np.array([amplitude(wave, s) for s in result.snapshots])
    rate = -float(np.polyfit(t, np.log(a), 1)[0])
    return {"t": t, "amplitude": a, "rate": rate, "nu": rate / k**2, "k": k}


def effective(path, overrides: dict[str, str], engine: str) -> dict:
    """The configuration's effective viscosity, with what it is compared to."""
    scene = sph.load_scene(path, overrides)
    wave = shear_wave(scene)
    with single_thread():
        result = sph.simulate(wave, engine=engine)
    out = measure(wave, result)
    out.update(scene=scene, wave=wave, reference=scene.kinematic_viscosity,
               physical=scene.effects.viscosity.model != "artificial",
               particles=result.state.n, steps=result.steps, seconds=result.wall_time)
    return out


def plot(ctx: Context, runs: dict[str, dict]) -> str:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k, (tag, r) in enumerate(runs.items()):
        ax.plot(r["t"] / r["t"][-1], r["amplitude"] / r["amplitude"][0], "o-", ms=3, lw=0.6, color=f"C{k}",
                label=f"{tag}: nu_eff = {r['nu']:.3g} m^2/s, {r['nu'] / r['reference']:.3f} of the reference")
    s = np.linspace(0.0, 1.0, 50)  # every run ends where its reference viscosity has decayed it by exp(-DECAY)
    ax.plot(s, np.exp(-DECAY * s), "k-", lw=1, label="reference: mu / rho0, or alpha h c0 / (2 (d + 2))")
    ax.set(xlabel="t / t_end", ylabel="A(t) / A(0)", yscale="log", title="shear-wave amplitude")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, ctx, "effective_viscosity.png")


def run(ctx: Context) -> Outcome:
    runs = {tag: effective(SCENES / file, overrides, ctx.engine)
            for tag, file, overrides in (QUICK if ctx.quick else DEFAULT)}
    checks, rows, metrics = [], [], {}
    for tag, r in runs.items():
        visc = r["scene"].effects.viscosity
        setting = f"alpha {visc.alpha:g}" if visc.model == "artificial" else f"mu {visc.mu:g}"
        reference = r["reference"]
        ratio = r["nu"] / reference
        metrics[tag] = {"nu_eff": r["nu"], "rate": r["rate"], "reference": reference, "ratio": ratio,
                        "model": visc.model, "h": r["scene"].discretisation.h, "c0": r["scene"].effects.pressure.c0,
                        "particles": r["particles"], "steps": r["steps"], "seconds": r["seconds"]}
        if r["physical"]:
            checks.append(Check(f"{tag}_nu_error", abs(ratio - 1), BOUND_PHYSICAL,
                                note=f"{visc.model}: nu_eff {r['nu']:.4g} against mu / rho0 = {reference:.4g} m^2/s"))
        else:
            checks.append(Check(f"{tag}_nu_ratio", ratio, 1.0, note=f"artificial, alpha h c0 / (2(d+2)) = "
                                f"{reference:.4g} m^2/s; nu_eff {r['nu']:.4g} (acts on approaching pairs only)"))
        rows.append([tag, f"{visc.model}, {setting}", r["scene"].discretisation.density, f"{r['scene'].discretisation.h:.4g}",
                     f"{r['scene'].effects.pressure.c0:g}", f"{r['nu']:.4g}", f"{reference:.4g}", f"{ratio:.3f}",
                     r["particles"], r["steps"], f"{r['seconds']:.2f}"])
    table = markdown_table(["configuration", "viscosity", "density", "h [m]", "c0 [m/s]", "nu_eff [m^2/s]",
                            "mu/rho0 or Monaghan [m^2/s]", "ratio", "N", "steps", "wall [s]"], rows)
    return Outcome(checks=checks, table=table, figures=[plot(ctx, runs)], metrics=metrics)
