"""The experiments of ``coop-drake experiment NAME`` on short horizons.

Each run is short (≤ 3 s simulated); the full horizons are in docs/results.md.
"""

import json

import numpy as np
import pytest

from coop_drake.app.cli import main
from coop_drake.app.experiments import EXPERIMENTS, ExperimentError, run_experiment

pytestmark = pytest.mark.numerics  # the experiments' closed-loop figures: run again on generic-CPU kernels by .ci/run


def _claim(results, scenario, cid):
    run = next(r for r in results["runs"] if r["scenario"] == scenario)
    return next(c for c in run["claims"] if c["id"] == cid)


def test_bad_name_duration_and_option_are_clear_errors(tmp_path):
    with pytest.raises(ExperimentError, match="unknown experiment 'nope'.*claims"):
        run_experiment("nope", tmp_path)
    with pytest.raises(ExperimentError, match=r"^duration must be a finite number of seconds > 0, got -1.0$"):
        run_experiment("claims", tmp_path, duration=-1.0)
    with pytest.raises(ExperimentError, match="no option"):
        run_experiment("ablations", tmp_path, duration=1.0, bogus=3)
    with pytest.raises(ExperimentError, match="unknown ablation variant"):
        run_experiment("ablations", tmp_path, duration=1.0, variants=["adaptive", "nope"])
    assert main(["experiment", "self_motion", "--duration", "0", "--output", str(tmp_path)]) == 1
    with pytest.raises(SystemExit):
        main(["experiment", "nope"])
    assert set(EXPERIMENTS) == {"claims", "ablations", "weighting", "payload_change", "self_motion", "excitation",
                                "baselines", "robust_adaptation"}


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
    # V is almost all parameter term: the kinetic and parameter parts are reported separately
    assert m["kinetic_part"]["max"] < 1e-2 * m["parameter_part"]["initial"]
    assert m["allowed_rise_over_max_kinetic"] > 1.0
    # eq. (59) as an equality: ΔV = −∫ρᵀKρ to 0.8 % of the dissipation (measured at 3 s)
    eq59 = _claim(res, "two_iiwa_box", "theorem_1_eq59")
    assert eq59["measured"]["residual_over_dissipation"] < 0.02
    assert eq59["measured"]["delta_V"] < 0 and eq59["holds"] is True
    B = _claim(res, "two_iiwa_box", "theorem_1_bounded_estimates")
    assert B["measured"]["max_parameter_term_over_2V0"] <= 1.0 + 1e-6


def test_claims_corollary_1_and_theorem_2(claims):
    _, res = claims
    cor = _claim(res, "two_iiwa_box", "corollary_1")["measured"]
    for sig in ("velocity_error", "load_velocity_error"):
        assert cor[sig]["envelope_constant"] <= 1.5
        assert cor[sig]["fitted_rate_per_s"] >= cor[sig]["lambda_per_s"]
        # windowed rates beside the fitted one (the fit is driven by the first second)
        assert set(cor[sig]["windowed_rates_per_s"]) == {"0-1_s", "1-2_s", "2-3_s", "1-3_s"}
        assert cor[sig]["windowed_rates_per_s"]["0-1_s"] > cor[sig]["windowed_rates_per_s"]["1-3_s"]
    t2 = _claim(res, "two_iiwa_box", "theorem_2")["measured"]
    assert t2["max_second_half_N"] < 0.5 * t2["max_first_half_N"]
    # t = 0 has no measured grasp force (e_f = −F_I,d, 10 N); the maxima after it are smaller
    assert t2["first_measured_wrench_t_s"] == pytest.approx(0.005)
    assert t2["max_N"] == pytest.approx(10.0, rel=1e-3) and t2["max_after_first_wrench_N"] < 0.7 * t2["max_N"]
    assert t2["force_error_final_N"] < 0.1 * t2["force_error_max_after_first_wrench_N"]
    assert _claim(res, "two_iiwa_box", "internal_forces_internal")["measured"]["max_relative_residual"] < 1e-9
    # Only 0.5 s of hold at 3 s: the null-space residual has fallen but not yet under 1e-3.
    p5 = _claim(res, "two_iiwa_box", "proposition_5")["measured"]
    assert max(p5["null_space_residual_end"]) < 0.5 * max(p5["null_space_residual_start"])
    # eq. (91) on the null-space part of ΔH: it falls; the range-space part is what rises
    ns = _claim(res, "two_iiwa_box", "proposition_5_V_i_null_space")
    assert ns["holds"] is True and max(ns["measured"]["null_space_change"]) < 0
    assert max(ns["measured"]["range_space_change"]) > 0
    for split in ns["measured"]["sum_over_delta_H"]:
        assert split == pytest.approx(1.0, abs=0.1)


def test_claims_theorem_2_under_disturbances(claims):
    _, res = claims
    t2d = _claim(res, "two_iiwa_box", "theorem_2_disturbed")
    runs = {(r["disturbance"], r["K_f"]): r for r in t2d["measured"]["runs"]}
    assert set(runs) == {(d, k) for d in ("squeeze", "load_wrench") for k in ("K_f > 0", "K_f = 0")}
    assert all(r["status"] == "completed" for r in runs.values())
    # the squeeze raises e_f; the integral of K_f pulls it back (measured at 3 s: 4.5 N against 10.5 N)
    for kf in ("K_f > 0", "K_f = 0"):
        assert runs[("squeeze", kf)]["force_error_max_after_N"] > 5 * runs[("squeeze", kf)]["force_error_before_N"]
    assert runs[("squeeze", "K_f > 0")]["force_error_final_N"] < 0.6 * runs[("squeeze",
                                                                             "K_f = 0")]["force_error_final_N"]
    assert t2d["holds"] is True


def test_claims_boundedness_and_assumptions(claims):
    _, res = claims
    for cid in ("proposition_1", "proposition_2", "proposition_3"):
        c = _claim(res, "two_iiwa_box", cid)
        assert c["holds"] is True and 0 < c["measured"]["max_fraction_of_model_limit"] < 1
    a1 = _claim(res, "two_iiwa_box", "assumption_A1")["measured"]
    assert a1["max_position_disagreement_m"] < 1e-4 and a1["max_orientation_disagreement_rad"] < 1e-4
    a4 = _claim(res, "two_iiwa_box", "assumption_A4")
    assert a4["holds"] is True and max(a4["measured"]["max_condition_number"]) < 100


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
    """λ = 2: the exact e^{λt} reaches the unstable w_t ≈ e^{4.6} within 3 s; the capped
    weighting stops growing at w_max = e^{3.5} and its run completes.

    "Stiffens" is the stiffness index h‖Γ_o⁻¹‖w_t²‖Y_o‖² growing like w_t²: it is compared
    where both loops still track (at 90 % of the exponential run, 1.98 s), against the
    capped run's plateau scaled by (w_t / w_max)² (= 2.53 with the per-joint torque stop,
    3.52 before it; measured ratio 0.989 on host, generic, haswell and nehalem kernels
    alike, znver3). The largest index of the
    diverging run (1758 here) is not compared with a fixed multiple of the plateau: it is
    sampled every 20 ms on a trace that grows by more than that factor per sample at the
    stop, so it moves with the stop's sample (an older "> 10 × plateau" failed on two
    machines at 1758 against 2111)."""
    lam = 2.0
    res = run_experiment("weighting", tmp_path, duration=3.0, lam=lam)
    rows = {r["kind"]: r for r in res["rows"]}
    exp, cap = rows["exponential"], rows["capped"]
    assert exp["status"].startswith("stopped")
    assert 1.5 < exp["stop_time_s"] < 3.0
    assert cap["status"] == "completed" and cap["stop_time_s"] is None
    assert cap["w_max_reached"] <= np.exp(3.5) * (1 + 1e-9)
    plateau = cap["max_stiffness_index"]
    assert plateau <= cap["stiffness_index_at_0.9_end"] * (1 + 1e-3)  # the capped index holds its level
    growth = (np.exp(lam * 0.9 * exp["end_time_s"]) / cap["w_max_reached"]) ** 2
    # the exponential weight has run well past the cap: w_t² / w_max² = e^{2λ(0.9 t_stop) − 7} = 2.53
    # with the per-joint torque stop (left joint 7 at 5 × 40 N·m, t_stop = 2.20 s; 3.5 with the
    # old bound of 5 × the largest limit, t_stop = 2.29 s); 2 keeps the index comparison below
    # well clear of the plateau (0.9 × 2 = 1.8 × plateau at the least)
    assert growth > 2.0
    assert exp["stiffness_index_at_0.9_end"] > 0.9 * growth * plateau  # the index grows like w_t²
    assert exp["max_stiffness_index"] > growth * plateau  # and on until the stop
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


def _drawn(line) -> tuple[np.ndarray, np.ndarray]:
    """The vertices matplotlib draws for ``line`` (its step style applied)."""
    from matplotlib.cbook import STEP_LOOKUP_MAP

    return STEP_LOOKUP_MAP[line.get_drawstyle()](np.asarray(line.get_xdata(), float),
                                                 np.asarray(line.get_ydata(), float))


def test_payload_change_figure_steps_the_true_mass_at_the_change():
    """The true mass drawn is the mass before up to the change and the mass after from it on
    (it stepped at the end of the run before); the wrist-force curve starts at the first
    sample with a measured wrench (the t = 0 sample holds only the tools' weight)."""
    from coop_drake.app.experiments.payload_change import measure, payload_change_figure
    from coop_drake.app.output.figures import finish_log_axes

    res, series = measure(duration=1.0, change_time=0.4)
    fig = payload_change_figure(res, series)
    (true_mass,) = [line for line in fig.axes[1].get_lines() if line.get_label() == "true mass"]
    x, y = _drawn(true_mass)
    value_at = lambda t: float(np.interp(t, x, y))  # noqa: E731 (between the vertical segment's ends)
    tc, T = res["change_time_s"], res["duration_s"]
    for t in (0.0, 0.5 * tc, tc - 1e-6):
        assert value_at(t) == res["mass_before_kg"]
    for t in (tc + 1e-6, 0.5 * (tc + T), T):
        assert value_at(t) == res["mass_after_kg"] == pytest.approx(1.5 * res["mass_before_kg"])
    assert x.min() == 0.0 and x.max() == T
    # finished as it is saved: the position error's log axis shows the error before the change
    # (the change marker, an axvline, is no data: it had set the axis' peak to 1, its floor to 1e-6)
    finish_log_axes(fig)
    assert fig.axes[0].get_ylim()[0] <= 1e-3 * res["pre_change_position_error_mm"]
    force = fig.axes[2].get_lines()[0]
    assert force.get_xdata()[0] > 0 and np.all(force.get_ydata() > 0)  # the arms carry the load
    assert fig.axes[2].get_ylim()[0] > 0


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


def test_self_motion_figure_names_the_joints_of_results_and_keeps_colours_per_joint():
    """The title names the offset joints as results.json does (its 0-based ``joints`` and the
    model's names of them); in the joint panel a joint has one colour in every arm, an arm one
    line style, and the legend one entry per joint and one per arm."""
    from matplotlib.colors import to_rgba

    from coop_drake.app.experiments.self_motion import measure, self_motion_figure

    res, series = measure(duration=0.3)
    assert res["joints"] == [0, 2, 4]
    expected = ["iiwa_joint_1", "iiwa_joint_3", "iiwa_joint_5"]  # the iiwa model counts its joints from 1
    assert res["joint_names"] == {arm: expected for arm in series["arm_names"]}
    fig = self_motion_figure(res, series)
    title = fig.get_suptitle()
    assert ", ".join(expected) in title and "[1, 3, 5]" not in title
    ax = fig.axes[0]
    legend = ax.get_legend()
    labels = [t.get_text() for t in legend.get_texts()]
    arms = [f"arm {a}" for a in series["arm_names"]]
    assert labels == series["joint_labels"][0] + arms  # one entry per arm
    handle = dict(zip(labels, legend.legend_handles))
    lines = ax.get_lines()
    n = series["q_change"][0].shape[1]
    assert len(lines) == n * len(arms)
    for i, arm in enumerate(arms):
        for j in range(n):
            line = lines[i * n + j]
            assert np.array_equal(line.get_ydata(), series["q_change"][i][:, j])
            assert to_rgba(line.get_color())[:3] == to_rgba(handle[series["joint_labels"][0][j]].get_color())[:3]
            assert line.get_linestyle() == handle[arm].get_linestyle()
    assert len({handle[a].get_linestyle() for a in arms}) == len(arms)


def test_excitation_reports_the_base_parameter_count(tmp_path):
    res = run_experiment("excitation", tmp_path, duration=4.0)
    runs = {r["trajectory"]: r for r in res["runs"]}
    assert list(runs) == ["point_to_point", "multisine"]
    for r in runs.values():
        assert r["status"] == "completed"
        # Y_r of a serial chain has dependent columns: the rank is below the parameter count
        assert 0 < r["well_excited_count"] <= r["base_parameter_count"] < r["parameter_count"]
        sv = r["singular_values_over_max"]
        assert sv[0] == 1.0 and all(a >= b for a, b in zip(sv, sv[1:]))
    # the multisine excites more combinations than the single move (measured at 4 s: 95 against 88 of 103)
    assert runs["multisine"]["well_excited_count"] > runs["point_to_point"]["well_excited_count"]
    assert (tmp_path / "excitation.png").exists() and "| multisine |" in (tmp_path / "excitation.md").read_text()


def test_experiment_figures_need_no_pyplot_and_draw_no_floor(tmp_path):
    """An experiment draws its figure without pyplot (a notebook's backend is left alone) and
    its log axes start at the decade of the smallest positive sample (exact zeros are not
    drawn, no + 1e-9 floor is added to the data)."""
    import subprocess
    import sys

    code = ("import sys; from coop_drake.app.experiments import run_experiment; "
            f"run_experiment('self_motion', {str(tmp_path)!r}, duration=0.5); "
            "print('pyplot imported' if 'matplotlib.pyplot' in sys.modules else 'no pyplot')")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "no pyplot"
    assert (tmp_path / "self_motion.png").stat().st_size > 10_000

    from coop_drake.app.output.figures import figure, finish_log_axes, positive_or_nan

    fig, ax = figure(1, 2, figsize=(6, 3))
    ax[0].semilogy([0.0, 1.0, 2.0, 3.0], positive_or_nan([0.0, 3e-7, 2e-3, 0.5]))
    ax[0].axvline(1.5)  # a marker: its y runs over the axes' [0, 1], it is no data (0.5 stays the peak)
    ax[1].plot([0.0, 1.0], [0.0, 1.0])  # a linear axis is left as it is
    limits = ax[1].get_ylim()
    finish_log_axes(fig)
    assert ax[0].get_ylim()[0] == pytest.approx(1e-7)
    assert ax[1].get_ylim() == limits
    assert np.isnan(ax[0].get_lines()[0].get_ydata()[0])


def test_eq59_residual_on_three_iiwa_plate_is_a_first_order_discretisation_error():
    """Eq. (59) integrated, V(t) − V(0) = −∫(ρ_rᵀK_rρ_r + ρ_oᵀK_oρ_o)dt, fails on three_iiwa_plate
    at h = 1 ms (docs/results.md §1); halving the plant step (and the Euler step of P̂, ∫e_f)
    shrinks the residual by about half, as an O(h) error of the discrete loop does (measured
    over 2 s: 9.9 % → 3.9 % → 1.7 % at 1, 0.5, 0.25 ms)."""
    from coop_drake.app.experiments.common import dissipated_energy, lyapunov_function
    from coop_drake.app.simulation import build_simulation, run_simulation
    from coop_drake.config.scenario import load_scenario

    residuals = []
    for h in (1e-3, 5e-4):
        sc = load_scenario("three_iiwa_plate")
        sc.time_step = h
        sim = build_simulation(sc)
        log = run_simulation(sim, 2.0, handle_signals=False)
        assert log.status == "completed"
        V, D = lyapunov_function(sim, log)["V"], dissipated_energy(sim, log)
        residuals.append(abs(V[-1] - V[0] + D[-1]) / D[-1])
    assert residuals[0] > 0.05  # the departure is real at the shipped step
    assert residuals[1] < 0.6 * residuals[0]  # and first order in h
