"""The measurement faults of a scenario wired between the sensors and the controller
(:func:`AddMeasurementFaults`).
"""

from __future__ import annotations

import dataclasses

from coop_drake.config.fault_config import FaultConfig
from coop_drake.systems.faults import JointVelocityNoise, WrenchSensorFault


@dataclasses.dataclass
class MeasurementPaths:
    """What the controller measures, after the faults (:func:`AddMeasurementFaults`).

    Attributes:
        arm_state: the output port of [q; q̇] the controller reads (after a velocity noise).
        wrenches: the output port of the wrist wrenches the controller reads (after a wrench fault).
        fault_systems: name -> the fault system inserted (``"wrench_sensor_fault"``,
            ``"joint_velocity_noise"``); empty without faults.
    """

    arm_state: object
    wrenches: object
    fault_systems: dict


def AddMeasurementFaults(builder, arm_state_port, wrenches_port, faults: FaultConfig | None, *,
                         num_arms: int, num_joints: int, time_step: float) -> MeasurementPaths:
    """Inserts the sensor faults of ``faults`` between the measurements and the controller.

    A :class:`~coop_drake.systems.faults.WrenchSensorFault` after ``wrenches_port`` (the wrist
    sensors) when its noise or bias is nonzero, a
    :class:`~coop_drake.systems.faults.JointVelocityNoise` after ``arm_state_port`` when its
    noise is nonzero; both sampled every ``time_step`` s (the plant's step). None: no faults,
    the ports as they are.
    """
    fault_systems = {}
    if faults is not None and faults.has_wrench_fault:
        wrench_fault = builder.AddSystem(WrenchSensorFault(
            num_arms, faults.wrench_noise_std[0], faults.wrench_noise_std[1], faults.wrench_bias,
            faults.arms(num_arms), period=time_step, seed=faults.seed,
        ))
        wrench_fault.set_name("wrench_sensor_fault")
        builder.Connect(wrenches_port, wrench_fault.get_measured_wrenches_input_port())
        wrenches_port = wrench_fault.get_measured_wrenches_output_port()
        fault_systems["wrench_sensor_fault"] = wrench_fault
    if faults is not None and faults.joint_velocity_noise_std > 0.0:
        velocity_noise = builder.AddSystem(JointVelocityNoise(
            num_joints, faults.joint_velocity_noise_std, period=time_step, seed=faults.seed + 1,
        ))
        velocity_noise.set_name("joint_velocity_noise")
        builder.Connect(arm_state_port, velocity_noise.get_arm_state_input_port())
        arm_state_port = velocity_noise.get_arm_state_output_port()
        fault_systems["joint_velocity_noise"] = velocity_noise
    return MeasurementPaths(arm_state=arm_state_port, wrenches=wrenches_port, fault_systems=fault_systems)
