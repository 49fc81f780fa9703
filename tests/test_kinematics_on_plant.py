"""Section 2–3 kinematics on the real closed chain: eqs. (9), (15), (16), (21)–(26)."""

import numpy as np
import pytest
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import DiagramBuilder

from coop_drake.app.simulation import build_simulation
from coop_drake.config.scenario import load_scenario
from coop_drake.dynamics.redundancy import nullspace_basis, nullspace_projector, pinv_right
from coop_drake.geometry.grasp import grasp_matrix, grasp_pinv
from coop_drake.law.reference_law import NumpyControlLaw
from coop_drake.plant.cooperative_plant import AddCooperativePlant
from coop_drake.plant.initial_configuration import set_initial_configuration, solve_initial_configuration


@pytest.fixture(scope="module", params=[("two_iiwa_box", "compiled"), ("three_iiwa_plate", "compiled"),
                                        ("two_iiwa_box", "numpy")], ids=lambda p: "-".join(p))
def chain(request):
    name, backend = request.param
    sc = load_scenario(name)
    sim = build_simulation(sc)
    if backend == "numpy":  # the reference implementation of the same law
        ctl = sim.controller
        sim.controller.law = ctl.make_engine(NumpyControlLaw)
    builder = DiagramBuilder()
    handle = AddCooperativePlant(builder, sc)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = handle.plant.GetMyMutableContextFromRoot(context)
    init = solve_initial_configuration(sc)
    set_initial_configuration(handle, pc, init)
    return sc, sim, handle, pc, init


def _measure(sim, q, qdot):
    return sim.controller.law.measure(q, qdot)


def test_load_pose_from_arm_kinematics(chain):
    sc, sim, handle, pc, init = chain
    m = _measure(sim, init.q, np.zeros(handle.n))
    X = handle.load_pose(pc)
    np.testing.assert_allclose(m.p_load, X.translation(), atol=1e-9)
    np.testing.assert_allclose(m.R_load, X.rotation().matrix(), atol=1e-9)


def test_jacobian_properties_on_the_chain(chain):
    sc, sim, handle, pc, init = chain
    m = _measure(sim, init.q, np.zeros(handle.n))
    G = grasp_matrix(m.r)
    np.testing.assert_allclose(G @ grasp_pinv(G), np.eye(6), atol=1e-12)  # G G⁺ = I (16)
    for i, n_i in enumerate(handle.num_joints):
        J = m.J[i, :, :n_i]
        Jp, P, N = pinv_right(J), nullspace_projector(J), nullspace_basis(J)
        assert N.shape == (n_i, n_i - 6)
        np.testing.assert_allclose(J @ P, 0, atol=1e-12)  # (22)
        np.testing.assert_allclose(N.T @ N, np.eye(n_i - 6), atol=1e-12)  # (24)
        np.testing.assert_allclose(N @ N.T, P, atol=1e-12)  # (24)
        np.testing.assert_allclose(N.T @ Jp, 0, atol=1e-12)  # (23)
        np.testing.assert_allclose(np.linalg.inv(np.vstack((J, N.T))), np.hstack((Jp, N)), atol=1e-10)  # (26)


def test_joint_velocities_consistent_with_the_chain_give_the_load_twist(chain):
    """q̇_i = J_i⁺ẋ + N_i z_i moves every tool with the load: the plant agrees (eq. 15)."""
    sc, sim, handle, pc, init = chain
    plant = handle.plant
    rng = np.random.default_rng(2)
    m0 = _measure(sim, init.q, np.zeros(handle.n))
    for _ in range(5):
        xdot = rng.normal(0, 0.2, 6)  # [v; ω] of the load COM
        qdot = []
        for i, n_i in enumerate(handle.num_joints):
            J = m0.J[i, :, :n_i]
            qdot.append(pinv_right(J) @ xdot + nullspace_basis(J) @ rng.normal(0, 0.5, n_i - 6))
        qdot = np.concatenate(qdot)
        handle.set_arm_velocities(pc, qdot)
        plant.SetFreeBodySpatialVelocity(pc, handle.load_body, SpatialVelocity(xdot[3:], xdot[:3]))
        m = _measure(sim, init.q, qdot)
        np.testing.assert_allclose(m.xdot, xdot, atol=1e-10)  # arm 1's J_1 q̇_1
        X_WL = handle.load_pose(pc)
        for i, tool in enumerate(handle.tool_bodies):
            n0 = sum(handle.num_joints[:i])
            Jq = m.J[i, :, : handle.num_joints[i]] @ qdot[n0: n0 + handle.num_joints[i]]
            np.testing.assert_allclose(Jq, xdot, atol=1e-10)  # eq. (15), each arm
            # The plant's own tool twist, shifted to the load COM, is the load twist.
            V = plant.EvalBodySpatialVelocityInWorld(pc, tool)
            p_T = plant.EvalBodyPoseInWorld(pc, tool).translation()
            v_L = V.translational() + np.cross(V.rotational(), X_WL.translation() - p_T)
            np.testing.assert_allclose(np.concatenate((v_L, V.rotational())), xdot, atol=1e-8)


def test_all_arms_agree_on_the_load_pose(chain):
    from coop_drake.law.reference_law import load_pose_disagreement

    sc, sim, handle, pc, init = chain
    m = _measure(sim, init.q, np.zeros(handle.n))
    assert np.all(load_pose_disagreement(m) < 1e-9)
    q = init.q.copy()
    q[handle.num_joints[0] + 1] += 0.01  # arm 2's shoulder off its grasp: detected
    d = load_pose_disagreement(_measure(sim, q, np.zeros(handle.n)))
    assert d[0] > 1e-3 and d[1] > 1e-3
