"""Experiment ``robust_adaptation``: the paper's law against the modifications, under faults.

The default suite runs a short version (2 s, the payload change at 1 s) of three
variants; the 60 s study of docs/results.md is the slow test.
"""

import json

import pytest

from coop_drake.app.experiments import EXPERIMENTS, ExperimentError, run_experiment
from coop_drake.app.experiments.robust_adaptation import VARIANTS

MARGIN = 0.05  # the default controller.robust_adaptation.projection_margin


def _check(results, names, duration):
    rows = {r["variant"]: r for r in results["variants"]}
    assert list(rows) == names
    for name, row in rows.items():
        assert row["status"] == "completed", name
        assert row["simulated_s"] == pytest.approx(duration, abs=0.01)
    for name in names:
        if VARIANTS[name].get("projection") and "projection_step" not in VARIANTS[name]:
            # Projection: every logged sample physical, and never below the margin.
            assert rows[name]["physical_percent"] == 100.0
            assert rows[name]["first_nonphysical_s"] is None
            assert rows[name]["min_relative_pseudo_inertia"] > MARGIN - 1e-12
    return rows


def test_short_study_projection_keeps_the_estimates_physical(tmp_path):
    names = ["plain", "projection", "all_three"]
    results = run_experiment("robust_adaptation", tmp_path, duration=2.0, variants=names, change_time=1.0)
    rows = _check(results, names, 2.0)
    # The faults do drive the paper's law out of the physical set (else the test would be empty).
    assert rows["plain"]["physical_percent"] < 100.0
    assert rows["plain"]["min_relative_pseudo_inertia"] < 0.0
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["variants"][1]["physical_percent"] == 100.0
    assert (tmp_path / "robust_adaptation.png").stat().st_size > 0
    assert "| projection | 100 |" in saved["table_markdown"]


def test_unknown_variant_and_bad_change_time_are_clear_errors(tmp_path):
    assert "robust_adaptation" in EXPERIMENTS
    with pytest.raises(ExperimentError, match=r"unknown variant\(s\) \['projektion'\]"):
        run_experiment("robust_adaptation", tmp_path, duration=1.0, variants=["projektion"])
    with pytest.raises(ExperimentError, match=r"change_time must lie in \(0, duration = 1\) s"):
        run_experiment("robust_adaptation", tmp_path, duration=1.0, change_time=2.0)


@pytest.mark.slow
def test_sixty_second_study(tmp_path):
    results = run_experiment("robust_adaptation", tmp_path)
    rows = _check(results, list(VARIANTS), 60.0)
    assert rows["plain"]["physical_percent"] < 100.0
