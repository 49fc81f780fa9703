"""Physically valid initial estimates P̂_r(0), P̂_o(0) only (issue 13).

The validity functions (dynamics/inertial_parameters.py) on hand-made bodies; the
scenario's ``initial_estimate`` (arm_error, load_mass_error, load_inertia_error) and
its bounds; and the controller's own check of an estimate given to it directly.
"""

import copy

import numpy as np
import pytest

from coop_drake.app.simulation import build_simulation
from coop_drake.config.initial_estimate import ARM_ERROR_RANGE, InitialEstimateConfig
from coop_drake.config.scenario import load_scenario
from coop_drake.dynamics.arm_chain import inertias_to_parameters, true_parameters
from coop_drake.dynamics.inertial_parameters import (
    body_parameter_violation,
    load_parameter_violation,
    robot_parameter_violations,
)
from coop_drake.dynamics.load_regressor import load_parameters
from coop_drake.errors import ParameterEstimateError
from coop_drake.plant.arm_model import arm_chain_of
from coop_drake.plant.cooperative_plant import arm_controller_plant
from coop_drake.systems.controller import AdaptiveCooperativeController


def body(mass, com, I_com):
    return inertias_to_parameters([(mass, np.asarray(com, float), np.asarray(I_com, float))])


def test_valid_bodies_pass():
    assert body_parameter_violation(body(2.0, [0.1, -0.2, 0.05], np.diag([0.02, 0.03, 0.04]))) == ""
    assert body_parameter_violation(body(1.0, [0, 0, 0], np.diag([1.0, 1.0, 2.0]))) == ""  # thin plate: equality
    R = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    assert body_parameter_violation(body(1.0, [0.3, 0, 0], R @ np.diag([0.5, 0.6, 0.7]) @ R.T)) == ""
    assert load_parameter_violation(load_parameters(5.0, np.diag([0.02, 0.04, 0.05]))) == ""


@pytest.mark.parametrize(
    "params, reason",
    [
        (body(-1.0, [0, 0, 0], np.eye(3)), r"mass -1 kg is not positive"),
        (np.zeros(10), r"mass 0 kg is not positive"),
        (body(1.0, [0, 0, 0], np.diag([1.0, 0.1, 0.1])), r"violate the triangle inequality \(0.1 \+ 0.1 < 1\)"),
        (body(1.0, [0, 0, 0], np.diag([0.1, 0.1, 0.0])), r"not positive definite"),
        (body(1.0, [0, 0, 0], -np.eye(3)), r"not positive definite"),
        (np.full(10, np.nan), r"NaN or Inf"),
    ],
)
def test_invalid_bodies_are_named(params, reason):
    import re

    assert re.search(reason, body_parameter_violation(params)), body_parameter_violation(params)


def test_the_inertia_is_checked_about_the_com():
    """A COM 1 m off the origin with 0.01 kg m^2 about the origin: about the COM the inertia
    is diag(0.01, -0.99, -0.99), no rigid body."""
    p = np.array([1.0, 1.0, 0.0, 0.0, 0.01, 0.01, 0.01, 0.0, 0.0, 0.0])
    assert "not positive definite" in body_parameter_violation(p)


def test_massless_bodies_only_where_allowed():
    valid = body(1.0, [0, 0, 0], np.eye(3))
    stacked = np.concatenate([valid, np.zeros(10), valid])
    assert robot_parameter_violations(stacked, massless=[False, True, False]) == []
    assert [j for j, _ in robot_parameter_violations(stacked)] == [1]
    assert [j for j, _ in robot_parameter_violations(stacked, massless=[True, False, True])] == [1]


def test_load_parameter_violations():
    assert "mass 0 kg" in load_parameter_violation(np.array([0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0]))
    assert "triangle" in load_parameter_violation(load_parameters(1.0, np.diag([1.0, 0.2, 0.2])))
    assert "not positive definite" in load_parameter_violation(load_parameters(1.0, np.zeros((3, 3))))


@pytest.fixture(scope="module")
def two_arms():
    sc = load_scenario("two_iiwa_box")
    plants = [arm_controller_plant(sc, i) for i in range(sc.num_arms)]
    chains = [arm_chain_of(p) for p in plants]
    return sc, plants, chains, [true_parameters(c) for c in chains]


def test_arm_error_bound_is_where_a_body_factor_reaches_zero(two_arms):
    sc, _, chains, true = two_arms
    names = dict(arm_names=[a.name for a in sc.arms], body_names=[c.body_names for c in chains])
    lo, hi = ARM_ERROR_RANGE
    for arm_error in (lo + 1e-9, -0.5, 0.0, 0.3, hi - 1e-9):
        est = InitialEstimateConfig(arm_error=arm_error).robot_parameters(true, **names)
        assert robot_parameter_violations(est) == []
        InitialEstimateConfig(arm_error=arm_error).check()
    # The case: arm_error 5 scales iiwa_link_2 (6.35 kg) by 1 - 5 = -4.
    with pytest.raises(
        ParameterEstimateError,
        match=r"controller.initial_estimate.arm_error = 5 gives arm 'left', body 'iiwa_link_2' \(body 1\) "
        r"the factor -4 and a physically invalid estimate: its mass -25.4 kg is not positive; "
        r"allowed: -1 < arm_error < 1",
    ):
        InitialEstimateConfig(arm_error=5.0).robot_parameters(true, **names)
    with pytest.raises(ParameterEstimateError, match=r"arm 'left', body 'iiwa_link_1' \(body 0\) the factor 0"):
        InitialEstimateConfig(arm_error=-1.0).robot_parameters(true, **names)
    with pytest.raises(ParameterEstimateError, match=r"arm 0, body 1 the factor 0"):  # without names
        InitialEstimateConfig(arm_error=1.0).robot_parameters(true)
    for arm_error in (1.0, -1.0, 5.0, float("nan")):
        with pytest.raises(ParameterEstimateError, match=r"controller.initial_estimate.arm_error must be"):
            InitialEstimateConfig(arm_error=arm_error).check()


def test_arm_error_keeps_the_estimates_bit_for_bit(two_arms):
    """The scaling itself is unchanged: body j times 1 + arm_error (-1)^j."""
    _, _, chains, true = two_arms
    est = InitialEstimateConfig(arm_error=0.3).robot_parameters(true)
    for pi, part in zip(true, np.split(est, 2)):
        b = pi.size // 10
        signs = np.where(np.arange(b) % 2 == 0, 1.0, -1.0)
        np.testing.assert_array_equal(part, (pi.reshape(b, 10) * (1.0 + 0.3 * signs)[:, None]).reshape(-1))


@pytest.mark.parametrize(
    "mass_error, inertia_error, match",
    [
        (-1.0, 0.0,
         r"load_mass_error = -1 gives the load a physically invalid estimate: its mass 0 kg is not positive; "
                    r"allowed: load_mass_error > -1"),
        (-2.0, 0.0, r"load_mass_error = -2 .* mass -5 kg"),
        (0.0, -1.0, r"load_inertia_error = -1 gives the load a physically invalid estimate: its rotational inertia "
                    r"about the COM is not positive definite .*allowed: load_inertia_error > -1"),
    ],
)
def test_load_errors_must_leave_a_rigid_body(mass_error, inertia_error, match):
    true_load = load_parameters(5.0, np.diag([0.02, 0.04, 0.05]))
    cfg = InitialEstimateConfig(load_mass_error=mass_error, load_inertia_error=inertia_error)
    with pytest.raises(ParameterEstimateError, match=match):
        cfg.load_parameters(true_load)
    with pytest.raises(ParameterEstimateError, match=r"must be > -1"):
        cfg.check()
    ok = InitialEstimateConfig(load_mass_error=-0.99, load_inertia_error=-0.99).load_parameters(true_load)
    np.testing.assert_allclose(ok, 0.01 * true_load)


def test_build_simulation_refuses_an_invalid_estimate_before_running(two_arms):
    sc = two_arms[0]
    cfg = copy.deepcopy(sc.controller)
    cfg.initial_estimate.arm_error = 5.0
    with pytest.raises(ParameterEstimateError, match=r"arm 'left', body 'iiwa_link_2' .* mass -25.4 kg"):
        build_simulation(sc, controller_config=cfg)
    cfg.initial_estimate.arm_error = 0.3
    cfg.initial_estimate.load_inertia_error = -1.0
    with pytest.raises(ParameterEstimateError, match=r"load_inertia_error = -1"):
        build_simulation(sc, controller_config=cfg)


def test_the_controller_checks_an_estimate_given_directly(two_arms):
    sc, plants, chains, true = two_arms
    from coop_drake.config.controller_config import make_gains

    X_LT = [a.grasp_pose.to_rigid_transform() for a in sc.arms]
    gains = make_gains(sc.controller, dofs=[c.n for c in chains], bodies=[c.b for c in chains],  # explicit damping
                       grasp_offsets_load=np.array([X.translation() for X in X_LT]), nominal_q=np.zeros(14))
    P_r = np.concatenate(true)
    P_o = load_parameters(5.0, np.diag([0.02, 0.04, 0.05]))
    AdaptiveCooperativeController(plants, X_LT, P_r, P_o, gains)  # the true values are valid

    bad = P_r.copy()
    bad[10 * 8 + 10 * 2] = -1.0  # arm 1 ('right'), its body 2: negative mass
    with pytest.raises(ParameterEstimateError,
                       match=r"initial_robot_parameters: arm 1 \('right'\), body 'iiwa_link_3' \(entries 100-109\) is "
                             r"not a physically valid estimate: its mass -1 kg is not positive"):
        AdaptiveCooperativeController(plants, X_LT, bad, P_o, gains)
    bad = P_r.copy()
    bad[10 * 3 + 4] *= 100.0  # arm 0, body 3: Ixx far above Iyy + Izz
    with pytest.raises(ParameterEstimateError, match=r"arm 0 \('left'\), body 'iiwa_link_4' .*triangle inequality"):
        AdaptiveCooperativeController(plants, X_LT, bad, P_o, gains)
    bad = P_r.copy()
    bad[10 * 0: 10 * 1] = 0.0  # a massive body estimated as nothing
    with pytest.raises(ParameterEstimateError, match=r"arm 0 \('left'\), body 'iiwa_link_1' .*mass 0 kg"):
        AdaptiveCooperativeController(plants, X_LT, bad, P_o, gains)
    with pytest.raises(ParameterEstimateError, match=r"initial_load_parameters: the load is not a physically valid "
                                                     r"estimate: its mass -5 kg is not positive"):
        AdaptiveCooperativeController(plants, X_LT, P_r, -P_o, gains)


def test_a_massless_model_body_may_be_estimated_as_zero(drake_models):
    """The Panda's panda_link8 has no mass: its zero estimate is valid (and arm_error keeps it zero)."""
    sc = load_scenario("three_panda_plate")
    chain = arm_chain_of(arm_controller_plant(sc, 0), sc.arms[0].tool_body)
    true = true_parameters(chain)  # 10 per body, then the Panda's 7 armatures
    bodies = slice(0, 10 * chain.b)
    massless = [name for name, p in zip(chain.body_names, true[bodies].reshape(-1, 10)) if not np.any(p)]
    assert massless == ["panda_link8"]
    est = InitialEstimateConfig(arm_error=0.5).robot_parameters([true], [chain.parameter_layout], arm_names=["panda_a"],
                                                                 body_names=[chain.body_names])
    assert not np.any(est[bodies].reshape(-1, 10)[list(chain.body_names).index("panda_link8")])
    build_simulation(sc)  # the controller accepts it
