"""Locating the model and scenario files shipped with coop_drake.

The files live in the repository's top-level ``models/`` folder, which is
installed as the package ``coop_drake.models`` (see ``pyproject.toml``), so they
are found the same way after ``pip install .`` and ``pip install -e .``: through
:mod:`importlib.resources`, never through paths relative to the source tree.

Every function also accepts a path to a user's own file: an absolute path, or
any name containing a path separator or ending in an existing file, is used as
given.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

__all__ = ["models_dir", "model_path", "scenario_path", "list_scenarios", "list_models"]

_MODELS_PACKAGE = "coop_drake.models"
_SCENARIOS_PACKAGE = "coop_drake.models.scenarios"
_MODEL_SUFFIXES = (".sdf", ".urdf", ".xml")


def _package_dir(package: str) -> Path:
    root = resources.files(package)
    path = Path(os.fspath(root))
    if not path.is_dir():  # pragma: no cover - only for zipped installs
        raise FileNotFoundError(f"package data folder of {package!r} is not on the file system: {root}")
    return path


def models_dir() -> Path:
    """Returns the folder holding the shipped model files (``coop_drake.models``)."""
    return _package_dir(_MODELS_PACKAGE)


def _scenarios_dir() -> Path:
    return _package_dir(_SCENARIOS_PACKAGE)


def _user_path(name: str | os.PathLike) -> Path | None:
    """Returns ``name`` as a user path if it designates one, else None."""
    text = os.fspath(name)
    path = Path(text).expanduser()
    if path.is_absolute() or os.sep in text or (os.altsep and os.altsep in text):
        return path
    if path.is_file():
        return path
    return None


def list_models() -> list[str]:
    """Returns the file names of the shipped model files, sorted."""
    return sorted(p.name for p in models_dir().iterdir() if p.suffix in _MODEL_SUFFIXES)


def model_path(name: str | os.PathLike) -> str:
    """Returns the absolute path of a model file.

    Args:
        name: a shipped model's file name (e.g. ``"iiwa14.sdf"``), or a path to
            the user's own model file.

    Raises:
        FileNotFoundError: naming the file and listing the shipped models.
    """
    user = _user_path(name)
    if user is not None:
        if not user.is_file():
            raise FileNotFoundError(f"model file not found: {os.fspath(name)!r}")
        return str(user.resolve())
    path = models_dir() / os.fspath(name)
    if not path.is_file():
        raise FileNotFoundError(
            f"no shipped model named {os.fspath(name)!r}; shipped models: {', '.join(list_models())}"
            " (or pass a path to your own file)"
        )
    return str(path)


def list_scenarios() -> list[str]:
    """Returns the names (file stems) of the shipped scenarios, sorted."""
    return sorted(p.stem for p in _scenarios_dir().iterdir() if p.suffix == ".yaml")


def scenario_path(name: str | os.PathLike) -> str:
    """Returns the absolute path of a scenario YAML file.

    Args:
        name: a shipped scenario's name, with or without ``.yaml`` (e.g.
            ``"two_iiwa_box"``), or a path to the user's own YAML file.

    Raises:
        FileNotFoundError: naming the scenario and listing the shipped ones.
    """
    user = _user_path(name)
    if user is not None:
        if not user.is_file():
            raise FileNotFoundError(f"scenario file not found: {os.fspath(name)!r}")
        return str(user.resolve())
    text = os.fspath(name)
    stem = text[:-5] if text.endswith(".yaml") else text
    path = _scenarios_dir() / f"{stem}.yaml"
    if not path.is_file():
        raise FileNotFoundError(
            f"no shipped scenario named {text!r}; shipped scenarios: {', '.join(list_scenarios())}"
            " (or pass a path to your own YAML file)"
        )
    return str(path)
