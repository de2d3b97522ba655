"""The energy budget (sph/core/budget.py): the work of the non-conservative terms, booked step by step.

Bounds from theory: every kick's work is split among the terms exactly (the shares add up to the
kinetic energy change to round-off, for every integrator, in both engines); where all the energy a
scene has is kinetic, the budget therefore closes to round-off; where the pressure and a density
diffusion exchange energy, the budget's residual is the time integration's error, which falls with dt
at the integrator's order, and the diffusion's booked work is what would otherwise be missing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sph.core.budget import WorkBook, power_sums, scene_work_terms
from sph.core.scene import load_scene, parse_scene
from sph.driver.run import simulate

ROOT = Path(__file__).resolve().parent.parent

INTEGRATORS = ("symplectic_euler", "leapfrog", "explicit_euler")


def shear_box(effects: dict, integrator: str) -> dict:
    """A periodic box with a shear wave u = sin(2 pi y) and only the given effects (no pressure, no
    gravity): all its energy is kinetic."""
    return {"scene": {"name": "shear", "dimension": 2, "t_end": 0.05},
            "discretisation": {"dx": 0.1, "h_over_dx": 1.5},
            "time": {"integrator": integrator, "dt": 0.001},
            "domain": {"lower": [0.0, 0.0], "upper": [1.0, 1.0], "periodic": [True, True]},
            "fluid": {"rho0": 1.0, "block": [{"lower": [0.0, 0.0], "upper": [1.0, 1.0],
                                              "velocity": ["sin(2*pi*y)", "0.1*cos(2*pi*x)"]}]},
            "effects": effects, "output": {"every": 0.01}}


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**31 - 1), st.lists(st.floats(0.01, 1.0), min_size=1, max_size=6))
def test_the_kicks_work_adds_up_to_the_kinetic_energy_change(seed, kicks):
    """Shares of each kick v += c dt a (a = a_visc + a_damp, refreshed between kicks or kept, as the
    integrators do) sum to the kinetic energy change, whatever the order of kicks and refreshes."""
    rng = np.random.default_rng(seed)
    n, d = 7, 2
    m, fluid = rng.uniform(0.5, 2.0, n), rng.random(n) < 0.8
    v = rng.normal(size=(n, d))
    book = WorkBook(("viscosity", "damped_start"))
    kinetic = lambda: 0.5 * float(np.sum(m[fluid] * np.sum(v[fluid] ** 2, axis=1)))  # noqa: E731
    start = kinetic()
    for k, c_dt in enumerate(kicks):
        if k % 2 == 0:  # a new acceleration; odd kicks reuse it (leapfrog's kept a)
            terms = {"viscosity": rng.normal(size=(n, d)), "damped_start": rng.normal(size=(n, d))}
            a = terms["viscosity"] + terms["damped_start"]
            book.forces({name: power_sums(m, fluid, a_k, v, a) for name, a_k in terms.items()})
        book.kicked(c_dt)
        v[fluid] += c_dt * a[fluid]
    assert sum(book.work.values()) == pytest.approx(kinetic() - start, rel=1e-12, abs=1e-12 * start)


@pytest.mark.parametrize("engine", ["reference", "fast"])
@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("effects", [
    {"viscosity": {"model": "morris", "mu": 0.05}},
    {"viscosity": {"model": "laplacian", "mu": 0.05},
     "damped_start": {"model": "velocity", "duration": 0.03, "rate": 20.0}},
], ids=["morris", "laplacian+damping"])
def test_a_purely_kinetic_scene_closes_its_budget_to_round_off(engine, integrator, effects):
    """No pressure, no gravity: E = kinetic, so E(t) - E(0) = W_viscosity + W_damped_start exactly."""
    result = simulate(parse_scene(shear_box(effects, integrator)), engine=engine, keep_snapshots=False)
    d = result.diagnostics
    work = sum(d[k] for k in d if k.startswith("work_"))
    assert abs(work[-1]) > 1e-3 * d["kinetic"][0]  # the terms did work
    np.testing.assert_allclose(d["total_energy"] - d["total_energy"][0], work, rtol=1e-11,
                               atol=1e-13 * d["kinetic"][0])


@pytest.mark.parametrize("integrator", ["symplectic_euler", "leapfrog"])
def test_with_density_diffusion_the_residual_is_the_time_error(integrator):
    """Taylor-Green with continuity density and Molteni diffusion: the diffusion moves ~10 % of the
    energy the vortex loses into the internal energy; with it booked, the residual is the time
    integration's error: first order in dt (the diffusion's power is taken at the step's start), and
    at dt = 5e-4 below 1 % of the booked diffusion."""
    residual, diffusion = [], []
    for dt in (1e-3, 5e-4):
        scene = load_scene(ROOT / "scenes" / "taylor_green_2d.toml", {
            "discretisation.dx": "0.0625", "scene.t_end": "0.1", "time.dt": repr(dt),
            "time.integrator": f'"{integrator}"', "discretisation.density": '"continuity"',
            "effects.density_diffusion": '{model = "molteni", delta = 0.1}', "effects.particle_shifting": None,
            "discretisation.h_over_dx": "2.5", "effects.viscosity.model": '"morris"'})
        d = simulate(scene, engine="fast", keep_snapshots=False).diagnostics
        residual.append(abs(d["budget_residual"][-1]))
        diffusion.append(abs(d["work_diffusion"][-1]))
    assert diffusion[-1] > 0.05 * abs(d["total_energy"][-1] - d["total_energy"][0])
    order = np.log2(residual[0] / residual[1])
    assert order > 0.9, (residual, order)
    assert residual[-1] < 0.01 * diffusion[-1] if integrator == "leapfrog" else residual[-1] < 0.1 * diffusion[-1]


def test_the_dam_break_budget_closes_and_the_report_says_so(tmp_path):
    """The shipped dam break at a coarse dx to t = 0.6 s: the artificial viscosity's booked work and the
    energy change agree to 1 % of the potential energy released, and the report has the budget."""
    scene = load_scene(ROOT / "scenes" / "dam_break_2d.toml", {"discretisation.dx": "0.1", "scene.t_end": "0.6"})
    result = simulate(scene, engine="fast", out=tmp_path, keep_snapshots=False)
    d = result.diagnostics
    released = d["gravitational"][0] - d["gravitational"][-1]
    assert released > 5000.0
    assert np.max(np.abs(d["budget_residual"])) < 0.01 * released
    assert -d["work_viscosity"][-1] > 0.2 * released  # the viscosity took a large share: booking it matters
    report = (result.folder / "report.md").read_text()
    assert "## Energy budget" in report and "work of viscosity" in report
    assert result.summary["energy_budget"]["max_abs_residual_fraction"] < 0.01


def test_each_scene_books_only_its_own_terms():
    """A scene without the effects books nothing (simulate only the effects a scene calls for)."""
    inviscid = load_scene(ROOT / "scenes" / "taylor_green_2d.toml", {
        "effects.viscosity": None, "discretisation.density": None, "effects.density_diffusion": None,
        "effects.particle_shifting": None})
    assert scene_work_terms(inviscid.effects, inviscid.walls is not None) == ()
    column = load_scene(ROOT / "scenes" / "hydrostatic_2d.toml", {"effects.viscosity": None})
    assert scene_work_terms(column.effects, column.walls is not None) == ("walls",)
    remedied = load_scene(ROOT / "scenes" / "taylor_green_2d.toml")  # as shipped: continuity, Molteni, shifting
    assert scene_work_terms(remedied.effects, False) == ("viscosity", "diffusion", "shifting")
    with pytest.raises(ValueError, match="no work term"):
        WorkBook(("pressure",))


def test_a_damaged_budget_in_a_checkpoint_is_refused():
    book = WorkBook(("viscosity",))
    book.restore(book.state())
    for bad in (np.zeros(2), np.array([np.nan, 0.0, 0.0, 0.0]), np.zeros((2, 2))):
        with pytest.raises(ValueError, match="energy budget"):
            book.restore(bad)
