"""The shipped scenes do what their comments say (fast engine, shipped resolution)."""

from __future__ import annotations

from pathlib import Path

import pytest

import sph

SCENES = Path(__file__).resolve().parent.parent / "scenes"


def test_hydrostatic_column_settles_to_rho0_g_H():
    """The foundation's done-criterion: after settling, the bottom pressure (interior linear fit,
    averaged over the second half of the run) is within 5 % of rho0 g H, and so is the slope
    dp/dy against rho0 g (exact Tait solution, p << k: p = rho0 g (H - y), docs/physics.md)."""
    result = sph.simulate(sph.load_scene(SCENES / "hydrostatic_2d.toml"), engine="fast")
    hydro = result.summary["hydrostatic"]
    assert abs(hydro["bottom_pressure_ratio"] - 1) < 0.05, hydro
    assert abs(hydro["slope_ratio"] - 1) < 0.05, hydro


def test_lecture_formulation_halves_the_pressure_force():
    """The lecture's 1/2 (p_i V_i + p_j V_j) averaging gives -grad(p)/2 on a lattice, so the column
    needs twice the pressure to stand: the settled bottom pressure is 2 rho0 g H (within 10 %).
    Started at the full-force balance, the column oscillates strongly; 1 s averages ~2.5 periods."""
    scene = sph.load_scene(SCENES / "hydrostatic_2d.toml", {"discretisation.formulation": '"lecture"',
                                                           "scene.t_end": "1.0"})
    hydro = sph.simulate(scene, engine="fast").summary["hydrostatic"]
    assert hydro["bottom_pressure_ratio"] == pytest.approx(2.0, rel=0.10), hydro
