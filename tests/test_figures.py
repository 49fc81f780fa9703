"""The standard figures (issue 17), checked on the Figure objects: axes, labels, scales,
legend entries and the data drawn (never pixels); the ablations figure too."""

from __future__ import annotations

import dataclasses

import matplotlib
import numpy as np
import pytest

from coop_drake.app.output.figures import (
    FIGURES,
    LIMIT_SHOWN_FROM,
    MAX_LOG_DECADES,
    PARAMETER_KINDS,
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


def _assert_axis_fits(ax, data: np.ndarray, what: str) -> None:
    """The y axis holds every sample of ``data`` and spans at most 3 × its range (no curve squeezed)."""
    low, high = ax.get_ylim()
    assert low <= np.nanmin(data) and np.nanmax(data) <= high, what
    assert high - low <= 3 * (np.nanmax(data) - np.nanmin(data)), f"{what}: axis {low:.3g}..{high:.3g}"


def test_parameter_error_figure(box_log):
    """Two panels (the arms' change since t = 0, the load's error from 0) and one legend: the
    kinds by colour, the arms by line style (an entry per arm), not a legend per panel."""
    fig = parameter_error_figure(box_log)
    ax = fig.axes
    arms = list(box_log.arm_names)
    assert len(ax) == 2
    assert [a.get_ylabel() for a in ax] == ["arms: rel. error\nchange since t = 0 (pp)", "load: rel. error (%)"]
    assert ax[-1].get_xlabel() == "t (s)"
    assert all(a.get_legend() is None for a in ax)
    errors = parameter_relative_errors(box_log)
    kinds = [k for k in PARAMETER_KINDS if any(k in errors[o] for o in errors)]
    (legend,) = fig.legends
    assert _legend_texts(legend) == kinds + arms
    style_of = {h.get_label(): h.get_linestyle() for h in legend.legend_handles}
    colour_of = {h.get_label(): h.get_color() for h in legend.legend_handles}
    # the arms' panel: every (arm, kind) curve is its error minus the error at t = 0, in the arm's style
    curves = [line for line in ax[0].get_lines() if len(line.get_xdata()) > 2]
    expected = [(arm, kind) for arm in arms for kind in errors[arm]]
    assert len(curves) == len(expected)
    for line, (arm, kind) in zip(curves, expected):
        assert np.array_equal(line.get_ydata(), errors[arm][kind] - errors[arm][kind][0])
        assert line.get_linestyle() == style_of[arm] and line.get_color() == colour_of[kind]
    assert len({style_of[a] for a in arms}) == len(arms)
    _assert_axis_fits(ax[0], np.concatenate([line.get_ydata() for line in curves]), "arms' panel")
    start = {round(float(e[0]), 6) for arm in arms for e in errors[arm].values()}
    config = load_scenario("two_iiwa_box").controller.initial_estimate
    assert start == {round(100 * abs(config.arm_error), 6)}  # 30 % for every group: written above the panel
    assert f"{100 * abs(config.arm_error):.3g} %" in ax[0].get_title(loc="left")
    # the load's panel: its errors from 0 (an axis from 0: 50 % → 45 % reads as a tenth of its height)
    assert ax[1].get_ylim()[0] == 0.0
    load_mass = ax[1].get_lines()[0].get_ydata()
    assert load_mass[0] == pytest.approx(100 * abs(config.load_mass_error), rel=1e-9)
    P = box_log["parameter_estimates"].values
    true = box_log.true_load_parameters
    s_r = box_log.true_robot_parameters.size
    assert np.allclose(errors["load"]["mass"], 100 * np.abs(P[:, s_r] - true[0]) / true[0])
    # every robot and load parameter group is drawn (none with a zero true norm here)
    assert sum(len(errors[o]) for o in errors) == len(curves) + len(ax[1].get_lines())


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
            assert np.array_equal(measured.get_ydata(), FI[1:, 3 + c])  # from the first measured wrench
            assert measured.get_xdata()[0] == box_log["internal_force"].times[box_log.first_measured_sample()] > 0
            assert np.allclose(desired.get_ydata(), FI[:, 3 + c] - ef[:, 3 + c]) and desired.get_linestyle() == "--"
    assert [a.get_xlabel() for a in fig.axes[-2:]] == ["t (s)", "t (s)"]
    (legend,) = fig.legends
    assert _legend_texts(legend) == ["x component", "y component", "z component", "F_I (measured)",
                                     "F_I,d (desired)"]


def _torque_panels(fig, log):
    """(axes, arm's joint names, their columns) per arm of a joint-torque figure."""
    first = 0
    for a, n in zip(fig.axes, log.dofs):
        yield a, [j.split("/", 1)[1] for j in log.joint_names[first:first + n]], range(first, first + n)
        first += n


def _dashed_levels(a) -> list[float]:
    return sorted(float(line.get_ydata()[0]) for line in a.get_lines()
                  if line.get_linestyle() == "--" and len(line.get_ydata()))


def test_joint_torque_figure_is_scaled_to_the_torques(box_log):
    """The curves fill the axis (its limits hold the data, at most 3 × its range); each joint's
    legend entry gives its peak |τ|/τ_max; a limit far out of reach (< 50 % used) is not drawn."""
    fig = joint_torque_figure(box_log)
    assert len(fig.axes) == len(box_log.arm_names)
    tau = box_log["actuation"].values
    limits = np.asarray(box_log.effort_limits)
    for (a, names, cols), arm in zip(_torque_panels(fig, box_log), box_log.arm_names):
        assert a.get_ylabel() == f"{arm}: τ (N·m)"
        peaks = np.abs(tau[1:, cols]).max(axis=0) / limits[cols]  # from the first measured sample
        assert peaks.max() < LIMIT_SHOWN_FROM  # two_iiwa_box uses at most a fifth of any limit
        assert _legend_texts(a.get_legend()) == [f"{name} ({100 * r:.0f} % of τ_max)" for name, r in zip(names, peaks)]
        assert _dashed_levels(a) == []
        drawn = [line for line in a.get_lines() if line.get_linestyle() == "-"]
        assert [np.array_equal(line.get_ydata(), tau[:, j]) for line, j in zip(drawn, cols)] == [True] * len(cols)
        _assert_axis_fits(a, tau[:, cols], arm)
    assert fig.axes[-1].get_xlabel() == "t (s)"


def test_joint_torque_figure_draws_a_limit_within_reach(box_log):
    """With effort limits 1.2 × each joint's peak |τ| (83 % used), every limit is drawn on the side
    its torque approaches, in the joint's colour, and the axis reaches it."""
    tau = box_log["actuation"].values[1:]  # from the first measured sample
    peak = np.abs(tau).max(axis=0)
    near = dataclasses.replace(box_log, effort_limits=1.2 * peak)
    fig = joint_torque_figure(near)
    for a, names, cols in _torque_panels(fig, near):
        side = np.where(tau[:, cols].max(axis=0) >= -tau[:, cols].min(axis=0), 1.0, -1.0)
        assert np.allclose(_dashed_levels(a), sorted(side * 1.2 * peak[cols]))
        curves = {line.get_label(): line.get_color() for line in a.get_lines() if line.get_linestyle() == "-"}
        for line in (x for x in a.get_lines() if x.get_linestyle() == "--" and len(x.get_ydata())):
            j = cols[int(np.argmin(np.abs(np.abs(line.get_ydata()[0]) - 1.2 * peak[cols])))]
            assert line.get_color() == curves[f"{names[j - cols[0]]} (83 % of τ_max)"]
        low, high = a.get_ylim()
        assert low <= min(_dashed_levels(a)) and max(_dashed_levels(a)) <= high
        assert _legend_texts(a.get_legend())[-1].startswith("effort limit τ_max")


def test_figures_stay_legible_with_four_arms(four_arm_log):
    figures = standard_figures(four_arm_log, lam=1.0)
    assert set(figures) == set(FIGURES)
    torques = figures["joint_torques.png"]
    assert len(torques.axes) == 4
    for a in torques.axes:  # one panel per arm, 7 joints each: no more than 8 legend entries
        assert len(a.get_legend().get_texts()) <= 8
    assert len(figures["internal_forces.png"].axes) == 8
    params = figures["parameter_estimates.png"]
    assert len(params.axes) == 2 and len(params.legends) == 1  # the four arms share a panel and a legend
    assert _legend_texts(params.legends[0])[-4:] == list(four_arm_log.arm_names)
    for fig in figures.values():  # the figures grow with the arms (≥ 2 inches per panel row)
        rows = len({a.get_subplotspec().rowspan.start for a in fig.axes})
        assert fig.get_figheight() >= 2.0 * rows


def test_write_plots_switches_no_backend(box_log, tmp_path):
    from coop_drake.app.output.figures import write_plots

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
