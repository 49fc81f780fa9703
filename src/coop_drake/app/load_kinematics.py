"""The load's motion from the arms' measured joints, for a log that has no ``load_state``
(``coop-drake control``'s: on the robots the load is seen only through the arms).

Each arm i holds the load rigidly at its grasp X_LT,i (the scenario's ``grasp_pose``), so
the load's pose is X_WL = X_WT,i X_LT,i⁻¹ from the arm's forward kinematics, and its twist
follows from the tool's spatial velocity J_i q̇_i: ω_L = ω_T, v_L = v_T + ω × (p_L − p_T).
The measured joint velocities enter linearly (no differentiation). The position, the
angular velocity and the velocity are averaged over the arms, the orientation is arm 0's
(the arms agree to their grasp compliance, which the run's ``load_pose_disagreement``
measures).
"""

from __future__ import annotations

import numpy as np

__all__ = ["load_state_from_arm_state", "tool_inertias", "tool_wrench_terms"]


def _plant(scenario):
    """(the CooperativePlant, its plant context) of ``scenario``, in a diagram of its own."""
    from pydrake.systems.framework import DiagramBuilder

    from coop_drake.plant.cooperative_plant import AddCooperativePlant

    builder = DiagramBuilder()
    cp = AddCooperativePlant(builder, scenario)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return cp, cp.plant.GetMyContextFromRoot(context), (diagram, context)


def tool_inertias(scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each arm's tool (the body past the wrist sensor, welded to the load at its grasp): its
    mass (k,), centre of mass in the load frame (k, 3) and rotational inertia about it in the
    load frame (k, 3, 3), from the models."""
    cp, _, _ = _plant(scenario)
    m, c, inertia = [], [], []
    for body, X_LT in zip(cp.tool_bodies, cp.X_LoadTool, strict=True):
        M = body.default_spatial_inertia()
        R_LT = X_LT.rotation().matrix()
        m.append(M.get_mass())
        c.append(X_LT.multiply(M.get_com()))
        inertia.append(R_LT @ M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3() @ R_LT.T)
    return np.array(m), np.array(c), np.array(inertia)


def tool_wrench_terms(R: np.ndarray, omega: np.ndarray, v: np.ndarray, masses: np.ndarray, com_load: np.ndarray,
                      inertia_load: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(h_k, e_k), each (N, 6): the tools' inertial forces a wrist wrench keeps when the tool's
    weight and velocity terms are removed but not its M·A (``coop-drake control``'s, and a
    real sensor's: the tool's acceleration is not measured), as dh_k/dt + e_k on the load at
    its centre of mass (:func:`~coop_drake.dynamics.load_identification.filtered_regression`).

    The tools are rigid with the load: tool i's centre of mass is at ρ_i = R c_i from the
    load's, moving at v_i = v + ω × ρ_i. Its m_i a_i at ρ_i gives the force Σ m_i a_i =
    d/dt Σ m_i v_i and the moment Σ ρ_i × m_i a_i = d/dt Σ ρ_i × m_i v_i + v × Σ m_i v_i;
    its rotational inertia, I_W,i ω̇ = d/dt(I_W,i ω) − ω × I_W,i ω. So
    h_k = [Σ m_i v_i; Σ ρ_i × m_i v_i + I_W ω], e_k = [0; v × Σ m_i v_i − ω × I_W ω],
    I_W = R (Σ_i I_i) Rᵀ. Left out: the tools' own velocity terms quadratic in ω at their
    centre-of-mass offset from the tool origin (m ω × (ω × 0.015 m): ~1e-4 N here).
    """
    rho = np.einsum("nij,kj->nki", R, com_load)
    vi = v[:, None, :] + np.cross(omega[:, None, :], rho)
    p = np.einsum("k,nki->ni", masses, vi)
    I_W = np.einsum("nij,jk,nlk->nil", R, inertia_load.sum(axis=0), R)
    Iw = np.einsum("nij,nj->ni", I_W, omega)
    h = np.concatenate((p, np.einsum("k,nki->ni", masses, np.cross(rho, vi)) + Iw), axis=1)
    e = np.concatenate((np.zeros_like(p), np.cross(v, p) - np.cross(omega, Iw)), axis=1)
    return h, e


def load_state_from_arm_state(scenario, arm_state: np.ndarray) -> np.ndarray:
    """(N, 13) the load's state in Drake's free-body order [q_w, q_x, q_y, q_z, x, y, z, ω, v]
    (world frame) from the stacked arm states (N, 2n) [q; q̇] of ``scenario``'s arms.

    Raises:
        ValueError: ``arm_state`` does not have 2n columns for the scenario's n joints.
    """
    cp, pc, _keep = _plant(scenario)
    plant = cp.plant
    x = np.asarray(arm_state, dtype=float)
    if x.ndim != 2 or x.shape[1] != 2 * cp.n:
        raise ValueError(f"arm_state has {x.shape[1:] or 'no'} columns, but the scenario's arms have {cp.n} joints "
                         f"({2 * cp.n} columns: q and q̇)")
    X_TL = [X.inverse() for X in cp.X_LoadTool]
    out = np.empty((x.shape[0], 13))
    k = cp.k
    for j in range(x.shape[0]):
        cp.set_arm_positions(pc, x[j, :cp.n])
        cp.set_arm_velocities(pc, x[j, cp.n:])
        p, w, v = np.zeros(3), np.zeros(3), np.zeros(3)
        for i in range(k):
            X_WT = plant.EvalBodyPoseInWorld(pc, cp.tool_bodies[i])
            V_WT = plant.EvalBodySpatialVelocityInWorld(pc, cp.tool_bodies[i])
            X_WL = X_WT @ X_TL[i]
            if i == 0:
                out[j, :4] = X_WL.rotation().ToQuaternion().wxyz()
            omega = V_WT.rotational()
            p += X_WL.translation()
            w += omega
            v += V_WT.translational() + np.cross(omega, X_WL.translation() - X_WT.translation())
        out[j, 4:7], out[j, 7:10], out[j, 10:13] = p / k, w / k, v / k
    return out
