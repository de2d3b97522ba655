"""The verification runner: checks, baselines and regressions, the report, the exit status."""

from __future__ import annotations

import json
import sys
import types

import pytest

from sph.verification import verify as v
from sph.verification.case import Check, Context, Outcome


def test_check_senses_and_non_finite_values():
    assert Check("e", 1e-13, 1e-12).passed and not Check("e", 2e-12, 1e-12).passed
    assert Check("gain", 3.0, 2.0, sense=">=").passed and not Check("gain", 1.0, 2.0, sense=">=").passed
    assert not Check("e", float("nan"), 1.0).passed and not Check("e", float("inf"), 1.0).passed


def test_regression_is_worse_than_baseline_beyond_tolerance():
    baselines = {"quick": {"c": {"err": {"value": 0.010, "rtol": 0.2, "atol": 0.001},
                                 "gain": {"value": 5.0, "rtol": 0.2, "atol": 0.0}}}}
    ok = [Check("err", 0.0125, 0.05), Check("gain", 4.1, 2.0, sense=">=")]
    bad = [Check("err", 0.0135, 0.05), Check("gain", 3.9, 2.0, sense=">=")]
    assert v.regressions("c", ok, baselines, "quick") == []
    found = v.regressions("c", bad, baselines, "quick")
    assert len(found) == 2 and "err" in found[0] and "gain" in found[1]
    assert v.regressions("c", bad, baselines, "default") == []  # other profile: no baseline


def _fake_case(monkeypatch, value: float):
    module = types.ModuleType("sph.verification.cases.fake")
    module.NAME, module.TITLE, module.WHAT = "fake", "A fake case", "checks a number"
    module.run = lambda ctx: Outcome(checks=[Check("err", value, 1.0)], table="| a |\n|---|\n| 1 |\n")
    monkeypatch.setitem(sys.modules, "sph.verification.cases.fake", module)
    monkeypatch.setattr(v, "CASES", v.CASES + ("fake",))


def test_verify_writes_report_and_fails_on_a_missed_bound(tmp_path, monkeypatch):
    monkeypatch.setattr(v, "BASELINES", tmp_path / "baselines.toml")
    _fake_case(monkeypatch, 2.0)
    status, folder = v.verify("quick", ("fake",), out=tmp_path / "out", log=lambda *a: None)
    assert status == 1
    report = (folder / "report.md").read_text()
    assert "**FAIL**" in report and "## fake" in report and "## Environment" in report
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["cases"]["fake"]["passed"] is False


def test_update_baselines_then_regression_fails(tmp_path, monkeypatch):
    path = tmp_path / "baselines.toml"
    monkeypatch.setattr(v, "BASELINES", path)
    _fake_case(monkeypatch, 0.1)
    status, _ = v.verify("quick", ("fake",), out=tmp_path / "out", update_baselines=True, log=lambda *a: None)
    assert status == 0 and '[quick.fake."err"]' in path.read_text()
    assert v.load_baselines(path)["quick"]["fake"]["err"]["value"] == 0.1
    _fake_case(monkeypatch, 0.5)  # within its bound 1.0, but 5x worse than the baseline
    status, folder = v.verify("quick", ("fake",), out=tmp_path / "out", log=lambda *a: None)
    assert status == 1 and "regression" in (folder / "report.md").read_text()


def test_a_crashing_case_is_a_named_failure(tmp_path, monkeypatch):
    monkeypatch.setattr(v, "BASELINES", tmp_path / "b.toml")
    _fake_case(monkeypatch, 0.0)

    def boom(ctx):
        raise RuntimeError("kernel exploded")
    monkeypatch.setattr(sys.modules["sph.verification.cases.fake"], "run", boom)
    lines = []
    status, folder = v.verify("quick", ("fake",), out=tmp_path / "out", log=lines.append)
    assert status == 1 and any("kernel exploded" in line for line in lines)
    assert "kernel exploded" in (folder / "report.md").read_text()


def test_unknown_case_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(ValueError, match="did you mean 'energy'"):
        v.verify("quick", ("enrgy",), out=tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_committed_baselines_cover_every_case_of_the_quick_profile():
    """CI fails on a regression only where a baseline exists: every case must have one."""
    quick = v.load_baselines().get("quick", {})
    assert set(v.CASES) <= set(quick), f"missing baselines: {set(v.CASES) - set(quick)}"


def test_context_pick():
    assert Context("quick", None).pick(1, 2, 3) == 1
    assert Context("default", None).pick(1, 2, 3) == 2
    assert Context("full", None).pick(1, 2, 3) == 3 and Context("full", None).pick(1, 2) == 2


def test_updating_one_case_keeps_the_other_cases_baselines(tmp_path, monkeypatch):
    path = tmp_path / "baselines.toml"
    path.write_text('[quick.other."err"]\nvalue = 0.3\nrtol = 0.2\natol = 0.0\n')
    monkeypatch.setattr(v, "BASELINES", path)
    _fake_case(monkeypatch, 0.1)
    v.verify("quick", ("fake",), out=tmp_path / "out", update_baselines=True, log=lambda *a: None)
    quick = v.load_baselines(path)["quick"]
    assert quick["other"]["err"]["value"] == 0.3 and quick["fake"]["err"]["value"] == 0.1
