"""Helpers shared by the experiments: runs, the paper's Lyapunov functions, tables, figures.

The quantities evaluated here from a :class:`coop_drake.app.simulation.SimulationLog`
are the ones the proofs of Zribi, Ahmad & Luo (1996) reason about:

* :func:`lyapunov_function` — V of eq. (54),
  ``V = ½ρ_rᵀDρ_r + ½P̃_rᵀΓ_rP̃_r + ½ρ_oᵀMρ_o + ½P̃_oᵀΓ_oP̃_o`` with
  ρ_r = w_t(q̇ − v_r) (36), ρ_o = w_t(ẋ − v_o) (37), D(q) the true arm mass
  matrices, M = diag(mI, R I_B Rᵀ) the true load mass matrix (eq. 8) and
  Γ = (adaptation gain)⁻¹.
* :func:`internal_force_bound` — ``e_f + K_f ∫e_f`` of Theorem 2 / eq. (60), the
  integral reconstructed from the logged e_f.
* :func:`redundancy_costs` — H_i(q_i) of eq. (88), i.e. V_i of eq. (90).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from coop_drake.app.output.figures import finish_log_axes, save_figure
from coop_drake.app.output.files import atomic_write_text
from coop_drake.app.simulation import (
    DEFAULT_LOG_PERIOD,
    CooperativeSimulation,
    SimulationLog,
    build_simulation,
    run_simulation,
)
from coop_drake.config.controller_config import ControllerConfig
from coop_drake.config.model_files import DEFAULT_SCENARIO  # the experiments' default scenario, as the CLI's
from coop_drake.dynamics.load_regressor import load_matrices, load_regressor
from coop_drake.errors import ExperimentError
from coop_drake.geometry.grasp import grasp_matrix
from coop_drake.geometry.rotation import quaternion_to_rotation_matrix

__all__ = [
    "DEFAULT_SCENARIO",
    "ExperimentError",
    "hold_scenario",
    "modified_config",
    "simulate",
    "lyapunov_function",
    "largest_relative_increase",
    "cumulative_integral",
    "internal_force_bound",
    "internal_force_residual",
    "redundancy_costs",
    "redundancy_cost_rate_parts",
    "dissipated_energy",
    "applied_wrench_action",
    "load_regressor_norms",
    "position_error",
    "orientation_error",
    "markdown_table",
    "write_json",
    "save_experiment_figure",
]



def hold_scenario(scenario=None):
    """The scenario (default :data:`DEFAULT_SCENARIO`) with its load held at the start pose."""
    from coop_drake.config.scenario import load_scenario

    sc = load_scenario(scenario or DEFAULT_SCENARIO)
    sc.trajectory.kind = "hold"
    sc.trajectory.start_delay = 0.0
    return sc


def modified_config(config: ControllerConfig, **changes) -> ControllerConfig:
    """A deep copy of ``config`` with fields replaced.

    Nested fields are written with a double underscore, e.g.
    ``weighting__lam=0.0`` or ``initial_estimate__arm_error=0.0``.

    Raises:
        ExperimentError: an unknown field name.
    """
    out = copy.deepcopy(config)
    for key, value in changes.items():
        target = out
        parts = key.split("__")
        for p in parts[:-1]:
            if not hasattr(target, p):
                raise ExperimentError(f"controller config has no field {p!r} (in {key!r})")
            target = getattr(target, p)
        if not any(f.name == parts[-1] for f in dataclasses.fields(target)):
            raise ExperimentError(f"controller config has no field {parts[-1]!r} (in {key!r})")
        setattr(target, parts[-1], copy.deepcopy(value))
    return out


def simulate(scenario, duration: float, *, config: ControllerConfig | None = None, actions=(),
             log_period: float = DEFAULT_LOG_PERIOD, **run_kwargs) -> tuple[CooperativeSimulation, SimulationLog]:
    """Builds and runs one closed loop; returns ``(sim, log)`` (a stopped run keeps its log)."""
    sim = build_simulation(scenario, controller_config=config, log_period=log_period)
    log = run_simulation(sim, duration, actions=actions, **run_kwargs)
    return sim, log


def _inverse_gain(A: np.ndarray) -> np.ndarray:
    """Γ = (Γ⁻¹)⁻¹ of a diagonal adaptation gain; infinite where the gain is 0 (frozen)."""
    d = np.diag(A)
    if np.any(A - np.diag(d)):
        return np.linalg.inv(A)
    with np.errstate(divide="ignore"):
        return np.diag(np.where(d > 0, 1.0 / np.where(d > 0, d, 1.0), np.inf))


def lyapunov_function(sim: CooperativeSimulation, log: SimulationLog, *, true_load_parameters=None) -> dict:
    """V(t) of eq. (54) from a log, and its four terms.

    Args:
        sim: the simulation the log came from (for the gains and the arm models).
        log: the run's log.
        true_load_parameters: P_o to use instead of ``log.true_load_parameters``
            (e.g. after a payload change); a (7,) vector or a callable ``t -> P_o``.

    Returns:
        dict of (N,) arrays: ``t``, ``V``, ``arm_kinetic`` (½ρ_rᵀDρ_r),
        ``load_kinetic`` (½ρ_oᵀMρ_o), ``robot_parameter`` (½P̃_rᵀΓ_rP̃_r),
        ``load_parameter`` (½P̃_oᵀΓ_oP̃_o), and ``w``.

    Raises:
        ExperimentError: an adaptation gain is zero (Γ infinite: V is not defined).
    """
    g = sim.controller.gains
    if np.any(np.diag(g.adaptation_r) <= 0) or np.any(np.diag(g.adaptation_o) <= 0):
        raise ExperimentError("V of eq. (54) needs positive definite adaptation gains (Γ = gain⁻¹)")
    Gr, Go = _inverse_gain(g.adaptation_r), _inverse_gain(g.adaptation_o)
    t = log["velocity_error"].times
    s_r = log["velocity_error"].values
    s_o = log["load_velocity_error"].values
    w = log["weight"].values[:, 0]
    x = log["arm_state"].values
    n = s_r.shape[1]
    q = x[:, :n]
    ls = log["load_state"].values
    P = log["parameter_estimates"].values
    nr = log.true_robot_parameters.size
    Pt_r = P[:, :nr] - log.true_robot_parameters
    if true_load_parameters is None:
        P_o_true = np.tile(log.true_load_parameters, (t.size, 1))
    elif callable(true_load_parameters):
        P_o_true = np.array([true_load_parameters(ti) for ti in t])
    else:
        P_o_true = np.tile(np.asarray(true_load_parameters, float), (t.size, 1))
    Pt_o = P[:, nr:] - P_o_true

    scenario = sim.scenario
    plants = sim.cooperative_plant.arm_plants
    contexts = [p.CreateDefaultContext() for p in plants]
    slices = sim.cooperative_plant.q_slices
    rho_r = w[:, None] * s_r
    rho_o = w[:, None] * s_o
    arm_kin = np.zeros(t.size)
    load_kin = np.zeros(t.size)
    gravity = np.asarray(scenario.gravity, float)
    for j in range(t.size):
        for p, c, sl in zip(plants, contexts, slices):
            p.SetPositions(c, q[j, sl])
            D = p.CalcMassMatrix(c)
            arm_kin[j] += 0.5 * rho_r[j, sl] @ D @ rho_r[j, sl]
        R = quaternion_to_rotation_matrix(ls[j, :4], normalize=True)
        M, _, _ = load_matrices(R, ls[j, 7:10], P_o_true[j], gravity)
        load_kin[j] = 0.5 * rho_o[j] @ M @ rho_o[j]
    rob = 0.5 * np.einsum("ti,ij,tj->t", Pt_r, Gr, Pt_r)
    lod = 0.5 * np.einsum("ti,ij,tj->t", Pt_o, Go, Pt_o)
    return {"t": t, "V": arm_kin + load_kin + rob + lod, "arm_kinetic": arm_kin, "load_kinetic": load_kin,
            "robot_parameter": rob, "load_parameter": lod, "w": w}


def largest_relative_increase(values: np.ndarray, floor: float = 0.0) -> tuple[float, int]:
    """max_j (v[j+1] − v[j]) / max(v[j], floor) and its index j (0.0, −1 if never increasing)."""
    v = np.asarray(values, float)
    if v.size < 2:
        return 0.0, -1
    rel = np.diff(v) / np.maximum(np.abs(v[:-1]), max(floor, 1e-300))
    j = int(np.argmax(rel))
    return (float(rel[j]), j) if rel[j] > 0 else (0.0, -1)


def cumulative_integral(times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """∫_0^t values dt by the trapezoid rule along axis 0 (first sample at t = 0 → 0)."""
    values = np.asarray(values, float)
    out = np.zeros_like(values)
    if times.size > 1:
        dt = np.diff(times)[(...,) + (None,) * (values.ndim - 1)]
        out[1:] = np.cumsum(0.5 * dt * (values[1:] + values[:-1]), axis=0)
    return out


def internal_force_bound(sim: CooperativeSimulation, log: SimulationLog) -> np.ndarray:
    """(N, k) ‖e_f,i + K_f,i ∫e_f,i‖ of Theorem 2 (eq. 60), per arm.

    ∫e_f is the controller's state but is not logged; it is reconstructed here by
    integrating the logged e_f (trapezoid rule at the log period, starting from 0
    like the controller's state). The difference from the controller's explicit
    Euler integral at the plant step is O(log period · ė_f).
    """
    ef = log["internal_force_error"]
    integral = cumulative_integral(ef.times, ef.values)
    combo = ef.values + sim.controller.gains.K_f * integral
    k = sim.cooperative_plant.k
    return np.linalg.norm(combo.reshape(-1, k, 6), axis=2)


def internal_force_residual(sim: CooperativeSimulation, log: SimulationLog, stride: int = 1) -> float:
    """max_t ‖G F_I‖ / max(1, ‖F_e‖): F_I must be internal (eq. 16, G F_I = 0)."""
    FI = log["internal_force"].values
    Fe = log["measured_wrenches"].values
    ls = log["load_state"].values
    r_load = np.array([X.translation() for X in sim.cooperative_plant.X_LoadTool])
    worst = 0.0
    for j in range(0, FI.shape[0], stride):
        R = quaternion_to_rotation_matrix(ls[j, :4], normalize=True)
        G = grasp_matrix(r_load @ R.T)
        worst = max(worst, float(np.linalg.norm(G @ FI[j]) / max(1.0, float(np.linalg.norm(Fe[j])))))
    return worst


def redundancy_costs(sim: CooperativeSimulation, log: SimulationLog) -> np.ndarray:
    """(N, k) H_i(q_i) = ½(q_i − q_ci)ᵀ M_hi (q_i − q_ci) of eq. (88) (= V_i of eq. 90)."""
    g = sim.controller.gains
    n = sim.cooperative_plant.n
    q = log["arm_state"].values[:, :n]
    out = np.zeros((q.shape[0], sim.cooperative_plant.k))
    for i, sl in enumerate(sim.cooperative_plant.q_slices):
        e = q[:, sl] - g.q_c[sl]
        out[:, i] = 0.5 * np.einsum("ti,ij,tj->t", e, g.M_h[i], e)
    return out


def dissipated_energy(sim: CooperativeSimulation, log: SimulationLog) -> np.ndarray:
    """(N,) ∫_0^t (ρ_rᵀK_rρ_r + ρ_oᵀK_oρ_o) dt, the right side of eq. (59) integrated (trapezoid rule
    on the logged ρ_r = w(q̇ − v_r), ρ_o = w(ẋ − v_o) of eqs. 36–37): V(t) − V(0) = −this, if eq. (59) holds."""
    g = sim.controller.gains
    w = log["weight"].values[:, :1]
    rho_r = w * log["velocity_error"].values
    rho_o = w * log["load_velocity_error"].values
    rate = np.einsum("ti,ij,tj->t", rho_r, g.K_r, rho_r) + np.einsum("ti,ij,tj->t", rho_o, g.K_o, rho_o)
    return cumulative_integral(log["velocity_error"].times, rate)


def redundancy_cost_rate_parts(sim: CooperativeSimulation, log: SimulationLog) -> tuple[np.ndarray, np.ndarray]:
    """(N, k) null-space and range-space parts of Ḣ_i = ∇H_iᵀq̇_i (eqs. 88, 91), per arm.

    q̇_i = P_J q̇_i + J⁺J q̇_i with P_J = I − J⁺J (eq. 33): the null-space part ∇H_iᵀP_Jq̇_i is what
    eq. (91) bounds (it is μ‖P_J∇H_i‖² for the self-motion of eq. 89); the range-space part
    ∇H_iᵀJ⁺Jq̇_i is the load's motion seen by H_i. J is the arm's tool Jacobian of Drake's
    controller plant at the logged q (its null space is that of J_i of eq. 21: T_i is invertible).
    """
    from pydrake.multibody.tree import JacobianWrtVariable

    g = sim.controller.gains
    n = sim.cooperative_plant.n
    x = log["arm_state"].values
    q, qdot = x[:, :n], x[:, n:]
    null = np.zeros((q.shape[0], sim.cooperative_plant.k))
    rng = np.zeros_like(null)
    for i, sl in enumerate(sim.cooperative_plant.q_slices):
        plant = sim.cooperative_plant.arm_plants[i]
        context = plant.CreateDefaultContext()
        tool = plant.GetFrameByName(sim.cooperative_plant.description.arms[i].tool_body)
        for j in range(q.shape[0]):
            plant.SetPositions(context, q[j, sl])
            J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, tool, [0, 0, 0],
                                                  plant.world_frame(), plant.world_frame())
            grad = g.M_h[i] @ (q[j, sl] - g.q_c[sl])  # ∇H_i of eq. (88)
            range_motion = np.linalg.pinv(J) @ (J @ qdot[j, sl])
            rng[j, i] = grad @ range_motion
            null[j, i] = grad @ (qdot[j, sl] - range_motion)
    return null, rng


def applied_wrench_action(wrenches):
    """A :func:`run_simulation` action that applies constant, unmodelled spatial forces from then on.

    Args:
        wrenches: a callable ``(sim, plant_context) -> [(body, p_BoBq_B, torque_W, force_W), ...]``
            (evaluated once, when the action runs): the body, the point of application in its frame
            and the torque and force in world axes (the controller is not told). They are fixed on
            the plant's ``applied_spatial_force`` input.
    """

    def action(sim: CooperativeSimulation, root_context) -> str:
        from pydrake.multibody.math import SpatialForce
        from pydrake.multibody.plant import ExternallyAppliedSpatialForce

        plant = sim.cooperative_plant.plant
        plant_context = plant.GetMyMutableContextFromRoot(root_context)
        applied = wrenches(sim, plant_context)
        forces = []
        for body, point, torque, force in applied:
            f = ExternallyAppliedSpatialForce()
            f.body_index = body.index()
            f.p_BoBq_B = np.asarray(point, float)
            f.F_Bq_W = SpatialForce(np.asarray(torque, float), np.asarray(force, float))
            forces.append(f)
        plant.get_applied_spatial_force_input_port().FixValue(plant_context, forces)
        return "applied " + ", ".join(f"{np.linalg.norm(f):.3g} N, {np.linalg.norm(m):.3g} N·m on {b.name()}"
                                      for b, _, m, f in applied)

    return action


def load_regressor_norms(sim: CooperativeSimulation, log: SimulationLog,
                         stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(times, ‖Y_o‖₂) of the load regressor of eq. (18) along the run.

    Y_o(R, ω, v_o, a_o) is evaluated at the logged load state with
    v_o = ẋ − (ẋ − v_o) and a_o ≈ dv_o/dt by finite differences (the λ_t(v_o − ẋ)
    term of eq. 43 is left out; it is small next to gravity in Y_o).
    """
    ls = log["load_state"]
    so = log["load_velocity_error"].values
    xdot = np.concatenate((ls.values[:, 10:13], ls.values[:, 7:10]), axis=1)
    v_o = xdot - so
    t = ls.times
    a_o = np.gradient(v_o, t, axis=0) if t.size > 1 else np.zeros_like(v_o)
    gravity = np.asarray(sim.scenario.gravity, float)
    idx = np.arange(0, t.size, stride)
    norms = np.empty(idx.size)
    for m, j in enumerate(idx):
        R = quaternion_to_rotation_matrix(ls.values[j, :4], normalize=True)
        norms[m] = np.linalg.norm(load_regressor(R, ls.values[j, 7:10], v_o[j], a_o[j], gravity), 2)
    return t[idx], norms


def position_error(log: SimulationLog) -> tuple[np.ndarray, np.ndarray]:
    """(times, ‖p − p_d‖) in m (eq. 29)."""
    e = log["load_pose_error"]
    return e.times, np.linalg.norm(e.values[:, :3], axis=1)


def orientation_error(log: SimulationLog) -> tuple[np.ndarray, np.ndarray]:
    """(times, ‖log(R R_dᵀ)‖) in rad (eq. 29 with a rotation-vector error)."""
    e = log["load_pose_error"]
    return e.times, np.linalg.norm(e.values[:, 3:], axis=1)


def _fmt(x) -> str:
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    ax = abs(float(x))
    return f"{x:.3g}" if 1e-3 <= ax < 1e4 or ax == 0 else f"{x:.2e}"


def markdown_table(rows: list[dict], columns: list[tuple[str, str]]) -> str:
    """A GitHub markdown table; ``columns`` are (key, header) pairs."""
    lines = ["| " + " | ".join(h for _, h in columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(k)) for k, _ in columns) + " |")
    return "\n".join(lines) + "\n"


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else (None if math.isnan(x) else ("inf" if x > 0 else "-inf"))
    return x


def write_json(path, data: dict) -> dict:
    """Writes ``data`` as strict JSON (NaN → null, ±inf → "inf"), atomically; returns the converted dict."""
    clean = _jsonable(data)
    atomic_write_text(path, json.dumps(clean, indent=2) + "\n")
    return clean


def save_experiment_figure(fig, path) -> Path:
    """Finishes an experiment's figure as all of them are (each log axis from the decade of its
    smallest positive sample: :func:`coop_drake.app.output.figures.finish_log_axes`; tight layout) and
    saves it (:func:`coop_drake.app.output.figures.save_figure`)."""
    finish_log_axes(fig)
    fig.tight_layout()
    return save_figure(fig, path)
