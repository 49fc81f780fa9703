"""The controller's faster signal paths agree bit for bit with the ports they stand for: the
``logged_signals`` port with the named output ports, every logged signal's rows in the
shared sink with that signal's port, and the state derivative's e_f (computed without the
cache entry) with ``internal_force_error``."""

import numpy as np
import pytest

from coop_drake.app.simulation import build_simulation
from coop_drake.config.fault_config import FaultConfig
from coop_drake.config.scenario import load_scenario


def _sim(kind="adaptive", faults=None):
    sc = load_scenario("two_iiwa_box")
    sc.controller.kind = kind
    return build_simulation(sc, faults=faults)


def _named_outputs(ctl):
    return [ctl.get_output_port(i).get_name() for i in range(ctl.num_output_ports())
            if ctl.get_output_port(i).get_name() not in ("actuation", "logged_signals")]


@pytest.mark.parametrize("kind", ["adaptive", "pd_gravity", "computed_torque_integral", "cartesian_impedance"])
def test_logged_signals_are_the_named_outputs_exactly(kind):
    sim = _sim(kind)
    ctl = sim.controller
    rows = ctl.logged_signal_rows()
    assert list(rows) == _named_outputs(ctl)
    widths = [r.stop - r.start for r in rows.values()]
    starts = [r.start for r in rows.values()]
    assert starts == list(np.cumsum([0] + widths[:-1]))  # contiguous, in port order
    assert ctl.get_logged_signals_output_port().size() == sum(widths)
    simulator = sim.create_simulator()
    context = ctl.GetMyContextFromRoot(simulator.get_context())
    checked = 0
    for t in (0.0, 0.013, 0.05, 0.121):
        simulator.AdvanceTo(t)
        stacked = ctl.get_logged_signals_output_port().Eval(context)
        for name, r in rows.items():
            value = getattr(ctl, f"get_{name}_output_port")().Eval(context)
            assert value.shape == (r.stop - r.start,)
            np.testing.assert_array_equal(stacked[r], value, err_msg=f"{kind}: {name} at t = {t}")
            checked += 1
        assert np.any(stacked != 0.0)
    assert checked == 4 * len(rows)


@pytest.mark.parametrize("faults", [None, FaultConfig(wrench_noise_std=[0.5, 0.05], joint_velocity_noise_std=0.01)])
def test_each_logged_signal_rows_hold_its_port_values(faults):
    sim = _sim(faults=faults)
    ctl = sim.controller
    mux = sim.diagram.GetSubsystemByName("logged_signals")
    in_controller = [n for n in sim.loggers if n in ctl.logged_signal_rows()]
    assert len(in_controller) == len(ctl.logged_signal_rows())
    # the controller's signals come through its one port; everything else as before
    assert mux.num_input_ports() == len(sim.loggers) - len(in_controller) + 1
    covered = np.zeros(mux.get_output_port().size(), dtype=int)
    for logger in sim.loggers.values():
        covered[logger.rows] += 1
    assert np.all(covered == 1)  # every column belongs to exactly one signal
    simulator = sim.create_simulator()
    root = simulator.get_mutable_context()
    simulator.AdvanceTo(0.02)
    sink = next(iter(sim.loggers.values())).sink
    sink.ForcedPublish(sink.GetMyContextFromRoot(root))
    ports = dict(_ports_by_name(sim))
    for name, logger in sim.loggers.items():
        port = ports[name]
        value = port.Eval(port.get_system().GetMyContextFromRoot(root))
        np.testing.assert_array_equal(logger.FindLog(root).data()[:, -1], value, err_msg=name)


def _ports_by_name(sim):
    """(signal name, the port whose values its rows hold): the controller's named output for
    its signals, else the port wired into the Multiplexer, in the loggers' order."""
    ctl = sim.controller
    in_controller = ctl.logged_signal_rows()
    mux = sim.diagram.GetSubsystemByName("logged_signals")
    wired = {}
    for (in_system, in_index), (out_system, out_index) in sim.diagram.connection_map().items():
        if in_system is mux:
            wired[int(in_index)] = out_system.get_output_port(out_index)
    direct = [port for _, port in sorted(wired.items()) if port.get_name() != "logged_signals"]
    others = [name for name in sim.loggers if name not in in_controller]
    assert len(direct) == len(others)
    yield from zip(others, direct)
    for name in in_controller:
        yield name, getattr(ctl, f"get_{name}_output_port")()


@pytest.mark.parametrize("kind", ["adaptive", "computed_torque_integral", "pd_gravity"])
def test_state_derivative_holds_the_internal_force_error_and_the_update_laws(kind):
    sim = _sim(kind)
    ctl = sim.controller
    sl = ctl.state_slices()
    simulator = sim.create_simulator()
    context = ctl.GetMyContextFromRoot(simulator.get_context())
    for t in (0.0, 0.011, 0.047, 0.2):
        simulator.AdvanceTo(t)
        derivative = ctl.EvalTimeDerivatives(context).CopyToVector()
        e_f = ctl.get_internal_force_error_output_port().Eval(context)
        assert np.any(e_f != 0.0)
        np.testing.assert_array_equal(derivative[sl["int_e_f"]], e_f, err_msg=f"{kind} at t = {t}")
        np.testing.assert_array_equal(derivative, ctl.state_derivative(context))
        if kind == "adaptive":
            rates = ctl._law(context).parameter_rates
            np.testing.assert_array_equal(derivative[: sl["P_o"].stop], rates)
            assert np.any(rates != 0.0)
