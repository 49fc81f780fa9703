"""Gain validation: every wrong gain fails at construction with a message naming it."""

import dataclasses
import pathlib

import numpy as np
import pytest

from coop_drake.config import controller_config
from coop_drake.config.controller_config import ControllerConfig, WeightingConfig, make_gains, per_joint
from coop_drake.config.scenario import ScenarioError, load_scenario
from coop_drake.law.gains import ControllerGains, GainError, as_matrix
from coop_drake.law.weighting import WeightingSchedule

R_LOAD = np.array([[-0.15, 0.0, 0.0], [0.15, 0.0, 0.0]])


def _kwargs(**over):
    k = dict(
        dofs=[7, 7], num_robot_parameters=160, grasp_offsets_load=R_LOAD, gamma=2.0, mu=-1.0,
        K_r=np.ones(14), K_o=np.ones(6), adaptation_r=np.ones(160), adaptation_o=np.ones(7),
        K_f=np.zeros(12), internal_force_load=[[5, 0, 0, 0, 0, 0], [-5, 0, 0, 0, 0, 0]],
        q_c=np.zeros(14), M_h=[np.eye(7), np.eye(7)], weighting=WeightingSchedule("capped", 1.0, t1=2.0),
    )
    k.update(over)
    return k


def test_valid_gains_build():
    g = ControllerGains.build(**_kwargs())
    assert g.K_r.shape == (14, 14) and g.K_f.shape == (12,) and g.internal_force_load.shape == (2, 6)


@pytest.mark.parametrize(
    "over, match",
    [
        (dict(gamma=0.0), "gamma"),
        (dict(mu=0.5), "mu must be <= 0"),
        (dict(mu=[-1.0]), "mu: one value per arm"),
        (dict(K_r=np.ones(13)), "K_r"),
        (dict(K_r=np.diag(np.ones(14)) + np.triu(np.ones((14, 14)), 1)), "K_r must be symmetric"),
        (dict(K_r=-np.ones(14)), "K_r must be positive definite"),
        (dict(K_o=np.array([1, 1, 1, 1, 1, np.nan])), "K_o contains NaN"),
        (dict(adaptation_r=-np.ones(160)), "Gamma_r\\^-1 must be positive semi-definite"),
        (dict(adaptation_o=np.ones(6)), "Gamma_o"),
        (dict(K_f=-np.ones(12)), "K_f must be positive semi-definite"),
        (dict(K_f=np.ones((12, 12))), "K_f must be a diagonal"),
        (dict(internal_force_load=[[5, 0, 0, 0, 0, 0], [5, 0, 0, 0, 0, 0]]), "not internal"),
        (dict(internal_force_load=[[0, 0, 1, 0, 0, 0], [0, 0, -1, 0, 0, 0]]), "not internal"),
        (dict(internal_force_load=np.zeros(11)), "6 values per arm"),
        (dict(q_c=np.zeros(7)), "q_c"),
        (dict(M_h=[np.eye(7)]), "M_h: one matrix per arm"),
        (dict(M_h=[np.eye(7), -np.eye(7)]), "M_h\\[1\\] must be positive definite"),
        (dict(weighting=1.0), "WeightingSchedule"),
    ],
)
def test_bad_gains_are_refused(over, match):
    with pytest.raises(GainError, match=match):
        ControllerGains.build(**_kwargs(**over))


def test_as_matrix_forms():
    np.testing.assert_array_equal(as_matrix("x", 2.0, 3), 2 * np.eye(3))
    np.testing.assert_array_equal(as_matrix("x", [1, 2, 3], 3), np.diag([1, 2, 3]))
    assert as_matrix("x", np.zeros((3, 3)), 3, definite="psd").shape == (3, 3)
    with pytest.raises(GainError, match="3x3"):
        as_matrix("x", np.eye(2), 3)


def test_per_joint_expansion():
    np.testing.assert_array_equal(per_joint("d", [1, 2], [2, 2]), [1, 2, 1, 2])
    np.testing.assert_array_equal(per_joint("d", [3], [2, 2]), [3, 3, 3, 3])
    np.testing.assert_array_equal(per_joint("d", [1, 2, 3, 4, 5], [2, 3]), [1, 2, 3, 4, 5])
    with pytest.raises(GainError, match="controller.d: 3 values"):
        per_joint("d", [1, 2, 3], [2, 2])


def _make_gains_arguments(**over):
    """make_gains' arguments besides the config, with derived damping for the empty defaults."""
    args = dict(dofs=[7, 7], bodies=[8, 8], grasp_offsets_load=R_LOAD, nominal_q=np.zeros(14),
                derived_joint_damping=np.full(14, 3.0), derived_load_damping=np.full(6, 2.0))
    args.update(over)
    return args


def test_make_gains_section_errors():
    base = _make_gains_arguments()
    for field, value, match in [
        ("robot_adaptation", [1.0, 2.0], "robot_adaptation"),
        ("load_adaptation", [1.0], "load_adaptation"),
        ("force_integral_gain", [1.0, 2.0], "force_integral_gain"),
        ("internal_force", [[1.0, 0, 0, 0, 0, 0]], "internal_force"),
        ("load_damping", [1.0] * 5, "load_damping"),
        ("joint_damping", [1.0] * 5, "joint_damping"),
    ]:
        cfg = ControllerConfig()
        setattr(cfg, field, value)
        with pytest.raises(GainError, match=match):
            make_gains(cfg, **base)
    cfg = ControllerConfig()
    cfg.weighting.kind = "linear"
    with pytest.raises(GainError, match="weighting"):
        make_gains(cfg, **base)
    cfg = ControllerConfig()
    cfg.weighting.lam = -1.0
    with pytest.raises(GainError, match="weighting"):
        make_gains(cfg, **base)


def test_unknown_controller_key_in_yaml_is_named(tmp_path):
    text = open(load_scenario.__globals__["scenario_path"]("two_iiwa_box")).read()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("  gamma: 2.0", "  gama: 2.0"))
    with pytest.raises(ScenarioError, match="unknown key 'gama' in controller.*did you mean 'gamma'"):
        load_scenario(bad)
    bad.write_text(text.replace("  move_time: 2.5", "  move_tme: 2.5"))
    with pytest.raises(ScenarioError, match="move_tme"):
        load_scenario(bad)
    bad.write_text(text.replace("duration: 6.0", "duration: -1.0"))
    with pytest.raises(ScenarioError, match="duration must be a finite number of seconds > 0"):
        load_scenario(bad)


# --- the one table of gain names: YAML key -> ControllerGains field -> paper -> unit -> shape ---

def test_gain_names_cover_every_yaml_key_and_every_gains_field_once():
    rows = controller_config.GAIN_NAMES
    assert [r.yaml_key for r in rows] == [f.name for f in dataclasses.fields(ControllerConfig)]
    fields = [r.gains_field for r in rows if r.gains_field]
    assert sorted(fields) == sorted(f.name for f in dataclasses.fields(ControllerGains))
    assert [r.yaml_key for r in rows if not r.gains_field] == ["initial_estimate", "model_armature", "model_friction",
                                                                   "kind", "baseline"]
    assert controller_config.GAINS_FIELD["joint_damping"] == "K_r"
    for r in rows:
        assert r.symbol and r.unit and r.yaml_form and r.gains_shape, r


def _same(a, b) -> bool:
    if isinstance(a, WeightingSchedule):
        return (a.kind, a.lam, a.t1, a.t_blend) == (b.kind, b.lam, b.t1, b.t_blend)
    if isinstance(a, tuple):
        return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    return np.array_equal(a, b)


def test_make_gains_puts_each_yaml_key_into_the_field_the_table_names():
    """Changing one YAML key changes exactly the ControllerGains field GAIN_NAMES maps it to."""
    base = _make_gains_arguments()
    other = {
        "gamma": 3.0, "mu": -1.0, "joint_damping": [7.0], "load_damping": [1.0] * 6,
        "robot_adaptation": [1.0, 1.0, 1.0], "load_adaptation": [1.0, 1.0], "force_integral_gain": [0.1],
        "internal_force": [[5.0, 0, 0, 0, 0, 0], [-5.0, 0, 0, 0, 0, 0]], "redundancy_weight": [2.0],
        "redundancy_center": [0.1], "singularity_threshold": 0.01, "singularity_damping": 0.1,
        "weighting": WeightingConfig(lam=0.5), "robust_adaptation": controller_config.RobustAdaptationConfig(sigma=1.0),
        "composite": controller_config.CompositeConfig(prediction_gain=[0.1, 1.0]),
    }
    assert set(other) == set(controller_config.GAINS_FIELD)
    reference = make_gains(ControllerConfig(), **base)
    names = [f.name for f in dataclasses.fields(ControllerGains)]
    for key, value in other.items():
        changed = make_gains(dataclasses.replace(ControllerConfig(), **{key: value}), **base)
        differ = [f for f in names if not _same(getattr(reference, f), getattr(changed, f))]
        assert differ == [controller_config.GAINS_FIELD[key]], key
    np.testing.assert_array_equal(make_gains(ControllerConfig(joint_damping=[7.0]), **base).K_r, 7.0 * np.eye(14))


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("joint_damping", [-1.0], r"controller\.joint_damping \(K_r\) must be positive definite"),
        ("load_damping", [-1.0] * 6, r"controller\.load_damping \(K_o\) must be positive definite"),
        ("robot_adaptation", [-1.0, 0.0, 0.0], r"controller\.robot_adaptation \(adaptation_r\) must be positive semi"),
        ("force_integral_gain", [-1.0], r"controller\.force_integral_gain \(K_f\) must be positive semi"),
        ("internal_force", [[1.0, 0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0, 0]],
         r"controller\.internal_force \(internal_force_load\) is not internal"),
        ("redundancy_weight", [-1.0], r"controller\.redundancy_weight \(M_h\)\[0\] must be positive definite"),
        ("gamma", -1.0, r"controller\.gamma must be > 0"),
        ("mu", 1.0, r"controller\.mu must be <= 0"),
        ("singularity_damping", -1.0, r"controller\.singularity_damping must be >= 0"),
        ("composite", controller_config.CompositeConfig(prediction_gain=[1.0]),
         r"controller\.composite\.prediction_gain must be 2 finite values >= 0"),
        ("composite", controller_config.CompositeConfig(prediction_gain=[1.0, 1.0], filter_bandwidth=-2.0),
         r"controller\.composite\.filter_bandwidth must be a finite number > 0"),
    ],
)
def test_make_gains_errors_name_the_yaml_key(key, value, match):
    base = _make_gains_arguments()
    with pytest.raises(GainError, match=match):
        make_gains(dataclasses.replace(ControllerConfig(), **{key: value}), **base)


def test_scenario_reference_gain_table_is_the_mapping():
    readme = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text()
    start = readme.index("<!-- gain table:")
    table = readme[readme.index("\n", start) + 1: readme.index("\n<!-- end of gain table -->")]
    assert table == controller_config.gain_table_markdown()


# --- empty joint_damping / load_damping: the derived defaults; given values override them ---

def test_empty_damping_uses_the_derived_values_and_given_values_override_them():
    assert ControllerConfig().joint_damping == [] and ControllerConfig().load_damping == []
    derived = make_gains(ControllerConfig(), **_make_gains_arguments())
    np.testing.assert_array_equal(np.diag(derived.K_r), np.full(14, 3.0))
    np.testing.assert_array_equal(np.diag(derived.K_o), np.full(6, 2.0))
    given = make_gains(ControllerConfig(joint_damping=[7.0], load_damping=[1.0] * 6), **_make_gains_arguments())
    np.testing.assert_array_equal(given.K_r, 7.0 * np.eye(14))
    np.testing.assert_array_equal(given.K_o, np.eye(6))


@pytest.mark.parametrize("key", ["joint_damping", "load_damping"])
def test_empty_damping_without_derived_values_is_a_clear_error(key):
    args = _make_gains_arguments(**{f"derived_{key}": None})
    field = controller_config.GAINS_FIELD[key]
    with pytest.raises(GainError, match=rf"controller\.{key} \({field}\) is empty.*derived_{key}="):
        make_gains(ControllerConfig(), **args)


def test_derived_damping_of_the_wrong_size_is_named():
    with pytest.raises(GainError, match=r"controller\.joint_damping \(K_r\): a diagonal of length 14"):
        make_gains(ControllerConfig(), **_make_gains_arguments(derived_joint_damping=np.ones(7)))


# --- each name and default written once: the field metadata, the registry, one constant each ---

def test_the_gain_table_is_read_from_the_controller_config_fields():
    """GAIN_NAMES is the metadata of the ControllerConfig fields (nothing written twice); the
    ``kind`` row lists the registered kinds, the ``baseline``, ``robust_adaptation`` and
    ``composite`` rows their sections' fields."""
    from coop_drake.law.controller_kinds import CONTROLLER_KINDS

    for field, row in zip(dataclasses.fields(ControllerConfig), controller_config.GAIN_NAMES):
        assert row == controller_config.GainName(yaml_key=field.name, **field.metadata["gain_name"])
    rows = {row.yaml_key: row for row in controller_config.GAIN_NAMES}
    assert all(kind in rows["kind"].yaml_form for kind in CONTROLLER_KINDS)
    for key, section in (("baseline", controller_config.BaselineConfig),
                         ("robust_adaptation", controller_config.RobustAdaptationConfig),
                         ("composite", controller_config.CompositeConfig)):
        assert rows[key].yaml_form.startswith("{" + ", ".join(f.name for f in dataclasses.fields(section)) + "}")


def test_error_names_of_the_gains_are_the_fields_metadata():
    """DEFAULT_FIELD_NAMES (messages of ControllerGains.build called directly) has one entry per
    ControllerGains field, read from the fields."""
    from coop_drake.law.gains import DEFAULT_FIELD_NAMES

    assert list(DEFAULT_FIELD_NAMES) == [f.name for f in dataclasses.fields(ControllerGains)]
    assert DEFAULT_FIELD_NAMES["K_r"] == "K_r" and DEFAULT_FIELD_NAMES["modifications"] == "robust_adaptation"


def test_robust_adaptation_config_is_a_plain_dataclass_with_the_modifications_fields_and_defaults():
    from coop_drake.law.adaptation_modifications import AdaptationModifications

    config = controller_config.RobustAdaptationConfig
    assert dataclasses.is_dataclass(config) and config.__module__ == "coop_drake.config.controller_config"
    ours = [(f.name, f.type, f.default) for f in dataclasses.fields(config)]
    theirs = [(f.name, f.type, f.default) for f in dataclasses.fields(AdaptationModifications)]
    assert [(n, d) for n, _, d in ours] == [(n, d) for n, _, d in theirs]
    assert [t if isinstance(t, str) else t.__name__ for _, t, _ in ours] == \
        [t if isinstance(t, str) else t.__name__ for _, t, _ in theirs]
    assert config().settings() == AdaptationModifications()  # all off


def test_the_singular_posture_defaults_are_one_constant():
    from coop_drake.law import gains

    build = ControllerGains.build.__kwdefaults__
    assert (build["singularity_threshold"] == ControllerConfig().singularity_threshold
            == gains.DEFAULT_SINGULARITY_THRESHOLD)
    assert build["singularity_damping"] == ControllerConfig().singularity_damping == gains.DEFAULT_SINGULARITY_DAMPING


def test_the_default_scenario_is_written_once_in_src():
    """``"two_iiwa_box"`` as a default is the one constant DEFAULT_SCENARIO (config.model_files);
    the CLI, the experiments and the fault study import it."""
    import inspect

    from coop_drake.app import cli, robustness
    from coop_drake.app.experiments import common
    from coop_drake.config.model_files import DEFAULT_SCENARIO

    src = pathlib.Path(controller_config.__file__).resolve().parents[1]
    quoted = [str(p.relative_to(src)) for p in src.rglob("*.py") if '"two_iiwa_box"' in p.read_text()]
    assert quoted == ["config/model_files.py"]
    assert cli.DEFAULT_SCENARIO is common.DEFAULT_SCENARIO is DEFAULT_SCENARIO
    assert inspect.signature(robustness.run_fault_study).parameters["scenario_name"].default is DEFAULT_SCENARIO


def test_the_log_period_of_the_experiments_is_the_simulations():
    import inspect

    from coop_drake.app.experiments import common
    from coop_drake.app.simulation import DEFAULT_LOG_PERIOD, build_simulation

    assert inspect.signature(common.simulate).parameters["log_period"].default == DEFAULT_LOG_PERIOD
    assert inspect.signature(build_simulation).parameters["log_period"].default == DEFAULT_LOG_PERIOD


def test_a_run_duration_is_checked_in_one_place():
    """Scenario.run_duration: the scenario's duration unless one is given, checked by the one
    check (numerics.checks.positive_seconds) that the scenario, the run, the experiments, the
    pre-flight and the CLI share."""
    sc = load_scenario("two_iiwa_box")
    assert sc.run_duration() == sc.duration == 6.0 and sc.run_duration(0.5) == 0.5
    for bad in (0.0, -1.0, float("nan"), float("inf"), "abc"):
        with pytest.raises(ValueError, match=rf"^duration must be a finite number of seconds > 0, got {bad!r}$"):
            sc.run_duration(bad)
