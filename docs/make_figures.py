"""Regenerates the README's example figures in docs/figures/.

    python docs/make_figures.py            # ~2 min

* ``docs/figures/run/``: the four standard figures of ``coop-drake simulate``
  (tracking errors, parameter errors, internal forces and moments, joint torques) of
  a full run of ``three_iiwa_plate`` (6 s), redrawn from its saved log with
  ``coop-drake plot`` (the run itself goes into a temporary folder).
* ``docs/figures/notebooks/``: the figures the quickstart notebook shows inline,
  taken from its executed outputs (the notebook run from a temporary copy, full
  horizon). They stand in for screenshots: no headless browser is installed here
  to capture the notebook page itself, and its Meshcat view (an iframe) is not
  rendered.
"""

from __future__ import annotations

import base64
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

DOCS = Path(__file__).resolve().parent
REPO = DOCS.parent
CLI = [sys.executable, "-m", "coop_drake.app.cli"]


def run_figures(scenario: str = "three_iiwa_plate") -> list[Path]:
    """Simulates ``scenario`` into a temporary folder and redraws its figures into docs/figures/run/."""
    target = DOCS / "figures" / "run"
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([*CLI, "simulate", scenario, "--quiet", "--output", tmp], check=True)
        subprocess.run([*CLI, "plot", tmp, "--output", str(target)], check=True)
    return sorted(target.glob("*.png"))


def notebook_figures(name: str = "quickstart.ipynb") -> list[Path]:
    """Executes a notebook from a temporary copy; writes its inline PNG outputs to docs/figures/notebooks/."""
    import nbformat
    from nbclient import NotebookClient

    target = DOCS / "figures" / "notebooks"
    target.mkdir(parents=True, exist_ok=True)
    stem = Path(name).stem
    for old in target.glob(f"{stem}_*.png"):
        old.unlink()
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copy(REPO / "notebooks" / name, Path(tmp) / name)
        nb = nbformat.read(Path(tmp) / name, as_version=4)
        NotebookClient(nb, timeout=1200, kernel_name="python3", resources={"metadata": {"path": tmp}}).execute()
    written = []
    for output in (o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])):
        data = output.get("data", {}).get("image/png")
        if data:
            written.append(target / f"{stem}_{len(written) + 1}.png")
            written[-1].write_bytes(base64.b64decode(data))
    return written


if __name__ == "__main__":
    for path in run_figures() + notebook_figures():
        print(f"{path.relative_to(REPO)}: {path.stat().st_size // 1024} KB")
