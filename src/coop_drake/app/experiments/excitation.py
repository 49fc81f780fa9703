"""Experiment ``excitation``: which parameter combinations converge under persistent excitation.

Theorem 1 only bounds P̃ = P̂ − P; P̂ → P needs the stacked regressor of the run to have
full column rank (persistent excitation). Along a run the identification regressor
Φ(t) = blockdiag(Y_r(q, q̇, q̇, q̈), Y_o(R, ω, ẋ, ẍ)) of eqs. (17)–(18) is evaluated at the
logged motion (q̈, ẍ by finite differences) and stacked; its SVD (columns scaled to unit
norm) gives the number of identifiable combinations — the base parameter count, the rank —
and their directions. The error of the well-excited combinations u_kᵀ(P̂ − P) is followed
over time, against the error of the rest. Two runs: the shipped point-to-point move and
``trajectory.kind: multisine`` (a sum of sines in all six load coordinates).
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from coop_drake.app.experiments.common import (
    DEFAULT_SCENARIO,
    markdown_table,
    position_error,
    save_experiment_figure,
    simulate,
    write_json,
)
from coop_drake.app.output.figures import figure, positive_or_nan
from coop_drake.app.output.reporting import measured_maximum
from coop_drake.config.scenario import load_scenario
from coop_drake.dynamics.load_regressor import load_regressor
from coop_drake.geometry.rotation import quaternion_to_rotation_matrix

#: Relative singular-value floor of the rank (σ_k ≥ RANK_TOLERANCE·σ_max counts).
RANK_TOLERANCE = 1e-6
#: Combinations with σ_k ≥ WELL_EXCITED·σ_max are "well excited".
WELL_EXCITED = 1e-2
#: Default: 2 multisine periods of 4 s, then a hold, 12 s in all.
DEFAULT_DURATION = 12.0
#: Sample stride of the stacked regressor (log samples; 5 ms each).
STRIDE = 4


def identification_regressor(sim, log, stride: int = STRIDE) -> tuple[np.ndarray, np.ndarray]:
    """(times, Φ): the stacked (N·(n + 6), s_r + 7) identification regressor of eqs. (17)–(18).

    Row block j is blockdiag(Y_r(q, q̇, q̇, q̈), Y_o(R, ω, ẋ, ẍ)) at the log sample j·stride, with
    q̈ and ẍ from central differences of the logged q̇ and load twist.
    """
    n = sim.cooperative_plant.n
    x = log["arm_state"].values
    t = log["arm_state"].times
    q, qdot = x[:, :n], x[:, n:]
    qddot = np.gradient(qdot, t, axis=0)
    ls = log["load_state"].values
    xdot = np.concatenate((ls[:, 10:13], ls[:, 7:10]), axis=1)  # [v; ω] (eq. 15)
    xddot = np.gradient(xdot, t, axis=0)
    gravity = np.asarray(sim.scenario.gravity, float)
    arm_set = sim.controller.arm_set
    s_r = arm_set.n_params
    idx = np.arange(0, t.size, stride)
    Phi = np.zeros((idx.size * (n + 6), s_r + 7))
    for m, j in enumerate(idx):
        r = m * (n + 6)
        Phi[r: r + n, :s_r] = arm_set.kinematics(q[j].copy(), qdot[j].copy()).regressor(qdot[j].copy(), qddot[j].copy())
        R = quaternion_to_rotation_matrix(ls[j, :4], normalize=True)
        Phi[r + n: r + n + 6, s_r:] = load_regressor(R, ls[j, 7:10], xdot[j], xddot[j], gravity)
    return t[idx], Phi


def analyse(sim, log) -> dict:
    """Rank of the stacked regressor and the error of the identifiable combinations over time."""
    _, Phi = identification_regressor(sim, log)
    scale = np.linalg.norm(Phi, axis=0)
    scale[scale == 0] = 1.0
    _, sv, Vt = np.linalg.svd(Phi / scale, full_matrices=False)
    rank = int(np.sum(sv >= RANK_TOLERANCE * sv[0]))
    well = int(np.sum(sv >= WELL_EXCITED * sv[0]))
    P = log["parameter_estimates"].values
    P_true = np.concatenate((log.true_robot_parameters, log.true_load_parameters))
    Pt = (P - P_true) * scale  # P̃ in the scaled coordinates of the SVD
    t = log["parameter_estimates"].times
    excited = np.linalg.norm(Pt @ Vt[:well].T, axis=1)
    rest = np.linalg.norm(Pt @ Vt[well:].T, axis=1)
    full = np.linalg.norm(Pt, axis=1)
    _, ep = position_error(log)
    return {
        "scenario": sim.scenario.name, "trajectory": sim.scenario.trajectory.kind, "status": log.status,
        "parameter_count": int(P_true.size), "base_parameter_count": rank, "well_excited_count": well,
        "singular_values_over_max": (sv / sv[0]).tolist(),
        "well_excited_error": {"initial": float(excited[0]), "final": float(excited[-1]),
                               "final_over_initial": float(excited[-1] / excited[0]) if excited[0] > 0 else None},
        "other_error": {"initial": float(rest[0]), "final": float(rest[-1]),
                        "final_over_initial": float(rest[-1] / rest[0]) if rest[0] > 0 else None},
        "full_error_final_over_initial": float(full[-1] / full[0]),
        "load_mass": {"initial": float(P[0, log.true_robot_parameters.size]),
                      "final": float(P[-1, log.true_robot_parameters.size]),
                      "true": float(log.true_load_parameters[0])},
        "final_position_error_mm": float(1e3 * ep[-1]),
        "max_position_error_mm": 1e3 * measured_maximum(log, ep),
        "_series": {"t": t, "excited": excited, "rest": rest},
    }


def run(output, *, duration: float | None = None, scenario: str | None = None) -> dict:
    """Runs the point-to-point and the multisine trajectory; writes ``results.json``, ``excitation.md``
    and ``excitation.png``.

    Args:
        output: output folder (created).
        duration: simulated time of each run (s); default :data:`DEFAULT_DURATION`.
        scenario: scenario name or path (default :data:`DEFAULT_SCENARIO`).
    """
    folder = Path(output)
    folder.mkdir(parents=True, exist_ok=True)
    T = DEFAULT_DURATION if duration is None else float(duration)
    base = load_scenario(scenario or DEFAULT_SCENARIO)
    runs = []
    for kind in ("point_to_point", "multisine"):
        sc = copy.deepcopy(base)
        sc.trajectory.kind = kind
        sim, log = simulate(sc, T)
        runs.append(analyse(sim, log))
    fig, ax = figure(1, 2, figsize=(10, 3.8))
    for r in runs:
        s = r["_series"]
        ax[0].semilogy(s["t"], positive_or_nan(s["excited"]),
                       label=f"{r['trajectory']}: {r['well_excited_count']} well-excited")
        ax[0].semilogy(s["t"], positive_or_nan(s["rest"]), "--",
                       label=f"{r['trajectory']}: the other {r['parameter_count'] - r['well_excited_count']}")
        ax[1].semilogy(r["singular_values_over_max"], ".-",
                       label=f"{r['trajectory']} (rank {r['base_parameter_count']})")
    ax[0].set_title("‖u_kᵀ(P̂ − P)‖ (scaled) of the combinations")
    ax[0].set_xlabel("t (s)")
    ax[1].axhline(WELL_EXCITED, color="k", ls=":")
    ax[1].axhline(RANK_TOLERANCE, color="k", ls="--")
    ax[1].set_title("singular values of the stacked regressor / σ_max")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig_path = save_experiment_figure(fig, folder / "excitation.png")
    for r in runs:
        r.pop("_series")
    rows = [{"trajectory": r["trajectory"], "p": r["parameter_count"], "rank": r["base_parameter_count"],
             "well": r["well_excited_count"], "we": r["well_excited_error"]["final_over_initial"],
             "oe": r["other_error"]["final_over_initial"], "mass": r["load_mass"]["final"],
             "ep": r["final_position_error_mm"], "status": r["status"]} for r in runs]
    table = markdown_table(rows, [("trajectory", "trajectory"), ("p", "parameters"), ("rank", "rank (base parameters)"),
                                  ("well", f"well-excited (σ ≥ {WELL_EXCITED:g} σ_max)"),
                                  ("we", "their error, final/initial"), ("oe", "the others' error, final/initial"),
                                  ("mass", "final load-mass estimate (kg)"), ("ep", "final ‖e_p‖ (mm)"),
                                  ("status", "status")])
    (folder / "excitation.md").write_text(table)
    results = {"experiment": "excitation", "scenario": base.name, "duration_s": T, "runs": runs,
               "table_markdown": table, "figures": [fig_path.name]}
    return write_json(folder / "results.json", results)
