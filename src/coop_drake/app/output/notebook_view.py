"""Helpers for the notebooks in ``notebooks/``: where they write, and the 3-D replay inline.

* :func:`notebook_output_folder` — the folder a notebook writes into: one it creates
  next to itself (``<notebook>_output/`` beside ``<notebook>.ipynb``, Jupyter's working
  folder), a temporary folder when it does not run from its own folder, or
  ``$COOP_DRAKE_NOTEBOOK_OUTPUT``.
* :func:`inline_replay` — a recorded Meshcat replay
  (:func:`coop_drake.app.replay.record_replay`, ``meshcat.StaticHtml()``) as an
  ``IPython.display.HTML`` iframe: the self-contained page in the iframe's ``srcdoc``,
  so the notebook shows the arms and the load in 3-D with no server running.
"""

from __future__ import annotations

import html
import os
import tempfile
from pathlib import Path

#: An environment variable naming the folder the notebooks write into (the tests set it).
OUTPUT_ENV = "COOP_DRAKE_NOTEBOOK_OUTPUT"


def notebook_output_folder(notebook: str) -> Path:
    """The (created) folder the notebook ``notebook`` (its file name, e.g.
    ``"quickstart.ipynb"``) writes into: ``$COOP_DRAKE_NOTEBOOK_OUTPUT`` if set, else
    ``<stem>_output`` next to the notebook when it runs from its own folder (Jupyter
    starts its kernel there), else a new temporary folder."""
    chosen = os.environ.get(OUTPUT_ENV)
    if chosen:
        folder = Path(chosen)
    elif Path(notebook).is_file():
        folder = Path(f"{Path(notebook).stem}_output")
    else:
        folder = Path(tempfile.mkdtemp(prefix=f"coop_drake_{Path(notebook).stem}_"))
    folder.mkdir(parents=True, exist_ok=True)
    return folder.resolve()


def inline_replay(replay, height: int = 480):
    """A Meshcat replay shown inline in a notebook.

    Args:
        replay: the replay's HTML text (``meshcat.StaticHtml()``) or the path of a
            replay file (``coop-drake simulate --html``).
        height: the view's height in pixels (its width is the notebook's).

    Returns:
        ``IPython.display.HTML`` holding a ``<div>`` with an ``<iframe srcdoc="…">`` of the page
        (HTML-escaped); display it, or leave it as a cell's last value.
    """
    from IPython.display import HTML

    text = replay if isinstance(replay, str) and replay.lstrip().startswith("<") else \
        Path(replay).read_text(encoding="utf-8")
    return HTML(f'<div class="coop-drake-replay"><iframe srcdoc="{html.escape(text, quote=True)}" width="100%" '
                f'height="{int(height)}" style="border: none" title="Meshcat replay"></iframe></div>')
