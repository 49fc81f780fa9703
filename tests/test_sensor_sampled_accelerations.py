"""What the wrist sensor's ``body_spatial_accelerations`` input holds: the discrete plant's
tool accelerations of its last step, J(x_n) v̇ + J̇(x_n) v_n at the state x_n BEFORE that
step (v̇ = (v_n+1 − v_n)/h, the plant's generalized_acceleration output), not at the state
the sensor reads from ``plant_state`` (x_n+1). A sensor computing A_WT from v̇ and the
current state would change the measured wrenches (by ~1e-4 relative here), so it would
need x_n as well."""

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from coop_drake.app.simulation import build_simulation
from coop_drake.config.scenario import load_scenario


def _tool_acceleration(plant, context, tool, vdot):
    W = plant.world_frame()
    J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, tool.body_frame(), [0, 0, 0], W, W)
    bias = plant.CalcBiasSpatialAcceleration(context, JacobianWrtVariable.kV, tool.body_frame(), [0, 0, 0], W, W)
    return J @ vdot + bias.get_coeffs()


def test_sampled_tool_accelerations_are_those_of_the_state_before_the_step():
    sim = build_simulation(load_scenario("two_iiwa_box"))
    simulator = sim.create_simulator()
    plant = sim.handle.plant
    context = plant.GetMyContextFromRoot(simulator.get_context())
    scratch = plant.CreateDefaultContext()
    h = sim.scenario.time_step
    before_errors, after_errors = [], []
    for t in (0.02, 0.1, 0.25):
        simulator.AdvanceTo(t)
        x_before = plant.GetPositionsAndVelocities(context).copy()
        simulator.AdvanceTo(t + h)
        x_after = plant.GetPositionsAndVelocities(context).copy()
        sampled = plant.get_body_spatial_accelerations_output_port().Eval(context)
        vdot = plant.get_generalized_acceleration_output_port().Eval(context)
        nq = plant.num_positions()
        np.testing.assert_allclose(vdot, (x_after[nq:] - x_before[nq:]) / h, rtol=1e-9, atol=1e-9)
        for tool in sim.handle.tool_bodies:
            A = sampled[int(tool.index())].get_coeffs()
            scale = np.max(np.abs(A))
            plant.SetPositionsAndVelocities(scratch, x_before)
            before_errors.append(np.max(np.abs(_tool_acceleration(plant, scratch, tool, vdot) - A)) / scale)
            plant.SetPositionsAndVelocities(scratch, x_after)
            after_errors.append(np.max(np.abs(_tool_acceleration(plant, scratch, tool, vdot) - A)) / scale)
    assert max(before_errors) < 1e-12
    assert min(after_errors) > 1e-6  # the state after the step gives other accelerations
