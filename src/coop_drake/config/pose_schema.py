"""Drake's ``pydrake.common.schema.Transform`` form of a pose in a scenario file.

Besides the project's ``{xyz: [...], rpy_deg: [...]}``, a pose may be written as
Drake users write a ``schema.Transform``::

    base_pose:
      translation: [-0.6, 0.0, 0.0]
      rotation: !Rpy { deg: [0.0, 0.0, 90.0] }

with ``rotation`` one of the deterministic ``schema.Rotation`` variants, chosen by
its YAML tag: ``!Rpy {deg: [roll, pitch, yaw]}``, ``!AngleAxis {angle_deg: θ, axis:
[x, y, z]}`` or ``!Identity {}``. The dataclasses below are those variants (named
as Drake's, so the same tags select them); :func:`rotation_rpy_deg` turns one into
the ``rpy_deg`` of :class:`coop_drake.config.scenario.Pose`. Random rotations
(``!Uniform``) and ``base_frame`` have no meaning for a scenario's fixed poses and
are refused by the loader.
"""

# No "from __future__ import annotations": Drake's yaml_load_typed reads the field types
# from dataclasses.fields(), which would then be strings.

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis as DrakeAngleAxis
from pydrake.math import RollPitchYaw, RotationMatrix


@dataclass
class Rpy:
    """``!Rpy {deg: [roll, pitch, yaw]}``: R = Rz(yaw) Ry(pitch) Rx(roll), in degrees."""

    deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class AngleAxis:
    """``!AngleAxis {angle_deg: θ, axis: [x, y, z]}``: a rotation by θ degrees about ``axis``
    (normalised; it must not be zero)."""

    angle_deg: float = 0.0
    axis: list[float] = field(default_factory=lambda: [0.0, 0.0, 1.0])


@dataclass
class Identity:
    """``!Identity {}``: no rotation."""


#: The YAML tags of a pose's ``rotation`` (Drake's ``schema.Rotation`` variants, deterministic ones).
ROTATION_TAGS = {"!Rpy": Rpy, "!AngleAxis": AngleAxis, "!Identity": Identity}
#: A pose's keys in each of the two forms.
PROJECT_POSE_KEYS, TRANSFORM_POSE_KEYS = ("xyz", "rpy_deg"), ("translation", "rotation")


def rotation_rpy_deg(rotation, where: str) -> list[float]:
    """``[roll, pitch, yaw]`` in degrees of a :class:`Rpy`, :class:`AngleAxis` or
    :class:`Identity` (``where`` names the pose in error messages).

    Raises:
        ValueError: a value that is not 3 finite numbers, a zero axis, or another type.
    """
    if isinstance(rotation, Identity):
        return [0.0, 0.0, 0.0]
    if isinstance(rotation, Rpy):
        deg = np.asarray(rotation.deg, dtype=float)
        if deg.shape != (3,) or not np.all(np.isfinite(deg)):
            raise ValueError(f"{where}.rotation: !Rpy deg must be 3 finite numbers, got {list(rotation.deg)}")
        return [float(x) for x in deg]
    if isinstance(rotation, AngleAxis):
        axis = np.asarray(rotation.axis, dtype=float)
        angle = float(rotation.angle_deg)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or not np.linalg.norm(axis) > 0 \
                or not math.isfinite(angle):
            raise ValueError(f"{where}.rotation: !AngleAxis needs a finite angle_deg and a nonzero axis of 3 "
                             f"finite numbers, got angle_deg {rotation.angle_deg}, axis {list(rotation.axis)}")
        R = RotationMatrix(DrakeAngleAxis(math.radians(angle), axis / np.linalg.norm(axis)))
        return [float(x) for x in np.degrees(RollPitchYaw(R).vector())]
    raise ValueError(f"{where}.rotation must be one of {', '.join(ROTATION_TAGS)} (Drake's schema.Rotation), "
                     f"got {rotation!r}")
