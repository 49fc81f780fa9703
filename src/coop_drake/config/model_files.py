"""Locating model and scenario files: shipped ones, the user's own, and ``package://`` URLs.

The shipped files live in the repository's top-level ``models/`` folder, which is
installed as the package ``coop_drake.models`` (see ``pyproject.toml``), so they
are found the same way after ``pip install .`` and ``pip install -e .``: through
:mod:`importlib.resources`, never through paths relative to the source tree.

A model reference (:func:`model_path`) is one of

* ``package://NAME/PATH``: the file PATH inside the package NAME. Packages come
  from a scenario's ``packages:`` mapping and from the environment variable
  :data:`PACKAGE_PATH_ENV` (:func:`environment_packages`); Drake's own local
  ``drake`` package is known too.
* an absolute path, used as given;
* a relative path (one containing a path separator, or a bare name of an
  existing file there), relative to ``base_dir`` (a scenario file's folder; the
  current directory when empty);
* otherwise the name of a shipped model (``coop-drake list`` shows the scenarios,
  :func:`list_models` the models).

Every Drake ``Parser`` that coop_drake creates comes from :func:`make_parser`, so
the mesh and model URLs inside the model files resolve against the same
packages.
"""

from __future__ import annotations

import functools
import os
import re
import typing
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path

from coop_drake.errors import MissingPackageError

__all__ = [
    "models_dir", "model_path", "scenario_path", "list_scenarios", "list_models", "PACKAGE_PATH_ENV",
    "PACKAGE_URL_SCHEME", "environment_packages", "drake_builtin_packages", "check_package_references",
    "configure_package_map", "make_parser",
]

#: Environment variable naming package folders, separated by ``os.pathsep`` (``:`` on Linux).
PACKAGE_PATH_ENV = "COOP_DRAKE_PACKAGE_PATH"
#: Prefix of a package URL, ``package://NAME/PATH``.
PACKAGE_URL_SCHEME = "package://"
#: The package that Drake's default ``PackageMap`` registers as remote (downloaded on demand);
#: coop_drake removes it from every map it configures (see :func:`configure_package_map`).
_DRAKE_REMOTE_PACKAGE = "drake_models"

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


def _user_path(name: str | os.PathLike, base_dir: str | os.PathLike = "") -> Path | None:
    """Returns ``name`` as a user path (a relative one joined to ``base_dir``) if it designates one, else None."""
    text = os.fspath(name)
    given = Path(text).expanduser()
    path = given if given.is_absolute() or not os.fspath(base_dir) else Path(base_dir) / given
    if given.is_absolute() or os.sep in text or (os.altsep and os.altsep in text):
        return path
    if path.is_file():
        return path
    return None


def list_models() -> list[str]:
    """Returns the file names of the shipped model files, sorted."""
    return sorted(p.name for p in models_dir().iterdir() if p.suffix in _MODEL_SUFFIXES)


def model_path(name: str | os.PathLike, base_dir: str | os.PathLike = "",
               packages: typing.Mapping[str, str] | None = None) -> str:
    """Returns the absolute path of a model file.

    Args:
        name: a model reference: ``package://NAME/PATH``, a path (relative ones
            are relative to ``base_dir``), or a shipped model's file name (e.g.
            ``"iiwa14.sdf"``); see the module docstring.
        base_dir: the folder relative paths are resolved against; empty: the
            current directory.
        packages: package name -> folder for ``package://`` URLs (Drake's local
            built-in packages are added, see :func:`drake_builtin_packages`).

    Raises:
        FileNotFoundError: naming the file (for a URL: the package folder and the
            path searched), and for a bare name listing the shipped models.
        MissingPackageError: a URL names a package that is not known (listing
            the known ones).
    """
    text = os.fspath(name)
    if text.startswith(PACKAGE_URL_SCHEME):
        return _resolve_package_url(text, packages or {})
    if re.match(r"^[A-Za-z][A-Za-z0-9+.-]*://", text):
        raise FileNotFoundError(f"model reference {text!r}: unsupported URL scheme (use {PACKAGE_URL_SCHEME}NAME/PATH or a file path)")
    user = _user_path(name, base_dir)
    if user is not None:
        if not user.is_file():
            where = f" (relative to {os.fspath(base_dir)!r})" if base_dir and not Path(text).expanduser().is_absolute() else ""
            raise FileNotFoundError(f"model file not found: {text!r}{where}")
        return str(user.resolve())
    path = models_dir() / text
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


# --------------------------------------------------------------------------------------
# Packages (package://NAME/PATH).
# --------------------------------------------------------------------------------------
def _package_xml_name(package_xml: Path) -> str:
    """The ``<name>`` of a package.xml; raises MissingPackageError if it has none."""
    try:
        name = ET.parse(package_xml).getroot().findtext("name")
    except (ET.ParseError, OSError) as e:
        raise MissingPackageError(f"{package_xml}: cannot read the package manifest: {e}") from None
    if not name or not name.strip():
        raise MissingPackageError(f"{package_xml}: the package manifest has no <name>")
    return name.strip()


@functools.lru_cache(maxsize=32)
def _crawl_packages(folder: str) -> tuple:
    """(name, folder) of every package.xml at or below ``folder`` (sorted walk, like Drake's PopulateFromFolder)."""
    found = []
    for root, dirs, files in os.walk(folder):
        dirs.sort()
        if "package.xml" in files:
            found.append((_package_xml_name(Path(root) / "package.xml"), str(Path(root).resolve())))
    return tuple(found)


def environment_packages(environ: typing.Mapping[str, str] | None = None) -> dict[str, str]:
    """The packages listed by the environment variable :data:`PACKAGE_PATH_ENV`: name -> folder.

    The variable holds folders separated by ``os.pathsep`` (``:`` on Linux), in
    the spirit of Drake's ``PackageMap.PopulateFromEnvironment``: each folder is
    searched downward for ``package.xml`` files; a package is the folder holding
    one, named by its ``<name>`` element (Drake's ``drake_models`` folder holds
    a package.xml naming ``drake_models``). When a name is found twice, the first
    folder (in the variable's order) wins. Empty entries are ignored. Each
    folder is searched once per process (a package.xml added below it later
    is not seen).

    Args:
        environ: the environment to read (default ``os.environ``).

    Raises:
        MissingPackageError: an entry that is not an existing folder, or a
            package.xml without a name (naming the variable and the entry).
    """
    environ = os.environ if environ is None else environ
    out: dict[str, str] = {}
    for entry in environ.get(PACKAGE_PATH_ENV, "").split(os.pathsep):
        if not entry:
            continue
        folder = Path(entry).expanduser()
        if not folder.is_dir():
            raise MissingPackageError(f"{PACKAGE_PATH_ENV} lists {entry!r}, which is not a folder")
        for name, path in _crawl_packages(str(folder.resolve())):
            out.setdefault(name, path)
    return out


@functools.lru_cache(maxsize=1)
def drake_builtin_packages() -> dict[str, str]:
    """Drake's own local packages (``drake``): name -> folder; the remote ``drake_models`` is left out."""
    from pydrake.multibody.parsing import PackageMap

    default = PackageMap()
    return {name: default.GetPath(name) for name in sorted(default.GetPackageNames()) if name != _DRAKE_REMOTE_PACKAGE}


def _known_packages(packages: typing.Mapping[str, str]) -> dict[str, str]:
    known = dict(drake_builtin_packages())
    known.update(packages)
    return known


def _resolve_package_url(url: str, packages: typing.Mapping[str, str], referrer: str = "") -> str:
    """Absolute path of ``package://NAME/PATH``; MissingPackageError / FileNotFoundError if it does not resolve.

    ``referrer``: the model file the URL is written in (named in the messages), if any.
    """
    name, _, rel = url[len(PACKAGE_URL_SCHEME):].partition("/")
    known = _known_packages(packages)
    prefix = f"model file {referrer!r} refers to " if referrer else ""
    if name not in known:
        listed = ", ".join(sorted(known)) or "none"
        raise MissingPackageError(
            f"{prefix}{url!r}: unknown package {name!r}; known packages: {listed} (add it under `packages:` in the "
            f"scenario, or put its folder on {PACKAGE_PATH_ENV})"
        )
    path = Path(known[name]) / rel
    if not rel or not path.is_file():
        raise FileNotFoundError(
            f"{prefix}{url!r} does not resolve: package {name!r} is the folder {known[name]!r}, and it has no file "
            f"{rel!r} (searched {str(path)!r})"
        )
    return str(path.resolve())


_XML_COMMENT = re.compile(r"<!--.*?-->", re.S)
_PACKAGE_URL_IN_FILE = re.compile(r"package://([^/\s\"'<>]+)/([^\s\"'<>]*)")


def check_package_references(path: str, packages: typing.Mapping[str, str]) -> None:
    """Checks that every ``package://`` URL written in a model file resolves (meshes, included models).

    Drake would otherwise fail (or, for its remote ``drake_models``, try a
    download) deep inside the parser; this names the file and the URL first.
    URLs inside XML comments are not checked.

    Raises:
        MissingPackageError: a URL names an unknown package.
        FileNotFoundError: a URL names a file that is not in its package.
    """
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return
    text = _XML_COMMENT.sub("", text)
    for url in sorted({m.group(0) for m in _PACKAGE_URL_IN_FILE.finditer(text)}):
        _resolve_package_url(url, packages, referrer=path)


def configure_package_map(package_map, packages: typing.Mapping[str, str]) -> None:
    """Registers ``packages`` (name -> folder) in a Drake ``PackageMap``.

    Drake's default map registers ``drake_models`` as a REMOTE package (fetched
    from the internet on first use); it is removed here, so that no parse ever
    tries a download: give a local copy through a scenario's ``packages:`` or
    :data:`PACKAGE_PATH_ENV`. A package already in the map under a given name is
    replaced (``Remove`` before ``Add``, since ``Add`` refuses a second path).
    """
    if package_map.Contains(_DRAKE_REMOTE_PACKAGE):
        package_map.Remove(_DRAKE_REMOTE_PACKAGE)
    for name, folder in packages.items():
        if package_map.Contains(name):
            package_map.Remove(name)
        package_map.Add(name, folder)


def make_parser(plant, packages: typing.Mapping[str, str], auto_renaming: bool = True):
    """A Drake ``Parser`` for ``plant`` whose package map holds ``packages`` (see :func:`configure_package_map`).

    Args:
        plant: the ``MultibodyPlant`` (not finalized) to add models to.
        packages: package name -> folder.
        auto_renaming: ``Parser.SetAutoRenaming`` (model instances with an
            existing name get a fresh one).
    """
    from pydrake.multibody.parsing import Parser

    parser = Parser(plant)
    parser.SetAutoRenaming(auto_renaming)
    configure_package_map(parser.package_map(), packages)
    return parser
