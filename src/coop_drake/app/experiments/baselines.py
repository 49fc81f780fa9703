"""Experiment ``baselines``: the adaptive law against what a practitioner would use instead.

Each controller of :data:`coop_drake.law.controller_kinds.CONTROLLER_KINDS` (``controller.kind``)
runs the shipped scenarios under two conditions:

* ``parameter_error`` — the scenario as shipped: its trajectory and its wrong initial
  estimates (arm bodies ±30 %, ``initial_estimate``), which are the baselines' nominal model;
* ``payload_change`` — the same, and the load's mass and inertia × 1.5 at
  ``change_time`` (``faults.payload_change_time``; the controllers are not told).

The baselines (:mod:`coop_drake.law.controller_kinds`): joint PD + nominal
gravity on an IK of the load path, the law without adaptation plus ∫e in v_o, and
per-arm Cartesian impedance with nominal gravity and the feed-forward squeeze. Writes
``baselines.md`` (the table), ``baselines.png`` (‖e_p‖ of every run) and ``results.json``.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from coop_drake.app.experiments.ablations import metrics
from coop_drake.app.experiments.common import (
    ExperimentError,
    markdown_table,
    modified_config,
    position_error,
    save_experiment_figure,
    simulate,
    write_json,
)
from coop_drake.app.output.figures import figure, positive_or_nan
from coop_drake.app.output.reporting import measured_maximum
from coop_drake.config.fault_config import FaultConfig
from coop_drake.config.model_files import DEFAULT_SCENARIO
from coop_drake.config.scenario import load_scenario
from coop_drake.law.controller_kinds import CONTROLLER_KINDS

DEFAULT_SCENARIOS = (DEFAULT_SCENARIO, "three_iiwa_plate")
CONDITIONS = ("parameter_error", "payload_change")
#: The payload change: mass × PAYLOAD_FACTOR at CHANGE_FRACTION of the duration (after the move).
PAYLOAD_FACTOR = 1.5
CHANGE_FRACTION = 0.6
#: Each kind's label in the table and the figure (the law class's ``label``).
LABELS = {kind: law.label for kind, law in CONTROLLER_KINDS.items()}

COLUMNS = [
    ("scenario", "scenario"),
    ("condition", "condition"),
    ("controller", "controller"),
    ("rms_position_error_mm", "RMS ‖e_p‖ (mm)"),
    ("final_position_error_mm", "final ‖e_p‖ (mm)"),
    ("peak_position_error_after_change_mm", "peak ‖e_p‖ after change (mm)"),
    ("final_orientation_error_deg", "final ‖e_o‖ (°)"),
    ("rms_internal_force_error_N", "RMS ‖e_f‖ (N)"),
    ("final_internal_force_error_N", "final ‖e_f‖ (N)"),
    ("max_abs_torque_Nm", "max abs τ_j (N·m)"),
    ("status", "status"),
]


def run_metrics(log, change_time: float | None) -> dict:
    """The table's columns for one run (:func:`~coop_drake.app.experiments.ablations.metrics`
    plus the RMS internal-force error, the largest joint torque and the peak after a change)."""
    out = metrics(log)
    ef = log["internal_force_error"].values
    k = ef.shape[1] // 6
    out["rms_internal_force_error_N"] = float(np.sqrt(np.mean(np.sum(ef.reshape(-1, k, 6)[:, :, :3] ** 2, axis=2))))
    out["max_abs_torque_Nm"] = measured_maximum(log, np.abs(log["actuation"].values))
    t, ep = position_error(log)
    after = t > change_time if change_time is not None else np.zeros(t.shape, bool)
    out["peak_position_error_after_change_mm"] = float(1e3 * ep[after].max()) if after.any() else None
    return out


def run(output, *, duration: float | None = None, scenario: str | None = None, scenarios=None, controllers=None,
        conditions=None) -> dict:
    """Runs every controller × condition × scenario; writes ``baselines.md``, ``baselines.png``, ``results.json``.

    Args:
        output: output folder.
        duration: simulated time of each run (s); default each scenario's.
        scenario: one scenario name or path (overrides ``scenarios``).
        scenarios: scenario names or paths (default :data:`DEFAULT_SCENARIOS`).
        controllers: subset of :data:`CONTROLLER_KINDS` (default all).
        conditions: subset of :data:`CONDITIONS` (default both).
    """
    folder = Path(output)
    folder.mkdir(parents=True, exist_ok=True)
    names = [scenario] if scenario else list(scenarios or DEFAULT_SCENARIOS)
    kinds = list(controllers or CONTROLLER_KINDS)
    conds = list(conditions or CONDITIONS)
    bad = [k for k in kinds if k not in CONTROLLER_KINDS] + [c for c in conds if c not in CONDITIONS]
    if bad:
        raise ExperimentError(f"unknown controller(s)/condition(s) {bad}; controllers: {list(CONTROLLER_KINDS)}, "
                              f"conditions: {list(CONDITIONS)}")
    rows, curves = [], {}
    for name in names:
        base = load_scenario(name)
        T = base.run_duration(duration)
        for cond in conds:
            sc = copy.deepcopy(base)
            tc = None
            if cond == "payload_change":
                tc = CHANGE_FRACTION * T
                sc.faults = FaultConfig(payload_change_time=tc, payload_mass_factor=PAYLOAD_FACTOR)
            for kind in kinds:
                _, log = simulate(sc, T, config=modified_config(sc.controller, kind=kind))
                rows.append({"scenario": sc.name, "condition": cond, "controller": kind, "label": LABELS[kind],
                             "change_time_s": tc, **run_metrics(log, tc)})
                curves[(sc.name, cond, kind)] = position_error(log)
    table = markdown_table(rows, COLUMNS)
    (folder / "baselines.md").write_text(table)

    panels = [(n, c) for n in dict.fromkeys(r["scenario"] for r in rows) for c in conds]
    fig, axes = figure(len(panels), 1, figsize=(9, 2.6 * len(panels) + 0.6), sharex=False, squeeze=False)
    for ax, (name, cond) in zip(axes[:, 0], panels):
        for kind in kinds:
            t, ep = curves[(name, cond, kind)]
            ax.semilogy(t, positive_or_nan(ep), label=LABELS[kind])
        change = next(r["change_time_s"] for r in rows if r["scenario"] == name and r["condition"] == cond)
        if change is not None:
            ax.axvline(change, color="r", ls=":", lw=0.8)
        ax.set_title(f"{name}, {cond.replace('_', ' ')}", fontsize=9)
        ax.set_ylabel("‖p − p_d‖ (m)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=2)
    axes[-1, 0].set_xlabel("t (s)")
    fig_path = save_experiment_figure(fig, folder / "baselines.png")
    results = {"experiment": "baselines", "scenarios": names, "conditions": conds, "controllers": kinds,
               "payload_factor": PAYLOAD_FACTOR, "change_fraction": CHANGE_FRACTION, "rows": rows,
               "table_markdown": table, "figures": [fig_path.name]}
    return write_json(folder / "results.json", results)
