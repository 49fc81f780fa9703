"""A scenario resolved once into what the plant layer builds from: plain values.

:func:`describe_plant` validates a :class:`~coop_drake.config.scenario.Scenario` and
resolves it once: the package folders (environment and ``packages:``), every model
reference to a file, every pose to a ``RigidTransform``, gravity to an array. The plant
layer (:func:`coop_drake.plant.cooperative_plant.AddCooperativePlant`, the controller's arm
plants, the initial inverse kinematics) reads a :class:`PlantDescription` and never
calls back into the scenario; a scenario given to them is described once at their entry.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.math import RigidTransform

from coop_drake.config.model_files import make_parser
from coop_drake.config.scenario import Scenario
from coop_drake.errors import ArgumentTypeError
from coop_drake.numerics.checks import describe_type

__all__ = ["ArmDescription", "PlantDescription", "describe_plant"]


@dataclasses.dataclass(frozen=True)
class ArmDescription:
    """One arm of a :class:`PlantDescription` (the fields of
    :class:`~coop_drake.config.scenario.ArmSpec`, resolved).

    Attributes:
        name: the arm's name (its model instance name).
        model: the scenario's model reference, for messages.
        model_file: the resolved model file.
        X_WBase: the base body's pose in the world.
        X_LoadTool: the grasp pose (tool frame in the load frame).
        nominal_q: the nominal posture (empty: zeros).
        base_body, tool_body, sensor_joint, tool_frame: as in ``ArmSpec``.
        X_FrameTool: the added tool's pose in ``tool_frame`` (``ArmSpec.tool_offset``).
        tool_mass: the added tool's mass (kg).
    """

    name: str
    model: str
    model_file: str
    X_WBase: RigidTransform
    X_LoadTool: RigidTransform
    nominal_q: np.ndarray
    base_body: str
    tool_body: str
    sensor_joint: str
    tool_frame: str
    X_FrameTool: RigidTransform
    tool_mass: float


@dataclasses.dataclass(frozen=True)
class PlantDescription:
    """What the plant layer builds a scenario's plants from (:func:`describe_plant`).

    Attributes:
        name: the scenario's name.
        time_step: the discrete plant's step (s).
        gravity: (3,) the gravity vector (m/s²).
        arms: the arms in the stacked order.
        load_model, load_model_file: the load's model reference and resolved file.
        load_body: the load body's name.
        X_WLoad: the load's initial pose.
        package_folders: package name -> folder for the ``package://`` URLs in the models.
    """

    name: str
    time_step: float
    gravity: np.ndarray
    arms: tuple[ArmDescription, ...]
    load_model: str
    load_model_file: str
    load_body: str
    X_WLoad: RigidTransform
    package_folders: dict

    @property
    def num_arms(self) -> int:
        """k, the number of arms."""
        return len(self.arms)

    def parser(self, plant, auto_renaming: bool = True):
        """A Drake ``Parser`` for ``plant`` with the scenario's packages
        (:func:`coop_drake.config.model_files.make_parser`)."""
        return make_parser(plant, self.package_folders, auto_renaming=auto_renaming)


def describe_plant(scenario: Scenario | PlantDescription, validate: bool = True) -> PlantDescription:
    """The scenario validated and resolved once (a description is returned as it is).

    ``validate=False`` skips :meth:`Scenario.validate` (its model checks parse every model
    file): for a scenario known to be valid, or where the plant's own build reports the
    problem; the model references are resolved either way.

    Raises:
        ScenarioError: an invalid scenario (see :meth:`Scenario.validate`).
    """
    if not isinstance(scenario, (Scenario, PlantDescription)):
        raise ArgumentTypeError(f"scenario must be a Scenario (from load_scenario) or its PlantDescription, "
                                f"got {describe_type(scenario)}")
    if isinstance(scenario, PlantDescription):
        return scenario
    if validate:
        scenario.validate()
    packages = scenario.package_folders()
    arms = tuple(
        ArmDescription(
            name=arm.name, model=arm.model, model_file=scenario.arm_model_path(i, packages),
            X_WBase=arm.base_pose.to_rigid_transform(), X_LoadTool=arm.grasp_pose.to_rigid_transform(),
            nominal_q=np.asarray(arm.nominal_q, dtype=float), base_body=arm.base_body, tool_body=arm.tool_body,
            sensor_joint=arm.sensor_joint, tool_frame=arm.tool_frame, X_FrameTool=arm.tool_offset.to_rigid_transform(),
            tool_mass=float(arm.tool_mass))
        for i, arm in enumerate(scenario.arms))
    return PlantDescription(
        name=scenario.name, time_step=float(scenario.time_step), gravity=np.asarray(scenario.gravity, dtype=float),
        arms=arms, load_model=scenario.load.model, load_model_file=scenario.load_model_path(packages),
        load_body=scenario.load.body, X_WLoad=scenario.load.initial_pose.to_rigid_transform(),
        package_folders=dict(packages))
