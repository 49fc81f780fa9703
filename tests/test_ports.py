"""Ports: one typed getter per declared port on every system, and the port lists of the
docstrings (``.. pydrake_system::`` block, Input/Output ports sections) and of docs/guide.md
exactly as the systems declare them (names, order, sizes)."""

import inspect
import pathlib
import re

import pytest
import yaml
from pydrake.systems.framework import InputPort, OutputPort, PortDataType

from coop_drake.app.simulation import build_simulation
from coop_drake.config.fault_config import FaultConfig
from coop_drake.law.signals import controller_signals, logged_signals_size

GUIDE = pathlib.Path(__file__).resolve().parents[1] / "docs" / "guide.md"
GETTER = re.compile(r"^get_(\w+)_(input|output)_port$")
OPTIONAL = re.compile(r'^<span style="color:gray">(\w+)</span>$')  # Drake's mark of an optional port


@pytest.fixture(scope="module")
def systems(box_scenario):
    """Every system of the package, from one closed loop with both sensor faults, with the
    values of the size symbols its docstring uses."""
    faults = FaultConfig(wrench_noise_std=[1.0, 0.1], joint_velocity_noise_std=0.02)
    sim = build_simulation(box_scenario, faults=faults)
    ctl, plant = sim.controller, sim.handle.plant
    k, n = ctl.k, ctl.n
    by_name = sim.diagram.GetSubsystemByName
    return {
        "AdaptiveCooperativeController": (ctl, {"k": k, "n": n, "s_r": ctl.robot_parameter_count()}),
        "WristWrenchSensor": (by_name("wrist_wrench_sensor"), {"k": k, "n_x": plant.num_multibody_states()}),
        "InternalForceEstimator": (by_name("internal_force_estimator"), {"k": k}),
        "LoadTrajectorySource": (sim.trajectory_source, {}),
        "WrenchSensorFault": (sim.fault_systems["wrench_sensor_fault"], {"k": k}),
        "JointVelocityNoise": (sim.fault_systems["joint_velocity_noise"], {"n": n}),
        "StackedArmState": (by_name("stacked_arm_state"), {"n": n, "n_x": plant.num_multibody_states()}),
        "StackedArmActuation": (by_name("stacked_arm_actuation"), {"n": n, "n_u": plant.num_actuated_dofs()}),
    }


NAMES = ["AdaptiveCooperativeController", "WristWrenchSensor", "InternalForceEstimator", "LoadTrajectorySource",
         "WrenchSensorFault", "JointVelocityNoise", "StackedArmState", "StackedArmActuation"]


def declared_ports(system) -> dict:
    """{("input" | "output", port name): port} in declaration order."""
    ports = {("input", system.get_input_port(i).get_name()): system.get_input_port(i)
             for i in range(system.num_input_ports())}
    ports.update({("output", system.get_output_port(i).get_name()): system.get_output_port(i)
                  for i in range(system.num_output_ports())})
    return ports


def port_getters(system) -> dict:
    """{("input" | "output", port name): getter method name} of every get_<name>_<kind>_port."""
    return {(m.group(2), m.group(1)): attr for attr in dir(system) if (m := GETTER.match(attr))}


def pydrake_system_block(cls) -> dict:
    """The ``.. pydrake_system::`` block of ``cls``'s docstring, parsed as YAML."""
    lines = inspect.getdoc(cls).splitlines()
    start = lines.index(".. pydrake_system::")
    block = []
    for line in lines[start + 1:]:
        if line and not line.startswith(" "):
            break
        block.append(line)
    return yaml.safe_load("\n".join(block))


def docstring_section(cls, title: str) -> list[tuple[str, str]]:
    """[(port name, size)] of the ``Input ports:`` / ``Output ports:`` section: each entry
    is ``name: (size) description`` at one indentation level; [] without that section."""
    lines = inspect.getdoc(cls).splitlines()
    if title not in lines:
        return []
    start = lines.index(title)
    entries = []
    for line in lines[start + 1:]:
        if not line.startswith(" "):
            break
        if not line.startswith("     "):  # an entry (4 spaces), not a continuation line
            m = re.fullmatch(r"    (\w+): \(([^)]*)\).*", line)
            assert m, f"{cls.__name__} {title} entry does not read 'name: (size) ...': {line!r}"
            entries.append((m.group(1), m.group(2)))
    return entries


def size_of(expression: str, symbols: dict) -> int:
    """The value of a size written like ``2n``, ``6k``, ``s_r + 7`` or ``19``."""
    total = 0
    for term in expression.split("+"):
        m = re.fullmatch(r"\s*(\d*)\s*([A-Za-z_]\w*)?\s*", term)
        assert m and (m.group(1) or m.group(2)), f"cannot read the size {expression!r}"
        factor = symbols[m.group(2)] if m.group(2) else 1
        total += (int(m.group(1)) if m.group(1) else 1) * factor
    return total


def check_size(system_name, port, written: str, symbols: dict) -> None:
    if port.get_data_type() == PortDataType.kAbstractValued:
        assert written == "abstract", f"{system_name}.{port.get_name()} is abstract, documented as ({written})"
    else:
        assert size_of(written, symbols) == port.size(), f"{system_name}.{port.get_name()}: ({written})"


@pytest.mark.parametrize("name", NAMES)
def test_every_port_has_exactly_one_getter_named_after_it(systems, name):
    system, _ = systems[name]
    declared = declared_ports(system)
    getters = port_getters(system)
    assert set(declared) <= set(getters), f"{name}: ports without a getter: {set(declared) - set(getters)}"
    for key, port in declared.items():
        assert getattr(system, getters[key])() is port, f"{name}.{getters[key]}() is not that port"
    for key in set(getters) - set(declared):  # a getter of an optional port that is absent here
        assert getattr(system, getters[key])() is None, f"{name}.{getters[key]}() names no declared port"
        assert key[1] in optional_ports(type(system)), f"{name}.{getters[key]}: not an optional port"
    # one way to reach a port: no public attribute holds one
    public = [a for a, v in vars(system).items() if not a.startswith("_") and isinstance(v, (InputPort, OutputPort))]
    assert public == [], f"{name}: ports also reachable as attributes {public}"


def optional_ports(cls) -> set[str]:
    block = pydrake_system_block(cls)
    return {m.group(1) for entry in block.get("input_ports", []) + block.get("output_ports", [])
            if (m := OPTIONAL.match(entry))}


def test_optional_unused_actuation_port_is_absent_and_its_getter_says_so(systems):
    actuation, _ = systems["StackedArmActuation"]
    assert actuation.num_input_ports() == 1  # every actuator of the box scenario drives an arm joint
    assert actuation.get_unused_actuation_input_port() is None


@pytest.mark.parametrize("name", NAMES)
def test_pydrake_system_block_lists_the_declared_ports(systems, name):
    system, _ = systems[name]
    block = pydrake_system_block(type(system))
    assert block["name"] == type(system).__name__ == name
    for kind in ("input", "output"):
        documented = [OPTIONAL.sub(r"\1", entry) for entry in block.get(f"{kind}_ports", [])]
        declared = [port_name for k, port_name in declared_ports(system) if k == kind]
        absent_optional = [p for p in documented if p not in declared and p in optional_ports(type(system))]
        assert [p for p in documented if p not in absent_optional] == declared, f"{name} {kind} ports"


@pytest.mark.parametrize("name", NAMES)
def test_input_and_output_ports_sections_match_the_declared_ports(systems, name):
    system, symbols = systems[name]
    declared = declared_ports(system)
    optional = optional_ports(type(system))
    for kind, title in (("input", "Input ports:"), ("output", "Output ports:")):
        entries = docstring_section(type(system), title)
        names = [port_name for port_name, _ in entries if (kind, port_name) in declared or port_name not in optional]
        assert names == [p for k, p in declared if k == kind], f"{name} {title}"
        for port_name, written in entries:
            if (kind, port_name) in declared:
                check_size(name, declared[(kind, port_name)], written, symbols)


def guide_controller_ports() -> dict:
    """{"inputs" | "outputs": [(name, size)]} from the ``# inputs:`` / ``# outputs:``
    comment of docs/guide.md's "The controller in your own diagram" section."""
    text = GUIDE.read_text()
    section = text[text.index("## The controller in your own diagram"):]
    section = section[: section.index("\n## ", 1)]
    lists, current = {}, None
    for line in section.splitlines():
        m = re.match(r"# (inputs|outputs):(.*)", line)
        if m:
            current = m.group(1)
            lists[current] = m.group(2)
        elif current and re.match(r"#\s{5,}\w", line):  # a continuation line
            lists[current] += line[1:]
        else:
            current = None
    return {kind: [tuple(re.fullmatch(r"\s*(\w+) \(([^)]*)\)\s*", item).groups()) for item in listed.split(",")]
            for kind, listed in lists.items()}


def test_guide_lists_the_controllers_ports(systems):
    ctl, symbols = systems["AdaptiveCooperativeController"]
    readme = guide_controller_ports()
    declared = declared_ports(ctl)
    for kind in ("input", "output"):
        listed = readme[kind + "s"]
        assert [p for p, _ in listed] == [p for k, p in declared if k == kind], f"docs/guide.md controller {kind}s"
        for port_name, written in listed:
            check_size("docs/guide.md: controller", declared[(kind, port_name)], written, symbols)
    # the list is the signal table's: its controller outputs, then logged_signals with its size rule
    table = [(s.name, str(s.size)) for s in controller_signals()] + [("logged_signals", str(logged_signals_size()))]
    assert [(p, size.replace(" ", "")) for p, size in readme["outputs"]] == [(p, size.replace(" ", ""))
                                                                            for p, size in table]
