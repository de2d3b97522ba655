"""Probes ([[output.probe]]): sampled at their times (the step lands on them), by the engine's Shepard
interpolation, written as CSV with columns and units, moved off wall faces, carried across a resume,
summarised in metrics.json and plotted; bad probe tables are refused with the key at fault."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import sph
import sph.driver.run
from sph.core.schema import SceneError
from sph.driver.checkpoint import load_checkpoint
from sph.driver.engines import make_engine
from sph.driver.probes import off_the_walls

ROOT = Path(__file__).resolve().parent.parent
COLUMN = ROOT / "scenes" / "hydrostatic_2d.toml"
# the column at dx = 0.1 (a few hundred particles), 0.05 s, a probe inside and one on the floor
PROBES = ('[{point=[0.25, 0.5], every=0.005, name="middle"}, '
          '{point=[0.25, 0.0], every=0.01, fields=["p"], name="floor"}]')
SET = {"discretisation.dx": "0.1", "scene.t_end": "0.05", "output.every": "0.01", "output.probe": PROBES,
       "output.checkpoint_every": "15"}


def column(**changes: str):
    return sph.load_scene(COLUMN, {**SET, **changes})


def read_csv(path: Path) -> tuple[list[str], list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    comments = [line for line in lines if line.startswith("#")]
    header = lines[len(comments)].split(", ")
    return comments, header, np.array([[float(c) for c in line.split(", ")] for line in lines[len(comments) + 1:]])


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    return sph.simulate(column(), engine="fast", out=tmp_path_factory.mktemp("probes"))


def test_samples_land_on_their_times_and_equal_the_engine_s_interpolation(finished):
    """Every sample time is k * every to round-off (the step was shortened to land on it); the first and
    the last sample (at t_end) equal the fast engine's own Shepard interpolation of the initial and the
    final state at the point, to round-off: the probe adds nothing of its own."""
    series = finished.probes["middle"]
    assert np.allclose(series["t"], 0.005 * np.arange(11), rtol=0, atol=1e-12)
    assert np.allclose(finished.probes["floor"]["t"], 0.01 * np.arange(6), rtol=0, atol=1e-12)
    engine = make_engine("fast", finished.scene)
    point = np.array([[0.25, 0.5]])
    for k, state in ((0, sph.make_state(finished.scene)), (-1, finished.state)):
        expected = engine.interpolate(state, point, shepard=True)
        assert series["p"][k] == pytest.approx(float(expected["pressure"][0]), rel=1e-12, abs=1e-9)
        assert series["rho"][k] == pytest.approx(float(expected["density"][0]), rel=1e-12)
        assert series["vy"][k] == pytest.approx(float(expected["velocity"][0, 1]), rel=1e-9, abs=1e-15)
    assert np.all(np.abs(series["shepard"] - 1) < 0.05)  # inside the fluid: a full kernel


def test_the_csv_names_its_columns_units_and_where_it_sampled(finished):
    comments, header, table = read_csv(finished.folder / "probes" / "middle.csv")
    assert header == ["t [s]", "p [Pa]", "vx [m/s]", "vy [m/s]", "rho [kg/m^3]", "shepard [-]"]
    assert table.shape == (11, 6) and np.array_equal(table[:, 0], np.round(table[:, 0], 12))
    assert any("not smoothed" in c for c in comments)
    comments, header, table = read_csv(finished.folder / "probes" / "floor.csv")
    assert header == ["t [s]", "p [Pa]", "shepard [-]"]
    h = finished.scene.discretisation.h
    assert any(f"[0.25, {h:g}]" in c and "moved h into the fluid" in c for c in comments), comments


def test_metrics_and_report_carry_the_probes(finished):
    metrics = json.loads((finished.folder / "metrics.json").read_text())
    middle = metrics["summary"]["probes"]["middle"]
    assert middle["samples"] == 11 and middle["point"] == [0.25, 0.5]
    assert middle["p"]["max"] == pytest.approx(float(finished.probes["middle"]["p"].max()))
    report = (finished.folder / "report.md").read_text()
    assert "## Probes" in report and "figures/probes.png" in report
    assert (finished.folder / "figures" / "probes.png").stat().st_size > 5000


def test_a_point_on_a_wall_face_moves_h_into_the_fluid():
    scene = column()
    h = scene.discretisation.h
    assert off_the_walls(scene, (0.25, 0.0)) == (0.25, h)          # floor
    assert off_the_walls(scene, (0.5, 0.3)) == (0.5 - h, 0.3)      # right wall
    assert off_the_walls(scene, (-0.05, -0.05)) == (h, h)          # inside the corner's wall layers
    assert off_the_walls(scene, (0.25, 1.4)) == (0.25, 1.4)        # the open top is no face
    assert off_the_walls(scene, (0.25, 0.5)) == (0.25, 0.5)


def test_a_resumed_run_appends_to_the_series_as_if_it_had_not_stopped(finished, tmp_path, monkeypatch):
    """A hard stop at step 40 (checkpoint at 30): the resumed run's CSV equals the unbroken run's."""
    original = sph.driver.run.Run.take_step

    def take_step(self, dt, t_end):
        original(self, dt, t_end)
        if self.state.step == 40:
            raise SystemExit("simulated crash")

    monkeypatch.setattr(sph.driver.run.Run, "take_step", take_step)
    with pytest.raises(SystemExit):
        sph.simulate(column(), engine="fast", out=tmp_path)
    monkeypatch.undo()
    [folder] = list(tmp_path.iterdir())
    assert load_checkpoint(folder).state.step == 30
    resumed = sph.driver.run.resume(folder)
    for name in ("middle", "floor"):
        assert (folder / "probes" / f"{name}.csv").read_text() == \
            (finished.folder / "probes" / f"{name}.csv").read_text()
    assert np.array_equal(resumed.probes["middle"]["p"], finished.probes["middle"]["p"])


def test_3d_probe():
    scene = sph.load_scene(ROOT / "scenes" / "hydrostatic_3d.toml", {
        "scene.t_end": "0.004", "output.probe": '[{point=[0.1, 0.1, 0.2], every=0.001, fields=["v", "rho"]}]'})
    result = sph.simulate(scene, engine="fast")
    series = result.probes["probe_0"]
    assert set(series) == {"t", "vx", "vy", "vz", "rho", "shepard"} and len(series["t"]) == 5
    assert np.all(np.abs(series["rho"] / 1000 - 1) < 0.05)


@pytest.mark.parametrize("probe, path, fragment", [
    ('[{point=[0.25], every=0.01}]', "output.probe[0].point", "needs 2 components"),
    ('[{point=[0.25, 9.0], every=0.01}]', "output.probe[0].point", "outside the domain"),
    ('[{point=[0.25, 0.5], every=0.0}]', "output.probe[0].every", "must be > 0"),
    ('[{point=[0.25, 0.5], every=0.01, fields=["q"]}]', "output.probe[0].fields", "not allowed"),
    ('[{point=[0.25, 0.5], every=0.01, fields=[]}]', "output.probe[0].fields", "names no field"),
    ('[{point=[0.25, 0.5], every=0.01, name="a/b"}]', "output.probe[0].name", "letters, digits"),
    ('[{point=[0.25, 0.5], every=0.01, name="a"}, {point=[0.2, 0.5], every=0.01, name="a"}]', "output.probe",
     "two probes are named 'a'"),
    ('[{point=[0.25, 0.5]}]', "output.probe[0].every", "required key is missing"),
])
def test_bad_probes_are_refused_with_the_key_at_fault(probe, path, fragment):
    with pytest.raises(SceneError) as info:
        column(**{"output.probe": probe})
    assert info.value.path == path and fragment in str(info.value), str(info.value)
