"""The package's folders are layers: a module imports only its own folder and the layers
below it, and the math layers import no pydrake (checked on the source, every import
statement, including those inside functions)."""

from __future__ import annotations

import ast
import pathlib

import pytest

import coop_drake

SRC = pathlib.Path(coop_drake.__file__).resolve().parent

#: Bottom to top. A module may import its own layer's folder and any layer with a lower rank.
LAYERS = {
    "errors": 0,
    "numerics": 1,
    "geometry": 2,
    "dynamics": 3,
    "trajectories": 3,
    "law": 4,
    "config": 5,
    "plant": 6,
    "systems": 7,
    "app": 8,
}
MATH_LAYERS = ("numerics", "geometry", "dynamics", "trajectories", "law")


def _modules():
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC)
        if rel.parts == ("__init__.py",) or rel.parts[0] == "models":
            continue
        yield rel, path


def _layer(rel: pathlib.PurePath) -> str:
    return rel.parts[0][:-3] if len(rel.parts) == 1 else rel.parts[0]


def _imports(path: pathlib.Path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                raise AssertionError(f"{path}:{node.lineno}: relative import; use absolute coop_drake.… imports")
            yield node.lineno, node.module or ""


def test_every_module_belongs_to_a_layer():
    for rel, _ in _modules():
        assert _layer(rel) in LAYERS, f"{rel}: not in a layer folder ({sorted(LAYERS)})"


#: The longest a module of the package may be (issue 24: one job per module).
MAX_MODULE_LINES = 600


def test_no_module_is_longer_than_the_limit():
    long = {str(rel): n for rel, path in _modules()
            if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert not long, f"modules over {MAX_MODULE_LINES} lines (split them by job): {long}"


@pytest.mark.parametrize("rel", [rel for rel, _ in _modules()], ids=str)
def test_imports_go_down_only(rel):
    path = SRC / rel
    own = _layer(rel)
    for line, module in _imports(path):
        if module == "coop_drake":
            raise AssertionError(f"{rel}:{line}: imports the package root; import the defining module instead")
        if not module.startswith("coop_drake."):
            if own in MATH_LAYERS:
                assert not module.startswith("pydrake"), f"{rel}:{line}: math layer '{own}' imports {module}"
            continue
        target = module.split(".")[1]
        assert target in LAYERS, f"{rel}:{line}: imports {module}, which is in no layer"
        if target == own:
            continue
        assert LAYERS[target] < LAYERS[own], (
            f"{rel}:{line}: layer '{own}' (rank {LAYERS[own]}) imports {module} "
            f"(layer '{target}', rank {LAYERS[target]})"
        )


def test_public_api_resolves():
    for name in coop_drake.__all__:
        assert getattr(coop_drake, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        coop_drake.nope  # noqa: B018


def test_one_exception_hierarchy():
    """Every exception class the package defines derives from CoopDrakeError and lives in
    coop_drake.errors; the classes other modules use are those same objects."""
    import inspect

    from coop_drake import errors

    classes = [c for _, c in inspect.getmembers(errors, inspect.isclass) if c.__module__ == errors.__name__]
    assert {c.__name__ for c in classes} == set(errors.__all__)
    for c in classes:
        assert issubclass(c, errors.CoopDrakeError), c
    for rel, path in _modules():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef) and rel != pathlib.Path("errors.py"):
                bases = {ast.unparse(b) for b in node.bases}
                assert not any(b.endswith(("Error", "Exception")) for b in bases), (
                    f"{rel}:{node.lineno}: exception class {node.name} defined outside coop_drake/errors.py"
                )
    assert issubclass(errors.ConfigurationError, ValueError) and issubclass(errors.RunError, RuntimeError)
