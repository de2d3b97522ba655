"""``sph explain``: one reference time step taken apart, on every shipped scene (docs/guide.md).

The printed pieces must be the engine's own numbers: the density sum, the EOS, the force terms
split by neighbour kind and pair by pair, and the integrator's update, each to round-off.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

from sph.core.registry import INTEGRATORS
from sph.core.schema import SceneError
from sph.explain import add_parser, explain, render, shrink
from sph.reference import integrate
from sph.verification.cases.crosscheck import QUICK  # the largest scenes at a coarser dx

ROOT = Path(__file__).resolve().parent.parent
SCENES = sorted((ROOT / "scenes").glob("*.toml"))
STEPS = ("Step 1", "Step 2", "Step 3", "Steps 4-5", "Step 6")


def run_cli(*argv: str) -> int:
    ap = argparse.ArgumentParser(prog="sph")
    sub = ap.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = ap.parse_args(["explain", *argv])
    return args.func(args)


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_explain_prints_every_step_on_every_shipped_scene(path, capsys):
    coarser = [f"--set={key}={value}" for key, value in QUICK.get(path.stem, {}).items()]
    assert run_cli(str(path), "--particles", "40", "--step", "1", *coarser) == 0
    out = capsys.readouterr().out
    for heading in STEPS:
        assert heading in out
    assert "FAIL" not in out
    assert "m/s^2" in out and "kg/m^3" in out and " Pa" in out


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_the_printed_terms_sum_to_the_engine_acceleration(path):
    """Particle 0 is a fluid particle in a corner of its block: next to walls where the scene has them."""
    e = explain(path, particles=40, step=2, particle=0, overrides=QUICK.get(path.stem))
    assert e.passed, e.checks
    scale = max(np.abs(e.a_engine).max(), 1e-300)
    pieces = [value for parts in e.terms.values() for value in parts.values()]
    np.testing.assert_allclose(sum(pieces), e.a_engine, rtol=0, atol=1e-12 * scale)
    # the per-term totals are the engine's, and the pair contributions add up to each term
    for name, parts in e.terms.items():
        np.testing.assert_allclose(sum(parts.values()), e.term_engine[name], rtol=0, atol=1e-12 * scale)
        if name != "gravity":
            pairs = sum(nb.terms[name] for nb in e.neighbours)
            np.testing.assert_allclose(pairs, e.term_engine[name], rtol=0, atol=1e-12 * scale)
    if any(nb.wall for nb in e.neighbours):
        assert all("walls" in parts for name, parts in e.terms.items() if name != "gravity")
    # step 1 by hand from the printed neighbours; with continuity density the state's rho and its rate
    if e.rho_state is None:
        rho = e.m * e.W0 + sum(nb.m * nb.W for nb in e.neighbours)
        assert rho == pytest.approx(e.rho_engine, rel=1e-14)
    else:
        assert e.rho_state == e.rho_engine
        assert sum(e.drho.values()) == pytest.approx(e.drho_engine, rel=1e-12, abs=1e-12 * abs(e.drho_engine))
    assert e.x_moved == pytest.approx(e.x_engine, rel=1e-14, abs=1e-14)  # the integrator's update, the scene's shift


def test_lecture_formulation_laplacian_viscosity_and_gaussian():
    """The lecture's own terms (pressure averaging, mu/2 (v_j V_j - v_i V_i) lapW, the Gaussian)."""
    e = explain(ROOT / "scenes" / "taylor_green_2d.toml", particles=100, step=1,
                overrides={"discretisation.formulation": '"lecture"', "discretisation.kernel": '"gaussian"',
                           "effects.viscosity.model": '"laplacian"'})
    assert e.passed, e.checks
    assert e.term_info["pressure"][0] == "reference/forces.py: pressure_lecture"
    assert e.term_info["viscosity"][0] == "reference/forces.py: viscosity_laplacian"
    assert np.abs(e.term_engine["viscosity"]).max() > 0



def test_the_lecture_scene_is_the_lecture_but_for_its_walls(capsys):
    assert run_cli(str(ROOT / "scenes" / "lecture_2d.toml"), "--particles", "40") == 0
    out = capsys.readouterr().out
    assert ("the lecture's choices: kernel gaussian, formulation lecture, viscosity laplacian, "
            "integrator symplectic_euler") in out
    assert "not the lecture's: walls dummy (the lecture names no walls" in out
    assert "pressure clamped at 0 (clamp_negative" in out
    assert "no lecture counterpart" not in out and out.count("(the lecture's term)") == 3
    assert "fixed (time.dt), " in out and "of the stability bound (acoustic" in out


def test_other_methods_show_the_lecture_value_beside_them_or_say_there_is_none():
    """The monaghan pressure and the Morris viscosity get the lecture's form on the same particles,
    evaluated independently here with reference/forces.py; artificial viscosity has no counterpart."""
    from sph.reference import forces
    from sph.reference.engine import ReferenceEngine
    from sph.reference.forces import Fields
    from sph.core.state import make_state

    e = explain(ROOT / "scenes" / "poiseuille_2d.toml", particles=60, step=0, particle=0)
    scene, state = shrink(ROOT / "scenes" / "poiseuille_2d.toml", 60)
    engine = ReferenceEngine(scene)
    state = make_state(scene)
    pairs = engine.find_pairs(state)
    rho, p = engine.density_and_pressure(pairs, state)
    fields = Fields(state.m, *engine.walls(pairs, state, rho, p))
    i = int(np.flatnonzero(state.id == 0)[0])
    assert scene.discretisation.formulation == "monaghan" and scene.effects.viscosity.model == "morris"
    np.testing.assert_allclose(e.lecture["pressure"][0], forces.pressure_lecture(pairs, fields)[i], rtol=1e-12)
    mu = scene.effects.viscosity.mu
    np.testing.assert_allclose(e.lecture["viscosity"][0], forces.viscosity_laplacian(pairs, fields, mu)[i],
                               rtol=1e-12, atol=1e-15)
    text = render(explain(ROOT / "scenes" / "hydrostatic_2d.toml", particles=40))
    assert "no lecture counterpart: a numerical viscosity" in text and "kernel wendland_c2 (the lecture's is" in text
    assert "auto: cfl 1 x the acoustic bound" in text and "rho0 |g| (H - y_i)" in text
    assert "(viscosity: every pair is zero here: the artificial viscosity acts only on approaching pairs" in text
    assert "Adami values" not in text  # the default particle sits in the middle, with no wall neighbour

def test_explicit_euler_and_hand_made_update():
    e = explain(ROOT / "scenes" / "hydrostatic_2d.toml", particles=50, step=3,
                overrides={"time.integrator": '"explicit_euler"'})
    assert e.passed, e.checks
    np.testing.assert_array_equal(e.x_new, e.x + e.dt * e.v)
    np.testing.assert_array_equal(e.v_new, e.v + e.dt * e.a_engine)


@pytest.mark.parametrize("integrator", list(INTEGRATORS))
@pytest.mark.parametrize("scene", ["hydrostatic_2d", "taylor_green_2d"])
def test_explain_explains_every_registered_integrator(integrator, scene):
    """Every integrator of sph.core.registry is taken apart as itself, with all checks passing: at step 0
    and at a later step (where leapfrog kicks with the acceleration kept from the step before); walls
    and viscosity (hydrostatic_2d), periodic axes and leapfrog's own scene (taylor_green_2d)."""
    for step in (0, 2):
        e = explain(ROOT / "scenes" / f"{scene}.toml", particles=40, step=step, particle=0,
                    overrides={"time.integrator": f'"{integrator}"'})
        assert e.passed, e.checks
        assert e.scene.time.integrator == integrator
        text = render(e)
        assert f"[reference/integrate.py: {integrator}]" in text and "FAIL" not in text
        # the update is the integrator's own, ending in the engine's step
        velocities = [value for _, value, unit in e.update if unit == "m/s"]
        positions = [value for _, value, unit in e.update if unit == "m"]
        assert velocities and positions
        np.testing.assert_array_equal(velocities[-1], e.v_engine)
        if e.shift is None:
            np.testing.assert_array_equal(positions[-1], e.x_engine)
        else:  # the scene's particle shift follows the integrator's update
            np.testing.assert_array_equal(positions[-1], e.x_new)
            np.testing.assert_allclose(e.x_moved, e.x_engine, rtol=0, atol=1e-14)
        for equation, _, _ in e.update:
            assert equation in text


def test_no_integrator_is_explained_as_another():
    """The registered integrators print different updates (no silent fallback to one of them)."""
    updates = {name: tuple(equation for equation, _, _ in explain(
        ROOT / "scenes" / "hydrostatic_2d.toml", particles=30, step=1,
        overrides={"time.integrator": f'"{name}"'}).update) for name in INTEGRATORS}
    assert len(set(updates.values())) == len(INTEGRATORS), updates


def test_an_integrator_that_reports_no_updates_is_refused_clearly(monkeypatch):
    """An integrator that does not trace its updates cannot be explained: one clear error, not another's steps."""
    real = integrate.INTEGRATORS["symplectic_euler"]

    def silent(state, dt, acceleration, density_rate, wrap, book, trace=integrate.untraced):
        real(state, dt, acceleration, density_rate, wrap, book)

    monkeypatch.setitem(integrate.INTEGRATORS, "symplectic_euler", silent)
    with pytest.raises(ValueError, match="cannot take the integrator 'symplectic_euler' apart") as info:
        explain(ROOT / "scenes" / "hydrostatic_2d.toml", particles=30)
    assert "\n" not in str(info.value)


def test_default_particle_is_a_fluid_particle_near_the_centre():
    e = explain(ROOT / "scenes" / "hydrostatic_2d.toml", particles=50)
    assert e.id < e.n_fluid
    assert e.x == pytest.approx([0.25, 0.5], abs=0.1)


def test_shrink_picks_a_dx_for_about_n_fluid_particles():
    path = ROOT / "scenes" / "hydrostatic_2d.toml"  # 800 fluid particles at its own dx = 0.025
    for n, dx in ((200, 0.05), (50, 0.1), (800, 0.025), (3000, 0.0125)):
        scene, state = shrink(path, n)
        assert scene.discretisation.dx == pytest.approx(dx)
        assert state.n_fluid == pytest.approx(n, rel=0.1)
    scene, _ = shrink(path, 50, {"discretisation.dx": "0.025"})  # an explicit dx is kept
    assert scene.discretisation.dx == 0.025


@pytest.mark.parametrize("argv, error, fragment", [
    (("scenes/no_such_scene.toml",), SceneError, "cannot read the scene file"),
    (("scenes/hydrostatic_2d.toml", "--particle", "100000"), ValueError, "no such particle"),
    (("scenes/hydrostatic_2d.toml", "--particles", "50", "--particle", "60"), ValueError, "wall particle"),
    (("scenes/hydrostatic_2d.toml", "--set", "discretisation.dxx=0.1"), SceneError, "did you mean"),
    (("scenes/hydrostatic_2d.toml", "--set", "discretisation.dx=1e-6"), SceneError, "explain runs the reference"),
])
def test_bad_input_is_one_clear_error(argv, error, fragment, monkeypatch):
    monkeypatch.chdir(ROOT)
    with pytest.raises(error, match=fragment) as info:
        run_cli(*argv)
    assert "\n" not in str(info.value) and "--engine" not in str(info.value)


@pytest.mark.parametrize("argv, fragment", [
    (("--particle", "-1"), "argument --particle: must be >= 0"),
    (("--particles", "0"), "argument --particles: must be from 1"),
    (("--step", "-1"), "argument --step: must be from 0"),
    (("--step", "two"), "expected a whole number"),
])
def test_bad_options_are_refused_by_the_parser(argv, fragment, monkeypatch, capsys):
    from sph import cli
    monkeypatch.chdir(ROOT)
    with pytest.raises(SystemExit) as info:
        cli.main(["explain", "scenes/hydrostatic_2d.toml", *argv])
    lines = capsys.readouterr().err.strip().splitlines()
    assert info.value.code == 2 and len(lines) == 1 and fragment in lines[0], lines


@pytest.mark.parametrize("kwargs, fragment", [({"particles": 0}, "--particles"), ({"step": -1}, "--step"),
                                              ({"particle": -1}, "no such particle")])
def test_the_api_refuses_what_the_parser_would(kwargs, fragment, monkeypatch):
    monkeypatch.chdir(ROOT)
    with pytest.raises(ValueError, match=fragment):
        explain("scenes/hydrostatic_2d.toml", **kwargs)


def test_the_sph_command_maps_bad_input_to_status_2(capsys, monkeypatch):
    """Once sph/cli.py registers the subcommand (sph.explain.add_parser), bad input exits with 2."""
    from sph import cli
    try:
        cli.parser().parse_args(["explain", "x.toml"])
    except SystemExit:
        pytest.skip("sph explain is not registered in sph/cli.py yet")
    monkeypatch.chdir(ROOT)
    assert cli.main(["explain", "scenes/hydrostatic_2d.toml", "--particle", "100000"]) == 2
    assert "no such particle" in capsys.readouterr().err
    assert cli.main(["explain", "scenes/hydrostatic_2d.toml", "--particles", "30"]) == 0


def test_every_departure_from_the_lecture_is_named():
    from sph.core.scene import load_scene
    from sph.explain import lecture_choices

    scene = load_scene(ROOT / "scenes" / "lecture_2d.toml", {
        "effects.pressure.gamma": "1.0", "effects.pressure.background": "5.0", "output.grid.shepard": "true",
        "time.integrator": '"leapfrog"'})
    ours, others = lecture_choices(scene)
    assert ours == ["kernel gaussian", "formulation lecture", "viscosity laplacian"]
    text = ", ".join(others)
    for fragment in ("integrator leapfrog (the lecture's is symplectic_euler)", "gamma = 1 (the lecture's is 7)",
                     "background pressure 5 Pa", "Shepard-normalised", "walls dummy", "clamped at 0"):
        assert fragment in text, text
    shipped = lecture_choices(load_scene(ROOT / "scenes" / "lecture_2d.toml"))[1]
    assert [item.split(" (")[0] for item in shipped] == ["walls dummy", "pressure clamped at 0"]  # as shipped


def test_explain_takes_the_remedies_apart():
    """Continuity density, diffusion, kernel correction and a velocity-damped start: the state's rho and
    d rho/dt by part, the damping as a term, each named as not the lecture's, every check to 1e-10."""
    e = explain(ROOT / "scenes" / "hydrostatic_2d.toml", particles=40, step=2, overrides={
        "discretisation.density": '"continuity"', "effects.density_diffusion": '{model="fourtakas"}',
        "effects.kernel_correction": "{}", "effects.damped_start": '{model="velocity", duration=0.2, rate=10.0}'})
    assert e.passed, e.checks
    assert e.rho_state is not None and set(e.drho) == {"continuity", "diffusion (fourtakas)"}
    assert "damped_start" in e.terms
    text = render(e)
    for phrase in ("density continuity", "density diffusion fourtakas", "kernel correction bonet_lok",
                   "damped start velocity", "rho_i^(n+1) = rho_i^n + dt (d rho/dt)_i(x^n, v^(n+1))"):
        assert phrase in text, phrase


def test_explain_shows_the_particle_shift():
    """Particle shifting on a jittered periodic lattice: the shift printed with steps 4-5, named as not the
    lecture's, and the position check holds with it (x from the integrator plus dr_i is the engine's)."""
    e = explain(ROOT / "scenes" / "taylor_green_2d.toml", particles=200, step=2, overrides={
        "fluid.jitter": "0.1", "effects.particle_shifting": '{model="sun2017"}'})
    assert e.passed, e.checks
    assert e.shift is not None and np.linalg.norm(e.shift) > 1e-3 * np.linalg.norm(e.x_engine - e.x)
    assert np.allclose(e.x_moved, e.x_engine, rtol=0, atol=1e-12)
    text = render(e)
    for phrase in ("particle shifting sun2017 after each step", "dr_i = -C h U dt phi_i sum_j w_ij V_j gradW_ij"):
        assert phrase in text, phrase
