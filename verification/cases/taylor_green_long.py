"""Taylor-Green vortex to t = 2 (three e-foldings of the kinetic energy), plain and with particle
shifting: the kinetic energy and the velocity field against the exact decay at every output.

The ``taylor_green`` case fits decay rates over t <= 0.2, where the plain method still holds. Run
longer, the particles that follow the flow are stretched along the outgoing axis of every
stagnation point by e^(2 pi t), summation density and the pressure gradient degrade on that
anisotropic arrangement, and the vortex array breaks up. The remedied runs keep the particles evenly
spread by particle shifting (Sun et al. 2017, C = 4) and carry the density by the continuity
equation with Molteni's diffusion (delta = 0.1), which does not depend on the arrangement; their
viscosity is the laplacian form, since the Morris form's eta^2 regularisation under-dissipates by
about 1.5 % (measured here: the kinetic energy creeps 5 % above the exact decay by t = 2). The
remedied run is the shipped scene's configuration (it meets the bounds for 1.3 to 1.45 times the
plain wall time, within the remedy rule's 1.5 of docs/physics.md). All runs take the scene's settings at h/dx = 2,
no background pressure, c0 = 10 U; figures at every output (every 0.1 s):

    KE deviation   max_t |KE(t) / KE(0) / exp(-16 pi^2 t / Re) - 1|
    velocity L2    max_t sqrt(mean_i |v_i - v_exact(x_i, t)|^2) / U
"""

from __future__ import annotations

import math

import numpy as np

from sph.driver.plotting import pyplot
from sph.verification.case import SCENES, Check, Context, Outcome, markdown_table, save_figure, timed_simulation
from sph.verification.cases.taylor_green import PLAIN, RATE_KE, RATE_V, REMEDIES

NAME = "taylor_green_long"
TITLE = "Taylor-Green vortex to t = 2: kinetic energy and velocity field at every output, plain and shifted"
WHAT = ("The Taylor-Green vortex of scenes/taylor_green_2d.toml (Re = 100, U = 1, c0 = 10 U, leapfrog) at h/dx = 2 "
        "with no background pressure, run to t = 2 s: plain (the lecture's method: summation density, no shift, "
        "with morris viscosity) and remedied as the scene ships (particle shifting, Sun et al. 2017, C = 4; "
        "continuity density with Molteni diffusion, delta = 0.1; the laplacian viscosity), and in the default "
        "profile the remedies with morris. At "
        "every output (every 0.1 s): the kinetic energy against exp(-16 pi^2 t / Re) and the velocity field's L2 "
        "error against the exact field at the particles, relative to U. Bounds: 2 % for both, remedied, at 64^2 "
        "(default profile) and 128^2 (full); at every resolution the remedies must cut the plain method's "
        "kinetic-energy deviation at least in half. The quick profile runs 32^2, plain and remedied.")

SCENE = SCENES / "taylor_green_2d.toml"
T_END = 2.0
OUTPUT_EVERY = 0.1
H_OVER_DX = 2.0
BASE = {"discretisation.h_over_dx": repr(H_OVER_DX), "effects.pressure.background": "0.0",
        "scene.t_end": repr(T_END), "output.every": repr(OUTPUT_EVERY)}
REMEDIED = REMEDIES["delta_sph_shifted"]
LAPLACIAN = {"effects.viscosity.model": '"laplacian"'}
MORRIS = {"effects.viscosity.model": '"morris"'}
# (tag, overrides): the plain method (the lecture's, with Morris's viscosity), the remedies with the
# laplacian viscosity (the shipped scene; checked against the bounds), and with morris (its floor, for the record)
RUNS = (("plain", PLAIN), ("remedied", {**REMEDIED, **LAPLACIAN}), ("remedied, morris", {**REMEDIED, **MORRIS}))
PER_SIDE = {"quick": (32,), "default": (64,), "full": (64, 128)}
BOUND = 0.02  # the kinetic-energy deviation and the velocity L2, both at every output
GAIN = 2.0    # the shifted run's kinetic-energy deviation at most half the plain one's


def exact_velocity(x: np.ndarray, t: float) -> np.ndarray:
    """u = -e^(bt) cos(2 pi x) sin(2 pi y), v = e^(bt) sin(2 pi x) cos(2 pi y), b = -8 pi^2 / Re, U = 1."""
    a = math.exp(RATE_V * t)
    return a * np.stack([-np.cos(2 * np.pi * x[:, 0]) * np.sin(2 * np.pi * x[:, 1]),
                         np.sin(2 * np.pi * x[:, 0]) * np.cos(2 * np.pi * x[:, 1])], axis=1)


def history(result) -> dict:
    """KE / KE(0) / exp(RATE_KE t) and the velocity L2 error at every output, with their worst values."""
    t = np.array([s.t for s in result.snapshots])
    ke = np.array([0.5 * float(np.sum(s.m * np.einsum("ij,ij->i", s.v, s.v))) for s in result.snapshots])
    ratio = ke / ke[0] / np.exp(RATE_KE * t)
    l2 = np.array([math.sqrt(float(np.mean(np.sum((s.v - exact_velocity(s.x, s.t)) ** 2, axis=1))))
                   for s in result.snapshots])
    worst = int(np.argmax(np.abs(ratio - 1.0)))
    return {"t": t, "ratio": ratio, "l2": l2, "ke_dev": float(np.abs(ratio[worst] - 1.0)), "ke_worst_t": float(t[worst]),
            "l2_max": float(np.max(l2)), "l2_worst_t": float(t[int(np.argmax(l2))]), "ke_end": float(ratio[-1]),
            "l2_end": float(l2[-1])}


def plot(ctx: Context, runs: dict[str, dict]) -> str:
    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5))
    for k, (tag, r) in enumerate(runs.items()):
        style = "o-" if "remedied" in tag else "s--"
        left.plot(r["t"], r["ratio"], style, ms=3, lw=1, color=f"C{k}", label=tag)
        right.semilogy(r["t"], np.maximum(r["l2"], 1e-6), style, ms=3, lw=1, color=f"C{k}", label=tag)
    for y in (1 - BOUND, 1 + BOUND):
        left.axhline(y, color="0.6", ls=":", lw=0.8)
    right.axhline(BOUND, color="0.6", ls=":", lw=0.8)
    left.set(xlabel="t [s]", ylabel="KE / KE(0) / exp(-16 pi^2 t / Re)", title="kinetic energy against the exact decay")
    right.set(xlabel="t [s]", ylabel="rms |v - v_exact| / U", title="velocity field error")
    for ax in (left, right):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, ctx, "taylor_green_long.png")


def run(ctx: Context) -> Outcome:
    checks, rows, metrics, runs = [], [], {}, {}
    for n in PER_SIDE[ctx.profile]:
        base = {**BASE, "discretisation.dx": repr(1.0 / n)}
        for name, extra in (RUNS if n == 64 else RUNS[:2]):  # the morris floor once, at 64^2
            tag = f"{n}^2 {name}"
            scene, result, seconds = timed_simulation(SCENE, {**base, **extra}, ctx.engine)
            r = history(result)
            r.update(seconds=seconds, steps=result.steps, viscosity=scene.effects.viscosity.model)
            runs[tag] = r
            metrics[tag] = {k: v for k, v in r.items() if not isinstance(v, np.ndarray)}
            rows.append([tag, r["viscosity"], f"{100 * r['ke_dev']:.2f} (t = {r['ke_worst_t']:.1f})", f"{r['ke_end']:.4f}",
                         f"{100 * r['l2_max']:.2f} (t = {r['l2_worst_t']:.1f})", f"{100 * r['l2_end']:.2f}",
                         result.steps, f"{seconds:.1f}"])
        plain, remedied = runs[f"{n}^2 plain"], runs[f"{n}^2 remedied"]
        checks.append(Check(f"n{n}_remedy_gain", plain["ke_dev"] / remedied["ke_dev"], GAIN, sense=">=",
                            note=f"plain KE deviation {100 * plain['ke_dev']:.2f} % over remedied "
                                 f"{100 * remedied['ke_dev']:.2f} %"))
        if n >= 64:
            checks.append(Check(f"n{n}_remedied_ke_deviation", remedied["ke_dev"], BOUND,
                                note=f"worst at t = {remedied['ke_worst_t']:.1f} s; KE/exact at t = 2: "
                                     f"{remedied['ke_end']:.4f}"))
            checks.append(Check(f"n{n}_remedied_velocity_l2", remedied["l2_max"], BOUND,
                                note=f"worst at t = {remedied['l2_worst_t']:.1f} s, of U"))
        metrics[f"n{n}_time_ratio"] = remedied["seconds"] / plain["seconds"]
    table = markdown_table(["run", "viscosity", "max |KE/exact - 1| [%]", "KE/exact at t = 2", "max velocity L2 / U [%]",
                            "velocity L2 / U at t = 2 [%]", "steps", "wall [s]"], rows)
    notes = ("The plain runs break up (summation density on the stretched lattice). The remedied run with "
             "morris viscosity shows its floor: the eta^2 = 0.01 h^2 regularisation weakens the dissipation "
             "by about 1.5 %, so the kinetic energy creeps above the exact decay, linearly in t. "
             + " ".join(f"{n}^2: the remedies cost {metrics[f'n{n}_time_ratio']:.2f} x the plain run's wall time."
                        for n in PER_SIDE[ctx.profile]))
    return Outcome(checks=checks, table=table, figures=[plot(ctx, runs)], metrics=metrics, notes=notes)
