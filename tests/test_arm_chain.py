"""Tests of the batched kinematics engine (coop_drake.dynamics.arm_chain) against Drake."""

import pathlib

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from coop_drake.dynamics.arm_chain import (
    ArmSet,
    JointType,
    inertias_to_parameters,
    parameters_to_inertias,
    true_parameters,
)
from coop_drake.plant.arm_model import arm_chain_from_plant

MODELS = pathlib.Path(__file__).resolve().parents[1] / "models"
BASES = {"iiwa14": "iiwa_link_0", "gantry7": "gantry_base"}
X_BASE = {
    "iiwa14": RigidTransform(RollPitchYaw(0.1, -0.2, 0.4), [0.5, -0.4, 0.1]),
    "gantry7": RigidTransform(RollPitchYaw(0.0, 0.0, -0.7), [-0.6, 0.8, 0.0]),
}


def build(names):
    plant = MultibodyPlant(0.0)
    instances = []
    for name in names:
        mi = Parser(plant).AddModels(str(MODELS / f"{name}.sdf"))[0]
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(BASES[name], mi), X_BASE[name])
        instances.append(mi)
    plant.Finalize()
    return plant, instances


@pytest.fixture(scope="module", params=["iiwa14", "gantry7"])
def single(request):
    plant, (mi,) = build([request.param])
    chain = arm_chain_from_plant(plant, mi)
    return plant, mi, chain, ArmSet([chain])


def test_chain_structure(single):
    plant, mi, chain, _ = single
    assert chain.n == 7 and chain.b == 8
    assert chain.body_names[-1] == "tool" and chain.tool == 7
    assert chain.joint_names[-1] == "wrist_ft_sensor"
    assert list(chain.parent) == [-1, 0, 1, 2, 3, 4, 5, 6]
    assert list(chain.q_index) == [0, 1, 2, 3, 4, 5, 6, -1]
    np.testing.assert_allclose(chain.X_WBase, X_BASE[chain.name].GetAsMatrix4(), atol=1e-15)


def test_joint_types_are_the_one_enum(single):
    """ArmChain.joint_type holds JointType codes, read from Drake's joint type names."""
    plant, mi, chain, _ = single
    for name, code in zip(chain.joint_names, chain.joint_type):
        assert JointType(code) is JointType.from_type_name(plant.GetJointByName(name, mi).type_name())
    assert JointType(chain.joint_type[-1]) is JointType.WELD  # the wrist sensor joint
    kinds = {JointType(c) for c in chain.joint_type[:-1]}
    assert kinds == ({JointType.REVOLUTE} if chain.name == "iiwa14" else {JointType.REVOLUTE, JointType.PRISMATIC})
    assert [int(t) for t in JointType] == [0, 1, 2]
    with pytest.raises(ValueError, match="unsupported type 'ball' .*revolute, prismatic and weld"):
        JointType.from_type_name("ball")


def test_parameters_match_drake(single):
    plant, mi, chain, _ = single
    pi = true_parameters(chain)
    inert = parameters_to_inertias(pi)
    for (m, c, Ic), name in zip(inert, chain.body_names):
        body = plant.GetBodyByName(name, mi)
        M = body.default_spatial_inertia()
        assert m == pytest.approx(M.get_mass(), rel=1e-14)
        np.testing.assert_allclose(c, M.get_com(), atol=1e-14)
        Ic_drake = M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        np.testing.assert_allclose(Ic, Ic_drake, atol=1e-13)
    np.testing.assert_allclose(inertias_to_parameters(inert), pi, atol=1e-13)


def _set(plant, ctx, q, u):
    plant.SetPositions(ctx, q)
    plant.SetVelocities(ctx, u)


def test_fk_twist_and_jacobians_vs_drake(single):
    plant, mi, chain, arms = single
    ctx = plant.CreateDefaultContext()
    tool = plant.GetBodyByName("tool", mi)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, u = rng.normal(size=(2, 7))
        _set(plant, ctx, q, u)
        st = arms.kinematics(q, u)
        X = plant.EvalBodyPoseInWorld(ctx, tool)
        np.testing.assert_allclose(st.R_tool[0], X.rotation().matrix(), atol=1e-13)
        np.testing.assert_allclose(st.p_tool[0], X.translation(), atol=1e-13)
        V = plant.EvalBodySpatialVelocityInWorld(ctx, tool)
        np.testing.assert_allclose(st.twist_tool[0], np.r_[V.translational(), V.rotational()],
                                   atol=1e-12)
        p_W = X.translation() + rng.normal(size=3) * 0.2
        p_T = X.inverse().multiply(p_W)
        J = st.point_jacobian(p_W[None])[0]
        Jd = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, tool.body_frame(),
                                               p_T, plant.world_frame(), plant.world_frame())
        np.testing.assert_allclose(J, np.r_[Jd[3:], Jd[:3]], atol=1e-13)
        Jv = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV,
                                                     tool.body_frame(), p_T,
                                                     plant.world_frame(), plant.world_frame())
        np.testing.assert_allclose(J[:3], Jv, atol=1e-13)
        # Jdot qdot equals Drake's bias spatial acceleration of the point.
        Jdot = st.point_jacobian_dot(p_W[None])[0]
        Ab = plant.CalcBiasSpatialAcceleration(ctx, JacobianWrtVariable.kV, tool.body_frame(),
                                               p_T, plant.world_frame(), plant.world_frame())
        np.testing.assert_allclose(Jdot @ u, np.r_[Ab.translational(), Ab.rotational()],
                                   atol=1e-11)


def test_jacobian_dot_finite_difference(single):
    plant, mi, chain, arms = single
    rng = np.random.default_rng(4)
    h = 1e-5
    for _ in range(10):
        q, u = rng.normal(size=(2, 7))
        st = arms.kinematics(q, u)
        p_W = st.p_tool + rng.normal(size=(1, 3)) * 0.2
        r_T = st.R_tool[0].T @ (p_W[0] - st.p_tool[0])  # point fixed in the tool

        def J_at(t):  # called within this iteration only
            s = arms.kinematics(q + t * u, u)  # noqa: B023
            return s.point_jacobian((s.p_tool[0] + s.R_tool[0] @ r_T)[None])[0]  # noqa: B023

        Jfd = (J_at(h) - J_at(-h)) / (2 * h)
        Jdot = st.point_jacobian_dot(p_W)[0]
        assert np.abs(Jfd - Jdot).max() < 1e-7 * max(1.0, np.abs(Jdot).max())
        assert np.abs(Jdot).max() > 1e-3  # non-trivial


def test_two_arm_set_block_diagonal():
    plant, (m1, m2) = build(["iiwa14", "gantry7"])
    c1, c2 = arm_chain_from_plant(plant, m1), arm_chain_from_plant(plant, m2)
    arms = ArmSet([c1, c2])
    singles = [ArmSet([c1]), ArmSet([c2])]
    assert arms.n == 14 and arms.n_params == 160
    assert arms.dof_slices == (slice(0, 7), slice(7, 14))
    rng = np.random.default_rng(5)
    ctx = plant.CreateDefaultContext()
    for _ in range(5):
        q, u, v, a, s = rng.normal(size=(5, 14))
        P = rng.normal(size=160)
        st = arms.kinematics(q, u)
        Y = st.regressor(v, a)
        sub = [singles[i].kinematics(q[sl], u[sl]) for i, sl in enumerate(arms.dof_slices)]
        for i, (sl, ps) in enumerate(zip(arms.dof_slices, arms.param_slices)):
            np.testing.assert_allclose(Y[sl, ps], sub[i].regressor(v[sl], a[sl]), atol=1e-12)
            other = arms.param_slices[1 - i]
            assert np.all(Y[sl, other] == 0.0)
            np.testing.assert_allclose(st.p_tool[i], sub[i].p_tool[0], atol=1e-14)
        tau, yts = st.dynamics_products(v, a, P, s)
        np.testing.assert_allclose(tau, Y @ P, atol=1e-10 * np.abs(Y @ P).max())
        np.testing.assert_allclose(yts, Y.T @ s, atol=1e-10 * np.abs(Y.T @ s).max())
        # Tool pose of the second arm on the combined plant.
        plant.SetPositions(ctx, m1, q[:7])
        plant.SetPositions(ctx, m2, q[7:])
        plant.SetVelocities(ctx, m1, u[:7])
        plant.SetVelocities(ctx, m2, u[7:])
        tool1 = plant.GetBodyByName("tool", m2)
        np.testing.assert_allclose(st.p_tool[1], plant.EvalBodyPoseInWorld(ctx, tool1).translation(),
                                   atol=1e-13)
        J = st.tool_jacobian()
        np.testing.assert_allclose(J[1], sub[1].tool_jacobian()[0], atol=1e-14)


def test_bad_inputs(single):
    plant, mi, chain, arms = single
    q = np.zeros(7)
    with pytest.raises(ValueError, match="q must be a vector of size 7"):
        arms.kinematics(np.zeros(6), q)
    with pytest.raises(ValueError, match="qdot must be a vector of size 7"):
        arms.kinematics(q, np.zeros(8))
    bad = q.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="q contains NaN"):
        arms.kinematics(bad, q)
    st = arms.kinematics(q, q)
    with pytest.raises(ValueError, match="v must be a vector"):
        st.dynamics_products(np.zeros(3), q, np.zeros(80), q)
    with pytest.raises(ValueError, match="a contains NaN"):
        st.dynamics_products(q, bad, np.zeros(80), q)
    with pytest.raises(ValueError, match="P_hat must be a vector of size 80"):
        st.dynamics_products(q, q, np.zeros(79), q)
    with pytest.raises(ValueError, match="P_hat contains NaN"):
        st.dynamics_products(q, q, np.full(80, np.nan), q)
    with pytest.raises(ValueError, match="p_W must have shape"):
        st.point_jacobian(np.zeros(3))
    with pytest.raises(ValueError, match="tool body 'nope'"):
        arm_chain_from_plant(plant, mi, tool_body="nope")
    with pytest.raises(ValueError, match="multiple of 10"):
        parameters_to_inertias(np.zeros(11))
    with pytest.raises(ValueError, match="mass must be positive"):
        parameters_to_inertias(np.zeros(10))


def test_unsupported_joints():
    sdf_ball = """<?xml version="1.0"?>
<sdf version="1.9"><model name="m">
  <link name="base"><inertial><mass>1</mass></inertial></link>
  <link name="l1">
    <inertial><mass>1</mass><inertia><ixx>0.1</ixx><iyy>0.1</iyy><izz>0.1</izz></inertia></inertial>
  </link>
  <joint name="j1" type="ball"><parent>base</parent><child>l1</child></joint>
</model></sdf>"""
    plant = MultibodyPlant(0.0)
    mi = Parser(plant).AddModelsFromString(sdf_ball, "sdf")[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", mi))
    plant.Finalize()
    with pytest.raises(ValueError, match="unsupported type|positions but"):
        arm_chain_from_plant(plant, mi, tool_body="l1")
    # Free (quaternion) body: positions != velocities.
    sdf_free = """<?xml version="1.0"?>
<sdf version="1.9"><model name="f">
  <link name="l1">
    <inertial><mass>1</mass><inertia><ixx>0.1</ixx><iyy>0.1</iyy><izz>0.1</izz></inertia></inertial>
  </link>
</model></sdf>"""
    plant = MultibodyPlant(0.0)
    mi = Parser(plant).AddModelsFromString(sdf_free, "sdf")[0]
    plant.Finalize()
    with pytest.raises(ValueError, match="7 positions but 6 velocities"):
        arm_chain_from_plant(plant, mi, tool_body="l1")
    plant = MultibodyPlant(0.0)
    with pytest.raises(ValueError, match="finalized"):
        arm_chain_from_plant(plant, mi)


def test_fused_point_jacobian_and_dot(single):
    plant, mi, chain, arms = single
    rng = np.random.default_rng(6)
    for _ in range(10):
        q, u = rng.normal(size=(2, 7))
        st = arms.kinematics(q, u)
        p_W = st.p_tool + rng.normal(size=(1, 3)) * 0.2
        J, Jdot = st.point_jacobian_and_dot(p_W)
        np.testing.assert_array_equal(J, st.point_jacobian(p_W))
        np.testing.assert_allclose(Jdot, st.point_jacobian_dot(p_W), rtol=0,
                                   atol=1e-14 * np.abs(Jdot).max())
    with pytest.raises(ValueError, match="p_W must have shape"):
        st.point_jacobian_and_dot(np.zeros(3))
    with pytest.raises(ValueError, match="p_W contains NaN"):
        st.point_jacobian_and_dot(np.full((1, 3), np.nan))
    with pytest.raises(ValueError, match="p_W contains NaN"):
        st.point_jacobian(np.array([[0.0, np.inf, 0.0]]))
