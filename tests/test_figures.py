"""The standard figures (issue 17), checked on the Figure objects: axes, labels, scales,
legend entries and the data drawn (never pixels); the ablations figure too."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest

from coop_drake.app.plots import (
    FIGURES,
    MAX_LOG_DECADES,
    initial_weight_rate,
    internal_wrench_figure,
    joint_torque_figure,
    log_axis_floor,
    parameter_error_figure,
    parameter_relative_errors,
    standard_figures,
    tracking_error_figure,
)
from coop_drake.app.simulation import build_simulation, run_simulation
from coop_drake.config.scenario import load_scenario


@pytest.fixture(scope="module")
def box_log():
    sim = build_simulation(load_scenario("two_iiwa_box"))
    return run_simulation(sim, 0.3)


@pytest.fixture(scope="module")
def four_arm_log():
    sim = build_simulation(load_scenario("four_iiwa_plate"))
    return run_simulation(sim, 0.1)


def _legend_texts(legend) -> list[str]:
    return [t.get_text() for t in legend.get_texts()]


def test_log_axis_floor_skips_zeros_and_bounds_the_decades():
    assert log_axis_floor(np.array([0.0, 0.0, 3e-7, 2e-3])) == pytest.approx(1e-7)
    assert log_axis_floor(np.array([0.0, 1e-15, 5e-2])) == pytest.approx(10.0 ** (-2 - MAX_LOG_DECADES))
    assert log_axis_floor(np.array([0.0, np.nan, -1.0])) is None
    assert log_axis_floor(np.array([4e-5]), np.array([0.0, 2e-9])) == pytest.approx(1e-9)


def test_tracking_error_figure(box_log):
    lam = initial_weight_rate(box_log)
    assert lam == pytest.approx(load_scenario("two_iiwa_box").controller.weighting.lam)
    fig = tracking_error_figure(box_log, lam)
    ax = fig.axes
    assert len(ax) == 3
    assert [a.get_ylabel() for a in ax] == ["position error (m)", "orientation error (rad)",
                                            "velocity errors (rad/s, m/s)"]
    assert ax[-1].get_xlabel() == "t (s)"
    assert all(a.get_yscale() == "log" for a in ax)
    assert _legend_texts(ax[0].get_legend()) == ["‖p − p_d‖"]
    assert _legend_texts(ax[1].get_legend()) == ["‖log(R R_dᵀ)‖"]
    assert _legend_texts(ax[2].get_legend()) == ["‖q̇ − v_r‖ (rad/s)", "‖v − v_o‖ (m/s)", "‖ω − ω_o‖ (rad/s)",
                                                 f"peak · e^(−λ (t − t_peak)), λ = {lam:g} 1/s"]
    e = box_log["load_pose_error"].values
    ep = np.linalg.norm(e[:, :3], axis=1)
    line = ax[0].get_lines()[0]
    assert np.array_equal(line.get_ydata()[ep > 0], ep[ep > 0]) and np.isnan(line.get_ydata()[ep <= 0]).all()
    # the axis starts at the first decade holding a nonzero sample (at most MAX_LOG_DECADES below the
    # peak's decade: the ~1e-12 start of the run does not squeeze the useful range), not at an offset
    bottom = ax[0].get_ylim()[0]
    assert bottom == pytest.approx(log_axis_floor(ep))
    assert bottom == pytest.approx(max(10.0 ** np.floor(np.log10(ep[ep > 0].min())),
                                       10.0 ** (np.floor(np.log10(ep.max())) - MAX_LOG_DECADES)))
    for a in ax:
        peak = max(np.nanmax(line.get_ydata()) for line in a.get_lines())
        assert a.get_ylim()[0] > 10.0 ** -(MAX_LOG_DECADES + 1) * peak


def test_tracking_error_figure_without_lambda_has_no_envelope(box_log):
    fig = tracking_error_figure(box_log)
    assert len(_legend_texts(fig.axes[2].get_legend())) == 3


def test_parameter_error_figure(box_log):
    fig = parameter_error_figure(box_log)
    ax = fig.axes
    arms = list(box_log.arm_names)
    assert len(ax) == len(arms) + 1
    assert [a.get_ylabel() for a in ax] == [f"{o}\nrel. error (%)" for o in arms + ["load"]]
    assert ax[-1].get_xlabel() == "t (s)"
    for a in ax:
        assert a.get_ylim()[0] == 0.0  # a drift of 0.6 % reads as 0.6 % of the axis, not its whole height
    for a in ax[:-1]:
        assert _legend_texts(a.get_legend())[:3] == ["mass", "first moment", "rotational inertia"]
    assert _legend_texts(ax[-1].get_legend()) == ["mass", "rotational inertia"]
    # the curves are the relative errors: at t = 0 those of the configured initial estimates
    config = load_scenario("two_iiwa_box").controller.initial_estimate
    load_mass = ax[-1].get_lines()[0].get_ydata()
    assert load_mass[0] == pytest.approx(100 * abs(config.load_mass_error), rel=1e-9)
    errors = parameter_relative_errors(box_log)
    P = box_log["parameter_estimates"].values
    true = box_log.true_load_parameters
    s_r = box_log.true_robot_parameters.size
    assert np.allclose(errors["load"]["mass"], 100 * np.abs(P[:, s_r] - true[0]) / true[0])
    for a, arm in zip(ax[:-1], arms):
        for line, kind in zip(a.get_lines(), errors[arm]):
            assert np.array_equal(line.get_ydata(), errors[arm][kind])
    # every robot and load parameter belongs to one drawn group (none with a zero true norm here)
    drawn = sum(len(errors[o]) for o in errors)
    assert drawn == sum(len(a.get_lines()) for a in ax)


def test_internal_wrench_figure_has_forces_and_moments(box_log):
    fig = internal_wrench_figure(box_log)
    k = len(box_log.arm_names)
    assert len(fig.axes) == 2 * k
    for i, arm in enumerate(box_log.arm_names):
        force, moment = fig.axes[2 * i], fig.axes[2 * i + 1]
        assert force.get_ylabel() == f"{arm}: force (N)" and moment.get_ylabel() == f"{arm}: moment (N·m)"
        assert len(force.get_lines()) == len(moment.get_lines()) == 6  # x, y, z: measured and desired
        FI = box_log["internal_force"].values[:, 6 * i:6 * i + 6]
        ef = box_log["internal_force_error"].values[:, 6 * i:6 * i + 6]
        for c in range(3):
            measured, desired = moment.get_lines()[2 * c:2 * c + 2]
            assert np.array_equal(measured.get_ydata(), FI[:, 3 + c])
            assert np.allclose(desired.get_ydata(), FI[:, 3 + c] - ef[:, 3 + c]) and desired.get_linestyle() == "--"
    assert [a.get_xlabel() for a in fig.axes[-2:]] == ["t (s)", "t (s)"]
    (legend,) = fig.legends
    assert _legend_texts(legend) == ["x component", "y component", "z component", "F_I (measured)",
                                     "F_I,d (desired)"]


def test_joint_torque_figure_per_arm_with_names_and_limits(box_log):
    fig = joint_torque_figure(box_log)
    assert len(fig.axes) == len(box_log.arm_names)
    limits = np.asarray(box_log.effort_limits)
    first = 0
    for a, arm, n in zip(fig.axes, box_log.arm_names, box_log.dofs):
        assert a.get_ylabel() == f"{arm}: τ (N·m)"
        names = [j.split("/", 1)[1] for j in box_log.joint_names[first:first + n]]
        assert _legend_texts(a.get_legend()) == names + ["effort limit ±τ_max"]
        dashed = sorted({abs(float(line.get_ydata()[0])) for line in a.get_lines() if line.get_linestyle() == "--"
                         and len(line.get_ydata())})
        assert np.allclose(dashed, sorted(set(limits[first:first + n])))
        first += n
    assert fig.axes[-1].get_xlabel() == "t (s)"


def test_figures_stay_legible_with_four_arms(four_arm_log):
    figures = standard_figures(four_arm_log, lam=1.0)
    assert set(figures) == set(FIGURES)
    torques = figures["joint_torques.png"]
    assert len(torques.axes) == 4
    for a in torques.axes:  # one panel per arm, 7 joints each: no more than 8 legend entries
        assert len(a.get_legend().get_texts()) == 8
    assert len(figures["internal_forces.png"].axes) == 8
    assert len(figures["parameter_estimates.png"].axes) == 5
    for fig in figures.values():  # the figures grow with the arms (≥ 2 inches per panel row)
        rows = len({a.get_subplotspec().rowspan.start for a in fig.axes})
        assert fig.get_figheight() >= 2.0 * rows


def test_write_plots_switches_no_backend(box_log, tmp_path):
    from coop_drake.app.reporting import write_plots

    before = matplotlib.get_backend()
    paths = write_plots(box_log, tmp_path, lam=1.0)
    assert [p.name for p in paths] == list(FIGURES)
    assert matplotlib.get_backend() == before
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_ablation_figure_shows_every_variant_and_names_the_marker():
    from coop_drake.app.experiments.ablations import VARIANTS, ablation_figure
    from coop_drake.app.experiments.common import modified_config, simulate

    sc = load_scenario("two_iiwa_box")
    logs = {key: simulate(sc, 0.1, config=modified_config(sc.controller, **VARIANTS[key][1]))[1]
            for key in ("adaptive", "no_force_feedback", "no_redundancy")}
    fig = ablation_figure(sc.name, 0.1, sc.trajectory.motion_time(), logs)
    ax = fig.axes
    assert [a.get_ylabel() for a in ax] == ["‖p − p_d‖ (m)", "‖e_o‖ (°)", "max_i ‖P_J∇H_i‖ (rad)"]
    assert ax[-1].get_xlabel() == "t (s)"
    (legend,) = fig.legends
    assert _legend_texts(legend) == [VARIANTS[k][0] for k in logs] + [
        f"end of the load's motion (t = {sc.trajectory.motion_time():g} s)"]
    for a in ax:
        adaptive, *variants = [line for line in a.get_lines() if line.get_linestyle() != ":"]
        # the adaptive law is a wide band under the variants that coincide with it
        assert adaptive.get_linewidth() > max(v.get_linewidth() for v in variants)
        assert adaptive.get_zorder() < min(v.get_zorder() for v in variants)
        assert len({v.get_color() for v in variants}) == len(variants)
        assert all(v.get_linestyle() == "--" for v in variants)  # dashed over the band
        assert a.get_ylim()[0] > 1e-12
