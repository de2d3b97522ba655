"""The hard cases of issue 5 at their quick size, and the random-scene property test (hypothesis).

Each case's checks are bounds from theory or the issue (see its module); here every check of the
quick profile must pass. The property test draws scene seeds with hypothesis: every random scene
within the validated ranges completes with finite outputs, is stopped by the watchdog, or is refused.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sph.verification.case import Context
from sph.verification.cases.random_scenes import run_scene

HARD = ("dam_break", "stiff_eos", "coincident", "negative_pressure", "long_hydrostatic", "droplet_impact")


@pytest.mark.parametrize("name", HARD)
def test_hard_case_passes_at_quick_size(name: str, tmp_path: Path) -> None:
    outcome = importlib.import_module(f"sph.verification.cases.{name}").run(Context("quick", tmp_path))
    failed = [f"{c.metric} = {c.value:.4g} (bound {c.sense} {c.bound:.4g}): {c.note}"
              for c in outcome.checks if not c.passed]
    assert not failed, failed
    for figure in outcome.figures:
        assert (tmp_path / figure).stat().st_size > 0


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(min_value=0, max_value=2**31 - 1))
def test_random_scenes_never_give_silent_garbage(seed: int) -> None:
    outcome, detail = run_scene(seed)
    assert outcome in ("finite", "stopped", "refused"), f"seed {seed}: {detail}"
