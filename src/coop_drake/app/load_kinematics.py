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

__all__ = ["load_state_from_arm_state"]


def load_state_from_arm_state(scenario, arm_state: np.ndarray) -> np.ndarray:
    """(N, 13) the load's state in Drake's free-body order [q_w, q_x, q_y, q_z, x, y, z, ω, v]
    (world frame) from the stacked arm states (N, 2n) [q; q̇] of ``scenario``'s arms.

    Raises:
        ValueError: ``arm_state`` does not have 2n columns for the scenario's n joints.
    """
    from pydrake.systems.framework import DiagramBuilder

    from coop_drake.plant.cooperative_plant import AddCooperativePlant

    builder = DiagramBuilder()
    cp = AddCooperativePlant(builder, scenario)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant = cp.plant
    pc = plant.GetMyContextFromRoot(context)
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
