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
from typing import Any

import numpy as np

from coop_drake.app.experiments.common import (
    DEFAULT_SCENARIO,
    markdown_table,
    modified_config,
    orientation_error,
    position_error,
    simulate,
    write_json,
)
from coop_drake.app.output.figures import save_figure
from coop_drake.app.output.files import atomic_write_text
from coop_drake.app.output.reporting import measured_maximum
from coop_drake.config.scenario import load_scenario

VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {  # key -> (label, the controller config's changes)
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
        "max_internal_force_error_N": measured_maximum(log, np.linalg.norm(ef.reshape(-1, k, 6)[:, :, :3], axis=2)),
        "final_internal_force_error_N": float(np.linalg.norm(ef[-1].reshape(k, 6)[:, :3], axis=1).max()),
        "max_torque_norm_Nm": measured_maximum(log, np.linalg.norm(tau, axis=1)),
        "final_null_space_residual": float(log["null_space_residual"].values[-1].max()),
    }


#: How each variant is drawn: the adaptive law as a wide pale band underneath, the
#: variants on top in dash patterns, so that a variant equal to it (K_f = 0 and μ = 0
#: barely change the tracking) does not hide it.
_VARIANT_STYLES: dict[str, dict[str, Any]] = {  # key -> matplotlib line properties
    "adaptive": {"color": "0.55", "lw": 4.0, "alpha": 0.6, "zorder": 1},
    "frozen": {"color": "C1", "lw": 1.2},
    "exact": {"color": "C2", "lw": 1.2},
    "lambda_0": {"color": "C3", "lw": 1.2},
    "no_force_feedback": {"color": "C0", "lw": 1.4, "ls": (0, (6, 3))},
    "no_redundancy": {"color": "C4", "lw": 1.4, "ls": (0, (1.5, 1.5))},
}


def ablation_figure(scenario_name: str, duration: float, motion_time: float, logs: dict):
    """The ablations figure (a matplotlib ``Figure``, no pyplot): ‖p − p_d‖ (m), ‖e_o‖ (°)
    and max_i ‖P_J∇H_i‖ (rad) of each variant on log axes starting at their first
    nonzero decade, the end of the load's motion marked and named in the legend.

    Args:
        scenario_name, duration: for the title.
        motion_time: when the load's motion ends (s): the dotted vertical line.
        logs: variant key (of :data:`VARIANTS`) -> its run's log, drawn in this order.
    """
    from matplotlib.lines import Line2D

    from coop_drake.app.output.figures import figure, finish_log_axis, positive_or_nan

    fig, ax = figure(3, sharex=True, height_per_row=2.4, squeeze=False)
    ax = ax[:, 0]
    curves: tuple[list[np.ndarray], ...] = ([], [], [])  # per panel, each run's curve
    for key, log in logs.items():
        style = _VARIANT_STYLES.get(key, {})
        t, ep = position_error(log)
        _, eo = orientation_error(log)
        residual = log["null_space_residual"]
        for a, c, (times, y) in zip(ax, curves, ((t, ep), (t, np.degrees(eo)),
                                                 (residual.times, residual.values.max(axis=1)))):
            a.semilogy(times, positive_or_nan(y), **style)
            c.append(y)
    ax[0].set_ylabel("‖p − p_d‖ (m)")
    ax[1].set_ylabel("‖e_o‖ (°)")
    ax[2].set_ylabel("max_i ‖P_J∇H_i‖ (rad)")
    ax[2].set_xlabel("t (s)")
    for a, c in zip(ax, curves):
        finish_log_axis(a, *c)
        a.axvline(motion_time, color="k", ls=":", lw=0.8)
    handles = [Line2D([], [], label=VARIANTS[key][0], **{k: v for k, v in _VARIANT_STYLES.get(key, {}).items()
                                                          if k != "zorder"})
               for key in logs]
    handles.append(Line2D([], [], color="k", ls=":", lw=0.8, label=f"end of the load's motion (t = {motion_time:g} s)"))
    fig.legend(handles=handles, loc="outside lower center", ncol=2, fontsize=8)
    fig.suptitle(f"{scenario_name}: ablations ({duration:g} s)")
    return fig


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
    T = sc.run_duration(duration)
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

    fig = ablation_figure(sc.name, T, sc.trajectory.motion_time(), logs)
    fig_path = save_figure(fig, folder / "ablations.png")
    results = {"experiment": "ablations", "scenario": sc.name, "duration_s": T, "rows": rows,
               "table_markdown": table, "figures": [fig_path.name]}
    return write_json(folder / "results.json", results)
