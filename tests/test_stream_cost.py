"""A streamed run's status is rewritten atomically after every chunk without an fsync
(an fsync per chunk cost ~10 % of a run); the files are fsync'ed once, when the log is
closed, so the number of fsyncs does not grow with the run's length. The status a running
stream shows is still complete and current (read back while the run goes)."""

from __future__ import annotations

import json
import os

import pytest

from coop_drake.app.output import log_stream
from coop_drake.app.simulation import build_simulation, load_log, run_simulation
from coop_drake.config.scenario import load_scenario


@pytest.fixture(scope="module")
def box():
    return load_scenario("two_iiwa_box")


def _fsyncs_and_statuses(box, folder, duration: float, monkeypatch) -> tuple[int, list]:
    calls = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real_fsync(fd))[1])
    statuses = []

    def progress(t, _duration):  # after each chunk's status was written
        statuses.append(json.loads((folder / log_stream.STATUS_FILE).read_text()))

    log = run_simulation(build_simulation(box), duration, chunk=0.05, stream=folder, progress=progress,
                         handle_signals=False)
    monkeypatch.undo()
    assert log.status == "completed"
    return len(calls), statuses


def test_the_fsyncs_of_a_streamed_run_do_not_grow_with_its_chunks(box, tmp_path, monkeypatch):
    short, short_statuses = _fsyncs_and_statuses(box, tmp_path / "short", 0.1, monkeypatch)
    long, long_statuses = _fsyncs_and_statuses(box, tmp_path / "long", 0.4, monkeypatch)
    assert len(long_statuses) == 4 * len(short_statuses) == 8  # 8 chunks against 2
    assert long == short > 0  # closing fsyncs every file once, whatever the length
    for i, status in enumerate(long_statuses):  # each running status is whole and current
        assert status["status"] == "running" and not status["finished"]
        assert status["end_time"] == pytest.approx(0.05 * (i + 1), abs=1e-9)
    final = json.loads((tmp_path / "long" / log_stream.STATUS_FILE).read_text())
    assert final["finished"] and final["status"] == "completed"
    assert load_log(tmp_path / "long").status == "completed"
