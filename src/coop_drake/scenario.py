"""Typed scenario description, loaded from YAML.

A scenario names the arms (model file, base pose, grasp pose on the load, a
nominal joint posture for the inverse kinematics), the load (model file, body,
initial pose), the time step and gravity. See README.md for the schema and an
example. Load one with :func:`load_scenario`.

The dataclasses are plain Python dataclasses read with
:func:`pydrake.common.yaml.yaml_load_typed`; unknown or misspelled keys are
rejected with a message that names the key and where it is. New fields can be
added to :class:`Scenario` (with defaults) without breaking existing files.
"""



import dataclasses
import difflib
import os
import typing
from dataclasses import dataclass, field

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw

from coop_drake.controller_config import ControllerConfig
from coop_drake.model_files import model_path, scenario_path
from coop_drake.trajectory_config import TrajectoryConfig

__all__ = ["Pose", "ArmSpec", "LoadSpec", "Scenario", "ScenarioError", "load_scenario", "MAX_TIME_STEP"]

#: Largest accepted simulation time step, in seconds.
MAX_TIME_STEP = 0.01
#: Two arm bases closer than this (m) are taken to coincide.
MIN_BASE_SEPARATION = 0.05


class ScenarioError(ValueError):
    """A scenario file or object is invalid; the message says what and where."""


@dataclass
class Pose:
    """A rigid pose: position ``xyz`` in metres, orientation ``rpy_deg`` in degrees.

    The rotation is ``R = Rz(yaw) Ry(pitch) Rx(roll)`` with ``rpy_deg = [roll,
    pitch, yaw]`` (Drake's and URDF's convention).
    """

    xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def check(self, where: str) -> None:
        """Raises ScenarioError unless xyz and rpy_deg are finite 3-vectors."""
        for key in ("xyz", "rpy_deg"):
            value = getattr(self, key)
            if len(value) != 3 or not np.all(np.isfinite(np.asarray(value, dtype=float))):
                raise ScenarioError(f"{where}.{key} must be 3 finite numbers, got {list(value)}")

    def to_rigid_transform(self) -> RigidTransform:
        """Returns the pose as a Drake RigidTransform."""
        rpy = RollPitchYaw(np.deg2rad(np.asarray(self.rpy_deg, dtype=float)))
        return RigidTransform(rpy, np.asarray(self.xyz, dtype=float))


@dataclass
class ArmSpec:
    """One arm.

    Attributes:
        name: unique name; also the arm's model instance name in the plant.
        model: shipped model file name (see ``coop-drake list``) or a path.
        base_pose: pose of the arm's base body in the world.
        grasp_pose: pose of the arm's tool frame in the LOAD body frame
            (``X_LoadTool``); the weld constraint holds the tool there.
        nominal_q: nominal joint posture (model units: rad or m), the cost
            target of the initial inverse kinematics; empty means zeros.
        base_body: body welded to the world; empty means the model's first body.
        tool_body: the body carrying the weld constraint (the grasp frame is its
            body frame).
        sensor_joint: the fixed joint between the last link and the tool whose
            reaction is the wrist force/torque measurement.
    """

    name: str = ""
    model: str = "iiwa14.sdf"
    base_pose: Pose = field(default_factory=Pose)
    grasp_pose: Pose = field(default_factory=Pose)
    nominal_q: list[float] = field(default_factory=list)
    base_body: str = ""
    tool_body: str = "tool"
    sensor_joint: str = "wrist_ft_sensor"


@dataclass
class LoadSpec:
    """The load (a single free body).

    Attributes:
        model: shipped model file name or a path.
        body: name of the load body; its frame origin must be its centre of mass.
        initial_pose: pose of the load body frame in the world at t = 0.
    """

    model: str = "box_load.sdf"
    body: str = "load"
    initial_pose: Pose = field(default_factory=Pose)


@dataclass
class Scenario:
    """A cooperative-manipulation scenario.

    Attributes:
        name: a label (defaults to the file stem when loaded from a file).
        description: free text.
        arms: the k >= 1 arms, in the stacked order used everywhere.
        load: the load.
        time_step: discrete plant time step (s), in (0, 0.01].
        gravity: gravity vector in the world (m/s^2).
        duration: default length of a simulation run (s), > 0.
        controller: gains, weighting and initial estimate of the adaptive
            controller (:class:`coop_drake.controller_config.ControllerConfig`).
        trajectory: the desired load motion
            (:class:`coop_drake.trajectory_config.TrajectoryConfig`).
    """

    name: str = ""
    description: str = ""
    arms: list[ArmSpec] = field(default_factory=list)
    load: LoadSpec = field(default_factory=LoadSpec)
    time_step: float = 1e-3
    gravity: list[float] = field(default_factory=lambda: [0.0, 0.0, -9.81])
    duration: float = 6.0
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)

    @property
    def num_arms(self) -> int:
        return len(self.arms)

    def arm_model_path(self, i: int) -> str:
        """Returns the resolved model file path of arm i."""
        return model_path(self.arms[i].model)

    def load_model_path(self) -> str:
        """Returns the resolved model file path of the load."""
        return model_path(self.load.model)

    def validate(self) -> "Scenario":
        """Checks the scenario; raises ScenarioError naming the problem. Returns self."""
        label = f"scenario {self.name!r}" if self.name else "scenario"
        if not (np.isfinite(self.time_step) and 0.0 < self.time_step <= MAX_TIME_STEP):
            raise ScenarioError(
                f"{label}: time_step must be in (0, {MAX_TIME_STEP}] s, got {self.time_step}"
            )
        if not (np.isfinite(self.duration) and self.duration > 0.0):
            raise ScenarioError(f"{label}: duration must be > 0 s, got {self.duration}")
        if len(self.gravity) != 3 or not np.all(np.isfinite(self.gravity)):
            raise ScenarioError(f"{label}: gravity must be 3 finite numbers, got {list(self.gravity)}")
        if len(self.arms) < 1:
            raise ScenarioError(f"{label}: needs at least one arm, got none")
        seen: dict[str, int] = {}
        for i, arm in enumerate(self.arms):
            where = f"{label}: arms[{i}]"
            if not arm.name or "::" in arm.name:
                raise ScenarioError(f"{where}: name must be a non-empty string without '::', got {arm.name!r}")
            if arm.name in seen:
                raise ScenarioError(f"{label}: duplicate arm name {arm.name!r} (arms[{seen[arm.name]}] and arms[{i}])")
            seen[arm.name] = i
            where = f"{label}: arm {arm.name!r}"
            arm.base_pose.check(f"{where}.base_pose")
            arm.grasp_pose.check(f"{where}.grasp_pose")
            if not np.all(np.isfinite(np.asarray(arm.nominal_q, dtype=float))):
                raise ScenarioError(f"{where}.nominal_q must be finite, got {list(arm.nominal_q)}")
            try:
                model_path(arm.model)
            except FileNotFoundError as e:
                raise ScenarioError(f"{where}: model file missing: {e}") from None
        for i in range(len(self.arms)):
            for j in range(i):
                d = np.linalg.norm(np.subtract(self.arms[i].base_pose.xyz, self.arms[j].base_pose.xyz))
                if d < MIN_BASE_SEPARATION:
                    raise ScenarioError(
                        f"{label}: the bases of arms {self.arms[j].name!r} and {self.arms[i].name!r} coincide "
                        f"({d:.3g} m apart, need >= {MIN_BASE_SEPARATION} m)"
                    )
        self.load.initial_pose.check(f"{label}: load.initial_pose")
        if not self.load.body:
            raise ScenarioError(f"{label}: load.body must name the load body")
        try:
            model_path(self.load.model)
        except FileNotFoundError as e:
            raise ScenarioError(f"{label}: load model file missing: {e}") from None
        return self


def _field_types(cls) -> dict[str, typing.Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _check_keys(data, schema, where: str, source: str) -> None:
    """Walks raw YAML data against the dataclass schema; rejects unknown keys."""
    if dataclasses.is_dataclass(schema):
        if data is None:
            return
        if not isinstance(data, dict):
            raise ScenarioError(f"{source}: {where or 'top level'} must be a mapping, got {data!r}")
        types = _field_types(schema)
        for key, value in data.items():
            if key not in types:
                close = difflib.get_close_matches(str(key), list(types), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                known = ", ".join(types)
                raise ScenarioError(
                    f"{source}: unknown key {key!r} in {where or 'the top level'}{hint}; known keys: {known}"
                )
            _check_keys(value, types[key], f"{where}.{key}" if where else str(key), source)
    elif typing.get_origin(schema) is list:
        (item,) = typing.get_args(schema)
        if isinstance(data, list):
            for i, value in enumerate(data):
                _check_keys(value, item, f"{where}[{i}]", source)


def load_scenario(name_or_path: str | os.PathLike) -> Scenario:
    """Loads and validates a scenario.

    Args:
        name_or_path: a shipped scenario name (``coop-drake list``) or a path
            to a YAML file.

    Returns:
        The validated Scenario; its ``name`` defaults to the file stem.

    Raises:
        FileNotFoundError: the scenario file does not exist.
        ScenarioError: unknown key, wrong type or invalid value (the message
            names the key and the file).
    """
    path = scenario_path(name_or_path)
    with open(path, encoding="utf-8") as f:
        text = f.read()
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{path}: not valid YAML: {e}") from None
    _check_keys(raw, Scenario, "", path)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except (RuntimeError, ValueError, TypeError, AssertionError) as e:
        raise ScenarioError(f"{path}: {e}") from None
    if not scenario.name:
        scenario.name = os.path.splitext(os.path.basename(path))[0]
    return scenario.validate()
