"""Locating model and scenario files: shipped ones, the user's own, and ``package://`` URLs.

The shipped files live in the repository's top-level ``models/`` folder, which is
installed as the package ``coop_drake.models`` (see ``pyproject.toml``), so they
are found the same way after ``pip install .`` and ``pip install -e .``: through
:mod:`importlib.resources`, never through paths relative to the source tree.

A model reference (:func:`model_path`) is one of

* ``package://NAME/PATH``: the file PATH inside the package NAME. A local copy
  of a package comes from a scenario's ``packages:`` mapping, else from the
  environment variables :data:`PACKAGE_PATH_ENV` and :data:`ROS_PACKAGE_PATH_ENV`
  (:func:`environment_packages`), in that order; else Drake's own packages
  resolve as Drake resolves them: ``drake`` (installed with pydrake) and the
  remote ``drake_models``, which Drake downloads on first use into its cache
  (``~/.cache/drake/package_map``). A package that is not found, or whose
  download fails, raises one :class:`MissingPackageError` saying how to give a
  local copy (:func:`how_to_provide_package`).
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

import contextlib
import contextvars
import functools
import logging
import os
import re
import typing
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path

from coop_drake.errors import BadModelReference, MissingPackageError

__all__ = [
    "models_dir", "model_path", "scenario_path", "list_scenarios", "list_models", "PACKAGE_PATH_ENV",
    "ROS_PACKAGE_PATH_ENV", "PACKAGE_URL_SCHEME", "environment_packages", "package_path_problems",
    "drake_builtin_packages", "drake_default_packages", "no_package_download", "forget_remote_package_lookups",
    "how_to_provide_package", "check_package_references", "configure_package_map", "make_parser",
    "BadModelReference", "package_xml_name",
]

#: Environment variable naming package folders, separated by ``os.pathsep`` (``:`` on Linux).
PACKAGE_PATH_ENV = "COOP_DRAKE_PACKAGE_PATH"
#: ROS's package path, read too (after :data:`PACKAGE_PATH_ENV`), as Drake's
#: ``PackageMap.PopulateFromRosPackagePath`` reads it.
ROS_PACKAGE_PATH_ENV = "ROS_PACKAGE_PATH"
#: Drake's switch for its network use; a value without ``package_map`` forbids its downloads.
DRAKE_ALLOW_NETWORK_ENV = "DRAKE_ALLOW_NETWORK"
#: The value of :data:`DRAKE_ALLOW_NETWORK_ENV` that allows nothing.
NO_NETWORK = "none"
#: Prefix of a package URL, ``package://NAME/PATH``.
PACKAGE_URL_SCHEME = "package://"
#: Drake's local package (installed with pydrake).
_DRAKE_LOCAL_PACKAGE = "drake"
#: Where a copy of Drake's remote packages can be had (named in the missing-package messages).
_DRAKE_PACKAGE_SOURCES = {"drake_models": "https://github.com/RobotLocomotion/models"}
#: Marker files that stop the crawl of ``ROS_PACKAGE_PATH`` (as in Drake's ``PopulateFromRosPackagePath``).
_ROS_CRAWL_STOP_MARKERS = ("AMENT_IGNORE", "CATKIN_IGNORE", "COLCON_IGNORE")
_LOG = logging.getLogger("coop_drake")

_MODELS_PACKAGE = "coop_drake.models"
#: The shipped scenario a command or an experiment runs when given none (the README's main command).
DEFAULT_SCENARIO = "two_iiwa_box"
_SCENARIOS_PACKAGE = "coop_drake.models.scenarios"
_MODEL_SUFFIXES = (".sdf", ".urdf", ".xml")
#: ``scheme://`` at the start of a reference or URL.
_URL_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://")


def _unsupported_scheme(text: str, what: str = "model reference") -> BadModelReference | None:
    """The error for a ``scheme://`` reference other than ``package://`` (None for any other text)."""
    match = _URL_SCHEME.match(text)
    if match is None or text.startswith(PACKAGE_URL_SCHEME):
        return None
    scheme = match.group(1)
    hint = " (URL schemes are lower case)" if scheme.lower() == "package" else ""
    return BadModelReference(f"{what} {text!r}: the URL scheme '{scheme}://' is not supported{hint}; a model "
                             f"reference is {PACKAGE_URL_SCHEME}NAME/PATH, a file path or a shipped model's name")


def _package_dir(package: str) -> Path:
    root = resources.files(package)
    # A package on the file system: its Traversable is a pathlib.Path (typeshed types it without __fspath__).
    path = Path(os.fspath(typing.cast("os.PathLike[str]", root)))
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
        BadModelReference: (a FileNotFoundError) the reference is a folder, a URL
            of another scheme than ``package://`` (``http://``, ``file://``,
            ``model://``, ...), or a package URL without a package name or a path.
    """
    for argument, value in (("name", name), ("base_dir", base_dir)):
        if not isinstance(value, (str, os.PathLike)):
            raise TypeError(f"model_path: {argument} must be a string or a path, got {value!r} "
                            f"(a {type(value).__name__})")
    if packages is not None and not (isinstance(packages, typing.Mapping) and all(
            isinstance(k, str) and isinstance(v, (str, os.PathLike)) for k, v in packages.items())):
        raise TypeError(f"model_path: packages must map package names to folders, got {packages!r}")
    text = os.fspath(name)
    if text.startswith(PACKAGE_URL_SCHEME):
        return _resolve_package_url(text, packages or {})
    bad = _unsupported_scheme(text)
    if bad is not None:
        raise bad
    user = _user_path(name, base_dir)
    if user is not None:
        if not user.is_file():
            relative = base_dir and not Path(text).expanduser().is_absolute()
            where = f" (relative to {os.fspath(base_dir)!r})" if relative else ""
            if user.is_dir():
                raise BadModelReference(f"model file path {text!r}{where} is a folder, not a model file "
                                        f"(give the .sdf, .urdf or .xml file in it)")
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
        if user.is_dir():
            raise FileNotFoundError(f"scenario path {os.fspath(name)!r} is a folder, not a YAML file")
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
def package_xml_name(package_xml: Path) -> str:
    """The ``<name>`` of a package.xml; raises MissingPackageError if it has none."""
    try:
        name = ET.parse(package_xml).getroot().findtext("name")
    except (ET.ParseError, OSError) as e:
        raise MissingPackageError(f"{package_xml}: cannot read the package manifest: {e}") from None
    if not name or not name.strip():
        raise MissingPackageError(f"{package_xml}: the package manifest has no <name>")
    return name.strip()


@functools.lru_cache(maxsize=32)
def _crawl_packages(folder: str, ros: bool) -> tuple:
    """(name, folder) of every package.xml at or below ``folder``, in a sorted walk.

    As Drake's ``PackageMap`` crawls: hidden folders are skipped; ``ros``: as
    ``PopulateFromRosPackagePath`` (the folders below a package are not searched,
    nor a folder holding one of :data:`_ROS_CRAWL_STOP_MARKERS`), else as
    ``PopulateFromEnvironment`` (every folder is searched).
    """
    found = []
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        if ros and any(marker in files for marker in _ROS_CRAWL_STOP_MARKERS):
            dirs[:] = []
            continue
        if "package.xml" in files:
            found.append((package_xml_name(Path(root) / "package.xml"), str(Path(root).resolve())))
            if ros:
                dirs[:] = []
    return tuple(found)


#: Bad entries already reported in this process (each is reported once).
_REPORTED_PACKAGE_PATH_ENTRIES: set = set()


def package_path_problems(environ: typing.Mapping[str, str] | None = None) -> list[str]:
    """One message per entry of :data:`PACKAGE_PATH_ENV` or :data:`ROS_PACKAGE_PATH_ENV` that is not a folder.

    Such an entry is skipped (:func:`environment_packages`), as Drake's own
    ``PackageMap`` skips it, so that the packages found elsewhere (a scenario's
    ``packages:``, the other entries) still resolve; the message is logged once
    per process and repeated in the error of a package that is then not found.
    """
    environ = os.environ if environ is None else environ
    problems = []
    for variable in (PACKAGE_PATH_ENV, ROS_PACKAGE_PATH_ENV):
        for entry in environ.get(variable, "").split(os.pathsep):
            if entry and not Path(entry).expanduser().is_dir():
                problems.append(f"{variable} lists {entry!r}, which is not a folder")
    return problems


def environment_packages(environ: typing.Mapping[str, str] | None = None) -> dict[str, str]:
    """The packages listed by :data:`PACKAGE_PATH_ENV` and :data:`ROS_PACKAGE_PATH_ENV`: name -> folder.

    Each variable holds folders separated by ``os.pathsep`` (``:`` on Linux).
    ``COOP_DRAKE_PACKAGE_PATH`` is read as Drake's
    ``PackageMap.PopulateFromEnvironment`` reads a variable: each folder is
    searched downward for ``package.xml`` files; a package is the folder holding
    one, named by its ``<name>`` element (Drake's ``drake_models`` folder holds a
    package.xml naming ``drake_models``). ``ROS_PACKAGE_PATH`` is read as
    ``PackageMap.PopulateFromRosPackagePath`` reads it (no search below a package,
    nor in a folder marked ``AMENT_IGNORE``, ``CATKIN_IGNORE`` or ``COLCON_IGNORE``).
    When a name is found twice, the first wins: ``COOP_DRAKE_PACKAGE_PATH`` before
    ``ROS_PACKAGE_PATH``, each in its order. Empty entries are ignored; an entry
    that is not a folder is skipped and logged (:func:`package_path_problems`).
    Each folder is searched once per process (a package.xml added below it later
    is not seen).

    Args:
        environ: the environment to read (default ``os.environ``).

    Raises:
        MissingPackageError: a package.xml without a name, or unreadable.
    """
    environ = os.environ if environ is None else environ
    for problem in package_path_problems(environ):
        if problem not in _REPORTED_PACKAGE_PATH_ENTRIES:
            _REPORTED_PACKAGE_PATH_ENTRIES.add(problem)
            _LOG.warning("%s; skipped", problem)
    out: dict[str, str] = {}
    for variable, ros in ((PACKAGE_PATH_ENV, False), (ROS_PACKAGE_PATH_ENV, True)):
        for entry in environ.get(variable, "").split(os.pathsep):
            folder = Path(entry).expanduser()
            if entry and folder.is_dir():
                for name, path in _crawl_packages(str(folder.resolve()), ros):
                    out.setdefault(name, path)
    return out


def _default_package_map():
    """Drake's default ``PackageMap`` (its ``drake`` package, its remote ``drake_models``).

    Raises:
        MissingPackageError: Drake refuses to build it (``DRAKE_ALLOW_NETWORK``
            forbids ``package_map`` and the download cache lacks a remote package).
    """
    from pydrake.multibody.parsing import PackageMap

    try:
        return PackageMap()
    except RuntimeError as e:
        allowed = os.environ.get(DRAKE_ALLOW_NETWORK_ENV)
        hint = (f"; Drake then builds no parser at all, even for local files: add 'package_map' to "
                f"{DRAKE_ALLOW_NETWORK_ENV}={allowed!r} (or unset it) so that Drake may download its remote package "
                "once" if allowed is not None else "")
        raise MissingPackageError(f"Drake cannot create its package map: {_one_line(e)}{hint}") from None


@functools.lru_cache(maxsize=1)
def drake_default_packages() -> tuple:
    """The names of the packages of Drake's default ``PackageMap``, sorted: ``("drake", "drake_models")``.

    ``drake`` is local (installed with pydrake); ``drake_models`` is a remote
    package in the pip wheel, which Drake downloads on first use into its cache
    (``~/.cache/drake/package_map``). No download happens here.
    """
    return tuple(sorted(_default_package_map().GetPackageNames()))


@functools.lru_cache(maxsize=1)
def drake_builtin_packages() -> dict[str, str]:
    """Drake's local package ``drake``: name -> folder (the remote ``drake_models`` is resolved on demand)."""
    return {_DRAKE_LOCAL_PACKAGE: _default_package_map().GetPath(_DRAKE_LOCAL_PACKAGE)}


#: ``(package name, download allowed)`` -> its folder or the MissingPackageError of its look-up.
_DRAKE_PACKAGE_LOOKUPS: dict = {}
_DOWNLOADS_ALLOWED: contextvars.ContextVar = contextvars.ContextVar("coop_drake_package_downloads", default=True)


@contextlib.contextmanager
def no_package_download():
    """Within it, Drake's remote packages resolve only from Drake's download cache: no download is tried.

    ``coop-drake list`` uses it, so that listing never waits for a download; a
    remote package that is not in the cache raises :class:`MissingPackageError`
    (saying how to provide it) instead.
    """
    token = _DOWNLOADS_ALLOWED.set(False)
    try:
        yield
    finally:
        _DOWNLOADS_ALLOWED.reset(token)


def forget_remote_package_lookups() -> None:
    """Forgets this process's look-ups of Drake's remote packages (a failed download is not retried otherwise)."""
    _DRAKE_PACKAGE_LOOKUPS.clear()


def how_to_provide_package(name: str) -> str:
    """How to give a local copy of package ``name`` (the end of every missing-package message)."""
    source = _DRAKE_PACKAGE_SOURCES.get(name)
    example = f", e.g. a clone of {source}" if source else ""
    return (f"give a local copy of {name!r} (a folder holding its package.xml{example}): "
            f"`packages: {{{name}: FOLDER}}` "
            f"in the scenario (relative to its file), or FOLDER on {PACKAGE_PATH_ENV} or {ROS_PACKAGE_PATH_ENV}")


def _one_line(error: Exception) -> str:
    return " ".join(str(error).split())


def _download_failure(error: Exception) -> str:
    """Drake's download error in one line: the first URL tried, how many more, and the distinct reasons."""
    candidates = re.findall(r"Candidate (\S+) failed:\n(.+)", str(error))
    if not candidates:
        return _one_line(error)
    reasons = list(dict.fromkeys(reason.strip() for _, reason in candidates))
    more = f" and {len(candidates) - 1} mirror(s)" if len(candidates) > 1 else ""
    return f"from {candidates[0][0]}{more}: {'; '.join(reasons)}"


class _DropDrakeRecords(logging.Filter):
    """Drops Drake's log records (its "Downloading ..." line) while coop_drake looks up a remote package."""

    def filter(self, record):
        return False


def _drake_package_path(name: str) -> str:
    """The folder of Drake's package ``name`` (``drake_models``): Drake's ``PackageMap.GetPath``.

    For a remote package that is not in Drake's download cache, Drake downloads
    it (unless within :func:`no_package_download`). The result, a failure too,
    is kept for the process (:func:`forget_remote_package_lookups`).

    Raises:
        MissingPackageError: not in the cache and no download allowed, or the
            download failed: one message, saying how to provide the package.
    """
    download = _DOWNLOADS_ALLOWED.get()
    for allowed in (True, False):  # a folder found either way serves both
        found = _DRAKE_PACKAGE_LOOKUPS.get((name, allowed))
        if isinstance(found, str):
            return found
    found = _DRAKE_PACKAGE_LOOKUPS.get((name, download))
    if isinstance(found, MissingPackageError):
        raise found
    drake_logger = logging.getLogger("drake")
    quiet = _DropDrakeRecords()
    drake_logger.addFilter(quiet)
    try:
        if download:
            path = _default_package_map().GetPath(name)
        else:
            with _drake_network(NO_NETWORK):
                path = _default_package_map().GetPath(name)
    except (RuntimeError, MissingPackageError) as e:
        if download:
            what = f"Drake's download of it failed ({_download_failure(e)})"
        else:
            what = ("it is not in Drake's download cache (Drake downloads it, when online, on the first "
                    "`check` or `simulate` that needs it)")
        error = MissingPackageError(f"package {name!r} is not on this machine: {what}; {how_to_provide_package(name)}",
                                    package=name)
        _DRAKE_PACKAGE_LOOKUPS[(name, download)] = error
        raise error from None
    finally:
        drake_logger.removeFilter(quiet)
    _DRAKE_PACKAGE_LOOKUPS[(name, download)] = path
    return path


@contextlib.contextmanager
def _drake_network(allowed: str):
    """Sets Drake's ``DRAKE_ALLOW_NETWORK`` (read at each use) to ``allowed`` within it, restoring it after."""
    before = os.environ.get(DRAKE_ALLOW_NETWORK_ENV)
    os.environ[DRAKE_ALLOW_NETWORK_ENV] = allowed
    try:
        yield
    finally:
        if before is None:
            del os.environ[DRAKE_ALLOW_NETWORK_ENV]
        else:
            os.environ[DRAKE_ALLOW_NETWORK_ENV] = before


def _resolve_package_url(url: str, packages: typing.Mapping[str, str], referrer: str = "") -> str:
    """Absolute path of ``package://NAME/PATH``; MissingPackageError / FileNotFoundError if it does not resolve.

    A package in ``packages`` (a local copy) comes first; then Drake's own
    (:func:`drake_default_packages`; its remote ``drake_models`` from Drake's
    download cache, downloaded if need be). ``referrer``: the model file the URL
    is written in (named in the messages), if any.
    """
    name, _, rel = url[len(PACKAGE_URL_SCHEME):].partition("/")
    prefix = f"model file {referrer!r} refers to " if referrer else ""
    if not name:
        raise BadModelReference(f"{prefix}{url!r} names no package: a package URL is {PACKAGE_URL_SCHEME}NAME/PATH")
    if not rel:
        raise BadModelReference(f"{prefix}{url!r} names no file of package {name!r}: a package URL is "
                                f"{PACKAGE_URL_SCHEME}NAME/PATH")
    notes = "".join(f"; note: {problem}" for problem in package_path_problems())
    if name in packages:
        folder = packages[name]
    elif name in drake_default_packages():
        try:
            folder = _drake_package_path(name)
        except MissingPackageError as e:
            raise MissingPackageError(f"{prefix}{url!r}: {e}{notes}", package=name) from None
    else:
        listed = ", ".join(sorted(set(packages) | set(drake_default_packages())))
        raise MissingPackageError(
            f"{prefix}{url!r}: unknown package {name!r}; known packages: {listed}; "
            f"{how_to_provide_package(name)}{notes}",
            package=name,
        )
    path = Path(folder) / rel
    # The URL's path may not climb out of the package ('..', or '//' making it absolute); checked on the
    # path as written, so that a package's own symbolic links (colcon's --symlink-install) still resolve.
    written = Path(os.path.normpath(path))
    if not written.is_relative_to(Path(os.path.normpath(folder))):
        raise FileNotFoundError(
            f"{prefix}{url!r} does not resolve inside its package: it leads to {str(written)!r}, outside the "
            f"folder {folder!r} of package {name!r} (a package URL names a file of its package)"
        )
    if path.is_dir():
        raise BadModelReference(f"{prefix}{url!r} names the folder {str(path)!r} of package {name!r}, not a file")
    if not path.is_file():
        hint = ("; '%' escapes are not decoded: write the path as it is on disk" if "%" in rel else
                "; a backslash is not a path separator: use '/'" if "\\" in rel else "")
        raise FileNotFoundError(
            f"{prefix}{url!r} does not resolve: package {name!r} is the folder {folder!r}, and it has no file "
            f"{rel!r} (searched {str(path)!r}){hint}"
        )
    return str(path.resolve())


_XML_COMMENT = re.compile(r"<!--.*?-->", re.S)
_PACKAGE_URL_IN_FILE = re.compile(r"package://([^/\s\"'<>]+)/([^\s\"'<>]*)")


def check_package_references(path: str, packages: typing.Mapping[str, str]) -> None:
    """Checks that every ``package://`` URL written in a model file resolves (meshes, included models).

    Drake would otherwise fail deep inside the parser; this names the file and
    the URL first, and fetches a remote package of Drake's once (see
    :func:`_resolve_package_url`). URLs inside XML comments are not checked.

    Raises:
        MissingPackageError: a URL names an unknown package, or one that is not
            on this machine.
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
    """Registers ``packages`` (name -> folder, the local copies) in a Drake ``PackageMap``.

    A local copy takes precedence over what the map holds under its name, in
    particular over Drake's remote ``drake_models``: that entry is removed and the
    folder added (``Add`` refuses a second path, and Drake's own
    ``PopulateFrom...`` keep a remote entry and ignore a local folder found
    later). The other entries stay as Drake made them: without a local copy,
    ``drake_models`` stays remote and Drake downloads it on first use.
    """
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

    _default_package_map()  # a MissingPackageError where Drake cannot build the parser's map
    parser = Parser(plant)
    parser.SetAutoRenaming(auto_renaming)
    configure_package_map(parser.package_map(), packages)
    return parser
