"""Wrist force/torque sensing: the wrenches the arms apply on the load (F_e).

Each arm's wrist sensor is the fixed joint (``wrist_ft_sensor``) between its last
link and its small ``tool`` body; the tool carries the weld constraint to the load.
The plant reports that joint's reaction ``F_TJc_Jc``: the spatial force the last
link applies on the tool (the joint's child body), at and expressed in the
joint's child frame Jc. That includes the force needed to carry and accelerate
the tool itself. Newton-Euler on the tool body,

    F_link->tool + F_gravity,tool + F_load->tool = M_tool A_tool + b(w),

gives the wrench the arm applies ON the load at the grasp point (tool origin):

    F_e,i = -F_load->tool = F_link->tool + F_gravity,tool - (M_tool A_tool + b),

which is eq. (2)'s ``F_ei = [f_ei; eta_ei]``, here expressed in the world frame at
the tool frame origin; :class:`WristWrenchSensor` stacks them as in eq. (4).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialAcceleration, SpatialForce, SpatialVelocity
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from coop_drake.cooperative_plant import CooperativePlant
from coop_drake.rotation import cross

__all__ = ["WristWrenchSensor", "AddWristWrenchSensor"]


class WristWrenchSensor(LeafSystem):
    """Measures F_e = [F_e1; ...; F_ek] (eqs. 2 and 4) from the plant's reaction forces.

    F_ei = [f_ei; eta_ei] is the wrench arm i applies on the load at its grasp
    point (tool frame origin), expressed in the world frame, with the tool's own
    weight and inertia removed.

    Input ports:
        reaction_forces: ``plant.get_reaction_forces_output_port()`` (abstract,
            list of SpatialForce indexed by JointIndex).
        body_poses: ``plant.get_body_poses_output_port()`` (abstract, list of
            RigidTransform indexed by BodyIndex).
        body_spatial_accelerations:
            ``plant.get_body_spatial_accelerations_output_port()`` (abstract,
            list of SpatialAcceleration indexed by BodyIndex).
        body_spatial_velocities: ``plant.get_body_spatial_velocities_output_port()``
            (abstract, list of SpatialVelocity indexed by BodyIndex), for the
            tool's gyroscopic and centripetal terms.

    Output ports:
        measured_wrenches: F_e (6k), force first, world frame.

    Args:
        handle: the cooperative plant handle.
        gravity: gravity vector; the plant's if None.
    """

    def __init__(self, handle: CooperativePlant, gravity=None):
        super().__init__()
        plant = handle.plant
        self._k = handle.k
        g = plant.gravity_field().gravity_vector() if gravity is None else np.asarray(gravity, dtype=float)
        if g.shape != (3,):
            raise ValueError(f"gravity must have 3 entries, got shape {g.shape}")
        self._g = g
        self._joint = []
        self._body = []
        self._p_TJc = []  # Jc origin in the tool frame
        self._R_TJc = []
        self._m = []
        self._p_TScm = []  # tool COM in the tool frame
        self._I_Scm_T = []  # rotational inertia about the COM, in the tool frame
        context = plant.CreateDefaultContext()
        for i, (joint, tool) in enumerate(zip(handle.sensor_joints, handle.tool_bodies)):
            if joint.child_body().index() != tool.index():
                raise ValueError(
                    f"arm {handle.arm_names[i]!r}: sensor joint {joint.name()!r} must have the tool body "
                    f"{tool.name()!r} as its child, not {joint.child_body().name()!r}"
                )
            X_TJc = joint.frame_on_child().GetFixedPoseInBodyFrame()
            M = tool.CalcSpatialInertiaInBodyFrame(context)
            m = M.get_mass()
            p = M.get_com()
            I_To = M.CalcRotationalInertia().CopyToFullMatrix3()
            I_cm = I_To - m * (np.dot(p, p) * np.eye(3) - np.outer(p, p))
            self._joint.append(int(joint.index()))
            self._body.append(int(tool.index()))
            self._p_TJc.append(X_TJc.translation().copy())
            self._R_TJc.append(X_TJc.rotation().matrix().copy())
            self._m.append(m)
            self._p_TScm.append(p.copy())
            self._I_Scm_T.append(I_cm)
        self._p_TJc = np.array(self._p_TJc)
        self._R_TJc = np.array(self._R_TJc)
        self._m = np.array(self._m)
        self._p_TScm = np.array(self._p_TScm)
        self._I_Scm_T = np.array(self._I_Scm_T)
        ports = [
            self.DeclareAbstractInputPort("reaction_forces", AbstractValue.Make([SpatialForce()])),
            self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()])),
            self.DeclareAbstractInputPort("body_spatial_accelerations", AbstractValue.Make([SpatialAcceleration()])),
            self.DeclareAbstractInputPort("body_spatial_velocities", AbstractValue.Make([SpatialVelocity()])),
        ]
        self.DeclareVectorOutputPort(
            "measured_wrenches", 6 * self._k, self._calc, {self.input_port_ticket(p.get_index()) for p in ports}
        )

    def _calc(self, context, output: BasicVector):
        F_all = self.get_input_port(0).Eval(context)
        X_all = self.get_input_port(1).Eval(context)
        A_all = self.get_input_port(2).Eval(context)
        V_all = self.get_input_port(3).Eval(context)
        # Gather the k tools' quantities (one accessor call per object), then do the
        # Newton-Euler algebra batched.
        R = np.array([X_all[b].rotation().matrix() for b in self._body])
        F = np.array([F_all[j].get_coeffs() for j in self._joint])  # [torque; force] at Jc, in Jc
        F_rot, F_tr = F[:, :3], F[:, 3:]
        A = np.array([A_all[b].get_coeffs() for b in self._body])  # [alpha; a_To], world
        alpha, a_To = A[:, :3], A[:, 3:]
        w = np.array([V_all[b].rotational() for b in self._body])
        mv = lambda M, x: (M @ x[..., None])[..., 0]  # noqa: E731  batched matrix-vector
        # Reaction of the link on the tool, at Jc, expressed in W; shift to To.
        R_WJc = R @ self._R_TJc
        f_link = mv(R_WJc, F_tr)
        t_link = mv(R_WJc, F_rot) + cross(mv(R, self._p_TJc), f_link)
        # Tool momentum rate about To (world frame).
        m = self._m[:, None]
        p = mv(R, self._p_TScm)
        I_cm = R @ self._I_Scm_T @ np.swapaxes(R, 1, 2)
        a_cm = a_To + cross(alpha, p) + cross(w, cross(w, p))
        f_inertia = m * a_cm
        f_grav = m * self._g
        # t_grav - t_inertia = p x (f_grav - f_inertia) - (I_cm alpha + w x I_cm w)
        t_rest = cross(p, f_grav - f_inertia) - mv(I_cm, alpha) - cross(w, mv(I_cm, w))
        out = np.concatenate((f_link + f_grav - f_inertia, t_link + t_rest), axis=1)
        output.SetFromVector(out.reshape(-1))


def AddWristWrenchSensor(builder: DiagramBuilder, handle: CooperativePlant) -> WristWrenchSensor:
    """Adds a :class:`WristWrenchSensor` for handle's plant and wires its inputs.

    Returns:
        The sensor; its ``get_output_port()`` is ``measured_wrenches`` (6k).
    """
    plant = handle.plant
    sensor = builder.AddSystem(WristWrenchSensor(handle))
    sensor.set_name("wrist_wrench_sensor")
    builder.Connect(plant.get_reaction_forces_output_port(), sensor.GetInputPort("reaction_forces"))
    builder.Connect(plant.get_body_poses_output_port(), sensor.GetInputPort("body_poses"))
    builder.Connect(
        plant.get_body_spatial_accelerations_output_port(), sensor.GetInputPort("body_spatial_accelerations")
    )
    builder.Connect(plant.get_body_spatial_velocities_output_port(), sensor.GetInputPort("body_spatial_velocities"))
    return sensor
