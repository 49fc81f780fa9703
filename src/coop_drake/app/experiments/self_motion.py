"""Experiment ``self_motion``: motion on the self-motion manifold (the paper's Figure 1, Prop. 5).

The load is held still (``trajectory.kind = hold``) and the redundancy centre
q_c of H_i (eq. 88) is moved away from the initial posture (``offset`` rad on the
chosen joints). The null-space term μP_J∇H of v_r (eq. 33) then drives each arm
along its self-motion manifold Q_N = {q_i | K_i(q_i) = x_d} towards the
minimiser q_i* of H_i on it (eq. 89), with V_i = H_i non-increasing (eq. 91),
while the load stays where it is. The estimates start exact (initial errors 0)
so the load pose error shows the self-motion's own effect on the load.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from coop_drake.app.experiments.common import (
    ExperimentError,
    hold_scenario,
    largest_relative_increase,
    modified_config,
    orientation_error,
    position_error,
    redundancy_costs,
    save_experiment_figure,
    simulate,
    write_json,
)
from coop_drake.app.output.figures import arm_style, figure, positive_or_nan
from coop_drake.app.output.reporting import measured_maximum
from coop_drake.plant.initial_configuration import solve_initial_configuration

DEFAULT_DURATION = 8.0


def run(output, *, duration: float | None = None, scenario: str | None = None, offset: float = 0.3,
        joints=(0, 2, 4)) -> dict:
    """Runs the self-motion experiment; writes ``results.json`` and ``self_motion.png``.

    Args:
        output: output folder.
        duration: simulated time (s), default 8 s.
        scenario: scenario name or path (default ``two_iiwa_box``); its trajectory becomes a hold.
        offset: q_c − q(0) on the chosen joints (rad).
        joints: joint indices (0-based, per arm) whose centre is offset; ``results.json``
            lists them (``joints``) with each arm's names of them from its model (``joint_names``).
    """
    folder = Path(output)
    folder.mkdir(parents=True, exist_ok=True)
    results, series = measure(duration=duration, scenario=scenario, offset=offset, joints=joints)
    results["figures"] = [save_experiment_figure(self_motion_figure(results, series), folder / "self_motion.png").name]
    return write_json(folder / "results.json", results)


def measure(*, duration: float | None = None, scenario: str | None = None, offset: float = 0.3,
            joints=(0, 2, 4)) -> tuple[dict, dict]:
    """Simulates the self-motion (arguments as :func:`run`).

    Returns:
        ``(results, series)``: the numbers of ``results.json`` and the curves of
        :func:`self_motion_figure` (``t``; per arm ``q_change`` (N, n_i) and its
        ``joint_labels``, ``H``, ``null_space_residual``; ``position_error``,
        ``orientation_error``).
    """
    sc = hold_scenario(scenario)
    T = DEFAULT_DURATION if duration is None else float(duration)
    q0 = solve_initial_configuration(sc).q_arms
    joints = [int(j) for j in joints]
    if any(j < 0 or j >= min(len(q) for q in q0) for j in joints):
        raise ExperimentError(f"joints must be indices in [0, {min(len(q) for q in q0)}), got {joints}")
    centres = []
    for q in q0:
        c = np.array(q, float)
        c[joints] += offset
        centres.append(c)
    q_c = np.concatenate(centres)
    cfg = modified_config(sc.controller, redundancy_center=q_c.tolist(), initial_estimate__arm_error=0.0,
                          initial_estimate__load_mass_error=0.0, initial_estimate__load_inertia_error=0.0)
    sim, log = simulate(sc, T, config=cfg)
    H = redundancy_costs(sim, log)
    t, ep = position_error(log)
    _, eo = orientation_error(log)
    n = sim.cooperative_plant.n
    q = log["arm_state"].values[:, :n]
    nsr = log["null_space_residual"].values
    # each arm's joints as its model names them (``arm/joint`` in the log)
    model_names = [[name.split("/", 1)[-1] for name in log.joint_names[sl]] if log.joint_names else
                   [f"joint {j}" for j in range(sl.stop - sl.start)] for sl in sim.cooperative_plant.q_slices]
    arms = []
    for i, sl in enumerate(sim.cooperative_plant.q_slices):
        inc, _ = largest_relative_increase(H[:, i], floor=1e-9)
        arms.append({
            "arm": log.arm_names[i], "H_start": float(H[0, i]), "H_end": float(H[-1, i]),
            "H_largest_relative_increase": inc,
            "joint_displacement_rad": float(np.linalg.norm(q[-1, sl] - q[0, sl])),
            "null_space_residual_start": float(nsr[0, i]), "null_space_residual_end": float(nsr[-1, i]),
            "distance_to_q_c_start_rad": float(np.linalg.norm(q[0, sl] - q_c[sl])),
            "distance_to_q_c_end_rad": float(np.linalg.norm(q[-1, sl] - q_c[sl])),
        })
    results = {
        "experiment": "self_motion", "scenario": sc.name, "duration_s": T, "status": log.status,
        "offset_rad": offset, "joints": joints,
        "joint_names": {log.arm_names[i]: [names[j] for j in joints] for i, names in enumerate(model_names)},
        "arms": arms,
        "max_load_position_error_mm": 1e3 * measured_maximum(log, ep),
        "max_load_orientation_error_deg": float(np.degrees(measured_maximum(log, eo))),
        "final_load_position_error_mm": float(1e3 * ep[-1]),
    }
    series = {"t": log["arm_state"].times, "arm_names": list(log.arm_names),
              "q_change": [q[:, sl] - q[0, sl] for sl in sim.cooperative_plant.q_slices], "joint_labels": model_names,
              "H": H, "null_space_residual": nsr, "position_error": ep, "orientation_error": eo}
    return results, series


def _offset_joints(results: dict) -> str:
    """The offset joints by their model names: one list if every arm names them alike, else per arm."""
    per_arm = results["joint_names"]
    lists = {tuple(names) for names in per_arm.values()}
    if len(lists) == 1:
        return ", ".join(next(iter(lists)))
    return "; ".join(f"{arm}: {', '.join(names)}" for arm, names in per_arm.items())


def self_motion_figure(results: dict, series: dict):
    """Four panels: q(t) − q(0) of every joint (a colour per joint, the same in every arm),
    H_i = V_i (eqs. 88/90), the load pose error and ‖P_J∇H_i‖ (log axes); each arm in its own
    line style throughout (the first wide and pale underneath); one legend entry per joint
    and per arm."""
    t, arms = series["t"], series["arm_names"]
    fig, ax = figure(2, 2, figsize=(10, 6.8), sharex=True)
    for i, arm in enumerate(arms):
        # the first arm wide and pale underneath, the others on top in their dashes: mirrored arms
        # whose curves coincide stay visible
        style = {"ls": arm_style(i), "lw": 2.2 if i == 0 else 1.0, "alpha": 0.55 if i == 0 else 1.0}
        for j in range(series["q_change"][i].shape[1]):
            ax[0, 0].plot(t, series["q_change"][i][:, j], color=f"C{j % 10}", **style)
        ax[0, 1].plot(t, series["H"][:, i], color="C0", label=f"H_{i + 1} = V_{i + 1} ({arm})", **style)
        ax[1, 1].semilogy(t, positive_or_nan(series["null_space_residual"][:, i]), color="C0",
                          label=f"‖P_J∇H‖ {arm}", **style)
    longest = max(range(len(arms)), key=lambda i: len(series["joint_labels"][i]))
    handles = [Line2D([], [], color=f"C{j % 10}", lw=1.5, label=name)
               for j, name in enumerate(series["joint_labels"][longest])]
    handles += [Line2D([], [], color="k", ls=arm_style(i), lw=2.2 if i == 0 else 1.0, alpha=0.55 if i == 0 else 1.0,
                       label=f"arm {arm}") for i, arm in enumerate(arms)]
    ax[0, 0].legend(handles=handles, fontsize=6, ncol=2)
    ax[0, 0].set_ylabel("q(t) − q(0) (rad)")
    ax[0, 1].set_ylabel("H_i (eq. 88/90)")
    ax[0, 1].legend(fontsize=7)
    ax[1, 0].semilogy(t, positive_or_nan(series["position_error"]), label="‖p − p_d‖ (m)")
    ax[1, 0].semilogy(t, positive_or_nan(series["orientation_error"]), label="‖e_o‖ (rad)")
    ax[1, 0].set_ylabel("load pose error")
    ax[1, 0].legend(fontsize=7)
    ax[1, 1].legend(fontsize=7)
    for a in ax[1]:
        a.set_xlabel("t (s)")
    for a in ax.flat:
        a.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"{results['scenario']}: self-motion to the minimiser of H_i, load held\n"
                 f"q_c = q(0) + {results['offset_rad']:g} rad on {_offset_joints(results)}")
    return fig
