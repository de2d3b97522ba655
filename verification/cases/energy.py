"""Total energy of a standing sound wave: symplectic Euler bounded, O(dt); leapfrog O(dt^2); explicit
Euler grows."""

from __future__ import annotations

import numpy as np

import sph
from sph.driver.diagnostics import diagnostics
from sph.driver.engines import make_engine
from sph.driver.plotting import pyplot
from sph.verification.case import Check, Context, Outcome, markdown_table, save_figure, single_thread

NAME = "energy"
TITLE = "Energy: symplectic Euler bounded and O(dt), leapfrog O(dt^2), explicit Euler grows"
WHAT = ("`monaghan` with summation density and no viscosity is Hamiltonian: kinetic plus Tait internal "
        "energy is conserved up to the integrator's error (lecture slip 4). A 2-D periodic box of 20 x 20 "
        "particles carries a standing sound wave, v = U (sin 2 pi x, sin 2 pi y), U = 0.01 m/s, c0 = 10 m/s, "
        "dt = 0.25 h / c0, 10 000 steps (3000 in quick). Error |E(t) - E(0)| / E_kin(0). Symplectic Euler: "
        "mean error over the last 1000 steps within 1.25 of the first 1000 and no linear trend (bounded), "
        "order 1 +- 0.3 from dt and dt/2, level omega dt / pi within 15 %; leapfrog: order 2 +- 0.3, level "
        "(omega dt)^2 / 8 within 15 %; explicit Euler: the error grows (last/first tenth of its run >= 3), at "
        "the rate ln(1 + (omega dt)^2) per step within 10 %, with omega the wave's frequency measured from "
        "the leapfrog run.")

# The set-up (SI units). Mach U/c0 = 1e-3: the wave stays linear over the whole run. At Mach 0.1 (U =
# c0/10) it steepens without viscosity and its energy cascades to the particle scale, where omega dt
# is ~1 and no integrator is in its asymptotic regime (measured with a 1-D wave at Mach 0.1:
# leapfrog order 1.6).
N_SIDE, L, RHO0, C0, U = 20, 1.0, 1000.0, 10.0, 0.01
CFL = 0.25  # dt = CFL h / c0, the acoustic bound of docs/physics.md (|v| << c0)
SAMPLE = 5  # energy every 5 steps at dt, every 10 at dt/2: the same instants
WINDOW = 1000  # steps at dt for the first/last means
BLOW_UP = 10.0  # explicit Euler stops once the error reaches 10 E_kin(0)

# Bounds, for a linear mode of frequency omega (each Fourier mode of the linearised SPH equations is
# one, started at x = 0 with velocity), backward error analysis gives exactly:
#   symplectic Euler: dE/E0 = (omega dt / 2) sin(2 omega t)  -> mean |dE|/E0 = omega dt / pi, order 1
#   leapfrog:         dE/E0 = (omega dt)^2 / 4 sin^2(omega t) -> mean = (omega dt)^2 / 8,   order 2
#   explicit Euler:   E_(n+1) = (1 + omega^2 dt^2) E_n        -> grows without bound
# Bounded means no secular drift: the last window's mean equals the first's up to the window-to-window
# scatter of an oscillation's mean (< 2 % here); a drift adding a quarter of the error level fails.
DRIFT_RATIO = 1.25
TREND = 0.1  # linear-fit change of dE/E0 over the run, as a fraction of the mean |dE|/E0
# Order from dt and dt/2: the O(dt^2) (SE) and O(dt^4) (leapfrog) corrections shift it by < 0.02 at
# omega dt = 0.1; 0.3 leaves room for the nonlinear and dispersive corrections and still fails a
# leapfrog that is first order, or a symplectic Euler that is second.
ORDER_TOL = 0.3
LEVEL_TOL = 0.15  # error levels against the closed forms (measured within 3 %)
RATE_TOL = 0.1  # explicit Euler growth rate against ln(1 + (omega dt)^2) (measured within 1 %)
GROWTH = 3.0


def _table(integrator: str) -> dict:
    return {
        "scene": {"name": f"energy_{integrator}", "dimension": 2, "t_end": 1.0},
        "discretisation": {"dx": L / N_SIDE, "h_over_dx": 1.3, "kernel": "wendland_c2", "formulation": "monaghan"},
        "time": {"integrator": integrator},
        "domain": {"lower": [0.0, 0.0], "upper": [L, L], "periodic": [True, True]},
        "fluid": {"rho0": RHO0, "block": [{"lower": [0.0, 0.0], "upper": [L, L],
                                           "velocity": [f"{U}*sin(2*pi*x)", f"{U}*sin(2*pi*y)"]}]},
        "effects": {"pressure": {"c0": C0}},
    }


def run_wave(engine_name: str, integrator: str, dt: float, steps: int, every: int, stop: float = np.inf) -> dict:
    """The standing wave stepped at dt; the energy error and the kinetic energy every ``every`` steps
    (also the integrator_order case's run)."""
    scene = sph.parse_scene(_table(integrator))
    state = sph.make_state(scene)
    engine = make_engine(engine_name, scene)

    def energy():
        ev = engine.evaluate(state)
        return diagnostics(scene, state, ev.rho, ev.p)

    d0 = energy()
    E0, scale = d0["total_energy"], d0["kinetic"]  # internal energy is 0 on the rest lattice
    step, error, kinetic = [], [], []
    for n in range(1, steps + 1):
        engine.step(state, dt)
        if n % every == 0:
            d = energy()
            step.append(n)
            error.append((d["total_energy"] - E0) / scale)
            kinetic.append(d["kinetic"])
            if not abs(error[-1]) < stop:  # also stops on NaN
                break
    return {"integrator": integrator, "dt": dt, "step": np.array(step), "error": np.array(error),
            "kinetic": np.array(kinetic), "scale": scale, "internal0": d0["internal"]}


def _window_means(r: dict, last_step: int) -> tuple[float, float]:
    """Mean |dE|/E0 over the first and the last WINDOW steps (of a run of last_step steps)."""
    e, s = np.abs(r["error"]), r["step"]
    window = min(WINDOW, last_step // 2)
    return float(e[s <= window].mean()), float(e[s > last_step - window].mean())


def mean_error(r: dict, until: float) -> float:
    """Mean |dE|/E0 over samples with t <= until (the window common to dt and dt/2)."""
    t = r["step"] * r["dt"]
    return float(np.abs(r["error"][t <= until * (1 + 1e-12)]).mean())


def _omega(r: dict) -> float:
    """The wave's angular frequency from the kinetic energy's zero crossings about its mean
    (E_kin ~ cos^2(omega t) oscillates with period pi / omega)."""
    t = r["step"] * r["dt"]
    y = r["kinetic"] - r["kinetic"].mean()
    k = np.nonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0)[0]
    crossings = t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])
    if len(crossings) < 2:
        return float("nan")
    half_period = (crossings[-1] - crossings[0]) / (len(crossings) - 1)  # of the kinetic energy
    return float(np.pi / (2 * half_period))


def _slope(r: dict) -> float:
    """Least-squares change of dE/E0 over the run (a secular trend), signed."""
    t = r["step"] * r["dt"]
    return float(np.polyfit(t, r["error"], 1)[0] * (t[-1] - t[0]))


def _plot(ctx: Context, runs: dict, levels: dict) -> str:
    plt = pyplot()

    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.4), gridspec_kw={"width_ratios": [2, 1]})
    styles = {"symplectic_euler": "tab:blue", "leapfrog": "tab:green", "explicit_euler": "tab:red"}
    for (integrator, half), r in runs.items():
        label = f"{integrator.replace('_', ' ')}, dt{'/2' if half else ''}"
        err = np.maximum(np.abs(r["error"]), 1e-12)
        left.semilogy(r["step"] * r["dt"], err, color=styles[integrator], lw=0.6,
                      alpha=0.5 if half else 0.9, ls="--" if half else "-", label=label)
    for name, level in levels.items():
        left.axhline(level, color=styles[name], ls=":", lw=1)
    left.set_xlabel("t [s]")
    left.set_ylabel("|E(t) - E(0)| / E_kin(0)")
    left.set_title("energy error (dotted: closed-form mean level at dt)")
    left.set_ylim(1e-7, 30)
    left.legend(fontsize=7, loc="lower right")
    for (integrator, half), r in runs.items():
        if half:
            continue
        n = r["step"] <= 200
        right.plot(r["step"][n], r["error"][n], color=styles[integrator], marker=".", ms=3, lw=0.8,
                   label=integrator.replace("_", " "))
    right.set_ylim(-0.06, 0.12)
    right.set_xlabel("step (dt)")
    right.set_ylabel("(E(t) - E(0)) / E_kin(0)")
    right.set_title("first 200 steps")
    right.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, ctx, "energy_error.png")


def run(ctx: Context) -> Outcome:
    steps = ctx.pick(3000, 10_000)
    h = (L / N_SIDE) * 1.3
    dt = CFL * h / C0
    with single_thread():
        runs = {}
        for integrator in ("symplectic_euler", "leapfrog"):
            runs[(integrator, False)] = run_wave(ctx.engine, integrator, dt, steps, SAMPLE)
            # dt/2 for as many steps: the first half of the time, at the same instants
            runs[(integrator, True)] = run_wave(ctx.engine, integrator, dt / 2, steps, 2 * SAMPLE)
        runs[("explicit_euler", False)] = run_wave(ctx.engine, "explicit_euler", dt, steps, 1, stop=BLOW_UP)

    se, le, ee = runs[("symplectic_euler", False)], runs[("leapfrog", False)], runs[("explicit_euler", False)]
    omega = _omega(le)
    wdt = omega * dt
    half_time = 0.5 * steps * dt
    order = {name: float(np.log2(mean_error(runs[(name, False)], half_time)
                                 / mean_error(runs[(name, True)], half_time)))
             for name in ("symplectic_euler", "leapfrog")}
    se_first, se_last = _window_means(se, steps)
    le_first, le_last = _window_means(le, steps)
    se_level, le_level = float(np.abs(se["error"]).mean()), float(np.abs(le["error"]).mean())
    se_theory, le_theory = wdt / np.pi, wdt**2 / 8
    se_trend = _slope(se)
    # explicit Euler: ln(E/E0) against the step number, and the growth over its own run
    ratio_e = 1.0 + ee["error"]
    rate = float(np.polyfit(ee["step"], np.log(ratio_e), 1)[0]) if np.all(ratio_e > 0) else float("nan")
    rate_theory = float(np.log1p(wdt**2))
    tenth = max(1, len(ee["error"]) // 10)
    ee_growth = float(np.abs(ee["error"][-tenth:]).mean() / np.abs(ee["error"][:tenth]).mean())

    checks = [
        Check("symplectic_euler_drift_ratio", se_last / se_first, DRIFT_RATIO,
              note=f"mean error, last {min(WINDOW, steps // 2)} steps / first (bounded: ~1)"),
        Check("symplectic_euler_trend", abs(se_trend) / se_level, TREND,
              note="abs(linear-fit change of dE/E0 over the run) / mean error"),
        Check("symplectic_euler_order_deviation", abs(order["symplectic_euler"] - 1.0), ORDER_TOL,
              note=f"order {order['symplectic_euler']:.3f} from dt and dt/2 (theory 1)"),
        Check("symplectic_euler_level_deviation", abs(se_level / se_theory - 1.0), LEVEL_TOL,
              note=f"mean error {se_level:.3g} vs omega dt / pi = {se_theory:.3g}"),
        Check("leapfrog_order_deviation", abs(order["leapfrog"] - 2.0), ORDER_TOL,
              note=f"order {order['leapfrog']:.3f} from dt and dt/2 (theory 2)"),
        Check("leapfrog_level_deviation", abs(le_level / le_theory - 1.0), LEVEL_TOL,
              note=f"mean error {le_level:.3g} vs (omega dt)^2 / 8 = {le_theory:.3g}"),
        Check("explicit_euler_growth", ee_growth, GROWTH, sense=">=",
              note=f"mean error, last tenth / first tenth of its {int(ee['step'][-1])} steps"),
        Check("explicit_euler_rate_deviation", abs(rate / rate_theory - 1.0), RATE_TOL,
              note=f"growth of ln E {rate:.4g} per step vs ln(1 + (omega dt)^2) = {rate_theory:.4g}"),
    ]
    rows = []
    for (integrator, half), r in runs.items():
        first, last = _window_means(r, int(r["step"][-1]))
        rows.append([integrator, "dt/2" if half else "dt", r["dt"], int(r["step"][-1]),
                     first, last, float(np.abs(r["error"]).max()), float(r["error"][-1])])
    table = markdown_table(["integrator", "step", "dt [s]", "steps run", "mean abs(dE)/E0, first window",
                            "mean abs(dE)/E0, last window", "max abs(dE)/E0", "final dE/E0"], rows)
    table += (f"\nE0 here is E_kin(0), the error scale. Windows: the first and last {WINDOW} steps of a "
              f"run (half the run where it is shorter, as for explicit Euler).\n")
    metrics = {
        "steps": steps, "dt": dt, "particles": N_SIDE**2, "omega": omega, "omega_c0": 2 * np.pi * C0 / L,
        "omega_dt": wdt, "E_kin0": se["scale"], "E_int0": se["internal0"],
        "symplectic_euler": {"order": order["symplectic_euler"], "first": se_first, "last": se_last,
                             "level": se_level, "level_theory": se_theory, "trend": se_trend,
                             "max": float(np.abs(se["error"]).max())},
        "leapfrog": {"order": order["leapfrog"], "first": le_first, "last": le_last, "level": le_level,
                     "level_theory": le_theory, "max": float(np.abs(le["error"]).max())},
        "explicit_euler": {"steps_to_blow_up": int(ee["step"][-1]), "rate": rate, "rate_theory": rate_theory,
                           "growth": ee_growth, "final": float(ee["error"][-1])},
    }
    quick = (f"Quick profile: {steps} steps instead of 10 000 (windows: the first and last {WINDOW} of "
             f"{steps}). ") if ctx.quick else ""
    notes = (f"{quick}E0 = E_kin(0) = {se['scale']:.4g} J (internal energy {se['internal0']:.2g} J on the rest "
             f"lattice). dt = {dt:.4g} s; the wave's frequency, measured from the leapfrog run, is omega = "
             f"{omega:.4g} rad/s (omega dt = {wdt:.3f}; 2 pi c0 / L = {2 * np.pi * C0 / L:.4g}: the SPH sound "
             f"speed is {omega / (2 * np.pi * C0 / L):.3f} c0 at 20 particles a wavelength). The dt/2 runs take "
             f"as many steps and so cover the first half of the time; the orders compare the mean error over "
             f"that common half. Explicit Euler stops once its error reaches {BLOW_UP:g} E0 (after "
             f"{int(ee['step'][-1])} steps): its energy grows by the factor 1 + (omega dt)^2 every step, as the "
             f"closed form says, so it cannot run the full length. Energies are order-independent sums, so the "
             f"fast engine's reordering does not enter. One Numba thread (faster at 400 particles; same numbers).")
    levels = {"symplectic_euler": se_theory, "leapfrog": le_theory}
    figures = [_plot(ctx, runs, levels)]
    return Outcome(checks=checks, table=table, figures=figures, metrics=metrics, notes=notes)
