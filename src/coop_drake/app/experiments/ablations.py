"""Experiment ``ablations``: the adaptive law (44)–(47) against variants with one part removed.

Same scenario, same duration, side by side:

* ``adaptive`` — the scenario's law as configured;
* ``frozen`` — the wrong initial estimates held fixed (Γ_r⁻¹ = Γ_o⁻¹ = 0 in eqs. 46–47);
* ``exact`` — exact parameters and no adaptation (initial errors 0, Γ⁻¹ = 0): the
  computed-torque-like reference;
* ``lambda_0`` — λ = 0, so w_t ≡ 1 (plain Slotine–Li, no e^{−λt} rate of Corollary 1);
* ``no_force_feedback`` — K_f = 0 in eq. (45) (τ_f = F_I,d, open-loop internal force);
* ``no_redundancy`` — μ = 0 in eq. (33) (no null-space descent of H, Proposition 5 off).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coop_drake.app.output import atomic_write_text
from coop_drake.app.experiments.common import (
    DEFAULT_SCENARIO,
    first_measured_wrench_index,
    modified_config,
    markdown_table,
    orientation_error,
    position_error,
    pyplot,
    save_figure,
    simulate,
    write_json,
)
from coop_drake.config.scenario import load_scenario

VARIANTS = {
    "adaptive": ("adaptive law (44)–(47)", {}),
    "frozen": ("frozen wrong estimates (Γ⁻¹ = 0)",
               {"robot_adaptation": [0.0, 0.0, 0.0], "load_adaptation": [0.0, 0.0]}),
    "exact": ("exact parameters, no adaptation",
              {"robot_adaptation": [0.0, 0.0, 0.0], "load_adaptation": [0.0, 0.0],
               "initial_estimate__arm_error": 0.0, "initial_estimate__load_mass_error": 0.0,
               "initial_estimate__load_inertia_error": 0.0}),
    "lambda_0": ("λ = 0 (w_t ≡ 1, Slotine–Li)", {"weighting__lam": 0.0}),
    "no_force_feedback": ("no internal-force feedback (K_f = 0)", {"force_integral_gain": [0.0]}),
    "no_redundancy": ("no redundancy resolution (μ = 0)", {"mu": 0.0}),
}

COLUMNS = [
    ("label", "variant"),
    ("rms_position_error_mm", "RMS ‖e_p‖ (mm)"),
    ("final_position_error_mm", "final ‖e_p‖ (mm)"),
    ("rms_orientation_error_deg", "RMS ‖e_o‖ (°)"),
    ("final_orientation_error_deg", "final ‖e_o‖ (°)"),
    ("max_internal_force_error_N", "max ‖e_f‖ after t = 0 (N)"),
    ("final_internal_force_error_N", "final ‖e_f‖ (N)"),
    ("max_torque_norm_Nm", "max ‖τ‖ (N·m)"),
    ("final_null_space_residual", "final ‖P_J∇H‖"),
    ("status", "status"),
]


def metrics(log) -> dict:
    """The table's columns for one run."""
    t, ep = position_error(log)
    _, eo = orientation_error(log)
    ef = log["internal_force_error"].values
    k = ef.shape[1] // 6
    tau = log["actuation"].values
    return {
        "status": log.status,
        "end_time_s": log.end_time,
        "rms_position_error_mm": float(1e3 * np.sqrt(np.mean(ep**2))),
        "final_position_error_mm": float(1e3 * ep[-1]),
        "rms_orientation_error_deg": float(np.degrees(np.sqrt(np.mean(eo**2)))),
        "final_orientation_error_deg": float(np.degrees(eo[-1])),
        # from the first sample after the plant's first step: at t = 0 no grasp force is measured yet
        "max_internal_force_error_N": float(np.linalg.norm(ef[first_measured_wrench_index(log):].reshape(-1, k, 6)[:, :, :3],
                                                           axis=2).max()),
        "final_internal_force_error_N": float(np.linalg.norm(ef[-1].reshape(k, 6)[:, :3], axis=1).max()),
        "max_torque_norm_Nm": float(np.linalg.norm(tau, axis=1).max()),
        "final_null_space_residual": float(log["null_space_residual"].values[-1].max()),
    }


def run(output, *, duration: float | None = None, scenario: str | None = None, variants=None) -> dict:
    """Runs every variant on one scenario and writes ``results.json``, ``ablations.md``, ``ablations.png``.

    Args:
        output: output folder.
        duration: simulated time of each run (s); default the scenario's.
        scenario: scenario name or path (default ``two_iiwa_box``).
        variants: subset of :data:`VARIANTS` keys (default all, in order).
    """
    from coop_drake.app.experiments.common import ExperimentError

    folder = Path(output)
    folder.mkdir(parents=True, exist_ok=True)
    sc = load_scenario(scenario or DEFAULT_SCENARIO)
    T = sc.duration if duration is None else float(duration)
    keys = list(variants) if variants else list(VARIANTS)
    bad = [v for v in keys if v not in VARIANTS]
    if bad:
        raise ExperimentError(f"unknown ablation variant(s) {bad}; choose from {list(VARIANTS)}")
    rows, logs = [], {}
    for key in keys:
        label, changes = VARIANTS[key]
        cfg = modified_config(sc.controller, **changes)
        _, log = simulate(sc, T, config=cfg)
        logs[key] = log
        rows.append({"variant": key, "label": label, "changes": changes, **metrics(log)})
    table = markdown_table(rows, COLUMNS)
    atomic_write_text(folder / "ablations.md", table)

    plt = pyplot()
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for key in keys:
        log = logs[key]
        t, ep = position_error(log)
        _, eo = orientation_error(log)
        ax[0].semilogy(t, ep + 1e-9, label=VARIANTS[key][0])
        ax[1].semilogy(t, np.degrees(eo) + 1e-9)
        ax[2].semilogy(log["null_space_residual"].times, log["null_space_residual"].values.max(axis=1) + 1e-12)
    ax[0].set_ylabel("‖p − p_d‖ (m)")
    ax[1].set_ylabel("‖e_o‖ (°)")
    ax[2].set_ylabel("max_i ‖P_J∇H_i‖")
    ax[2].set_xlabel("t (s)")
    ax[0].legend(fontsize=7, ncol=2)
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.axvline(sc.trajectory.motion_time(), color="k", ls=":", lw=0.8)
    fig.suptitle(f"{sc.name}: ablations ({T:g} s)")
    fig.tight_layout()
    fig_path = save_figure(fig, folder / "ablations.png")
    results = {"experiment": "ablations", "scenario": sc.name, "duration_s": T, "rows": rows,
               "table_markdown": table, "figures": [fig_path.name]}
    return write_json(folder / "results.json", results)
