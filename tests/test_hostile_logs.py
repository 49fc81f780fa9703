"""Hostile logs (issue 25 item 4, its last part): ``coop-drake plot`` and ``load_log`` read
every log the project writes — ``simulate``'s ``log.npz``, a streamed ``log.stream/``
(finished, or cut off as by SIGKILL), ``control``'s ``log.npz`` and stream (the loop's
signals only), a sweep trial's folder — and refuse anything else by name (exit 1); an
output that cannot be written is exit 3, and the log read is never replaced.

The logs are real: one ``coop-drake simulate --duration 0.05`` run; the control log
written by the control module's own writer (``ControlLog``, on the controller
``build_control`` builds) from that run's signals; streams by
:class:`~coop_drake.app.output.log_stream.LogStreamWriter`; the sweep trial by
:func:`~coop_drake.app.sweeps.trial.run_trial`. The hostile ones are derived from them.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hostile import Case, check_ids, replay, run_command

from coop_drake.app import exit_codes
from coop_drake.app.output.figures import FIGURES
from coop_drake.app.output.log import LogError, Signal, load_log
from coop_drake.app.output.log_stream import LogStreamWriter
from coop_drake.app.output.reporting import summarize

#: The source logs (made once per module by the ``sources`` fixture): name -> path.
SOURCES: dict[str, Path] = {}
#: The signals ``coop-drake control`` logs (app/hardware/control.py, HARDWARE_LOGGED_SIGNALS).
CONTROL_SIGNALS = ("arm_state", "actuation", "load_pose_error", "measured_wrenches")


def _stream(folder: Path, log, names=None, blocks: int = 2, finished: bool = False) -> None:
    """``log``'s signals (those in ``names``) streamed into ``folder`` by the real writer, in
    ``blocks`` blocks; without ``finished`` the stream is left as a killed run leaves it."""
    names = list(log.signals) if names is None else list(names)
    columns, start = {}, 0
    for name in names:
        s = log[name]
        columns[name] = (start, s.values.shape[1], s.unit, s.labels)
        start += s.values.shape[1]
    meta = {k: v for k, v in log.metadata().items() if k not in ("status", "end_time", "wall_time", "events")}
    writer = LogStreamWriter(folder, columns, meta)
    data = np.hstack([log[name].values for name in names])
    times = log[names[0]].times
    for chunk in np.array_split(np.arange(times.size), blocks) if blocks else []:
        writer.append(times[chunk], data[chunk])
        writer.write_status("running", float(times[chunk[-1]]), 0.1, [])
    if finished:
        writer.write_status(log.status, log.end_time, log.wall_time, log.events, finished=True)
    writer.close()


def _make_sources(root: Path) -> None:
    from coop_drake.app.hardware.control import HARDWARE_LOGGED_SIGNALS, _log_meta, build_control
    from coop_drake.app.hardware.control_log import ControlLog
    from coop_drake.app.sweeps.trial import run_trial
    from coop_drake.config.model_files import scenario_path
    from coop_drake.config.scenario import load_scenario

    assert tuple(HARDWARE_LOGGED_SIGNALS) == CONTROL_SIGNALS
    sim = root / "sim"
    outcome = run_command(["simulate", "--duration", "0.05", "--output", str(sim), "--quiet"])
    assert outcome.status == 0, outcome.stderr
    log = load_log(sim / "log.npz")
    SOURCES["sim"] = sim
    _stream(root / "stream_killed", log)
    _stream(root / "stream_done", log, finished=True)
    SOURCES["stream_killed"], SOURCES["stream_done"] = root / "stream_killed", root / "stream_done"
    # control's log.npz: its own writer, on the controller it builds, with the rows of the run above
    url = f"udpm://239.255.76.67:{7700 + os.getpid() % 200}?ttl=0"  # loopback; no message is sent
    loop = build_control(load_scenario("two_iiwa_box"), lcm_url=url)
    (root / "control").mkdir()
    writer = ControlLog(root / "control", _log_meta(loop), loop.arm_names, loop.dofs, loop.period)
    for i, t in enumerate(log["load_pose_error"].times):
        writer.add(float(t), *(log[n].values[i] for n in CONTROL_SIGNALS))
    writer.finish("interrupted (SIGINT)", 0.05, "SIGINT")
    SOURCES["control"] = root / "control"
    _stream(root / "control_stream", load_log(root / "control" / "log.npz"))
    SOURCES["control_stream"] = root / "control_stream"
    # a sweep trial's folder: what the sweep keeps of a trial asked for its log
    text = Path(scenario_path("two_iiwa_box")).read_text()
    answer = run_trial({"scenario_yaml": text, "duration": 0.05, "outputs": ["log"], "label": "trial 0",
                        "preflight": False})
    assert answer["status"] == "completed", answer["status"]
    trial = root / "sweep" / "trials" / "0123456789abcdef"
    trial.mkdir(parents=True)
    (trial / "scenario.yaml").write_text(text)
    (trial / "summary.json").write_text(json.dumps(answer["summary"]))
    import base64

    (trial / "log.npz").write_bytes(base64.b64decode(answer["files"]["log.npz"]))
    (root / "sweep" / "results.csv").write_text("trial,key,status\n0,0123456789abcdef,completed\n")
    SOURCES["trial"] = trial


@pytest.fixture(scope="module", autouse=True)
def sources(tmp_path_factory):
    if not SOURCES:
        _make_sources(tmp_path_factory.mktemp("sources"))
    return SOURCES


def copy_of(source: str, member: str = ""):
    """Case content: a copy of a source log (``member``: one file or folder inside it)."""
    def write(path: Path) -> None:
        src = SOURCES[source] / member if member else SOURCES[source]
        if path.exists():
            shutil.rmtree(path)
        if src.is_dir():
            shutil.copytree(src, path)
        else:
            shutil.copyfile(src, path)
    return write


def npz_edited(edit, source: str = "sim"):
    """Case content: the simulate log.npz with its arrays changed by ``edit(dict)`` (then
    written as numpy writes an .npz)."""
    def write(path: Path) -> None:
        with np.load(SOURCES[source] / "log.npz") as d:
            arrays = {k: d[k] for k in d.files}
        edit(arrays)
        with open(path, "wb") as f:
            np.savez(f, **arrays)
    return write


def npz_bytes(cut):
    """Case content: the simulate log.npz's bytes through ``cut(bytes) -> bytes``."""
    def write(path: Path) -> None:
        path.write_bytes(cut((SOURCES["sim"] / "log.npz").read_bytes()))
    return write


def stream_edited(edit, source: str = "stream_killed"):
    """Case content: a copy of a stream folder, then ``edit(folder)``."""
    def write(path: Path) -> None:
        copy_of(source)(path)
        edit(path)
    return write


def _set(key, value):
    def edit(a):
        a[key] = value
    return edit


def _header(change):
    def edit(folder: Path) -> None:
        header = json.loads((folder / "header.json").read_text())
        change(header)
        (folder / "header.json").write_text(json.dumps(header))
    return edit


def _truncate(name: str, drop: int):
    def edit(folder: Path) -> None:
        data = (folder / name).read_bytes()
        (folder / name).write_bytes(data[:-drop])
    return edit


def _npz_with_lying_member(path: Path) -> None:
    """The simulate log.npz with actuation/values' header announcing 10⁶ rows it does not hold."""
    with zipfile.ZipFile(SOURCES["sim"] / "log.npz") as src, zipfile.ZipFile(path, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "actuation/values.npy":
                values = np.load(io.BytesIO(data))
                member = io.BytesIO()
                np.lib.format.write_array_header_1_0(member, {"descr": "<f8", "fortran_order": False,
                                                              "shape": (10**6, values.shape[1])})
                data = member.getvalue() + values.tobytes()
            dst.writestr(info.filename, data)


def _zip_bomb(path: Path) -> None:
    """An .npz whose central directory says its members unpack to more than the memory available
    (each member's uncompressed size patched to 4 GB; a real bomb would say the same)."""
    from coop_drake.app.output.files import available_memory_bytes

    members = int((available_memory_bytes() or 2**34) // 0xFFFFFFF0) + 2
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("meta/scenario.npy", b"x")
        for i in range(members):
            zf.writestr(f"s{i}/values.npy", b"x")
    data = bytearray(path.read_bytes())
    at = data.find(b"PK\x01\x02")
    while at >= 0:
        data[at + 24:at + 28] = (0xFFFFFFF0).to_bytes(4, "little")
        at = data.find(b"PK\x01\x02", at + 4)
    path.write_bytes(bytes(data))


def _csv_has_signals(path: Path, names) -> None:
    import csv

    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["signal"] for r in rows} == set(names) and len(rows) == 11 * sum(
        {"arm_state": 28, "actuation": 14, "load_pose_error": 6, "measured_wrenches": 12}[n] for n in names)


def _fifo(path: Path) -> None:
    os.mkfifo(path)


def _figures_written(folder_name: str, names=tuple(FIGURES)):
    def check(folder: Path) -> None:
        for name in names:
            assert (folder / folder_name / name).stat().st_size > 10_000, name
    return check


def _no_figures(folder_name: str):
    def check(folder: Path) -> None:
        assert not any((folder / folder_name / name).exists() for name in FIGURES)
    return check


PLOT, BAD, OUT, OK = "plot", exit_codes.BAD_INPUT, exit_codes.OUTPUT_ERROR, exit_codes.COMPLETED
CONTROL_DRAWN = ("tracking_error.png", "joint_torques.png")

CASES = [
    # --- every log the project writes is read ---------------------------------------------------
    Case("simulate-folder", (PLOT, "{dir}/run", "--output", "{dir}/figs"), OK, r"11 samples.*wrote 4 file",
         files={"run": copy_of("sim")}, unchanged=("run/log.npz",), after=_figures_written("figs"), slow=True),
    Case("simulate-log-npz", (PLOT, "{dir}/run/log.npz", "--output", "{dir}/figs"), OK, r"wrote 4 file",
         files={"run": copy_of("sim")}, unchanged=("run/log.npz",), after=_figures_written("figs"), slow=True),
    Case("output-is-the-run-folder", (PLOT, "{dir}/run", "--output", "{dir}/run"), OK, r"wrote 4 file",
         files={"run": copy_of("sim")}, unchanged=("run/log.npz", "run/summary.json"),
         after=_figures_written("run")),
    Case("stream-killed", (PLOT, "{dir}/log.stream", "--output", "{dir}/figs"), OK,
         r"11 samples.*unfinished: the log ends at t = 0\.0500", files={"log.stream": copy_of("stream_killed")},
         after=_figures_written("figs"), slow=True),
    Case("stream-finished-in-run-folder", (PLOT, "{dir}/run", "--output", "{dir}/figs"), OK,
         r"11 samples.*\(completed\); wrote 4", files={"run/log.stream": copy_of("stream_done")},
         after=_figures_written("figs"), slow=True),
    Case("stream-killed-mid-block", (PLOT, "{dir}/s", "--output", "{dir}/figs"), OK, r"\d+ samples.*unfinished",
         files={"s": stream_edited(lambda f: open(f / "actuation.npy", "ab").write(b"\0" * 13))},
         after=_figures_written("figs")),
    Case("stream-killed-before-its-first-block", (PLOT, "{dir}/run"), OK,
         r"\S*run: the log of 'two_iiwa_box' holds no sample yet \(unfinished.*\): no figure drawn",
         files={"run/log.stream": lambda p: _stream(p, load_log(SOURCES["sim"]), blocks=0)},
         after=_no_figures("run")),
    Case("control-log", (PLOT, "{dir}/control", "--output", "{dir}/figs"), OK,
         r"wrote 2 file.*not drawn: parameter_estimates\.png \(the log has no parameter_estimates\); not drawn: "
         r"internal_forces\.png \(the log has no internal_force, internal_force_error\)",
         files={"control": copy_of("control")}, unchanged=("control/log.npz",),
         after=_figures_written("figs", CONTROL_DRAWN)),
    Case("control-stream", (PLOT, "{dir}/control/log.stream", "--output", "{dir}/figs"), OK,
         r"unfinished.*wrote 2 file.*not drawn: parameter_estimates\.png",
         files={"control/log.stream": copy_of("control_stream")}, after=_figures_written("figs", CONTROL_DRAWN),
         slow=True),
    Case("sweep-trial-folder", (PLOT, "{dir}/trial", "--output", "{dir}/figs"), OK, r"wrote 4 file",
         files={"trial": copy_of("trial")}, unchanged=("trial/log.npz",), after=_figures_written("figs")),
    # --- folders without a log ------------------------------------------------------------------
    Case("no-such-path", (PLOT, "{dir}/absent"), BAD, r"^coop-drake plot: \S*absent: no such file or folder"),
    Case("path-too-long", (PLOT, "{dir}/" + "a" * 5000), BAD, r"a{100}: cannot be read: File name too long"),
    Case("path-through-a-file", (PLOT, "{dir}/notes.txt/log.npz"), BAD, r"notes\.txt/log\.npz: cannot be read: "
         r"Not a directory", files={"notes.txt": "x"}),
    Case("folder-without-log", (PLOT, "{dir}/empty"), BAD, r"\S*empty: holds no log \(neither log\.npz nor",
         files={"empty/notes.txt": "x"}, after=_no_figures("empty")),
    Case("log-npz-is-a-folder", (PLOT, "{dir}/run"), BAD, r"\S*run/log\.npz: a folder, not a log file",
         files={"run/log.npz/x": "x"}),
    Case("given-log-npz-is-a-folder", (PLOT, "{dir}/run/log.npz"), BAD, r"\S*run/log\.npz: holds no log",
         files={"run/log.npz/x": "x"}),
    Case("trial-folder-without-log", (PLOT, "{dir}/trial"), BAD,
         r"\S*trial: a sweep trial's folder without a log\.npz: .*outputs include log",
         files={"trial/summary.json": copy_of("trial", "summary.json"),
                "trial/scenario.yaml": copy_of("trial", "scenario.yaml")}),
    Case("sweep-output-folder", (PLOT, "{dir}/sweep"), BAD, r"\S*sweep: a sweep's output folder; each trial's log "
         r"is in \S*sweep/trials/<key>/log\.npz", files={"sweep/results.csv": "trial\n", "sweep/trials/x/a": "x"}),
    Case("stream-folder-without-header", (PLOT, "{dir}/run"), BAD,
         r"\S*run/log\.stream: a streamed log folder without its header\.json",
         files={"run/log.stream/t.npy": b""}),
    # --- files that are not logs ----------------------------------------------------------------
    Case("empty-file", (PLOT, "{dir}/log.npz"), BAD, r"\S*log\.npz: the file is empty \(0 bytes\)",
         files={"log.npz": b""}),
    Case("garbage-file", (PLOT, "{dir}/log.npz"), BAD, r"\S*log\.npz: not a log\.npz \(not a numpy \.npz archive",
         files={"log.npz": os.urandom(3000).replace(b"PK", b"pk")}),
    Case("half-written-npz", (PLOT, "{dir}/run"), BAD,
         r"\S*run/log\.npz: a truncated or damaged zip archive \(\d+ bytes; half-written\?\)",
         files={"run/log.npz": npz_bytes(lambda b: b[: len(b) // 2])}),
    Case("npz-member-corrupt", (PLOT, "{dir}/log.npz"), BAD, r"\S*log\.npz: member '[^']+' is damaged",
         files={"log.npz": npz_bytes(lambda b: b[:2000] + bytes(x ^ 0x55 for x in b[2000:8000]) + b[8000:])}),
    Case("single-npy", (PLOT, "{dir}/log.npz"), BAD, r"\S*log\.npz: a single numpy array \(\.npy\)",
         files={"log.npz": lambda p: np.save(open(p, "wb"), np.zeros(3))}),
    Case("another-programs-npz", (PLOT, "{dir}/data.npz"), BAD,
         r"\S*data\.npz: a numpy archive of 2 array\(s\) \('x', 'y'\) but not a coop_drake log",
         files={"data.npz": lambda p: np.savez(p, x=np.zeros(3), y=np.ones(2))}),
    Case("npz-with-pickled-member", (PLOT, "{dir}/log.npz"), BAD,
         r"\S*log\.npz: member 'meta/events' cannot be read \(Object arrays",
         files={"log.npz": npz_edited(_set("meta/events", np.array([{"a": 1}], dtype=object)))}),
    Case("member-declares-more-rows", (PLOT, "{dir}/log.npz"), BAD,
         r"\S*log\.npz: member 'actuation/values' cannot be read \(EOF",
         files={"log.npz": _npz_with_lying_member}),
    Case("zip-bomb", (PLOT, "{dir}/log.npz"), BAD, r"\S*log\.npz: its arrays unpack to [\d.]+ GB, more than the "
         r"[\d.]+ GB of memory available: not read", files={"log.npz": _zip_bomb}),
    Case("a-fifo", (PLOT, "{dir}/log.npz"), BAD, r"\S*log\.npz: not a regular file \(a FIFO", files={"log.npz": _fifo},
         seconds=5),
    Case("a-device", (PLOT, "/dev/zero"), BAD, r"/dev/zero: not a regular file", seconds=5),
    Case("future-npz-format", (PLOT, "{dir}/log.npz"), BAD,
         r"\S*log\.npz: written in format coop_drake\.log/2, newer than this coop_drake reads \(coop_drake\.log/1\)",
         files={"log.npz": npz_edited(_set("meta/format", np.array("coop_drake.log/2")))}),
    Case("foreign-npz-format", (PLOT, "{dir}/log.npz"), BAD, r"\S*log\.npz: format 'other/7' is not a coop_drake",
         files={"log.npz": npz_edited(_set("meta/format", np.array("other/7")))}),
    # --- logs whose arrays are wrong ------------------------------------------------------------
    Case("arrays-disagree-in-length", (PLOT, "{dir}/log.npz"), BAD,
         r"\S*log\.npz: signal 'actuation' has 10 rows of values for 11 times",
         files={"log.npz": npz_edited(lambda a: a.update({"actuation/values": a["actuation/values"][:-1]}))}),
    Case("signals-disagree-in-length", (PLOT, "{dir}/log.npz"), BAD,
         r"\S*log\.npz: signal '\w+' has 10 samples, '\w+' 11: the arrays disagree",
         files={"log.npz": npz_edited(lambda a: a.update({"actuation/values": a["actuation/values"][:-1],
                                                          "actuation/t": a["actuation/t"][:-1]}))}),
    Case("nan-in-times", (PLOT, "{dir}/log.npz"), BAD, r"\S*log\.npz: signal 'arm_state': sample 3 has time nan",
         files={"log.npz": npz_edited(lambda a: a["arm_state/t"].__setitem__(3, np.nan))}),
    Case("times-go-back", (PLOT, "{dir}/log.npz"), BAD, r"\S*log\.npz: signal 'arm_state': the time goes back",
         files={"log.npz": npz_edited(lambda a: a["arm_state/t"].__setitem__(3, -1.0))}),
    Case("signal-without-times", (PLOT, "{dir}/log.npz"), BAD, r"\S*log\.npz: signal 'weight' lacks weight/t",
         files={"log.npz": npz_edited(lambda a: a.pop("weight/t"))}),
    Case("text-values", (PLOT, "{dir}/log.npz"), BAD, r"signal 'weight': its values are a <U\d+ array",
         files={"log.npz": npz_edited(lambda a: a.update({"weight/values": a["weight/values"].astype(str)}))}),
    Case("labels-disagree", (PLOT, "{dir}/log.npz"), BAD, r"signal 'weight' has 1 labels for 2 columns",
         files={"log.npz": npz_edited(lambda a: a.update({"weight/labels": a["weight/labels"][:1]}))}),
    Case("dofs-disagree-with-arms", (PLOT, "{dir}/log.npz"), BAD, r"meta/dofs has 3 entries for 2 arm\(s\)",
         files={"log.npz": npz_edited(_set("meta/dofs", np.array([7, 7, 7])))}),
    Case("dofs-not-numbers", (PLOT, "{dir}/log.npz"), BAD, r"meta/dofs = .*'seven'.* is not what a log holds",
         files={"log.npz": npz_edited(_set("meta/dofs", np.array(["seven", "7"])))}),
    Case("width-disagrees-with-dofs", (PLOT, "{dir}/log.npz"), BAD,
         r"signal 'arm_state' has 28 columns; the log's 2 arm\(s\) with 12 joints .* make it 24",
         files={"log.npz": npz_edited(lambda a: [a.update({"meta/dofs": np.array([6, 6])})] + [
             a.pop(f"meta/{k}") for k in ("joint_names", "effort_limits", "velocity_limits")])}),
    Case("joint-names-disagree", (PLOT, "{dir}/log.npz"), BAD, r"meta/joint_names has 3 entries for the 14 joints",
         files={"log.npz": npz_edited(_set("meta/joint_names", np.array(["a", "b", "c"])))}),
    # --- streams that are damaged ---------------------------------------------------------------
    Case("stream-header-not-json", (PLOT, "{dir}/s"), BAD, r"\S*s/header\.json: not valid JSON \(line 1 column",
         files={"s": stream_edited(lambda f: (f / "header.json").write_text("{format: nope"))}),
    Case("stream-header-empty", (PLOT, "{dir}/s"), BAD, r"\S*s/header\.json: the file is empty",
         files={"s": stream_edited(lambda f: (f / "header.json").write_text(""))}),
    Case("stream-header-too-large", (PLOT, "{dir}/s"), BAD, r"\S*s/header\.json: \d+ bytes, more than the 16777216",
         files={"s": stream_edited(lambda f: (f / "header.json").write_text(" " * (17 * 2**20) + "{}"))}),
    Case("stream-header-a-list", (PLOT, "{dir}/s"), BAD, r"\S*s/header\.json: holds a JSON list, not an object",
         files={"s": stream_edited(lambda f: (f / "header.json").write_text("[1, 2]"))}),
    Case("stream-future-format", (PLOT, "{dir}/s"), BAD,
         r"header\.json: written in format coop_drake\.log_stream/2, newer than this coop_drake reads",
         files={"s": stream_edited(_header(lambda h: h.update(format="coop_drake.log_stream/2")))}),
    Case("stream-older-format", (PLOT, "{dir}/s"), BAD,
         r"header\.json: written in format coop_drake\.log_stream/0, older than this coop_drake reads",
         files={"s": stream_edited(_header(lambda h: h.update(format="coop_drake.log_stream/0")))}),
    Case("stream-truncated-block", (PLOT, "{dir}/s"), BAD,
         r"\S*s/actuation\.npy: its header announces 11 rows but the file holds 10: a truncated block",
         files={"s": stream_edited(_truncate("actuation.npy", 8))}),
    Case("stream-file-missing", (PLOT, "{dir}/s"), BAD, r"\S*s/weight\.npy: no such stream file",
         files={"s": stream_edited(lambda f: (f / "weight.npy").unlink())}),
    Case("stream-file-not-npy", (PLOT, "{dir}/s"), BAD, r"\S*s/t\.npy: not a \.npy file",
         files={"s": stream_edited(lambda f: (f / "t.npy").write_bytes(b"garbage" * 30))}),
    Case("stream-file-wrong-width", (PLOT, "{dir}/s"), BAD,
         r"\S*s/weight\.npy: a float64 array of shape \(11, 2\); the stream's header makes it float64 \(rows, 3\)",
         files={"s": stream_edited(_header(lambda h: h["signals"]["weight"].update(width=3, labels=["a", "b", "c"])))}),
    Case("stream-file-outside-folder", (PLOT, "{dir}/s"), BAD,
         r"header\.json: signal 'weight' names the file '\.\./weight\.npy', not a \.npy file in the stream's folder",
         files={"s": stream_edited(_header(lambda h: h["signals"]["weight"].update(file="../weight.npy")))}),
    Case("stream-status-not-json", (PLOT, "{dir}/s"), BAD, r"\S*s/status\.json: not valid JSON",
         files={"s": stream_edited(lambda f: (f / "status.json").write_text("{"))}),
    Case("stream-nan-in-times", (PLOT, "{dir}/s"), BAD, r"\S*s/t\.npy: the sample times: sample 2 has time nan",
         files={"s": stream_edited(lambda f: _poke_npy(f / "t.npy", 2, np.nan))}),
    Case("stream-header-is-a-folder", (PLOT, "{dir}/s"), BAD, r"\S*s/header\.json: a folder, not a stream's header",
         files={"s": stream_edited(lambda f: [(f / "header.json").unlink(), (f / "header.json").mkdir()])}),
    Case("stream-meta-disagrees", (PLOT, "{dir}/s"), BAD,
         r"header\.json: meta/dofs has 1 entries for 2 arm\(s\) in meta/arm_names",
         files={"s": stream_edited(_header(lambda h: h["meta"].update(dofs=[14])))}),
    Case("stream-width-not-a-number", (PLOT, "{dir}/s"), BAD,
         r"header\.json: signal 'weight' has width True, not a positive whole number",
         files={"s": stream_edited(_header(lambda h: h["signals"]["weight"].update(width=True)))}),
    Case("stream-without-signals", (PLOT, "{dir}/s"), BAD, r"header\.json: no 'signals' table",
         files={"s": stream_edited(_header(lambda h: h.update(signals={})))}),
    Case("stream-times-go-back", (PLOT, "{dir}/s"), BAD,
         r"\S*s/t\.npy: the sample times: the time goes back from 0\.02 s \(sample 4\) to -3 s",
         files={"s": stream_edited(lambda f: _poke_npy(f / "t.npy", 5, -3.0))}),
    Case("stream-newer-than-the-npz-damaged", (PLOT, "{dir}/run"), BAD,
         r"\S*run/log\.stream/header\.json: not valid JSON",
         files={"run/log.npz": b"", "run/log.stream": stream_edited(lambda f: (f / "header.json").write_text("{"))},
         unchanged=("run/log.npz",)),
    Case("symlink-loop", (PLOT, "{dir}/loop.npz"), BAD, r"\S*loop\.npz: cannot be read: Too many levels of symbolic",
         files={"loop.npz": lambda p: os.symlink(p, p)}),
    Case("dangling-log-symlink", (PLOT, "{dir}/run"), BAD, r"\S*run/log\.npz: no such log file",
         files={"run/log.npz": lambda p: os.symlink(p.parent / "gone.npz", p)}),
    Case("control-log-as-csv", (PLOT, "{dir}/control", "--csv"), OK, r"wrote 3 file\(s\)",
         files={"control": copy_of("control")}, unchanged=("control/log.npz",),
         after=lambda d: _csv_has_signals(d / "control" / "log.csv", CONTROL_SIGNALS), slow=True),
    # --- output locations -----------------------------------------------------------------------
    Case("output-is-the-log-file", (PLOT, "{dir}/run/log.npz", "--output", "{dir}/run/log.npz"), OUT,
         r"^coop-drake plot: output error: output folder \S*run/log\.npz exists and is a file",
         files={"run": copy_of("sim")}, unchanged=("run/log.npz",)),
    Case("output-below-a-file", (PLOT, "{dir}/run", "--output", "{dir}/run/summary.json/figs"), OUT,
         r"output folder \S*summary\.json/figs is below \S*summary\.json, which is a file",
         files={"run": copy_of("sim")}, unchanged=("run/log.npz", "run/summary.json")),
    Case("figure-name-is-a-folder", (PLOT, "{dir}/run", "--output", "{dir}/figs"), OUT,
         r"\S*figs/joint_torques\.png is a folder", files={"run": copy_of("sim"), "figs/joint_torques.png/x": "x"},
         unchanged=("run/log.npz",)),
    Case("log-named-like-a-figure", (PLOT, "{dir}/run/joint_torques.png"), OUT,
         r"\S*run/joint_torques\.png would replace the log \S*joint_torques\.png being read",
         files={"run/joint_torques.png": copy_of("sim", "log.npz")}, unchanged=("run/joint_torques.png",)),
    Case("csv-name-is-a-folder", (PLOT, "{dir}/run", "--csv"), OUT, r"\S*run/log\.csv is a folder",
         files={"run": copy_of("sim"), "run/log.csv/x": "x"}, unchanged=("run/log.npz", "run/tracking_error.png")),
    Case("output-name-too-long", (PLOT, "{dir}/run", "--output", "{dir}/" + "b" * 5000), OUT,
         r"output error: cannot create the output folder \S*b{100}: File name too long", files={"run": copy_of("sim")},
         unchanged=("run/log.npz",)),
    Case("stream-folder-of-any-name", (PLOT, "{dir}/run/stream"), OK, r"unfinished.*wrote 4 file\(s\) in \S*/run$",
         files={"run/stream": copy_of("stream_killed")}, after=_figures_written("run"), slow=True),
    Case("output-into-a-stream-folder", (PLOT, "{dir}/run/log.stream", "--output", "{dir}/run/log.stream"), OUT,
         r"output folder \S*run/log\.stream is a streamed log's folder \(simulate removes it",
         files={"run/log.stream": copy_of("stream_killed")}, unchanged=("run/log.stream/header.json",),
         after=_no_figures("run/log.stream")),
    Case("output-read-only", (PLOT, "{dir}/run", "--output", "/proc/figs"), OUT,
         r"output error: cannot create the output folder /proc/figs", files={"run": copy_of("sim")},
         unchanged=("run/log.npz",)),
]


def _poke_npy(path: Path, row: int, value: float) -> None:
    a = np.load(path, mmap_mode="r+")
    a[row] = value
    a.flush()


def test_case_ids_are_unique():
    check_ids(CASES)


@pytest.mark.parametrize("case", [c.param() for c in CASES])
def test_hostile(case, tmp_path):
    replay(case, tmp_path)


# --- the same through the API: load_log, summarize, write_plots --------------------------------


def test_summarize_a_control_log_uses_the_signals_it_has():
    """control's log has the loop's four signals: the summary holds the numbers computed from
    them (tracking errors, torques, joint speeds) and names the signals it lacks; a
    simulation's summary names none."""
    control = summarize(load_log(SOURCES["control"]))
    assert control["absent_signals"] == ["internal_force_error", "parameter_estimates", "null_space_residual",
                                         "jacobian_condition"]
    import dataclasses

    simulated = summarize(load_log(SOURCES["sim"]))
    assert "absent_signals" not in simulated
    # the loop starts on a measured wrench: its maxima count from sample 0 (the simulation's from 1)
    simulated = summarize(dataclasses.replace(load_log(SOURCES["sim"]), wrench_measured_at_start=True))
    for key in ("final_position_error_m", "max_orientation_error_deg", "max_abs_torque", "max_torque_jump",
                "max_joint_speed_ratio", "torque_saturation_fraction"):
        assert control[key] == pytest.approx(simulated[key], rel=1e-12, abs=1e-15), key
    assert "max_internal_force_error_N" not in control and "load_mass" not in control
    assert control["samples"] == simulated["samples"] == 11
    streamed = summarize(load_log(SOURCES["control_stream"]))
    assert streamed["absent_signals"] == control["absent_signals"]
    assert streamed["max_abs_torque"] == control["max_abs_torque"]


def test_write_plots_of_a_control_log_draws_the_figures_it_can(tmp_path):
    from coop_drake.app.output.figures import missing_figures, standard_figures, write_plots

    log = load_log(SOURCES["control"] / "log.npz")
    assert missing_figures(log) == {"parameter_estimates.png": ["parameter_estimates"],
                                    "internal_forces.png": ["internal_force", "internal_force_error"]}
    assert [p.name for p in write_plots(log, tmp_path)] == list(CONTROL_DRAWN)
    figures = standard_figures(log)
    assert list(figures) == list(CONTROL_DRAWN)
    assert len(figures["tracking_error.png"].axes) == 2  # no velocity errors in the log: no velocity panel


def test_a_signal_the_log_lacks_is_named_with_those_it_has():
    log = load_log(SOURCES["control"])
    with pytest.raises(KeyError, match=r"the log of 'two_iiwa_box' has no signal 'velocity_error'; it has "
                                       r"arm_state, actuation, load_pose_error, measured_wrenches"):
        log["velocity_error"]


def test_load_log_refuses_with_a_configuration_error(tmp_path):
    """A file that is not a log is a LogError (a ConfigurationError, so a ValueError) naming it;
    nothing at the path stays a FileNotFoundError."""
    from coop_drake.errors import ConfigurationError

    (tmp_path / "log.npz").write_bytes(b"not a log")
    with pytest.raises(LogError, match=r"log\.npz: not a log\.npz") as info:
        load_log(tmp_path / "log.npz")
    assert isinstance(info.value, ConfigurationError)
    with pytest.raises(FileNotFoundError, match="absent"):
        load_log(tmp_path / "absent")


def test_a_log_read_back_holds_the_format_it_was_written_in(tmp_path):
    """save_npz tags the archive with its format; a log.npz written before the tag existed (no
    meta/format) is still read."""
    log = load_log(SOURCES["sim"])
    log.save_npz(tmp_path / "tagged.npz")
    with np.load(tmp_path / "tagged.npz") as d:
        assert str(d["meta/format"]) == "coop_drake.log/1"
        old = {k: d[k] for k in d.files if k != "meta/format"}
    np.savez(tmp_path / "old.npz", **old)
    again = load_log(tmp_path / "old.npz")
    assert again.num_samples == log.num_samples and again.dofs == log.dofs
    np.testing.assert_array_equal(again["actuation"].values, log["actuation"].values)


@pytest.mark.slow
@pytest.mark.filterwarnings("error")
def test_values_that_are_not_finite_are_plotted(tmp_path):
    """NaN and inf in a signal's values (a diverging run's last samples) are drawn as gaps: exit
    0, every figure written, no warning printed."""
    log = load_log(SOURCES["sim"])
    signals = {}
    for name, s in log.signals.items():
        values = np.array(s.values)
        values[-2:] = np.nan
        values[-3] = np.inf
        signals[name] = Signal(times=s.times, values=values, unit=s.unit, labels=s.labels)
    import dataclasses

    dataclasses.replace(log, signals=signals).save_npz(tmp_path / "log.npz")
    outcome = replay(Case("non-finite-values", (PLOT, "{dir}/log.npz"), OK, r"wrote 4 file", subprocess=True),
                     tmp_path)
    assert "Warning" not in outcome.stderr, outcome.stderr


def _without_root_file_access() -> None:
    """In a child of root: drops CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH from the capability
    bounding set, so the program it runs obeys file permissions as any user does."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2):
        if libc.prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


def _plot_as_a_user(tmp_path: Path, *argv: str) -> subprocess.CompletedProcess:
    """``coop-drake plot ARGV`` in a child process that obeys file permissions (as root: without
    root's file access)."""
    import coop_drake

    env = {**os.environ, "PYTHONPATH": str(Path(coop_drake.__file__).resolve().parents[1])}
    proc = subprocess.run([sys.executable, "-m", "coop_drake.app.cli", "plot", *argv], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=60,
                          preexec_fn=_without_root_file_access if os.geteuid() == 0 else None)
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr
    return proc


def test_a_log_that_cannot_be_read_is_named_with_permission_denied(tmp_path):
    """A log.npz its reader may not read: exit 1 naming the file, 'permission denied'."""
    shutil.copyfile(SOURCES["sim"] / "log.npz", tmp_path / "log.npz")
    (tmp_path / "log.npz").chmod(0o000)
    try:
        proc = _plot_as_a_user(tmp_path, str(tmp_path / "log.npz"))
    finally:
        (tmp_path / "log.npz").chmod(0o644)
    assert proc.returncode == exit_codes.BAD_INPUT, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == (
        f"coop-drake plot: {tmp_path / 'log.npz'}: cannot be read: permission denied"), proc.stderr


def test_an_output_folder_without_write_permission_is_exit_3(tmp_path):
    """--output a folder its user may not write: exit 3 naming it; nothing written, the log kept."""
    copy_of("sim")(tmp_path / "run")
    before = (tmp_path / "run" / "log.npz").read_bytes()
    (tmp_path / "figs").mkdir()
    (tmp_path / "figs").chmod(0o555)
    try:
        proc = _plot_as_a_user(tmp_path, str(tmp_path / "run"), "--output", str(tmp_path / "figs"))
    finally:
        (tmp_path / "figs").chmod(0o755)
    assert proc.returncode == exit_codes.OUTPUT_ERROR, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == (
        f"coop-drake plot: output error: output folder {tmp_path / 'figs'} is not writable: permission denied")
    assert not list((tmp_path / "figs").iterdir()) and (tmp_path / "run" / "log.npz").read_bytes() == before


@pytest.mark.slow
def test_plot_reads_the_log_of_a_real_control_run(tmp_path):
    """``coop-drake hardware-sim`` and ``coop-drake control --duration 0.5 --output`` on loopback
    LCM, real processes; ``plot`` draws the 2 figures of its signals, names the 2 it cannot,
    and summarize reads the log (the two fixed the KeyError: 'velocity_error')."""
    import signal

    import coop_drake

    env = {**os.environ, "PYTHONPATH": str(Path(coop_drake.__file__).resolve().parents[1])}
    url, prefix = f"udpm://239.255.76.67:{9100 + os.getpid() % 400}?ttl=0", f"HL{os.getpid()}_"
    cli = [sys.executable, "-m", "coop_drake.app.cli"]
    hw = subprocess.Popen([*cli, "hardware-sim", "two_iiwa_box", "--lcm-url", url, "--channel-prefix", prefix], env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        control = subprocess.run([*cli, "control", "two_iiwa_box", "--lcm-url", url, "--channel-prefix", prefix,
                                  "--duration", "0.5", "--status-timeout", "5", "--output", str(tmp_path / "control")],
                                 env=env, capture_output=True, text=True, timeout=240)
    finally:
        os.killpg(hw.pid, signal.SIGINT)
        try:
            hw.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(hw.pid, signal.SIGKILL)
            hw.wait(10)
    assert control.returncode == exit_codes.COMPLETED, control.stdout[-2000:] + control.stderr[-2000:]
    outcome = replay(Case("real-control-log", (PLOT, "{dir}/control", "--output", "{dir}/figs"), OK,
                          r"\(completed\); wrote 2 file.*not drawn: parameter_estimates\.png",
                          unchanged=("control/log.npz",), after=_figures_written("figs", CONTROL_DRAWN)), tmp_path)
    assert "Warning" not in outcome.stderr
    log = load_log(tmp_path / "control")
    assert set(log.signals) == set(CONTROL_SIGNALS) and log.end_time == pytest.approx(0.5, abs=0.01)
    summary = summarize(log)
    assert summary["absent_signals"] == ["internal_force_error", "parameter_estimates", "null_space_residual",
                                         "jacobian_condition"]
    assert summary["max_position_error_m"] < 0.01 and summary["max_abs_torque"] > 0


def test_a_log_of_any_one_signal_is_summarised_and_plotted(tmp_path):
    """The readers are generic over the signals a log has (control's today, its stream after
    it, any later layout): a log of each single signal of a simulation's, read back from disk,
    summarises (absent_signals names the rest) and draws exactly the figures it has the
    signals for."""
    import dataclasses

    from coop_drake.app.output.figures import write_plots
    from coop_drake.app.output.reporting import SUMMARY_SIGNALS

    full = load_log(SOURCES["sim"])
    for name in full.signals:
        dataclasses.replace(full, signals={name: full[name]}).save_npz(tmp_path / f"{name}.npz")
        log = load_log(tmp_path / f"{name}.npz")
        summary = summarize(log)
        assert summary["samples"] == 11 and summary["absent_signals"] == [s for s in SUMMARY_SIGNALS if s != name]
        drawn = [p.name for p in write_plots(log, tmp_path / name)]
        assert drawn == [f for f, entry in FIGURES.items() if entry.signals == (name,)], name
