"""The stacked arm order of any MultibodyPlant: which plant entries are arm i's q, q̇ and τ.

The controller works on stacked arm vectors (``q = [q_1; ...; q_k]``, the arm state
``[q; q̇]`` and ``τ = [τ_1; ...; τ_k]``); a plant orders its positions, velocities and
actuators its own way. :class:`ArmStack` is the map between the two, read from a
finalized plant and the arms' model instances (:meth:`ArmStack.from_plant`), for the
library's :class:`~coop_drake.plant.cooperative_plant.CooperativePlant` (which is an
``ArmStack``) and for a plant built directly in pydrake alike. The Drake systems
:class:`~coop_drake.plant.cooperative_plant.StackedArmState` and
:class:`~coop_drake.plant.cooperative_plant.StackedArmActuation` (and
:func:`~coop_drake.plant.cooperative_plant.AddStackedArmPorts`) take an ``ArmStack``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from coop_drake.errors import ConfigurationError

__all__ = ["ArmStack", "arm_joints", "model_instance", "check_finalized_plant"]


def check_finalized_plant(plant, what: str) -> None:
    """Raises :class:`ConfigurationError` naming ``what`` unless plant is a finalized
    (double) ``MultibodyPlant``."""
    if not isinstance(plant, MultibodyPlant):
        raise ConfigurationError(f"{what} needs a pydrake MultibodyPlant, got {type(plant).__name__}")
    if not plant.is_finalized():
        raise ConfigurationError(f"{what} needs a finalized MultibodyPlant: call plant.Finalize() first")


def model_instance(plant: MultibodyPlant, instance) -> ModelInstanceIndex:
    """The ``ModelInstanceIndex`` of ``instance`` (an index or a model instance name) in plant.

    Raises:
        ConfigurationError: no such model instance (listing the plant's instances).
    """
    names = [plant.GetModelInstanceName(ModelInstanceIndex(i)) for i in range(plant.num_model_instances())]
    if isinstance(instance, str):
        if instance not in names:
            raise ConfigurationError(f"the plant has no model instance named {instance!r} (it has {names})")
        return plant.GetModelInstanceByName(instance)
    if not isinstance(instance, ModelInstanceIndex):
        raise ConfigurationError(
            f"a model instance is a ModelInstanceIndex or a model instance name, got {type(instance).__name__}"
        )
    if not 0 <= int(instance) < plant.num_model_instances():
        raise ConfigurationError(f"the plant has no model instance {int(instance)} (it has {len(names)}: {names})")
    return instance


def arm_joints(plant: MultibodyPlant, instance: ModelInstanceIndex) -> list:
    """The movable joints of the arm model instance, in the plant's position order.

    Raises:
        ConfigurationError: a joint with other than one position and one velocity
            (naming the arm, i.e. the model instance, and the joint).
    """
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(instance)]
    movable = [j for j in joints if j.num_positions() > 0]
    for j in movable:
        if j.num_positions() != 1 or j.num_velocities() != 1:
            raise ConfigurationError(
                f"arm {plant.GetModelInstanceName(instance)!r}: joint {j.name()!r} has {j.num_positions()} "
                "positions; only 1-DOF (revolute/prismatic) arm joints are supported"
            )
    movable.sort(key=lambda j: j.position_start())
    return movable


@dataclass
class ArmStack:
    """The stacked arm order of a plant's arms (build it with :meth:`from_plant`).

    Attributes:
        plant: the finalized MultibodyPlant holding the arms.
        arm_instances: arm model instances, in stacked order.
        arm_names: their model instance names.
        num_joints: n_i per arm.
        n: total number of arm joints, sum n_i.
        q_slices: arm i's slice into the stacked q (and v, tau): q[q_slices[i]].
        plant_q_indices: per arm, indices into the plant's position vector, in
            the arm's joint order (plant_q[plant_q_indices[i]] == q_i).
        plant_v_indices: same into the plant's velocity vector.
        plant_x_indices: all arms, indices into the plant state [q_plant; v_plant]
            giving the stacked arm state [q; v] (2n).
        actuation_indices: per arm, indices into the plant's full actuation
            input vector, in the arm's joint order.
    """

    plant: MultibodyPlant
    arm_instances: list
    arm_names: list[str]
    num_joints: list[int]
    n: int
    q_slices: list[slice]
    plant_q_indices: list[np.ndarray]
    plant_v_indices: list[np.ndarray]
    plant_x_indices: np.ndarray
    actuation_indices: list[np.ndarray]

    @classmethod
    def from_plant(cls, plant: MultibodyPlant, arm_instances: Sequence, arm_plants: Sequence | None = None) -> ArmStack:
        """The stacked order of the arms ``arm_instances`` of ``plant``.

        Arm i's joints are its model instance's movable joints, each with exactly one
        actuator. Their order within the arm is that of ``arm_plants[i]`` (the
        controller's model of arm i, e.g. from
        :func:`~coop_drake.plant.arm_model.arm_controller_plants`), matched by joint
        name, so that the stacked vectors agree joint by joint with the controller;
        without ``arm_plants``, the plant's own position order.

        Args:
            plant: a finalized MultibodyPlant.
            arm_instances: per arm, its ModelInstanceIndex or model instance name, in
                the stacked order.
            arm_plants: optional, per arm, the controller's arm plant.

        Raises:
            ConfigurationError: not a finalized plant; no arm, an unknown or repeated
                model instance; an arm joint that is not 1-DOF or has no or several
                actuators; an arm plant whose movable joints are not the arm's (all
                naming the arm and the joint).
        """
        check_finalized_plant(plant, "ArmStack.from_plant")
        if isinstance(arm_instances, (str, ModelInstanceIndex)) or len(arm_instances) == 0:
            raise ConfigurationError("arm_instances must list the arms' model instances, one per arm (at least one)")
        instances = [model_instance(plant, a) for a in arm_instances]
        names = [plant.GetModelInstanceName(a) for a in instances]
        if len(set(names)) != len(names):
            raise ConfigurationError(f"arm_instances lists a model instance twice: {names}")
        if arm_plants is not None and len(arm_plants) != len(instances):
            raise ConfigurationError(f"{len(instances)} arm instances but {len(arm_plants)} arm plants")
        num_joints, q_slices, plant_q, plant_v, act = [], [], [], [], []
        start = 0
        for i, (name, instance) in enumerate(zip(names, instances)):
            joints = arm_joints(plant, instance)
            if arm_plants is not None:
                joints = _in_arm_plant_order(joints, arm_plants[i], name)
            qi, vi, ai = [], [], []
            for j in joints:
                qi.append(j.position_start())
                vi.append(j.velocity_start())
                actuators = [
                    plant.get_joint_actuator(a)
                    for a in plant.GetJointActuatorIndices(instance)
                    if plant.get_joint_actuator(a).joint().index() == j.index()
                ]
                if len(actuators) != 1:
                    raise ConfigurationError(
                        f"arm {name!r}: joint {j.name()!r} has {len(actuators)} actuators, need exactly 1 "
                        "(add an <effort> limit in the model)"
                    )
                ai.append(actuators[0].input_start())
            n_i = len(qi)
            num_joints.append(n_i)
            q_slices.append(slice(start, start + n_i))
            start += n_i
            plant_q.append(np.asarray(qi, dtype=int))
            plant_v.append(np.asarray(vi, dtype=int))
            act.append(np.asarray(ai, dtype=int))
        nq = plant.num_positions()
        return cls(
            plant=plant,
            arm_instances=instances,
            arm_names=names,
            num_joints=num_joints,
            n=start,
            q_slices=q_slices,
            plant_q_indices=plant_q,
            plant_v_indices=plant_v,
            plant_x_indices=np.concatenate(plant_q + [nq + idx for idx in plant_v]),
            actuation_indices=act,
        )

    @property
    def k(self) -> int:
        """Number of arms."""
        return len(self.arm_names)

    def arm_state(self, plant_state: np.ndarray) -> np.ndarray:
        """Returns the stacked arm state [q; v] (2n) from the plant state [q_plant; v_plant]."""
        plant_state = np.asarray(plant_state)
        if plant_state.shape != (self.plant.num_multibody_states(),):
            raise ValueError(
                f"plant state has shape {plant_state.shape}, expected ({self.plant.num_multibody_states()},)"
            )
        return plant_state[self.plant_x_indices]

    def arm_positions(self, plant_context) -> np.ndarray:
        """Returns the stacked q (n) from a plant context."""
        return self.plant.GetPositions(plant_context)[np.concatenate(self.plant_q_indices)]

    def arm_velocities(self, plant_context) -> np.ndarray:
        """Returns the stacked v (n) from a plant context."""
        return self.plant.GetVelocities(plant_context)[np.concatenate(self.plant_v_indices)]

    def set_arm_positions(self, plant_context, q: np.ndarray) -> None:
        """Sets the stacked arm positions q (n) in a plant context."""
        q = self._check(q, self.n, "stacked arm positions q")
        full = self.plant.GetPositions(plant_context).copy()
        full[np.concatenate(self.plant_q_indices)] = q
        self.plant.SetPositions(plant_context, full)

    def set_arm_velocities(self, plant_context, v: np.ndarray) -> None:
        """Sets the stacked arm velocities v (n) in a plant context."""
        v = self._check(v, self.n, "stacked arm velocities v")
        full = self.plant.GetVelocities(plant_context).copy()
        full[np.concatenate(self.plant_v_indices)] = v
        self.plant.SetVelocities(plant_context, full)

    def actuation_from_stacked(self, tau: np.ndarray) -> np.ndarray:
        """Maps stacked arm torques tau (n) to the plant's full actuation vector."""
        tau = self._check(tau, self.n, "stacked arm torques tau")
        u = np.zeros(self.plant.num_actuated_dofs())
        for i, s in enumerate(self.q_slices):
            u[self.actuation_indices[i]] = tau[s]
        return u

    @staticmethod
    def _check(x, size, what):
        x = np.asarray(x, dtype=float)
        if x.shape != (size,):
            raise ValueError(f"{what} has shape {x.shape}, expected ({size},)")
        return x


def _in_arm_plant_order(joints: list, arm_plant: MultibodyPlant, arm_name: str) -> list:
    """The arm's joints (of the plant) reordered as the movable joints of its controller
    plant, matched by name."""
    check_finalized_plant(arm_plant, f"arm {arm_name!r}: the arm plant")
    by_name = {j.name(): j for j in joints}
    model = sorted((arm_plant.get_joint(j) for j in arm_plant.GetJointIndices()
                    if arm_plant.get_joint(j).num_positions() > 0), key=lambda j: j.position_start())
    model_names = [j.name() for j in model]
    if sorted(model_names) != sorted(by_name):
        raise ConfigurationError(
            f"arm {arm_name!r}: its arm plant's movable joints {model_names} are not the arm's {list(by_name)} "
            "(build the arm plant from the arm's own model file)"
        )
    return [by_name[name] for name in model_names]
