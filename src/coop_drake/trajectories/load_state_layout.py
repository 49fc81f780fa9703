"""The desired load state vector: one description, used by the trajectories, the law and the systems.

Every trajectory evaluates, the trajectory source publishes, and the controller reads
(port ``desired_load_state``) the 19 numbers

    [p_d (3), quaternion (w, x, y, z) (4), v_d (3), ω_d (3), a_d (3), α_d (3)]

all in the world frame (``dR_d/dt = [ω_d]× R_d``): x_d, ẋ_d = [v_d; ω_d] and
ẍ_d = [a_d; α_d] of eqs. (29)–(34). :data:`DESIRED_LOAD_STATE` is that description;
the slices below and the numba views (``DESIRED_LOAD_STATE.numba_views``) are derived
from it, and so is Drake's ``namedview`` of the vector,
:data:`coop_drake.systems.trajectory_source.DesiredLoadState` (components named by
:data:`DESIRED_LOAD_STATE_COMPONENTS`: ``position_x`` … ``angular_acceleration_z``).

No pydrake (imports numerics only).
"""

from __future__ import annotations

from coop_drake.numerics.buffer_layout import BufferLayout

__all__ = [
    "DESIRED_LOAD_STATE",
    "DESIRED_LOAD_STATE_SIZE",
    "DESIRED_LOAD_STATE_COMPONENTS",
    "POSITION",
    "QUATERNION",
    "VELOCITY",
    "ANGULAR_VELOCITY",
    "ACCELERATION",
    "ANGULAR_ACCELERATION",
]

DESIRED_LOAD_STATE = BufferLayout("desired_load_state", [
    ("position", (3,), "p_d: desired position of the load's centre of mass, world frame (m)"),
    ("quaternion", (4,), "unit quaternion (w, x, y, z) of the desired orientation R_d"),
    ("velocity", (3,), "v_d = dp_d/dt (m/s)"),
    ("angular_velocity", (3,), "ω_d, world frame: dR_d/dt = [ω_d]× R_d (rad/s)"),
    ("acceleration", (3,), "a_d = dv_d/dt (m/s²)"),
    ("angular_acceleration", (3,), "α_d = dω_d/dt (rad/s²)"),
])
"""The desired load state x_d, ẋ_d, ẍ_d (eqs. 29–34) as one vector (no dimensions)."""

#: Its size, 19.
DESIRED_LOAD_STATE_SIZE = DESIRED_LOAD_STATE.size()

_SLICES = DESIRED_LOAD_STATE.slices()
#: Slices of its parts: p_d, quaternion (w, x, y, z), v_d, ω_d, a_d, α_d.
POSITION = _SLICES["position"]
QUATERNION = _SLICES["quaternion"]
VELOCITY = _SLICES["velocity"]
ANGULAR_VELOCITY = _SLICES["angular_velocity"]
ACCELERATION = _SLICES["acceleration"]
ANGULAR_ACCELERATION = _SLICES["angular_acceleration"]

#: One name per entry (``position_x``, ``quaternion_w`` …), for Drake's ``namedview``.
DESIRED_LOAD_STATE_COMPONENTS = DESIRED_LOAD_STATE.component_names(
    {name: ("wxyz" if name == "quaternion" else "xyz") for name in DESIRED_LOAD_STATE.names})
