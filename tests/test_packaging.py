"""Model files are package data, found through importlib.resources."""

import os
import shutil
import subprocess
import sys
import zipfile
from importlib import resources
from pathlib import Path

import pytest

import coop_drake
from coop_drake.config.model_files import list_models, list_scenarios, model_path, models_dir, scenario_path
from coop_drake.config.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]


def test_models_are_package_data():
    root = Path(os.fspath(resources.files("coop_drake.models")))
    assert models_dir() == root
    for name in ("iiwa14.sdf", "box_load.sdf", "plate_load.sdf"):
        p = Path(model_path(name))
        assert p.is_file() and p.parent == root
    assert {"iiwa14.sdf", "box_load.sdf", "plate_load.sdf"} <= set(list_models())
    for name in list_scenarios():
        p = Path(scenario_path(name))
        assert p.is_file() and p.parent == root / "scenarios"
        assert Path(scenario_path(name + ".yaml")) == p


def test_every_scenario_model_resolves(no_drake_models, monkeypatch):
    from conftest import drake_models_dir

    from coop_drake.config.model_files import PACKAGE_PATH_ENV
    from coop_drake.errors import MissingPackageError

    folder = drake_models_dir()  # the scenarios with Drake's models need it (never downloaded here)
    if folder is not None:
        monkeypatch.setenv(PACKAGE_PATH_ENV, str(folder))
    for name in list_scenarios():
        try:
            s = load_scenario(name)
        except MissingPackageError as e:  # only where drake_models is not available
            assert folder is None and e.package == "drake_models", str(e)
            continue
        for i in range(s.num_arms):
            assert os.path.isfile(s.arm_model_path(i))
        assert os.path.isfile(s.load_model_path())


def test_user_absolute_paths(tmp_path):
    src = Path(model_path("box_load.sdf"))
    mine = tmp_path / "my_box.sdf"
    shutil.copy(src, mine)
    assert model_path(str(mine)) == str(mine.resolve())
    y = tmp_path / "mine.yaml"
    y.write_text(Path(scenario_path("two_iiwa_box")).read_text())
    assert scenario_path(str(y)) == str(y.resolve())


def test_unknown_names_are_clear(tmp_path):
    with pytest.raises(FileNotFoundError, match="no shipped model named 'nope.sdf'.*iiwa14.sdf"):
        model_path("nope.sdf")
    with pytest.raises(FileNotFoundError, match="no shipped scenario named 'nope'.*two_iiwa_box"):
        scenario_path("nope")
    with pytest.raises(FileNotFoundError, match="model file not found"):
        model_path(str(tmp_path / "missing.sdf"))


def test_console_script_entry_point():
    from importlib.metadata import entry_points

    eps = [e for e in entry_points(group="console_scripts") if e.name == "coop-drake"]
    assert eps and eps[0].value == "coop_drake.app.cli:main"


def test_cli_list_and_check(no_drake_models, capsys):
    from coop_drake.app.cli import main

    assert main(["list"]) == 0
    out = capsys.readouterr().out.splitlines()  # a line per scenario, then how to give drake_models
    assert len(out) == len(list_scenarios()) + 1 and any(line.startswith("two_iiwa_box (default)") for line in out)
    assert main(["check"]) == 0
    out = capsys.readouterr().out
    assert "closed-chain grasp check" in out and "OK" in out and "systems" in out
    assert main(["check", "no_such_scenario"]) == 1


@pytest.mark.slow
def test_wheel_contains_model_files(tmp_path):
    """Builds the wheel (needs network for the build backend) and checks its data files."""
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(REPO)], check=True
    )
    (wheel,) = tmp_path.glob("coop_drake-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in ("iiwa14.sdf", "box_load.sdf", "plate_load.sdf", "__init__.py"):
        assert f"coop_drake/models/{f}" in names
    for s in ("two_iiwa_box", "three_iiwa_plate", "four_iiwa_plate", "three_panda_plate", "iiwa_panda_mixed",
              "two_drake_iiwa_bar", "two_iiwa_bar"):
        assert f"coop_drake/models/scenarios/{s}.yaml" in names


def test_every_subpackage_is_installed():
    """Each folder of src/coop_drake with an __init__.py is a package listed in pyproject.toml."""
    import importlib
    import pathlib


    root = pathlib.Path(__file__).resolve().parents[1]
    src = root / "src" / "coop_drake"
    for init in src.rglob("__init__.py"):
        importlib.import_module(".".join(init.parent.relative_to(root / "src").parts))
    pyproject = (root / "pyproject.toml").read_text()
    for init in (root / "src" / "coop_drake").rglob("__init__.py"):
        rel = init.parent.relative_to(root / "src")
        assert f'"{".".join(rel.parts)}"' in pyproject, f"{rel} is not listed in pyproject.toml packages"
    assert pathlib.Path(coop_drake.__file__).exists()
