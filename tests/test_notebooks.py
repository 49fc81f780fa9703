"""The notebooks in notebooks/ execute top to bottom (on a short horizon) so they cannot rot."""

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
NAMES = ["quickstart.ipynb", "paper_claims.ipynb", "ablations.ipynb"]
SHORT_HORIZON_S = {"quickstart.ipynb": "0.3", "paper_claims.ipynb": "0.3", "ablations.ipynb": "0.2"}


@pytest.mark.parametrize("name", NAMES)
def test_notebook_executes(name, tmp_path, monkeypatch):
    monkeypatch.setenv("COOP_DRAKE_NOTEBOOK_DURATION", SHORT_HORIZON_S[name])
    monkeypatch.setenv("COOP_DRAKE_NOTEBOOK_OUTPUT", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if "image/png" in o.get("data", {})]
    assert images, f"{name} displayed no figure"
    assert any(tmp_path.iterdir())
