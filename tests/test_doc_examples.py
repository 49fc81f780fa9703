"""Every example of README.md and docs/*.md runs (issue 23).

The examples are the fenced blocks of the Markdown files:

* every ```python block runs, each in a fresh namespace, all of them in one Python
  subprocess (one import of drake and one warm kernel cache for all), with the working
  directory a temporary folder;
* a ```bash block runs when the line before it is ``<!-- example: run -->``: the whole
  block in ``bash -euo pipefail``, in a temporary folder holding a link to the
  repository's ``examples/``, with this interpreter's ``bin/`` (``coop-drake``) first on
  the PATH; it must exit 0;
* ``<!-- example: scenario -->`` before a ```yaml block: a whole scenario file, loaded
  with ``load_scenario``; ``<!-- example: scenario-section -->``: top-level sections
  put into ``two_iiwa_box.yaml`` and loaded; ``<!-- example: defaults -->``: the block
  that says what every controller and trajectory key defaults to, compared with the
  code's defaults; ``<!-- example: sweep-spec -->``: a sweep spec, loaded with
  ``load_spec`` (its trials' points counted, not run);
* ``slow`` in the marker (``<!-- example: slow -->`` before a python block,
  ``<!-- example: run slow -->`` before a bash block) moves a long example into the
  slow test (``pytest -m slow``).

Besides, every relative link of README.md points at a file of the repository and, with
``#anchor``, at a heading of that file (the Sphinx build checks the links of docs/).
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
DOC_FILES = [REPO / "README.md"] + sorted((REPO / "docs").glob("*.md"))
_FENCE = re.compile(r"^(?P<indent>[ \t]*)```(?P<lang>[\w{}-]*)")
_MARKER = re.compile(r"^\s*<!--\s*example:\s*(?P<kind>[\w -]+?)\s*-->\s*$")


@dataclasses.dataclass(frozen=True)
class Example:
    path: Path
    line: int  # of the opening fence, 1-based
    lang: str
    marker: str  # the words of the <!-- example: ... --> line before the fence, or ""
    code: str

    @property
    def id(self) -> str:
        return f"{self.path.relative_to(REPO)}:{self.line}"

    @property
    def slow(self) -> bool:
        return "slow" in self.marker.split()


def fenced_blocks(path: Path) -> list[Example]:
    """The fenced code blocks of a Markdown file, with the example marker before each."""
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks, i = [], 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start, indent = i, m.group("indent")
        j = i + 1
        while j < len(lines) and not lines[j].strip().startswith("```"):
            j += 1
        if j == len(lines):
            raise AssertionError(f"{path.relative_to(REPO)}:{start + 1}: a code fence that is never closed")
        code = textwrap.dedent("\n".join(line[len(indent):] if line.startswith(indent) else line
                                         for line in lines[start + 1:j]))
        previous = next((lines[k] for k in range(start - 1, -1, -1) if lines[k].strip()), "")
        marker = _MARKER.match(previous)
        blocks.append(Example(path, start + 1, m.group("lang"), marker.group("kind") if marker else "", code))
        i = j + 1
    return blocks


ALL_BLOCKS = [b for path in DOC_FILES for b in fenced_blocks(path)]
PYTHON = [b for b in ALL_BLOCKS if b.lang == "python"]
SHELL = [b for b in ALL_BLOCKS if b.lang == "bash" and "run" in b.marker.split()]
YAML = [b for b in ALL_BLOCKS if b.lang == "yaml" and b.marker]
KNOWN_MARKERS = {"run", "slow", "scenario", "scenario-section", "defaults", "sweep-spec"}


def test_the_examples_are_found_and_their_markers_known():
    for b in ALL_BLOCKS:
        assert set(b.marker.split()) <= KNOWN_MARKERS, f"{b.id}: unknown example marker {b.marker!r}"
        if b.marker:
            assert b.lang in ("python", "bash", "yaml"), f"{b.id}: an example marker on a ```{b.lang} block"
    assert any(b.path.name == "README.md" for b in PYTHON), "README.md's API example"
    assert {b.marker for b in YAML} == {"scenario", "scenario-section", "defaults", "sweep-spec"}


_RUNNER = r"""
import json, sys, traceback
examples = json.load(open(sys.argv[1]))
results = {}
for example in examples:
    try:
        exec(compile(example["code"], example["id"], "exec"), {"__name__": "__main__"})
        results[example["id"]] = None
    except BaseException:
        results[example["id"]] = traceback.format_exc()
json.dump(results, open(sys.argv[2], "w"))
"""


def _environment() -> dict:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("MPLBACKEND", "Agg")
    return env


def _run_python(examples: list[Example], folder: Path) -> dict:
    """Runs the blocks one after another in one subprocess; {id: None or the traceback}."""
    (folder / "examples.json").write_text(json.dumps([{"id": b.id, "code": b.code} for b in examples]))
    (folder / "runner.py").write_text(_RUNNER)
    done = subprocess.run([sys.executable, "runner.py", "examples.json", "results.json"], cwd=folder,
                          env=_environment(), capture_output=True, text=True, timeout=900)
    assert (folder / "results.json").exists(), f"the examples' runner failed:\n{done.stdout}\n{done.stderr}"
    return json.loads((folder / "results.json").read_text())


@pytest.fixture(scope="module")
def python_results(tmp_path_factory):
    return _run_python([b for b in PYTHON if not b.slow], tmp_path_factory.mktemp("python_examples"))


@pytest.mark.parametrize("example", [b for b in PYTHON if not b.slow], ids=lambda b: b.id)
def test_python_example_runs(example, python_results):
    assert python_results[example.id] is None, f"{example.id}:\n{python_results[example.id]}"


def _run_shell(example: Example, folder: Path) -> None:
    (folder / "examples").symlink_to(REPO / "examples")
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", example.code], cwd=folder, env=_environment(),
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, (f"{example.id}: exit {done.returncode}\n{example.code}\n"
                                  f"stdout:\n{done.stdout[-3000:]}\nstderr:\n{done.stderr[-3000:]}")


@pytest.mark.parametrize("example", [b for b in SHELL if not b.slow], ids=lambda b: b.id)
def test_shell_example_runs(example, tmp_path):
    _run_shell(example, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("example", [b for b in PYTHON + SHELL if b.slow] or [None],
                         ids=lambda b: b.id if b else "none")
def test_slow_example_runs(example, tmp_path):
    if example is None:
        pytest.skip("no example is marked slow")
    if example.lang == "python":
        result = _run_python([example], tmp_path)[example.id]
        assert result is None, f"{example.id}:\n{result}"
    else:
        _run_shell(example, tmp_path)


def _yaml_blocks(marker: str) -> list[Example]:
    return [b for b in YAML if b.marker == marker]


@pytest.mark.parametrize("example", _yaml_blocks("scenario"), ids=lambda b: b.id)
def test_scenario_example_loads(example, tmp_path):
    from coop_drake import load_scenario

    path = tmp_path / "example.yaml"
    path.write_text(example.code)
    scenario = load_scenario(path)
    assert scenario.num_arms == len(yaml.safe_load(example.code)["arms"])


@pytest.mark.parametrize("example", _yaml_blocks("scenario-section"), ids=lambda b: b.id)
def test_scenario_section_example_loads(example, tmp_path):
    from coop_drake import load_scenario

    base = yaml.safe_load((REPO / "models" / "scenarios" / "two_iiwa_box.yaml").read_text())
    section = yaml.safe_load(example.code)
    path = tmp_path / "with_section.yaml"
    path.write_text(yaml.safe_dump({**base, **section}))
    scenario = load_scenario(path)
    for key in section:
        assert getattr(scenario, key) is not None, f"{example.id}: section {key!r} was not read"


@pytest.mark.parametrize("example", _yaml_blocks("sweep-spec"), ids=lambda b: b.id)
def test_sweep_spec_example_loads(example, tmp_path):
    from coop_drake.app.sweeps.spec import load_spec

    path = tmp_path / "spec.yaml"
    path.write_text(example.code)
    spec = load_spec(path)
    data = yaml.safe_load(example.code)
    sizes = [len(a) if isinstance(a, list) else len(a["values"]) if "values" in a else a["num"]
             for a in data["axes"].values()]
    assert len(spec.points()) == int(np.prod(sizes)), f"{example.id}: the product of the axes"
    assert spec.tune is not None and spec.timeout_s == data["timeout_s"]


def _same(shown, default) -> bool:
    if isinstance(default, dict):
        return isinstance(shown, dict) and all(k in default and _same(v, default[k]) for k, v in shown.items())
    if isinstance(default, (list, tuple)):
        return isinstance(shown, list) and len(shown) == len(default) and all(map(_same, shown, default))
    if isinstance(default, bool) or isinstance(shown, bool):
        return shown is default
    return shown == default


def test_the_documented_defaults_are_the_codes():
    """The scenario reference's block of defaults: every controller key is shown, and every
    value shown (controller, trajectory, duration) is the code's default."""
    from coop_drake.config.controller_config import ControllerConfig
    from coop_drake.config.scenario import Scenario
    from coop_drake.config.trajectory_config import TrajectoryConfig

    (example,) = _yaml_blocks("defaults")
    shown = yaml.safe_load(example.code)
    controller = dataclasses.asdict(ControllerConfig())
    assert set(shown["controller"]) == set(controller), f"{example.id}: the controller keys shown"
    for key, value in shown["controller"].items():
        assert _same(value, controller[key]), (
            f"{example.id}: controller.{key}: shown {value!r}, default {controller[key]!r}"
        )
    trajectory = dataclasses.asdict(TrajectoryConfig())
    for key, value in shown["trajectory"].items():
        assert _same(value, trajectory[key]), (
            f"{example.id}: trajectory.{key}: shown {value!r}, default {trajectory[key]!r}"
        )
    assert shown["duration"] == Scenario.__dataclass_fields__["duration"].default


def _github_anchor(heading: str) -> str:
    """The anchor GitHub (and myst's heading anchors) gives a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", path.read_text(encoding="utf-8"), flags=re.S)
    return {_github_anchor(m.group(1)) for m in re.finditer(r"^#{1,6} (.+)$", text, re.M)}


def test_readme_links_resolve():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    assert links, "README.md links into docs/"
    for link in links:
        if re.match(r"\w+://", link):
            continue
        target, _, anchor = link.partition("#")
        path = REPO / target if target else REPO / "README.md"
        assert path.exists(), f"README.md links to {link}: no such file"
        if anchor:
            assert anchor in _anchors(path), f"README.md links to {link}: no such heading in {target}"
