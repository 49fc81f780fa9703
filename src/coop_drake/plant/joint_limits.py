"""Each arm joint's name and limits (position, speed, effort), read from the arm's model.

The stacked joint order of the package (see :mod:`coop_drake.plant.cooperative_plant`)
is arm by arm, each arm in the position order of its controller plant
(:func:`coop_drake.plant.cooperative_plant.arm_controller_plant`).
:func:`stacked_joint_limits` lists the joints in that order, so entry ``j`` of a
stacked vector (q, q̇, τ) belongs to ``limits[j]``; messages name a joint as
:meth:`JointLimits.describe` does (``arm 'right', joint 'iiwa_joint_6'``) instead
of by its stacked index.
"""

from __future__ import annotations

import dataclasses
import math

from pydrake.multibody.plant import MultibodyPlant

__all__ = ["JointLimits", "arm_joint_limits", "stacked_joint_limits", "describe_stacked_joint"]


@dataclasses.dataclass(frozen=True)
class JointLimits:
    """One arm joint and the limits its model declares.

    Attributes:
        arm: the arm's name (from the scenario).
        joint: the joint's name (from the model), e.g. ``iiwa_joint_4``.
        prismatic: True for a prismatic joint (m, m/s, N), False for a revolute
            one (rad, rad/s, N·m).
        position_lower, position_upper: position limits (−inf/inf: none).
        velocity_limit: the speed limit, min(−lower, upper) of the model's velocity
            limits (inf: none).
        effort_limit: the actuator's effort limit (inf: none or no actuator).
    """

    arm: str
    joint: str
    prismatic: bool
    position_lower: float
    position_upper: float
    velocity_limit: float
    effort_limit: float

    @property
    def name(self) -> str:
        """``arm/joint``, e.g. ``left/iiwa_joint_4``."""
        return f"{self.arm}/{self.joint}"

    def describe(self) -> str:
        """``arm 'right', joint 'iiwa_joint_6'`` (for messages)."""
        return f"arm {self.arm!r}, joint {self.joint!r}"

    @property
    def position_unit(self) -> str:
        return "m" if self.prismatic else "rad"

    @property
    def velocity_unit(self) -> str:
        return "m/s" if self.prismatic else "rad/s"

    @property
    def effort_unit(self) -> str:
        return "N" if self.prismatic else "N·m"


def arm_joint_limits(plant: MultibodyPlant, arm_name: str) -> list[JointLimits]:
    """The joints of an arm-only plant (an arm controller plant), in its position order.

    Args:
        plant: a finalized plant holding one arm (every movable joint 1-DOF, as
            :func:`~coop_drake.plant.cooperative_plant.arm_controller_plant` checks).
        arm_name: the arm's name, carried into each entry.

    Returns:
        One :class:`JointLimits` per generalized position.

    Raises:
        ValueError: a movable joint with more than one position (naming it), or
            positions not covered by 1-DOF joints.
    """
    effort = {}
    for a in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(a)
        effort[int(actuator.joint().index())] = float(actuator.effort_limit())
    by_position = {}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_positions() == 0:
            continue
        if joint.num_positions() != 1 or joint.num_velocities() != 1:
            raise ValueError(f"arm {arm_name!r}: joint {joint.name()!r} has {joint.num_positions()} positions; "
                             "only 1-DOF joints have per-joint limits")
        v_lo, v_hi = float(joint.velocity_lower_limits()[0]), float(joint.velocity_upper_limits()[0])
        by_position[joint.position_start()] = JointLimits(
            arm=arm_name,
            joint=joint.name(),
            prismatic=joint.type_name() == "prismatic",
            position_lower=float(joint.position_lower_limits()[0]),
            position_upper=float(joint.position_upper_limits()[0]),
            velocity_limit=min(-v_lo, v_hi),
            effort_limit=effort.get(int(joint.index()), math.inf),
        )
    if sorted(by_position) != list(range(plant.num_positions())):
        raise ValueError(f"arm {arm_name!r}: the 1-DOF joints do not cover the plant's "
                         f"{plant.num_positions()} positions")
    return [by_position[p] for p in range(plant.num_positions())]


def stacked_joint_limits(arm_plants, arm_names) -> list[JointLimits]:
    """Every arm's :func:`arm_joint_limits`, in the stacked joint order (arm by arm)."""
    if len(arm_plants) != len(arm_names):
        raise ValueError(f"{len(arm_plants)} arm plants but {len(arm_names)} arm names")
    return [lim for plant, name in zip(arm_plants, arm_names) for lim in arm_joint_limits(plant, name)]


def describe_stacked_joint(limits, j: int) -> str:
    """``arm 'right', joint 'iiwa_joint_6'`` for stacked index j (``stacked joint j`` if
    ``limits`` does not cover it, e.g. an empty list)."""
    if 0 <= j < len(limits):
        return limits[j].describe()
    return f"stacked joint {j}"
