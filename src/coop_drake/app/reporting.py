"""Summary numbers and PNG plots of a :class:`coop_drake.app.simulation.SimulationLog`."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from coop_drake.app.simulation import SimulationLog


def _norm3(x: np.ndarray) -> np.ndarray:
    return np.linalg.norm(x, axis=1)


def _per_arm_norms(values: np.ndarray, part: slice) -> np.ndarray:
    """(N, 6k) wrenches -> (N, k) norms of the force (or moment) part of each arm."""
    k = values.shape[1] // 6
    return np.linalg.norm(values.reshape(-1, k, 6)[:, :, part], axis=2)


def summarize(log: SimulationLog) -> dict:
    """The run's key numbers (SI units; angles also in degrees).

    Returns:
        A JSON-serialisable dict: tracking errors (final, max, RMS), internal-force
        error, parameter estimates, null-space residual, torques, timing, and the
        peak joint speeds against the velocity limits (:func:`joint_speed_summary`).
    """
    e = log["load_pose_error"].values
    ep = _norm3(e[:, :3])
    eo = _norm3(e[:, 3:])
    ef = log["internal_force_error"].values
    P = log["parameter_estimates"].values
    s_r = log.true_robot_parameters.size
    P_r, P_o = P[:, :s_r], P[:, s_r:]
    tau = log["actuation"].values
    nsr = log["null_space_residual"].values
    cond = log["jacobian_condition"].values
    rel = lambda est, true: float(np.linalg.norm(est - true) / np.linalg.norm(true))  # noqa: E731
    empty = e.shape[0] == 0
    out = {
        "scenario": log.scenario_name,
        "status": log.status,
        "simulated_time_s": log.end_time,
        "wall_time_s": log.wall_time,
        "real_time_factor": log.real_time_factor,
        "samples": int(e.shape[0]),
    }
    if empty:
        return out
    out.update(
        {
            "final_position_error_m": float(ep[-1]),
            "max_position_error_m": float(ep.max()),
            "rms_position_error_m": float(np.sqrt(np.mean(ep**2))),
            "final_orientation_error_deg": float(np.degrees(eo[-1])),
            "max_orientation_error_deg": float(np.degrees(eo.max())),
            "rms_orientation_error_deg": float(np.degrees(np.sqrt(np.mean(eo**2)))),
            "max_internal_force_error_N": float(_per_arm_norms(ef, slice(0, 3)).max()),
            "max_internal_moment_error_Nm": float(_per_arm_norms(ef, slice(3, 6)).max()),
            "final_internal_force_error_N": float(_per_arm_norms(ef[-1:], slice(0, 3)).max()),
            "robot_parameter_estimate_norm": {"initial": float(np.linalg.norm(P_r[0])), "final": float(np.linalg.norm(P_r[-1])),
                                              "max": float(np.linalg.norm(P_r, axis=1).max())},
            "load_parameter_estimate_norm": {"initial": float(np.linalg.norm(P_o[0])), "final": float(np.linalg.norm(P_o[-1])),
                                             "max": float(np.linalg.norm(P_o, axis=1).max())},
            "robot_parameter_relative_error": {"initial": rel(P_r[0], log.true_robot_parameters),
                                               "final": rel(P_r[-1], log.true_robot_parameters)},
            "load_mass": {"true": float(log.true_load_parameters[0]), "initial_estimate": float(P_o[0, 0]),
                          "final_estimate": float(P_o[-1, 0])},
            "final_null_space_residual": [float(x) for x in nsr[-1]],
            "max_abs_torque": float(np.abs(tau).max()),
            "max_jacobian_condition": float(cond.max()),
            "max_load_pose_disagreement_m": float(log["load_pose_disagreement"].values[:, 0].max())
            if "load_pose_disagreement" in log.signals else 0.0,
            "singularity_fallback_active_fraction": float(np.mean(log["singularity_damping"].values.max(axis=1) > 0))
            if "singularity_damping" in log.signals else 0.0,
            "max_torque_jump": float(np.abs(np.diff(tau, axis=0)).max()) if tau.shape[0] > 1 else 0.0,
            "parameter_estimate_growth": _parameter_growth(log["parameter_estimates"].times, P),
        }
    )
    limits = getattr(log, "effort_limits", None)
    if limits is not None and np.size(limits) == tau.shape[1]:
        # The plant clamps |τ_j| to its effort limit: a sample is saturated when any
        # commanded |τ_j| reaches its limit (to 1e-9 relative).
        at_limit = np.abs(tau) >= np.asarray(limits, dtype=float) * (1 - 1e-9)
        out["torque_saturation_fraction"] = float(at_limit.any(axis=1).mean())
        out["torque_saturation_fraction_per_joint"] = [float(x) for x in at_limit.mean(axis=0)]
    out.update(joint_speed_summary(log))
    return out


def joint_speed_summary(log: SimulationLog) -> dict:
    """Peak joint speeds against the models' velocity limits (empty if the log has no limits).

    From the logged ``arm_state`` ([q; q̇], stacked): per joint ``arm/joint`` its peak
    |q̇| over the run, its velocity limit and their ratio, and the joints whose peak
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
    x = log["arm_state"].values
    n = limits.size
    if x.shape[0] == 0 or x.shape[1] != 2 * n or len(names) != n:
        return {}
    names = list(names)
    peak = np.abs(x[:, n:]).max(axis=0)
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
    """Relative change of ‖P̂‖ from the reference time (10 s, or half the run if shorter) to the end."""
    t_ref = min(t_ref, 0.5 * float(times[-1]))
    j = int(np.searchsorted(times, t_ref))
    j = min(j, len(times) - 1)
    n_ref, n_end = float(np.linalg.norm(P[j])), float(np.linalg.norm(P[-1]))
    return {"reference_time_s": float(times[j]), "norm_at_reference": n_ref, "norm_final": n_end,
            "relative_change": (n_end - n_ref) / n_ref if n_ref > 0 else math.nan}


def write_summary(log: SimulationLog, path) -> dict:
    """Writes :func:`summarize` as JSON to ``path`` and returns it."""
    summary = summarize(log)
    Path(path).write_text(json.dumps(summary, indent=2, allow_nan=True) + "\n")
    return summary


def write_plots(log: SimulationLog, folder, lam: float | None = None) -> list[Path]:
    """Writes the standard PNG plots into ``folder`` and returns their paths.

    Plots: tracking errors on a log scale (with the e^{−λt} envelope of
    Corollary 1 when ``lam`` is given), parameter estimates, internal forces
    against the desired ones, joint torques.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    e = log["load_pose_error"]
    if e.values.shape[0] == 0:
        return paths
    tiny = 1e-12

    fig, ax = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    ax[0].semilogy(e.times, _norm3(e.values[:, :3]) + tiny, label="‖p − p_d‖ (m)")
    ax[0].semilogy(e.times, _norm3(e.values[:, 3:]) + tiny, label="‖log(R R_dᵀ)‖ (rad)")
    ax[0].set_ylabel("load pose error")
    ax[0].legend()
    ax[0].grid(True, which="both", alpha=0.3)
    s = log["velocity_error"]
    so = log["load_velocity_error"]
    ns = np.linalg.norm(s.values, axis=1) + tiny
    ax[1].semilogy(s.times, ns, label="‖q̇ − v_r‖")
    ax[1].semilogy(so.times, np.linalg.norm(so.values, axis=1) + tiny, label="‖ẋ − v_o‖")
    if lam:  # Corollary 1: an envelope of rate λ from the peak of ‖q̇ − v_r‖
        p = int(np.argmax(ns))
        tp = s.times[p:]
        ax[1].semilogy(tp, ns[p] * np.exp(-lam * (tp - tp[0])), "k--", label=f"peak · e^(−{lam:g} (t − t_peak))")
    ax[1].set_xlabel("t (s)")
    ax[1].set_ylabel("velocity errors")
    ax[1].legend()
    ax[1].grid(True, which="both", alpha=0.3)
    fig.suptitle(f"{log.scenario_name}: tracking (eqs. 29, 36–37)")
    paths.append(folder / "tracking_error.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    P = log["parameter_estimates"]
    s_r = log.true_robot_parameters.size
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    rel = np.linalg.norm(P.values[:, :s_r] - log.true_robot_parameters, axis=1) / np.linalg.norm(log.true_robot_parameters)
    ax[0].plot(P.times, rel)
    ax[0].set_ylabel("‖P̂_r − P_r‖ / ‖P_r‖")
    ax[0].grid(True, alpha=0.3)
    ax[1].plot(P.times, P.values[:, s_r], label="m̂ (kg)")
    ax[1].axhline(log.true_load_parameters[0], color="k", ls="--", label="true mass")
    ax[1].set_ylabel("load mass")
    ax[1].set_xlabel("t (s)")
    ax[1].legend()
    ax[1].grid(True, alpha=0.3)
    fig.suptitle("parameter estimates (eqs. 46–47)")
    paths.append(folder / "parameter_estimates.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    FI = log["internal_force"]
    ef = log["internal_force_error"]
    k = FI.values.shape[1] // 6
    fig, ax = plt.subplots(k, 1, figsize=(8, 2.6 * k), sharex=True, squeeze=False)
    for i in range(k):
        for c, name in enumerate(("x", "y", "z")):
            line, = ax[i, 0].plot(FI.times, FI.values[:, 6 * i + c], label=f"F_I f{name}")
            desired = FI.values[:, 6 * i + c] - ef.values[:, 6 * i + c]
            ax[i, 0].plot(ef.times, desired, "--", color=line.get_color(), label=f"F_I,d f{name}")
        ax[i, 0].set_ylabel(f"{log.arm_names[i]} (N)")
        ax[i, 0].grid(True, alpha=0.3)
    ax[0, 0].legend(ncol=3, fontsize=8)
    ax[-1, 0].set_xlabel("t (s)")
    fig.suptitle("internal forces F_I = (I − G⁺G)F_e and desired (eq. 16)")
    paths.append(folder / "internal_forces.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    tau = log["actuation"]
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(tau.times, tau.values, lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("τ (N·m)")
    ax.grid(True, alpha=0.3)
    ax.set_title("joint torques (eq. 44)")
    paths.append(folder / "joint_torques.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def fitted_decay_rate(times: np.ndarray, values: np.ndarray, t0: float, t1: float) -> float:
    """Rate of exponential decay of ``values`` on [t0, t1] from a least-squares fit of
    log(values) = c − rate·t (Corollary 1's envelope); NaN if too few samples."""
    m = (times >= t0) & (times <= t1) & (values > 0)
    if m.sum() < 3:
        return math.nan
    slope = np.polyfit(times[m], np.log(values[m]), 1)[0]
    return float(-slope)
