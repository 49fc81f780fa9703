"""The benchmark runs and reports what the performance issue asks for (no timing is asserted)."""

import json

import pytest

from coop_drake.app.benchmark import run_benchmark


def test_benchmark_reports_every_figure_and_the_evaluation_structure():
    r = run_benchmark(duration=0.05, repeats=3, arms=(1, 2), loop_repeats=2)
    json.dumps(r)  # one JSON object
    assert r["controller_evaluation_us"] > 0
    assert set(r["controller_evaluation_us_by_arms"]) == {"1", "2"}
    assert r["regressor_over_drake_dynamics"] > 0
    assert len(r["controller_stages_us"]) >= 4
    loop = r["closed_loop"]
    assert loop["status"] == "completed"
    assert loop["closed_loop_over_plant_only"] > 0
    assert loop["repeats"] == 2 and len(loop["closed_loop_wall_s_all"]) == len(loop["plant_only_wall_s_all"]) == 2
    assert loop["closed_loop_wall_s"] == min(loop["closed_loop_wall_s_all"])
    assert r["controller_evaluation_numpy_reference_us"] > 0 and r["regressor_per_arm_numpy_reference_us"] > 0
    # The state-only half is computed once per plant step, the time-dependent half twice.
    per_step = loop["controller_evaluations_per_plant_step"]
    assert per_step["measurement"] == pytest.approx(1.0, abs=0.05)
    assert per_step["law"] == pytest.approx(2.0, abs=0.1)
    assert "explicit_euler" in r["integrator"]
