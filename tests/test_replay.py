"""The 3-D Meshcat replay of ``coop-drake simulate --html``."""

from coop_drake.app.cli import main
from coop_drake.app.replay import html_is_self_contained, replay_commands, replay_scene_paths


def test_simulate_writes_a_self_contained_html_replay(tmp_path):
    html = tmp_path / "replay.html"
    assert main(["simulate", "--duration", "0.2", "--quiet", "--output", str(tmp_path / "out"), "--html",
                 str(html)]) == 0
    text = html.read_text(encoding="utf-8")
    assert html_is_self_contained(text)
    paths = replay_scene_paths(text)
    for arm in ("left", "right"):
        assert any(p.startswith(f"/drake/visualizer/{arm}/iiwa_link_7") for p in paths), arm
    assert any(p.startswith("/drake/visualizer/box_load/load") for p in paths)
    assert any(b"set_animation" in c for c in replay_commands(text))
    assert (tmp_path / "out" / "summary.json").exists()


def test_remote_script_detection():
    assert not html_is_self_contained('<script src="https://cdn.example/x.js"></script>')
    assert not html_is_self_contained("<script type='module' src='//cdn.example/x.js'>")
    assert html_is_self_contained('<script>var a = "https://not-a-src";</script>')
