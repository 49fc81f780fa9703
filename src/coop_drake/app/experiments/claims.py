"""Experiment ``claims``: the paper's guarantees, measured on the closed loop.

For each scenario (default ``two_iiwa_box`` and ``three_iiwa_plate``) one run of
the adaptive law (44)–(47) is measured against:

* Theorem 1 — V of eq. (54) is non-increasing (V̇ = −ρ_rᵀK_rρ_r − ρ_oᵀK_oρ_o,
  eq. 59; its kinetic and parameter parts shown), eq. (59) integrated as an equality
  (the residual as a fraction of the dissipated energy) and P̂_r, P̂_o stay bounded
  (P̃ᵀΓP̃ ≤ 2V(0)).
* Corollary 1 — ‖q̇ − v_r‖ = ‖ρ_r‖e^{−λt} and ‖ẋ − v_o‖ = ‖ρ_o‖e^{−λt} decay at the
  rate λ while w_t = e^{λt} grows (fitted rate, windowed rates and envelope constant).
* Theorem 2 — e_f + K_f∫e_f stays bounded (eq. 60; maxima after the first measured
  wrench), also under a squeeze and an unmodelled load wrench with K_f > 0 and K_f = 0,
  and F_I is internal, G F_I = 0 (eq. 16).
* Proposition 5 — during the hold, ‖P_J∇H‖ → 0 and V_i = H_i(q_i) of eqs. (88),
  (90) is non-increasing (eq. 91), also its null-space part alone, so q_i → q_i*.
* Propositions 1–3 — q, q̇, τ bounded (within the models' limits); assumptions A1
  (the arms agree on the load pose) and A4 (J_i of full rank).
* the load pose error e of eq. (29) → 0.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from coop_drake.app.experiments.common import (
    applied_wrench_action,
    cumulative_integral,
    dissipated_energy,
    internal_force_bound,
    internal_force_residual,
    largest_relative_increase,
    lyapunov_function,
    markdown_table,
    modified_config,
    orientation_error,
    position_error,
    redundancy_cost_rate_parts,
    redundancy_costs,
    save_experiment_figure,
    simulate,
    write_json,
)
from coop_drake.app.output.figures import figure, positive_or_nan
from coop_drake.app.output.files import atomic_write_text
from coop_drake.app.output.reporting import fitted_decay_rate, measured_maximum
from coop_drake.app.scenario_controller import stacked_effort_limits
from coop_drake.config.model_files import DEFAULT_SCENARIO
from coop_drake.config.scenario import load_scenario

DEFAULT_SCENARIOS = (DEFAULT_SCENARIO, "three_iiwa_plate")

#: Theorem 1 is declared to hold when V never rises by more than this fraction between two
#: log samples (5 ms) — an O(h) allowance for the explicit, discrete-time loop.
V_RELATIVE_INCREASE_TOLERANCE = 1e-2
#: Eq. (59) as an equality: |ΔV + ∫(ρ_rᵀK_rρ_r + ρ_oᵀK_oρ_o)dt| must stay below this fraction of the
#: dissipated energy ∫ρᵀKρ (trapezoid rule on 5 ms samples; the plant's O(h) stepping).
EQ59_RESIDUAL_LIMIT = 0.05
#: Corollary 1: decay rates are also fitted on these windows (s), clipped to the growth phase.
DECAY_WINDOWS = ((0.0, 1.0), (1.0, 2.0), (2.0, 3.0), (1.0, 3.0))
#: Theorem 2 under disturbance: the squeeze pushes each arm's last link towards the load centre
#: with this force (N); the unmodelled load wrench is this force (N, world) and torque (N·m, world).
SQUEEZE_FORCE_N = 10.0
LOAD_DISTURBANCE_FORCE_N = (0.0, 5.0, 0.0)
LOAD_DISTURBANCE_TORQUE_NM = (0.0, 0.0, 0.3)
#: A1 (all arms see the same load pose): the largest disagreement allowed (m, rad).
POSE_AGREEMENT_LIMITS = (1e-3, 1e-3)
#: Corollary 1: the envelope C·e^{−λ(t − t_peak)} must hold with C ≤ this.
ENVELOPE_CONSTANT_LIMIT = 1.5
#: Proposition 5: ‖P_J∇H‖ at the end of the hold below this (rad) and below
#: NULL_SPACE_RATIO of its value at the start of the hold.
NULL_SPACE_FINAL_LIMIT = 1e-3
NULL_SPACE_RATIO = 0.2
#: e → 0: final position / orientation error limits (m, degrees).
FINAL_POSITION_LIMIT = 1e-3
FINAL_ORIENTATION_LIMIT_DEG = 0.1


def _corollary_1(log, lam: float, t_grow_end: float) -> dict:
    out = {}
    for name, label in (("velocity_error", "q̇ − v_r"), ("load_velocity_error", "ẋ − v_o")):
        sig = log[name]
        m = sig.times <= t_grow_end
        t, x = sig.times[m], np.linalg.norm(sig.values[m], axis=1)
        if t.size < 4 or lam <= 0:
            out[name] = {"signal": label, "measured": False}
            continue
        p = int(np.argmax(x))
        C = float(np.max(x[p:] * np.exp(lam * (t[p:] - t[p]))) / x[p]) if x[p] > 0 else math.nan
        rate = fitted_decay_rate(t, x, t[p], t[-1])
        windows = {f"{a:g}-{b:g}_s": fitted_decay_rate(t, x, a, min(b, t[-1])) for a, b in DECAY_WINDOWS
                   if min(b, t[-1]) - a >= 0.5}
        out[name] = {
            "signal": label, "measured": True, "t_peak_s": float(t[p]), "peak": float(x[p]),
            "window_end_s": float(t[-1]), "fitted_rate_per_s": rate, "windowed_rates_per_s": windows,
            "lambda_per_s": lam,
            "envelope_constant": C, "final": float(x[-1]),
        }
    return out


def analyse(sim, log) -> dict:
    """All claim measurements of one run (see the module docstring)."""
    sc = sim.scenario
    g = sim.controller.gains
    res = {"scenario": sc.name, "status": log.status, "end_time_s": log.end_time, "wall_time_s": log.wall_time}
    claims: list[dict[str, Any]] = []

    # --- Theorem 1 ---------------------------------------------------------------------
    L = lyapunov_function(sim, log)
    V = L["V"]
    inc, j = largest_relative_increase(V)
    P = log["parameter_estimates"].values
    nr = log.true_robot_parameters.size
    param_quad = 2.0 * (L["robot_parameter"] + L["load_parameter"])
    bounded_ratio = float(param_quad.max() / (2.0 * V[0])) if V[0] > 0 else math.nan
    claims.append({
        "id": "theorem_1_V", "claim": "V of eq. (54) is non-increasing (V̇ = −ρ_rᵀK_rρ_r − ρ_oᵀK_oρ_o, eq. 59)",
        "measured": {"V0": float(V[0]), "V_end": float(V[-1]), "V_end_over_V0": float(V[-1] / V[0]),
                     "largest_relative_increase_between_samples": inc,
                     "at_t_s": float(L["t"][j]) if j >= 0 else None,
                     "tolerance": V_RELATIVE_INCREASE_TOLERANCE},
        "holds": bool(inc <= V_RELATIVE_INCREASE_TOLERANCE and V[-1] <= V[0]),
        "departure": ("V̇ ≤ 0 is a continuous-time statement. Here the plant is stepped by SAP at h = 1 ms, "
                      "P̂ and ∫e_f by explicit Euler, and the torque is held over each step, so V can rise "
                      "by O(h) between samples; the measured rise is reported against a 1 % allowance. "
                      "V is mostly its parameter part (see the kinetic and parameter parts), so this check "
                      "mostly tests that P̃ᵀΓP̃ does not grow; eq. (59) as an equality is the next claim."),
    })
    kinetic = L["arm_kinetic"] + L["load_kinetic"]
    parameter = L["robot_parameter"] + L["load_parameter"]
    D = dissipated_energy(sim, log)
    dV = float(V[-1] - V[0])
    eq59_residual = abs(dV + float(D[-1])) / float(D[-1]) if D[-1] > 0 else math.nan
    claims[-1]["measured"].update({
        "kinetic_part": {"initial": float(kinetic[0]), "max": float(kinetic.max()), "final": float(kinetic[-1])},
        "parameter_part": {"initial": float(parameter[0]), "final": float(parameter[-1])},
        "allowed_rise_over_max_kinetic": float(V_RELATIVE_INCREASE_TOLERANCE * V.max() / max(kinetic.max(), 1e-300)),
        "allowed_rise_over_dissipation": float(V_RELATIVE_INCREASE_TOLERANCE * V.max() / D[-1]) if D[-1] > 0 else None,
    })
    claims.append({
        "id": "theorem_1_eq59", "claim": "V(t) − V(0) = −∫(ρ_rᵀK_rρ_r + ρ_oᵀK_oρ_o)dt (eq. 59 integrated)",
        "measured": {"delta_V": dV, "minus_dissipation": -float(D[-1]),
                     "residual_over_dissipation": eq59_residual,
                     "kinetic_change": float(kinetic[-1] - kinetic[0]),
                     "parameter_change": float(parameter[-1] - parameter[0]),
                     "tolerance": EQ59_RESIDUAL_LIMIT},
        "holds": bool(eq59_residual <= EQ59_RESIDUAL_LIMIT),
        "departure": ("∫ρᵀKρ is integrated by the trapezoid rule on the 5 ms log; the residual is the discrete "
                      "loop's O(h) error (on three_iiwa_plate over 2 s: 9.9 %, 3.9 %, 1.7 % at h = 1, 0.5, "
                      "0.25 ms), plus the term ρ_oᵀG K_f∫e_f w_t the proof drops (not zero when K_f weights "
                      "forces and moments differently; small here)."),
    })
    claims.append({
        "id": "theorem_1_bounded_estimates", "claim": "P̂_r, P̂_o ∈ L∞ (Theorem 1): P̃ᵀΓP̃ ≤ 2V(0)",
        "measured": {"max_parameter_term_over_2V0": bounded_ratio,
                     "robot_estimate_norm_max_over_initial": float(np.linalg.norm(P[:, :nr], axis=1).max()
                                                                    / np.linalg.norm(P[0, :nr])),
                     "load_mass_estimate": {"initial": float(P[0, nr]), "final": float(P[-1, nr]),
                                            "true": float(log.true_load_parameters[0])}},
        "holds": bool(np.isfinite(P).all() and bounded_ratio <= 1.0 + 1e-6),
        "departure": "Bounded, not convergent: P̂ → P is not claimed (no persistent excitation).",
    })

    # --- Corollary 1 -------------------------------------------------------------------
    lam = g.weighting.lam
    t_grow_end = min(log.end_time, g.weighting.t1)
    cor = _corollary_1(log, lam, t_grow_end)
    measured = all(c["measured"] for c in cor.values())
    claims.append({
        "id": "corollary_1", "claim": "‖q̇ − v_r‖, ‖ẋ − v_o‖ → 0 at the rate e^{−λt} (Corollary 1)",
        "measured": cor,
        "holds": (bool(all(c["envelope_constant"] <= ENVELOPE_CONSTANT_LIMIT for c in cor.values()))
                  if measured else None),
        "departure": ("Only while w_t = e^{λt} grows (t ≤ cap_time with the capped weighting); afterwards "
                      "λ_t = 0 and only ρ ∈ L2 ∩ L∞ remains. The fitted rate is usually above λ: the bound is "
                      "an envelope, and the error reaches a floor set by the 1 ms discretisation."),
    })

    # --- Theorem 2 ---------------------------------------------------------------------
    B = internal_force_bound(sim, log)
    t = log["internal_force_error"].times
    half = t >= 0.5 * t[-1]
    j0 = log.first_measured_sample()
    measured = t >= t[j0]
    resid = internal_force_residual(sim, log, stride=5)
    ef = _force_error_norms(log)
    claims.append({
        "id": "theorem_2", "claim": "e_f + K_f∫e_f is bounded (Theorem 2, eq. 60)",
        "measured": {"max_N": float(B.max()), "final_N": [float(x) for x in B[-1]],
                     "max_second_half_N": float(B[half].max()), "max_first_half_N": float(B[~half].max()),
                     "first_measured_wrench_t_s": float(t[j0]),
                     "max_after_first_wrench_N": float(B[measured].max()),
                     "max_first_half_after_first_wrench_N": float(B[measured & ~half].max()),
                     "force_error_max_after_first_wrench_N": float(ef[measured].max()),
                     "force_error_final_N": float(ef[-1].max()),
                     "integral": "reconstructed by trapezoidal integration of the logged e_f (5 ms)"},
        "holds": bool(np.isfinite(B).all() and B[half].max() <= B[measured & ~half].max()),
        "departure": ("On a finite horizon 'bounded' is read as 'not growing': the second half's maximum "
                      "must not exceed the first half's, both taken after the first measured wrench (at t = 0 "
                      "no wrench is measured yet and e_f = −F_I,d). No disturbance here: see theorem_2_disturbed."),
    })
    claims.append({
        "id": "internal_forces_internal", "claim": "F_I = (I − G⁺G)F_e is internal: G F_I = 0 (eq. 16)",
        "measured": {"max_relative_residual": resid},
        "holds": bool(resid < 1e-9),
        "departure": "Exact up to round-off (an algebraic identity of the estimator).",
    })

    # --- Proposition 5 -----------------------------------------------------------------
    t_hold = sc.trajectory.motion_time()
    nsr = log["null_space_residual"]
    H = redundancy_costs(sim, log)
    in_hold = nsr.times >= t_hold
    if in_hold.sum() >= 20:
        start, end = nsr.values[in_hold][0], nsr.values[in_hold][-1]
        Hh = H[in_hold]
        incs = [largest_relative_increase(Hh[:, i], floor=1e-9)[0] for i in range(H.shape[1])]
        n = sim.cooperative_plant.n
        q = log["arm_state"].values[:, :n]
        qdot = log["arm_state"].values[:, n:]
        th = nsr.times[in_hold]
        last = nsr.times >= max(t_hold, th[-1] - 0.25)
        drift = [float(np.linalg.norm(q[last][-1, sl] - q[last][0, sl])) for sl in sim.cooperative_plant.q_slices]
        claims.append({
            "id": "proposition_5", "claim": "in the hold ‖P_J∇H_i‖ → 0 and q_i → q_i* (Proposition 5)",
            "measured": {"hold_start_s": t_hold, "null_space_residual_start": [float(x) for x in start],
                         "null_space_residual_end": [float(x) for x in end],
                         "H_start": [float(x) for x in Hh[0]], "H_end": [float(x) for x in Hh[-1]],
                         "joint_motion_last_0.25s_rad": drift,
                         "final_joint_speed_rad_s": [float(np.linalg.norm(qdot[-1, sl]))
                                                     for sl in sim.cooperative_plant.q_slices]},
            "holds": bool(np.all(end < NULL_SPACE_FINAL_LIMIT)
                          and np.all(end < NULL_SPACE_RATIO * np.maximum(start, 1e-3))),
            "departure": ("Judged on ‖P_J∇H‖ (end < 1e-3 and < 0.2× the hold's start); V_i is the next claim."),
        })
        rel_change = [(float(Hh[-1, i]) - float(Hh[0, i])) / max(float(Hh[0, i]), 1e-12) for i in range(H.shape[1])]
        null_rate, range_rate = redundancy_cost_rate_parts(sim, log)
        null_change = cumulative_integral(th, null_rate[in_hold])[-1]
        range_change = cumulative_integral(th, range_rate[in_hold])[-1]
        claims.append({
            "id": "proposition_5_V_i", "claim": "in the hold V_i = H_i(q_i) of eq. (90) is non-increasing (eq. 91)",
            "measured": {"H_start": [float(x) for x in Hh[0]], "H_end": [float(x) for x in Hh[-1]],
                         "net_relative_change": rel_change,
                         "H_largest_relative_increase_between_samples": [float(x) for x in incs]},
            "holds": bool(all(c <= 1e-6 for c in rel_change)),
            "departure": ("Judged on all of ΔH_i; its null-space and range-space parts are the next claim."),
        })
        claims.append({
            "id": "proposition_5_V_i_null_space",
            "claim": "in the hold the null-space part of ΔH_i, ∫∇H_iᵀP_Jq̇_i dt, is ≤ 0 (eq. 91 for the self-motion)",
            "measured": {"null_space_change": [float(x) for x in null_change],
                         "range_space_change": [float(x) for x in range_change],
                         "sum_over_delta_H": [float((a + b) / (Hh[-1, i] - Hh[0, i])) if Hh[-1, i] != Hh[0, i] else None
                                              for i, (a, b) in enumerate(zip(null_change, range_change))]},
            "holds": bool(np.all(null_change <= 0)),
            "departure": ("Eq. (89) is the self-motion with x = x_d exactly; in the closed loop q̇ = v_r + (q̇ − v_r) "
                          "and v_o = −γe ≠ 0, so Ḣ_i = ∇Hᵀq̇ also has the range-space part ∇HᵀJ⁺Jq̇ (the load "
                          "correction J⁺v_o), which eq. (91) does not cover; the two parts are integrated by the "
                          "trapezoid rule on the 5 ms log (sum_over_delta_H ≈ 1 checks the split)."),
        })
    else:
        claims.append({"id": "proposition_5", "claim": "in the hold ‖P_J∇H‖ → 0 (Proposition 5)",
                       "measured": {"hold_start_s": t_hold}, "holds": None,
                       "departure": "not measured: the horizon ends before the hold"})

    # --- Propositions 1–3, assumptions A1 and A4 ------------------------------------------
    claims += _boundedness_claims(sim, log)

    # --- e → 0 ---------------------------------------------------------------------------
    te, ep = position_error(log)
    _, eo = orientation_error(log)
    final_p, final_o = float(ep[-1]), float(np.degrees(eo[-1]))
    claims.append({
        "id": "tracking", "claim": "e = [p − p_d; log(R R_dᵀ)] → 0 (eq. 29, Corollary 1)",
        "measured": {"final_position_error_m": final_p, "max_position_error_m": measured_maximum(log, ep),
                     "final_orientation_error_deg": final_o,
                     "max_orientation_error_deg": float(np.degrees(measured_maximum(log, eo)))},
        "holds": (bool(final_p < FINAL_POSITION_LIMIT and final_o < FINAL_ORIENTATION_LIMIT_DEG)
                  if in_hold.sum() >= 20 else None),
        "departure": ("Measured at the end of the hold (limits 1 mm, 0.1°); not measured if the horizon ends "
                      "during the motion."),
    })
    res["claims"] = claims
    res["_series"] = {"lyapunov": L, "internal_force_bound": B, "H": H, "t_hold": t_hold}
    return res


def _force_error_norms(log) -> np.ndarray:
    """(N, k) ‖force part of e_f,i‖ per arm (N)."""
    ef = log["internal_force_error"].values
    k = ef.shape[1] // 6
    return np.linalg.norm(ef.reshape(-1, k, 6)[:, :, :3], axis=2)


def _joint_limits(sim) -> dict:
    """The stacked position and velocity limits of the arms' models and the actuator effort limits."""
    plants = sim.cooperative_plant.arm_plants
    return {"q_lower": np.concatenate([p.GetPositionLowerLimits() for p in plants]),
            "q_upper": np.concatenate([p.GetPositionUpperLimits() for p in plants]),
            "qdot": np.concatenate([p.GetVelocityUpperLimits() for p in plants]),
            "tau": stacked_effort_limits(sim.cooperative_plant)}


def _boundedness_claims(sim, log) -> list[dict]:
    """Propositions 1–3 (q, q̇, τ bounded) against the models' limits, A1 (the arms agree on the load
    pose) and A4 (J_i of full rank: cond J_i finite) along the run, from its first sample with a
    measured wrench (as every maximum of a run: the τ at t = 0 is computed from no grasp force)."""
    n = sim.cooperative_plant.n
    m = log.first_measured_sample()  # every maximum from the first sample with a measured wrench
    x = log["arm_state"].values[m:]
    q, qdot = x[:, :n], x[:, n:]
    tau = log["actuation"].values[m:]
    lim = _joint_limits(sim)
    half = log["arm_state"].times[m:] >= 0.5 * log.end_time
    # the fraction of each joint's range used (1 = at a limit); nan-free where a limit is infinite
    centre = 0.5 * (lim["q_lower"] + lim["q_upper"])
    half_range = 0.5 * (lim["q_upper"] - lim["q_lower"])
    q_ratio = float(np.max(np.abs(q - centre) / half_range)) if np.all(np.isfinite(half_range)) else math.nan
    qdot_ratio = float(np.max(np.abs(qdot) / lim["qdot"]))
    tau_ratio = float(np.max(np.abs(tau) / lim["tau"]))
    out = []
    for cid, label, values, ratio, unit in (
            ("proposition_1", "q ∈ L∞ (Proposition 1)", q, q_ratio, "rad"),
            ("proposition_2", "q̇ ∈ L∞ (Proposition 2)", qdot, qdot_ratio, "rad/s"),
            ("proposition_3", "τ ∈ L∞ (Proposition 3)", tau, tau_ratio, "N·m")):
        first, second = float(np.abs(values[~half]).max()), float(np.abs(values[half]).max())
        out.append({
            "id": cid, "claim": label,
            "measured": {f"max_abs_{unit}": float(np.abs(values).max()), "max_abs_first_half": first,
                         "max_abs_second_half": second, "max_fraction_of_model_limit": ratio},
            "holds": bool(np.isfinite(values).all() and ratio <= 1.0),
            "departure": ("On a finite horizon 'bounded' is read as: finite and within the models' limits (the "
                          "fraction of the joint range, velocity limit, effort limit used); the halves' maxima "
                          "are reported (τ is largest when the load decelerates, not growing)."),
        })
    dis = log["load_pose_disagreement"].values[m:]
    out.append({
        "id": "assumption_A1", "claim": "A1: every arm's kinematics gives the same load pose",
        "measured": {"max_position_disagreement_m": float(dis[:, 0].max()),
                     "max_orientation_disagreement_rad": float(dis[:, 1].max()),
                     "limits": list(POSE_AGREEMENT_LIMITS)},
        "holds": bool(dis[:, 0].max() <= POSE_AGREEMENT_LIMITS[0] and dis[:, 1].max() <= POSE_AGREEMENT_LIMITS[1]),
        "departure": "The welds of the simulated grasps are stiff, not rigid: the arms disagree by the weld's give.",
    })
    cond = log["jacobian_condition"].values[m:]
    damping = log["singularity_damping"].values[m:]
    out.append({
        "id": "assumption_A4", "claim": "A4: J_i has full row rank along the run (cond J_i finite)",
        "measured": {"max_condition_number": [float(c) for c in cond.max(axis=0)],
                     "max_singularity_damping": float(damping.max())},
        "holds": bool(np.isfinite(cond).all() and damping.max() == 0.0),
        "departure": "Also requires that the damped fallback of J⁺ (singularity_threshold) never engaged.",
    })
    return out


def _squeeze(sim, plant_context):
    """Each arm's last link pushed towards the load's centre by SQUEEZE_FORCE_N (a constant squeeze)."""
    h = sim.cooperative_plant
    centre = h.load_pose(plant_context).translation()
    out = []
    for joint, tool in zip(h.sensor_joints, h.tool_bodies):
        link = joint.parent_body()
        towards = centre - h.plant.EvalBodyPoseInWorld(plant_context, tool).translation()
        out.append((link, np.zeros(3), np.zeros(3), SQUEEZE_FORCE_N * towards / np.linalg.norm(towards)))
    return out


def _load_wrench(sim, plant_context):
    """An unmodelled constant wrench on the load at its body origin."""
    return [(sim.cooperative_plant.load_body, np.zeros(3), np.array(LOAD_DISTURBANCE_TORQUE_NM),
             np.array(LOAD_DISTURBANCE_FORCE_N))]


DISTURBANCES = {"squeeze": (_squeeze, f"a {SQUEEZE_FORCE_N:g} N squeeze on each arm's last link"),
                "load_wrench": (_load_wrench, f"an unmodelled wrench on the load ({LOAD_DISTURBANCE_FORCE_N} N, "
                                              f"{LOAD_DISTURBANCE_TORQUE_NM} N·m)")}


def disturbed_theorem_2(scenario, duration: float) -> dict:
    """Theorem 2 under constant disturbances from half the horizon on, with K_f > 0 against K_f = 0.

    For each disturbance of :data:`DISTURBANCES` and each K_f (the scenario's and 0), one run; measured
    after the disturbance: max and final ‖force part of e_f‖ per arm and max ‖e_f + K_f∫e_f‖.
    """
    from coop_drake.app.experiments.common import simulate

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    t_d = 0.5 * duration
    rows: list[dict[str, Any]] = []
    for name, (wrenches, label) in DISTURBANCES.items():
        for kf_label, changes in (("K_f > 0", {}), ("K_f = 0", {"force_integral_gain": [0.0]})):
            sim0, log = simulate(sc, duration, config=modified_config(sc.controller, **changes),
                                 actions=[(t_d, applied_wrench_action(wrenches))])
            t = log["internal_force_error"].times
            after = t >= t_d
            ef = _force_error_norms(log)
            B = internal_force_bound(sim0, log)
            ep = position_error(log)[1]
            rows.append({"disturbance": name, "description": label, "K_f": kf_label, "status": log.status,
                         "disturbance_time_s": t_d, "force_error_before_N": float(ef[~after][-1].max()),
                         "force_error_max_after_N": float(ef[after].max()),
                         "force_error_final_N": float(ef[-1].max()),
                         "bound_max_after_N": float(B[after].max()),
                         "final_position_error_mm": float(1e3 * ep[-1])})
    by = {(r["disturbance"], r["K_f"]): r for r in rows}
    holds = all(np.isfinite(r["bound_max_after_N"]) and r["status"] == "completed" for r in rows)
    squeeze_rejected = (by[("squeeze", "K_f > 0")]["force_error_final_N"]
                        < by[("squeeze", "K_f = 0")]["force_error_final_N"])
    return {"id": "theorem_2_disturbed",
            "claim": "under a constant squeeze / load wrench, e_f + K_f∫e_f stays bounded and K_f > 0 reduces the "
                     "squeeze's e_f (Theorem 2, eqs. 45, 60)",
            "measured": {"runs": rows, "squeeze_final_force_error_lower_with_K_f": bool(squeeze_rejected)},
            "holds": bool(holds and squeeze_rejected),
            "departure": ("The paper has no disturbance; the disturbances are constant forces on the plant's "
                          "applied_spatial_force input from half the horizon on, unknown to the controller.")}


def _plot(sim, log, res, folder: Path) -> list[Path]:
    s = res["_series"]
    L = s["lyapunov"]
    name = sim.scenario.name
    paths = []
    fig, ax = figure(2, 2, figsize=(10, 6.5))
    a = ax[0, 0]
    for key, lab in (("V", "V (eq. 54)"), ("arm_kinetic", "½ρ_rᵀDρ_r"), ("load_kinetic", "½ρ_oᵀMρ_o"),
                     ("robot_parameter", "½P̃_rᵀΓ_rP̃_r"), ("load_parameter", "½P̃_oᵀΓ_oP̃_o")):
        a.semilogy(L["t"], positive_or_nan(L[key]), lw=2 if key == "V" else 1, label=lab)
    a.set_title("Theorem 1: V non-increasing")
    a.legend(fontsize=7)
    a.set_xlabel("t (s)")
    a = ax[0, 1]
    lam = sim.controller.gains.weighting.lam
    for sig, lab in (("velocity_error", "‖q̇ − v_r‖ (rad/s)"), ("load_velocity_error", "‖ẋ − v_o‖")):
        x = np.linalg.norm(log[sig].values, axis=1)
        a.semilogy(log[sig].times, positive_or_nan(x), label=lab)
    c = next(c for c in res["claims"] if c["id"] == "corollary_1")["measured"]["velocity_error"]
    if c.get("measured"):
        tt = log["velocity_error"].times
        tt = tt[(tt >= c["t_peak_s"]) & (tt <= c["window_end_s"])]
        a.semilogy(tt, c["peak"] * np.exp(-lam * (tt - c["t_peak_s"])), "k--", label=f"peak·e^(−{lam:g}(t − t_p))")
    a.set_title("Corollary 1: e^(−λt) envelope")
    a.legend(fontsize=7)
    a.set_xlabel("t (s)")
    a = ax[1, 0]
    B = s["internal_force_bound"]
    j0 = log.first_measured_sample()  # at t = 0 no wrench is measured yet: e_f = −F_I,d
    for i in range(B.shape[1]):
        a.plot(log["internal_force_error"].times[j0:], B[j0:, i], label=f"{log.arm_names[i]}")
    a.set_title("Theorem 2: ‖e_f + K_f∫e_f‖ per arm (N), from the first measured wrench", fontsize=9)
    a.legend(fontsize=7)
    a.set_xlabel("t (s)")
    a = ax[1, 1]
    nsr = log["null_space_residual"]
    for i in range(nsr.values.shape[1]):
        a.semilogy(nsr.times, positive_or_nan(nsr.values[:, i]), label=f"‖P_J∇H‖ {log.arm_names[i]}")
    a.axvline(s["t_hold"], color="k", ls=":", label="hold starts")
    te, ep = position_error(log)
    a.semilogy(te, positive_or_nan(ep), "k", lw=1, label="‖p − p_d‖ (m)")
    a.set_title("Proposition 5 and e → 0")
    a.legend(fontsize=7)
    a.set_xlabel("t (s)")
    for a in ax.flat:
        a.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"{name}: the paper's claims")
    paths.append(save_experiment_figure(fig, folder / f"claims_{name}.png"))
    return paths


def run(output, *, duration: float | None = None, scenario: str | None = None, scenarios=None,
        disturbances: bool = True) -> dict:
    """Runs the ``claims`` experiment and writes ``results.json``, ``claims.md`` and figures.

    Args:
        output: output folder (created).
        duration: simulated time per scenario (s); default each scenario's own.
        scenario: a single scenario name or path instead of the default pair.
        scenarios: a list of scenarios (overrides ``scenario``).
        disturbances: also run Theorem 2 under the disturbances of :data:`DISTURBANCES`, with K_f > 0
            and K_f = 0 (four more runs per scenario; :func:`disturbed_theorem_2`).

    Returns:
        The results dict (as written to ``results.json``).
    """
    folder = Path(output)
    folder.mkdir(parents=True, exist_ok=True)
    names = list(scenarios) if scenarios else ([scenario] if scenario else list(DEFAULT_SCENARIOS))
    results: dict[str, Any] = {"experiment": "claims", "duration_s": duration, "runs": []}
    figures = []
    rows = []
    for nm in names:
        sc = load_scenario(nm)
        T = sc.run_duration(duration)
        sim, log = simulate(sc, T)
        res = analyse(sim, log)
        if disturbances:
            res["claims"].insert(next(j for j, c in enumerate(res["claims"]) if c["id"] == "theorem_2") + 1,
                                 disturbed_theorem_2(sc, T))
        figures += _plot(sim, log, res, folder)
        res.pop("_series")
        results["runs"].append(res)
        for c in res["claims"]:
            rows.append({"scenario": sc.name, "claim": c["claim"], "holds": "n/a" if c["holds"] is None else c["holds"],
                         "figure": _headline(c)})
    results["figures"] = [p.name for p in figures]
    results["table_markdown"] = markdown_table(rows, [("scenario", "scenario"), ("claim", "claim"),
                                                      ("figure", "measured"), ("holds", "holds")])
    atomic_write_text(folder / "claims.md", results["table_markdown"])
    return write_json(folder / "results.json", results)


def _headline(c: dict) -> str:
    m = c["measured"]
    i = c["id"]
    if i == "theorem_1_V":
        return (f"largest rise between samples {m['largest_relative_increase_between_samples']:.2e}; "
                f"V_end/V0 = {m['V_end_over_V0']:.3g}; V0 = {m['V0']:.3g} = kinetic {m['kinetic_part']['initial']:.2e} "
                f"+ parameter {m['parameter_part']['initial']:.3g}; max kinetic {m['kinetic_part']['max']:.2e}; "
                f"the 1 % allowance is {m['allowed_rise_over_max_kinetic']:.3g}× the max kinetic part")
    if i == "theorem_1_eq59":
        return (f"ΔV = {m['delta_V']:.4g} vs −∫ρᵀKρ = {m['minus_dissipation']:.4g}: residual "
                f"{100 * m['residual_over_dissipation']:.2g} % of the dissipation "
                f"(ΔV kinetic {m['kinetic_change']:.2e}, parameter {m['parameter_change']:.3g})")
    if i == "theorem_1_bounded_estimates":
        return f"max P̃ᵀΓP̃ / 2V(0) = {m['max_parameter_term_over_2V0']:.4f}"
    if i == "corollary_1":
        parts = []
        for v in m.values():
            if v.get("measured"):
                win = ", ".join(f"[{k[:-2].replace('-', ', ')}] {r:.2f}" for k, r in v["windowed_rates_per_s"].items())
                parts.append(f"{v['signal']}: rate {v['fitted_rate_per_s']:.2f}/s (λ = {v['lambda_per_s']:g}), "
                             f"C = {v['envelope_constant']:.2f}; windows {win}")
        return "; ".join(parts) or "not measured"
    if i == "theorem_2":
        return (f"after the first wrench (t = {m['first_measured_wrench_t_s']:.3g} s): "
                f"max {m['max_after_first_wrench_N']:.3g} N "
                f"(first half {m['max_first_half_after_first_wrench_N']:.3g}, "
                f"second half {m['max_second_half_N']:.3g}); "
                f"‖e_f‖ max {m['force_error_max_after_first_wrench_N']:.3g} N, final {m['force_error_final_N']:.3g} N "
                f"(t = 0 sample, before any wrench: {m['max_N']:.3g} N)")
    if i == "theorem_2_disturbed":
        return "; ".join(f"{r['disturbance']}, {r['K_f']}: ‖e_f‖ max {r['force_error_max_after_N']:.3g} N, "
                         f"final {r['force_error_final_N']:.3g} N" for r in m["runs"])
    if i == "internal_forces_internal":
        return f"max ‖G F_I‖/‖F_e‖ = {m['max_relative_residual']:.1e}"
    if i == "proposition_5":
        if "null_space_residual_end" not in m:
            return "not measured (no hold in the horizon)"
        return (f"max_i ‖P_J∇H_i‖ {max(m['null_space_residual_start']):.2e} → {max(m['null_space_residual_end']):.2e}; "
                f"joint motion in the last 0.25 s ≤ {max(m['joint_motion_last_0.25s_rad']):.1e} rad")
    if i == "proposition_5_V_i":
        return ("net change of H_i over the hold: " + ", ".join(f"{c:+.1e}" for c in m["net_relative_change"])
                + f"; largest rise between samples {max(m['H_largest_relative_increase_between_samples']):.1e}")
    if i == "proposition_5_V_i_null_space":
        return ("null-space part of ΔH_i: " + ", ".join(f"{c:+.1e}" for c in m["null_space_change"])
                + "; range-space part: " + ", ".join(f"{c:+.1e}" for c in m["range_space_change"]))
    if i in ("proposition_1", "proposition_2", "proposition_3"):
        key = next(k for k in m if k.startswith("max_abs_") and k not in ("max_abs_first_half", "max_abs_second_half"))
        return (f"max {m[key]:.3g} {key[8:]} ({100 * m['max_fraction_of_model_limit']:.0f} % of the model's limit); "
                f"first half {m['max_abs_first_half']:.3g}, second half {m['max_abs_second_half']:.3g}")
    if i == "assumption_A1":
        return (f"max disagreement {m['max_position_disagreement_m']:.2e} m, "
                f"{m['max_orientation_disagreement_rad']:.2e} rad")
    if i == "assumption_A4":
        return ("max cond J_i " + ", ".join(f"{c:.3g}" for c in m["max_condition_number"])
                + f"; damping engaged: {'yes' if m['max_singularity_damping'] > 0 else 'no'}")
    if i == "tracking":
        return f"final {m['final_position_error_m'] * 1e3:.3f} mm, {m['final_orientation_error_deg']:.4f}°"
    return ""
