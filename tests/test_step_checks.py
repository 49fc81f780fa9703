"""The per-step divergence checks (coop_drake.app.step_checks): the compiled drift check
computes the same closed-chain drift as the plant's own kinematics, at every step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coop_drake.app.simulation import build_simulation
from coop_drake.app.step_checks import GRASP_DRIFT, OK, StepMonitor, first_violation
from coop_drake.config.scenario import load_scenario
from coop_drake.plant.initial_configuration import grasp_mismatch


def _drift_by_kernel(monitor: StepMonitor, x: np.ndarray, xc: np.ndarray, tau: np.ndarray, arm: int) -> float:
    """Arm ``arm``'s drift as the monitor's compiled call computes it (a zero bound reports it)."""
    code, index, value = first_violation(x, xc, tau, np.full(tau.size, math.inf), 0.0, monitor._arm_q, monitor._load_q,
                                         monitor._grasp_in_load[arm:arm + 1], *_one_arm(monitor, arm),
                                         monitor._v_index, np.zeros(0))
    assert code == GRASP_DRIFT and index == 0
    return value


def _one_arm(monitor: StepMonitor, arm: int) -> tuple:
    """The monitor's kinematic description restricted to one arm (the kernel pairs grasp i with arm i)."""
    return tuple(a[arm:arm + 1] for a in monitor._kinematics)


@pytest.mark.parametrize("name", ["two_iiwa_box", "three_iiwa_plate", "iiwa_panda_mixed"])
def test_the_compiled_drift_is_the_plants_drift_at_every_step(name, request):
    """The drift of each arm from the compiled forward kinematics of [q] equals the one Drake's
    position kinematics give (grasp_mismatch: X_WT_i vs X_WL X_LT_i), step after step, while the
    SAP welds drift by µm (also for Drake's iiwa and Panda models with added tool frames)."""
    if name == "iiwa_panda_mixed":
        request.getfixturevalue("drake_models")  # skips with its reason where Drake's models are absent
    sim = build_simulation(load_scenario(name))
    simulator = sim.create_simulator()
    context = simulator.get_mutable_context()
    monitor = StepMonitor(sim, context, torque_bound=math.inf, max_grasp_drift=1.0)
    plant_context = sim.handle.plant.GetMyContextFromRoot(context)
    controller_context = sim.controller.GetMyContextFromRoot(context)
    simulator.Initialize()
    largest = 0.0
    for step in range(1, 41):
        simulator.AdvanceTo(step * sim.scenario.time_step)
        x = sim.handle.plant.GetPositionsAndVelocities(plant_context)
        xc = controller_context.get_continuous_state_vector().CopyToVector()
        tau = sim.controller.get_actuation_output_port().Eval(controller_context)
        reference = grasp_mismatch(sim.handle, plant_context)[0]
        for arm in range(sim.handle.k):
            assert _drift_by_kernel(monitor, x, xc, tau, arm) == pytest.approx(reference[arm], rel=1e-9, abs=1e-14)
        largest = max(largest, reference.max())
        assert monitor(context) is None and monitor.violation is None  # 1 m: no stop
    assert largest > 1e-7  # the welds did drift: the comparison is not between zeros
    # The monitor's own call (all arms at once) names the arm with the largest drift.
    code, index, value = first_violation(x, xc, tau, np.full(tau.size, math.inf), 1e-9, monitor._arm_q, monitor._load_q,
                                         monitor._grasp_in_load, *monitor._kinematics, monitor._v_index, np.zeros(0))
    assert (code, index) == (GRASP_DRIFT, int(np.argmax(reference)))
    assert value == pytest.approx(reference.max(), rel=1e-9)


def test_an_infinite_drift_bound_skips_the_kinematics():
    sim = build_simulation(load_scenario("two_iiwa_box"))
    simulator = sim.create_simulator()
    monitor = StepMonitor(sim, simulator.get_mutable_context(), torque_bound=math.inf, max_grasp_drift=math.inf)
    assert monitor._grasp_in_load.shape == (0, 3)
    x = np.zeros(sim.handle.plant.num_multibody_states())  # a zero quaternion: never read
    assert first_violation(x, np.zeros(3), np.zeros(sim.handle.n), np.full(sim.handle.n, math.inf), math.inf,
                           monitor._arm_q,
                           monitor._load_q, monitor._grasp_in_load, *monitor._kinematics, monitor._v_index,
                           np.zeros(0))[0] == OK
