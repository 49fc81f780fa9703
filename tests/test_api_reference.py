"""The API reference (docs/build_api_reference.py, pdoc) builds from the docstrings without
warnings and documents the public API (issue 17). pdoc is in the test extra."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

pytest.importorskip("pdoc", reason="the API reference is built with pdoc (pip install -e '.[test]')")

BUILDER = Path(__file__).resolve().parents[1] / "docs" / "build_api_reference.py"


def test_api_reference_builds_without_warnings(tmp_path):
    build = runpy.run_path(str(BUILDER))["build_api_reference"]
    result = build(tmp_path)
    assert result["warnings"] == []
    assert result["generated_class_notices"] <= 40  # only the law's make_dataclass records
    assert result["pages"] > 60
    index = (tmp_path / "coop_drake.html").read_text(encoding="utf-8")
    import coop_drake

    for name in ("load_log", "SimulationLog", "run_simulation", "write_plots"):
        assert name in coop_drake.__all__ and name in index
    plots = (tmp_path / "coop_drake" / "app" / "output" / "figures.html").read_text(encoding="utf-8")
    for function in ("tracking_error_figure", "parameter_error_figure", "internal_wrench_figure",
                     "joint_torque_figure"):
        assert f'id="{function}"' in plots
    assert ":func:`" not in plots  # the reST roles became links
