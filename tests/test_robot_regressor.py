"""Tests of the robot regressor (property P4, eq. (17)) and of properties P1, P2."""

import pathlib

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from coop_drake.dynamics.arm_chain import ArmSet, true_parameters
from coop_drake.dynamics.robot_regressor import regressor_products, robot_dynamics, robot_regressor
from coop_drake.plant.arm_model import arm_chain_from_plant
from coop_drake.plant.drake_reference import autodiff_regressor, drake_dynamics

MODELS = pathlib.Path(__file__).resolve().parents[1] / "models"
BASES = {"iiwa14": "iiwa_link_0", "gantry7": "gantry_base"}
X_BASE = {
    "iiwa14": RigidTransform(RollPitchYaw(0.3, 0.1, -0.5), [0.2, 0.3, 0.4]),
    "gantry7": RigidTransform(RollPitchYaw(0.0, 0.2, 1.1), [-0.5, 0.1, 0.0]),
}
N_STATES = 50


@pytest.fixture(scope="module", params=["iiwa14", "gantry7"])
def arm(request):
    plant = MultibodyPlant(0.0)
    mi = Parser(plant).AddModels(str(MODELS / f"{request.param}.sdf"))[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(BASES[request.param], mi),
                     X_BASE[request.param])
    plant.Finalize()
    chain = arm_chain_from_plant(plant, mi)
    return plant, plant.CreateDefaultContext(), chain, ArmSet([chain])


def states(seed, n=N_STATES, scale=1.5):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(-scale, scale, size=(4, 7))


def test_regressor_times_true_parameters_matches_drake(arm):
    plant, ctx, chain, arms = arm
    pi = true_parameters(chain)
    for q, u, v, a in states(10):
        ref = drake_dynamics(plant, ctx, q, u, v, a)
        Y = robot_regressor(arms.kinematics(q, u), v, a)
        assert np.abs(Y @ pi - ref).max() <= 1e-9 * np.abs(ref).max()
        tau = robot_dynamics(arms.kinematics(q, u), v, a, pi)
        assert np.abs(tau - ref).max() <= 1e-9 * np.abs(ref).max()


def test_fast_regressor_equals_autodiff(arm):
    plant, ctx, chain, arms = arm
    for q, u, v, a in states(11):
        Yad = autodiff_regressor(plant, ctx, q, u, v, a)
        Y = robot_regressor(arms.kinematics(q, u), v, a)
        assert Y.shape == Yad.shape == (7, 80)
        assert np.abs(Y - Yad).max() <= 1e-10 * np.abs(Yad).max()


def test_products_equal_explicit_regressor(arm):
    plant, ctx, chain, arms = arm
    rng = np.random.default_rng(12)
    for q, u, v, a in states(12):
        P = rng.normal(size=80)
        s = rng.normal(size=7)
        st = arms.kinematics(q, u)
        Y = st.regressor(v, a)
        tau, yts = regressor_products(st, v, a, P, s)
        assert np.abs(tau - Y @ P).max() <= 1e-12 * np.abs(Y @ P).max() + 1e-12
        assert np.abs(yts - Y.T @ s).max() <= 1e-12 * np.abs(Y.T @ s).max() + 1e-12


def _G_D_C(arms, pi, q, u):
    """Gravity, mass matrix and Christoffel C from the regressor alone."""
    st = arms.kinematics(q, u)
    z = np.zeros(7)
    G = st.inverse_dynamics(z, z, pi)
    D = np.column_stack([st.inverse_dynamics(z, e, pi) - G for e in np.eye(7)])
    C = np.column_stack([st.inverse_dynamics(e, z, pi) - G for e in np.eye(7)])
    return G, D, C


def test_coriolis_mass_gravity_consistency(arm):
    plant, ctx, chain, arms = arm
    pi = true_parameters(chain)
    for q, u, _v, _a in states(13, n=20):
        G, D, C = _G_D_C(arms, pi, q, u)
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, u)
        np.testing.assert_allclose(G, -plant.CalcGravityGeneralizedForces(ctx),
                                   atol=1e-10 * np.abs(G).max())
        Dd = plant.CalcMassMatrix(ctx)
        np.testing.assert_allclose(D, Dd, atol=1e-11 * np.abs(Dd).max())
        c = plant.CalcBiasTerm(ctx)
        assert np.abs(C @ u - c).max() <= 1e-10 * max(1.0, np.abs(c).max())  # C(q,qd)qd = c
        assert np.min(np.linalg.eigvalsh(0.5 * (D + D.T))) > 0  # P1


def test_Ddot_minus_2C_is_skew(arm):
    plant, ctx, chain, arms = arm
    pi = true_parameters(chain)
    h = 1e-6
    for q, u, _v, _a in states(14, n=20):
        _, _, C = _G_D_C(arms, pi, q, u)
        plant.SetPositions(ctx, q + h * u)
        Dp = plant.CalcMassMatrix(ctx)
        plant.SetPositions(ctx, q - h * u)
        Dm = plant.CalcMassMatrix(ctx)
        Ddot = (Dp - Dm) / (2 * h)
        Nmat = Ddot - 2 * C
        scale = max(1.0, np.abs(Ddot).max())
        assert np.abs(Nmat + Nmat.T).max() <= 1e-6 * scale  # P2
        assert np.abs(Nmat).max() > 1e-3  # not trivially zero


def test_drake_dynamics_bad_inputs(arm):
    plant, ctx, chain, arms = arm
    z = np.zeros(7)
    with pytest.raises(ValueError, match="v must be a vector of size 7"):
        drake_dynamics(plant, ctx, z, z, np.zeros(6), z)
    with pytest.raises(ValueError, match="q contains NaN"):
        drake_dynamics(plant, ctx, np.full(7, np.nan), z, z, z)
    with pytest.raises(ValueError, match="nonzero masses"):
        autodiff_regressor(plant, ctx, z, z, z, z, parameters=np.zeros(80))
