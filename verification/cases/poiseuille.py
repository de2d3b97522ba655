"""Poiseuille start-up flow (Morris, Fox & Zhu 1997, J. Comput. Phys. 136, 214): plates at y = 0 and
y = L, periodic along x, a uniform body force F along x, fluid starting from rest. Series solution
(docs/physics.md, "Closed-form solutions"):

    u(y, t) = F/(2 nu) y (L - y)
              - sum_{n>=0} 4 F L^2 / (nu pi^3 (2n+1)^3) sin((2n+1) pi y / L) exp(-(2n+1)^2 pi^2 nu t / L^2)

Some public codes carry the sum with the opposite sign; the case checks the series itself first:
u(y, 0) = 0 (to the truncation of the series) and u > 0 for F > 0.

Morris's set: nu = 1e-6 m^2/s, L = 1e-3 m, F = 1e-4 m/s^2, rho0 = 1000 kg/m^3, so
u_max = F L^2 / (8 nu) = 1.25e-5 m/s; the diffusion time L^2 / nu is 1 s, and the slowest mode
decays as exp(-pi^2 nu t / L^2): 0.7 % of it is left at t = 0.5 s, 5e-5 at 1 s.

Two viscosity models, each run on its own: the shipped ``morris`` (Morris et al. 1997, with their
eta^2 = 0.01 h^2) and ``laplacian`` in the monaghan formulation (the symmetric
Laplacian-of-kernel term sum_j mu V_j (v_j - v_i) lapW_ij / rho_i with lapW = W'' + (d-1) W'/r).
The laplacian run is the one that catches lecture slip 3: with W'' alone (the trace term (d-1) W'/r
dropped) the operator's second moment is 3 instead of 2 in 2-D (integral y^2 W'' = 3,
integral y^2 lapW = 2), the viscosity is 1.5 times too large and the steady flow a third too slow.

What the shipped scene needs (overrides below; see ``notes`` for the measured figures):

- ``walls.model = "adami"``: the shipped dummy walls take part in the viscous sum at rest (v = 0).
  That imposes no-slip only weakly (the kernel sees a fluid at rest beyond the wall, not the
  mirrored profile, so the wall shear stress comes out too small), and the flow runs about 20 % too fast at steady state at 20 particles
  across and converges slowly (L2 14 % / 11 % / 9 % at 20 / 30 / 40 across, morris). Adami et al.
  (2012) give the wall particles the mirrored velocity -sum_f v_f W / sum_f W, which puts the
  no-slip plane at the wall.
- ``discretisation.h_over_dx = 1.5``: at the shipped 1.3 the lattice second moments of the two
  viscous operators miss the continuum value (2-D Wendland C2 lattice sums relative to V = dx^2/S0:
  morris 0.953, laplacian 1.075), a resolution-independent floor of about 4 % L2 at steady state.
  At 1.5 the laplacian's moment is 1.004 and morris's 0.980 (0.992 without its eta^2 = 0.01 h^2
  regularisation, which is Morris's own and stays at any resolution).
"""

from __future__ import annotations

import math

import numpy as np

import sph
from sph.core.registry import support
from sph.core.scene import Scene
from sph.driver.plotting import pyplot
from sph.driver.result import RunResult
from sph.verification.case import (SCENES, Check, Context, Outcome, markdown_table, point_overrides, save_figure,
                                   timed_simulation)

NAME = "poiseuille"
TITLE = "Poiseuille start-up flow against the series solution (Morris, Fox & Zhu 1997)"
WHAT = ("Channel flow between plates at y = 0 and y = L = 1e-3 m (periodic in x), driven from rest by a "
        "body force F = 1e-4 m/s^2, nu = 1e-6 m^2/s, rho0 = 1000 kg/m^3 (scenes/poiseuille_2d.toml with "
        "Adami walls and h/dx = 1.5, fast engine). The velocity u_x of every fluid particle is compared "
        "with the series solution u(y, t) at the particle's y, at Morris's times t = 0.0225, 0.045, "
        "0.1125 s and at the end of the run (near steady state); the figure is the L2 error over the "
        "particles relative to u_max = F L^2 / (8 nu). Run twice: with the Morris viscosity and with the "
        "monaghan formulation's Laplacian-of-kernel viscosity (lapW = W'' + (d-1) W'/r; dropping the "
        "trace term makes the viscosity 1.5 times too large and fails this case). The series itself is "
        "checked first: u(y, 0) = 0 to its truncation and u > 0 for F > 0 (the sign some codes get wrong).")

SCENE = SCENES / "poiseuille_2d.toml"
TIMES = (0.0225, 0.045, 0.1125)  # s, Morris et al. (1997)'s output times; plus the end of the run
OUTPUT_EVERY = 0.0225            # every Morris time is a multiple of it
SERIES_TERMS = 2000              # at t = 0 the truncation error is ~ 1.6e-8 u_max (terms ~ 1/(2n+1)^3)
MODELS = ("morris", "laplacian")
H_OVER_DX = 1.5
# The case's settings (the shipped scene's dx is 5e-5 m: 20 particles across).
CASE = {"walls.model": '"adami"', "discretisation.h_over_dx": repr(H_OVER_DX)}
PROFILES = {  # profile: (dx, t_end)
    "quick": (5e-5, 0.5),       # 20 particles across, 712 steps of 260 particles per model
    "default": (2.5e-5, 1.0),   # 40 across, 5689 steps of 920 particles per model
    "full": (1e-3 / 60, 1.0),   # 60 across, 12800 steps of 1980 particles per model
}
# Bounds on the L2 error / u_max at (0.0225, 0.045, 0.1125 s, end of run), per profile and model:
# 1.3 times the figures measured with the fast engine (in brackets, %), rounded up. What limits them:
# Morris's eta^2 = 0.01 h^2 regularisation (its lattice second moment is 0.980 at h/dx = 1.5, 0.992
# without eta, so the steady flow runs ~2 % fast at any resolution: the morris end figure does not
# converge); the
# laplacian converges with dx; at the early times the Adami wall velocity (the fluid-weighted mean,
# not the exact mirror, for the outer wall layers) and the sharp start-up profile near the walls, O(dx).
BOUNDS = {
    "quick": {"morris": (0.0031, 0.0045, 0.0099, 0.0250),      # [0.236, 0.342, 0.755, 1.886]
              "laplacian": (0.0084, 0.0112, 0.0168, 0.0254)},  # [0.639, 0.860, 1.292, 1.948]
    "default": {"morris": (0.0013, 0.0023, 0.0070, 0.0212),    # [0.093, 0.174, 0.532, 1.629]
                "laplacian": (0.0028, 0.0038, 0.0058, 0.0082)},  # [0.208, 0.288, 0.442, 0.627]
    "full": {"morris": (0.0009, 0.0019, 0.0064, 0.0204),       # [0.067, 0.145, 0.492, 1.564]
             "laplacian": (0.0015, 0.0021, 0.0031, 0.0041)},   # [0.111, 0.155, 0.237, 0.311]
}


def series(y: np.ndarray, t: float, nu: float, L: float, F: float, terms: int = SERIES_TERMS) -> np.ndarray:
    """u(y, t) of Morris et al. (1997): the steady parabola minus the decaying odd sine modes."""
    y = np.asarray(y, dtype=float)
    k = 2.0 * np.arange(terms) + 1.0
    decay = np.exp(-(k**2) * math.pi**2 * nu * t / L**2)
    keep = decay > 1e-300
    k, decay = k[keep], decay[keep]
    coef = 4.0 * F * L**2 / (nu * math.pi**3 * k**3) * decay
    modes = np.sin(np.outer(y, k) * math.pi / L) @ coef
    return F / (2.0 * nu) * y * (L - y) - modes


def channel(scene) -> tuple[float, float, float]:
    """(nu, L, F) of a scene: mu / rho0, the container's height, the body force along x."""
    nu = scene.effects.viscosity.mu / scene.fluid.rho0
    box = scene.walls.container
    return nu, box.upper[1] - box.lower[1], scene.effects.gravity.g[0]


def errors(scene, result, targets: tuple[float, ...]) -> dict:
    """L2 / u_max of u_x against the series at the snapshot nearest each target time."""
    nu, L, F = channel(scene)
    u_max = F * L**2 / (8 * nu)
    times = np.array([s.t for s in result.snapshots])
    out = {"t": [], "l2": [], "max": [], "profiles": []}
    for target in targets:
        snap = result.snapshots[int(np.argmin(np.abs(times - target)))]
        fluid = ~snap.is_wall
        y, u = snap.x[fluid, 1], snap.v[fluid, 0]
        exact = series(y, snap.t, nu, L, F)
        out["t"].append(snap.t)
        out["l2"].append(float(np.sqrt(np.mean((u - exact) ** 2)) / u_max))
        out["max"].append(float(np.max(np.abs(u - exact)) / u_max))
        out["profiles"].append((snap.t, y, u))
    # the whole history, for the L2(t) plot
    history = []
    for snap in result.snapshots[1:]:
        fluid = ~snap.is_wall
        exact = series(snap.x[fluid, 1], snap.t, nu, L, F)
        history.append((snap.t, float(np.sqrt(np.mean((snap.v[fluid, 0] - exact) ** 2)) / u_max)))
    out["history"] = np.array(history)
    out["u_max"] = u_max
    return out


# ---- what sph converge and sph cost sweep: the case's channel to t = 0.5 s -------------------------

STUDY_T_END = 0.5
ERRORS = {"l2_end": f"L2 / u_max against the series at t = {STUDY_T_END:g} s (near steady)",
          **{f"l2_t{k + 1}": f"L2 / u_max at t = {t:g} s" for k, t in enumerate(TIMES)}}
# Expected order against dx at fixed h/dx, per viscosity model (None: no order to expect), reported
# beside the observed one. The laplacian viscosity is exact for the steady parabola in the interior
# but for its lattice second moment (1.004 at h/dx = 1.5), and second order for the decaying modes;
# the Adami wall velocity (a kernel-weighted mean of the fluid, not the exact mirror) leaves an O(dx)
# slip at the wall: at least first order, between 1 and 2 while both matter. Morris's eta^2 = 0.01 h^2
# regularisation and the lattice leave a second moment of 0.980 at h/dx = 1.5: the flow runs ~2 %
# fast at any dx, a floor.
EXPECTED_ORDER = {
    "laplacian": (1.0, "at least 1: the Adami wall velocity leaves an O(dx) slip (poiseuille.py); "
                       "the interior operator is 2nd order, so 1 to 2 is expected"),
    "morris": (0.0, "floor: Morris's eta^2 = 0.01 h^2 and the lattice moment 0.980 at h/dx 1.5"),
}


def scene_for(point: dict) -> Scene:
    """The study channel at the point's dx: the case's overrides (long enough for the point's kernel),
    then the point's knobs."""
    reach = support(point["kernel"], point["h_over_dx"] * point["dx"], point.get("q_max", 3.0))
    base = {**CASE, "scene.t_end": repr(STUDY_T_END), "output.every": repr(OUTPUT_EVERY),
            **channel_length(point["dx"], reach)}
    return sph.load_scene(SCENE, {**base, **point_overrides(point)})


def channel_length(dx: float, reach: float) -> dict[str, str]:
    """The shipped channel is 0.5 mm long (periodic in x); a coarse dx or a wide kernel needs two
    supports along the period, so the channel is made longer there (a whole number of dx). The flow
    does not depend on x, so the length changes the particle count, not the answer."""
    length = 0.5e-3
    if length < 2 * reach * (1 + 1e-9):
        length = dx * math.ceil(2 * reach * (1 + 1e-9) / dx)
    if length == 0.5e-3:
        return {}
    return {"domain.upper": f"[{length!r}, 1.5e-3]", "fluid.block[0].upper": f"[{length!r}, 1e-3]",
            "walls.container.upper": f"[{length!r}, 1e-3]"}


def measure(scene: Scene, result: RunResult) -> dict[str, float]:
    """The study's errors (ERRORS) of a finished channel run: this case's L2 at TIMES and at the end."""
    err = errors(scene, result, TIMES + (scene.scene.t_end,))
    return {"l2_end": err["l2"][-1], **{f"l2_t{k + 1}": v for k, v in enumerate(err["l2"][:-1])}}


def expected_order(point: dict, error: str) -> tuple[float | None, str]:
    """EXPECTED_ORDER of the point's viscosity model, the same for every error."""
    return EXPECTED_ORDER.get(point.get("viscosity"), (None, ""))


def binned(y: np.ndarray, u: np.ndarray, dx: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean u in bins of dx across the channel (one lattice row each)."""
    rows = np.floor(y / dx).astype(np.int64)
    _, inverse = np.unique(rows, return_inverse=True)
    return (np.bincount(inverse, weights=y) / np.bincount(inverse),
            np.bincount(inverse, weights=u) / np.bincount(inverse))


def figure(ctx: Context, runs: dict, nu: float, L: float, F: float, dx: float) -> str:
    plt = pyplot()

    u_max = F * L**2 / (8 * nu)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    yy = np.linspace(0.0, L, 201)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, model in zip(axes[:2], MODELS):
        for c, (t, y, u) in zip(colours, runs[model]["profiles"]):
            ax.plot(yy / L, series(yy, t, nu, L, F) / u_max, "-", color=c, lw=1.2, label=f"series t = {t:.4g} s")
            yb, ub = binned(y, u, dx)
            ax.plot(yb / L, ub / u_max, "o", color=c, ms=3.5, mfc="none")
        ax.set_title(f"{model} viscosity (o: SPH, mean per row)")
        ax.set_xlabel("y / L")
        ax.set_ylabel("u_x / u_max")
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(alpha=0.3)
    ax = axes[2]
    for model in MODELS:
        h = runs[model]["history"]
        ax.plot(h[:, 0], 100 * h[:, 1], ".-", label=model)
    for t in TIMES:
        ax.axvline(t, color="0.7", lw=0.8, ls=":")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("L2 error / u_max [%]")
    ax.set_title("error against the series")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.suptitle(f"Poiseuille start-up, {round(L / dx)} particles across, Adami walls, h/dx = 1.5")
    fig.tight_layout()
    return save_figure(fig, ctx, "poiseuille_profiles.png")


def run(ctx: Context) -> Outcome:
    dx, t_end = ctx.pick(PROFILES["quick"], PROFILES["default"], PROFILES["full"])
    bounds = BOUNDS[ctx.profile] if ctx.profile in BOUNDS else BOUNDS["default"]
    base = {**CASE, "discretisation.dx": repr(dx), "scene.t_end": repr(t_end), "output.every": repr(OUTPUT_EVERY)}
    targets = TIMES + (t_end,)
    checks, rows, metrics, runs = [], [], {"dx": dx, "t_end": t_end, "particles_across": round(1e-3 / dx)}, {}

    scene = sph.load_scene(SCENE, base)
    nu, L, F = channel(scene)
    u_max = F * L**2 / (8 * nu)
    # the series: at rest at t = 0, positive for F > 0, the parabola at late times
    y_rows = np.linspace(0.0, L, 401)[1:-1]
    at_rest = float(np.max(np.abs(series(y_rows, 0.0, nu, L, F))) / u_max)
    positive = float(min(np.min(series(y_rows, t, nu, L, F)) for t in targets) / u_max)
    checks.append(Check("series_at_rest", at_rest, 1e-6,
                        note=f"max |u(y, 0)| / u_max with {SERIES_TERMS} terms (with the sum's sign flipped "
                             "it would be 2 F y (L - y) / (2 nu))"))
    checks.append(Check("series_positive", positive, 0.0, sense=">=",
                        note="min over 0 < y < L and the compared times of u / u_max (F > 0)"))

    for model, model_bounds in ((m, bounds[m]) for m in MODELS):
        scene, result, seconds = timed_simulation(
            SCENE, {**base, "effects.viscosity.model": f'"{model}"'}, ctx.engine)
        err = errors(scene, result, targets)
        runs[model] = err
        for k, (t, l2, mx, bound) in enumerate(zip(err["t"], err["l2"], err["max"], model_bounds)):
            label = f"t{k + 1}" if k < len(TIMES) else "end"
            what = f"t = {t:.4g} s" + (" (near steady)" if k == len(TIMES) else "")
            checks.append(Check(f"{model}_l2_{label}", l2, bound,
                                note=f"L2 / u_max at {what}; max error {100 * mx:.2f} %"))
            rows.append([model, f"{t:.4g}", f"{100 * l2:.3f}", f"{100 * mx:.3f}", f"{100 * bound:.2f}"])
        fluid = ~result.snapshots[-1].is_wall
        metrics[model] = {"t": err["t"], "l2": err["l2"], "max_error": err["max"], "steps": result.steps,
                          "particles": int(result.summary["particles"]), "fluid_particles": int(fluid.sum()),
                          "seconds": seconds,
                          "mean_u_over_exact_end": float(np.mean(result.snapshots[-1].v[fluid, 0])
                                                         / np.mean(series(result.snapshots[-1].x[fluid, 1],
                                                                          result.snapshots[-1].t, nu, L, F)))}

    notes = [f"Overrides on scenes/poiseuille_2d.toml: walls.model = \"adami\", h_over_dx = 1.5, dx = {dx:g} m "
             f"({round(L / dx)} particles across), t_end = {t_end:g} s, output every {OUTPUT_EVERY} s. "
             f"Series with {SERIES_TERMS} terms, compared per fluid particle at its own y."]
    if not ctx.quick:  # the shipped scene as it stands (dummy walls at rest, h/dx = 1.3), for the record
        shipped = {"output.every": repr(OUTPUT_EVERY), "scene.t_end": "0.5"}
        scene_s, result_s, _ = timed_simulation(SCENE, shipped, ctx.engine)
        err_s = errors(scene_s, result_s, TIMES + (0.5,))
        metrics["shipped_scene"] = {"t": err_s["t"], "l2": err_s["l2"]}
        for t, l2, mx in zip(err_s["t"], err_s["l2"], err_s["max"]):
            rows.append(["morris, shipped scene (dummy walls, h/dx 1.3, 20 across)", f"{t:.4g}",
                         f"{100 * l2:.3f}", f"{100 * mx:.3f}", "(not checked)"])
        notes.append(f"The shipped scene as it stands (dummy walls at rest, h/dx = 1.3, 20 across) reaches "
                     f"L2 = {100 * err_s['l2'][-1]:.1f} % at t = 0.5 s: wall particles at rest impose no-slip "
                     "only weakly and the flow runs ~20 % fast; hence the Adami walls.")
    notes.append("Limits: Morris's eta^2 = 0.01 h^2 and the lattice (its second moment is 0.980 at h/dx = 1.5, "
                 "so the steady flow runs ~2 % fast at any dx); "
                 "the wall-velocity extrapolation of the Adami walls and the near-wall curvature, O(dx); "
                 "the laplacian converges with dx (1.95 / 0.64 / 0.32 % at 20 / 40 / 60 across, t = 0.5 s).")
    figures = [figure(ctx, runs, nu, L, F, dx)]
    table = markdown_table(["viscosity", "t [s]", "L2 / u_max [%]", "max / u_max [%]", "bound [%]"], rows)
    return Outcome(checks=checks, table=table, figures=figures, metrics=metrics, notes=" ".join(notes))
