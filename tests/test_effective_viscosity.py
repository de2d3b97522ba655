"""The effective-viscosity case's pieces: the viscosity a scene stands for, the shear wave built from
a scene's settings, and the decay fit (the case itself runs in `sph verify`)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

import sph
from sph.driver.report import what_ran
from sph.verification.case import SCENES
from sph.verification.cases import effective_viscosity as ev


def test_the_viscosity_a_scene_stands_for():
    dam = sph.load_scene(SCENES / "dam_break_2d.toml")
    # Monaghan (2005): alpha h c0 / (2 (d + 2)), 2-D: / 8
    assert dam.kinematic_viscosity == pytest.approx(0.05 * 1.3 * 0.0625 * 125.2 / 8, rel=1e-12)
    assert sph.load_scene(SCENES / "taylor_green_2d.toml").kinematic_viscosity == pytest.approx(0.01)
    inviscid = sph.load_scene(SCENES / "dam_break_2d.toml", {"effects.viscosity": None})
    assert inviscid.kinematic_viscosity is None
    assert "numerical viscosity: artificial, alpha = 0.05" in what_ran(dam, "fast")
    assert "0.0636 m^2/s" in what_ran(dam, "fast")


def test_the_shear_wave_keeps_the_scenes_settings_and_drops_the_rest():
    scene = sph.load_scene(SCENES / "dam_break_2d.toml")  # continuity density, Fourtakas diffusion
    wave = ev.shear_wave(scene)
    assert wave.discretisation == scene.discretisation and wave.time == scene.time
    assert wave.effects.viscosity == scene.effects.viscosity and wave.effects.pressure.c0 == scene.c0
    assert wave.effects.gravity is None and wave.walls is None and wave.periodic == (True, True)
    assert wave.effects.density_diffusion.model == "molteni"  # no gravity: no hydrostatic part
    assert wave.effects.density_diffusion.delta == scene.effects.density_diffusion.delta
    side = ev.PER_SIDE * scene.discretisation.dx
    k = 2 * math.pi / side
    assert wave.domain.upper == pytest.approx((side, side))
    assert wave.scene.t_end == pytest.approx(ev.DECAY / (scene.kinematic_viscosity * k * k))
    with pytest.raises(ValueError, match="no viscosity"):
        ev.shear_wave(sph.load_scene(SCENES / "dam_break_2d.toml", {"effects.viscosity": None}))


def test_the_fit_returns_the_viscosity_of_an_exact_decay():
    wave = ev.shear_wave(sph.load_scene(SCENES / "taylor_green_2d.toml"))
    k = 2 * math.pi / wave.domain.upper[1]
    rng = np.random.default_rng(1)
    x = rng.uniform(0, wave.domain.upper[1], size=(400, 2))
    nu = 0.0123
    snaps = []
    for t in np.linspace(0.0, 1.0, 11):
        v = np.zeros_like(x)
        v[:, 0] = 0.5 * math.exp(-nu * k * k * t) * np.sin(k * x[:, 1])
        snaps.append(SimpleNamespace(t=t, x=x, v=v))
    out = ev.measure(wave, SimpleNamespace(snapshots=snaps))
    assert out["nu"] == pytest.approx(nu, rel=1e-10)
