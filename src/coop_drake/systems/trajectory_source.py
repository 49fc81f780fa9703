"""The desired load trajectory as a Drake source system."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem, OutputPort

from coop_drake.trajectories.load_trajectory import STATE_SIZE, LoadTrajectory

__all__ = ["LoadTrajectorySource", "AddLoadTrajectorySource"]


class LoadTrajectorySource(LeafSystem):
    """Drake source system publishing a :class:`LoadTrajectory` (time-dependent only).

    .. pydrake_system::

        name: LoadTrajectorySource
        output_ports:
        - desired_load_state

    Output ports:
        desired_load_state: (19) ``[p_d (3), quaternion w, x, y, z (4),
            v_d (3), omega_d (3), a_d (3), alpha_d (3)]``, all world frame, evaluated
            at the context time (depends on time only).

    Args:
        trajectory: the :class:`LoadTrajectory` to publish.
    """

    def __init__(self, trajectory: LoadTrajectory):
        super().__init__()
        if not isinstance(trajectory, LoadTrajectory):
            raise ValueError(f"trajectory must be a LoadTrajectory; got {type(trajectory)}")
        self._trajectory = trajectory
        self._desired_load_state_port = self.DeclareVectorOutputPort(
            "desired_load_state", STATE_SIZE, self._calc, prerequisites_of_calc={self.time_ticket()}
        )

    def get_desired_load_state_output_port(self) -> OutputPort:
        """``desired_load_state`` (19): the trajectory at the context time."""
        return self._desired_load_state_port

    @property
    def trajectory(self) -> LoadTrajectory:
        """The published trajectory."""
        return self._trajectory

    def _calc(self, context, output):
        self._trajectory._fill(context.get_time(), output.get_mutable_value())


def AddLoadTrajectorySource(builder, trajectory: LoadTrajectory,
                            name: str = "load_trajectory") -> LoadTrajectorySource:
    """Add a :class:`LoadTrajectorySource` to ``builder`` and return it.

    Args:
        builder: a ``pydrake.systems.framework.DiagramBuilder``.
        trajectory: the :class:`LoadTrajectory`.
        name: system name.
    """
    source = builder.AddSystem(LoadTrajectorySource(trajectory))
    source.set_name(name)
    return source

