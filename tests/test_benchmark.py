"""The benchmark runs and reports what the performance issue asks for (no timing is asserted)."""

import json

import numpy as np
import pytest

from coop_drake.app.benchmark import run_benchmark


def test_benchmark_reports_every_figure_and_the_evaluation_structure():
    r = run_benchmark(duration=0.05, repeats=3, arms=(1, 2), loop_repeats=2, compile_overhead=False)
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
    # Round two: the p99 of a full controller step, the checks' and the log's cost, the first run.
    # (a full step's p99 and an evaluation's time are measured at other moments: on a loaded
    # machine they compare either way, so only their presence is checked)
    assert r["controller_step_p99_us"] > 0
    assert set(r["controller_step_p99_us_by_arms"]) == {"1", "2"}
    assert r["eight_over_two_arms"] is None and r["closed_loop_four_iiwa_plate"] is None  # not asked for
    checks = r["step_checks"]
    assert set(checks) == {"us_per_step_inside_the_monitor", "us_per_step_inside_the_monitor_p99", "us_per_step",
                           "us_per_step_of_medians"}
    # the median and the p99 of the same samples (ordered whatever the load)
    assert 0 < checks["us_per_step_inside_the_monitor"] <= checks["us_per_step_inside_the_monitor_p99"]
    assert all(np.isfinite(checks[key]) for key in checks)  # (the other two are differences of timings: any sign)
    assert (
        loop["plant_replaying_closed_loop_torques_wall_s"] > 0
        and loop["closed_loop_over_plant_replaying_its_torques"] > 0
    )
    logging = r["logging"]
    assert logging["columns"] > 0 and logging["log_period_s"] == 0.005
    # 8 bytes per value and per sample time, 200 samples per simulated second (plus the stream's headers)
    assert logging["bytes_per_simulated_s"] >= 8 * (logging["columns"] + 1) * 200 * 0.9
    assert r["first_run"] is None


def test_ring_scenarios_have_the_arms_asked_for_on_four_iiwa_plates_circle():
    from coop_drake.app.benchmark import ring_scenario
    from coop_drake.config.scenario import load_scenario

    shipped = load_scenario("four_iiwa_plate")
    ring = ring_scenario(4)
    for a, b in zip(shipped.arms, ring.arms):  # the same poses (yaw -90 deg is 270 deg)
        for pa, pb in ((a.base_pose, b.base_pose), (a.grasp_pose, b.grasp_pose)):
            np.testing.assert_allclose(pa.to_rigid_transform().GetAsMatrix4(), pb.to_rigid_transform().GetAsMatrix4(),
                                       atol=1e-12)
    eight = ring_scenario(8)
    assert eight.num_arms == 8 and len({a.name for a in eight.arms}) == 8


@pytest.mark.slow
def test_a_first_run_without_the_kernels_of_the_install_compiles_with_a_notice():
    from coop_drake.app.benchmark import first_run_compile_overhead
    from coop_drake.numerics.kernel_cache import SHIPPED_FOLDER

    r = first_run_compile_overhead(duration=0.05)
    assert r["exit_codes"] == [0, 0, 0] and r["compile_at_first_use_notice_on_stderr"]
    # the package carries kernels compiled at install (an installed wheel): the first run compiles nothing
    assert r["compile_notice_on_stderr"] == (not SHIPPED_FOLDER.is_dir())
    assert r["compile_overhead_s"] == r["first_run_s"] - r["second_run_s"]
    assert r["compile_at_first_use_overhead_s"] == r["compile_at_first_use_s"] - r["second_run_s"]
