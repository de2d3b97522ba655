"""The run report: report.md (what ran, every parameter as used, the figures), metrics.json, plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sph.core.scene import Scene, scene_table
from sph.driver.diagnostics import SURFACE_FILL
from sph.driver.environment import environment
from sph.driver.output import atomic_path, write_json, write_text
from sph.driver.plotting import pyplot
from sph.driver.result import RunResult


def flatten(table: dict, prefix: str = "") -> list[tuple[str, object]]:
    """Nested tables as (dotted key, value) rows."""
    rows: list[tuple[str, object]] = []
    for key, value in table.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            rows += flatten(value, path)
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            for k, item in enumerate(value):
                rows += flatten(item, f"{path}[{k}]")
        else:
            rows.append((path, value))
    return rows


def what_ran(scene: Scene, engine: str) -> str:
    """The opening lines of every report: engine, kernel, formulation and the active effects only."""
    disc = scene.discretisation
    effects = scene.effects.active
    walls = f"{scene.walls.model} walls" if scene.walls is not None else "no walls"
    periodic = [a for a, p in zip("xyz", scene.periodic) if p]
    lines = (f"- engine: **{engine}**; kernel: **{disc.kernel}** (h/dx = {disc.h_over_dx:g}); "
             f"formulation: **{disc.formulation}**; density: **{disc.density}**; "
             f"integrator: **{scene.time.integrator}**\n"
             f"- active effects: **{', '.join(effects) if effects else 'none'}**; {walls}; "
             f"periodic axes: {', '.join(periodic) if periodic else 'none'}\n")
    nu, visc = scene.kinematic_viscosity, scene.effects.viscosity
    if visc is not None and visc.model == "artificial":
        lines += (f"- numerical viscosity: artificial, alpha = {visc.alpha:g}: nu_eff at most alpha h c0 / (2 (d + 2)) "
                  f"= {nu:.3g} m^2/s (Monaghan 2005, every pair viscous; this form acts on approaching pairs "
                  f"only, and `sph verify --case effective_viscosity` measures what a shear wave feels)\n")
    elif visc is not None:
        lines += f"- viscosity: {visc.model}, mu = {visc.mu:g} Pa s: nu = mu / rho0 = {nu:.3g} m^2/s\n"
    if scene.effects.kernel_correction is not None:
        lines += ("- **kernel correction** (Bonet & Lok): L_i gradW_ij is not antisymmetric, so the total momentum "
                  "is conserved only to the size of the correction (the `momentum` case measures the drift)\n")
    start = scene.effects.damped_start
    if start is not None:
        lines += (f"- **damped start** ({start.model.replace('_', ' ')}) until t = {start.duration:g} s: the "
                  f"forces before it are not the scene's; read figures after it\n")
    return lines


def parameter_table(scene: Scene) -> str:
    rows = ["| parameter | value |", "|---|---|"]
    rows += [f"| `{k}` | `{v}` |" for k, v in flatten(scene_table(scene)) if k != "source"]
    derived = {"h [m]": scene.discretisation.h, "kernel support [m]": scene.discretisation.support}
    if scene.effects.pressure is not None:
        derived.update({"c0 [m/s]": scene.c0, "k [Pa]": scene.k})
    rows += [f"| {k} (derived) | `{v:.6g}` |" for k, v in derived.items()]
    return "\n".join(rows) + "\n"


def _save(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def plot_run(result: RunResult, figures: Path) -> list[str]:
    """Energy, density error and speed against time; final particles coloured by pressure."""
    plt = pyplot()

    d = result.diagnostics
    names = []
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    for key in ("kinetic", "gravitational", "internal", "total_energy"):
        if np.any(d[key]):
            ax[0].plot(d["t"], d[key] - d[key][0], label=key.replace("_", " "))
    for key in (k for k in d if k.startswith("work_")):
        ax[0].plot(d["t"], d[key], "--", lw=1, label=f"work of {key[5:].replace('_', ' ')}")
    if any(k.startswith("work_") for k in d):
        ax[0].plot(d["t"], d["budget_residual"], "k:", lw=1, label="budget residual")
    ax[0].set(xlabel="t [s]", ylabel="E(t) - E(0) [J per unit depth^(3-d)]",
              title="energy change and budget (sph/core/budget.py)")
    ax[0].legend(fontsize=8)
    ax[1].plot(d["t"], d["max_density_error"], label="max |rho/rho0 - 1|, interior")
    if np.any(d["surface_particles"]):
        ax[1].plot(d["t"], d["max_density_error_surface"], "C0:", label="free-surface particles")
    ax[1].legend(fontsize=8, loc="upper left")
    ax[1].set(xlabel="t [s]", ylabel="max |rho/rho0 - 1|", title=f"density variation (interior: S_i >= {SURFACE_FILL:g})")
    ax2 = ax[1].twinx()
    ax2.plot(d["t"], d["max_speed"], "C1--", label="max |v|")
    ax2.set_ylabel("max |v| [m/s]")
    fig.tight_layout()
    _save(fig, figures / "diagnostics.png")
    plt.close(fig)
    names.append("diagnostics.png")

    snap = result.snapshots[-1] if result.snapshots else None
    if snap is not None and snap.x.shape[1] >= 2:
        fluid = ~snap.is_wall
        fig, ax = plt.subplots(figsize=(6, 5))
        size = max(1.0, 4000.0 / max(1, len(snap.x)))
        ax.scatter(snap.x[snap.is_wall, 0], snap.x[snap.is_wall, 1], s=size, c="0.6", lw=0)
        sc = ax.scatter(snap.x[fluid, 0], snap.x[fluid, 1], s=size, c=snap.p[fluid], cmap="viridis", lw=0)
        fig.colorbar(sc, ax=ax, label="p [Pa]")
        ax.set(aspect="equal", xlabel="x [m]", ylabel="y [m]",
               title=f"{result.scene.scene.name}, t = {snap.t:.4g} s")
        fig.tight_layout()
        _save(fig, figures / "particles.png")
        plt.close(fig)
        names.append("particles.png")

    g = result.scene.effects.gravity
    if snap is not None and g is not None and np.any(g.g):
        g_vec = np.asarray(g.g, dtype=float)
        g_abs = np.linalg.norm(g_vec)
        fluid = ~snap.is_wall
        height = -(snap.x[fluid] @ g_vec) / g_abs
        top = height.max() + 0.5 * result.scene.discretisation.dx
        fig, ax = plt.subplots(figsize=(5, 4))
        ax.plot(snap.p[fluid], height, ".", ms=2, label="particles")
        ys = np.linspace(height.min(), top, 50)
        ax.plot(result.scene.fluid.rho0 * g_abs * (top - ys), ys, "k-", label="rho0 |g| (H - y)")
        ax.set(xlabel="p [Pa]", ylabel="height against gravity [m]", title=f"pressure, t = {snap.t:.4g} s")
        ax.legend()
        fig.tight_layout()
        _save(fig, figures / "pressure_depth.png")
        plt.close(fig)
        names.append("pressure_depth.png")
    if result.probes:
        names.append(plot_probes(result, figures))
    return names


def plot_probes(result: RunResult, figures: Path) -> str:
    """Every probe's series against time, one panel per quantity (p, speed, rho), raw samples."""
    plt = pyplot()
    panels = [("p", "p [Pa]"), ("speed", "|v| [m/s]"), ("rho", "rho [kg/m^3]")]
    present = [(key, label) for key, label in panels
               if any(key in series or (key == "speed" and "vx" in series) for series in result.probes.values())]
    fig, axes = plt.subplots(len(present), 1, figsize=(8, 2.4 * len(present)), sharex=True, squeeze=False)
    for ax, (key, label) in zip(axes[:, 0], present):
        for name, series in result.probes.items():
            if key == "speed" and "vx" in series:
                values = np.sqrt(sum(series[c] ** 2 for c in ("vx", "vy", "vz") if c in series))
            elif key in series:
                values = series[key]
            else:
                continue
            ax.plot(series["t"], values, lw=0.8, label=name)
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    axes[0, 0].set_title(f"{result.scene.scene.name}: probes (Shepard interpolation, not smoothed)")
    fig.tight_layout()
    _save(fig, figures / "probes.png")
    plt.close(fig)
    return "probes.png"


def budget_lines(result: RunResult) -> list[str]:
    """The report's energy budget: E(t) - E(0) against the work the non-conservative terms did."""
    b = result.summary["energy_budget"]
    rows = ["\n## Energy budget\n",
            "E(t) - E(0) (kinetic + gravitational + internal) = the work of the terms that do not conserve "
            "energy (`walls`: the wall particles' own share of the pressure term) + a residual (the time "
            "integration's error, a corrected kernel's asymmetry; docs/physics.md, the energy budget).\n",
            "| item | value [J per unit depth^(3-d)] |", "|---|---|"]
    rows += [f"| work of {k[5:].replace('_', ' ')}, to the end | {v:.6g} |" for k, v in b.items() if k.startswith("work_")]
    rows += [f"| residual at the end | {b['residual_end']:.6g} |",
             f"| largest \\|residual\\| at an output | {b['max_abs_residual']:.6g} |",
             f"| largest change of one energy (scale) | {b['scale']:.6g} |",
             f"| largest \\|residual\\| / scale | {b['max_abs_residual_fraction']:.3g} |"]
    return rows


def probe_lines(result: RunResult) -> list[str]:
    """The report's probe table: where each sampled, how often, and each field's range and peak."""
    summary = result.summary.get("probes")
    if not summary:
        return []
    rows = ["\n## Probes\n", "Shepard-interpolated fluid fields at fixed points (`probes/NAME.csv`, raw samples).\n",
            "| probe | point [m] | samples | field | min | max | mean | t of max [s] |", "|---|---|---|---|---|---|---|---|"]
    for name, figures in summary.items():
        for column, f in figures.items():
            if isinstance(f, dict):
                rows.append(f"| {name} | {figures['point']} | {figures['samples']} | {column} | {f['min']:.6g} | "
                            f"{f['max']:.6g} | {f['mean']:.6g} | {f['t_of_max']:.6g} |")
    return rows


def environment_lines(env: dict) -> list[str]:
    """The closing "Environment" section of every report (run, verify, converge, cost)."""
    return (["\n## Environment\n", "| item | value |", "|---|---|"]
            + [f"| {k} | {str(v).replace('|', chr(92) + '|')} |" for k, v in flatten(env)])


def status_lines(result: RunResult) -> list[str]:
    """Why a run ended early: the watchdog's diagnosis, or the signal and how to continue."""
    if result.status == "diverged" and result.failure is not None:
        f = result.failure
        rows = ["\n## Stopped: the run diverged\n",
                f"The watchdog stopped the run at step {f.step}, t = {f.t:.6g} s: **{f.problem}**.\n",
                f"- first offending particle: id {f.particle} at x = {f.position} ({f.offenders} particle(s) "
                f"beyond the same bound)" if f.particle is not None else "- no single particle named",
                f"- likely cause: **{f.cause}**",
                "- the final output (`snapshots/`, last index) is the last good state, one step before; "
                "`snapshots/diverged.npz` holds the failed state's x and v\n"]
        return rows
    if result.status == "interrupted":
        return ["\n## Stopped: interrupted\n",
                f"Interrupted at step {result.steps}, t = {result.state.t:.6g} s; the checkpoint is in this "
                f"folder: continue with `sph run --resume {result.folder}`.\n"]
    return []


def write_run_report(result: RunResult) -> None:
    """report.md, metrics.json and figures/ into the run's folder."""
    folder = result.folder
    scene = result.scene
    figures = plot_run(result, folder / "figures")
    s = result.summary
    last = result.records[-1]
    lines = [f"# Run report: {scene.scene.name}\n", what_ran(scene, result.engine),
             f"- scene file: `{scene.source or '(in memory)'}`\n",
             f"- particles: {s['particles']:,} ({s['fluid_particles']:,} fluid); steps: {s['steps']:,}; "
             f"wall time: {s['wall_time_s']:.2f} s ({s['steps_per_second']:.1f} steps/s, "
             f"{s['ns_per_particle_step']:.0f} ns per particle-step)\n",
             *([f"- the engine's steps: {s['engine_step_s']:.2f} s; the driver (watchdog, time step, diagnostics, "
                f"output): {s['driver_s']:.2f} s, {100 * s['driver_share']:.0f} % of the engine's (the first step, "
                "with its compilation, counts for neither)\n"] if "driver_share" in s else []),
             *status_lines(result),
             "\n## Result at the end\n",
             "| figure | value |", "|---|---|"]
    for key in ("t", "kinetic", "gravitational", "internal", "total_energy", "max_speed",
                "rho_min", "rho_max", "max_density_error", "surface_particles", "max_density_error_surface",
                "p_min", "p_max"):
        lines.append(f"| {key} | {last[key]:.6g} |")
    lines.append(f"| momentum | {', '.join(f'{c:.3e}' for c in last['momentum'])} |")
    hydro = s.get("hydrostatic")
    if hydro is not None:
        lines += ["\n## Pressure at the bottom\n",
                  "A straight line fitted to p against height over the interior fluid (one kernel support "
                  "from floor and surface), extrapolated to the floor, against rho0 |g| H (H: floor to free "
                  f"surface). Averaged over the {hydro['outputs_averaged']} outputs from t = "
                  f"{hydro['from_t']:.4g} s (second half of the run); *_spread is max - min over them.\n",
                  "| figure | value |", "|---|---|"]
        lines += [f"| {k} | {v:.6g} |" for k, v in hydro.items()]
    lines += budget_lines(result)
    lines += probe_lines(result)
    lines += ["\n## Figures\n"] + [f"![{n}](figures/{n})\n" for n in figures]
    lines += ["\n## Every parameter as used\n", parameter_table(scene)]
    env = environment()
    lines += environment_lines(env)
    write_text(folder / "report.md", "\n".join(lines) + "\n")
    write_json(folder / "metrics.json", {"scene": scene_table(scene), "engine": result.engine,
                                         "status": result.status,
                                         "failure": result.failure.as_dict() if result.failure else None,
                                         "active_effects": list(scene.effects.active),
                                         "summary": s, "diagnostics": result.records, "environment": env})
