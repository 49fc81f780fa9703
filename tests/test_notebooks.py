"""The notebooks in notebooks/ execute top to bottom (on a short horizon) so they cannot rot."""

import base64
import shutil
import struct
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
NAMES = ["quickstart.ipynb", "paper_claims.ipynb", "ablations.ipynb"]
SHORT_HORIZON_S = {"quickstart.ipynb": "0.3", "paper_claims.ipynb": "0.3", "ablations.ipynb": "0.2"}


@pytest.mark.parametrize("name", NAMES)
def test_notebook_executes(name, tmp_path, monkeypatch):
    """Each notebook runs from its own folder (as Jupyter starts it: a copy in a temporary
    folder) with its inline backend (no MPLBACKEND forced), shows its figures inline and
    writes only into ``<stem>_output/`` next to itself."""
    monkeypatch.setenv("COOP_DRAKE_NOTEBOOK_DURATION", SHORT_HORIZON_S[name])
    monkeypatch.delenv("COOP_DRAKE_NOTEBOOK_OUTPUT", raising=False)
    monkeypatch.delenv("MPLBACKEND", raising=False)
    shutil.copy(NOTEBOOKS / name, tmp_path / name)
    nb = nbformat.read(tmp_path / name, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs",
                                                                          []) if o.get("output_type") == "error"]
    assert not errors
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs",
                                                                          []) if "image/png" in o.get("data", {})]
    assert images, f"{name} displayed no figure"
    output = tmp_path / f"{Path(name).stem}_output"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([name, output.name])  # nothing else written
    assert any(output.iterdir())
    if name == "quickstart.ipynb":  # the standard figures inline, at a readable size, and the 3-D replay
        sizes = [_png_size(o["data"]["image/png"]) for o in images]
        assert len(images) >= 4 and all(w >= 800 for w, _ in sizes), sizes
        html = [o["data"]["text/html"] for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
                if "text/html" in o.get("data", {}) and "Meshcat replay" in o["data"]["text/html"]]
        assert html and "srcdoc=" in html[0]
        assert {"tracking_error.png", "joint_torques.png", "log.npz", "log.csv", "replay.html"} <= {
            p.name for p in output.iterdir()}


def _png_size(data: str) -> tuple[int, int]:
    """(width, height) in pixels of a base64 PNG (its IHDR chunk)."""
    raw = base64.b64decode(data)
    return struct.unpack(">II", raw[16:24])
