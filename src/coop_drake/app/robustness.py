"""Fault study: does the closed loop stay bounded under sensor faults and model errors?

:func:`run_fault_study` runs a scenario once without faults and once per fault
of :func:`default_faults`:

* ``wrench_noise_bias`` — white noise (1 N, 0.1 N·m per component) and a bias
  ([2, 0, −2] N, [0.1, 0, 0] N·m) on the wrist sensor of arm 0;
* ``joint_velocity_noise`` — white noise of 0.02 rad/s on every measured q̇;
* ``torque_saturation`` — the effort limit of arm 0's wrist joint
  ``iiwa_joint_6`` reduced from 40 to 2.5 N·m (about 60 % of the torque that
  joint needs in the fault-free run), through a scenario copy whose arm model
  is the shipped model with that one ``<effort>`` changed, written to a
  temporary folder; the plant's actuator clamps the commanded torque;
* ``payload_plus_50pct`` — the load's mass and inertia × 1.5 at 1/3 of the run
  (the controller is not told; it re-adapts);
* ``grasp_offset_plus_20pct`` — the controller is told r_i × 1.2.

Errors are the TRUE ones, from the plant: the load pose error from the plant's
load state against the desired one (the controller's own ``load_pose_error``
is computed from the arms' kinematics and the grasp offsets it was told, so it
hides a grasp offset error), and the internal-force error e_f = F_I − F_I,d from
the true wrist wrenches and the true grasp offsets (``true_internal_force_error``).

A run is *bounded* when it completed, every error is finite, and the maxima
stay below :data:`BOUNDS`; the growth against the fault-free run is given as
ratios of RMS and max errors.
"""

from __future__ import annotations

import copy
import json
import math
import re
import tempfile
from pathlib import Path

import numpy as np

from coop_drake.app.output.figures import figure, finish_log_axes, positive_or_nan, save_figure
from coop_drake.app.output.files import atomic_write_text
from coop_drake.app.output.reporting import summarize
from coop_drake.app.simulation import SimulationLog, build_simulation, run_simulation
from coop_drake.config.fault_config import FaultConfig
from coop_drake.config.model_files import DEFAULT_SCENARIO
from coop_drake.config.scenario import Scenario, load_scenario
from coop_drake.geometry.rotation import orientation_error, quaternion_to_rotation_matrix

__all__ = ["BOUNDS", "default_faults", "true_errors", "scenario_with_effort_limit", "run_fault_study"]

#: The boundedness claim of the study: max true errors of a bounded run.
BOUNDS = {
    "position_m": 0.05,          # 5 cm (a 20 % grasp offset error alone shifts the load by 3 cm)
    "orientation_deg": 5.0,
    "internal_force_N": 50.0,    # 5× the 10 N desired squeeze
    "internal_moment_Nm": 10.0,
}

#: The wrist joint whose effort limit the saturation run reduces, and the reduced limit.
SATURATED_ARM = 0
SATURATED_JOINT = "iiwa_joint_6"
SATURATED_LIMIT = 2.5  # N·m (40 N·m in the model)


def default_faults(duration: float) -> dict[str, FaultConfig | None]:
    """The study's faults by name (``torque_saturation`` is a model change: None here)."""
    return {
        "fault_free": FaultConfig(),
        "wrench_noise_bias": FaultConfig(wrench_noise_std=[1.0, 0.1], wrench_bias=[2.0, 0.0, -2.0, 0.1, 0.0, 0.0],
                                         faulty_arms=[0], seed=1),
        "joint_velocity_noise": FaultConfig(joint_velocity_noise_std=0.02, seed=2),
        "torque_saturation": None,
        "payload_plus_50pct": FaultConfig(payload_change_time=round(duration / 3, 3), payload_mass_factor=1.5),
        "grasp_offset_plus_20pct": FaultConfig(grasp_offset_error=0.2),
    }


def scenario_with_effort_limit(scenario: Scenario, arm: int, joint: str, limit: float, folder) -> Scenario:
    """A copy of ``scenario`` whose arm ``arm`` uses its model with ``joint``'s ``<effort>`` set to ``limit``.

    The modified SDF is written into ``folder`` (the shipped iiwa14 model has no
    mesh files, so it can live anywhere). Raises ValueError if the model has no
    such joint with an ``<effort>`` element.
    """
    src = Path(scenario.arm_model_path(arm))
    text = src.read_text(encoding="utf-8")
    pattern = re.compile(r'(<joint name="' + re.escape(joint) + r'".*?<effort>)([^<]*)(</effort>)', re.S)
    new, count = pattern.subn(lambda m: f"{m.group(1)}{limit:g}{m.group(3)}", text, count=1)
    if count != 1:
        raise ValueError(f"model {src} has no joint {joint!r} with an <effort> limit")
    out = Path(folder) / f"{src.stem}_{joint}_effort_{limit:g}.sdf"
    out.write_text(new, encoding="utf-8")
    sc = copy.deepcopy(scenario)
    sc.arms[arm].model = str(out)
    return sc.validate()


def true_errors(log: SimulationLog) -> dict[str, np.ndarray]:
    """True load pose errors and internal-force errors of a run, per log sample.

    Returns:
        dict of ``times`` (N,), ``position`` (N,) m, ``orientation`` (N,) rad,
        ``internal_force`` (N,) N and ``internal_moment`` (N,) N·m (worst arm).
    """
    ls = log["load_state"].values
    ds = log["desired_load_state"].values
    N = min(ls.shape[0], ds.shape[0])
    ls, ds = ls[:N], ds[:N]
    p_err = np.linalg.norm(ls[:, 4:7] - ds[:, 0:3], axis=1)
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(ls).all(axis=1) & np.isfinite(ds).all(axis=1)
        o_err = np.full(N, np.nan)
        if finite.any():
            R = quaternion_to_rotation_matrix(ls[finite, :4], normalize=True)
            R_d = quaternion_to_rotation_matrix(ds[finite, 3:7], normalize=True)
            o_err[finite] = np.linalg.norm(orientation_error(R, R_d, validate=False), axis=1)
    name = "true_internal_force_error" if "true_internal_force_error" in log.signals else "internal_force_error"
    ef = log[name].values[:N]
    k = ef.shape[1] // 6
    ef = ef.reshape(N, k, 6)
    return {
        "times": log["load_state"].times[:N],
        "position": p_err,
        "orientation": o_err,
        "internal_force": np.linalg.norm(ef[:, :, :3], axis=2).max(axis=1) if N else np.zeros(0),
        "internal_moment": np.linalg.norm(ef[:, :, 3:], axis=2).max(axis=1) if N else np.zeros(0),
    }


def _stats(x: np.ndarray) -> dict:
    if x.size == 0:
        return {"max": math.nan, "rms": math.nan, "final": math.nan}
    return {"max": float(np.max(x)), "rms": float(np.sqrt(np.mean(x**2))), "final": float(x[-1])}


def _ratio(a: float, b: float) -> float:
    return float(a / b) if b > 0 and math.isfinite(a) and math.isfinite(b) else math.nan


def _evaluate(log: SimulationLog) -> dict:
    err = true_errors(log)
    stats = {
        "position_m": _stats(err["position"]),
        "orientation_deg": _stats(np.degrees(err["orientation"])),
        "internal_force_N": _stats(err["internal_force"]),
        "internal_moment_Nm": _stats(err["internal_moment"]),
    }
    finite = all(np.isfinite(v).all() for k, v in err.items() if k != "times")
    within = {key: bool(stats[key]["max"] < bound) for key, bound in BOUNDS.items()}
    s = summarize(log)
    return {
        "status": log.status,
        "events": list(log.events),
        "errors": stats,
        "finite": bool(finite),
        "within_bounds": within,
        "bounded": bool(log.status == "completed" and finite and all(within.values())),
        "torque_saturation_fraction": s.get("torque_saturation_fraction", math.nan),
        "max_abs_torque": s.get("max_abs_torque", math.nan),
        "max_torque_jump": s.get("max_torque_jump", math.nan),
        "final_load_mass_estimate": s.get("load_mass", {}).get("final_estimate", math.nan),
        "wall_time_s": log.wall_time,
    }


def _plot(results: dict, curves: dict, path: Path, title: str) -> None:
    fig, ax = figure(3, 1, figsize=(9, 9), sharex=True)  # no pyplot: a notebook's backend is left alone
    for name, err in curves.items():
        ax[0].semilogy(err["times"], positive_or_nan(err["position"]), label=name, lw=1)
        ax[1].semilogy(err["times"], positive_or_nan(np.degrees(err["orientation"])), lw=1)
        ax[2].plot(err["times"], err["internal_force"], lw=1)
    ax[0].axhline(BOUNDS["position_m"], color="k", ls="--", lw=0.8, label="bound")
    ax[1].axhline(BOUNDS["orientation_deg"], color="k", ls="--", lw=0.8)
    ax[2].axhline(BOUNDS["internal_force_N"], color="k", ls="--", lw=0.8)
    ax[0].set_ylabel("‖p − p_d‖ (m)")
    ax[1].set_ylabel("‖log(R R_dᵀ)‖ (deg)")
    ax[2].set_ylabel("max_i ‖f_I,i − f_I,d,i‖ (N)")
    ax[2].set_xlabel("t (s)")
    ax[0].legend(fontsize=8, ncol=2)
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    fig.suptitle(title)
    finish_log_axes(fig)  # (the bound lines drawn count: they stay in view)
    fig.tight_layout()
    save_figure(fig, path)


#: Simulated time of each run of the fault study (s), unless told otherwise.
FAULT_STUDY_DURATION = 3.0


def run_fault_study(
    scenario_name: str = DEFAULT_SCENARIO,
    duration: float | None = None,
    output=None,
    *,
    runs: list[str] | None = None,
    progress=None,
) -> dict:
    """Runs the fault-free run and one run per fault; returns (and writes) the comparison.

    Args:
        scenario_name: a shipped scenario name or a YAML path.
        duration: simulated time per run (s); default :data:`FAULT_STUDY_DURATION`.
        output: a folder; if given, writes ``fault_study.json`` and ``fault_study.png``.
        runs: names from :func:`default_faults` to run (default: all); the
            fault-free run is always included (the ratios need it).
        progress: ``progress(name)`` called before each run.

    Returns:
        ``{"scenario", "duration_s", "bounds", "runs": {name: {...}}}``; each run
        has its true-error statistics (max, RMS, final), ``bounded``, the ratios
        ``growth`` (RMS and max of each error / the fault-free run's) and the
        torque saturation fraction.
    """
    base = load_scenario(scenario_name)
    duration = FAULT_STUDY_DURATION if duration is None else duration
    faults = default_faults(duration)
    names = list(faults) if runs is None else ["fault_free"] + [r for r in runs if r != "fault_free"]
    for r in names:
        if r not in faults:
            raise ValueError(f"unknown fault run {r!r}; known: {', '.join(faults)}")
    results: dict[str, dict] = {}
    curves: dict[str, dict[str, np.ndarray]] = {}
    with tempfile.TemporaryDirectory(prefix="coop_drake_faults_") as tmp:
        for name in names:
            if progress is not None:
                progress(name)
            if name == "torque_saturation":
                sc = scenario_with_effort_limit(base, SATURATED_ARM, SATURATED_JOINT, SATURATED_LIMIT, tmp)
                sim = build_simulation(sc, faults=FaultConfig())
            else:
                sim = build_simulation(base, faults=faults[name])
            log = run_simulation(sim, duration)
            results[name] = _evaluate(log)
            curves[name] = true_errors(log)
    ref = results["fault_free"]["errors"]
    for result in results.values():
        result["growth"] = {
            key: {"rms_ratio": _ratio(result["errors"][key]["rms"], ref[key]["rms"]),
                  "max_ratio": _ratio(result["errors"][key]["max"], ref[key]["max"])}
            for key in ref
        }
    payload_change = faults["payload_plus_50pct"]
    assert payload_change is not None  # (only torque_saturation's is None)
    study = {
        "scenario": base.name,
        "duration_s": float(duration),
        "bounds": dict(BOUNDS),
        "faults": {
            "wrench_noise_bias": "arm 0 wrist sensor: noise 1 N / 0.1 N·m per component, "
                                 "bias [2, 0, -2] N, [0.1, 0, 0] N·m",
            "joint_velocity_noise": "noise 0.02 rad/s on every measured joint velocity",
            "torque_saturation": f"arm {SATURATED_ARM} {SATURATED_JOINT} effort limit 40 -> {SATURATED_LIMIT:g} N·m",
            "payload_plus_50pct": f"load mass and inertia x1.5 at t = {payload_change.payload_change_time:g} s",
            "grasp_offset_plus_20pct": "controller told r_i x 1.2",
        },
        "runs": results,
    }
    if output is not None:
        out = Path(output)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "fault_study.json", json.dumps(study, indent=2, allow_nan=True) + "\n")
        _plot(results, curves, out / "fault_study.png", f"{base.name}: true errors under faults ({duration:g} s)")
    return study
