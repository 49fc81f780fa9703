"""The experiments of ``coop-drake experiment NAME`` on short horizons.

Each run is short (≤ 3 s simulated); the full horizons are in docs/results.md.
"""

import json

import numpy as np
import pytest

from coop_drake.app.cli import main
from coop_drake.app.experiments import EXPERIMENTS, ExperimentError, run_experiment


def _claim(results, scenario, cid):
    run = next(r for r in results["runs"] if r["scenario"] == scenario)
    return next(c for c in run["claims"] if c["id"] == cid)


def test_bad_name_duration_and_option_are_clear_errors(tmp_path):
    with pytest.raises(ExperimentError, match="unknown experiment 'nope'.*claims"):
        run_experiment("nope", tmp_path)
    with pytest.raises(ExperimentError, match="duration must be > 0"):
        run_experiment("claims", tmp_path, duration=-1.0)
    with pytest.raises(ExperimentError, match="no option"):
        run_experiment("ablations", tmp_path, duration=1.0, bogus=3)
    with pytest.raises(ExperimentError, match="unknown ablation variant"):
        run_experiment("ablations", tmp_path, duration=1.0, variants=["adaptive", "nope"])
    assert main(["experiment", "self_motion", "--duration", "0", "--output", str(tmp_path)]) == 1
    with pytest.raises(SystemExit):
        main(["experiment", "nope"])
    assert set(EXPERIMENTS) == {"claims", "ablations", "weighting", "payload_change", "self_motion", "baselines"}


@pytest.fixture(scope="module")
def claims(tmp_path_factory):
    out = tmp_path_factory.mktemp("claims")
    return out, run_experiment("claims", out, duration=3.0, scenarios=["two_iiwa_box"])


def test_claims_writes_results_and_figures(claims):
    out, res = claims
    on_disk = json.loads((out / "results.json").read_text())
    assert on_disk["runs"][0]["scenario"] == "two_iiwa_box"
    assert (out / "claims_two_iiwa_box.png").stat().st_size > 10_000
    assert "| two_iiwa_box |" in (out / "claims.md").read_text()


def test_claims_theorem_1(claims):
    _, res = claims
    V = _claim(res, "two_iiwa_box", "theorem_1_V")
    m = V["measured"]
    assert m["largest_relative_increase_between_samples"] <= 1e-2
    assert m["V_end"] < m["V0"]
    assert V["holds"] is True
    B = _claim(res, "two_iiwa_box", "theorem_1_bounded_estimates")
    assert B["measured"]["max_parameter_term_over_2V0"] <= 1.0 + 1e-6


def test_claims_corollary_1_and_theorem_2(claims):
    _, res = claims
    cor = _claim(res, "two_iiwa_box", "corollary_1")["measured"]
    for sig in ("velocity_error", "load_velocity_error"):
        assert cor[sig]["envelope_constant"] <= 1.5
        assert cor[sig]["fitted_rate_per_s"] >= cor[sig]["lambda_per_s"]
    t2 = _claim(res, "two_iiwa_box", "theorem_2")["measured"]
    assert t2["max_second_half_N"] < 0.5 * t2["max_first_half_N"]
    assert _claim(res, "two_iiwa_box", "internal_forces_internal")["measured"]["max_relative_residual"] < 1e-9
    # Only 0.5 s of hold at 3 s: the null-space residual has fallen but not yet under 1e-3.
    p5 = _claim(res, "two_iiwa_box", "proposition_5")["measured"]
    assert max(p5["null_space_residual_end"]) < 0.5 * max(p5["null_space_residual_start"])


def test_ablations_table(tmp_path):
    res = run_experiment("ablations", tmp_path, duration=1.5)
    rows = {r["variant"]: r for r in res["rows"]}
    assert list(rows) == ["adaptive", "frozen", "exact", "lambda_0", "no_force_feedback", "no_redundancy"]
    assert all(r["status"] == "completed" for r in rows.values())
    # exact parameters track better than the wrong frozen ones
    assert rows["exact"]["rms_position_error_mm"] < 0.5 * rows["frozen"]["rms_position_error_mm"]
    # without μ the null-space residual is not driven down (mid-motion at 1.5 s: ×1.8; ×1400 after the 6 s run)
    assert rows["no_redundancy"]["final_null_space_residual"] > 1.5 * rows["adaptive"]["final_null_space_residual"]
    assert (tmp_path / "ablations.png").exists()
    assert "| no internal-force feedback (K_f = 0) |" in (tmp_path / "ablations.md").read_text()


def test_weighting_exact_law_stiffens_capped_holds(tmp_path):
    # λ = 2: the exact e^{λt} reaches the unstable w_t ≈ e^{4.6} within 3 s.
    res = run_experiment("weighting", tmp_path, duration=3.0, lam=2.0)
    rows = {r["kind"]: r for r in res["rows"]}
    exp, cap = rows["exponential"], rows["capped"]
    assert exp["status"].startswith("stopped")
    assert 1.5 < exp["stop_time_s"] < 3.0
    assert cap["status"] == "completed" and cap["stop_time_s"] is None
    assert cap["w_max_reached"] <= np.exp(3.5) * (1 + 1e-9)
    assert exp["max_stiffness_index"] > 10 * cap["max_stiffness_index"]
    assert cap["final_position_error_mm"] < 5.0
    assert (tmp_path / "weighting.png").exists()


def test_payload_change_recovers(tmp_path):
    res = run_experiment("payload_change", tmp_path, duration=3.0, change_time=1.0)
    assert res["status"] == "completed"
    assert res["mass_after_kg"] == pytest.approx(1.5 * res["mass_before_kg"])
    # the plant honours the new inertia: the arms carry the new weight
    assert res["total_vertical_wrist_force_N"]["final"] == pytest.approx(res["weight_N"]["after"], rel=0.01)
    assert res["peak_position_error_after_change_mm"] > 1.0
    # back under 1 mm within 1 s (measured 0.61 s), under 5 % of the peak before the end (measured 1.79 s)
    assert res["recovery_time_to_1mm_s"] is not None and 0.0 < res["recovery_time_to_1mm_s"] < 1.0
    assert res["recovery_time_s"] is not None and res["recovery_time_s"] > res["recovery_time_to_1mm_s"]
    assert res["final_position_error_mm"] < 0.5
    assert res["load_mass_estimate"]["final"] > res["load_mass_estimate"]["at_change"]


def test_self_motion_keeps_the_load_still(tmp_path):
    res = run_experiment("self_motion", tmp_path, duration=2.0)
    assert res["status"] == "completed"
    assert res["max_load_position_error_mm"] < 0.01
    assert res["max_load_orientation_error_deg"] < 1e-3
    for arm in res["arms"]:
        assert arm["H_end"] < arm["H_start"]
        assert arm["H_largest_relative_increase"] <= 1e-6
        assert arm["null_space_residual_end"] < 0.1 * arm["null_space_residual_start"]
        assert arm["joint_displacement_rad"] > 0.01
