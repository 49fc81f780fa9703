"""Experiment ``payload_change``: the load's mass changes by +50 % during a hold.

The desired load motion is a hold (``trajectory.kind = hold``). At ``change_time``
an ``actions`` entry of :func:`coop_drake.app.simulation.run_simulation` replaces the
load body's spatial inertia in the plant context (mass × (1 + mass_change), the
same centre of mass and unit inertia, so the rotational inertia scales too); the
discrete SAP plant takes it from the next step on (checked: the measured
vertical wrist forces jump to the new weight). The controller is not told: its
estimates P̂_o re-adapt through eq. (47) and the tracking error recovers. With
the capped weighting the adaptation gain after the cap is Γ⁻¹w_max².
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coop_drake.app.experiments.common import (
    ExperimentError,
    hold_scenario,
    lyapunov_function,
    modified_config,
    orientation_error,
    position_error,
    save_experiment_figure,
    simulate,
    write_json,
)
from coop_drake.app.output.figures import figure, positive_or_nan
from coop_drake.dynamics.load_regressor import load_parameters

DEFAULT_DURATION = 12.0
DEFAULT_CHANGE_TIME = 5.0
#: Recovery: ‖e_p‖ back, for good, under RECOVERY_ABSOLUTE (m), and under
#: max(RECOVERY_FACTOR × its pre-change value, RECOVERY_PEAK_FRACTION × its post-change peak).
RECOVERY_ABSOLUTE = 1e-3
RECOVERY_FACTOR = 2.0
RECOVERY_PEAK_FRACTION = 0.05


def mass_change_action(factor: float, record: dict):
    """An ``actions`` callable that multiplies the load's spatial inertia by ``factor``.

    Args:
        factor: the mass multiplier (1.5 for +50 %).
        record: filled with the masses before and after, and the new P_o.
    """
    from pydrake.multibody.tree import SpatialInertia

    def action(sim, root_context):
        plant_context = sim.cooperative_plant.plant.GetMyMutableContextFromRoot(root_context)
        body = sim.cooperative_plant.load_body
        M = body.CalcSpatialInertiaInBodyFrame(plant_context)
        new = SpatialInertia(M.get_mass() * factor, M.get_com(), M.get_unit_inertia())
        body.SetSpatialInertiaInBodyFrame(plant_context, new)
        check = body.CalcSpatialInertiaInBodyFrame(plant_context)
        I_com = check.Shift(check.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        record.update(mass_before=float(M.get_mass()), mass_after=float(check.get_mass()),
                      P_o_after=load_parameters(check.get_mass(), I_com), time=float(root_context.get_time()))

    return action


def recovery_time(t: np.ndarray, ep: np.ndarray, t_change: float, threshold: float) -> float | None:
    """Time after ``t_change`` from which ``ep`` stays below ``threshold`` (None if never)."""
    after = t > t_change
    above = np.flatnonzero(after & (ep >= threshold))
    if above.size == 0:
        return 0.0
    last = above[-1]
    if last + 1 >= t.size:
        return None
    return float(t[last + 1] - t_change)


def run(output, *, duration: float | None = None, scenario: str | None = None, change_time: float | None = None,
        mass_change: float = 0.5, exact_initial_estimates: bool = True) -> dict:
    """Runs the payload change and writes ``results.json`` and ``payload_change.png``.

    Args:
        output: output folder.
        duration: simulated time (s), default 12 s.
        scenario: scenario name or path (default ``two_iiwa_box``); its trajectory is replaced by a hold.
        change_time: when the mass changes (s); default 5 s, or 40 % of a shorter duration.
        mass_change: relative mass change (0.5 = +50 %), > −1.
        exact_initial_estimates: start P̂ at the true values (initial_estimate errors 0), so that
            the payload change is the only disturbance; False keeps the scenario's wrong estimates.
    """
    folder = Path(output)
    folder.mkdir(parents=True, exist_ok=True)
    results, series = measure(duration=duration, scenario=scenario, change_time=change_time, mass_change=mass_change,
                              exact_initial_estimates=exact_initial_estimates)
    results["figures"] = [save_experiment_figure(payload_change_figure(results, series),
                                                 folder / "payload_change.png").name]
    return write_json(folder / "results.json", results)


def measure(*, duration: float | None = None, scenario: str | None = None, change_time: float | None = None,
            mass_change: float = 0.5, exact_initial_estimates: bool = True) -> tuple[dict, dict]:
    """Simulates the payload change (arguments as :func:`run`).

    Returns:
        ``(results, series)``: the numbers of ``results.json`` and the curves of
        :func:`payload_change_figure` (``t``, ``position_error``; ``estimate_t``,
        ``mass_estimate``; ``wrench_t``, ``vertical_wrist_force`` from the first sample
        with a measured wrench).
    """
    sc = hold_scenario(scenario)
    T = DEFAULT_DURATION if duration is None else float(duration)
    tc = ((DEFAULT_CHANGE_TIME if T >= 2 * DEFAULT_CHANGE_TIME else 0.4 * T) if change_time is None
          else float(change_time))
    if not 0 < tc < T:
        raise ExperimentError(f"change_time must lie in (0, duration = {T:g}) s, got {tc}")
    if not mass_change > -1:
        raise ExperimentError(f"mass_change must be > -1, got {mass_change}")
    record: dict = {}  # filled by the mass change: the masses before and after, the new P_o, the time
    cfg = sc.controller
    if exact_initial_estimates:
        cfg = modified_config(cfg, initial_estimate__arm_error=0.0, initial_estimate__load_mass_error=0.0,
                              initial_estimate__load_inertia_error=0.0)
    sim, log = simulate(sc, T, config=cfg, actions=[(tc, mass_change_action(1.0 + mass_change, record))])
    t, ep = position_error(log)
    _, eo = orientation_error(log)
    before = (t > tc - 0.1 * tc) & (t <= tc)
    pre = float(ep[before].max()) if before.any() else float(ep[t <= tc][-1])
    after = t > tc
    peak = float(ep[after].max())
    threshold = max(RECOVERY_FACTOR * pre, RECOVERY_PEAK_FRACTION * peak)
    rec = recovery_time(t, ep, tc, threshold)
    rec_abs = recovery_time(t, ep, tc, RECOVERY_ABSOLUTE)
    P = log["parameter_estimates"]
    nr = log.true_robot_parameters.size
    Fe = log["measured_wrenches"]
    k = sim.cooperative_plant.k
    fz = Fe.values.reshape(-1, k, 6)[:, :, 2].sum(axis=1)
    P_o_after = record.get("P_o_after", log.true_load_parameters)
    L = lyapunov_function(sim, log, true_load_parameters=lambda ti: P_o_after if ti >= tc else log.true_load_parameters)
    jump = np.flatnonzero(L["t"] >= tc)
    results = {
        "experiment": "payload_change", "scenario": sc.name, "duration_s": T, "status": log.status,
        "change_time_s": tc, "mass_change": mass_change,
        "mass_before_kg": record.get("mass_before"), "mass_after_kg": record.get("mass_after"),
        "pre_change_position_error_mm": 1e3 * pre,
        "peak_position_error_after_change_mm": float(1e3 * ep[after].max()),
        "recovery_threshold_mm": 1e3 * threshold,
        "recovery_rule": "stays under max(2 × pre-change error, 5 % of the post-change peak)",
        "recovery_time_s": rec,
        "recovery_time_to_1mm_s": rec_abs,
        "final_position_error_mm": float(1e3 * ep[-1]),
        "final_orientation_error_deg": float(np.degrees(eo[-1])),
        "load_mass_estimate": {"at_change": float(np.interp(tc, P.times, P.values[:, nr])),
                               "final": float(P.values[-1, nr])},
        "total_vertical_wrist_force_N": {"before": float(np.interp(tc - 0.05, t, fz)), "final": float(fz[-1])},
        "weight_N": {"before": float(9.81 * record.get("mass_before", np.nan)),
                     "after": float(9.81 * record.get("mass_after", np.nan))},
        "V_after_change_largest_relative_increase": (float(np.max(np.diff(L["V"][jump]) / L["V"][jump][:-1]))
                                                     if jump.size > 2 else None),
    }
    measured = log.first_measured_sample()
    series = {"t": t, "position_error": ep, "estimate_t": P.times, "mass_estimate": P.values[:, nr],
              "wrench_t": Fe.times[measured:], "vertical_wrist_force": fz[measured:]}
    return results, series


def payload_change_figure(results: dict, series: dict):
    """Three panels sharing t, the change marked (red dotted): ‖p − p_d‖ with the recovery
    threshold (log axis); the load-mass estimate m̂ (eq. 47) against the true mass, which
    steps from ``mass_before_kg`` to ``mass_after_kg`` at ``change_time_s``; the measured
    total vertical wrist force Σ f_z (from the first sample with a measured wrench)."""
    tc, T = results["change_time_s"], results["duration_s"]
    before, after = results["mass_before_kg"], results["mass_after_kg"]
    nan = lambda x: np.nan if x is None else x  # noqa: E731
    fig, ax = figure(3, 1, figsize=(8, 7.5), sharex=True)
    threshold = 1e-3 * results["recovery_threshold_mm"]
    ax[0].semilogy(series["t"], positive_or_nan(series["position_error"]), label="‖p − p_d‖")
    ax[0].axhline(threshold, color="g", ls="--", lw=0.8, label=f"recovery threshold {1e3 * threshold:.2g} mm")
    ax[0].set_ylabel("position error (m)")
    ax[1].plot(series["estimate_t"], series["mass_estimate"], label="m̂ (eq. 47)")
    # the true mass: before until the change, after from it on (steps-post: y[i] holds on [x[i], x[i+1]))
    ax[1].step([0.0, tc, T], [nan(before), nan(after), nan(after)], where="post", color="k", ls="--",
               label="true mass")
    ax[1].set_ylabel("load mass (kg)")
    ax[2].plot(series["wrench_t"], series["vertical_wrist_force"], label="Σ f_z measured")
    ax[2].set_ylabel("vertical wrist force (N)")
    ax[2].set_xlabel("t (s)")
    for a in ax:
        a.axvline(tc, color="r", ls=":", lw=0.8)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    rec = results["recovery_time_s"]
    rtxt = "never" if rec is None else f"{rec:.2f} s"
    fig.suptitle(f"{results['scenario']}: load mass {results['mass_change']:+.0%} at t = {tc:g} s; recovery {rtxt}")
    return fig
