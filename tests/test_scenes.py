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


def deepest_reach(result) -> float:
    """How far any fluid particle got past the container's faces over the run, in units of dx (the
    first layer of wall particles sits at 1/2)."""
    scene = result.scene
    box = scene.walls.container
    reach = 0.0
    for snap in result.snapshots:
        x = snap.x[~snap.is_wall]
        for a in range(scene.dim):
            if scene.periodic[a]:
                continue
            reach = max(reach, float((box.lower[a] - x[:, a]).max()))
            if f"+{'xyz'[a]}" not in box.open:
                reach = max(reach, float((x[:, a] - box.upper[a]).max()))
    return reach / scene.discretisation.dx


@pytest.mark.parametrize("name", ["lecture_2d", pytest.param("lecture_3d", marks=pytest.mark.slow)])
def test_the_lecture_scenes_run_to_their_end_inside_their_walls(name):
    """The lecture's method with dummy walls runs to t_end without the watchdog tripping, and no fluid
    particle passes the second layer of wall particles (1.5 dx behind the face; the walls are 4 layers
    thick) at any output. Splashes do reach between the first two layers: 0.76 dx in 2-D, at the ceiling."""
    result = sph.simulate(sph.load_scene(SCENES / f"{name}.toml"), engine="fast")
    assert result.snapshots[-1].t == pytest.approx(result.scene.scene.t_end)
    assert deepest_reach(result) < 1.5
    front = max(float(s.x[~s.is_wall, 0].max()) for s in result.snapshots)
    assert front > 0.97  # the surge reached the far wall at x = 1 m
