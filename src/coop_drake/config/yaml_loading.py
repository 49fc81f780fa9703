"""Reading a scenario's YAML: a loader that refuses repeated keys, and the type checks of the schema walk.

:func:`load_yaml_unique_keys` parses the text (PyYAML's safe loader, local tags such as
``!Rpy`` kept with their mapping); the helpers below turn a value that Drake's
``yaml_load_typed`` would not convert into a message naming the key, what it must be
and what it is; :func:`check_keys` walks a file's data against its dataclass schema with
them (:func:`coop_drake.config.scenario.scenario_from_yaml` calls it).
"""

import dataclasses
import difflib
import typing
from types import UnionType

import yaml

from coop_drake.errors import ScenarioError


def field_types(cls) -> dict[str, typing.Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def type_name(value) -> str:
    return {dict: "a mapping", list: "a list", str: "a string", bool: "a boolean", int: "an integer",
            float: "a number", type(None): "empty (null)"}.get(type(value), type(value).__name__)


def wrong_type(source: str, where: str, expected: str, value) -> ScenarioError:
    shown = repr(value) if len(repr(value)) <= 60 else repr(value)[:57] + "..."
    return ScenarioError(f"{source}: {where or 'the top level'} must be {expected}, got {shown} ({type_name(value)})")


def check_scalar(data, schema, where: str, source: str) -> None:
    """Rejects a value that Drake's loader would not convert to ``schema``, with a readable message."""
    if schema is float:
        if isinstance(data, bool) or isinstance(data, (list, dict)) or data is None:
            raise wrong_type(source, where, "a number", data)
        if isinstance(data, str):  # YAML 1.1 reads 1e-3 as a string; Drake converts it
            try:
                float(data)
            except ValueError:
                raise wrong_type(source, where, "a number", data) from None
    elif schema is int:
        ok = isinstance(data, int) and not isinstance(data, bool)
        if isinstance(data, str):
            try:
                int(data)
                ok = True
            except ValueError:
                ok = False
        if not ok:
            raise wrong_type(source, where, "an integer", data)
    elif schema is str:
        if isinstance(data, (list, dict)) or data is None:
            raise wrong_type(source, where, "a string", data)


def tagged_choice(data, choices, where: str, source: str):
    """The dataclass of ``choices`` that the YAML tag of ``data`` names (``!Rpy`` -> ``Rpy``)."""
    tag = getattr(data, "yaml_tag", None)
    names = {f"!{c.__name__}": c for c in choices}
    if tag in names:
        return names[tag]
    got = f"the tag {tag}" if tag else "no tag"
    raise ScenarioError(f"{source}: {where} needs one of the tags {', '.join(names)} (Drake's schema.Rotation), "
                        f"e.g. {where.rsplit('.', 1)[-1]}: !Rpy {{deg: [0, 0, 90]}}; got {got}")


class _TaggedMapping(dict):
    """A YAML mapping written with a local tag (``!Rpy {deg: [...]}``): the dict and its ``yaml_tag``."""

    yaml_tag: str | None = None


#: PyYAML's safe loader, on libyaml's C parser where PyYAML was built with it (the wheels
#: on PyPI are): some ten times faster than the pure-Python parser (measured: a 0.9 MB
#: spec, 6.3 s pure Python on the loaded 2-core machine), so that a file at
#: :data:`MAX_YAML_BYTES` is read within seconds.
SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _UniqueKeyLoader(SAFE_LOADER):  # type: ignore[valid-type,misc]
    """PyYAML's SafeLoader, except that a mapping with a repeated key is an error.

    SafeLoader silently keeps the last value of a repeated key (and so would
    Drake's ``yaml_load_typed``). Keys brought in by a merge (``<<: *anchor``) may
    be overridden as YAML intends; only keys written twice in one mapping fail, with
    a ScenarioError naming the key and both lines (the caller adds the file).
    """

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    hash(key)
                except TypeError:  # an unhashable key: SafeLoader reports it
                    continue
                line = key_node.start_mark.line + 1
                if key in seen:
                    raise ScenarioError(
                        f"line {line}: duplicate key {key!r} (first given on line {seen[key]}); each key may appear "
                        "only once in a mapping (YAML would silently keep the last value)"
                    )
                seen[key] = line
        return super().construct_mapping(node, deep=deep)

    def construct_tagged(self, tag_suffix: str, node):
        """A node with a local tag (``!Rpy``): a mapping kept with its tag (checked by the schema walk)."""
        if isinstance(node, yaml.MappingNode):
            data = _TaggedMapping(self.construct_mapping(node, deep=True))
        elif isinstance(node, yaml.ScalarNode) and node.value == "":  # ``!Identity`` alone
            data = _TaggedMapping()
        else:
            raise ScenarioError(f"line {node.start_mark.line + 1}: the tag !{tag_suffix} must be followed by a "
                                "mapping, e.g. !Rpy {deg: [0, 0, 90]}")
        data.yaml_tag = f"!{tag_suffix}"
        return data


_UniqueKeyLoader.add_multi_constructor("!", _UniqueKeyLoader.construct_tagged)


#: The largest YAML file the project reads, in bytes: a shipped scenario is 1–4 kB, the
#: largest shipped sweep spec 2 kB; 1 MiB holds tens of thousands of values and is read in
#: about 2 s on the loaded 2-core machine (measured: 0.9 MB, 30,000 keys, 1.7 s with libyaml),
#: well within the 10 s a command has to answer.
MAX_YAML_BYTES = 1024 * 1024
#: The deepest nesting of mappings and lists: a scenario nests 5 levels (controller.robust.
#: projection.bounds[i]), a sweep spec 4; beyond 64 PyYAML's composer and the schema walk
#: would recurse towards Python's limit.
MAX_YAML_DEPTH = 64
#: The most nodes the text may stand for once its aliases (``*anchor``) are expanded: a
#: scenario is some 300 nodes; an alias bomb (each level nine aliases of the last) reaches
#: 10^9 in 30 lines and would exhaust memory while PyYAML builds it.
MAX_YAML_NODES = 1_000_000


def invalid_yaml(source: str, error: yaml.YAMLError) -> ScenarioError:
    """PyYAML's error as one line: where (line, column) and what, after ``source``."""
    mark = getattr(error, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    what = " ".join(p for p in (getattr(error, "context", None), getattr(error, "problem", None)) if p)
    return ScenarioError(f"{source}: not valid YAML{where}: {what or str(error).splitlines()[0]}")


def check_yaml_limits(text: str, source: str) -> None:
    """Refuses YAML text beyond the limits above, before any of it is built.

    Reads the text's event stream (PyYAML's parser keeps its own stack, so a deep text
    does not recurse): the nesting depth, and the node count with every alias expanded
    (an anchor's count is known when its node ends, an alias adds it).

    Raises:
        ScenarioError: the text is too large, too deep or expands to too many nodes, after ``source``.
    """
    if len(text) > MAX_YAML_BYTES:
        raise ScenarioError(f"{source}: {len(text)} characters, more than the {MAX_YAML_BYTES} a YAML file "
                            "read by coop_drake may have")
    counts: list[list] = []  # per open collection: [nodes so far, its anchor]
    anchored: dict[str, int] = {}
    total = 0
    try:
        for event in yaml.parse(text, Loader=SAFE_LOADER):
            if isinstance(event, yaml.CollectionStartEvent):
                counts.append([1, event.anchor])
                if len(counts) > MAX_YAML_DEPTH:
                    line = event.start_mark.line + 1
                    raise ScenarioError(f"{source}: line {line}: nested more than {MAX_YAML_DEPTH} levels deep "
                                        "(mappings and lists inside each other)")
                continue
            if isinstance(event, yaml.CollectionEndEvent):
                nodes, anchor = counts.pop()
            elif isinstance(event, yaml.ScalarEvent):
                nodes, anchor = 1, event.anchor
            elif isinstance(event, yaml.AliasEvent):
                nodes, anchor = anchored.get(event.anchor, 1), None
            else:
                continue
            if anchor is not None:
                anchored[anchor] = nodes
            if counts:
                counts[-1][0] += nodes
            else:
                total += nodes
            if total + sum(c[0] for c in counts) > MAX_YAML_NODES:
                line = event.start_mark.line + 1
                raise ScenarioError(f"{source}: line {line}: its aliases (*name) expand to more than "
                                    f"{MAX_YAML_NODES} values; a file read by coop_drake may not")
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        if "maximum nesting depth" in str(getattr(e, "problem", "")) and mark is not None:
            # libyaml's own limit (1000 levels), met while its scanner reads ahead of our count
            raise ScenarioError(f"{source}: line {mark.line + 1}: nested more than {MAX_YAML_DEPTH} levels deep "
                                "(mappings and lists inside each other)") from None
        raise invalid_yaml(source, e) from None


def not_utf8(err: UnicodeDecodeError) -> str:
    """A failed UTF-8 decode in words, with the byte and its offset: ``not UTF-8 text (byte 0x9f at offset 3)``."""
    return f"not UTF-8 text (byte 0x{err.object[err.start]:02x} at offset {err.start})"


def read_yaml_text(path, what: str = "file") -> str:
    """The UTF-8 text of a YAML file, refused by name when it is too large or not UTF-8.

    Raises:
        FileNotFoundError: ``path`` does not exist, or is a folder (said so).
        ScenarioError: more than :data:`MAX_YAML_BYTES` bytes, or not UTF-8 (the byte and its offset named).
    """
    import os

    if os.path.isdir(path):
        raise FileNotFoundError(f"{what} {str(path)!r} is a folder, not a file")
    try:
        size = os.path.getsize(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} not found: {str(path)!r}") from None
    if size > MAX_YAML_BYTES:
        raise ScenarioError(f"{path}: {size} bytes, more than the {MAX_YAML_BYTES} a YAML file read by "
                            "coop_drake may have")
    with open(path, "rb") as f:
        data = f.read(MAX_YAML_BYTES + 1)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: {not_utf8(e)}: a {what} is YAML written in UTF-8") from None


def load_yaml_unique_keys(text: str, source: str):
    """Parses YAML text (PyYAML's safe loader) refusing a key given twice in one mapping,
    and text beyond the size, depth and alias limits (:func:`check_yaml_limits`).

    Raises:
        ScenarioError: a duplicate key (both lines named), invalid YAML or a limit passed, after ``source``.
    """
    check_yaml_limits(text, source)
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)
    except ScenarioError as e:  # a duplicate key
        raise ScenarioError(f"{source}: {e}") from None
    except yaml.YAMLError as e:
        raise invalid_yaml(source, e) from None


#: A dataclass's own rule for its mapping in a file: ``rule(data, where, source)`` raises.
MappingRule = typing.Callable[[dict, str, str], None]


def check_keys(data, schema, where: str, source: str, *,
               mapping_rules: typing.Mapping[typing.Any, MappingRule] | None = None) -> None:
    """Walks raw YAML data against a dataclass schema; rejects unknown keys (naming the closest
    field) and wrong types, with ``where`` the key path and ``source`` the file.

    ``mapping_rules`` maps a dataclass to its own rule, called on each mapping of that
    dataclass before its keys are checked (e.g. the scenario's: a pose in one form only)."""
    # Optional[X] or X | None, or a tagged choice of dataclasses (both spellings of a union)
    if typing.get_origin(schema) in (typing.Union, UnionType):
        args = [a for a in typing.get_args(schema) if a is not type(None)]
        if data is None:
            return
        schema = args[0] if len(args) == 1 else tagged_choice(data, args, where, source)
    if dataclasses.is_dataclass(schema):
        if data is None:
            return
        if not isinstance(data, dict):
            raise wrong_type(source, where, "a mapping (key: value)", data)
        rule = None if mapping_rules is None else mapping_rules.get(schema)
        if rule is not None:
            rule(data, where, source)
        types = field_types(schema)
        for key, value in data.items():
            if key not in types:
                close = difflib.get_close_matches(str(key), list(types), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                known = ", ".join(types)
                raise ScenarioError(
                    f"{source}: unknown key {key!r} in {where or 'the top level'}{hint}; known keys: {known}"
                )
            check_keys(value, types[key], f"{where}.{key}" if where else str(key), source, mapping_rules=mapping_rules)
    elif typing.get_origin(schema) is dict:
        key_type, value_type = typing.get_args(schema)
        if not isinstance(data, dict):
            raise wrong_type(source, where, "a mapping (key: value)", data)
        for key, value in data.items():
            check_scalar(key, key_type, f"{where} key {key!r}", source)
            check_keys(value, value_type, f"{where}.{key}", source, mapping_rules=mapping_rules)
    elif typing.get_origin(schema) is list:
        (item,) = typing.get_args(schema)
        if not isinstance(data, list):
            inner = {float: "numbers", int: "integers", str: "strings"}.get(item, "entries")
            raise wrong_type(source, where, f"a list of {inner}", data)
        for i, value in enumerate(data):
            check_keys(value, item, f"{where}[{i}]", source, mapping_rules=mapping_rules)
    else:
        check_scalar(data, schema, where, source)
