"""Shared fixtures and helpers for the coop_drake tests."""

from __future__ import annotations

import os
import pathlib
import re

import numpy as np
import pytest

import coop_drake

#: Environment variable the tests read for Drake's ``drake_models`` folder (else
#: ``../shared/drake_models`` beside the repository, as in the CI clone).
DRAKE_MODELS_TEST_ENV = "COOP_DRAKE_TEST_DRAKE_MODELS"


def law_engines() -> dict:
    """The two implementations of the adaptive law a test injects into the controller
    (``engine=``): the compiled kernels and the numpy reference (the oracle)."""
    from coop_drake.law.compiled_law import CompiledControlLaw
    from coop_drake.law.reference_law import NumpyControlLaw

    return {"compiled": CompiledControlLaw, "numpy": NumpyControlLaw}

PANDA_URL = "package://drake_models/franka_description/urdf/panda_arm.urdf"
IIWA_URL = "package://drake_models/iiwa_description/sdf/iiwa14_no_collision.sdf"


def drake_models_dir() -> pathlib.Path | None:
    """Drake's ``drake_models`` package folder (holding its package.xml), or None if absent.

    ``$COOP_DRAKE_TEST_DRAKE_MODELS`` if set, else ``<repository>/../shared/drake_models``.
    """
    given = os.environ.get(DRAKE_MODELS_TEST_ENV)
    folder = pathlib.Path(given) if given else pathlib.Path(__file__).resolve().parents[2] / "shared" / "drake_models"
    return folder if (folder / "package.xml").is_file() else None


@pytest.fixture
def drake_models(monkeypatch) -> pathlib.Path:
    """The drake_models folder, put on COOP_DRAKE_PACKAGE_PATH for the test; skips the test if absent."""
    from coop_drake.config.model_files import PACKAGE_PATH_ENV

    folder = drake_models_dir()
    if folder is None:
        pytest.skip(
            f"Drake's drake_models folder is absent (set {DRAKE_MODELS_TEST_ENV} or clone ../shared "
            "beside the repository)"
        )
    monkeypatch.setenv(PACKAGE_PATH_ENV, str(folder))
    return folder

@pytest.fixture
def no_drake_models(monkeypatch, tmp_path) -> pathlib.Path:
    """No local copy of drake_models, an empty Drake download cache, and every download refused.

    No package path (COOP_DRAKE_PACKAGE_PATH, ROS_PACKAGE_PATH); Drake's cache
    (``$XDG_CACHE_HOME/drake/package_map``) is a fresh folder, so a copy a
    developer's machine downloaded plays no part; and the downloader Drake runs
    goes through a proxy at 127.0.0.1:9, where nothing listens, so its fetch
    fails at once ("Connection refused") whether the machine is online or not.
    The process's memo of Drake's package look-ups is cleared before and after.
    Returns the cache folder.
    """
    from coop_drake.config.model_files import (
        PACKAGE_PATH_ENV,
        ROS_PACKAGE_PATH_ENV,
        forget_remote_package_lookups,
    )

    cache = tmp_path / "xdg_cache"
    cache.mkdir()
    monkeypatch.setenv("XDG_CACHE_HOME", str(cache))
    for name in ("https_proxy", "http_proxy", "HTTPS_PROXY", "HTTP_PROXY"):
        monkeypatch.setenv(name, "http://127.0.0.1:9")
    for name in ("no_proxy", "NO_PROXY", "DRAKE_ALLOW_NETWORK", PACKAGE_PATH_ENV, ROS_PACKAGE_PATH_ENV):
        monkeypatch.delenv(name, raising=False)
    forget_remote_package_lookups()
    yield cache
    forget_remote_package_lookups()


#: Drake's model collection (drake_models): :func:`drake_models_dir`, or its expected place.
DRAKE_MODELS = drake_models_dir() or pathlib.Path(__file__).resolve().parents[2] / "shared" / "drake_models"
requires_drake_models = pytest.mark.skipif(
    drake_models_dir() is None,
    reason=f"Drake's models (drake_models) are not at {DRAKE_MODELS}; set {DRAKE_MODELS_TEST_ENV} to that folder")
#: Drake's arms with rotor inertias: model file in drake_models, base body, last link.
DRAKE_ARMS = {
    "drake_iiwa": ("iiwa_description/sdf/iiwa14_no_collision.sdf", "iiwa_link_0", "iiwa_link_7"),
    "drake_panda": ("franka_description/urdf/panda_arm.urdf", "panda_link0", "panda_link8"),
}


def add_drake_arm(plant, name, X_WBase=None):
    """Adds one of DRAKE_ARMS to ``plant`` (package ``drake_models`` mapped to DRAKE_MODELS), welds
    its base at ``X_WBase`` and welds a 0.2 kg body ``tool`` to its last link; returns the instance."""
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.tree import RotationalInertia, SpatialInertia

    path, base, last = DRAKE_ARMS[name]
    parser = Parser(plant)
    packages = parser.package_map()
    if packages.Contains("drake_models"):
        packages.Remove("drake_models")
    packages.Add("drake_models", str(DRAKE_MODELS))
    instance = parser.AddModels(str(DRAKE_MODELS / path))[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(base, instance), X_WBase or RigidTransform())
    tool = plant.AddRigidBody("tool", instance, SpatialInertia.MakeFromCentralInertia(
        0.2, [0.0, 0.01, 0.03], RotationalInertia(2e-4, 2e-4, 1e-4)))
    plant.WeldFrames(plant.GetFrameByName(last, instance), tool.body_frame(), RigidTransform([0.0, 0.0, 0.06]))
    return instance


def write_model_with_joint_terms(source, path, damping=None, rotor=None) -> str:
    """Copies a model written for this project (e.g. ``iiwa14.sdf``, ``gantry7.sdf``) adding
    viscous damping ``{joint: b}`` (``<dynamics><damping>``) and rotor inertias
    ``{joint: (rotor inertia, gear ratio)}`` (``drake:rotor_inertia``, ``drake:gear_ratio``);
    returns the new file's path."""
    from coop_drake.config.model_files import model_path

    text = open(model_path(source), encoding="utf-8").read()
    for joint, b in (damping or {}).items():
        start = text.index(f'<joint name="{joint}"')
        end = text.index("</axis>", start)
        text = text[:end] + f"<dynamics><damping>{b!r}</damping></dynamics>" + text[end:]
    for joint, (inertia, ratio) in (rotor or {}).items():
        match = re.search(f'<joint name="{joint}" type="[a-z]+">', text)
        text = (text[:match.end()] + f"<drake:rotor_inertia>{inertia!r}</drake:rotor_inertia>"
                f"<drake:gear_ratio>{ratio!r}</drake:gear_ratio>" + text[match.end():])
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
    return str(path)


#: Joint terms of the test variants of the project's models: damping and (rotor inertia, gear ratio).
JOINT_TERM_VARIANTS = {
    "iiwa14_terms": ("iiwa14.sdf", {"iiwa_joint_1": 0.7, "iiwa_joint_2": 1.3, "iiwa_joint_6": 0.2},
                     {"iiwa_joint_2": (2e-4, 120.0), "iiwa_joint_3": (1e-4, 100.0)}),
    "gantry7_terms": ("gantry7.sdf", {"gantry_joint_2": 15.0, "gantry_joint_5": 0.4},
                      {"gantry_joint_1": (1e-3, 50.0), "gantry_joint_5": (5e-5, 160.0)}),
}


def write_joint_term_variant(name, folder) -> str:
    """Writes the JOINT_TERM_VARIANTS model ``name`` into ``folder``; returns its path."""
    source, damping, rotor = JOINT_TERM_VARIANTS[name]
    return write_model_with_joint_terms(source, pathlib.Path(folder) / f"{name}.sdf", damping, rotor)


def pytest_report_header(config):
    return f"coop_drake {coop_drake.__version__} imported from {os.path.dirname(coop_drake.__file__)}"


@pytest.fixture(autouse=True)
def _own_random_stream(request):
    """A test module with ``RANDOM_SEED`` and a module generator ``rng``: each test gets its own
    ``rng`` of that seed, not what the tests before it in the same process left of one shared
    stream (its draws then depend on neither the order nor the split of the tests between
    parallel workers)."""
    module = getattr(request, "module", None)
    seed = getattr(module, "RANDOM_SEED", None)
    if seed is not None:
        module.rng = np.random.default_rng(seed)


def pytest_collection_modifyitems(config, items):
    """Parallel workers (pytest-xdist, ``--dist loadgroup``): the tests that use one
    module-scoped fixture (one instance of it, for a parametrized one) go to one worker, so
    a fixture that simulates for a minute (the claims runs, the closed loops, the fault
    study, the signalled runs) is set up once, not once per worker that runs one of its
    tests. Grouped by the first such fixture a test uses; a test with its own
    ``xdist_group`` mark keeps it."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None or item.get_closest_marker("xdist_group") is not None:
            continue
        for name in item.fixturenames:
            definitions = info.name2fixturedefs.get(name)
            if definitions and definitions[-1].scope == "module":
                params = getattr(getattr(item, "callspec", None), "params", {})
                instance = f"[{params[name]}]" if name in params else ""
                item.add_marker(pytest.mark.xdist_group(f"{item.module.__name__}::{name}{instance}"))
                break


def write_five_dof_arm(path) -> str:
    """Writes a 5-revolute-joint arm with the tool/wrist_ft_sensor convention; returns its path."""
    links, joints = [], []
    for i in range(6):
        links.append(
            f"""<link name="l{i}"><pose relative_to="{'__model__' if i == 0 else f'j{i}'}"/>
  <inertial><pose>0 0 0.1 0 0 0</pose><mass>1</mass>
  <inertia><ixx>0.01</ixx><iyy>0.01</iyy><izz>0.01</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial></link>"""
        )
    for i in range(1, 6):
        axis = "0 0 1" if i % 2 else "0 1 0"
        joints.append(
            f"""<joint name="j{i}" type="revolute"><pose relative_to="l{i-1}">0 0 0.2 0 0 0</pose>
  <parent>l{i-1}</parent><child>l{i}</child>
  <axis><xyz>{axis}</xyz><limit><lower>-2</lower><upper>2</upper><effort>100</effort></limit></axis></joint>"""
        )
    text = f"""<?xml version="1.0"?>
<sdf version="1.9"><model name="five_dof">
{chr(10).join(links)}
{chr(10).join(joints)}
<joint name="wrist_ft_sensor" type="fixed"><pose relative_to="l5">0 0 0.2 0 0 0</pose>
  <parent>l5</parent><child>tool</child></joint>
<link name="tool"><pose relative_to="wrist_ft_sensor"/>
  <inertial><mass>0.1</mass><inertia><ixx>1e-4</ixx><iyy>1e-4</iyy><izz>1e-4</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial></link>
</model></sdf>
"""
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
    return str(path)


def write_six_joint_iiwa(path) -> str:
    """Writes the project's iiwa14 with joint 7 welded (a 6-joint arm, same bodies); returns its path."""
    from coop_drake.config.model_files import model_path

    text = open(model_path("iiwa14.sdf"), encoding="utf-8").read()
    start = text.index('<joint name="iiwa_joint_7" type="revolute">')
    end = text.index("</joint>", start) + len("</joint>")
    joint = text[start:end]
    six = joint.replace('type="revolute"', 'type="fixed"')
    six = six[: six.index("<axis>")] + six[six.index("</axis>") + len("</axis>"):]
    with open(path, "w", encoding="utf-8") as f:
        f.write(text.replace(joint, six))
    return str(path)


@pytest.fixture
def five_dof_arm(tmp_path):
    return write_five_dof_arm(tmp_path / "five_dof.sdf")


@pytest.fixture(scope="session")
def box_scenario():
    from coop_drake.config.scenario import load_scenario

    return load_scenario("two_iiwa_box")


def holding_torques(handle, q, F_squeeze=None):
    """Stacked torques that hold the load still: tau_i = -tau_g,i + J_ei^T F_ei.

    With eq. (1) at rest (D qdd = C qd = 0): tau = G_r + J_e^T F_e, where
    G_r = -tau_g (Drake's tau_g is the generalized gravity force) and F_e =
    G^+ F_o + F_squeeze, F_o = [m_load (-g); 0] the wrench that balances the
    load's weight (eq. 7 with xdd = 0), F_squeeze in ker G.

    Returns:
        (tau, F_e, G)
    """
    from pydrake.multibody.tree import JacobianWrtVariable

    from coop_drake.geometry.grasp import grasp_matrix, grasp_pinv
    from coop_drake.plant.cooperative_plant import arm_controller_plant

    scenario = handle.scenario
    g = np.asarray(scenario.gravity, dtype=float)
    plant = handle.plant
    ctx = plant.CreateDefaultContext()
    m_load = handle.load_body.CalcSpatialInertiaInBodyFrame(ctx).get_mass()
    X_WL = scenario.load.initial_pose.to_rigid_transform()
    taus_g, Js, r = [], [], []
    for i in range(handle.k):
        cp = arm_controller_plant(scenario, i)
        c = cp.CreateDefaultContext()
        cp.SetPositions(c, q[handle.q_slices[i]])
        tool = cp.GetBodyByName(scenario.arms[i].tool_body).body_frame()
        J = cp.CalcJacobianSpatialVelocity(c, JacobianWrtVariable.kV, tool, np.zeros(3), cp.world_frame(),
                                           cp.world_frame())
        Js.append(np.vstack([J[3:], J[:3]]))
        taus_g.append(cp.CalcGravityGeneralizedForces(c))
        r.append(tool.CalcPoseInWorld(c).translation() - X_WL.translation())
    G = grasp_matrix(np.asarray(r))
    F_o = np.concatenate([-m_load * g, np.zeros(3)])
    F_e = grasp_pinv(G) @ F_o
    if F_squeeze is not None:
        F_e = F_e + F_squeeze
    tau = np.concatenate([-taus_g[i] + Js[i].T @ F_e[6 * i : 6 * i + 6] for i in range(handle.k)])
    return tau, F_e, G


class HoldingController:
    """tau = tau0 + D(q0) (Kp (q0 - q) - Kd v) on the stacked arm state (zero at the hold point).

    D(q0) is the block-diagonal arm inertia matrix, so the gains are
    accelerations (1/s^2, 1/s) and explicit 1 ms feedback stays stable.
    """

    def __new__(cls, tau0, q0, kp, kd, D):
        from pydrake.systems.framework import LeafSystem

        n = len(q0)

        class _Hold(LeafSystem):
            def __init__(self):
                super().__init__()
                self.DeclareVectorInputPort("arm_state", 2 * n)
                self.DeclareVectorOutputPort("arm_torques", n, self._calc)

            def _calc(self, context, output):
                x = self.get_input_port().Eval(context)
                output.SetFromVector(tau0 + D @ (kp * (q0 - x[:n]) - kd * x[n:]))

        return _Hold()


def arm_inertia(handle, q):
    """Block-diagonal D(q) of eq. (3) from the arms' controller plants."""
    from coop_drake.plant.cooperative_plant import arm_controller_plant

    D = np.zeros((handle.n, handle.n))
    for i, s in enumerate(handle.q_slices):
        cp = arm_controller_plant(handle.scenario, i)
        c = cp.CreateDefaultContext()
        cp.SetPositions(c, q[s])
        D[s, s] = cp.CalcMassMatrix(c)
    return D


def build_held_diagram(scenario, tau=None, F_squeeze=None, kp=100.0, kd=20.0):
    """Cooperative plant + wrist sensor + holding torques.

    The torques are the static holding torques plus a weak joint PD about the
    initial posture (zero at the hold point; it only stabilises the arms'
    self-motion, which constant torques leave unstable).

    Returns:
        dict with diagram, handle, sensor, config, tau, F_e_cmd, G.
    """
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from coop_drake.plant.cooperative_plant import AddCooperativePlant, AddStackedArmPorts
    from coop_drake.plant.initial_configuration import solve_initial_configuration
    from coop_drake.systems.wrist_sensor import AddWristWrenchSensor

    builder = DiagramBuilder()
    handle = AddCooperativePlant(builder, scenario)
    state, actuation = AddStackedArmPorts(builder, handle)
    sensor = AddWristWrenchSensor(builder, handle)
    config = solve_initial_configuration(scenario)
    F_e_cmd, G = None, None
    if tau is None:
        tau, F_e_cmd, G = holding_torques(handle, config.q, F_squeeze)
    if kp == 0.0 and kd == 0.0:
        source = builder.AddSystem(ConstantVectorSource(tau))
    else:
        source = builder.AddSystem(HoldingController(tau, config.q, kp, kd, arm_inertia(handle, config.q)))
        builder.Connect(state.get_arm_state_output_port(), source.get_input_port())
    builder.Connect(source.get_output_port(), actuation.get_arm_torques_input_port())
    diagram = builder.Build()
    return dict(diagram=diagram, handle=handle, sensor=sensor, state=state, config=config, tau=tau, F_e_cmd=F_e_cmd,
                G=G)
