"""``sph bench``: the per-pass breakdown, the baseline comparison and its refusals (no timing is
asserted: the figures are printed, these machines are too noisy to test them)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from sph.core.files import InputError
from sph.verification import bench as B


def test_the_breakdown_names_every_pass_a_plain_dam_break_step_runs(tmp_path):
    row = B.worker("fast", 2, 1500, 2, "flowing")
    parts = row["breakdown_s"]
    assert {"density", "pressure", "walls", "per_particle", "forces", B.OTHER} <= set(parts)
    assert all(t >= 0.0 for t in parts.values())
    assert "list rebuild" not in parts  # priced apart, as rebuild_s over the interval
    assert row["rebuild_s"] > 0.0


def test_a_remedy_shows_its_own_pass_in_the_breakdown():
    parts = B.worker("fast", 2, 1500, 2, "continuity")["breakdown_s"]
    assert "continuity" in parts and parts["continuity"] > 0.0
    assert "density" not in parts  # the evolved density replaces the summation


def test_the_pass_table_has_a_row_per_pass_and_the_rebuild():
    row = {"particles": 1000, "effective_step_s": 1e-3, "rebuild_s": 2e-3,
           "breakdown_s": {"forces": 5e-4, "density": 3e-4, B.OTHER: 1e-4}}
    lines = B.pass_table([row], interval=10.0)
    names = [line.split()[0] for line in lines[1:]]
    assert names == ["forces", "density", B.OTHER, "list"]  # "list rebuild"
    assert lines[1].split()[1] == "500.0" and lines[1].endswith("50.0%")  # 5e-4 s / 1000 particles; of 1e-3 s
    assert lines[-1].split()[2] == "200.0"  # 2e-3 s / 10 steps / 1000 particles


def _figure(value, noise):
    return {"value": value, "unit": "ns", "noise": noise}


def test_a_figure_counts_as_moved_only_beyond_the_noise_of_both_runs():
    base = {"figures": {"a": _figure(100.0, 0.02), "b": _figure(100.0, 0.02), "c": _figure(100.0, 0.0),
                        "d": _figure(100.0, 0.05)}}
    now = {"a": _figure(103.0, 0.02),   # +3 %, noise 4 %: within
           "b": _figure(110.0, 0.02),   # +10 %: slower
           "c": _figure(101.5, 0.0),    # +1.5 %, under the 2 % floor: within
           "d": _figure(80.0, 0.05),    # -20 %: faster, never reported as a slowdown
           "e": _figure(50.0, 0.01)}    # not in the baseline
    printed = []
    assert B.compare(now, base, printed.append) == ["b"]
    verdicts = {line.split()[0]: line.split()[-1] for line in printed[2:]}
    assert verdicts == {"a": "noise", "b": "SLOWER", "c": "noise", "d": "faster", "e": "baseline"}


@pytest.mark.parametrize("text", ["", "[1, 2]", "{\"figures\": 3}", "{not json"])
def test_a_damaged_baseline_is_refused(tmp_path, text):
    path = tmp_path / "baseline.json"
    path.write_text(text)
    with pytest.raises(InputError):
        B.compare({"a": _figure(1.0, 0.0)}, B.load_baseline(path))


def test_the_committed_baseline_holds_each_figure_with_its_noise():
    baseline = json.loads(B.BASELINE.read_text())
    figures = baseline["figures"]
    assert any("N = 1e+06" in name for name in figures) and any("particle_shifting" in name for name in figures)
    for name, fig in figures.items():
        assert fig["value"] > 0 and 0 <= fig["noise"] < 1 and fig["unit"] in ("ns", "ms"), name
    assert baseline["options"]["repeat"] >= 3


def test_a_baseline_value_that_cannot_be_compared_is_said_so_not_divided_by():
    printed = []
    base = {"figures": {"a": _figure(0.0, 0.0), "b": _figure(float("nan"), 0.0)}}
    assert B.compare({"a": _figure(1.0, 0.0), "b": _figure(1.0, 0.0)}, base, printed.append) == []
    assert all(line.endswith("baseline value unusable") for line in printed[2:])


def _damaged_baseline(tmp_path):
    path = tmp_path / "baseline.json"
    path.write_text("{\"figures\": [1, 2]}")
    return ["--against", str(path), "--sizes", "1e4"], [str(path), "figures"]


@pytest.mark.parametrize("case", [
    _damaged_baseline,
    lambda tmp: (["--update-baseline", "--repeat", "1"], ["--repeat 3"]),
    lambda tmp: (["--update-baseline", "--remedies", "--repeat", "3"], ["--remedies"]),
    lambda tmp: (["--remedies", "--sizes", "1e4", "1e5"], ["one size"]),
])
def test_bad_options_are_refused_in_one_line_before_any_run(tmp_path, case):
    options, fragments = case(tmp_path)
    done = subprocess.run([sys.executable, "-m", "sph.entry", "bench", *options, "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and all(f in lines[0] for f in fragments), done.stderr
    assert not any(tmp_path.glob("*bench*"))


def _remedy_run(plain: float, remedy: float, overhead: float) -> dict:
    """One remedies worker's output with the plain step and one remedy (steps in s)."""
    return {"particles": 1000, "threads": 2, "variants": {
        B.PLAIN: {"step_s": plain, "overhead": 0.0, "breakdown_s": {"forces": plain}},
        "continuity": {"step_s": remedy, "overhead": overhead, "breakdown_s": {"forces": remedy}}}}


def test_the_remedies_of_several_runs_keep_each_runs_overhead_beside_the_median():
    # three processes' overheads of one remedy: the median, each run's figure and half their range
    out = B.combine_remedy_runs([_remedy_run(1.0, 1.2, 0.20), _remedy_run(2.0, 2.7, 0.35), _remedy_run(1.5, 1.9, 0.26)])
    row = out["variants"]["continuity"]
    assert row["overhead"] == 0.26 and row["overhead_runs"] == [0.20, 0.35, 0.26]
    assert math.isclose(row["overhead_noise"], 0.075)
    assert row["step_s"] == 1.9 and math.isclose(row["noise"], (2.7 - 1.2) / (2 * 1.9))
    assert row["breakdown_s"] == {"forces": 1.9}  # the passes of the run with the middle step


def test_the_remedies_report_gives_each_runs_overhead(tmp_path):
    remedies = B.combine_remedy_runs([_remedy_run(1e-3, 1.2e-3, 0.20), _remedy_run(1e-3, 1.3e-3, 0.32)])
    plain = remedies["variants"].pop(B.PLAIN)
    results = {"dim": 2, "repeat": 2, "fast": [], "reference": [], "rebuild_interval_steps": 16.0,
               "remedies": {"particles": 1000, "requested": 1000, "plain": plain, "variants": remedies["variants"]}}
    report = (B.write_report(results, tmp_path) / "report.md").read_text()
    assert "| continuity | 1.25 | +26 % | +20 +32 % | 6 |" in report


def test_the_remedies_are_priced_in_one_process_against_the_same_plain_step():
    # every remedy and the plain step, in alternating batches: each with its step, its overhead and
    # the passes it adds (no timing asserted: only that the figures are there and mean what they say)
    out = B.remedies_worker(2, 1500, 2, rounds=2)
    assert set(out["variants"]) == {B.PLAIN, *B.REMEDIES}
    for name, row in out["variants"].items():
        assert row["step_s"] > 0.0 and math.isfinite(row["overhead"]) and row["overhead"] > -1.0
        assert row["breakdown_s"]["forces"] > 0.0 and B.OTHER in row["breakdown_s"]
    assert out["variants"][B.PLAIN]["overhead"] == 0.0
    assert "correction" not in out["variants"]["kernel_correction"]["breakdown_s"]  # in the forces pass
    assert "continuity" in out["variants"]["continuity+antuono"]["breakdown_s"]
    assert "density" not in out["variants"]["continuity"]["breakdown_s"]  # the continuity density replaces it
