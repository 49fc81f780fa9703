"""Robustness modifications of (46)–(47) beyond the paper (coop_drake.law.adaptation_modifications).

Off by default (the golden test holds the default law bit for bit); when on: the numpy
and numba implementations agree, projection keeps every body physical under an
adversarial adaptation gain for explicit Euler steps, its correction only makes V̇ of
eq. (54) more negative, σ pulls P̂ toward P̂(0), the dead zone stops adaptation inside it.
"""

import dataclasses

import numpy as np
import pytest
from test_scenario import GOOD as GOOD_SCENARIO

from coop_drake.config.controller_config import ControllerConfig, RobustAdaptationConfig, make_gains
from coop_drake.config.scenario import load_scenario
from coop_drake.dynamics.inertial_parameters import body_parameter_violation, load_parameter_violation
from coop_drake.dynamics.robot_parameters import ArmParameterLayout, RobotParameterLayout
from coop_drake.errors import GainError, ParameterEstimateError, ScenarioError
from coop_drake.law.adaptation_modifications import (
    AdaptationModifications,
    AdaptationModifier,
    adaptation_modifier,
    body_pseudo_inertia_basis,
    dead_zone_factor,
    pseudo_inertia,
)
from coop_drake.law.gains import ControllerGains

# --- a synthetic P̂ layout: two arms, one with armatures/frictions and a massless body ---------------


def _random_body(rng, scale=1.0):
    """10 parameters of a random rigid body (box-like principal moments, random COM and rotation)."""
    m = scale * rng.uniform(0.5, 5.0)
    c = rng.normal(0, 0.1, 3)
    a = rng.uniform(0.02, 0.3, 3)
    moments = m / 12.0 * np.array([a[1] ** 2 + a[2] ** 2, a[0] ** 2 + a[2] ** 2, a[0] ** 2 + a[1] ** 2])
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    I_c = Q @ np.diag(moments) @ Q.T
    I_o = I_c + m * (c @ c * np.eye(3) - np.outer(c, c))
    return np.concatenate(([m], m * c, [I_o[0, 0], I_o[1, 1], I_o[2, 2], I_o[0, 1], I_o[0, 2], I_o[1, 2]]))


def _random_load(rng):
    p = _random_body(rng)
    m = p[0]
    c = p[1:4] / m
    I_o = np.array([[p[4], p[7], p[8]], [p[7], p[5], p[9]], [p[8], p[9], p[6]]])
    I_c = I_o - m * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([m, I_c[0, 0], I_c[1, 1], I_c[2, 2], I_c[0, 1], I_c[0, 2], I_c[1, 2]])


@pytest.fixture
def problem():
    """A layout, P̂(0), Γ⁻¹ diagonals and the index of the massless body's block."""
    rng = np.random.default_rng(3)
    arms = [ArmParameterLayout([f"a{j}" for j in range(3)], [f"j{j}" for j in range(3)],
                               armature_joints=(0, 2), friction_joints=(1,)),
            ArmParameterLayout([f"b{j}" for j in range(2)], [f"k{j}" for j in range(2)], friction_joints=(0,))]
    layout = RobotParameterLayout(arms)
    P_r0 = np.concatenate([_random_body(rng) for _ in range(3)] + [[0.3, 0.5, 2.0]]
                          + [_random_body(rng), np.zeros(10), [0.0]])  # arm 1: body b1 massless, friction 0
    P_o0 = _random_load(rng)
    gain_r = rng.uniform(0.1, 2.0, layout.size)
    gain_o = rng.uniform(0.1, 2.0, 7)
    massless = slice(33 + 10, 33 + 20)
    return layout, P_r0, P_o0, gain_r, gain_o, massless


def _modifier(problem, **settings):
    layout, P_r0, P_o0, gain_r, gain_o, _ = problem
    mods = AdaptationModifications.build(**settings)
    return AdaptationModifier(mods, np.diag(gain_r), np.diag(gain_o), P_r0, P_o0, layout)


def _shrunk(mod, rng, lo, hi, noise=0.01):
    """P̂(0) with each body, the load and each scalar scaled by its own factor in [lo, hi] (λ(J̃) = the
    factor), plus a relative noise of each entry."""
    factor = np.ones(mod.P0.size)
    for idx in mod.group_index:
        factor[idx[idx < mod.P0.size]] = rng.uniform(lo, hi)
    factor[mod.scalar_index] = rng.uniform(lo, hi, mod.scalar_index.size)
    return mod.P0 * factor * (1.0 + rng.normal(0, noise, mod.P0.size))


def _both(mod, P, rates, s_r, s_o, w):
    a = mod.apply_numpy(P, rates, s_r, s_o, w)
    b = np.array(rates, dtype=float)
    mod.apply_compiled(np.ascontiguousarray(P), b, np.ascontiguousarray(s_r), np.ascontiguousarray(s_o), w)
    return a, b


def _bodies_physical(mod, problem, P):
    """Every non-massless body, the load and the scalars of P are physical (and within the margin)."""
    layout, P_r0, *_ = problem
    s_r = layout.size
    for sl, arm in zip(layout.arm_slices, layout.arms):
        for j in range(arm.num_bodies):
            block = P[sl.start + 10 * j: sl.start + 10 * j + 10]
            if np.any(P_r0[sl.start + 10 * j: sl.start + 10 * j + 10]):
                assert body_parameter_violation(block) == "", (arm.body_names[j], block)
            else:
                assert not np.any(block)  # a massless body stays massless
        assert np.all(P[sl.start + 10 * arm.num_bodies: sl.stop] >= 0.0)
    assert load_parameter_violation(P[s_r:]) == ""
    margins = mod.estimate_margins(P)
    assert margins["groups"].min() > mod.settings.projection_margin
    positive = mod.P0[mod.scalar_index] > 0
    assert np.all(margins["scalars"][positive] > mod.settings.projection_margin)


# --- off by default ------------------------------------------------------------------------------------


def test_modifications_are_off_by_default_and_the_law_is_the_papers():
    assert not ControllerConfig().robust_adaptation.settings(0.001).enabled
    assert not ControllerGains.__dataclass_fields__["modifications"].default.enabled
    sc = load_scenario("two_iiwa_box")
    gains = make_gains(sc.controller, dofs=[7, 7], bodies=[8, 8], grasp_offsets_load=np.array([[-0.15, 0, 0],
                       [0.15, 0, 0]]), nominal_q=np.zeros(14), integration_step=sc.time_step)
    assert not gains.modifications.enabled
    assert adaptation_modifier(gains, None, None) is None  # no modifier: nothing runs after the kernel


# --- configuration: clear errors -----------------------------------------------------------------------


@pytest.mark.parametrize("changes, match", [
    ({"sigma": -1.0}, r"controller\.robust_adaptation\.sigma must be a finite number >= 0"),
    ({"dead_zone": float("nan")}, r"controller\.robust_adaptation\.dead_zone must be a finite number >= 0"),
    ({"dead_zone_width": "wide"}, r"controller\.robust_adaptation\.dead_zone_width must be a finite number"),
    ({"projection": "yes"}, r"controller\.robust_adaptation\.projection must be true or false"),
    ({"projection": True, "projection_margin": 0.0}, r"projection_margin must be in \(0, 1\)"),
    ({"projection": True, "projection_margin": 0.5, "projection_zone": 0.6},
     r"projection_zone must be > 0 with projection_margin \+ projection_zone <= 1"),
    ({"projection": True, "projection_step": -1e-3}, r"projection_step must be a finite number >= 0"),
])
def test_bad_settings_name_the_key(changes, match):
    with pytest.raises(GainError, match=match):
        dataclasses.replace(RobustAdaptationConfig(), **changes).settings(0.001)


def test_projection_needs_a_step_bound_and_takes_the_plant_step():
    cfg = RobustAdaptationConfig(projection=True)
    with pytest.raises(GainError, match=r"projection_step must be > 0 s with projection on"):
        cfg.settings(None)
    assert cfg.settings(0.002).projection_step == 0.002
    assert dataclasses.replace(cfg, projection_step=0.01).settings(0.002).projection_step == 0.01


def test_modifications_need_diagonal_adaptation_gains_and_initial_estimates(problem):
    layout, P_r0, P_o0, gain_r, gain_o, _ = problem
    mods = AdaptationModifications.build(sigma=1.0)
    dense = np.diag(gain_r)
    dense[0, 1] = dense[1, 0] = 0.01
    with pytest.raises(GainError, match="needs a diagonal robot adaptation gain"):
        AdaptationModifier(mods, dense, np.diag(gain_o), P_r0, P_o0, layout)
    with pytest.raises(GainError, match="needs diagonal adaptation gains"):
        ControllerGains.build(dofs=[6], num_robot_parameters=layout.size, grasp_offsets_load=np.zeros((1, 3)),
                              gamma=1.0, mu=-1.0, K_r=1.0, K_o=1.0, adaptation_r=dense, adaptation_o=1.0, K_f=0.0,
                              internal_force_load=np.zeros(6), q_c=np.zeros(6), M_h=[np.eye(6)],
                              weighting=ControllerConfig().weighting.schedule(), modifications=mods)
    gains = dataclasses.replace(make_gains(ControllerConfig(robust_adaptation=RobustAdaptationConfig(sigma=1.0)),
                                           dofs=[7, 7], bodies=[8, 8], grasp_offsets_load=np.zeros((2, 3)),
                                           nominal_q=np.zeros(14), derived_joint_damping=np.ones(14),
                                           derived_load_damping=np.ones(6)))
    with pytest.raises(GainError, match="needs the initial estimates"):
        adaptation_modifier(gains, None, None)
    with pytest.raises(ParameterEstimateError, match="P̂_r\\(0\\) must have"):
        AdaptationModifier(mods, np.diag(gain_r), np.diag(gain_o), P_r0[:-1], P_o0, layout)


# test_scenario's minimal valid scenario with a robust_adaptation section
SCENARIO = GOOD_SCENARIO + """controller:
  robust_adaptation: ROBUST
"""


def test_scenario_yaml_reads_the_section_and_refuses_unknown_keys(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO.replace("ROBUST", "{sigma: 0.5, projection: true, dead_zone: 2}"))
    ra = load_scenario(str(path)).controller.robust_adaptation
    assert (ra.sigma, ra.projection, ra.dead_zone) == (0.5, True, 2.0)
    assert ra.settings(0.001) == AdaptationModifications(sigma=0.5, projection=True, dead_zone=2.0,
                                                         projection_step=0.001)
    path.write_text(SCENARIO.replace("ROBUST", "{sigmaa: 0.5}"))
    with pytest.raises(ScenarioError, match=r"unknown key 'sigmaa'.*did you mean 'sigma'"):
        load_scenario(str(path))


# --- the pseudo-inertia ----------------------------------------------------------------------------------


def test_pseudo_inertia_is_positive_definite_exactly_for_rigid_bodies():
    rng = np.random.default_rng(0)
    E = body_pseudo_inertia_basis()
    for _ in range(300):
        p = _random_body(rng)
        m, h = p[0], p[1:4]
        I_o = np.array([[p[4], p[7], p[8]], [p[7], p[5], p[9]], [p[8], p[9], p[6]]])
        J = pseudo_inertia(p)
        np.testing.assert_allclose(J[:3, :3], 0.5 * np.trace(I_o) * np.eye(3) - I_o, atol=1e-15)
        np.testing.assert_allclose(J[:3, 3], h, atol=1e-15)
        assert J[3, 3] == m
        np.testing.assert_allclose(np.einsum("i,ijk->jk", p, E), J, atol=0)
        assert np.linalg.eigvalsh(J)[0] > 0 and body_parameter_violation(p) == ""
        q = p + rng.normal(0, 1.0, 10) * np.abs(p).max()  # mostly not a rigid body
        assert (np.linalg.eigvalsh(pseudo_inertia(q))[0] > 1e-9) <= (body_parameter_violation(q) == "")
        assert (body_parameter_violation(q) == "") <= (np.linalg.eigvalsh(pseudo_inertia(q))[0] > -1e-9)
    load = _random_load(rng)
    assert np.linalg.eigvalsh(pseudo_inertia(load))[0] > 0 and load_parameter_violation(load) == ""


# --- the two backends ------------------------------------------------------------------------------------


def test_numpy_and_numba_agree_on_every_branch(problem):
    rng = np.random.default_rng(7)
    mod = _modifier(problem, sigma=0.3, dead_zone=0.5, dead_zone_width=0.4, projection=True, projection_step=1e-3,
                    projection_margin=0.1, projection_zone=0.3)
    s_r_len = 5
    hits = {"zone": 0, "guard": 0, "dead": 0, "ramp": 0}
    for _trial in range(300):
        # Estimates anywhere from well inside to the edge of the set: P0 shrunk per body by a random factor.
        P = _shrunk(mod, rng, 0.11, 1.3)
        if mod.estimate_margins(P)["groups"].min() <= mod.settings.projection_margin:
            continue
        rates = rng.normal(0, 10.0 ** rng.uniform(-2, 4), mod.P0.size)
        spread = 10.0 ** rng.uniform(-1.5, 0.0)
        s_r, s_o = rng.normal(0, spread, s_r_len), rng.normal(0, spread, 6)
        w = rng.uniform(0.5, 3.0)
        a, b = _both(mod, P, rates, s_r, s_o, w)
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-12 * np.abs(rates).max())
        norm = w * np.sqrt(s_r @ s_r + s_o @ s_o)
        hits["dead"] += norm <= 0.5
        hits["ramp"] += 0.5 < norm < 0.9
        lam = mod.estimate_margins(P)["groups"]
        hits["zone"] += bool(np.any(lam < 0.4))
        hits["guard"] += bool(np.any(np.abs(a - rates) > 1e-9 * np.abs(rates).max()) and np.any(lam < 0.2))
    assert min(hits.values()) > 5, hits  # every branch was compared


def test_the_compiled_law_and_the_reference_agree_with_all_modifications_on(tmp_path):
    from test_compiled_law import _arm_set, _gains, _inputs

    from coop_drake.geometry.rotation import rotation_exp
    from coop_drake.law.compiled_law import CompiledControlLaw
    from coop_drake.law.reference_law import ArmLayout, NumpyControlLaw

    rng = np.random.default_rng(11)
    arm_set = _arm_set(["iiwa14_terms", "gantry7_terms"], tmp_path)
    gains = dataclasses.replace(_gains(arm_set, rng, dense=False), modifications=AdaptationModifications.build(
        sigma=0.4, dead_zone=0.05, dead_zone_width=0.05, projection=True, projection_step=1e-3))
    P_r0, P_o0 = arm_set.true_parameters(), _random_load(rng)
    p_tool_load = rng.normal(0, 0.15, (2, 3))
    R_tool_load = np.array([rotation_exp(rng.normal(0, 1.0, 3)) for _ in range(2)])
    args = (arm_set, ArmLayout(arm_set.n_dofs, gains.q_c, gains.M_h), p_tool_load, R_tool_load, gains)
    compiled = CompiledControlLaw(*args, initial_estimates=(P_r0, P_o0))
    reference = NumpyControlLaw(*args, initial_estimates=(P_r0, P_o0))
    plain = CompiledControlLaw(*args[:-1], dataclasses.replace(gains, modifications=AdaptationModifications()))
    changed = 0
    for _ in range(20):
        q, qdot, desired, _, _, int_e_f = _inputs(arm_set, rng)
        # Scaled copies of P̂(0), perturbed: λ_min(J̃) is a simple eigenvalue (at a repeated one its
        # gradient is not unique, and the two eigen-solvers may pick different eigenvectors).
        P_r = P_r0 * rng.uniform(0.2, 1.5) * (1.0 + rng.normal(0, 0.01, P_r0.size))
        P_o = P_o0 * rng.uniform(0.2, 1.5) * (1.0 + rng.normal(0, 0.01, 7))
        outs = [law.evaluate(law.measure(q, qdot), 1.3, desired, P_r, P_o, int_e_f)
                for law in (compiled, reference, plain)]
        a, b, c = (np.asarray(o.parameter_rates) for o in outs)
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(b).max()))
        np.testing.assert_array_equal(outs[0].tau, outs[2].tau)  # only Ṗ̂ is modified
        changed += not np.allclose(a, c)
    assert changed > 0


# --- properties -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["numpy", "compiled"])
@pytest.mark.parametrize("step_fraction", [1.0, 0.37])
def test_projection_keeps_every_body_physical_under_an_adversarial_gain(problem, backend, step_fraction):
    """Explicit Euler with a huge rate that drives every estimate toward zero and beyond (mass,
    inertia and frictions negative): each step, at the bound h or shorter, stays in the set."""
    rng = np.random.default_rng(5)
    h = 1e-3
    mod = _modifier(problem, projection=True, projection_step=h)
    P = mod.P0.copy()
    s = np.zeros(5)
    lowest = np.inf
    for step in range(3000):
        push = -(1e4 if step % 2 else 1e2) * np.abs(mod.P0) - 1e3 * rng.normal(0, 1.0, P.size) * np.abs(mod.P0).max()
        if backend == "numpy":
            rate = mod.apply_numpy(P, push, s, np.zeros(6), 1.0)
        else:
            rate = push.copy()
            mod.apply_compiled(P, rate, s, np.zeros(6), 1.0)
        P = P + step_fraction * h * rate  # the simulator's explicit Euler update
        _bodies_physical(mod, problem, P)
        lowest = min(lowest, mod.estimate_margins(P)["groups"].min())
    assert lowest < mod.settings.projection_margin + mod.settings.projection_zone  # driven into the zone


def test_without_projection_the_same_input_leaves_the_set(problem):
    mod = _modifier(problem, sigma=1e-9)  # on, but no projection: the paper's rate, nearly
    P = mod.P0.copy()
    push = -1e4 * np.abs(mod.P0)
    for _ in range(200):
        P = P + 1e-3 * mod.apply_numpy(P, push, np.zeros(5), np.zeros(6), 1.0)
    assert mod.estimate_margins(P)["groups"].min() < 0


def test_projection_only_makes_the_lyapunov_derivative_more_negative(problem):
    """With the true parameters inside the inner set (λ ≥ ε + δ) and the step guard idle, the
    correction satisfies P̃ᵀΓ(Ṗ̂_proj − Ṗ̂) ≤ 0: V̇ of eq. (54) only decreases (Γ = (Γ⁻¹)⁻¹)."""
    rng = np.random.default_rng(9)
    mod = _modifier(problem, projection=True, projection_step=1e-12, projection_margin=0.05, projection_zone=0.3)
    Gamma = 1.0 / mod.gain
    acted = 0
    for _ in range(400):
        P_true = mod.P0 * rng.uniform(0.9, 1.3)  # λ(J̃) ≥ 0.9 > ε + δ
        P = _shrunk(mod, rng, 0.06, 0.5)
        if mod.estimate_margins(P)["groups"].min() <= 0.05:
            continue
        rates = rng.normal(0, 1.0, P.size)
        projected = mod.apply_numpy(P, rates, np.zeros(5), np.zeros(6), 1.0)
        keep = np.ones(P.size, bool)
        keep[mod.frozen_index] = False
        change = np.where(keep, projected - rates, 0.0)
        assert (P - P_true) @ (Gamma * change) <= 1e-12 * np.abs(rates).max() * np.abs(P).max() * Gamma.max()
        acted += np.any(np.abs(change) > 0)
    assert acted > 50


def test_projection_does_nothing_well_inside_the_set(problem):
    rng = np.random.default_rng(2)
    mod = _modifier(problem, projection=True, projection_step=1e-3)
    rates = rng.normal(0, 0.1, mod.P0.size)
    out = mod.apply_numpy(mod.P0, rates, np.zeros(5), np.zeros(6), 1.0)
    keep = np.ones(mod.P0.size, bool)
    keep[mod.frozen_index] = False
    keep[mod.scalar_index[mod.P0[mod.scalar_index] == 0]] = False  # a zero friction may not decrease
    np.testing.assert_array_equal(out[keep], rates[keep])
    assert not np.any(out[mod.frozen_index])


@pytest.mark.parametrize("backend", ["numpy", "compiled"])
def test_sigma_pulls_the_estimates_toward_the_initial_ones(problem, backend):
    rng = np.random.default_rng(4)
    mod = _modifier(problem, sigma=2.0)
    P = start = mod.P0 + rng.normal(0, 0.5, mod.P0.size)
    zero = np.zeros(P.size)
    distance = [np.linalg.norm(P - mod.P0)]
    h, steps = 1e-2, 500
    for _ in range(steps):
        rate = mod.apply_numpy(P, zero, np.zeros(5), np.zeros(6), 1.0) if backend == "numpy" else zero.copy()
        if backend == "compiled":
            mod.apply_compiled(P, rate, np.zeros(5), np.zeros(6), 1.0)
        np.testing.assert_allclose(rate, -2.0 * mod.gain * (P - mod.P0), rtol=1e-15)
        assert (P - mod.P0) @ rate < 0
        P = P + h * rate
        distance.append(np.linalg.norm(P - mod.P0))
    assert np.all(np.diff(distance) < 0)
    # Each entry leaks back to P̂(0) at its own rate σΓ⁻¹_ii: (1 − hσΓ⁻¹_ii)^steps of its start.
    np.testing.assert_allclose(P - mod.P0, (1.0 - h * 2.0 * mod.gain) ** steps * (start - mod.P0),
                               rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("backend", ["numpy", "compiled"])
def test_dead_zone_stops_adaptation_inside_it_and_ramps_smoothly(problem, backend):
    rng = np.random.default_rng(6)
    mod = _modifier(problem, dead_zone=1.0, dead_zone_width=0.5)
    rates = rng.normal(0, 1.0, mod.P0.size)
    direction = rng.normal(size=11)
    direction /= np.linalg.norm(direction)
    factors = []
    norms = np.linspace(0.0, 2.0, 81)
    for norm in norms:
        s = direction * norm / 2.0  # w = 2: ‖ρ‖ = norm
        if backend == "numpy":
            out = mod.apply_numpy(mod.P0, rates, s[:5], s[5:], 2.0)
        else:
            out = rates.copy()
            mod.apply_compiled(mod.P0, out, s[:5].copy(), s[5:].copy(), 2.0)
        f = out / rates
        np.testing.assert_allclose(f, f[0], rtol=1e-12)
        factors.append(f[0])
        assert f[0] == pytest.approx(dead_zone_factor(norm, 1.0, 0.5), abs=1e-13)
    factors = np.array(factors)
    assert np.all(factors[norms <= 1.0] == 0.0) and np.all(factors[norms >= 1.5] == 1.0)
    assert (
        np.all(np.diff(factors) >= 0) and np.max(np.diff(factors)) <= 1.5 * 0.025 / 0.5 + 1e-12
    )  # slope ≤ 3/(2 width): no jump
    assert dead_zone_factor(1.2, 1.0, 0.0) == 1.0 and dead_zone_factor(1.0, 1.0, 0.0) == 0.0  # hard switch
