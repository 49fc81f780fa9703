"""The signal table (coop_drake.law.signals) is what the controller, the simulation's log
and the tidy table use, and its new row ρ_r = w_t (q̇ − v_r) (eq. 36) holds that value."""

import numpy as np
import pytest

from coop_drake.app.output.log_table import component_units
from coop_drake.app.simulation import build_simulation, run_simulation
from coop_drake.config.scenario import load_scenario
from coop_drake.law.signals import (
    SIGNALS,
    SignalDimensions,
    SignalSize,
    UnitParts,
    controller_signals,
    logged_signals_size,
    parameter_kind,
    signal,
)


def _sim(kind="adaptive"):
    sc = load_scenario("two_iiwa_box")
    sc.controller.kind = kind
    return build_simulation(sc)


@pytest.mark.parametrize("kind", ["adaptive", "pd_gravity", "computed_torque_integral", "cartesian_impedance"])
def test_weighted_velocity_error_is_w_times_qdot_minus_v_r(kind):
    sim = _sim(kind)
    ctl = sim.controller
    simulator = sim.create_simulator()
    context = ctl.GetMyContextFromRoot(simulator.get_context())
    weights = []
    for t in (0.0, 0.02, 0.07):
        simulator.AdvanceTo(t)
        qdot = ctl.get_arm_state_input_port().Eval(context)[ctl.n:]
        w = ctl.get_weight_output_port().Eval(context)[0]
        v_r = ctl.get_reference_velocity_output_port().Eval(context)
        rho = ctl.get_weighted_velocity_error_output_port().Eval(context)
        np.testing.assert_allclose(rho, w * (qdot - v_r), rtol=1e-14, atol=1e-15, err_msg=f"{kind} at t = {t}")
        np.testing.assert_array_equal(rho, w * ctl.get_velocity_error_output_port().Eval(context))
        assert np.any(rho != 0.0) or t == 0.0
        weights.append(w)
    if kind == "adaptive":
        assert len(set(weights)) > 1  # w_t varies: the test tells ρ_r from s_r


def test_controller_ports_are_the_tables_rows():
    sim = _sim()
    ctl = sim.controller
    dims = SignalDimensions(tuple(sim.cooperative_plant.arm_names), tuple(sim.cooperative_plant.num_joints),
                            tuple(ctl.robot_parameter_labels()))
    names = [ctl.get_output_port(i).get_name() for i in range(ctl.num_output_ports())]
    assert names == [s.name for s in controller_signals()] + ["logged_signals"]
    for s in controller_signals():
        assert ctl.GetOutputPort(s.name).size() == s.size(dims), s.name
        getter = getattr(type(ctl), f"get_{s.name}_output_port")
        assert getter(ctl) is ctl.GetOutputPort(s.name)
        assert s.description in getter.__doc__ and f"get_{s.name}_output_port()" in type(ctl).__doc__
    assert ctl.get_logged_signals_output_port().size() == logged_signals_size()(dims)
    assert str(logged_signals_size()) == "3n + s_r + 15k + 23"


def test_a_logged_run_has_the_tables_units_and_labels():
    sim = _sim()
    log = run_simulation(sim, duration=0.01, handle_signals=False)
    dims = SignalDimensions(tuple(log.arm_names), tuple(log.dofs), tuple(sim.controller.robot_parameter_labels(
        log.arm_names)))
    assert list(log.signals) == [s.name for s in SIGNALS if not s.optional]
    for name, s in log.signals.items():
        spec = signal(name)
        assert (s.unit, s.labels) == (spec.unit, spec.labels(dims)), name
        assert s.values.shape[1] == spec.size(dims), name
        units = component_units(name, s)
        assert len(units) == s.values.shape[1] and units == spec.component_units(s.labels), name
    assert component_units("weighted_velocity_error", log["weighted_velocity_error"]) == ["rad/s"] * 14
    assert log["weighted_velocity_error"].labels[:2] == ["left/rho1", "left/rho2"]


def test_units_sizes_and_parameter_kinds():
    assert UnitParts((("m", 3), ("rad", 3))).components(12) == (["m"] * 3 + ["rad"] * 3) * 2
    assert UnitParts((("rad", None), ("rad/s", None))).components(4) == ["rad", "rad", "rad/s", "rad/s"]
    with pytest.raises(ValueError, match="do not divide 5"):
        UnitParts((("N", 3), ("N·m", 3))).components(5)
    assert str(SignalSize(7, s_r=1)) == "s_r + 7" and str(SignalSize(k=6)) == "6k" and str(SignalSize()) == "0"
    assert SignalSize(1, n=2, k=3, s_r=4)(SignalDimensions(("a", "b"), (7, 6), ("x",) * 5)) == 1 + 26 + 6 + 20
    assert parameter_kind("P_r/left/iiwa_link_3.Ixy") == ("rotational inertia", "kg·m²")
    assert parameter_kind("P_r/left/iiwa_joint_2.armature") == ("armature", "kg·m²")
    assert parameter_kind("P_o/m") == ("mass", "kg")
    with pytest.raises(KeyError, match="no logged signal 'rho'"):
        signal("rho")
