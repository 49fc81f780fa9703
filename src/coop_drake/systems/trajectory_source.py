"""The desired load trajectory as a Drake source system, and Drake's named view of its output."""

from __future__ import annotations

from typing import Any

from pydrake.common.containers import namedview
from pydrake.systems.framework import LeafSystem, OutputPort

from coop_drake.trajectories.load_state_layout import DESIRED_LOAD_STATE_COMPONENTS, DESIRED_LOAD_STATE_SIZE
from coop_drake.trajectories.load_trajectory import LoadTrajectory

__all__ = ["DesiredLoadState", "LoadTrajectorySource", "AddLoadTrajectorySource"]

DesiredLoadState = namedview("DesiredLoadState", DESIRED_LOAD_STATE_COMPONENTS)
"""Drake ``namedview`` of a ``desired_load_state`` vector (the output of
:class:`LoadTrajectorySource`, the input of
:class:`~coop_drake.systems.controller.AdaptiveCooperativeController`), generated from
:data:`coop_drake.trajectories.load_state_layout.DESIRED_LOAD_STATE`: its components are
``position_x/y/z``, ``quaternion_w/x/y/z``, ``velocity_x/y/z``, ``angular_velocity_x/y/z``,
``acceleration_x/y/z`` and ``angular_acceleration_x/y/z``. It aliases the vector it wraps::

    x_d = DesiredLoadState(port.Eval(context))
    x_d.position_z, x_d.quaternion_w
    x_d = DesiredLoadState.Zero(); x_d.quaternion_w = 1.0; port.FixValue(context, x_d[:])
"""


class LoadTrajectorySource(LeafSystem):
    """Drake source system publishing a :class:`LoadTrajectory` (time-dependent only).

    .. pydrake_system::

        name: LoadTrajectorySource
        output_ports:
        - desired_load_state

    Output ports:
        desired_load_state: (19) ``[p_d (3), quaternion w, x, y, z (4),
            v_d (3), omega_d (3), a_d (3), alpha_d (3)]``, all world frame, evaluated
            at the context time (depends on time only); see :data:`DesiredLoadState`
            for its components by name (and :meth:`desired_load_state`).

    Args:
        trajectory: the :class:`LoadTrajectory` to publish.
    """

    def __init__(self, trajectory: LoadTrajectory):
        super().__init__()
        if not isinstance(trajectory, LoadTrajectory):
            raise ValueError(f"trajectory must be a LoadTrajectory; got {type(trajectory)}")
        self._trajectory = trajectory
        self._desired_load_state_port = self.DeclareVectorOutputPort(
            "desired_load_state", DESIRED_LOAD_STATE_SIZE, self._calc, prerequisites_of_calc={self.time_ticket()}
        )

    def get_desired_load_state_output_port(self) -> OutputPort:
        """``desired_load_state`` (19): the trajectory at the context time."""
        return self._desired_load_state_port

    @property
    def trajectory(self) -> LoadTrajectory:
        """The published trajectory."""
        return self._trajectory

    def desired_load_state(self, context) -> Any:  # a DesiredLoadState: a class made at run time
        """The output at ``context`` (this system's context) as a :data:`DesiredLoadState`."""
        return DesiredLoadState(self.get_output_port().Eval(context))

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
