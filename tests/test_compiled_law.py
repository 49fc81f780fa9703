"""The compiled law (coop_drake.law.compiled_law) against the numpy reference (adaptive_law).

The numpy functions are themselves tested against Drake and a literal evaluation of
the paper (tests/test_controller.py, test_arm_chain.py, test_robot_regressor.py); here
the compiled kernels must give the same numbers, to rounding, on arm sets that
exercise every branch: revolute and prismatic joints, arms of different joint
counts (padding), one to three arms, arms with and without armature and friction
parameters (different parameter counts per arm), damped pseudo-inverses near a
singularity, and dense (non-diagonal) gain matrices.
"""

import dataclasses
import pathlib

import numpy as np
import pytest
from conftest import JOINT_TERM_VARIANTS, write_joint_term_variant, write_six_joint_iiwa
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from coop_drake.dynamics.arm_chain import ArmSet
from coop_drake.dynamics.compiled_chain import CompiledArmSet
from coop_drake.geometry.rotation import rotation_exp
from coop_drake.law.compiled_law import CompiledControlLaw, SingularJacobianError
from coop_drake.law.gains import ControllerGains
from coop_drake.law.layout import (
    ARM_1_LOAD_POSE,
    ARM_MEASUREMENT_FIELDS,
    LAW_OUTPUT,
    LOAD_PARAMETER_COUNT,
    MEASUREMENT,
    PARAMETER_RATE_FIELDS,
)
from coop_drake.law.reference_law import ArmLayout, NumpyControlLaw
from coop_drake.law.weighting import WeightingSchedule
from coop_drake.numerics.dense import cholesky_inverse_kernel
from coop_drake.numerics.dense import min_eigenpair as _min_eigenpair
from coop_drake.plant.arm_model import arm_chain_from_plant

pytestmark = (
    pytest.mark.numerics
)  # the compiled law against its numpy reference: run again on generic-CPU kernels by .ci/run

MODELS = pathlib.Path(__file__).resolve().parents[1] / "models"
BASES = {"iiwa14": "iiwa_link_0", "iiwa6": "iiwa_link_0", "gantry7": "gantry_base", "iiwa14_terms": "iiwa_link_0",
         "gantry7_terms": "gantry_base"}

#: What both measurements have: the input q̇, arm 1's load pose and the fields of the layout they share.
MEASUREMENT_FIELDS = ("qdot", *ARM_1_LOAD_POSE, *ARM_MEASUREMENT_FIELDS)
#: The law's outputs, and the weight w_t and rate λ_t that both outputs carry besides.
LAW_FIELDS = (*LAW_OUTPUT.names, "w", "rate")


def _arm_set(names, tmp_path):
    plant = MultibodyPlant(0.0)
    instances = []
    for i, name in enumerate(names):
        if name == "iiwa6":
            path = write_six_joint_iiwa(tmp_path / "iiwa6.sdf")
        elif name in JOINT_TERM_VARIANTS:  # damping and rotor inertias on some joints
            path = write_joint_term_variant(name, tmp_path)
        else:
            path = str(MODELS / f"{name}.sdf")
        mi = Parser(plant).AddModels(path)[0]
        plant.RenameModelInstance(mi, f"arm{i}")
        X = RigidTransform(RollPitchYaw(0.1 * i, -0.2, 0.4 + i), [0.5 - 0.6 * i, -0.4 + 0.3 * i, 0.1])
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(BASES[name], mi), X)
        instances.append(mi)
    plant.Finalize()
    return ArmSet([arm_chain_from_plant(plant, mi) for mi in instances])


def _gains(arm_set, rng, *, dense, threshold=0.02, damping=0.05, lam=0.6):
    dofs = list(arm_set.n_dofs)
    k, n, s_r = arm_set.k, arm_set.n, arm_set.n_params

    def spd(size, scale):
        if not dense:
            return scale * rng.uniform(0.5, 1.5, size)
        A = rng.normal(size=(size, size))
        return scale * (A @ A.T / size + np.eye(size))

    r_load = rng.normal(0, 0.2, (k, 3))
    return ControllerGains.build(
        dofs=dofs, num_robot_parameters=s_r, grasp_offsets_load=r_load, gamma=1.7,
        mu=-rng.uniform(0.1, 1.0, k), K_r=spd(n, 3.0), K_o=spd(6, 5.0), adaptation_r=spd(s_r, 0.01),
        adaptation_o=spd(7, 0.1), K_f=rng.uniform(0, 1, 6 * k), internal_force_load=np.zeros((k, 6)),
        q_c=rng.normal(0, 0.3, n), M_h=[spd(d, 1.0) if dense else np.diag(spd(d, 1.0)) for d in dofs],
        weighting=WeightingSchedule("capped", lam, t1=2.0, t_blend=1.0),
        singularity_threshold=threshold, singularity_damping=damping,
    )


def _laws(arm_set, gains, rng):
    k = arm_set.k
    layout = ArmLayout(arm_set.n_dofs, gains.q_c, gains.M_h)
    p_tool_load = rng.normal(0, 0.15, (k, 3))
    R_tool_load = np.array([rotation_exp(rng.normal(0, 1.0, 3)) for _ in range(k)])
    args = (arm_set, layout, p_tool_load, R_tool_load, gains)
    return CompiledControlLaw(*args), NumpyControlLaw(*args)


def _inputs(arm_set, rng):
    n, k = arm_set.n, arm_set.k
    q = rng.uniform(-1.5, 1.5, n)
    qdot = rng.normal(0, 0.5, n)
    desired = np.concatenate((rng.normal(0, 0.5, 3), rng.normal(size=4), rng.normal(0, 0.3, 12)))
    desired[3:7] /= np.linalg.norm(desired[3:7])
    P_r = rng.normal(0, 1.0, arm_set.n_params)
    P_o = rng.normal(0, 1.0, 7)
    int_e_f = rng.normal(0, 1.0, 6 * k)
    return q, qdot, desired, P_r, P_o, int_e_f


def _assert_same(a, b, fields, rtol):
    for f in fields:
        x, y = np.asarray(getattr(a, f), dtype=float), np.asarray(getattr(b, f), dtype=float)
        assert x.shape == y.shape, f
        scale = max(1.0, float(np.abs(y).max()))
        np.testing.assert_allclose(x, y, rtol=0, atol=rtol * scale, err_msg=f)


@pytest.mark.parametrize("names", [["iiwa14", "gantry7"], ["iiwa14"], ["iiwa14", "iiwa6", "gantry7"],
                                   ["iiwa14_terms", "iiwa6", "gantry7_terms"]],
                         ids=["iiwa+gantry", "one_iiwa", "iiwa+iiwa6+gantry", "with_armature_and_friction"])
@pytest.mark.parametrize("dense", [False, True], ids=["diagonal_gains", "dense_gains"])
def test_compiled_law_equals_the_numpy_reference(names, dense, tmp_path):
    rng = np.random.default_rng(len(names) + 10 * dense)
    arm_set = _arm_set(names, tmp_path)
    if "iiwa14_terms" in names:  # arms with and without joint terms: 85, 70 and 10 b + 4 parameters
        assert [c.parameter_layout.has_joint_terms for c in arm_set.chains] == [True, False, True]
    gains = _gains(arm_set, rng, dense=dense)
    compiled, reference = _laws(arm_set, gains, rng)
    for _trial in range(10):
        q, qdot, desired, P_r, P_o, int_e_f = _inputs(arm_set, rng)
        mc, mn = compiled.measure(q, qdot), reference.measure(q, qdot)
        _assert_same(mc, mn, MEASUREMENT_FIELDS, 1e-11)
        t = rng.uniform(0, 5.0)  # across the capped weighting's blend
        oc = compiled.evaluate(mc, t, desired, P_r, P_o, int_e_f)
        on = reference.evaluate(mn, t, desired, P_r, P_o, int_e_f)
        _assert_same(oc, on, LAW_FIELDS + ("parameter_rates",), 1e-10)
        F_e = rng.normal(0, 10.0, 6 * arm_set.k)
        for x, y in zip(compiled.internal_force_error(mc, F_e), reference.internal_force_error(mn, F_e)):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-11 * np.abs(F_e).max())
        # cond(J) = sqrt(cond(J Jᵀ)): rounding of J Jᵀ moves it by about eps·cond³ (at random
        # postures it reaches 1e5), so that is the scale of agreement to expect.
        c, cn = mc.jacobian_condition, mn.jacobian_condition
        assert np.all(np.abs(c - cn) <= 1e-12 * cn + 1e-14 * cn ** 3)
        # The diagnostics the controller reports, computed by their own kernel.
        np.testing.assert_allclose(mc.null_space_residual, mn.null_space_residual, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(mc.damping, mn.damping, rtol=1e-10, atol=1e-15)
        np.testing.assert_allclose(mc.load_pose_disagreement, mn.load_pose_disagreement, rtol=1e-9, atol=1e-15)
        assert arm_set.k == 1 or mn.load_pose_disagreement[0] > 0.01  # random postures: the arms disagree


def test_damped_pseudo_inverse_near_a_singularity_equals_the_reference(tmp_path):
    """A threshold above every σ_min(J_i) keeps the damping on, so the eigen-decomposition,
    the damping and its exact time derivative (coop_drake.dynamics.redundancy) are all compared."""
    rng = np.random.default_rng(3)
    arm_set = _arm_set(["iiwa14", "gantry7"], tmp_path)
    gains = _gains(arm_set, rng, dense=False, threshold=5.0, damping=0.3)
    compiled, reference = _laws(arm_set, gains, rng)
    for _ in range(10):
        q, qdot, desired, P_r, P_o, int_e_f = _inputs(arm_set, rng)
        mc, mn = compiled.measure(q, qdot), reference.measure(q, qdot)
        assert np.all(mn.damping > 0)
        _assert_same(mc, mn, MEASUREMENT_FIELDS, 1e-10)
        oc = compiled.evaluate(mc, 0.3, desired, P_r, P_o, int_e_f)
        on = reference.evaluate(mn, 0.3, desired, P_r, P_o, int_e_f)
        _assert_same(oc, on, LAW_FIELDS, 1e-9)


def test_results_are_views_of_one_buffer_laid_out_by_the_description(tmp_path):
    """The generated layout: each attribute of the compiled results is a view of its flat
    buffer where MEASUREMENT / LAW_OUTPUT place it; [Ṗ_r; Ṗ_o] and arm 1's load pose are
    views too (no copies); the reference law's results have the same fields."""
    rng = np.random.default_rng(5)
    arm_set = _arm_set(["iiwa14", "iiwa6", "gantry7"], tmp_path)
    compiled, reference = _laws(arm_set, _gains(arm_set, rng, dense=False), rng)
    q, qdot, desired, P_r, P_o, int_e_f = _inputs(arm_set, rng)
    meas = compiled.measure(q, qdot)
    dims = dict(k=arm_set.k, m=max(arm_set.n_dofs), B=compiled.arms.parent.shape[1])
    assert meas.buffer.shape == (MEASUREMENT.size(**dims),)
    # The hand-written layout this description replaced (sizes of its 19 fields, in order).
    k, m, B = dims["k"], dims["m"], dims["B"]
    assert MEASUREMENT.size(**dims) == (9 * k + 3 * k + 6 + 3 * k + 3 * 6 * k * m + 2 * k * m + k + 3 * 36 * k + k
                                        + 12 * k * B + 18 * k * B)
    slices = MEASUREMENT.slices(**dims)
    for name in MEASUREMENT.names:
        view = getattr(meas, name)
        assert view.shape == MEASUREMENT.shapes(**dims)[name], name
        if name not in ("null_space_residual", "damping"):  # those two come from the diagnostics kernel
            assert np.shares_memory(view, meas.buffer[slices[name]]), name
    for attribute, field in ARM_1_LOAD_POSE.items():
        assert np.shares_memory(getattr(meas, attribute), meas.buffer)
        np.testing.assert_array_equal(getattr(meas, attribute), getattr(meas, field)[0])
    out = compiled.evaluate(meas, 0.4, desired, P_r, P_o, int_e_f)
    law_dims = dict(n=arm_set.n, s_r=arm_set.n_params)
    assert out.buffer.shape == (LAW_OUTPUT.size(**law_dims),)
    for name, sl in LAW_OUTPUT.slices(**law_dims).items():
        assert np.shares_memory(getattr(out, name), out.buffer[sl]) and getattr(out, name).size == sl.stop - sl.start
    assert out.P_o_dot.shape == (LOAD_PARAMETER_COUNT,) == (7,)
    rates = out.parameter_rates
    assert np.shares_memory(rates, out.P_r_dot) and np.shares_memory(rates, out.P_o_dot)
    np.testing.assert_array_equal(rates, np.concatenate([getattr(out, f) for f in PARAMETER_RATE_FIELDS]))
    # The reference's dataclasses carry the same fields, generated from the same description.
    mn = reference.measure(q, qdot)
    assert [f.name for f in dataclasses.fields(mn)] == ["qdot", *ARM_1_LOAD_POSE, *ARM_MEASUREMENT_FIELDS, "dynamics"]
    on = reference.evaluate(mn, 0.4, desired, P_r, P_o, int_e_f)
    assert tuple(f.name for f in dataclasses.fields(on)) == LAW_FIELDS
    np.testing.assert_array_equal(on.parameter_rates, np.concatenate((on.P_r_dot, on.P_o_dot)))
    with pytest.raises(AttributeError, match="CompiledMeasurement has no attribute 'Jdot'"):
        _ = meas.Jdot
    with pytest.raises(AttributeError, match="CompiledLawOutput has no attribute 'tau_dot'"):
        _ = out.tau_dot


def test_small_dense_kernels():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(6, 6))
    A = A @ A.T + 0.1 * np.eye(6)
    out = np.empty((6, 6))
    assert cholesky_inverse_kernel(A, out)
    np.testing.assert_allclose(out @ A, np.eye(6), atol=1e-12)
    assert not cholesky_inverse_kernel(np.ones((2, 2)), np.empty((2, 2)))  # singular
    assert not cholesky_inverse_kernel(np.array([[1.0, np.nan], [np.nan, 1.0]]), np.empty((2, 2)))
    ev, u = _min_eigenpair(A)
    w, V = np.linalg.eigh(A)
    assert ev == pytest.approx(w[0], rel=1e-12)
    assert abs(u @ V[:, 0]) == pytest.approx(1.0, abs=1e-10)


def test_bad_inputs_are_named(tmp_path):
    rng = np.random.default_rng(1)
    arm_set = _arm_set(["iiwa14", "gantry7"], tmp_path)
    compiled, _ = _laws(arm_set, _gains(arm_set, rng, dense=False), rng)
    q, qdot, desired, P_r, P_o, int_e_f = _inputs(arm_set, rng)
    with pytest.raises(ValueError, match="q must be a vector of size 14"):
        compiled.measure(q[:-1], qdot)
    bad = qdot.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="qdot contains NaN"):
        compiled.measure(q, bad)
    meas = compiled.measure(q, qdot)
    with pytest.raises(ValueError, match="P_r must be a vector of size"):
        compiled.evaluate(meas, 0.1, desired, P_r[:-1], P_o, int_e_f)
    with pytest.raises(ValueError, match="desired must be a vector of size 19"):
        compiled.evaluate(meas, 0.1, desired[:7], P_r, P_o, int_e_f)


@pytest.mark.parametrize("threshold, damping", [(0.0, 0.0), (0.02, 0.0), (0.0, 0.3)],
                         ids=["no_threshold", "zero_damping", "zero_threshold_with_damping"])
def test_singular_jacobian_without_damping_is_the_same_error_from_both_backends(threshold, damping, tmp_path):
    """At a singular posture J Jᵀ loses rank; with the damped fallback switched off both
    laws refuse instead of returning a meaningless J⁺: the same SingularJacobianError,
    with the same message naming the arm (here the second arm, index 1)."""
    rng = np.random.default_rng(2)
    arm_set = _arm_set(["gantry7", "iiwa14"], tmp_path)
    gains = _gains(arm_set, rng, dense=False, threshold=threshold, damping=damping)
    compiled, reference = _laws(arm_set, gains, rng)
    # iiwa14 at q = 0 is stretched out: joints 1, 3, 5, 7 share one axis, and the
    # translational rows along that axis vanish, so rank J < 6 exactly.
    q = np.concatenate((rng.uniform(-1.0, 1.0, 7), np.zeros(7)))
    for law in (compiled, reference):
        J = law.measure(q + 0.3, np.zeros(14)).J[1]
        assert np.linalg.matrix_rank(J) == 6
    messages = []
    for law in (compiled, reference):
        with pytest.raises(SingularJacobianError, match=r"^arm 1: J J\^T is singular .*singularity_threshold") as info:
            law.measure(q, np.zeros(14))
        messages.append(str(info.value))
    assert messages[0] == messages[1]


def test_gains_of_a_different_arm_set_are_refused(tmp_path):
    rng = np.random.default_rng(4)
    arm_set = _arm_set(["iiwa14", "gantry7"], tmp_path)
    gains = _gains(arm_set, rng, dense=False)
    layout = ArmLayout([7], gains.q_c[:7], gains.M_h[:1])
    with pytest.raises(ValueError, match="different arms"):
        CompiledControlLaw(arm_set, layout, np.zeros((2, 3)), np.stack([np.eye(3)] * 2), gains)
    with pytest.raises(ValueError, match="p_tool_load"):
        CompiledControlLaw(arm_set, ArmLayout([7, 7], gains.q_c, gains.M_h), np.zeros((1, 3)), np.eye(3)[None], gains)


@pytest.mark.parametrize("names", [["iiwa14", "iiwa6", "gantry7"], ["gantry7_terms", "iiwa14", "iiwa14_terms"]],
                         ids=["bodies_only", "with_armature_and_friction"])
def test_compiled_regressor_products_equal_the_numpy_reference(names, tmp_path):
    """Y_r P̂ and Y_rᵀ s (eq. 17) of CompiledArmSet against ArmSetState.dynamics_products
    (itself tested against Drake and AutoDiff) and against the full regressor Y_r."""
    rng = np.random.default_rng(6)
    arm_set = _arm_set(names, tmp_path)
    fast = CompiledArmSet(arm_set)
    for _ in range(10):
        q, qdot, v, a, s = rng.normal(size=(5, arm_set.n))
        P = rng.normal(size=arm_set.n_params)
        st = arm_set.kinematics(q, qdot)
        tau, yts = fast.dynamics_products(q, qdot, v, a, P, s)
        tau_ref, yts_ref = st.dynamics_products(v, a, P, s)
        np.testing.assert_allclose(tau, tau_ref, rtol=0, atol=1e-11 * np.abs(tau_ref).max())
        np.testing.assert_allclose(yts, yts_ref, rtol=0, atol=1e-11 * np.abs(yts_ref).max())
        Y = st.regressor(v, a)
        np.testing.assert_allclose(tau, Y @ P, rtol=0, atol=1e-11 * np.abs(tau_ref).max())
        np.testing.assert_allclose(yts, Y.T @ s, rtol=0, atol=1e-11 * np.abs(yts_ref).max())
    with pytest.raises(ValueError, match="P_hat must be a vector of size"):
        fast.dynamics_products(q, qdot, v, a, P[:-1], s)


def test_the_numpy_reference_law_runs_no_compiled_code(tmp_path, monkeypatch):
    """The numpy backend is an independent reference for the compiled one: measuring,
    evaluating, the internal-force error and the diagnostics of NumpyControlLaw (plain
    and damped pseudo-inverses, and the singular-posture error) call no numba function.
    Every call from Python into a compiled function goes through CPUDispatcher.__call__,
    which is instrumented here (and seen to catch the compiled law)."""
    from numba.core.registry import CPUDispatcher

    rng = np.random.default_rng(9)
    arm_set = _arm_set(["iiwa14", "iiwa6", "gantry7"], tmp_path)
    laws = [_laws(arm_set, _gains(arm_set, rng, dense=True, threshold=threshold, damping=0.3), rng)
            for threshold in (0.02, 5.0)]
    singular_gains = _gains(arm_set, rng, dense=False, threshold=0.0, damping=0.0)
    _, singular = _laws(arm_set, singular_gains, rng)
    q, qdot, desired, P_r, P_o, int_e_f = _inputs(arm_set, rng)
    F_e = rng.normal(0, 10.0, 6 * arm_set.k)
    called = []
    original = CPUDispatcher.__call__

    def spy(dispatcher, *args, **kwargs):
        called.append(dispatcher.py_func.__qualname__)
        return original(dispatcher, *args, **kwargs)

    monkeypatch.setattr(CPUDispatcher, "__call__", spy)
    compiled = laws[0][0]
    compiled.evaluate(compiled.measure(q, qdot), 0.4, desired, P_r, P_o, int_e_f)
    assert "_measure_kernel" in called and "_law_kernel" in called  # the instrument sees compiled calls
    called.clear()
    for _, reference in laws:
        meas = reference.measure(q, qdot)
        out = reference.evaluate(meas, 0.4, desired, P_r, P_o, int_e_f)
        reference.internal_force_error(meas, F_e)
        for value in (meas.jacobian_condition, meas.load_pose_disagreement, meas.null_space_residual,
                      out.parameter_rates):
            assert np.all(np.isfinite(value))
    assert laws[1][1].measure(q, qdot).damping.min() > 0  # the damped branch ran
    q_singular = q.copy()
    q_singular[:7] = 0.0  # iiwa14 stretched out
    with pytest.raises(SingularJacobianError, match="arm 0"):
        singular.measure(q_singular, qdot)
    assert called == []
