"""Sensor faults and model errors inserted between the plant's sensors and the controller.

The systems here sit on the measurement paths of the closed loop of
:func:`coop_drake.app.simulation.build_simulation`::

    WristWrenchSensor ──F_e──▶ WrenchSensorFault ──F_e + noise + bias──▶ controller
    StackedArmState ──[q; q̇]──▶ JointVelocityNoise ──[q; q̇ + noise]──▶ controller

Sampling rule. The noise is a discrete state drawn once per plant step (a
periodic discrete update with the plant's period, at the same instants as the
plant's own step) and held over the step. Drake's simulator evaluates the
controller twice per step (its state derivative right after the plant step,
its actuation at the start of the next one); both evaluations see the same
sample, as a real sampled sensor would deliver. Sample j is drawn from
``numpy.random.default_rng((seed, j))``: a run is reproducible and independent
of how often the output ports are evaluated.

:class:`coop_drake.config.fault_config.FaultConfig` describes every fault of the
robustness study (:mod:`coop_drake.app.robustness`).
"""

import math

import numpy as np
from pydrake.systems.framework import BasicVector, InputPort, LeafSystem, OutputPort

__all__ = ["WrenchSensorFault", "JointVelocityNoise", "perturbed_grasp_poses"]


class _HeldNoise(LeafSystem):
    """Base: y = u + std ⊙ ξ_j + bias with ξ_j ~ N(0, I) drawn at every period and held.

    Discrete state: [j; ξ_j] (the sample counter and the held sample).

    One input and one output port, both named ``port_name``; the subclasses name
    their getters after it.
    """

    def __init__(self, port_name: str, size: int, std: np.ndarray, bias: np.ndarray, period: float, seed: int):
        super().__init__()
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be > 0 s, got {period}")
        std = np.asarray(std, dtype=float).reshape(-1)
        bias = np.asarray(bias, dtype=float).reshape(-1)
        if std.shape != (size,) or bias.shape != (size,):
            raise ValueError(f"std and bias must have {size} entries, got {std.size} and {bias.size}")
        if not (np.all(np.isfinite(std)) and np.all(std >= 0) and np.all(np.isfinite(bias))):
            raise ValueError("std must be finite and >= 0, bias finite")
        self._size = size
        self._std = std
        self._bias = bias
        self._seed = int(seed)
        self._active = np.flatnonzero(std > 0)
        self._in = self.DeclareVectorInputPort(port_name, size)
        x0 = np.concatenate(([0.0], self._draw(0)))
        self._xd = self.DeclareDiscreteState(BasicVector(x0))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self._out = self.DeclareVectorOutputPort(
            port_name, size, self._calc, {self.input_port_ticket(self._in.get_index()), self.xd_ticket()}
        )

    def _draw(self, j: int) -> np.ndarray:
        xi = np.zeros(self._size)
        if self._active.size:
            xi[self._active] = np.random.default_rng((self._seed, int(j))).standard_normal(self._active.size)
        return xi

    def _update(self, context, discrete_state) -> None:
        j = int(context.get_discrete_state(self._xd).GetAtIndex(0)) + 1
        discrete_state.get_mutable_vector(self._xd).SetFromVector(np.concatenate(([float(j)], self._draw(j))))

    def held_sample(self, context) -> np.ndarray:
        """The noise currently added (std ⊙ ξ + bias)."""
        return self._std * context.get_discrete_state(self._xd).CopyToVector()[1:] + self._bias

    def _calc(self, context, output) -> None:
        u = self._in.Eval(context)
        output.SetFromVector(u + self.held_sample(context))


class WrenchSensorFault(_HeldNoise):
    """Noise and bias on the wrist force/torque measurements of chosen arms.

    .. pydrake_system::

        name: WrenchSensorFault
        input_ports:
        - measured_wrenches
        output_ports:
        - measured_wrenches

    Input ports:
        measured_wrenches: (6k) true F_e = [F_e1; …; F_ek], [f; η] per arm
            (from :class:`coop_drake.systems.wrist_sensor.WristWrenchSensor`).

    Output ports:
        measured_wrenches: (6k) F_e + noise + bias: for each faulty arm i,
            ``force_std·ξ`` on f_i, ``torque_std·ξ`` on η_i (ξ standard normal,
            drawn once per ``period`` and held) plus ``bias``; other arms pass
            through unchanged.

    State (discrete, period ``period``): [sample counter; ξ (6k)].

    Args:
        num_arms: k.
        force_std: noise standard deviation per force component (N).
        torque_std: noise standard deviation per moment component (N·m).
        bias: constant [f (3); η (3)] bias added on each faulty arm.
        arms: indices of the faulty arms (None: all).
        period: sampling period (s), the plant's time step.
        seed: noise seed.
    """

    def __init__(self, num_arms: int, force_std: float = 0.0, torque_std: float = 0.0, bias=None,
                 arms=None, *, period: float, seed: int = 0):
        k = int(num_arms)
        arms = list(range(k)) if arms is None else [int(i) for i in arms]
        for i in arms:
            if not 0 <= i < k:
                raise ValueError(f"faulty arm index {i} out of range for {k} arms")
        bias = np.zeros(6) if bias is None else np.asarray(bias, dtype=float).reshape(-1)
        if bias.shape != (6,):
            raise ValueError(f"bias must have 6 entries [f; eta], got {bias.size}")
        std = np.zeros((k, 6))
        b = np.zeros((k, 6))
        std[arms, :3] = force_std
        std[arms, 3:] = torque_std
        b[arms] = bias
        self.faulty_arms = arms
        super().__init__("measured_wrenches", 6 * k, std.reshape(-1), b.reshape(-1), period, seed)

    def get_measured_wrenches_input_port(self) -> InputPort:
        """``measured_wrenches`` (6k): the true F_e."""
        return self._in

    def get_measured_wrenches_output_port(self) -> OutputPort:
        """``measured_wrenches`` (6k): F_e + noise + bias."""
        return self._out


class JointVelocityNoise(_HeldNoise):
    """White noise on the q̇ half of the stacked arm state (q passes unchanged).

    .. pydrake_system::

        name: JointVelocityNoise
        input_ports:
        - arm_state
        output_ports:
        - arm_state

    Input ports:
        arm_state: (2n) true [q; q̇] (from :class:`coop_drake.plant.cooperative_plant.StackedArmState`).

    Output ports:
        arm_state: (2n) [q; q̇ + std·ξ], ξ standard normal drawn once per
            ``period`` and held. Depends on the input and the discrete state
            only (not on time), so the controller's state-only cache entry is
            still computed once per step.

    State (discrete, period ``period``): [sample counter; noise sample (2n)].

    Args:
        num_joints: n (total number of arm joints).
        std: noise standard deviation (rad/s; m/s for prismatic joints).
        period: sampling period (s), the plant's time step.
        seed: noise seed.
    """

    def __init__(self, num_joints: int, std: float, *, period: float, seed: int = 0):
        n = int(num_joints)
        s = np.concatenate((np.zeros(n), np.full(n, float(std))))
        super().__init__("arm_state", 2 * n, s, np.zeros(2 * n), period, seed)

    def get_arm_state_input_port(self) -> InputPort:
        """``arm_state`` (2n): the true [q; q̇]."""
        return self._in

    def get_arm_state_output_port(self) -> OutputPort:
        """``arm_state`` (2n): [q; q̇ + noise]."""
        return self._out


def perturbed_grasp_poses(grasp_poses, relative_error: float):
    """The grasp poses the controller is told: translations scaled by (1 + relative_error).

    Args:
        grasp_poses: true X_LoadTool_i (``RigidTransform``), the tool frames in the load frame.
        relative_error: e.g. 0.2 tells the controller r_i · 1.2.

    Returns:
        New ``RigidTransform`` s with the same rotations.
    """
    from pydrake.math import RigidTransform

    return [RigidTransform(X.rotation(), (1.0 + relative_error) * X.translation()) for X in grasp_poses]
