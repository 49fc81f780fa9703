"""Composite adaptation of the load's parameters (coop_drake.law.composite_adaptation, issue 26
item 1): the prediction-error term added to (47) and its filter states.

* the filtered regression against an independent reference: along an analytic motion whose
  wrench comes from eq. (18)'s regressor, the filter states integrated from their rate give
  W_f P_o = F_f (so the term vanishes at the true parameters), and W_f equals eq. (18)'s
  regressor filtered by the batch identification's own filter;
* the compiled kernels against the numpy reference (the tolerance of tests/test_compiled_law.py);
* the settings' named errors;
* closed loop on two_iiwa_box: off (absent, ``{}``) and on with zero gains are the paper's law
  bit for bit; on, V of eq. (54) does not increase (the claims experiment's test of (54)).
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np
import pytest
from identify_logs import BOX, GRAVITY, analytic_motion, exact_wrench
from test_compiled_law import LAW_FIELDS, _arm_set, _assert_same, _gains, _inputs, _laws

from coop_drake.dynamics.load_identification import first_order_filter, momentum_regressor
from coop_drake.dynamics.load_regressor import load_regressor
from coop_drake.errors import GainError
from coop_drake.law.composite_adaptation import (
    FILTER_STATE_SIZE,
    CompositeAdaptation,
    composite_term_numpy,
    filter_rate_numpy,
    prediction_regressor_numpy,
)
from coop_drake.law.layout import COMPOSITE_FILTER_STATE

REPO = pathlib.Path(__file__).resolve().parents[1]
LAM = 20.0


def _filter_run(dt: float, duration: float = 2.0, P_o=BOX):
    """The filter state integrated by RK4 (step dt) along the analytic motion, from [Φ(0); 0; 0], with
    F_o the motion's exact wrench (eq. 18; G = 1 so that G F_e = F_o). Returns the sample
    times, the motion there, the wrench and the states (N, FILTER_STATE_SIZE)."""
    fine = np.arange(0.0, duration + dt / 4, dt / 2)  # RK4's half steps
    m = analytic_motion(fine)
    F = exact_wrench(m, P_o)
    G = np.eye(6)

    def rate(j, z):
        return filter_rate_numpy(LAM, m["R"][j], np.r_[m["v"][j], m["w"][j]], G, F[j], z)

    z = np.zeros(FILTER_STATE_SIZE)  # Φ_f(0) = Φ(0): the motion does not start at rest
    z[COMPOSITE_FILTER_STATE.slice("Phi_f")] = momentum_regressor(m["R"][:1], m["w"][:1], m["v"][:1]).reshape(-1)
    states = [z]
    for j in range(0, fine.size - 2, 2):
        k1 = rate(j, z)
        k2 = rate(j + 1, z + 0.5 * dt * k1)
        k3 = rate(j + 1, z + 0.5 * dt * k2)
        k4 = rate(j + 2, z + dt * k3)
        z = z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        states.append(z)
    keep = slice(0, None, 2)
    return fine[keep], {key: value[keep] for key, value in m.items()}, F[keep], np.array(states)


def test_the_prediction_error_vanishes_at_the_true_parameters():
    """F_f = W_f P_o along an analytic motion (the wrench from eq. 18, not from the momentum
    form): the filter's rate and the regressor assembled from the states are right. Measured
    with RK4 at 1 ms: max |W_f P_o − F_f| = 2.4e-11 of max |F_f| (1.5e-12 at 0.5 ms: the
    method's h⁴); the shipped wrong estimate (mass −50 %, inertia +50 %) gives 0.50 of it."""
    t, m, F, Z = _filter_run(1e-3)
    W = np.stack([prediction_regressor_numpy(m["R"][n], np.r_[m["v"][n], m["w"][n]], Z[n], LAM, GRAVITY)[0]
                  for n in range(t.size)])
    F_f = Z[:, COMPOSITE_FILTER_STATE.slice("F_f")]
    scale = np.abs(F_f).max()
    err = np.abs(np.einsum("nap,p->na", W, BOX) - F_f).max() / scale
    assert err < 1e-10, err
    wrong = BOX * np.r_[0.5, [1.5] * 6]
    assert np.abs(np.einsum("nap,p->na", W, wrong) - F_f).max() / scale > 0.1
    # the term of (47c) is zero at the truth, a descent direction of ½e_pᵀK_pe_p elsewhere
    s = CompositeAdaptation.build(prediction_gain=[0.1, 3.0], filter_bandwidth=LAM)
    Gamma = np.diag([2.0] + [0.02] * 6)
    n = t.size // 2
    xdot = np.r_[m["v"][n], m["w"][n]]
    at_truth = composite_term_numpy(s, Gamma, m["R"][n], xdot, Z[n], BOX, GRAVITY)
    elsewhere = composite_term_numpy(s, Gamma, m["R"][n], xdot, Z[n], wrong, GRAVITY)
    assert np.abs(at_truth).max() < 1e-8 * np.abs(elsewhere).max()
    e_p = W[n] @ (wrong - BOX)
    assert (W[n] @ elsewhere) @ (s.weights * e_p) < 0  # d/dt ½e_pᵀK_pe_p < 0 along the term


def test_the_filtered_regressor_is_the_filtered_eq18_regressor():
    """W_f from the controller's filter states equals H[Y_o(R, ω, ẋ, ẍ)] (eq. 18 with the
    analytic accelerations) filtered by the batch identification's first-order-hold filter
    (an independent discretisation): measured 3.4e-6 of the largest entry at 1 ms and 8.6e-7
    at 0.5 ms (the hold's O(Δt²))."""
    t, m, _, Z = _filter_run(1e-3)
    W = np.stack([prediction_regressor_numpy(m["R"][n], np.r_[m["v"][n], m["w"][n]], Z[n], LAM, GRAVITY)[0]
                  for n in range(t.size)])
    Y = np.stack([load_regressor(m["R"][n], m["w"][n], np.r_[m["v"][n], m["w"][n]], np.r_[m["a"][n], m["alpha"][n]],
                                 GRAVITY) for n in range(t.size)])
    HY = first_order_filter(t, Y, LAM)
    err = np.abs(W - HY).max() / np.abs(HY).max()
    assert err < 1.5e-5, err


@pytest.mark.parametrize("dense", [False, True], ids=["diagonal_gains", "dense_gains"])
def test_compiled_composite_term_and_filter_rate_equal_the_numpy_reference(dense, tmp_path):
    rng = np.random.default_rng(26 + dense)
    arm_set = _arm_set(["iiwa14", "gantry7"], tmp_path)
    gains = _gains(arm_set, rng, dense=dense)
    gains = dataclasses.replace(gains, composite=CompositeAdaptation.build(prediction_gain=[0.3, 2.0],
                                                                           filter_bandwidth=15.0))
    off = dataclasses.replace(gains, composite=CompositeAdaptation())
    compiled, reference = _laws(arm_set, gains, np.random.default_rng(1))
    compiled_off, _ = _laws(arm_set, off, np.random.default_rng(1))  # the same grasps
    for _trial in range(10):
        q, qdot, desired, P_r, P_o, int_e_f = _inputs(arm_set, rng)
        Z = rng.normal(0, 1.0, FILTER_STATE_SIZE)
        mc, mn = compiled.measure(q, qdot), reference.measure(q, qdot)
        t = rng.uniform(0, 5.0)
        oc = compiled.evaluate(mc, t, desired, P_r, P_o, int_e_f, filter_state=Z)
        on = reference.evaluate(mn, t, desired, P_r, P_o, int_e_f, filter_state=Z)
        _assert_same(oc, on, LAW_FIELDS + ("parameter_rates",), 1e-10)
        paper = compiled_off.evaluate(compiled_off.measure(q, qdot), t, desired, P_r, P_o, int_e_f)
        assert np.abs(oc.P_o_dot - paper.P_o_dot).max() > 1e-3 * np.abs(paper.P_o_dot).max()  # the term acts
        np.testing.assert_array_equal(oc.P_r_dot, paper.P_r_dot)  # … on (47) only
        np.testing.assert_array_equal(oc.tau, paper.tau)
        F_e = rng.normal(0, 10.0, 6 * arm_set.k)
        rc, rn = compiled.composite_filter_rate(mc, F_e, Z), reference.composite_filter_rate(mn, F_e, Z)
        np.testing.assert_allclose(rc, rn, rtol=0, atol=1e-11 * np.abs(rn).max())
    with pytest.raises(ValueError, match="filter_state"):
        compiled.evaluate(mc, 0.0, desired, P_r, P_o, int_e_f)
    with pytest.raises(ValueError, match="filter_state"):
        reference.evaluate(mn, 0.0, desired, P_r, P_o, int_e_f)


@pytest.mark.parametrize("settings, message", [
    ({"prediction_gain": [1.0]}, r"composite.prediction_gain must be 2 finite values >= 0"),
    ({"prediction_gain": [1.0, -1.0]}, r"composite.prediction_gain must be 2 finite values >= 0"),
    ({"prediction_gain": [1.0, float("nan")]}, r"composite.prediction_gain must be 2 finite values >= 0"),
    ({"filter_bandwidth": 10.0}, r"composite.filter_bandwidth is given but controller.composite.prediction_gain "
                                 r"is not"),
    ({"prediction_gain": [1.0, 1.0], "filter_bandwidth": 0.0}, r"composite.filter_bandwidth must be a finite "
                                                                r"number > 0"),
    ({"prediction_gain": [1.0, 1.0], "filter_bandwidth": 600.0, "integration_step": 1e-3},
     r"composite.filter_bandwidth 600 1/s is too fast for the integration step 0.001 s"),
])
def test_bad_settings_are_named(settings, message):
    with pytest.raises(GainError, match=message):
        CompositeAdaptation.build(name="controller.composite", **settings)


def test_settings_off_and_on():
    from coop_drake.config.controller_config import GAIN_NAMES, CompositeConfig

    assert not CompositeAdaptation.build().enabled
    assert CompositeConfig().settings() == CompositeAdaptation()  # the section's defaults: off
    row = next(r for r in GAIN_NAMES if r.yaml_key == "composite")  # its keys' symbols and units, from the fields
    assert "prediction_gain: K_p" in row.symbol and "filter_bandwidth: 1/s" in row.unit
    s = CompositeAdaptation.build(prediction_gain=[0.1, 2.0], integration_step=1e-3)
    assert s.enabled and s.filter_bandwidth == 20.0
    np.testing.assert_array_equal(s.weights, [0.1] * 3 + [2.0] * 3)


# --------------------------------------------------------------------------------------
# closed loop on two_iiwa_box
# --------------------------------------------------------------------------------------


def _scenario_with(tmp_path, composite_yaml: str | None, name: str = "two_iiwa_box"):
    """The shipped scenario, with ``composite:`` as YAML text under ``controller:`` (None: absent)."""
    from coop_drake.config.scenario import load_scenario

    text = (REPO / "models" / "scenarios" / f"{name}.yaml").read_text()
    if composite_yaml is not None:
        text = text.replace("\ncontroller:\n", f"\ncontroller:\n  composite: {composite_yaml}\n", 1)
    path = tmp_path / f"{name}_{abs(hash(composite_yaml))}.yaml"
    path.write_text(text)
    for sdf in (REPO / "models").glob("*.sdf"):  # the scenario's relative model paths
        target = tmp_path / sdf.name
        if not target.exists():
            target.symlink_to(sdf)
    return load_scenario(path)


def _run(scenario, duration):
    from coop_drake.app.simulation import build_simulation, run_simulation

    sim = build_simulation(scenario)
    log = run_simulation(sim, duration, handle_signals=False)
    assert log.status == "completed"
    return sim, log


def test_off_is_the_papers_law_bit_for_bit(tmp_path):
    """Absent, ``{}``, and on with zero prediction gains (its filters running): the same
    closed-loop run, every logged signal bit for bit."""
    logs = [_run(_scenario_with(tmp_path, text), 0.5)[1] for text in (None, "{}", "{prediction_gain: [0.0, 0.0]}")]
    assert list(logs[0].signals) == list(logs[1].signals) == list(logs[2].signals)
    assert "parameter_estimates" in logs[0].signals and "actuation" in logs[0].signals
    for name in logs[0].signals:
        for other in logs[1:]:
            np.testing.assert_array_equal(other[name].values, logs[0][name].values, err_msg=name)
    on = _run(_scenario_with(tmp_path, "{prediction_gain: [0.05, 5.0]}"), 0.5)[1]
    assert not np.array_equal(on["parameter_estimates"].values, logs[0]["parameter_estimates"].values)
    from coop_drake.law.composite_adaptation import COMPOSITE_KERNEL_SIGNATURES

    for name, (dispatcher, signature) in COMPOSITE_KERNEL_SIGNATURES.items():
        assert dispatcher.signatures == [tuple(signature)], name  # compiled at import, none lazily in the loop


def test_composite_needs_the_adaptive_kind(tmp_path):
    from coop_drake.app.simulation import build_simulation

    sc = _scenario_with(tmp_path, "{prediction_gain: [0.05, 5.0]}")
    sc.controller.kind = "pd_gravity"
    with pytest.raises(GainError, match="composite adaptation .* needs the adaptive kind"):
        build_simulation(sc)


def test_the_filter_must_be_slow_enough_for_the_plant_step(tmp_path):
    from coop_drake.app.simulation import build_simulation

    sc = _scenario_with(tmp_path, "{prediction_gain: [0.05, 5.0], filter_bandwidth: 600.0}")
    with pytest.raises(GainError, match=r"controller\.composite\.filter_bandwidth 600 1/s is too fast for the "
                                        r"integration step 0\.001 s"):
        build_simulation(sc)


def test_lyapunov_function_does_not_increase_with_composite_adaptation(tmp_path):
    """V of eq. (54) along a measured closed-loop run with composite adaptation on: V̇ =
    −ρ_rᵀK_rρ_r − ρ_oᵀK_oρ_o − e_pᵀK_pe_p ≤ 0 (docs/identification.md, "Composite adaptation"),
    checked as the claims experiment checks (54) for the paper's law: the largest rise between
    samples within its 1 % allowance (the discrete loop's O(h)), and V falls. The prediction
    term dissipates more: V(3 s) is below the paper's law's."""
    from coop_drake.app.experiments.claims import V_RELATIVE_INCREASE_TOLERANCE
    from coop_drake.app.experiments.common import largest_relative_increase, lyapunov_function

    V = {}
    for label, text in (("paper", None), ("composite", "{prediction_gain: [0.05, 5.0]}")):
        sim, log = _run(_scenario_with(tmp_path, text), 3.0)
        V[label] = lyapunov_function(sim, log)["V"]
    inc, _ = largest_relative_increase(V["composite"])
    assert inc <= V_RELATIVE_INCREASE_TOLERANCE, inc
    assert V["composite"][-1] < V["composite"][0]
    assert V["composite"][-1] < V["paper"][-1]
    assert V["composite"][0] == V["paper"][0]


def test_both_backends_agree_with_composite_adaptation_and_every_modification_on(tmp_path):
    """(47c) is added before the robustness modifications (so projection keeps the composite
    estimate physical): with σ, the dead zone and projection on too, the compiled law and the
    reference agree (to the tolerance of the modifications' own comparison,
    tests/test_adaptation_modifications.py)."""
    from test_adaptation_modifications import _random_load

    from coop_drake.geometry.rotation import rotation_exp
    from coop_drake.law.adaptation_modifications import AdaptationModifications
    from coop_drake.law.compiled_law import CompiledControlLaw
    from coop_drake.law.reference_law import ArmLayout, NumpyControlLaw

    rng = np.random.default_rng(12)
    arm_set = _arm_set(["iiwa14_terms", "gantry7_terms"], tmp_path)
    modifications = AdaptationModifications.build(sigma=0.4, dead_zone=0.05, dead_zone_width=0.05, projection=True,
                                                  projection_step=1e-3)
    gains = dataclasses.replace(_gains(arm_set, rng, dense=False), modifications=modifications,
                                composite=CompositeAdaptation.build(prediction_gain=[0.3, 2.0]))
    P_r0, P_o0 = arm_set.true_parameters(), _random_load(rng)
    p_tool_load = rng.normal(0, 0.15, (2, 3))
    R_tool_load = np.array([rotation_exp(rng.normal(0, 1.0, 3)) for _ in range(2)])
    args = (arm_set, ArmLayout(arm_set.n_dofs, gains.q_c, gains.M_h), p_tool_load, R_tool_load)
    laws = [engine(*args, g, initial_estimates=(P_r0, P_o0)) for engine, g in (
        (CompiledControlLaw, gains), (NumpyControlLaw, gains),
        (CompiledControlLaw, dataclasses.replace(gains, composite=CompositeAdaptation())))]
    changed = 0
    for _ in range(20):
        q, qdot, desired, _, _, int_e_f = _inputs(arm_set, rng)
        P_r = P_r0 * rng.uniform(0.2, 1.5) * (1.0 + rng.normal(0, 0.01, P_r0.size))  # as that test: λ_min simple
        P_o = P_o0 * rng.uniform(0.2, 1.5) * (1.0 + rng.normal(0, 0.01, 7))
        Z = rng.normal(0, 1.0, FILTER_STATE_SIZE)
        a, b, c = (np.asarray(law.evaluate(law.measure(q, qdot), 1.3, desired, P_r, P_o, int_e_f,
                                           filter_state=Z).parameter_rates) for law in laws)
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(b).max()))
        changed += not np.allclose(a, c)
    assert changed > 0
