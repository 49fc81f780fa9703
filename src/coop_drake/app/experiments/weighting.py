"""Experiment ``weighting``: the paper's w_t = e^{λt} against the capped weighting.

With w_t = e^{λt} the update laws (46)–(47) read dP̂/dt = −Γ⁻¹Yᵀ(q̇ − v_r)w_t²: the
effective adaptation gain Γ⁻¹w_t² grows like e^{2λt}. The controller state P̂ is
integrated by explicit Euler at the plant step h, and the adaptation loop
(P̂ → τ → q̇ − v_r → P̂) becomes unstable once h·‖Γ⁻¹‖·w_t²·‖Y‖² is no longer
small (the stiffness index reported here uses the load part Y_o of eq. 18); long
before w_t² overflows float64 (λt ≈ 354, where the schedule refuses with
``WeightOverflowError``) the run diverges and is stopped with its log kept.
The capped weighting (``kind: capped``) follows e^{λt} until ``cap_time`` and then
blends to a constant w_max: Theorem 1 still holds (V̇ ≤ 0 for any positive w_t),
Corollary 1's e^{−λt} rate only while w grows.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from coop_drake.app.experiments.common import (
    DEFAULT_SCENARIO,
    ExperimentError,
    load_regressor_norms,
    markdown_table,
    modified_config,
    orientation_error,
    position_error,
    save_experiment_figure,
    simulate,
    write_json,
)
from coop_drake.app.output.figures import figure, positive_or_nan
from coop_drake.app.output.files import atomic_write_text
from coop_drake.config.scenario import load_scenario

DEFAULT_DURATION = 40.0


def _stop_time(status: str, end_time: float):
    return None if status == "completed" else end_time


def run(output, *, duration: float | None = None, scenario: str | None = None, lam: float | None = None) -> dict:
    """Runs the exponential and the capped weighting over a long horizon.

    Args:
        output: output folder.
        duration: simulated time (s), default 40 s.
        scenario: scenario name or path (default ``two_iiwa_box``).
        lam: λ of both schedules (default the scenario's). The capped schedule's
            ``cap_time`` and ``blend_time`` are rescaled by λ_scenario/λ so that its
            w_max = e^{λ(cap_time + blend_time/2)} stays the scenario's.

    Returns:
        The results dict: per option its status, stop time and reason, the largest
        w_t, Γ⁻¹w_t² and stiffness index h‖Γ_o⁻¹‖w_t²‖Y_o‖² reached, and errors.
    """
    folder = Path(output)
    folder.mkdir(parents=True, exist_ok=True)
    sc = load_scenario(scenario or DEFAULT_SCENARIO)
    T = DEFAULT_DURATION if duration is None else float(duration)
    w0 = sc.controller.weighting
    lam = w0.lam if lam is None else float(lam)
    if not (math.isfinite(lam) and lam > 0):
        raise ExperimentError(f"lam must be > 0 for this experiment, got {lam}")
    scale = w0.lam / lam
    options = {
        "exponential": modified_config(sc.controller, weighting__kind="exponential", weighting__lam=lam),
        "capped": modified_config(sc.controller, weighting__kind="capped", weighting__lam=lam,
                                  weighting__cap_time=w0.cap_time * scale, weighting__blend_time=w0.blend_time * scale),
    }
    h = sc.time_step
    rows, series = [], {}
    for kind, cfg in options.items():
        sim, log = simulate(sc, T, config=cfg)
        g = sim.controller.gains
        w = log["weight"].values[:, 0]
        tw = log["weight"].times
        gain_o = float(np.max(np.diag(g.adaptation_o)))
        gain_r = float(np.max(np.diag(g.adaptation_r)))
        ty, Ynorm = load_regressor_norms(sim, log, stride=4)
        w_y = np.interp(ty, tw, w)
        index = h * gain_o * w_y**2 * Ynorm**2
        t, ep = position_error(log)
        _, eo = orientation_error(log)
        P = log["parameter_estimates"].values
        nr = log.true_robot_parameters.size
        rows.append({
            "kind": kind, "lam": lam, "status": log.status, "stop_time_s": _stop_time(log.status, log.end_time),
            "end_time_s": log.end_time, "schedule_max_time_s": g.weighting.max_time(),
            "w_max_reached": float(w.max()), "log_w_max_reached": float(np.log(w.max())),
            "max_effective_load_mass_gain": gain_o * float(w.max()) ** 2,
            "max_effective_robot_gain": gain_r * float(w.max()) ** 2,
            "max_stiffness_index": float(index.max()),
            "stiffness_index_at_0.9_end": float(np.interp(0.9 * log.end_time, ty, index)),
            "final_position_error_mm": float(1e3 * ep[-1]),
            "max_position_error_mm": float(1e3 * ep.max()),
            "final_orientation_error_deg": float(np.degrees(eo[-1])),
            "final_load_mass_estimate": float(P[-1, nr]),
            "true_load_mass": float(log.true_load_parameters[0]),
            "wall_time_s": log.wall_time,
        })
        series[kind] = (log, tw, w, ty, index, t, ep)

    fig, ax = figure(2, 2, figsize=(10, 6.5), sharex=True)
    for kind, (log, tw, w, ty, index, t, ep) in series.items():
        ax[0, 0].semilogy(tw, w, label=kind)
        ax[0, 1].semilogy(ty, positive_or_nan(index), label=kind)
        ax[1, 0].semilogy(t, positive_or_nan(ep), label=kind)
        estimates = log["parameter_estimates"]
        nr = log.true_robot_parameters.size
        ax[1, 1].plot(estimates.times, estimates.values[:, nr], label=f"{kind}: m̂")
        if log.status != "completed":
            for a in ax.flat:
                a.axvline(log.end_time, color="r", ls=":", lw=0.8)
    ax[1, 1].axhline(series["capped"][0].true_load_parameters[0], color="k", ls="--", label="true mass")
    ax[0, 0].set_ylabel("w_t")
    ax[0, 1].set_ylabel("h‖Γ_o⁻¹‖w_t²‖Y_o‖²")
    ax[1, 0].set_ylabel("‖p − p_d‖ (m)")
    ax[1, 1].set_ylabel("load mass estimate (kg)")
    for a in ax[1]:
        a.set_xlabel("t (s)")
    for a in ax.flat:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(f"{sc.name}: w_t = e^(λt) vs capped (λ = {lam:g}, h = {h * 1e3:g} ms); red: stop of a diverged run")
    fig_path = save_experiment_figure(fig, folder / "weighting.png")
    table = markdown_table(rows, [("kind", "weighting"), ("status", "status"), ("stop_time_s", "stop (s)"),
                                  ("w_max_reached", "max w_t"),
                                  ("max_effective_load_mass_gain", "max Γ_o⁻¹w_t² (mass)"),
                                  ("max_stiffness_index", "max h‖Γ_o⁻¹‖w²‖Y_o‖²"),
                                  ("schedule_max_time_s", "schedule refuses at (s)"),
                                  ("final_position_error_mm", "final ‖e_p‖ (mm)")])
    atomic_write_text(folder / "weighting.md", table)
    results = {"experiment": "weighting", "scenario": sc.name, "duration_s": T, "time_step_s": h, "lam": lam,
               "rows": rows, "table_markdown": table, "figures": [fig_path.name]}
    return write_json(folder / "results.json", results)
