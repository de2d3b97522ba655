"""`sph cost`: the Pareto front and the tables on synthetic data, a tiny real sweep, the budget,
resume without recomputation, and the same sweep on a Dask LocalCluster."""

from __future__ import annotations

import argparse
import json
import math
import sys

import pytest

from sph.verification import cost as co
from sph.verification import study

# one real point: the 2-D column at dx = 0.05 (416 particles), plain, to t = 1 s (~1.5 s a run)
TINY = dict(resolutions=[0.05], kernels=["wendland_c2"], h_over_dx=[1.3], integrators=["symplectic_euler", "leapfrog"],
            cfls=[1.0], reference=False, remedies=["plain"], overrides={"scene.t_end": "1.0"})


def _row(kernel="wendland_c2", dx=0.05, h=1.3, integrator="symplectic_euler", cfl=1.0, q=3.0, error=0.1, wall=1.0,
         engine="fast", remedy="plain"):
    return {"kernel": kernel, "dx": dx, "h_over_dx": h, "integrator": integrator, "cfl": cfl, "q_max": q,
            "engine": engine, "error": error, "wall_s": wall, "steps": 10, "pairs": 100, "pair_steps": 1000,
            "particles": 50, "remedy": remedy, "id": f"{kernel}{dx}{h}{integrator}{cfl}{q}{engine}{remedy}"}


def test_pareto_front_on_synthetic_data():
    times = [1.0, 2.0, 3.0, 1.5, 4.0, 2.0, 0.5]
    errors = [0.5, 0.2, 0.25, 0.6, 0.1, 0.2, 0.9]
    # 3 (slower and worse than 0), 2 (slower and worse than 1), 5 (ties 1 on both) are dominated
    assert co.pareto_front(times, errors) == [6, 0, 1, 4]
    assert co.pareto_front([], []) == []
    # a slower twin that is better by less than the 1 % tie is not on the front
    assert co.pareto_front([1.0, 1.1, 2.0], [0.1, 0.0999, 0.05]) == [0, 2]


def test_cheapest_per_level_and_halving_cost():
    # error halves with every fourfold of time: time ~ error^-2, halving costs 4x
    rows = [_row(dx=dx, error=0.2 * 2**-k, wall=4.0**k) for k, dx in enumerate((0.1, 0.05, 0.025, 0.0125))]
    rows.append(_row(kernel="cubic_spline", error=0.5, wall=10.0))
    levels = co.cheapest(rows, (0.1, 0.03, 0.01))
    assert [c["row"]["error"] if c["row"] else None for c in levels] == [0.1, 0.025, None]
    halving = co.halving_cost(rows)
    assert halving["wendland_c2"]["factor"] == pytest.approx(4.0) and halving["wendland_c2"]["front"] == 4
    assert math.isnan(halving["cubic_spline"]["factor"])  # one point: no slope


def test_one_knob_at_a_time_names_the_cheapest_knob():
    rows = []
    for integrator in ("symplectic_euler", "leapfrog"):
        for dx, e, t in ((0.05, 0.1, 1.0), (0.025, 0.05, 5.0)):  # refining: error / 2 for 5x the time
            rows.append(_row(dx=dx, integrator=integrator, error=e, wall=t))
            rows.append(_row(kernel="wendland_c4", dx=dx, integrator=integrator, error=e / 4, wall=1.2 * t))
    moves = co.knob_moves(rows)
    best = co.best_move(moves)
    assert (best["knob"], best["from"], best["to"]) == ("kernel", "wendland_c2", "wendland_c4")
    assert best["error_factor"] == pytest.approx(0.25) and best["time_factor"] == pytest.approx(1.2)
    assert best["configurations"] == 4
    sentence = co.verdict("hydrostatic", moves)
    assert "kernel knob buys accuracy most cheaply" in sentence and "refining dx" in sentence


def test_the_cheapest_remedy_per_halving_is_named():
    rows = []
    for dx, e, t in ((0.05, 0.1, 1.0), (0.025, 0.05, 5.0)):
        rows.append(_row(dx=dx, error=e, wall=t))
        rows.append(_row(dx=dx, error=e / 10, wall=2 * t, remedy="delta_sph_damped"))  # 2^(log 2/log 10) = 1.23 x
        rows.append(_row(dx=dx, error=e / 2, wall=1.1 * t, remedy="damped"))           # 1.1 x per halving
        rows.append(_row(dx=dx, error=e * 1.5, wall=t, remedy="delta_sph"))            # worse: never named
    moves = co.knob_moves(rows)
    clause = co.remedy_clause(moves)
    assert clause.startswith("Of the remedies, damped is the cheapest per halving")
    assert "1.1 x the time per halving" in clause and "median over 2 configurations" in clause
    assert clause in co.verdict("hydrostatic", moves)
    damped = next(m for m in moves if (m["knob"], m["from"], m["to"]) == ("remedy", "plain", "damped"))
    assert co.per_halving(damped) == pytest.approx(1.1)
    # no remedy axis: no clause; a remedy axis where nothing helps: said so
    assert co.remedy_clause(co.knob_moves([r for r in rows if r["remedy"] == "plain"])) == ""
    worse = co.knob_moves([r for r in rows if r["remedy"] in ("plain", "delta_sph")])
    assert co.remedy_clause(worse).startswith("No remedy set lowered the error")


def test_the_remedy_axis_is_the_cases_own(tmp_path):
    the_plan = co.plan("hydrostatic", [0.05], ["wendland_c2"], [2.0], ["symplectic_euler"], [1.0], reference=False)
    assert the_plan["axes"]["remedy"] == list(study.study_case("hydrostatic").remedies)
    assert sorted(p["remedy"] for p in the_plan["points"]) == sorted(study.study_case("hydrostatic").remedies)
    for p in the_plan["points"]:  # each remedy set reaches its scene
        scene = study.scene_for(p)
        assert (scene.discretisation.density == "continuity") == ("delta_sph" in p["remedy"])
        assert (scene.effects.damped_start is not None) == p["remedy"].endswith("damped")
        if "delta_sph" in p["remedy"]:  # Fourtakas's diffusion unless the set names Antuono's
            assert scene.effects.density_diffusion.model == ("antuono" if "antuono" in p["remedy"] else "fourtakas")
    with pytest.raises(ValueError, match="--remedies: 'delta_sph_dampd' .*did you mean 'delta_sph_damped'"):
        co.plan("hydrostatic", remedies=["delta_sph_dampd"])
    with pytest.raises(ValueError, match="not a remedy set of poiseuille"):
        co.plan("poiseuille", remedies=["delta_sph"])


def test_a_dominated_setting_is_named_but_the_paid_knob_wins():
    rows = []
    for dx, e, t in ((0.05, 0.1, 1.0), (0.025, 0.05, 5.0)):
        rows.append(_row(dx=dx, error=e, wall=t))
        rows.append(_row(dx=dx, h=2.0, error=2 * e, wall=1.5 * t))  # h/dx 2: worse and slower
    moves = co.knob_moves(rows)
    best = co.best_move(moves)
    assert (best["knob"], best["from"], best["to"]) == ("dx", 0.05, 0.025)
    assert [(m["knob"], m["from"], m["to"]) for m in co.free_moves(moves)] == [("h_over_dx", 2.0, 1.3)]
    assert "h_over_dx 2 -> 1.3" in co.verdict("hydrostatic", moves)
    # the integrator does not change the error: never an improving move
    assert all(m["error_factor"] == pytest.approx(1.0) for m in moves if m["knob"] == "integrator")


def test_a_tiny_sweep_writes_the_report(tmp_path):
    folder, a = co.cost("hydrostatic", 60, **TINY, workers=1, out=tmp_path, log=lambda *a: None)
    for name in ("report.md", "metrics.json", "points.json", "results.jsonl", "figures/error_vs_time.png"):
        assert (folder / name).is_file(), name
    results = study.read_results(folder)
    assert len(results) == 2 and all(r["status"] == "ok" for r in results.values())
    for r in results.values():
        assert r["steps"] > 1000 and r["pairs"] > 0 and r["pair_steps"] == r["pairs"] * r["steps"]
        assert 0.01 < r["errors"]["p_l2"] < 0.1  # the plain column at dx 0.05, t = 1 s: 2.7 %
    assert len(a["front"]) >= 1 and a["cheapest"][0]["row"] is not None  # 10 % is reached
    report = (folder / "report.md").read_text()
    assert "Pareto front" in report and "Cheapest configuration per error level" in report
    assert "cheapest accuracy" in report or "no single-knob change" in report
    assert json.loads((folder / "metrics.json").read_text())["budget"] == 60


def test_points_over_the_budget_are_skipped_and_listed(tmp_path):
    folder, a = co.cost("hydrostatic", 1e-6, **TINY, workers=1, out=tmp_path, log=lambda *a: None)
    assert len(a["skipped"]) == 2 and not a["rows"]
    assert all("budget" in r["message"] for r in a["skipped"])
    report = (folder / "report.md").read_text()
    assert "Skipped and failed points" in report and "predicted" in report


def test_resume_does_not_recompute(tmp_path, monkeypatch):
    folder, _ = co.cost("hydrostatic", 60, **TINY, workers=1, out=tmp_path, log=lambda *a: None)
    lines = (folder / "results.jsonl").read_text().splitlines()
    (folder / "results.jsonl").write_text(lines[0] + "\n")  # as if stopped after the first point
    calls = []
    real = study.evaluate
    monkeypatch.setattr(study, "evaluate", lambda p: calls.append(p) or real(p))
    _, a = co.cost(resume=folder, workers=1, log=lambda *a: None)
    assert len(calls) == 1 and len(a["rows"]) == 2
    calls.clear()
    co.cost(resume=folder, workers=1, log=lambda *a: None)
    assert calls == []


def test_skipped_points_run_when_resumed_with_a_larger_budget(tmp_path):
    folder, a = co.cost("hydrostatic", 1e-6, **TINY, workers=1, out=tmp_path, log=lambda *a: None)
    assert not a["rows"]
    _, a = co.cost(resume=folder, budget=60, workers=1, log=lambda *a: None)
    assert len(a["rows"]) == 2 and not a["skipped"]


def test_bad_input(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match="did you mean 'poiseuille'"):
        co.cost("poiseuile", out=out)
    with pytest.raises(ValueError, match="time a simulation"):
        co.cost("kernel_interpolation", out=out)
    with pytest.raises(ValueError, match="--budget"):
        co.cost("hydrostatic", -1, **TINY, out=out)
    with pytest.raises(ValueError, match=r"time.cfl: must be in \(0.0, 1.0\], got 1.5"):
        co.cost("hydrostatic", 60, **{**TINY, "cfls": [1.5]}, out=out)
    with pytest.raises(ValueError, match="--cfl 1.5"):  # one good value, one bad
        co.cost("hydrostatic", 60, **{**TINY, "cfls": [1.0, 1.5]}, out=out)
    with pytest.raises(ValueError, match="> 0"):
        co.cost("hydrostatic", 60, **{**TINY, "resolutions": [0.0]}, out=out)
    assert not out.exists()


def test_a_missing_dask_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(ValueError, match=r"\.\[cluster\]"):
        study.connect("tcp://127.0.0.1:1")


def test_command_line(tmp_path):
    ap = argparse.ArgumentParser(prog="sph")
    sub = ap.add_subparsers(dest="command", required=True)
    co.add_parser(sub)
    args = ap.parse_args(["cost", "hydrostatic", "--budget", "60", "--resolutions", "0.05", "--kernels", "wendland_c2",
                          "--h-over-dx", "1.3", "--integrators", "symplectic_euler", "--cfl", "1", "--no-reference",
                          "--remedies", "plain", "--set", "scene.t_end=1.0", "--workers", "1", "--out", str(tmp_path)])
    assert args.func(args) == 0
    (folder,) = tmp_path.iterdir()
    assert (folder / "report.md").is_file()


@pytest.mark.parametrize("processes", [False, True], ids=["threads", "processes"])
def test_a_sweep_on_a_dask_local_cluster(tmp_path, processes):
    from dask import distributed  # in the test extra: this runs on every commit, never skipped

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=processes,
                                  dashboard_address=None) as cluster:
        folder, a = co.cost("hydrostatic", 60, **TINY, scheduler=cluster.scheduler_address, out=tmp_path,
                            log=lambda *a: None)
    results = study.read_results(folder)
    assert len(results) == 2 and all(r["status"] == "ok" for r in results.values())
    assert "Dask cluster" in (folder / "report.md").read_text()


@pytest.mark.slow
def test_the_hydrostatic_table_reaches_three_tenths_of_a_percent(tmp_path):
    # the accuracy issue's target for `sph cost hydrostatic --budget 30`: a configuration within the
    # budget at or below 0.3 % (measured: Fourtakas's set 0.27 % in 14 s, Antuono's 0.092 % in 18 s,
    # two points at a time); here only the two delta-SPH sets at dx 0.025, h/dx 2, where the full sweep found them
    _, a = co.cost("hydrostatic", 30, resolutions=[0.025], kernels=["wendland_c2"], h_over_dx=[2.0],
                   integrators=["symplectic_euler"], cfls=[1.0], reference=False,
                   remedies=["delta_sph_damped", "delta_sph_antuono_damped"], workers=2, out=tmp_path,
                   log=lambda *a: None)
    level = {c["level"]: c["row"] for c in a["cheapest"]}[0.003]
    assert level is not None and level["error"] < 0.003 and level["wall_s"] <= 30
    errors = {r["remedy"]: r["error"] for r in a["rows"]}
    assert errors["delta_sph_antuono_damped"] < 0.5 * errors["delta_sph_damped"]  # 0.092 % against 0.27 %
