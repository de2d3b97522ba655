"""Taylor-Green vortex in the unit periodic box (docs/physics.md, "Closed-form solutions"), Re = U L / nu = 100,
U = 1, c0 = 10 U:

    u = -U e^{bt} cos(2 pi x) sin(2 pi y),  v = U e^{bt} sin(2 pi x) cos(2 pi y),  b = -8 pi^2 / Re,

so max|v| decays as exp(-8 pi^2 t / Re) and the kinetic energy as exp(-16 pi^2 t / Re).

Initial state. The case starts from a uniform lattice carrying the analytic velocity; the
density is the summation density of that lattice (rho0 everywhere, ``fluid.mass = rest_density``),
so the pressure starts uniform at the background value, not at the analytic
p = -rho U^2 (cos 4 pi x + cos 4 pi y) / 4 (the harness has no way to set a pressure: positions set
the density). The flow builds its pressure field acoustically within ~ L / c0 = 0.1 s; that costs
little (the pressure field's energy is <p^2> / (2 rho c0^2) ~ 1e-3 of the kinetic energy).

What limits the accuracy, and why neither the case nor the shipped scene runs the earlier settings. Every particle of the
exact flow near the hyperbolic stagnation points (x, y = 1/4, 3/4) is stretched along one axis and
squeezed along the other at the strain rate 2 pi U / L: the lattice there is anisotropic by
e^{2 pi t} (1.9 : 1 at t = 0.1, 3.5 : 1 at 0.2, 23 : 1 at 0.5). Summation density over an
anisotropic lattice is not rho0 even where the flow is exactly incompressible. Measured by moving
the lattice along the exact trajectories (RK4) and evaluating the engine's density on it: rms
|rho/rho0 - 1| = 2.3 % at t = 0.1 and 20 % at 0.2 for h/dx = 1.3; 0.3 % and 3.3 % for h/dx = 2
(independent of dx: it depends on the lattice's shape, not its size). Through the Tait EOS
(k = rho0 c0^2 / 7) that is a spurious pressure of rms 2.7 at t = 0.1 for h/dx = 1.3, five times
the flow's own pressure amplitude 0.5, and the vortex breaks up: with the scene's earlier settings
(h/dx = 1.3, background pressure 5, t_end = 0.5) the kinetic energy is 2 % of the analytic at 0.5 s
and the fitted rates are off by +530 % (KE) and +430 % (max|v|). A background pressure makes it
worse, not better: the lattice's spurious change of volume does work against it at first order
(p_b dV), so kinetic energy drains into internal energy even without viscosity (inviscid, h/dx = 1.3:
KE down 16 % by t = 0.08 with p_b = 5, 2 % with p_b = 0). A larger c0 also makes it worse (the
spurious pressure scales with k). Resolution does not help (1/32, 1/50, 1/64 alike); a wider kernel
does (h/dx = 2.5 keeps the density error small up to t ~ 0.2), and so does a shorter run.

So the case runs the plain method at h/dx = 2.5, background 0, t_end = 0.2 (KE decays to 73 %), and
fits over that. Over longer runs no setting of the plain method (summation density, no particle
shifting) holds 10 %; the shipped scene therefore runs remedies to t = 2, which
``taylor_green_long`` checks.
"""

from __future__ import annotations

import math

import numpy as np

import sph
from sph.core.scene import Scene
from sph.driver.engines import make_engine
from sph.driver.plotting import pyplot
from sph.driver.result import RunResult
from sph.verification.case import (SCENES, Check, Context, Outcome, markdown_table, point_overrides, save_figure,
                                   single_thread, timed_simulation)

NAME = "taylor_green"
TITLE = ("Taylor-Green vortex, Re = 100: decay of the kinetic energy and max|v| against exp(-16 pi^2 t/Re) "
         "and exp(-8 pi^2 t/Re)")
WHAT = ("The 2-D Taylor-Green vortex in the unit periodic box (scenes/taylor_green_2d.toml: Re = 100, U = 1, "
        "c0 = 10 U, Wendland C2, monaghan formulation, leapfrog) from a uniform lattice with the analytic "
        "velocity and a uniform initial pressure (positions set the density; the analytic pressure is not "
        "imposed), by the plain method (summation density, no particle shifting: the shipped scene's remedies "
        "are taylor_green_long's) at h/dx = 2.5, no background pressure and t_end = 0.2 (the scene's earlier "
        "h/dx = 1.3, background 5 and t_end = 0.5 break the vortex up: see notes). The decay rates are fitted by least "
        "squares to log(KE) and log(max|v|) against t over all outputs (every 0.01); the figures are their "
        "relative errors against -16 pi^2 / Re and -8 pi^2 / Re, for the Morris viscosity and the monaghan "
        "formulation's Laplacian-of-kernel viscosity. Bound 10 % or tighter, from the measured figures.")

SCENE = SCENES / "taylor_green_2d.toml"
RE = 100.0
RATE_V = -8 * math.pi**2 / RE    # max|v| ~ exp(RATE_V t)
RATE_KE = 2 * RATE_V             # KE ~ exp(2 RATE_V t)
T_END = 0.2
OUTPUT_EVERY = 0.01
MODELS = ("morris", "laplacian")
H_OVER_DX = 2.5
# The plain method, the lecture's (summation density, no shift) with Morris's viscosity: the shipped
# scene runs remedies (continuity density, Molteni's diffusion, shifting, the laplacian viscosity) for
# its run to t = 2 (taylor_green_long); this case measures the plain method over t <= 0.2.
PLAIN = {"discretisation.density": None, "effects.density_diffusion": None, "effects.particle_shifting": None,
         "effects.viscosity.model": '"morris"'}
CASE = {**PLAIN, "discretisation.h_over_dx": repr(H_OVER_DX), "effects.pressure.background": "0.0",
        "scene.t_end": repr(T_END), "output.every": repr(OUTPUT_EVERY)}
# Particles per side; 4k + 2 so that lattice rows sit on y = 1/4, 3/4 (and columns on x = 1/4, 3/4),
# the lines through the maxima |v| = U at (0, 1/4), (1/4, 0), ...: max|v| then starts at cos(pi/N) U
# (0.998 at 1/50) instead of cos^2(pi/N) U (0.990 at 1/32). The particles that later pass closer to
# a maximum still bias the fitted max|v| decay slow by ~ (1 - cos(pi/N)) / (|b| t_end): 1 % at 1/50.
PER_SIDE = {"quick": 38, "default": 50, "full": 66}
# Bounds on |fitted rate / exact rate - 1|: 1.3 x the measured figure (fast engine; in brackets,
# signed, %) rounded up, and never above 10 %. The rates come out slow (negative errors): the
# kernel's smoothing of the sin(2 pi x) modes (h = 2.5 dx), shrinking with dx; the viscous operators'
# lattice second moments at h/dx = 2.5 (2-D Wendland C2, relative to V = dx^2 / S0: morris 0.985,
# its eta^2 = 0.01 h^2 regularisation, a 1.5 % floor; laplacian 1.004); the acoustic start.
BOUNDS = {  # profile: {model: (ke, vmax)}
    "quick": {"morris": (0.040, 0.040), "laplacian": (0.044, 0.044)},      # [-3.0, -3.0], [-3.3, -3.3]
    "default": {"morris": (0.030, 0.024), "laplacian": (0.021, 0.015)},    # [-2.3, -1.8], [-1.6, -1.1]
    "full": {"morris": (0.024, 0.033), "laplacian": (0.008, 0.017)},       # [-1.8, -2.5], [-0.6, -1.3]
}
# Runs for the record in the default and full profiles (not checked): the scene's earlier settings
# (dx = 1/32), and the case's run (morris) with the earlier background pressure put back.
EARLIER = {"discretisation.h_over_dx": "1.3", "effects.pressure.background": "5.0", "scene.t_end": "0.5"}
RECORD = {
    "earlier settings (h/dx 1.3, p_b 5, t_end 0.5)": ({**PLAIN, **EARLIER, "output.every": repr(OUTPUT_EVERY)}, False),
    "case settings with p_b = 5": ({**CASE, "effects.pressure.background": "5.0"}, True),
}


def rates(result) -> dict:
    """Least-squares decay rates of log(KE) and log(max|v|) over all outputs, and their errors."""
    d = result.diagnostics
    t, ke, vmax = d["t"], d["kinetic"], d["max_speed"]
    b_ke = float(np.polyfit(t, np.log(ke), 1)[0])
    b_v = float(np.polyfit(t, np.log(vmax), 1)[0])
    return {"t": t, "ke": ke, "vmax": vmax, "rate_ke": b_ke, "rate_v": b_v,
            "ke_error": b_ke / RATE_KE - 1.0, "vmax_error": b_v / RATE_V - 1.0,
            # pointwise: KE / KE0 against exp(2bt), max|v| against U exp(bt)
            "ke_dev": float(np.max(np.abs(ke / ke[0] / np.exp(RATE_KE * t) - 1.0))),
            "vmax_dev": float(np.max(np.abs(vmax / np.exp(RATE_V * t) - 1.0))),
            "density_error": float(np.max(d["max_density_error"])),
            "t_end": float(t[-1]), "steps": int(result.steps), "particles": int(result.summary["particles"])}


# ---- what sph converge and sph cost sweep: the case's vortex (CASE) ---------------------------------

ERRORS = {"ke_rate": "|fitted KE decay rate / exact - 1|", "vmax_rate": "|fitted max|v| decay rate / exact - 1|"}
# Expected order against dx at fixed h/dx, per viscosity model, reported beside the observed one. The
# decay rates are limited by the kernel's smoothing of the sin(2 pi x) modes, O(h^2) at fixed h/dx;
# morris adds its eta^2 floor (lattice moment 0.985 at h/dx = 2.5).
EXPECTED_ORDER = {
    "laplacian": (2.0, "smoothing of the sin(2 pi x) modes by the kernel, O(h^2)"),
    "morris": (0.0, "floor ~1.5 %: Morris's eta^2 regularisation (taylor_green.py)"),
}


# The remedy sets of the studies' "remedy" knob (sph cost taylor_green): taylor_green_long's remedies
REMEDIES = {"plain": {}, "shifted": {"effects.particle_shifting": '{model="sun2017", coefficient=4.0}'},
            "delta_sph_shifted": {"discretisation.density": '"continuity"',
                                  "effects.density_diffusion": '{model="molteni", delta=0.1}',
                                  "effects.particle_shifting": '{model="sun2017", coefficient=4.0}'}}


def scene_for(point: dict) -> Scene:
    """The case's vortex (CASE) at the point's dx, its remedy set and knobs."""
    return sph.load_scene(SCENE, {**CASE, **point_overrides(point, REMEDIES)})


def measure(scene: Scene, result: RunResult) -> dict[str, float]:
    """The study's errors (ERRORS) of a finished run: this case's fitted decay rates."""
    r = rates(result)
    return {"ke_rate": abs(r["ke_error"]), "vmax_rate": abs(r["vmax_error"])}


def expected_order(point: dict, error: str) -> tuple[float | None, str]:
    """EXPECTED_ORDER of the point's viscosity model, the same for both errors."""
    return EXPECTED_ORDER.get(point.get("viscosity"), (None, ""))


def figure(ctx: Context, runs: dict[str, dict], label: str) -> str:
    """Top: KE / KE(0) and max|v| / U on a log axis with the analytic decays (every run). Bottom: the
    checked runs divided by the analytic decay over the fitted window."""
    plt = pyplot()

    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5))
    t_max = max(r["t"][-1] for r in runs.values())
    tt = np.linspace(0.0, t_max, 200)
    axes[0, 0].semilogy(tt, np.exp(RATE_KE * tt), "k-", lw=1.5, label="exp(-16 pi^2 t / Re)")
    axes[0, 1].semilogy(tt, np.exp(RATE_V * tt), "k-", lw=1.5, label="exp(-8 pi^2 t / Re)")
    for name, r in runs.items():
        record = name.startswith("record")
        style = ".--" if record else "o-"
        axes[0, 0].semilogy(r["t"], r["ke"] / r["ke"][0], style, ms=3, lw=1,
                            label=f"{name}: rate {100 * r['ke_error']:+.1f} %")
        axes[0, 1].semilogy(r["t"], r["vmax"], style, ms=3, lw=1,
                            label=f"{name}: rate {100 * r['vmax_error']:+.1f} %")
        if not record:
            axes[1, 0].plot(r["t"], r["ke"] / r["ke"][0] / np.exp(RATE_KE * r["t"]), style, ms=3, lw=1, label=name)
            axes[1, 1].plot(r["t"], r["vmax"] / np.exp(RATE_V * r["t"]), style, ms=3, lw=1, label=name)
    axes[0, 0].set_ylabel("KE / KE(0)")
    axes[0, 1].set_ylabel("max |v| / U")
    axes[1, 0].set_ylabel("KE / KE(0) / exp(-16 pi^2 t / Re)")
    axes[1, 1].set_ylabel("max |v| / (U exp(-8 pi^2 t / Re))")
    for ax in axes[1]:
        ax.axhline(1.0, color="k", lw=1)
        ax.set_title(f"checked runs against the analytic decay, 0 <= t <= {T_END}", fontsize=9)
    for ax in axes.ravel():
        ax.axvline(T_END, color="0.7", lw=0.8, ls=":")
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"Taylor-Green vortex, Re = 100, c0 = 10 U: {label}")
    fig.tight_layout()
    return save_figure(fig, ctx, "taylor_green_decay.png")


def exact_map_density(engine_name: str, h_over_dx: float, n: int, times=(0.1, 0.2)) -> dict[float, float]:
    """rms |rho/rho0 - 1| of the engine's summation density on the lattice moved along the exact
    trajectories (RK4, dt = 1e-3): the density error that the lattice's deformation alone causes."""
    scene = sph.load_scene(SCENE, {**CASE, "discretisation.h_over_dx": repr(h_over_dx),
                                   "discretisation.dx": repr(1.0 / n)})
    state = sph.make_state(scene)
    engine = make_engine(engine_name, scene)

    def velocity(x, t):
        a = math.exp(RATE_V * t)
        return a * np.stack([-np.cos(2 * np.pi * x[:, 0]) * np.sin(2 * np.pi * x[:, 1]),
                             np.sin(2 * np.pi * x[:, 0]) * np.cos(2 * np.pi * x[:, 1])], axis=1)

    x, t, dt, out = state.x.copy(), 0.0, 1e-3, {}
    for step in range(1, int(round(max(times) / dt)) + 1):
        k1 = velocity(x, t)
        k2 = velocity(x + 0.5 * dt * k1, t + 0.5 * dt)
        k3 = velocity(x + 0.5 * dt * k2, t + 0.5 * dt)
        k4 = velocity(x + dt * k3, t + dt)
        x, t = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), step * dt
        if any(abs(t - target) < 0.5 * dt for target in times):
            moved = state.copy()
            moved.x = np.mod(x, 1.0)
            with single_thread():
                rho = engine.evaluate(moved).rho
            out[round(t, 6)] = float(np.sqrt(np.mean((rho / scene.fluid.rho0 - 1.0) ** 2)))
    return out


def run(ctx: Context) -> Outcome:
    n = ctx.pick(PER_SIDE["quick"], PER_SIDE["default"], PER_SIDE["full"])
    bounds = BOUNDS.get(ctx.profile, BOUNDS["default"])
    base = {**CASE, "discretisation.dx": repr(1.0 / n)}
    checks, rows, metrics, curves = [], [], {"per_side": n, "t_end": T_END, "h_over_dx": H_OVER_DX,
                                             "background": 0.0}, {}
    for model in MODELS:
        scene, result, seconds = timed_simulation(
            SCENE, {**base, "effects.viscosity.model": f'"{model}"'}, ctx.engine)
        r = rates(result)
        b_ke, b_v = bounds[model]
        checks.append(Check(f"{model}_ke_rate_error", abs(r["ke_error"]), b_ke,
                            note=f"fitted {r['rate_ke']:.4f} /s against {RATE_KE:.4f} ({100 * r['ke_error']:+.2f} %)"))
        checks.append(Check(f"{model}_vmax_rate_error", abs(r["vmax_error"]), b_v,
                            note=f"fitted {r['rate_v']:.4f} /s against {RATE_V:.4f} ({100 * r['vmax_error']:+.2f} %)"))
        rows.append([f"{model} (checked)", f"1/{n}", "2.5", "0", f"{r['t_end']:.3g}", f"{100 * r['ke_error']:+.2f}",
                     f"{100 * r['vmax_error']:+.2f}", f"{100 * r['ke_dev']:.2f}", f"{100 * r['vmax_dev']:.2f}",
                     f"{100 * r['density_error']:.2f}"])
        metrics[model] = {k: v for k, v in r.items() if not isinstance(v, np.ndarray)} | {"seconds": seconds}
        curves[model] = r

    notes = [f"Overrides on scenes/taylor_green_2d.toml: the plain method (summation density, no diffusion, no "
             f"shift), h_over_dx = 2.5, effects.pressure.background = 0, "
             f"t_end = {T_END} s, output every {OUTPUT_EVERY} s, dx = 1/{n}. Initial pressure: uniform (the "
             "lattice's summation density is rho0, so p starts at the background value, here 0), not the "
             "analytic -rho U^2 (cos 4 pi x + cos 4 pi y) / 4; the flow builds it acoustically within ~ L/c0."]
    if not ctx.quick:
        for name, (overrides, at_case_dx) in RECORD.items():
            _, result, _ = timed_simulation(SCENE, {**overrides, **({"discretisation.dx": base["discretisation.dx"]}
                                                     if at_case_dx else {})}, ctx.engine)
            r = rates(result)
            disc = result.scene.discretisation
            p_b = result.scene.effects.pressure.background
            rows.append([f"{name} (not checked)", f"1/{round(1 / disc.dx)}", f"{disc.h_over_dx:g}", f"{p_b:g}",
                         f"{r['t_end']:.3g}", f"{100 * r['ke_error']:+.1f}", f"{100 * r['vmax_error']:+.1f}",
                         f"{100 * r['ke_dev']:.1f}", f"{100 * r['vmax_dev']:.1f}", f"{100 * r['density_error']:.2f}"])
            metrics[name] = {k: v for k, v in r.items() if not isinstance(v, np.ndarray)}
            curves[f"record: {name}"] = r
        density = {f"h/dx {h:g}": exact_map_density(ctx.engine, h, 32) for h in (1.3, 2.5)}
        metrics["exact_map_density_rms"] = {k: {str(t): v for t, v in d.items()} for k, d in density.items()}
        notes.append("Density error of the lattice moved along the exact trajectories (1/32; rms |rho/rho0 - 1|): "
                     + "; ".join(f"{k}: " + ", ".join(f"{100 * v:.2f} % at t = {t:g}" for t, v in d.items())
                                 for k, d in density.items())
                     + ". Through the EOS (k = rho0 c0^2 / 7) this is the spurious pressure that breaks the "
                       "vortex up once the stagnation-point strain has stretched the lattice (e^{2 pi t}).")
    notes.append("Limits: the lattice's anisotropy at the stagnation points (summation density on a stretched "
                 "lattice; worse with a background pressure, which converts kinetic energy at first order, and "
                 "with a larger c0; eased by a wider kernel, not by resolution), which confines the fit to "
                 "t <= 0.2; within it the kernel smoothing of the modes (shrinks with dx: KE rate -4.6 / -3.0 / -2.3 / "
                 "-1.8 % at 1/30, 1/38, 1/50, 1/66 with morris, -6.2 / -3.3 / -1.6 / -0.6 % with laplacian), the "
                 "Morris eta^2 regularisation (lattice moment 0.985 at h/dx = 2.5: a ~1.5 % floor) and the "
                 "acoustic start from a uniform pressure.")
    figures = [figure(ctx, curves, f"1/{n}, h/dx = 2.5, p_b = 0, t_end = {T_END}")]
    table = markdown_table(["run", "dx", "h/dx", "p_b", "t_end", "KE rate err [%]", "max|v| rate err [%]",
                            "max |KE/exact - 1| [%]", "max |max|v|/exact - 1| [%]", "max |rho/rho0 - 1| [%]"], rows)
    return Outcome(checks=checks, table=table, figures=figures, metrics=metrics, notes=" ".join(notes))
