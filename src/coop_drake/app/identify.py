"""``coop-drake identify RUN_DIR``: the load's inertial parameters P_o estimated from a log
(issue 26 item 3), with the math of :mod:`coop_drake.dynamics.load_identification`.

What a log needs:

* ``load_state`` (13): the load's quaternion, position, angular velocity and velocity
  (Drake's free-body order; the load frame's origin is its centre of mass, as the
  controller assumes). A simulation logs it; ``coop-drake control``'s log does not (the
  load's pose there is only known through the arms' kinematics), so it cannot be used yet.
* the wrench on the load, one of:

  - ``measured_wrenches`` (6k, F_e of eq. 4: what the wrist sensors measured, with any
    sensor fault) and the grasp offsets r_i (from the scenario: its arms' ``grasp_pose``
    translations), giving F_o = G F_e (eqs. 9, 13) — the default (``wrench="measured"``);
  - ``object_wrench`` (6, F_o as the run's internal-force estimator computed it; in a
    simulation from the TRUE sensor, before any fault) (``wrench="object"``).

The gravity vector is the scenario's. The scenario is ``scenario`` (a name or a path) or,
by default, the shipped scenario the log names; a log of a user's scenario needs
``scenario`` (or ``wrench="object"`` and its ``gravity``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np

from coop_drake.dynamics.load_change import MassChange, mass_change
from coop_drake.dynamics.load_identification import (
    AXIS_NAMES,
    LoadIdentification,
    growing_estimates,
    identify_load,
    is_consistent,
    principal_moments,
)
from coop_drake.dynamics.load_regressor import LOAD_PARAMETER_NAMES
from coop_drake.errors import ConfigurationError
from coop_drake.geometry.rotation import quaternion_to_rotation_matrix

__all__ = ["check_memory", "detect_change", "change_dict", "IdentifyInput", "read_identify_input",
           "object_wrench_from_sensors", "identify_log", "result_dict", "result_table", "residual_figure",
           "DEFAULT_LAMBDA"]

#: The filter bandwidth λ (1/s) unless told: a time constant of 50 ms, 10 log samples.
DEFAULT_LAMBDA = 20.0
#: The fewest samples a record needs (6 equations each, 7 + 6 unknowns).
MIN_SAMPLES = 10
UNITS = {"m": "kg", "Ixx": "kg m²", "Iyy": "kg m²", "Izz": "kg m²", "Ixy": "kg m²", "Ixz": "kg m²", "Iyz": "kg m²"}


@dataclasses.dataclass
class IdentifyInput:
    """The record :func:`identify_log` fits: times (N,), R (N, 3, 3), omega, v (N, 3), F_o (N, 6)."""

    source: str
    times: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    v: np.ndarray
    wrench: np.ndarray
    gravity: np.ndarray
    wrench_source: str
    true_parameters: np.ndarray | None
    scenario_name: str
    grasp_offsets: np.ndarray | None = None
    arm_names: tuple[str, ...] = ()
    payload_change: tuple[float, float] | None = None  # (time s, mass factor) from the log's events
    law_estimates: tuple[np.ndarray, np.ndarray] | None = None  # the adaptive law's P̂_o: (times, (M, 7))
    motion_source: str = "load_state"
    known: tuple[np.ndarray, np.ndarray] | None = None  # the tools' inertial forces in the wrench, if removed


def object_wrench_from_sensors(R: np.ndarray, r_load: np.ndarray, F_e: np.ndarray) -> np.ndarray:
    """F_o = G F_e (eqs. 9, 13) per sample: Σ_i [f_i; η_i + r_i × f_i], r_i = R r_i,load.

    Args:
        R: (N, 3, 3) load orientations; r_load: (k, 3) grasp points minus the COM, load
            frame; F_e: (N, 6k) the arms' wrenches on the load, world frame.
    """
    k = r_load.shape[0]
    F = F_e.reshape(F_e.shape[0], k, 6)
    r = np.einsum("nij,kj->nki", R, r_load)
    out = np.empty((F_e.shape[0], 6))
    out[:, :3] = F[:, :, :3].sum(axis=1)
    out[:, 3:] = (F[:, :, 3:] + np.cross(r, F[:, :, :3])).sum(axis=1)
    return out


def _scenario(name_or_path, log_scenario: str, source: str):
    from coop_drake.config.model_files import list_scenarios
    from coop_drake.config.scenario import load_scenario

    if name_or_path is None:
        if log_scenario not in list_scenarios():
            raise ConfigurationError(
                f"{source}: its scenario {log_scenario!r} is not a shipped one, so its grasp offsets and gravity "
                "are unknown: pass --scenario NAME_OR_PATH (the run's scenario file), or --wrench object with "
                "--gravity")
        name_or_path = log_scenario
    try:
        return load_scenario(name_or_path)
    except (OSError, ValueError) as e:
        raise ConfigurationError(f"--scenario {name_or_path}: {e}") from None


def _signal(log, name: str, width: int | None, source: str, what: str) -> np.ndarray:
    if name not in log.signals:
        raise ConfigurationError(f"{source}: the log has no signal {name!r} ({what}), which identify needs")
    values = np.asarray(log[name].values, dtype=float)
    if values.ndim != 2 or (width is not None and values.shape[1] != width):
        raise ConfigurationError(f"{source}: signal {name!r} has {values.shape[1:] or 'no'} columns per sample, "
                                 f"not {width}")
    return values


def read_identify_input(run_dir, *, scenario=None, wrench: str = "measured", gravity=None,
                        start: float | None = None, end: float | None = None,
                        tools_in_wrench: str = "auto") -> IdentifyInput:
    """The record of the log at ``run_dir`` (:func:`coop_drake.app.output.log.load_log`), from its
    first sample that holds a measured wrench, within [start, end] if given.

    ``tools_in_wrench``: ``"yes"`` if the wrist wrenches keep the tools' inertial forces M·A
    (:func:`~coop_drake.app.load_kinematics.tool_wrench_terms`, removed in the fit), ``"no"``,
    or ``"auto"``: yes for a hardware loop's log (``coop-drake control``'s, marked
    ``wrench_measured_at_start``: its wrench converter cannot remove them, the tools'
    accelerations are not on the wire), no for a simulation's (its sensor removes them).

    Raises:
        ConfigurationError: (the log is bad input) no log, an unreadable one, a missing or
            non-finite signal, a scenario that does not match the log, or too few samples.
    """
    from coop_drake.app.output.log import load_log

    source = str(run_dir)
    try:
        log = load_log(run_dir)  # anything but a log is a LogError (a ConfigurationError) naming the file
    except FileNotFoundError as e:
        raise ConfigurationError(str(e)) from None
    motion_source = "load_state"
    if "load_state" not in log.signals and "arm_state" in log.signals:
        sc_motion = _scenario(scenario, log.scenario_name, source)
        from coop_drake.app.load_kinematics import load_state_from_arm_state

        arm_state = _signal(log, "arm_state", None, source, "the arms' joint positions and velocities")
        bad = ~np.all(np.isfinite(arm_state), axis=1)
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            raise ConfigurationError(f"{source}: signal 'arm_state' is not finite at "
                                     f"t = {log['arm_state'].times[j]:.4f} s")
        try:
            state = load_state_from_arm_state(sc_motion, arm_state)
        except ValueError as e:
            raise ConfigurationError(f"{source}: signal {e} (scenario {sc_motion.name!r})") from None
        times = np.asarray(log["arm_state"].times, dtype=float)
        motion_source = "arm_state (the arms' forward kinematics)"
    else:
        if "load_state" not in log.signals:
            raise ConfigurationError(f"{source}: the log has no signal 'load_state' (the load's quaternion, position "
                                     "and twist) nor 'arm_state' (the arms' joints, which give it), which identify "
                                     "needs")
        state = _signal(log, "load_state", 13, source, "the load's quaternion, position and twist")
        times = np.asarray(log["load_state"].times, dtype=float)
    if wrench == "measured":
        F_e = _signal(log, "measured_wrenches", None, source, "the wrist sensors' wrenches F_e")
        sc = _scenario(scenario, log.scenario_name, source)
        if F_e.shape[1] != 6 * sc.num_arms:
            raise ConfigurationError(f"{source}: signal 'measured_wrenches' has {F_e.shape[1]} columns, but scenario "
                                     f"{sc.name!r} has {sc.num_arms} arms (6 each): pass the run's --scenario")
        r_load = np.array([a.grasp_pose.xyz for a in sc.arms], dtype=float)
        g = np.asarray(sc.gravity if gravity is None else gravity, dtype=float)
    elif wrench == "object":
        F_e = _signal(log, "object_wrench", 6, source, "the net wrench on the load, F_o = G F_e")
        r_load, sc = None, None
        g = np.asarray(_scenario(scenario, log.scenario_name, source).gravity if gravity is None else gravity,
                       dtype=float)
    else:
        raise ConfigurationError(f"--wrench must be 'measured' or 'object', got {wrench!r}")
    first = log.first_measured_sample()
    keep = np.arange(times.size) >= first
    if start is not None:
        keep &= times >= start
    if end is not None:
        keep &= times <= end
    idx = np.flatnonzero(keep)
    window = "" if start is None and end is None else f" in [{start if start is not None else '-inf'}, " \
                                                       f"{end if end is not None else 'inf'}] s"
    if idx.size < MIN_SAMPLES:
        raise ConfigurationError(f"{source}: {idx.size} samples with a measured wrench{window}, fewer than the "
                                 f"{MIN_SAMPLES} identify needs")
    times, state, F_e = times[idx], state[idx], F_e[idx]
    checks = ((("load_state", state),) if motion_source == "load_state" else ()) + (
        ("measured_wrenches" if wrench == "measured" else "object_wrench", F_e),)
    for name, values in checks:
        bad = ~np.all(np.isfinite(values), axis=1)
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            col = int(np.flatnonzero(~np.isfinite(values[j]))[0])
            label = log[name].labels[col] if col < len(log[name].labels) else str(col)
            raise ConfigurationError(f"{source}: signal {name!r} is not finite at t = {times[j]:.4f} s "
                                     f"(component {label}: {values[j, col]})")
    if np.any(np.diff(times) <= 0):
        j = int(np.flatnonzero(np.diff(times) <= 0)[0])
        raise ConfigurationError(f"{source}: the sample times do not increase at t = {times[j]:.4f} s")
    norms = np.linalg.norm(state[:, :4], axis=1)
    if np.any(norms < 1e-6):
        j = int(np.flatnonzero(norms < 1e-6)[0])
        raise ConfigurationError(f"{source}: signal 'load_state' has a zero quaternion at t = {times[j]:.4f} s")
    R = quaternion_to_rotation_matrix(state[:, :4], normalize=True)
    if tools_in_wrench not in ("auto", "yes", "no"):
        raise ConfigurationError(f"--tools-in-wrench must be auto, yes or no, got {tools_in_wrench!r}")
    known = None
    if tools_in_wrench == "yes" or (tools_in_wrench == "auto" and log.wrench_measured_at_start):
        from coop_drake.app.load_kinematics import tool_inertias, tool_wrench_terms

        known = tool_wrench_terms(R, state[:, 7:10], state[:, 10:13],
                                  *tool_inertias(_scenario(scenario, log.scenario_name, source)))
    F_o = F_e if r_load is None else object_wrench_from_sensors(R, r_load, F_e)
    true = np.asarray(log.true_load_parameters, dtype=float)
    return IdentifyInput(source=source, times=times, R=R, omega=state[:, 7:10], v=state[:, 10:13], wrench=F_o,
                         gravity=g, wrench_source="measured_wrenches" if r_load is not None else "object_wrench",
                         true_parameters=true if true.shape == (7,) and np.all(np.isfinite(true)) else None,
                         scenario_name=log.scenario_name, grasp_offsets=r_load, payload_change=_payload_event(log),
                         arm_names=tuple(a.name for a in sc.arms) if r_load is not None else (),
                         law_estimates=_law_estimates(log), motion_source=motion_source, known=known)


def _law_estimates(log) -> tuple[np.ndarray, np.ndarray] | None:
    """The adaptive law's load estimate P̂_o over time (the last 7 columns of
    ``parameter_estimates``, after the s_r of P̂_r), thinned to ≤ 2000 samples; None if absent."""
    if "parameter_estimates" not in log.signals:
        return None
    s_r = int(np.asarray(log.true_robot_parameters).size)
    signal = log["parameter_estimates"]
    if signal.values.ndim != 2 or signal.values.shape[1] != s_r + len(LOAD_PARAMETER_NAMES):
        return None
    stride = max(1, signal.values.shape[0] // 2000)
    values = np.asarray(signal.values[::stride, s_r:], dtype=float)
    return np.asarray(signal.times[::stride], dtype=float), values


def arm_bias_regressor(R: np.ndarray, r_load: np.ndarray) -> np.ndarray:
    """(N, 6, 6k): each arm's constant sensor bias b_i (world frame, as the faults add it)
    reaches F_o = G F_e as T_i(R) b_i = [b_f,i; b_η,i + (R r_i) × b_f,i] (eq. 9)."""
    k = r_load.shape[0]
    r = np.einsum("nij,kj->nki", R, r_load)
    C = np.zeros((R.shape[0], 6, 6 * k))
    for i in range(k):
        C[:, :, 6 * i: 6 * i + 6] = np.eye(6)
        x, y, z = r[:, i, 0], r[:, i, 1], r[:, i, 2]
        block = C[:, 3:, 6 * i: 6 * i + 3]  # [r]x: r × f
        block[:, 0, 1], block[:, 0, 2] = -z, y
        block[:, 1, 0], block[:, 1, 2] = z, -x
        block[:, 2, 0], block[:, 2, 1] = -y, x
    return C


_PAYLOAD_EVENT = re.compile(r"t = (?P<t>[-+\d.eE]+) s: payload mass x(?P<f>[-+\d.eE]+)")


def _payload_event(log) -> tuple[float, float] | None:
    """(time, factor) of a payload change the log's events record (a simulation's fault), else None."""
    for event in log.events:
        match = _PAYLOAD_EVENT.match(event)
        if match:
            return float(match["t"]), float(match["f"])
    return None


def _bias_args(data: IdentifyInput, bias: bool) -> dict:
    if not bias:
        return {}
    if data.grasp_offsets is None:
        return {"bias": True}
    return {"bias": arm_bias_regressor(data.R, data.grasp_offsets),
            "bias_names": tuple(f"{arm}/{a}" for arm in data.arm_names for a in AXIS_NAMES)}


def detect_change(data: IdentifyInput, *, lam: float = DEFAULT_LAMBDA, bias: bool = False) -> MassChange:
    """:func:`~coop_drake.dynamics.load_change.mass_change` on a log's record (the
    settle time against the true new mass when the log records its payload change)."""
    reference = None
    if data.payload_change is not None and data.true_parameters is not None:
        reference = float(data.true_parameters[0] * data.payload_change[1])
    return mass_change(data.times, data.R, data.omega, data.v, data.wrench, data.gravity, lam, reference=reference,
                       known=data.known, **_bias_args(data, bias))


#: Arrays of the record's size (N × 6 × p floats) the fit holds at its peak (Φ, its filtered
#: copy, W, the weighted and the scaled regressor, the SVD's U, the bias regressor and its
#: filtered copy: counted in load_identification, rounded up).
PEAK_COPIES = 10


def check_memory(data: IdentifyInput, *, bias: bool = False) -> None:
    """Refuses a record whose fit would not fit in the memory available, naming its size and
    what to do (a shorter window with --start/--end).

    Raises:
        ConfigurationError: the estimate exceeds the memory available.
    """
    from coop_drake.app.output.files import available_memory_bytes

    p = len(LOAD_PARAMETER_NAMES) + (6 * max(len(data.arm_names), 1) if bias else 0)
    needed = PEAK_COPIES * data.times.size * 6 * p * 8
    available = available_memory_bytes()
    if available is not None and needed > available:
        raise ConfigurationError(
            f"{data.source}: fitting its {data.times.size} samples would need about {needed / 2**30:.3g} GiB, more "
            f"than the {available / 2**30:.3g} GiB available; fit a time window (--start S --end S)")


def identify_log(data: IdentifyInput, *, lam: float = DEFAULT_LAMBDA, bias: bool = False) -> LoadIdentification:
    """:func:`~coop_drake.dynamics.load_identification.identify_load` on a log's record; with
    ``bias``, a constant bias per wrist sensor (from ``measured_wrenches``) or a constant
    offset of F_o (from ``object_wrench``)."""
    return identify_load(data.times, data.R, data.omega, data.v, data.wrench, data.gravity, lam,
                         known=data.known, **_bias_args(data, bias))


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def change_dict(data: IdentifyInput, change: MassChange) -> dict:
    """The ``change`` entry of ``identify --change --json``."""
    def segment(r: LoadIdentification) -> dict:
        return {"mass": float(r.estimate[0]), "mass_standard_error": _finite_or_none(r.standard_errors[0]),
                "parameters": dict(zip(LOAD_PARAMETER_NAMES, r.estimate.tolist(), strict=True)),
                "principal_moments": principal_moments(r.estimate).tolist(),
                "physically_consistent": is_consistent(r.estimate)}

    out = {"detected": change.detected, "time_s": change.time, "separation_standard_errors": change.separation,
           "before": segment(change.before), "after": segment(change.after),
           "settle_time_s": _finite_or_none(change.settle_time),
           "settle_reference": "the log's true new mass" if data.payload_change and data.true_parameters is not None
           else "the after segment's estimate"}
    if data.payload_change is not None and data.true_parameters is not None:
        t_true, factor = data.payload_change
        new = data.true_parameters * np.r_[factor, np.full(6, factor)]  # mass and inertia scaled alike
        out["true"] = {"time_s": t_true, "mass_factor": factor, "mass_after": float(new[0]),
                       "mass_after_relative_error": float(change.after.estimate[0] / new[0] - 1.0),
                       "principal_moments_after_relative_error":
                           (principal_moments(change.after.estimate) / principal_moments(new) - 1.0).tolist(),
                       "time_to_within_5_percent_s": _finite_or_none(change.time + change.settle_time - t_true)}
    return out


def result_dict(data: IdentifyInput, result: LoadIdentification, *, lam: float, plot: str | None,
                change: MassChange | None = None) -> dict:
    """The JSON object of ``identify --json``."""
    params = {}
    for i, name in enumerate(LOAD_PARAMETER_NAMES):
        entry = {"estimate": float(result.estimate[i]), "least_squares": float(result.least_squares[i]),
                 "standard_error": _finite_or_none(result.standard_errors[i]), "unit": UNITS[name]}
        if data.true_parameters is not None:
            entry["true"] = float(data.true_parameters[i])
        params[name] = entry
    out = {
        "source": data.source, "scenario": data.scenario_name, "wrench": data.wrench_source,
        "motion": data.motion_source, "tools_inertia_removed": data.known is not None,
        "samples": int(data.times.size), "time_span_s": [float(data.times[0]), float(data.times[-1])],
        "gravity": data.gravity.tolist(), "filter_lambda_per_s": lam, "parameters": params,
        "principal_moments": principal_moments(result.estimate).tolist(),
        "physically_consistent": is_consistent(result.estimate), "projected": result.projected,
        "condition_number": _finite_or_none(result.condition_number),
        "singular_values_over_max": result.singular_values.tolist(),
        "not_excited": [{"combination": w["combination"], "relative_singular_value": w["relative_singular_value"]}
                        for w in result.weak],
        "residual_rms": dict(zip(AXIS_NAMES, result.noise_std.tolist(), strict=True)),
        "residual_plot": plot,
    }
    if change is not None:
        out["change"] = change_dict(data, change)
    if result.bias is not None and result.bias_standard_errors is not None:
        out["bias"] = {a: {"estimate": float(b), "standard_error": _finite_or_none(s)} for a, b, s in
                       zip(result.names[len(LOAD_PARAMETER_NAMES):], result.bias, result.bias_standard_errors,
                           strict=True)}
        out["bias_not_identifiable"] = [w["combination"] for w in result.bias_unidentified]
    if data.true_parameters is not None:
        t = data.true_parameters
        out["errors_against_log_truth"] = {
            "mass_relative": float(result.estimate[0] / t[0] - 1.0),
            "principal_moments_relative": (principal_moments(result.estimate) / principal_moments(t) - 1.0).tolist(),
        }
    return out


def result_table(d: dict) -> str:
    """The human-readable table ``identify`` prints (from :func:`result_dict`)."""
    lines = [f"{d['source']}: {d['samples']} samples, t = {d['time_span_s'][0]:.3f} .. {d['time_span_s'][1]:.3f} s, "
             f"wrench from {d['wrench']}, gravity {d['gravity']}, filter λ = {d['filter_lambda_per_s']:g} 1/s"]
    if d["motion"] != "load_state":
        lines.append(f"the load's motion from {d['motion']}")
    if d["tools_inertia_removed"]:
        lines.append("the tools' inertial forces, which these wrist wrenches keep, removed (the tools' mass and "
                     "inertia from the models)")
    has_true = any("true" in p for p in d["parameters"].values())
    head = f"{'parameter':<14}{'estimate':>14}{'std. error':>13}{'LS (raw)':>14}"
    head += f"{'true':>14}" if has_true else ""
    lines += [head, "-" * len(head)]
    for name, p in d["parameters"].items():
        se = "inf" if p["standard_error"] is None else f"{p['standard_error']:.3g}"
        row = f"{name + ' (' + p['unit'] + ')':<14}{p['estimate']:>14.6g}{se:>13}{p['least_squares']:>14.6g}"
        if has_true:
            row += f"{p['true']:>14.6g}"
        lines.append(row)
    if "bias" in d:
        lines.append("bias: " + ", ".join(f"{a} {b['estimate']:.3g}" + ("" if b["standard_error"] is None else
                                                                       f" ± {b['standard_error']:.2g}")
                                          for a, b in d["bias"].items()))
        if d["bias_not_identifiable"]:
            lines.append(f"  ({len(d['bias_not_identifiable'])} combinations of the bias alone do not reach F_o "
                         "or are not excited; shown as the minimum-norm solution)")
    lines.append("principal moments (kg m²): " + ", ".join(f"{x:.6g}" for x in d["principal_moments"]))
    lines.append(f"physically consistent: {'yes' if d['physically_consistent'] else 'no'}"
                 + (" (the LS estimate was not: projected in the LS metric)" if d["projected"] else ""))
    cond = "inf" if d["condition_number"] is None else f"{d['condition_number']:.3g}"
    lines.append(f"condition number of the weighted regressor (columns scaled): {cond}")
    if d["not_excited"]:
        lines += ["not excited by the motion (σ/σ_max):"] + [
            f"  {w['combination']}  ({w['relative_singular_value']:.2e})" for w in d["not_excited"]]
    else:
        lines.append("every parameter combination excited (σ/σ_max ≥ 1e-2)")
    lines.append("residual rms per axis: " + ", ".join(f"{a} {v:.3g}" for a, v in d["residual_rms"].items()))
    if "errors_against_log_truth" in d:
        e = d["errors_against_log_truth"]
        lines.append(f"against the log's true load: mass {100 * e['mass_relative']:+.3f} %, principal moments "
                     + ", ".join(f"{100 * x:+.3f} %" for x in e["principal_moments_relative"]))
    if "change" in d:
        c = d["change"]
        verdict = "detected" if c["detected"] else "none significant (best split"
        lines.append(f"payload change: {verdict} at t = {c['time_s']:.3f} s{'' if c['detected'] else ')'}: mass "
                     f"{c['before']['mass']:.4g} -> {c['after']['mass']:.4g} kg "
                     f"({c['separation_standard_errors']:.3g} standard errors apart)")
        if c["detected"]:
            settle = "never" if c["settle_time_s"] is None else f"{c['settle_time_s']:.3f} s after the split"
            lines.append(f"  the new mass re-identified within 5 % of {c['settle_reference']}: {settle}")
            lines.append("  after it: " + ", ".join(f"{k} {v:.4g}" for k, v in c["after"]["parameters"].items()))
        if "true" in c:
            tr = c["true"]
            within = tr["time_to_within_5_percent_s"]
            lines.append(f"  the log's change: t = {tr['time_s']:g} s, x{tr['mass_factor']:g} -> "
                         f"{tr['mass_after']:.4g} kg; after-segment mass "
                         f"{100 * tr['mass_after_relative_error']:+.3f} %; within 5 % "
                         + ("never" if within is None else f"{within:.3f} s after the change"))
    if d["residual_plot"]:
        lines.append(f"residual plot: {d['residual_plot']}")
    return "\n".join(lines)


def residual_figure(data: IdentifyInput, result: LoadIdentification, path, *, lam: float = DEFAULT_LAMBDA,
                    bias: bool = False, points: int = 24) -> Path:
    """Writes the residual plot: per axis, the filtered wrench H F_o and the fit W P̂ (top), the
    residual (middle), and (bottom) the batch estimate of the record up to t
    (:func:`~coop_drake.dynamics.load_identification.growing_estimates`, at ``points`` times)
    beside the adaptive law's logged P̂_o and the log's truth, when it has them: the mass
    (left) and the principal moments' relative errors (right; against the final batch
    estimate when the log has no truth)."""
    from coop_drake.app.output.figures import figure, save_figure

    fig, ax = figure(3, 2, figsize=(11, 9.0))
    t = data.times
    fit = result.filtered_wrench - result.residuals
    for col, (rows, unit) in enumerate(((slice(0, 3), "N"), (slice(3, 6), "N·m"))):
        for j in range(rows.start, rows.stop):
            line, = ax[0, col].plot(t, result.filtered_wrench[:, j], lw=1.0, label=f"H F_o {AXIS_NAMES[j]}")
            ax[0, col].plot(t, fit[:, j], "--", lw=1.0, color=line.get_color(), label=f"W P̂ {AXIS_NAMES[j]}")
            ax[1, col].plot(t, result.residuals[:, j], lw=0.8, color=line.get_color(),
                            label=f"{AXIS_NAMES[j]} (rms {result.noise_std[j]:.3g})")
        ax[0, col].set_title(f"filtered {'force' if col == 0 else 'torque'} on the load and its fit ({unit})")
        ax[1, col].set_title(f"residual H F_o − W P̂ ({unit})")
    at = t[0] + (t[-1] - t[0]) * np.arange(1, points + 1) / points
    grow, _ = growing_estimates(t, data.R, data.omega, data.v, data.wrench, data.gravity, lam, result.noise_std, at,
                                known=data.known, **_bias_args(data, bias))
    truth = data.true_parameters
    reference = truth if truth is not None else result.estimate
    ref_moments = principal_moments(reference)
    ax[2, 0].plot(at, grow[:, 0], "o-", ms=3, color="C0", label="batch LS of the record up to t (consistent)")
    rel = np.full((at.size, 3), np.nan)
    for j in range(at.size):
        if np.all(np.isfinite(grow[j])):
            rel[j] = principal_moments(grow[j]) / ref_moments - 1.0
    for i in range(3):
        ax[2, 1].plot(at, 100 * rel[:, i], "o-", ms=3, color=f"C{i}", label=f"batch, moment {i + 1}")
    if data.law_estimates is not None:
        lt, lp = data.law_estimates
        ax[2, 0].plot(lt, lp[:, 0], color="C3", lw=1.0, label="the adaptive law's P̂_o (logged)")
        law_rel = np.array([principal_moments(p) / ref_moments - 1.0 for p in lp])
        for i in range(3):
            ax[2, 1].plot(lt, 100 * law_rel[:, i], color=f"C{i}", lw=0.8, ls=":",
                          label=f"adaptive law, moment {i + 1}")
    if truth is not None:
        ax[2, 0].axhline(truth[0], color="k", ls="--", lw=0.8, label="true (the log's)")
    ax[2, 0].set_title("load mass estimate (kg)")
    ax[2, 1].set_title("principal moments, error (%) against " + ("the truth" if truth is not None
                                                                  else "the final batch estimate"))
    ax[2, 1].set_ylim(-100, 100)
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, ncol=2)
    ax[2, 0].legend(fontsize=7, loc="center right")
    for a in ax[2]:
        a.set_xlabel("t (s)")
    fig.suptitle(f"{data.scenario_name}: load identification (m = {result.estimate[0]:.4g} kg)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def _json_safe(x):
    """``x`` with every non-finite float replaced by None (JSON has no inf or NaN)."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def dumps(d: dict) -> str:
    """One JSON object on one line (a non-finite number as null)."""
    return json.dumps(_json_safe(d), allow_nan=False)
