"""Drake's packages as Drake resolves them, and a local copy of drake_models before its download.

Drake's default ``PackageMap`` registers ``drake_models`` as a remote package that it
downloads on first use. coop_drake keeps that entry; a local copy, given by a scenario's
``packages:``, ``COOP_DRAKE_PACKAGE_PATH`` or ``ROS_PACKAGE_PATH``, replaces it. The
tests use real Drake package maps and Drake's real downloader: :func:`conftest.no_drake_models`
gives Drake an empty cache and makes every download fail at once (a proxy where nothing
listens), so the tests do the same online and offline and never download. The local
copy is ``../shared/drake_models`` (:func:`conftest.drake_models_dir`); the tests that
need it skip where it is absent. Nothing of it is copied into the project.
"""

from __future__ import annotations

import logging
import os
import pathlib

import pytest
from conftest import IIWA_URL, drake_models_dir, requires_drake_models

from coop_drake.config.model_files import (
    PACKAGE_PATH_ENV,
    ROS_PACKAGE_PATH_ENV,
    environment_packages,
    make_parser,
    model_path,
)
from coop_drake.config.scenario import load_scenario, scenario_parser
from coop_drake.errors import MissingPackageError

REPO = pathlib.Path(__file__).resolve().parents[1]
DRAKE_SCENARIOS = ("iiwa_panda_mixed", "three_panda_plate", "two_drake_iiwa_bar")
HOW_TO = ("give a local copy of 'drake_models' (a folder holding its package.xml, e.g. a clone of "
          "https://github.com/RobotLocomotion/models): `packages: {drake_models: FOLDER}` in the scenario (relative "
          "to its file), or FOLDER on COOP_DRAKE_PACKAGE_PATH or ROS_PACKAGE_PATH")


def _plant():
    from pydrake.multibody.plant import MultibodyPlant

    return MultibodyPlant(0.0)


def _copy_with_packages(tmp_path, name: str, folder: pathlib.Path) -> pathlib.Path:
    """A copy of shipped scenario ``name`` in tmp_path with ``packages: {drake_models: <relative folder>}``."""
    text = (REPO / "models" / "scenarios" / f"{name}.yaml").read_text()
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"packages: {{drake_models: {os.path.relpath(folder, tmp_path)}}}\n" + text)
    return path


def _download_records(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "drake"]


# --- Drake's remote entry stays -------------------------------------------------------------------


def test_the_remote_drake_models_entry_stays_without_a_local_copy(no_drake_models):
    # The parser coop_drake builds holds Drake's own entries; drake_models is still the remote one:
    # resolving it runs Drake's downloader (refused here), it is not some local folder.
    from pydrake.multibody.parsing import PackageMap

    package_map = make_parser(_plant(), {}).package_map()
    assert sorted(package_map.GetPackageNames()) == sorted(PackageMap().GetPackageNames()) == ["drake", "drake_models"]
    with pytest.raises(RuntimeError, match=r"(?s)when downloading 'drake_models'.*Connection refused"):
        package_map.GetPath("drake_models")


@requires_drake_models
@pytest.mark.parametrize("way", ["packages", PACKAGE_PATH_ENV, ROS_PACKAGE_PATH_ENV])
def test_a_local_copy_takes_precedence_over_the_remote(no_drake_models, tmp_path, monkeypatch, way):
    # Each of the three ways: the scenario validates without a download (every download fails here),
    # and the parsers it makes resolve drake_models to the local folder.
    folder = drake_models_dir()
    if way == "packages":
        path = _copy_with_packages(tmp_path, "two_drake_iiwa_bar", folder)
    else:
        monkeypatch.setenv(way, str(folder))
        path = REPO / "models" / "scenarios" / "two_drake_iiwa_bar.yaml"
    s = load_scenario(str(path))
    assert s.package_folders() == {"drake_models": str(folder.resolve())}
    assert s.arm_model_path(0) == str((folder / "iiwa_description/sdf/iiwa14_no_collision.sdf").resolve())
    package_map = scenario_parser(_plant(), s).package_map()
    assert pathlib.Path(package_map.GetPath("drake_models")) == folder.resolve()
    assert not list(no_drake_models.rglob("*README*"))  # Drake's downloader never ran


@requires_drake_models
def test_the_scenario_entry_comes_before_the_package_paths(no_drake_models, tmp_path, monkeypatch):
    # Another drake_models on both variables: the scenario's own entry wins, then COOP_DRAKE_PACKAGE_PATH.
    other = tmp_path / "other"
    (other / "iiwa_description" / "sdf").mkdir(parents=True)
    (other / "package.xml").write_text("<package><name>drake_models</name></package>")
    monkeypatch.setenv(ROS_PACKAGE_PATH_ENV, str(other))
    monkeypatch.setenv(PACKAGE_PATH_ENV, str(drake_models_dir()))
    assert environment_packages() == {"drake_models": str(drake_models_dir().resolve())}
    monkeypatch.setenv(PACKAGE_PATH_ENV, str(other))
    monkeypatch.setenv(ROS_PACKAGE_PATH_ENV, str(drake_models_dir()))
    assert environment_packages() == {"drake_models": str(other.resolve())}
    s = load_scenario(str(_copy_with_packages(tmp_path, "two_drake_iiwa_bar", drake_models_dir())))
    assert s.package_folders()["drake_models"] == str(drake_models_dir().resolve())


# --- A package that is not on this machine: one message ---------------------------------------------


def test_a_failed_download_is_one_message_saying_how_to_provide_the_package(no_drake_models, caplog):
    caplog.set_level(logging.INFO)
    with pytest.raises(MissingPackageError) as caught:
        load_scenario("two_drake_iiwa_bar")
    message = str(caught.value)
    assert caught.value.package == "drake_models"
    assert message.startswith("scenario 'two_drake_iiwa_bar': arm 'left': 'package://drake_models/iiwa_description/sdf/"
                              "iiwa14_no_collision.sdf': package 'drake_models' is not on this machine: Drake's "
                              "download of it failed (from https://"), message
    assert "mirror(s): <urlopen error [Errno 111] Connection refused>); " + HOW_TO in message
    assert "\n" not in message
    assert _download_records(caplog) == []  # Drake's "Downloading ..." line is not printed besides
    # The look-up is kept for the process: the next scenario gets the same message, without a second download.
    with pytest.raises(MissingPackageError, match="Drake's download of it failed"):
        load_scenario("three_panda_plate")


def test_an_unknown_package_says_how_to_provide_it(no_drake_models):
    with pytest.raises(MissingPackageError, match=r"^'package://my_robots/arm.sdf': unknown package 'my_robots'; "
                                                  r"known packages: drake, drake_models; give a local copy of "
                                                  r"'my_robots' \(a folder holding its package.xml\): `packages: "
                                                  r"\{my_robots: FOLDER\}`") as caught:
        model_path("package://my_robots/arm.sdf")
    assert caught.value.package == "my_robots"


def test_drake_refusing_its_package_map_is_one_message(no_drake_models, monkeypatch):
    # DRAKE_ALLOW_NETWORK without package_map and an empty cache: Drake cannot build any parser.
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "none")
    with pytest.raises(MissingPackageError, match=r"^Drake cannot create its package map: PackageMap::AddRemote on "
                                                  r"'drake_models' .* DRAKE_ALLOW_NETWORK"):
        make_parser(_plant(), {})


# --- Package paths that are not folders ---------------------------------------------------------------


@requires_drake_models
@pytest.mark.parametrize("variable", [PACKAGE_PATH_ENV, ROS_PACKAGE_PATH_ENV])
def test_a_missing_package_path_is_reported_and_hides_no_scenario_entry(no_drake_models, tmp_path, monkeypatch,
                                                                        caplog, variable):
    nowhere = tmp_path / "nowhere"
    monkeypatch.setenv(variable, os.pathsep.join([str(nowhere), ""]))
    with caplog.at_level(logging.WARNING, logger="coop_drake"):
        s = load_scenario(str(_copy_with_packages(tmp_path, "two_drake_iiwa_bar", drake_models_dir())))
    assert s.package_folders() == {"drake_models": str(drake_models_dir().resolve())}
    reported = [r.getMessage() for r in caplog.records if r.name == "coop_drake"]
    assert f"{variable} lists '{nowhere}', which is not a folder; skipped" in reported
    # Where the package is then missing, its message repeats the bad entry.
    with pytest.raises(MissingPackageError, match=rf"{HOW_TO.replace('(', '.').replace(')', '.')}; note: "
                                                  rf"{variable} lists '{nowhere}', which is not a folder$"):
        model_path(IIWA_URL)


def test_ros_package_path_is_crawled_as_drake_crawls_it(no_drake_models, tmp_path, monkeypatch):
    # PopulateFromRosPackagePath: nothing below a package, nor in a folder marked CATKIN_IGNORE (and so on),
    # nor in a hidden folder; COOP_DRAKE_PACKAGE_PATH (PopulateFromEnvironment) searches below a package too.
    def package(folder: pathlib.Path, name: str) -> pathlib.Path:
        folder.mkdir(parents=True)
        (folder / "package.xml").write_text(f"<package><name>{name}</name></package>")
        return folder

    outer = package(tmp_path / "ws" / "outer", "outer")
    package(outer / "inner", "inner")
    package(tmp_path / "ws" / "ignored" / "skipped", "skipped")
    (tmp_path / "ws" / "ignored" / "CATKIN_IGNORE").write_text("")
    package(tmp_path / "ws" / ".hidden", "hidden")
    monkeypatch.setenv(ROS_PACKAGE_PATH_ENV, str(tmp_path / "ws"))
    assert environment_packages() == {"outer": str(outer.resolve())}
    monkeypatch.delenv(ROS_PACKAGE_PATH_ENV)
    monkeypatch.setenv(PACKAGE_PATH_ENV, str(tmp_path / "ws"))
    assert sorted(environment_packages()) == ["inner", "outer", "skipped"]


# --- coop-drake list ------------------------------------------------------------------------------------


def test_list_names_what_a_scenario_needs_and_how_to_give_it(no_drake_models, capsys):
    from coop_drake.app.cli import main

    assert main(["list"]) == 0
    out = capsys.readouterr().out.splitlines()
    lines = {line.split(":")[0].split(" ")[0]: line for line in out[:-1]}
    for name in DRAKE_SCENARIOS:
        assert lines[name].startswith(f"{name}: NEEDS package 'drake_models', which is not on this machine: "), lines[
            name
        ]
    assert lines["two_iiwa_box"].startswith("two_iiwa_box (default): k=2 arms, load box_load.sdf: ")
    assert out[-1] == (f"{', '.join(DRAKE_SCENARIOS)}: to run, {HOW_TO}; or, online, let Drake download it: the "
                       "first check or simulate does")
    assert not list(no_drake_models.rglob("*README*"))  # list never runs Drake's downloader


@requires_drake_models
def test_list_with_a_local_copy_needs_nothing(no_drake_models, monkeypatch, capsys):
    from coop_drake.app.cli import main

    monkeypatch.setenv(ROS_PACKAGE_PATH_ENV, str(drake_models_dir()))
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "NEEDS" not in out and "INVALID" not in out and "to run" not in out
    assert out.count(": k=") == 7


@requires_drake_models
def test_a_copy_in_drakes_download_cache_serves_without_a_download(no_drake_models, capsys):
    # Drake's own path for its remote package: once drake_models is in Drake's cache (where a download puts
    # it), it resolves with no local copy given and no download, and `list` counts it as present. The cache
    # entry's name comes from a refused download: Drake's downloader leaves its README as temp.<entry>.README.*
    # beside the entry it would have made.
    from coop_drake.app.cli import main
    from coop_drake.config.model_files import forget_remote_package_lookups

    with pytest.raises(MissingPackageError, match="Drake's download of it failed"):
        model_path(IIWA_URL)
    package_map_cache = no_drake_models / "drake" / "package_map"
    leftovers = sorted(package_map_cache.glob("temp.*.README.*"))
    if not leftovers:
        pytest.skip("this Drake's downloader leaves no README naming its cache entry")
    entry = leftovers[0].name[len("temp."):].split(".README.")[0]
    for leftover in leftovers:
        leftover.unlink()
    (package_map_cache / entry).symlink_to(drake_models_dir(), target_is_directory=True)  # a link, not a copy
    forget_remote_package_lookups()
    assert model_path(IIWA_URL) == str((drake_models_dir() / "iiwa_description/sdf/iiwa14_no_collision.sdf").resolve())
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "NEEDS" not in out and "INVALID" not in out and out.count(": k=") == 7
    assert not list(package_map_cache.glob("*README*"))  # no download was tried
