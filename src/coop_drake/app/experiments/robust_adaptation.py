"""Experiment ``robust_adaptation``: the paper's update laws against the modifications
the paper does not have (σ-modification, dead zone on ρ, projection), under faults.

One scenario (default ``two_iiwa_box``, its own trajectory: a move, then a hold) runs
for ``duration`` (default 60 s) with the fault kinds of :mod:`coop_drake.config.fault_config`
at once: white noise on every measured q̇, a constant bias on arm 0's wrist sensor and
a load mass change (× ``mass_factor`` at ``change_time``; the controller is not told).
The same run is repeated per variant of ``controller.robust_adaptation``
(:data:`VARIANTS`; docs/design.md, "Robust adaptation (beyond the paper)").

Measured per variant, from the log (one sample per 5 ms):

* parameter drift ‖P̂(t) − P̂(0)‖ and the distance ‖P̂(t) − P‖ to the true values
  (P the TRUE parameters, the load's after the change), raw entries (kg, kg·m, kg·m²);
* tracking: RMS of the TRUE load position error over the run and during the hold
  (from 1 s after the move), its largest value before and after the payload change, its
  value at the end, the final orientation error; the RMS internal-force error in the hold;
* the fraction of logged samples whose estimates are all physical (every arm body
  and the load a rigid body, :mod:`coop_drake.dynamics.inertial_parameters`; armatures
  and frictions ≥ 0), the first time one is not, and the smallest
  λ_min(J̃) over bodies and samples (pseudo-inertia relative to the initial estimate,
  :mod:`coop_drake.law.adaptation_modifications`; ≤ 0: not physical).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from coop_drake.app.experiments.common import (
    ExperimentError,
    markdown_table,
    modified_config,
    save_experiment_figure,
    write_json,
)
from coop_drake.app.output.figures import figure, positive_or_nan
from coop_drake.app.output.reporting import measured_maximum
from coop_drake.app.robustness import true_errors
from coop_drake.app.simulation import build_simulation, run_simulation
from coop_drake.config.fault_config import FaultConfig
from coop_drake.config.model_files import DEFAULT_SCENARIO
from coop_drake.dynamics.inertial_parameters import load_parameter_violation, robot_parameter_violations
from coop_drake.law.adaptation_modifications import AdaptationModifications, AdaptationModifier

DEFAULT_DURATION = 60.0
#: q̇ noise (rad/s) and wrist-sensor bias [f (N); η (N·m)] on arm 0: the fault study's values.
JOINT_VELOCITY_NOISE = 0.02
WRENCH_BIAS = [2.0, 0.0, -2.0, 0.1, 0.0, 0.0]
MASS_FACTOR = 1.5
#: The settings compared (``controller.robust_adaptation`` fields). The dead zone is set
#: above the noise's ‖ρ‖ once w_t is capped (w_max ≈ 33, 0.02 rad/s on 14 joints:
#: ‖ρ‖ ≈ 2.5); σ = 0.5 leaks the masses back to P̂(0) in 4 s, the first moments in 40 s
#: and the inertias in 400 s (σΓ⁻¹ with Γ⁻¹ = [0.5, 0.05, 0.005]).
VARIANTS: dict[str, dict[str, bool | float]] = {  # name -> the robust_adaptation settings
    "plain": {},
    "projection": {"projection": True},
    "sigma": {"sigma": 0.5},
    "dead_zone": {"dead_zone": 3.0, "dead_zone_width": 1.0},
    "all_three": {"projection": True, "sigma": 0.5, "dead_zone": 3.0, "dead_zone_width": 1.0},
    # The continuous-time projection alone: a step bound 10⁶ × below the real 1 ms step, so the
    # step guard never acts (shows why it is needed under explicit Euler).
    "projection_without_step_guard": {"projection": True, "projection_step": 1e-9},
}

__all__ = ["VARIANTS", "estimates_physical", "relative_pseudo_inertia_margins", "run"]


def estimates_physical(sim, P: np.ndarray) -> np.ndarray:
    """(N,) True where the logged [P̂_r; P̂_o] row is a set of rigid bodies: every arm body
    (an all-zero body where the model's is massless), the load, and every armature and
    friction ≥ 0."""
    chains = sim.controller.arm_set.chains
    s_r = sim.controller.num_robot_parameters
    ok = np.ones(P.shape[0], dtype=bool)
    for n, row in enumerate(P):
        start = 0
        for chain in chains:
            size, bodies = chain.parameter_layout.size, 10 * chain.b
            if robot_parameter_violations(row[start:start + bodies], massless=~np.any(chain.inertia, axis=1)) \
                    or np.any(row[start + bodies:start + size] < 0.0):
                ok[n] = False
                break
            start += size
        if ok[n] and load_parameter_violation(row[s_r:]):
            ok[n] = False
    return ok


def relative_pseudo_inertia_margins(sim, P: np.ndarray) -> np.ndarray:
    """(N,) the smallest λ_min(L₀⁻¹J(π̂)L₀⁻ᵀ) over the bodies and the load of each logged
    row (1 at P̂(0); ≤ 0: not physical), as the projection measures it."""
    ctl = sim.controller
    x0 = ctl.estimator_state(ctl.CreateDefaultContext())
    s_r = ctl.num_robot_parameters
    meter = AdaptationModifier(AdaptationModifications.build(projection=True, projection_step=1.0),
                               ctl.gains.adaptation_r, ctl.gains.adaptation_o, x0[:s_r], x0[s_r:s_r + 7],
                               ctl.arm_set.parameter_layout)
    return np.array([meter.estimate_margins(row)["groups"].min() for row in P])


def _variant_config(base, settings: dict):
    return modified_config(base, **{f"robust_adaptation__{key}": value for key, value in settings.items()})


def _run_variant(sc, name: str, settings: dict, duration: float, faults: FaultConfig, change_time: float,
                 hold_start: float) -> tuple[dict, dict]:
    cfg = _variant_config(sc.controller, settings)
    sim = build_simulation(sc, controller_config=cfg, faults=dataclasses.replace(faults))
    log = run_simulation(sim, duration)
    P = log["parameter_estimates"]
    s_r = log.true_robot_parameters.size
    true = np.concatenate((log.true_robot_parameters, log.true_load_parameters))
    true_after = true.copy()
    true_after[s_r] *= faults.payload_mass_factor
    true_after[s_r + 1:] *= faults.payload_mass_factor  # the change scales the unit inertia's mass too
    true_t = np.where((P.times >= change_time)[:, None], true_after, true)
    drift = np.linalg.norm(P.values - P.values[0], axis=1)
    distance = np.linalg.norm(P.values - true_t, axis=1)
    physical = estimates_physical(sim, P.values)
    margin = relative_pseudo_inertia_margins(sim, P.values)
    err = true_errors(log)
    t, ep = err["times"], err["position"]
    hold = t >= hold_start
    after = t >= change_time
    row = {
        "variant": name, "settings": settings, "status": log.status, "simulated_s": float(t[-1]) if t.size else 0.0,
        "physical_percent": 100.0 * float(physical.mean()),
        "first_nonphysical_s": float(P.times[~physical][0]) if not physical.all() else None,
        "min_relative_pseudo_inertia": float(margin.min()),
        "final_drift": float(drift[-1]), "max_drift": float(drift.max()),
        "final_distance_to_true": float(distance[-1]), "initial_distance_to_true": float(distance[0]),
        "load_mass_estimate_final_kg": float(P.values[-1, s_r]), "load_mass_true_final_kg": float(true_t[-1, s_r]),
        "rms_position_error_mm": float(1e3 * np.sqrt(np.mean(ep ** 2))),
        "max_position_error_before_change_mm": 1e3 * measured_maximum(log, np.where(after, -np.inf, ep)),
        "hold_rms_position_error_mm": float(1e3 * np.sqrt(np.mean(ep[hold] ** 2))) if hold.any() else None,
        "final_position_error_mm": float(1e3 * ep[-1]),
        "max_position_error_after_change_mm": float(1e3 * ep[after].max()) if after.any() else None,
        "final_orientation_error_deg": float(np.degrees(err["orientation"][-1])),
        "hold_rms_internal_force_error_N": float(np.sqrt(np.mean(err["internal_force"][hold] ** 2)))
        if hold.any() else None,
    }
    every = max(1, P.times.size // 2000)
    curves = {"t": P.times[::every], "drift": drift[::every], "margin": margin[::every],
              "t_err": t[::every], "position_error": ep[::every]}
    return row, curves


def run(output, *, duration: float | None = None, scenario: str | None = None, variants=None,
        joint_velocity_noise: float = JOINT_VELOCITY_NOISE, change_time: float | None = None,
        mass_factor: float = MASS_FACTOR, seed: int = 0) -> dict:
    """Runs each variant under the same faults; writes ``results.json`` and ``robust_adaptation.png``.

    Args:
        output: output folder.
        duration: simulated time of each run (s), default 60 s.
        scenario: scenario name or path (default ``two_iiwa_box``).
        variants: names from :data:`VARIANTS` (default all, in its order).
        joint_velocity_noise: standard deviation of the q̇ noise (rad/s).
        change_time: when the load mass changes (s); default half the duration.
        mass_factor: the mass factor (> 0).
        seed: the noise seed.

    Raises:
        ExperimentError: an unknown variant, or a change time outside the run.
    """
    from coop_drake.config.scenario import load_scenario

    folder = Path(output)
    folder.mkdir(parents=True, exist_ok=True)
    T = DEFAULT_DURATION if duration is None else float(duration)
    names = list(VARIANTS) if variants is None else list(variants)
    unknown = [v for v in names if v not in VARIANTS]
    if unknown or not names:
        raise ExperimentError(f"unknown variant(s) {unknown or names}; choose from {', '.join(VARIANTS)}")
    tc = 0.5 * T if change_time is None else float(change_time)
    if not 0 < tc < T:
        raise ExperimentError(f"change_time must lie in (0, duration = {T:g}) s, got {tc}")
    sc = load_scenario(scenario or DEFAULT_SCENARIO)
    faults = FaultConfig(joint_velocity_noise_std=float(joint_velocity_noise), wrench_bias=list(WRENCH_BIAS),
                         faulty_arms=[0], payload_change_time=tc, payload_mass_factor=float(mass_factor),
                         seed=int(seed)).validate(sc.num_arms)
    move = getattr(sc.trajectory, "move_time", 0.0) + getattr(sc.trajectory, "start_delay", 0.0)
    hold_start = min(move + 1.0, 0.5 * tc)
    rows, curves = [], {}
    for name in names:
        row, curve = _run_variant(sc, name, VARIANTS[name], T, faults, tc, hold_start)
        rows.append(row)
        curves[name] = curve
    columns = [("variant", "variant"), ("physical_percent", "physical samples (%)"),
               ("min_relative_pseudo_inertia", "min λ_min(J̃)"), ("final_drift", "‖P̂(T) − P̂(0)‖"),
               ("final_distance_to_true", "‖P̂(T) − P‖"), ("load_mass_estimate_final_kg", "m̂_load(T) (kg)"),
               ("rms_position_error_mm", "RMS ‖e_p‖ (mm)"),
               ("max_position_error_before_change_mm", "max ‖e_p‖ before change (mm)"),
               ("hold_rms_position_error_mm", "hold RMS ‖e_p‖ (mm)"), ("final_position_error_mm", "final ‖e_p‖ (mm)"),
               ("max_position_error_after_change_mm", "max ‖e_p‖ after change (mm)"),
               ("hold_rms_internal_force_error_N", "hold RMS ‖e_f‖ (N)")]
    results = {
        "experiment": "robust_adaptation", "scenario": sc.name, "duration_s": T, "change_time_s": tc,
        "hold_start_s": hold_start,
        "faults": {"joint_velocity_noise_std": joint_velocity_noise, "wrench_bias_arm0": WRENCH_BIAS,
                   "payload_mass_factor": mass_factor, "seed": seed},
        "load_mass_true_kg": {"before": rows[0]["load_mass_true_final_kg"] / mass_factor,
                              "after": rows[0]["load_mass_true_final_kg"]},
        "variants": rows, "table_markdown": markdown_table(rows, columns),
    }
    fig, ax = figure(3, 1, figsize=(8, 8), sharex=True)
    for name, c in curves.items():
        ax[0].semilogy(c["t_err"], positive_or_nan(1e3 * c["position_error"]), lw=0.8, label=name)
        ax[1].plot(c["t"], c["drift"], lw=0.8, label=name)
        ax[2].plot(c["t"], c["margin"], lw=0.8, label=name)
    ax[0].set_ylabel("true ‖e_p‖ (mm)")
    ax[1].set_ylabel("‖P̂(t) − P̂(0)‖")
    ax[2].set_ylabel("min λ_min(J̃)")
    ax[2].set_yscale("symlog", linthresh=0.05)
    ax[2].axhline(0.0, color="k", lw=0.8, ls="--", label="physical boundary")
    ax[2].set_xlabel("t (s)")
    for a in ax:
        a.axvline(tc, color="r", ls=":", lw=0.8)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7, ncol=3)
    fig.suptitle(f"{sc.name}: q̇ noise {joint_velocity_noise:g} rad/s, F/T bias, load mass ×{mass_factor:g} at {tc:g} s")
    results["figures"] = [save_experiment_figure(fig, folder / "robust_adaptation.png").name]
    return write_json(folder / "results.json", results)
