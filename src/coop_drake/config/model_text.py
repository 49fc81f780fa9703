"""A model file's text, checked before Drake parses it: UTF-8 XML, and the URLs written in it.

Drake's parser reports an empty file, a binary one or a file in another encoding with
a line of its XML library (``XML_ERROR_EMPTY_DOCUMENT``, ``Unable to read file``);
:func:`check_model_text` names the file and what is wrong first. The URLs of the
meshes and included models inside a file (SDFormat's ``<uri>``, URDF's and MJCF's
``filename`` / ``file`` attributes) may be ``package://NAME/PATH`` (resolved as a
scenario's model references are, inside the package's folder: see
:func:`coop_drake.config.model_files.check_package_references`), ``model://NAME/PATH``
(SDFormat's name for the same, resolved the same way) or a file path; another scheme
(``http://``, ``https://``, ``file://``, ...) is refused, naming the file and the URL.
"""

from __future__ import annotations

import typing
import xml.etree.ElementTree as ET
from pathlib import Path

from coop_drake.config.model_files import _URL_SCHEME, PACKAGE_URL_SCHEME, BadModelReference, _resolve_package_url
from coop_drake.config.yaml_loading import not_utf8
from coop_drake.errors import MissingPackageError, ScenarioError

__all__ = ["XML_MODEL_SUFFIXES", "MAX_MODEL_FILE_BYTES", "check_model_text", "check_model_urls"]

#: The model formats that are XML (SDFormat, URDF, MuJoCo's MJCF).
XML_MODEL_SUFFIXES = (".sdf", ".urdf", ".xml")
#: The largest XML model file read (a model's meshes are files of their own; a file this large is
#: not a robot description, and Drake would read it whole into memory).
MAX_MODEL_FILE_BYTES = 64 * 2**20
#: SDFormat's scheme for a model in a package, resolved as ``package://``.
MODEL_URL_SCHEME = "model://"
#: The attributes of URDF and MJCF elements that hold a file's URL.
_URL_ATTRIBUTES = ("filename", "file")


def check_model_text(path: str, where: str) -> ET.Element | None:
    """Checks that an XML model file (.sdf, .urdf, .xml) is non-empty UTF-8 XML; returns its root
    element (None for the other formats, left to Drake).

    Raises:
        ScenarioError: ``where`` first, naming the file: empty, larger than
            :data:`MAX_MODEL_FILE_BYTES`, not UTF-8 (the byte and its offset), not XML (the line
            and column), or unreadable.
    """
    if Path(path).suffix.lower() not in XML_MODEL_SUFFIXES:
        return None
    try:
        size = Path(path).stat().st_size
        if size > MAX_MODEL_FILE_BYTES:
            raise ScenarioError(f"{where}: model file {path!r} is {size} bytes, more than the {MAX_MODEL_FILE_BYTES} "
                                "bytes (64 MiB) a model file may have")
        data = Path(path).read_bytes()
    except OSError as e:
        raise ScenarioError(f"{where}: model file {path!r} cannot be read: {e.strerror or e}") from None
    if not data.strip():
        raise ScenarioError(f"{where}: model file {path!r} is empty")
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{where}: model file {path!r} is {not_utf8(e)}; "
                            "Drake reads model files as UTF-8") from None
    try:
        return ET.fromstring(data)
    except ET.ParseError as e:
        line, column = e.position
        raise ScenarioError(f"{where}: model file {path!r} is not valid XML at line {line}, column {column + 1}: "
                            f"{str(e).split(':')[0]}") from None


def _urls(root: ET.Element) -> list[str]:
    """The URLs written in a model: ``<uri>`` texts and the ``filename`` / ``file`` attributes."""
    found = []
    for element in root.iter():
        if element.tag == "uri" and element.text and element.text.strip():
            found.append(element.text.strip())
        found += [element.get(a, "").strip() for a in _URL_ATTRIBUTES if element.get(a, "").strip()]
    return found


def check_model_urls(path: str, root: ET.Element | None, packages: typing.Mapping[str, str]) -> None:
    """Checks the scheme of every URL written in a model file (see the module docstring).

    ``package://NAME/PATH`` and ``model://NAME/PATH`` are resolved (inside the package's folder;
    :func:`~coop_drake.config.model_files.check_package_references` scans the file's whole text
    for the ``package://`` URLs besides).

    Raises:
        BadModelReference: a URL of another scheme, or a package URL without a name or a
            path (a FileNotFoundError).
        MissingPackageError, FileNotFoundError: a package URL that does not resolve.
    """
    if root is None:
        return
    for url in sorted(set(_urls(root))):
        match = _URL_SCHEME.match(url)
        if match is None:
            continue
        if url.startswith(PACKAGE_URL_SCHEME):  # also one without a name or a path, which the text scan misses
            _resolve_package_url(url, packages, referrer=path)
            continue
        if url.startswith(MODEL_URL_SCHEME):
            as_package = PACKAGE_URL_SCHEME + url[len(MODEL_URL_SCHEME):]
            try:
                _resolve_package_url(as_package, packages, referrer=path)
            except MissingPackageError as e:
                raise MissingPackageError(str(e).replace(repr(as_package), repr(url)), package=e.package) from None
            except FileNotFoundError as e:
                raise type(e)(str(e).replace(repr(as_package), repr(url))) from None
            continue
        raise BadModelReference(
            f"model file {path!r} refers to {url!r}: the URL scheme '{match.group(1)}://' is not supported in a "
            f"model file; use {PACKAGE_URL_SCHEME}NAME/PATH, {MODEL_URL_SCHEME}NAME/PATH or a path relative to "
            "the file")
