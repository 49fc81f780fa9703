"""3-D replay of a run with Drake's Meshcat: live on localhost and/or as a self-contained HTML file.

:func:`record_replay` builds the closed loop with a ``MeshcatVisualizer``
(``build_simulation(..., meshcat=meshcat)``), records the run into Meshcat's
animation (``StartRecording`` / ``StopRecording`` / ``PublishRecording``) and
writes ``meshcat.StaticHtml()``, which inlines the viewer's JavaScript and the
recorded scene: the file opens offline (:func:`html_is_self_contained` checks
that no script is loaded over http(s)).
"""

from __future__ import annotations

import re

from coop_drake.app.output import atomic_write_text, check_output_file

_REMOTE_SCRIPT = re.compile(r"<script[^>]*\bsrc\s*=\s*['\"]?\s*(https?:)?//", re.IGNORECASE)


def html_is_self_contained(html: str) -> bool:
    """True if no ``<script src=...>`` points to an http(s) or protocol-relative URL."""
    return _REMOTE_SCRIPT.search(html) is None


def record_replay(scenario, *, duration: float | None = None, html=None, live: bool = False, progress=None,
                  meshcat=None, before_run=None, **run_kwargs):
    """Runs a scenario with Meshcat and optionally writes the HTML replay.

    Args:
        scenario: a :class:`coop_drake.config.scenario.Scenario`.
        duration: simulated time (s), default the scenario's.
        html: path of the HTML replay to write (None: none).
        live: keep the Meshcat server's URL printed for a live view (the server
            lives as long as the returned Meshcat object).
        progress: forwarded to :func:`coop_drake.app.simulation.run_simulation`.
        meshcat: an existing ``pydrake.geometry.Meshcat`` (default: a new one on localhost).
        before_run: ``before_run(sim)`` called with the built simulation before it runs
            (e.g. the command line's free-space check).
        **run_kwargs: forwarded to :func:`coop_drake.app.simulation.run_simulation`.

    Returns:
        ``(log, meshcat)``.

    Raises:
        RuntimeError: the written HTML would load a script from the network.
        OutputError: the HTML file could not be written (it is written atomically:
            a previous file stays intact).
    """
    from pydrake.geometry import Meshcat

    from coop_drake.app.simulation import build_simulation, run_simulation

    if meshcat is None:
        meshcat = Meshcat()
    if live:
        print(f"Meshcat live view: {meshcat.web_url()}")
    sim = build_simulation(scenario, meshcat=meshcat)
    if before_run is not None:
        before_run(sim)
    simulator = sim.create_simulator()
    meshcat.StartRecording()
    log = run_simulation(sim, duration, progress=progress, simulator=simulator, **run_kwargs)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    if html is not None:
        text = meshcat.StaticHtml()
        if not html_is_self_contained(text):
            raise RuntimeError("Meshcat's StaticHtml loads a script over the network; refusing to write it")
        path = check_output_file(html, "HTML replay")
        atomic_write_text(path, text)
    return log, meshcat


_DATA_URI = re.compile(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)")
_PATH = re.compile(rb"/drake/[\x21-\x7e]+")


def replay_commands(html: str) -> list[bytes]:
    """The msgpack Meshcat commands embedded in a StaticHtml replay (base64 data URIs), decoded."""
    import base64

    return [base64.b64decode(m.group(1)) for m in _DATA_URI.finditer(html)]


def replay_scene_paths(html: str) -> set[str]:
    """The scene-tree paths (``/drake/...``) that the replay's commands set objects or transforms on."""
    out = set()
    for cmd in replay_commands(html):
        out.update(p.decode("ascii", "replace") for p in _PATH.findall(cmd))
    return out
