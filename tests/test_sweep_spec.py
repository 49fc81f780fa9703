"""Sweep specs: dotted axis paths over the scenario fields, value checks, trial expansion,
and bad specs refused before any trial runs. Needs no optional dependency."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from coop_drake.app.sweeps.paths import get_path, parse_path, set_path
from coop_drake.app.sweeps.spec import list_specs, load_spec, scenario_yaml
from coop_drake.config.scenario import load_scenario, scenario_from_yaml
from coop_drake.errors import SweepError


def _write(folder: Path, text: str, name: str = "spec.yaml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def test_paths_name_fields_lists_and_arms():
    s = load_scenario("two_iiwa_box")
    assert get_path(s, parse_path("controller.gamma")) == 2.0
    assert get_path(s, parse_path("controller.joint_damping[2]")) == 20.0
    assert get_path(s, parse_path("arms[right].base_pose.xyz[0]")) == 0.6
    assert get_path(s, parse_path("arms[0].name")) == "left"
    assert get_path(s, parse_path("faults.seed")) is None  # an absent optional section
    set_path(s, parse_path("faults.wrench_noise_std[1]"), 2)  # creates faults: with its defaults
    assert s.faults.wrench_noise_std == [0.0, 2.0] and isinstance(s.faults.wrench_noise_std[1], float)
    set_path(s, parse_path("controller.internal_force[1][0]"), -12.5)
    assert s.controller.internal_force[1][0] == -12.5


def test_optional_sections_are_recognised_in_both_spellings():
    # Scenario's hints went from typing.Optional[X] to X | None (ruff UP007): get_origin of
    # the latter is types.UnionType, not typing.Union; both are an optional X.
    import typing

    from coop_drake.app.sweeps.paths import _unwrap_optional
    from coop_drake.config.fault_config import FaultConfig

    assert _unwrap_optional(typing.Optional[FaultConfig]) == (FaultConfig, True)  # noqa: UP045 - the old spelling
    assert _unwrap_optional(FaultConfig | None) == (FaultConfig, True)
    assert _unwrap_optional(FaultConfig) == (FaultConfig, False)
    assert _unwrap_optional(int | str) == (int | str, False)
    assert parse_path("faults.wrench_noise_std[0]").steps == (("field", "faults"), ("field", "wrench_noise_std"),
                                                             ("index", 0))


@pytest.mark.parametrize("path, message", [
    ("controller.gama", r"controller has no field 'gama'; did you mean 'gamma'"),
    ("controler.gamma", r"the scenario has no field 'controler'; did you mean 'controller'"),
    ("controller.gamma[0]", r"controller.gamma is a number, not a list"),
    ("controller.weighting.lamda", r"did you mean 'lam'"),
    ("base_dir", r"has no field 'base_dir'"),
    ("controller..gamma", r"is not a field name"),
    ("faults.wrench_noise_std[x]", r"must be an integer index"),
])
def test_bad_paths_name_the_nearest_fields(path, message):
    with pytest.raises(SweepError, match=message):
        parse_path(path)


def test_values_are_checked_against_the_field_and_the_scenario():
    s = load_scenario("two_iiwa_box")
    with pytest.raises(SweepError, match=r"controller.gamma: the value 'fast' \(str\) is not a number"):
        set_path(s, parse_path("controller.gamma"), "fast")
    with pytest.raises(SweepError, match=r"is not an integer"):
        set_path(s, parse_path("faults.seed"), 1.5)
    with pytest.raises(SweepError, match=r"has 7 entries in this scenario, so \[9\] does not exist"):
        set_path(s, parse_path("controller.joint_damping[9]"), 1.0)
    with pytest.raises(SweepError, match=r"has no entry named 'middle' \(names: left, right\)"):
        set_path(s, parse_path("arms[middle].tool_mass"), 1.0)
    with pytest.raises(SweepError, match=r"names a section \(WeightingConfig\)"):
        set_path(s, parse_path("controller.weighting"), 1.0)


def test_resolved_scenario_round_trips_exactly():
    s = load_scenario("two_iiwa_box")
    s.base_dir = ""
    s.controller.gamma = 0.1 + 0.2  # not a short decimal
    back = scenario_from_yaml(scenario_yaml(s), "round trip")
    assert back == s


def test_spec_expands_grids_draws_and_seeds(tmp_path):
    spec = load_spec(_write(tmp_path, """
scenario: two_iiwa_box
duration: 0.5
set: {controller.weighting.cap_time: 2.0}
axes:
  controller.gamma: [1, 2]
  controller.mu: {grid: [-4.0, -1.0], num: 3}
  faults.grasp_offset_error: {uniform: [-0.1, 0.1], num: 2, seed: 3}
seeds: [5, 6]
"""))
    trials = spec.trials()
    assert len(trials) == 2 * 3 * 2 * 2
    assert [t.index for t in trials] == list(range(len(trials)))
    assert len({t.key for t in trials}) == len(trials)
    assert trials[0].values["controller.mu"] == -4.0 and trials[4].values["controller.mu"] == -2.5
    draws = sorted({t.values["faults.grasp_offset_error"] for t in trials})
    assert len(draws) == 2 and all(-0.1 <= d <= 0.1 for d in draws)
    assert load_spec(spec.source).trials()[5].key == trials[5].key  # the same spec: the same keys (resume)
    s = scenario_from_yaml(trials[-1].scenario_yaml, "last trial")
    assert (s.controller.gamma, s.controller.mu, s.faults.seed, s.duration) == (2.0, -1.0, 6, 0.5)
    assert s.controller.weighting.cap_time == 2.0 and s.faults.grasp_offset_error == spec.axes[2].values[1]
    zipped = load_spec(_write(tmp_path, """
scenario: two_iiwa_box
axes:
  controller.gamma: [1.0, 2.0, 3.0]
  controller.mu: [-1.0, -2.0, -3.0]
combine: zip
repeats: 2
""", "zip.yaml")).trials()
    assert [(t.values["controller.gamma"], t.values["controller.mu"], t.seed) for t in zipped][:3] == [
        (1.0, -1.0, 0), (1.0, -1.0, 1), (2.0, -2.0, 0)]


def test_a_trial_without_changes_is_the_base_scenario(tmp_path):
    (trial,) = load_spec(_write(tmp_path, "scenario: two_iiwa_box\n")).trials()
    base = dataclasses.replace(load_scenario("two_iiwa_box"), base_dir="")
    assert scenario_from_yaml(trial.scenario_yaml, "trial") == base


def test_relative_model_paths_become_absolute(tmp_path):
    import shutil

    from coop_drake.config.model_files import model_path, scenario_path

    shutil.copy(model_path("box_load.sdf"), tmp_path / "my_box.sdf")
    text = Path(scenario_path("two_iiwa_box")).read_text().replace("model: box_load.sdf", "model: my_box.sdf")
    (tmp_path / "scenes").mkdir()
    _write(tmp_path, text.replace("my_box.sdf", "../my_box.sdf"), "scenes/mine.yaml")
    (trial,) = load_spec(_write(tmp_path, "scenario: scenes/mine.yaml\n")).trials()
    s = scenario_from_yaml(trial.scenario_yaml, "trial")
    assert s.load.model == str((tmp_path / "my_box.sdf").resolve()) and s.arms[0].model == "iiwa14.sdf"


@pytest.mark.parametrize("text, message", [
    ("scenario: two_iiwa_box\naxis: {controller.gamma: [1]}\n", r"unknown key 'axis' \(did you mean 'axes'\?\)"),
    ("scenario: two_iiwa_box\naxes: {controller.gama: [1]}\n", r"did you mean 'gamma'"),
    ("scenario: two_iiwa_box\naxes: {controller.gamma: [1, fast]}\n", r"the value 'fast' \(str\) is not a number"),
    ("scenario: two_iiwa_box\naxes: {controller.gamma: {grid: [1, 2]}}\n", r"num must be an integer"),
    ("scenario: two_iiwa_box\naxes: {controller.gamma: {log_uniform: [0, 2], num: 2}}\n", r"needs low > 0"),
    ("scenario: two_iiwa_box\naxes: {controller.gamma: [1], controller.mu: [-1, -2]}\ncombine: zip\n",
     r"zip needs axes of one length"),
    ("scenario: nope\n", r"no shipped scenario named 'nope'"),
    ("scenario: two_iiwa_box\nseeds: [1]\nrepeats: 2\n", r"'seeds' or 'repeats', not both"),
    ("scenario: two_iiwa_box\ntune: {metric: x, parameters: {controller.gamma: {low: 2, high: 1}}}\n",
     r"low 2 is above high 1"),
])
def test_bad_specs_are_refused(tmp_path, text, message):
    with pytest.raises((SweepError, FileNotFoundError), match=message):
        load_spec(_write(tmp_path, text)).trials()


def test_invalid_trials_are_each_listed_before_anything_runs(tmp_path):
    spec = _write(tmp_path, """
scenario: two_iiwa_box
axes:
  time_step: [0.001, 0.005]
  faults.payload_mass_factor: [1.0, -1.0]
""")
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "coop_drake.app.cli", "sweep", str(spec), "--output", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stderr
    assert "3 of 4 trials are invalid, nothing was run" in run.stderr
    assert "trial 1 (time_step = 0.001, faults.payload_mass_factor = -1.0)" in run.stderr
    assert "payload_mass_factor must be finite and > 0" in run.stderr
    assert "trial 2 (time_step = 0.005, faults.payload_mass_factor = 1.0)" in run.stderr
    assert "time_step must be in (0, 0.002]" in run.stderr
    assert "trial 3 (time_step = 0.005, faults.payload_mass_factor = -1.0)" in run.stderr
    assert "trial 0 " not in run.stderr
    assert "Traceback" not in run.stderr
    assert not out.exists()


def test_shipped_specs_are_valid():
    assert {"gain_grid", "robustness"} <= set(list_specs())
    grid = load_spec("gain_grid")
    assert len(grid.trials()) == 16 and [str(a.path) for a in grid.axes] == ["controller.gamma", "controller.mu"]
    assert grid.tune is not None and grid.tune.metric == "rms_position_error_m"
    robust = load_spec("robustness")
    trials = robust.trials()
    assert len(trials) == 27 and sorted({t.seed for t in trials}) == [0, 1, 2]
