"""The summary numbers of a :class:`~coop_drake.app.output.log.SimulationLog` (``summary.json``); its
figures are :mod:`coop_drake.app.output.figures`."""

from __future__ import annotations

import json
import math

import numpy as np

from coop_drake.app.output.files import atomic_write_text
from coop_drake.app.output.log import SimulationLog


def _norm3(x: np.ndarray) -> np.ndarray:
    return np.linalg.norm(x, axis=1)


def _per_arm_norms(values: np.ndarray, part: slice) -> np.ndarray:
    """(N, 6k) wrenches -> (N, k) norms of the force (or moment) part of each arm."""
    k = values.shape[1] // 6
    return np.linalg.norm(values.reshape(-1, k, 6)[:, :, part], axis=2)


def _per_row(signal, reduce) -> np.ndarray:
    """``reduce(values)`` applied to the signal's rows block by block (one block in
    memory; bounded blocks of a streamed log), concatenated: for per-sample figures
    of wide signals without holding the whole signal in memory."""
    parts = [reduce(values) for _, values in signal.blocks()]
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def _blocks_from(signal, start: int):
    """The signal's value blocks (:meth:`Signal.blocks`) without its first ``start`` rows."""
    for _, block in signal.blocks():
        if start >= block.shape[0]:
            start -= block.shape[0]
            continue
        yield block[start:]
        start = 0


def measured_maximum(log: SimulationLog, per_sample) -> float:
    """A maximum of the run: the largest of ``per_sample`` (one row per log sample, any
    shape after it) over the samples from the first one that holds a measured wrist wrench
    (:meth:`SimulationLog.first_measured_sample`) on; NaN if there is none. Used by every
    maximum of :func:`summarize` (so of the sweeps and ``tune``) and of the experiments."""
    rest = np.asarray(per_sample)[log.first_measured_sample():]
    return float(rest.max()) if rest.size else math.nan


def _first_last_rows(signal) -> tuple[np.ndarray, np.ndarray]:
    """The first and the last sample of a signal (read from its ends only)."""
    return np.array(signal.values[0]), np.array(signal.values[-1])


#: The signals each part of :func:`summarize` reads (a part whose signals the log lacks is left out, and
#: the summary's ``absent_signals`` names them).
SUMMARY_SIGNALS = ("load_pose_error", "internal_force_error", "parameter_estimates", "null_space_residual",
                   "actuation", "jacobian_condition", "arm_state")


def summarize(log: SimulationLog) -> dict:
    """The run's key numbers (SI units; angles also in degrees).

    Every maximum counts from the first sample that holds a measured wrist wrench
    (:meth:`~coop_drake.app.simulation.SimulationLog.first_measured_sample`, ``first_measured_sample_time_s``):
    the sample at t = 0 precedes the plant's first step, its e_f is −F_I,d.

    A streamed log (memory-mapped signals) is read block by block: the wide
    signals are reduced to per-sample figures as they are read, so a long run is
    summarised in bounded memory, with the same numbers as from memory.

    The numbers come from the signals the log has: a log without some of
    :data:`SUMMARY_SIGNALS` (``coop-drake control``'s logs the loop's signals: arm
    state, torques, pose error, wrenches) has no entries computed from those, and
    ``absent_signals`` lists them (the key is there only when one is absent).

    Returns:
        A JSON-serialisable dict: tracking errors (final, max, RMS), internal-force
        error, parameter estimates, null-space residual, torques, timing, and the
        peak joint speeds against the velocity limits (:func:`joint_speed_summary`).
    """
    absent = [name for name in SUMMARY_SIGNALS if name not in log.signals]
    samples = log.num_samples
    out = {
        "scenario": log.scenario_name,
        "status": log.status,
        "simulated_time_s": log.end_time,
        "wall_time_s": log.wall_time,
        "real_time_factor": log.real_time_factor,
        "compile_s": log.compile_time,
        "samples": samples,
    }
    if samples == 0:
        return {**out, "absent_signals": absent} if absent else out
    first_measured = log.first_measured_sample()
    times = next(iter(log.signals.values())).times
    out["first_measured_sample_time_s"] = float(times[first_measured]) if first_measured < samples else math.nan
    if "load_pose_error" in log.signals:
        out.update(_tracking_numbers(log))
    if "internal_force_error" in log.signals:
        force_error = log["internal_force_error"]
        ef_force = _per_row(force_error, lambda ef: _per_arm_norms(ef, slice(0, 3)))
        ef_moment = _per_row(force_error, lambda ef: _per_arm_norms(ef, slice(3, 6)))
        out.update({"max_internal_force_error_N": measured_maximum(log, ef_force.max(axis=1)),
                    "max_internal_moment_error_Nm": measured_maximum(log, ef_moment.max(axis=1)),
                    "final_internal_force_error_N": float(ef_force[-1:].max())})
    if "parameter_estimates" in log.signals:
        out.update(_estimate_numbers(log))
    if "null_space_residual" in log.signals:
        out["final_null_space_residual"] = [float(x) for x in _first_last_rows(log["null_space_residual"])[1]]
    if "actuation" in log.signals:
        out["max_abs_torque"] = measured_maximum(log, _per_row(log["actuation"], lambda t: np.abs(t).max(axis=1)))
    if "jacobian_condition" in log.signals:
        out["max_jacobian_condition"] = measured_maximum(log, _per_row(log["jacobian_condition"],
                                                                       lambda c: c.max(axis=1)))
    out["max_load_pose_disagreement_m"] = measured_maximum(log, _per_row(log["load_pose_disagreement"],
                                                                         lambda d: d[:, 0])) \
        if "load_pose_disagreement" in log.signals else 0.0
    out["singularity_fallback_active_fraction"] = float(np.mean(
        _per_row(log["singularity_damping"], lambda d: d.max(axis=1)) > 0)) \
        if "singularity_damping" in log.signals else 0.0
    if "actuation" in log.signals:
        out["max_torque_jump"] = _max_row_jump(log["actuation"], first_measured)
    if "parameter_estimates" in log.signals:
        estimates = log["parameter_estimates"]
        out["parameter_estimate_growth"] = _parameter_growth(estimates.times, estimates.values)
    limits = getattr(log, "effort_limits", None)
    tau = log.signals.get("actuation")
    if tau is not None and limits is not None and np.size(limits) == tau.values.shape[1]:
        # The plant clamps |τ_j| to its effort limit: a sample is saturated when any
        # commanded |τ_j| reaches its limit (to 1e-9 relative).
        threshold = np.asarray(limits, dtype=float) * (1 - 1e-9)
        at_limit = _per_row(tau, lambda t: np.abs(t) >= threshold)
        out["torque_saturation_fraction"] = float(at_limit.any(axis=1).mean())
        out["torque_saturation_fraction_per_joint"] = [float(x) for x in at_limit.mean(axis=0)]
    out.update(joint_speed_summary(log))
    if absent:
        out["absent_signals"] = absent
    return out


def _tracking_numbers(log: SimulationLog) -> dict:
    """Final, largest and RMS load position and orientation errors (from ``load_pose_error``)."""
    pose_error = log["load_pose_error"]
    ep = _per_row(pose_error, lambda e: _norm3(e[:, :3]))
    eo = _per_row(pose_error, lambda e: _norm3(e[:, 3:]))
    return {
        "final_position_error_m": float(ep[-1]),
        "max_position_error_m": measured_maximum(log, ep),
        "rms_position_error_m": float(np.sqrt(np.mean(ep**2))),
        "final_orientation_error_deg": float(np.degrees(eo[-1])),
        "max_orientation_error_deg": float(np.degrees(measured_maximum(log, eo))),
        "rms_orientation_error_deg": float(np.degrees(np.sqrt(np.mean(eo**2)))),
    }


def _relative(estimate: np.ndarray, true: np.ndarray) -> float:
    scale = float(np.linalg.norm(true))
    return float(np.linalg.norm(estimate - true)) / scale if scale > 0 else math.nan


def _estimate_numbers(log: SimulationLog) -> dict:
    """The parameter estimates' norms and errors (from ``parameter_estimates``)."""
    s_r = log.true_robot_parameters.size
    estimates = log["parameter_estimates"]
    norm_P_r = _per_row(estimates, lambda P: np.linalg.norm(P[:, :s_r], axis=1))
    norm_P_o = _per_row(estimates, lambda P: np.linalg.norm(P[:, s_r:], axis=1))
    P_first, P_last = _first_last_rows(estimates)
    true_mass = float(log.true_load_parameters[0]) if log.true_load_parameters.size else math.nan
    return {
        "robot_parameter_estimate_norm": {"initial": float(np.linalg.norm(P_first[:s_r])),
                                          "final": float(np.linalg.norm(P_last[:s_r])),
                                          "max": measured_maximum(log, norm_P_r)},
        "load_parameter_estimate_norm": {"initial": float(np.linalg.norm(P_first[s_r:])),
                                         "final": float(np.linalg.norm(P_last[s_r:])),
                                         "max": measured_maximum(log, norm_P_o)},
        "robot_parameter_relative_error": {"initial": _relative(P_first[:s_r], log.true_robot_parameters),
                                           "final": _relative(P_last[:s_r], log.true_robot_parameters)},
        "load_mass": {"true": true_mass,
                      "initial_estimate": float(P_first[s_r]) if P_first.size > s_r else math.nan,
                      "final_estimate": float(P_last[s_r]) if P_last.size > s_r else math.nan},
    }


def _max_row_jump(signal, start: int = 0) -> float:
    """max |x[k+1] − x[k]| over samples k ≥ ``start`` and columns, block by block (across block
    ends too); 0 for fewer than two such samples."""
    largest, previous = 0.0, None
    for block in _blocks_from(signal, start):
        if previous is not None:
            block = np.vstack((previous, block))
        if block.shape[0] > 1:
            largest = max(largest, float(np.abs(np.diff(block, axis=0)).max()))
        previous = block[-1:]
    return largest


def joint_speed_summary(log: SimulationLog) -> dict:
    """Peak joint speeds against the models' velocity limits (empty if the log has no limits).

    From the logged ``arm_state`` ([q; q̇], stacked): per joint ``arm/joint`` its peak
    |q̇| over the run (from its first measured sample, as every maximum of
    :func:`summarize`), its velocity limit and their ratio, and the joints whose peak
    exceeded the limit.

    Returns:
        ``{"joint_speed": {name: {"peak_abs_velocity", "velocity_limit", "ratio"}},
        "max_joint_speed_ratio": float, "max_joint_speed_ratio_joint": name,
        "joints_over_velocity_limit": [names]}`` (ratio 0 for an unlimited joint), or
        ``{}`` without ``log.velocity_limits`` and ``log.joint_names``.
    """
    limits, names = getattr(log, "velocity_limits", None), getattr(log, "joint_names", None)
    if limits is None or names is None or "arm_state" not in log.signals:
        return {}
    limits = np.asarray(limits, dtype=float)
    state = log["arm_state"]
    n = limits.size
    if state.values.shape[0] == 0 or state.values.shape[1] != 2 * n or len(names) != n:
        return {}
    names = list(names)
    blocks = [np.abs(x[:, n:]).max(axis=0) for x in _blocks_from(state, log.first_measured_sample())]
    if not blocks:
        return {}
    peak = np.max(blocks, axis=0)
    finite = np.isfinite(limits) & (limits > 0)
    ratio = np.where(finite, peak / np.where(finite, limits, 1.0), 0.0)
    worst = int(np.argmax(ratio))
    return {
        "joint_speed": {name: {"peak_abs_velocity": float(p), "velocity_limit": float(lim), "ratio": float(r)}
                        for name, p, lim, r in zip(names, peak, limits, ratio)},
        "max_joint_speed_ratio": float(ratio[worst]),
        "max_joint_speed_ratio_joint": names[worst],
        "joints_over_velocity_limit": [name for name, p, lim in zip(names, peak, limits) if p > lim],
    }


def _parameter_growth(times: np.ndarray, P: np.ndarray, t_ref: float = 10.0) -> dict:
    """Relative change of ‖P̂‖ from the reference time (10 s, or half the run if shorter) to the end
    (reads two rows of ``P``, which may be memory-mapped)."""
    t_ref = min(t_ref, 0.5 * float(times[-1]))
    j = int(np.searchsorted(times, t_ref))
    j = min(j, len(times) - 1)
    n_ref, n_end = float(np.linalg.norm(np.asarray(P[j]))), float(np.linalg.norm(np.asarray(P[-1])))
    return {"reference_time_s": float(times[j]), "norm_at_reference": n_ref, "norm_final": n_end,
            "relative_change": (n_end - n_ref) / n_ref if n_ref > 0 else math.nan}


def write_summary(log: SimulationLog, path, extra: dict | None = None) -> dict:
    """Writes :func:`summarize` (plus the entries of ``extra``, e.g. ``preflight``) as JSON to
    ``path`` (atomically: after a failure the previous file is intact) and returns it.

    Raises:
        OutputError: the file could not be written.
    """
    summary = summarize(log)
    summary.update(extra or {})
    atomic_write_text(path, json.dumps(summary, indent=2, allow_nan=True) + "\n")
    return summary


def fitted_decay_rate(times: np.ndarray, values: np.ndarray, t0: float, t1: float) -> float:
    """Rate of exponential decay of ``values`` on [t0, t1] from a least-squares fit of
    log(values) = c − rate·t (Corollary 1's envelope); NaN if too few samples."""
    m = (times >= t0) & (times <= t1) & (values > 0)
    if m.sum() < 3:
        return math.nan
    slope = np.polyfit(times[m], np.log(values[m]), 1)[0]
    return float(-slope)
