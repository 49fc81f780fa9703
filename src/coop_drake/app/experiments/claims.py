"""Experiment ``claims``: the paper's guarantees, measured on the closed loop.

For each scenario (default ``two_iiwa_box`` and ``three_iiwa_plate``) one run of
the adaptive law (44)–(47) is measured against:

* Theorem 1 — V of eq. (54) is non-increasing (V̇ = −ρ_rᵀK_rρ_r − ρ_oᵀK_oρ_o,
  eq. 59) and P̂_r, P̂_o stay bounded (P̃ᵀΓP̃ ≤ 2V(0)).
* Corollary 1 — ‖q̇ − v_r‖ = ‖ρ_r‖e^{−λt} and ‖ẋ − v_o‖ = ‖ρ_o‖e^{−λt} decay at the
  rate λ while w_t = e^{λt} grows (fitted rate and envelope constant).
* Theorem 2 — e_f + K_f∫e_f stays bounded (eq. 60) and F_I is internal, G F_I = 0
  (eq. 16).
* Proposition 5 — during the hold, ‖P_J∇H‖ → 0 and V_i = H_i(q_i) of eqs. (88),
  (90) is non-increasing (eq. 91), so q_i → q_i*.
* the load pose error e of eq. (29) → 0.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from coop_drake.app.output import atomic_write_text
from coop_drake.app.experiments.common import (
    internal_force_bound,
    internal_force_residual,
    largest_relative_increase,
    lyapunov_function,
    orientation_error,
    position_error,
    pyplot,
    redundancy_costs,
    save_figure,
    simulate,
    write_json,
    markdown_table,
)
from coop_drake.app.reporting import fitted_decay_rate
from coop_drake.config.scenario import load_scenario

DEFAULT_SCENARIOS = ("two_iiwa_box", "three_iiwa_plate")

#: Theorem 1 is declared to hold when V never rises by more than this fraction between two
#: log samples (5 ms) — an O(h) allowance for the explicit, discrete-time loop.
V_RELATIVE_INCREASE_TOLERANCE = 1e-2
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
        out[name] = {
            "signal": label, "measured": True, "t_peak_s": float(t[p]), "peak": float(x[p]),
            "window_end_s": float(t[-1]), "fitted_rate_per_s": rate, "lambda_per_s": lam,
            "envelope_constant": C, "final": float(x[-1]),
        }
    return out


def analyse(sim, log) -> dict:
    """All claim measurements of one run (see the module docstring)."""
    sc = sim.scenario
    g = sim.controller.gains
    res = {"scenario": sc.name, "status": log.status, "end_time_s": log.end_time, "wall_time_s": log.wall_time}
    claims = []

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
                      "by O(h) between samples; the measured rise is reported against a 1 % allowance."),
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
    resid = internal_force_residual(sim, log, stride=5)
    claims.append({
        "id": "theorem_2", "claim": "e_f + K_f∫e_f is bounded (Theorem 2, eq. 60)",
        "measured": {"max_N": float(B.max()), "final_N": [float(x) for x in B[-1]],
                     "max_second_half_N": float(B[half].max()), "max_first_half_N": float(B[~half].max()),
                     "integral": "reconstructed by trapezoidal integration of the logged e_f (5 ms)"},
        "holds": bool(np.isfinite(B).all() and B[half].max() <= B[~half].max()),
        "departure": ("On a finite horizon 'bounded' is read as 'not growing': the second half's maximum "
                      "must not exceed the first half's."),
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
        n = sim.handle.n
        q = log["arm_state"].values[:, :n]
        qdot = log["arm_state"].values[:, n:]
        th = nsr.times[in_hold]
        last = nsr.times >= max(t_hold, th[-1] - 0.25)
        drift = [float(np.linalg.norm(q[last][-1, sl] - q[last][0, sl])) for sl in sim.handle.q_slices]
        claims.append({
            "id": "proposition_5", "claim": "in the hold ‖P_J∇H_i‖ → 0 and q_i → q_i* (Proposition 5)",
            "measured": {"hold_start_s": t_hold, "null_space_residual_start": [float(x) for x in start],
                         "null_space_residual_end": [float(x) for x in end],
                         "H_start": [float(x) for x in Hh[0]], "H_end": [float(x) for x in Hh[-1]],
                         "joint_motion_last_0.25s_rad": drift,
                         "final_joint_speed_rad_s": [float(np.linalg.norm(qdot[-1, sl])) for sl in sim.handle.q_slices]},
            "holds": bool(np.all(end < NULL_SPACE_FINAL_LIMIT) and np.all(end < NULL_SPACE_RATIO * np.maximum(start, 1e-3))),
            "departure": ("Judged on ‖P_J∇H‖ (end < 1e-3 and < 0.2× the hold's start); V_i is the next claim."),
        })
        rel_change = [(float(Hh[-1, i]) - float(Hh[0, i])) / max(float(Hh[0, i]), 1e-12) for i in range(H.shape[1])]
        claims.append({
            "id": "proposition_5_V_i", "claim": "in the hold V_i = H_i(q_i) of eq. (90) is non-increasing (eq. 91)",
            "measured": {"H_start": [float(x) for x in Hh[0]], "H_end": [float(x) for x in Hh[-1]],
                         "net_relative_change": rel_change,
                         "H_largest_relative_increase_between_samples": [float(x) for x in incs]},
            "holds": bool(all(c <= 1e-6 for c in rel_change)),
            "departure": ("Eq. (89) is the self-motion with x = x_d exactly; in the closed loop q̇ = v_r + (q̇ − v_r) "
                          "and v_o = −γe ≠ 0, so V̇_i = μ‖P_J∇H‖² + ∇Hᵀ(J⁺v_o + q̇ − v_r): H_i may rise by "
                          "these perturbation terms (reported as the largest relative increase)."),
        })
    else:
        claims.append({"id": "proposition_5", "claim": "in the hold ‖P_J∇H‖ → 0 (Proposition 5)",
                       "measured": {"hold_start_s": t_hold}, "holds": None,
                       "departure": "not measured: the horizon ends before the hold"})

    # --- e → 0 ---------------------------------------------------------------------------
    te, ep = position_error(log)
    _, eo = orientation_error(log)
    final_p, final_o = float(ep[-1]), float(np.degrees(eo[-1]))
    claims.append({
        "id": "tracking", "claim": "e = [p − p_d; log(R R_dᵀ)] → 0 (eq. 29, Corollary 1)",
        "measured": {"final_position_error_m": final_p, "max_position_error_m": float(ep.max()),
                     "final_orientation_error_deg": final_o, "max_orientation_error_deg": float(np.degrees(eo.max()))},
        "holds": (bool(final_p < FINAL_POSITION_LIMIT and final_o < FINAL_ORIENTATION_LIMIT_DEG)
                  if in_hold.sum() >= 20 else None),
        "departure": "Measured at the end of the hold (limits 1 mm, 0.1°); not measured if the horizon ends during the motion.",
    })
    res["claims"] = claims
    res["_series"] = {"lyapunov": L, "internal_force_bound": B, "H": H, "t_hold": t_hold}
    return res


def _plot(sim, log, res, folder: Path) -> list[Path]:
    plt = pyplot()
    s = res["_series"]
    L = s["lyapunov"]
    name = sim.scenario.name
    paths = []
    fig, ax = plt.subplots(2, 2, figsize=(10, 6.5))
    a = ax[0, 0]
    for key, lab in (("V", "V (eq. 54)"), ("arm_kinetic", "½ρ_rᵀDρ_r"), ("load_kinetic", "½ρ_oᵀMρ_o"),
                     ("robot_parameter", "½P̃_rᵀΓ_rP̃_r"), ("load_parameter", "½P̃_oᵀΓ_oP̃_o")):
        a.semilogy(L["t"], L[key] + 1e-12, lw=2 if key == "V" else 1, label=lab)
    a.set_title("Theorem 1: V non-increasing")
    a.legend(fontsize=7)
    a.set_xlabel("t (s)")
    a = ax[0, 1]
    lam = sim.controller.gains.weighting.lam
    for sig, lab in (("velocity_error", "‖q̇ − v_r‖ (rad/s)"), ("load_velocity_error", "‖ẋ − v_o‖")):
        x = np.linalg.norm(log[sig].values, axis=1)
        a.semilogy(log[sig].times, x + 1e-12, label=lab)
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
    for i in range(B.shape[1]):
        a.plot(log["internal_force_error"].times, B[:, i], label=f"{log.arm_names[i]}")
    a.set_title("Theorem 2: ‖e_f + K_f∫e_f‖ per arm (N)")
    a.legend(fontsize=7)
    a.set_xlabel("t (s)")
    a = ax[1, 1]
    nsr = log["null_space_residual"]
    for i in range(nsr.values.shape[1]):
        a.semilogy(nsr.times, nsr.values[:, i] + 1e-12, label=f"‖P_J∇H‖ {log.arm_names[i]}")
    a.axvline(s["t_hold"], color="k", ls=":", label="hold starts")
    te, ep = position_error(log)
    a.semilogy(te, ep + 1e-12, "k", lw=1, label="‖p − p_d‖ (m)")
    a.set_title("Proposition 5 and e → 0")
    a.legend(fontsize=7)
    a.set_xlabel("t (s)")
    for a in ax.flat:
        a.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"{name}: the paper's claims")
    fig.tight_layout()
    paths.append(save_figure(fig, folder / f"claims_{name}.png"))
    return paths


def run(output, *, duration: float | None = None, scenario: str | None = None, scenarios=None) -> dict:
    """Runs the ``claims`` experiment and writes ``results.json``, ``claims.md`` and figures.

    Args:
        output: output folder (created).
        duration: simulated time per scenario (s); default each scenario's own.
        scenario: a single scenario name or path instead of the default pair.
        scenarios: a list of scenarios (overrides ``scenario``).

    Returns:
        The results dict (as written to ``results.json``).
    """
    folder = Path(output)
    folder.mkdir(parents=True, exist_ok=True)
    names = list(scenarios) if scenarios else ([scenario] if scenario else list(DEFAULT_SCENARIOS))
    results = {"experiment": "claims", "duration_s": duration, "runs": []}
    figures = []
    rows = []
    for nm in names:
        sc = load_scenario(nm)
        T = sc.duration if duration is None else float(duration)
        sim, log = simulate(sc, T)
        res = analyse(sim, log)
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
        return f"largest rise between samples {m['largest_relative_increase_between_samples']:.2e}; V_end/V0 = {m['V_end_over_V0']:.3g}"
    if i == "theorem_1_bounded_estimates":
        return f"max P̃ᵀΓP̃ / 2V(0) = {m['max_parameter_term_over_2V0']:.4f}"
    if i == "corollary_1":
        parts = []
        for v in m.values():
            if v.get("measured"):
                parts.append(f"{v['signal']}: rate {v['fitted_rate_per_s']:.2f}/s (λ = {v['lambda_per_s']:g}), C = {v['envelope_constant']:.2f}")
        return "; ".join(parts) or "not measured"
    if i == "theorem_2":
        return f"max {m['max_N']:.3g} N (first half {m['max_first_half_N']:.3g}, second half {m['max_second_half_N']:.3g})"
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
    if i == "tracking":
        return f"final {m['final_position_error_m'] * 1e3:.3f} mm, {m['final_orientation_error_deg']:.4f}°"
    return ""
