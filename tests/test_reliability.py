"""Runs that never lose data (issue 13): stop signals, streamed logs that survive SIGKILL,
output locations checked before the run, atomic writes, the folder lock, divergence
checks at every plant step, and the exit codes of every subcommand.

The signal and SIGKILL tests run the real command line in child processes
(``python -m coop_drake.app.cli simulate``), several at once to keep the suite short.
The read-only and full-disk tests mount a small tmpfs (root only; skipped elsewhere).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from coop_drake.app import exit_codes
from coop_drake.app.cli import main
from coop_drake.app.interrupts import STOP_SIGNALS
from coop_drake.app.output.files import LOCK_FILE_NAME, atomic_write, prepare_output_folder
from coop_drake.app.output.log_stream import STREAM_FOLDER_NAME, LogStreamWriter, read_log_stream
from coop_drake.app.output.reporting import summarize
from coop_drake.app.simulation import Signal, SimulationLog, build_simulation, load_log, run_simulation
from coop_drake.config.model_files import scenario_path
from coop_drake.config.scenario import load_scenario
from coop_drake.errors import OutputError

CLI = [sys.executable, "-m", "coop_drake.app.cli"]
INTERRUPTED_LINE = re.compile(
    r"coop-drake simulate: run interrupted at t = (\d+\.\d{4}) s \((SIG[A-Z]+)\); the log up to then is in (.+)"
)


def _start_simulate(out: Path, duration: str = "30", *extra) -> subprocess.Popen:
    return subprocess.Popen([*CLI, "simulate", "--duration", duration, "--quiet", "--output", str(out), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _streamed_time(out: Path) -> float:
    """The simulated time the run's streamed log has reached (its status.json), -1 if none yet."""
    try:
        return float(json.loads((out / STREAM_FOLDER_NAME / "status.json").read_text())["end_time"])
    except (OSError, ValueError, KeyError):
        return -1.0


def _wait_for_progress(proc: subprocess.Popen, out: Path, t_min: float, timeout: float = 240.0) -> float:
    """Polls the streamed log until the run has streamed ``t_min`` s; returns the time seen."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the run ended early ({proc.returncode}): {proc.stderr.read()}")
        t = _streamed_time(out)
        if t >= t_min:
            return t
        time.sleep(0.01)
    proc.kill()
    pytest.fail(f"no progress to t = {t_min} s in {timeout} s")


@pytest.fixture(scope="module")
def signalled_runs(tmp_path_factory):
    """Four 30 s runs, started together: each gets SIGINT, SIGTERM, SIGHUP or SIGKILL once its
    streamed log reaches t = 0.5 s. While the SIGTERM one runs, a second run into its folder
    is started (it must be refused). Returns {signal: (proc, stdout, stderr, folder, t_seen)}
    and the second run's CompletedProcess."""
    root = tmp_path_factory.mktemp("signals")
    sigs = [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGKILL]
    procs = {sig: (_start_simulate(root / sig.name), root / sig.name) for sig in sigs}
    seen, second = {}, None
    try:
        for sig, (proc, out) in procs.items():
            seen[sig] = _wait_for_progress(proc, out, 0.5)
            if sig == signal.SIGTERM:
                second = subprocess.run([*CLI, "simulate", "--duration", "0.1", "--quiet", "--output", str(out)],
                                        capture_output=True, text=True, timeout=600)
                seen[sig] = _streamed_time(out)
            proc.send_signal(sig)
        results = {}
        for sig, (proc, out) in procs.items():
            stdout, stderr = proc.communicate(timeout=240)
            results[sig] = (proc, stdout, stderr, out, seen[sig])
    finally:
        for proc, _ in procs.values():
            if proc.poll() is None:
                proc.kill()
    return results, second


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_a_stop_signal_ends_the_run_with_its_log_and_exit_code(signalled_runs, sig):
    """SIGINT/SIGTERM/SIGHUP stop the run at the next step: one line on stderr, no traceback,
    exit 130/143/129, and log.npz, summary.json and the plots hold the run up to the stop."""
    (proc, stdout, stderr, out, t_seen) = signalled_runs[0][sig]
    assert proc.returncode == exit_codes.interrupted(sig) == {2: 130, 15: 143, 1: 129}[int(sig)], stderr
    assert "Traceback" not in stderr and "Error" not in stderr, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    m = INTERRUPTED_LINE.fullmatch(lines[0])
    assert m and m.group(2) == sig.name, lines[0]
    t_stop = float(m.group(1))
    assert t_seen <= t_stop < 30.0
    assert not (out / STREAM_FOLDER_NAME).exists()  # log.npz holds it all, the stream was removed
    log = load_log(out)
    assert log.status == f"interrupted at t = {m.group(1)} s ({sig.name})" and log.interrupted
    assert log.interrupt_signal == sig.name and log.end_time == pytest.approx(t_stop, abs=1e-4)
    times = log["actuation"].times
    assert times[-1] == pytest.approx(t_stop, abs=1e-4)  # everything up to the stop, the stop included
    assert np.all(np.diff(times[:-1]) == pytest.approx(0.005, abs=1e-9))
    assert str(np.load(out / "log.npz")["meta/status"]) == log.status
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == log.status and summary["samples"] == times.size
    for png in ("tracking_error.png", "parameter_estimates.png", "internal_forces.png", "joint_torques.png"):
        assert (out / png).stat().st_size > 10_000


def test_sigkill_leaves_a_readable_streamed_log(signalled_runs):
    """A run killed with SIGKILL keeps its streamed log: every file is a valid .npy, load_log
    reads it (status unfinished), and it holds at least everything streamed before the kill
    (the stream is written every 0.1 s of simulated time)."""
    (proc, stdout, stderr, out, t_seen) = signalled_runs[0][signal.SIGKILL]
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "log.npz").exists()
    for f in (out / STREAM_FOLDER_NAME).glob("*.npy"):
        assert np.load(f).shape[0] > 0, f  # plain numpy opens each file
    log = load_log(out)
    assert log.status.startswith("unfinished: the log ends at t = ") and log.stopped
    times = log["actuation"].times
    assert times[-1] >= t_seen - 1e-12  # nothing streamed before the kill is lost
    assert log.end_time == times[-1]
    assert np.allclose(np.diff(times), 0.005, atol=1e-9) and times[0] == 0.0
    for name, s in log.signals.items():
        assert s.values.shape[0] == times.size and np.isfinite(s.values).all(), name
    assert summarize(log)["samples"] == times.size  # a killed run's log still summarises


def test_a_stream_killed_in_the_middle_of_a_write_reads_back_its_complete_blocks(tmp_path):
    """Killed between a block's data and its header update, or in the middle of the data:
    numpy ignores the unannounced bytes and read_log_stream trims every file to the rows
    all of them announce."""
    columns = {"a": (0, 3, "m", ["x", "y", "z"]), "b": (3, 2, "s", ["p", "q"])}
    writer = LogStreamWriter(tmp_path, columns, {"scenario": "synthetic"})
    rng = np.random.default_rng(0)
    data = rng.normal(size=(30, 5))
    writer.append(np.arange(20) * 0.005, data[:20])
    writer._files["a"].append(data[20:30, :3])  # a whole block written, its header not yet updated
    with open(tmp_path / "b.npy", "ab") as f:
        f.write(data[20, 3:].tobytes()[:11])  # half a row: the write was cut
    assert np.load(tmp_path / "a.npy").shape == (20, 3) and np.load(tmp_path / "b.npy").shape == (20, 2)
    stream = read_log_stream(tmp_path)
    assert stream["status"]["finished"] is False and stream["times"].shape == (20,)
    np.testing.assert_array_equal(stream["signals"]["a"][0], data[:20, :3])
    np.testing.assert_array_equal(stream["signals"]["b"][0], data[:20, 3:])
    writer._files["a"].commit()  # one file a block ahead of the others: all are trimmed to 20 rows
    assert np.load(tmp_path / "a.npy").shape == (30, 3)
    assert load_log(tmp_path)["a"].values.shape == (20, 3)


def test_a_second_run_into_a_folder_in_use_is_refused(signalled_runs):
    """The running simulate holds the folder's lock: a second one exits 3 naming the holder."""
    second = signalled_runs[1]
    holder = signalled_runs[0][signal.SIGTERM][0]
    assert second.returncode == exit_codes.OUTPUT_ERROR, second.stderr
    assert f"is in use by another coop-drake run (process {holder.pid})" in second.stderr
    assert "Traceback" not in second.stderr


def test_the_folder_lock_is_held_until_released(tmp_path, capsys):
    with prepare_output_folder(tmp_path / "out") as folder:
        assert (folder.path / LOCK_FILE_NAME).read_text().strip() == str(os.getpid())
        assert main(["simulate", "--duration", "0.1", "--quiet", "--output", str(tmp_path / "out")]) == 3
        assert "is in use by another coop-drake run" in capsys.readouterr().err
        with pytest.raises(OutputError, match="in use by another coop-drake run"):
            prepare_output_folder(tmp_path / "out")
    prepare_output_folder(tmp_path / "out").close()  # released


def test_output_location_errors_exit_3_before_anything_runs(tmp_path, capsys, monkeypatch):
    """Each bad output location is refused before the scenario is loaded or a diagram built
    (counted: the real loader and builder, wrapped to record their calls)."""
    import coop_drake.app.simulation as simulation_module
    import coop_drake.config.scenario as scenario_module

    calls = []
    for module, name in ((scenario_module, "load_scenario"), (simulation_module, "build_simulation")):
        real = getattr(module, name)
        monkeypatch.setattr(module, name, lambda *a, _real=real, _name=name,
                            **k: (calls.append(_name), _real(*a, **k))[1])
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    npz_folder = tmp_path / "npz_is_a_folder"
    (npz_folder / "log.npz").mkdir(parents=True)
    summary_folder = tmp_path / "summary_is_a_folder"
    (summary_folder / "summary.json").mkdir(parents=True)
    html_folder = tmp_path / "html_folder"
    html_folder.mkdir()
    cases = [
        (["--output", str(a_file)], f"output folder {a_file} exists and is a file"),
        (["--output", str(a_file / "below")], f"is below {a_file}, which is a file"),
        (["--output", str(npz_folder)], f"{npz_folder / 'log.npz'} is a folder"),
        (["--output", str(summary_folder)], f"{summary_folder / 'summary.json'} is a folder"),
        (["--output", str(tmp_path / "ok"), "--html", str(html_folder)], f"--html file {html_folder} is a folder"),
        (["--output", str(tmp_path / "ok"), "--html", str(a_file / "replay.html")], "which is a file"),
    ]
    for args, message in cases:
        assert main(["simulate", "--duration", "0.2", "--quiet", *args]) == exit_codes.OUTPUT_ERROR, args
        err = capsys.readouterr().err
        assert message in err and err.startswith("coop-drake simulate: output error: "), err
        assert calls == [], (args, calls)  # refused before the scenario is loaded or any diagram is built
    assert not list(tmp_path.rglob(STREAM_FOLDER_NAME))
    assert main(["check", "--json", str(html_folder)]) == exit_codes.OUTPUT_ERROR
    assert main(["experiment", "self_motion", "--output", str(a_file)]) == exit_codes.OUTPUT_ERROR
    assert main(["faults", "--output", str(a_file / "x")]) == exit_codes.OUTPUT_ERROR


def test_a_bad_output_location_is_refused_before_drake_or_numba_is_imported(tmp_path):
    """The command line and the output check import neither pydrake nor numba (seconds
    of start-up): a mistyped --output is refused at once."""
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    probe = (
        "import sys\n"
        "from coop_drake.app.cli import main\n"
        f"status = main(['simulate', '--quiet', '--output', {str(a_file)!r}])\n"
        "heavy = sorted(m for m in ('pydrake', 'numba', 'matplotlib') if m in sys.modules)\n"
        "print(status, ','.join(heavy) or '-')\n"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [str(exit_codes.OUTPUT_ERROR), "-"], done.stdout
    assert "exists and is a file" in done.stderr


def test_a_folder_without_write_permission_exits_3(tmp_path):
    """Run as an unprivileged user (root ignores permissions); skipped without setpriv or root."""
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root and setpriv to run the command as an unprivileged user")
    folder = Path(tempfile.mkdtemp(prefix="coop-drake-readonly-", dir="/tmp"))
    cache = Path(tempfile.mkdtemp(prefix="coop-drake-home-", dir="/tmp"))
    cache.chmod(0o777)  # the user's own home: the kernel cache goes to its ~/.cache/coop_drake
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "COOP_DRAKE_CACHE_DIR",
                                                            "XDG_CACHE_HOME")}
    env["HOME"] = str(cache)  # no NUMBA_CACHE_DIR needed
    probe = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", CLI[0], "-c",
                            "import coop_drake.app.cli"], capture_output=True, text=True, timeout=120, cwd="/", env=env)
    if probe.returncode != 0:  # e.g. the clone sits in a folder only root may enter (mktemp -d is 0700)
        shutil.rmtree(folder, ignore_errors=True)
        shutil.rmtree(cache, ignore_errors=True)
        pytest.skip(f"the unprivileged user cannot import the installed package here: {probe.stderr.strip()[-200:]}")
    try:
        folder.chmod(0o755)  # root's: others may enter but not write
        result = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", *CLI, "simulate",
                                 "--output", str(folder / "out")], capture_output=True, text=True, timeout=120,
                                cwd="/", env=env)
        assert result.returncode == exit_codes.OUTPUT_ERROR, result.stderr
        assert "permission denied" in result.stderr and "Traceback" not in result.stderr
        folder.chmod(0o777)
        (folder / "out").mkdir(mode=0o755)
        result = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", *CLI, "simulate",
                                 "--output", str(folder / "out")], capture_output=True, text=True, timeout=120,
                                cwd="/", env=env)
        assert result.returncode == exit_codes.OUTPUT_ERROR, result.stderr
        assert f"output folder {folder / 'out'} is not writable: permission denied" in result.stderr
    finally:
        shutil.rmtree(folder, ignore_errors=True)
        shutil.rmtree(cache, ignore_errors=True)


@pytest.fixture
def tmpfs(tmp_path):
    """``tmpfs(name, size, read_only=False)`` mounts a small tmpfs under tmp_path (unmounted
    afterwards); skips the test where mounting is not permitted."""
    mounts = []

    def mount(name: str, size: str, read_only: bool = False) -> Path:
        folder = tmp_path / name
        folder.mkdir()
        options = f"size={size}" + (",ro" if read_only else "")
        result = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
                                capture_output=True, text=True)
        if result.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here (needs root): {result.stderr.strip()}")
        mounts.append(folder)
        return folder

    yield mount
    for folder in reversed(mounts):
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def test_a_read_only_file_system_exits_3(tmpfs, capsys):
    ro = tmpfs("ro", "1m", read_only=True)
    assert main(["simulate", "--quiet", "--output", str(ro / "out")]) == exit_codes.OUTPUT_ERROR
    assert f"cannot create the output folder {ro / 'out'}: the file system is read-only" in capsys.readouterr().err
    assert main(["simulate", "--quiet", "--output", str(ro)]) == exit_codes.OUTPUT_ERROR
    assert f"output folder {ro} is not writable: the file system is read-only" in capsys.readouterr().err


def test_too_little_free_space_is_refused_before_the_run(tmpfs, capsys):
    small = tmpfs("small", "8m")
    assert main(["simulate", "--duration", "30", "--quiet", "--output", str(small / "out")]) == 3
    err = capsys.readouterr().err
    assert re.search(r"has \d+\.\d MB free; this run needs about \d+\.\d MB", err), err
    assert not (small / "out" / STREAM_FOLDER_NAME).exists()


def test_a_disk_that_fills_up_during_the_run_keeps_the_streamed_log(tmpfs):
    """The disk fills up mid-run: the run stops with exit 3 naming the cause; the streamed
    log stays readable up to the last block written; no truncated log.npz is left."""
    disk = tmpfs("disk", "64m")
    out = disk / "out"
    proc = _start_simulate(out)
    try:
        t_seen = _wait_for_progress(proc, out, 0.3)
        with open(disk / "filler", "wb") as filler:  # fill the disk
            block = b"\0" * 2**20
            try:
                while True:
                    filler.write(block)
                    filler.flush()
            except OSError:
                pass
        stdout, stderr = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == exit_codes.OUTPUT_ERROR, stderr
    assert "output error" in stderr and "no space left on the device" in stderr and "Traceback" not in stderr
    assert re.search(r"the log streamed up to t = \d+\.\d{4} s is kept", stderr), stderr
    assert not (out / "log.npz").exists() and not list(out.glob(".log.npz.*"))
    log = load_log(out)
    assert log["actuation"].times[-1] >= t_seen - 1e-12
    assert all(s.values.shape[0] == log["actuation"].times.size for s in log.signals.values())


def _synthetic_log(samples: int, seed: int) -> SimulationLog:
    rng = np.random.default_rng(seed)
    times = np.arange(samples) * 0.005
    signals = {"actuation": Signal(times=times, values=rng.normal(size=(samples, 14)), unit="N·m",
                                   labels=[f"tau{j}" for j in range(14)])}
    return SimulationLog(signals=signals, scenario_name="synthetic", true_robot_parameters=np.ones(3),
                         true_load_parameters=np.ones(7), arm_names=["a", "b"], dofs=[7, 7])


def test_an_error_during_a_write_leaves_the_previous_file_intact(tmp_path):
    """atomic_write: an exception while writing keeps the previous file and leaves no temporary file."""
    path = tmp_path / "summary.json"
    path.write_text('{"previous": true}')
    with pytest.raises(RuntimeError, match="in the middle"):
        with atomic_write(path, "w") as f:
            f.write('{"new": ')
            raise RuntimeError("a failure in the middle of the write")
    assert path.read_text() == '{"previous": true}' and [p.name for p in tmp_path.iterdir()] == ["summary.json"]
    with atomic_write(path, "w") as f:
        f.write('{"new": true}')
    assert path.read_text() == '{"new": true}' and [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_a_full_disk_during_a_write_leaves_the_previous_file_intact(tmpfs):
    """save_npz on a full disk: OutputError; the previous log.npz still opens; no temporary file."""
    disk = tmpfs("tiny", "1m")
    previous = _synthetic_log(20, seed=1)
    previous.save_npz(disk / "log.npz")
    with pytest.raises(OutputError, match="no space left on the device"):
        _synthetic_log(20_000, seed=2).save_npz(disk / "log.npz")  # ~2 MB of incompressible values
    with np.load(disk / "log.npz") as data:
        np.testing.assert_array_equal(data["actuation/values"], previous["actuation"].values)
    assert sorted(p.name for p in disk.iterdir()) == ["log.npz"]


@pytest.fixture(scope="module")
def box():
    return load_scenario("two_iiwa_box")


def test_a_streamed_run_equals_the_in_memory_run(box, tmp_path):
    """stream=...: the same samples, bit for bit, read back as memory maps; the logger is
    emptied after every chunk; load_log, summarize and save_npz agree with the in-memory log."""
    sim = build_simulation(box)
    in_memory = run_simulation(sim, 0.3)
    simulator = sim.create_simulator()
    streamed = run_simulation(sim, 0.3, simulator=simulator, stream=tmp_path / "stream")
    sink = next(iter(sim.loggers.values())).sink
    assert sink.FindLog(simulator.get_context()).num_samples() == 0  # drained into the stream
    reread = load_log(tmp_path / "stream")
    assert streamed.status == reread.status == "completed" and reread.end_time == pytest.approx(0.3)
    for name, s in in_memory.signals.items():
        for other in (streamed, reread):
            assert isinstance(other[name].values, np.memmap)
            np.testing.assert_array_equal(other[name].times, s.times, err_msg=name)
            np.testing.assert_array_equal(other[name].values, s.values, err_msg=name)
            assert (other[name].unit, other[name].labels) == (s.unit, s.labels)
    a, b = summarize(in_memory), summarize(reread)
    for key in ("wall_time_s", "real_time_factor", "compile_s"):  # timing: differs from run to run
        a.pop(key), b.pop(key)
    assert a == b
    in_memory.save_npz(tmp_path / "a.npz")
    reread.save_npz(tmp_path / "b.npz")
    with np.load(tmp_path / "a.npz") as x, np.load(tmp_path / "b.npz") as y:
        assert x.files == y.files
        for key in x.files:
            if key not in ("meta/wall_time", "meta/compile_time"):
                np.testing.assert_array_equal(x[key], y[key], err_msg=key)
    thin = reread.decimated(10)
    assert thin.num_samples <= 11 and thin["actuation"].times[-1] == reread["actuation"].times[-1]
    np.testing.assert_array_equal(thin["actuation"].values[-1], reread["actuation"].values[-1])


def test_a_signal_during_a_library_run_stops_it_and_restores_the_handlers(box):
    """In Python: SIGTERM during run_simulation ends the run at the next step and returns the
    log (no exception); the caller's handlers are back afterwards. SIGINT is set to Python's
    own handler first: a process started in the background of a non-interactive shell
    inherits SIGINT ignored (SIG_IGN), and Python then leaves it so."""
    caught = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: caught.append(signum))
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        before = {s: signal.getsignal(s) for s in STOP_SIGNALS}
        sent = []

        def progress(t, duration):
            if t >= 0.1 - 1e-9 and not sent:
                sent.append(t)
                os.kill(os.getpid(), signal.SIGTERM)

        log = run_simulation(build_simulation(box), 0.5, progress=progress)
        assert re.fullmatch(r"interrupted at t = 0\.10\d\d s \(SIGTERM\)", log.status), log.status
        assert log.interrupted and log.interrupt_signal == "SIGTERM" and 0.1 < log.end_time < 0.11
        assert caught == [] and {s: signal.getsignal(s) for s in STOP_SIGNALS} == before
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        os.kill(os.getpid(), signal.SIGTERM)  # the caller's handler gets the next one
        assert caught == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)


def test_a_torque_bound_crossed_between_two_old_checks_is_caught_at_its_step():
    """The bound is checked at every plant step: a transient above it between two 0.1 s
    chunk ends (where the old checks looked, and saw nothing) stops the run at the step where
    it first crosses, naming the arm and the joint."""
    scenario = load_scenario("three_iiwa_plate")
    step = scenario.time_step
    reference = run_simulation(build_simulation(scenario, log_period=step), 0.5, max_torque=np.inf)
    t = reference["actuation"].times
    peak = np.abs(reference["actuation"].values).max(axis=1)
    on_chunk_end = np.isclose(t / 0.1, np.round(t / 0.1), atol=1e-9)
    assert peak.max() > peak[on_chunk_end].max(), "no torque transient between chunk ends in this scenario"
    bound = 0.5 * (peak.max() + peak[on_chunk_end].max())
    first = int(np.flatnonzero(peak > bound)[0])
    assert not on_chunk_end[first]
    log = run_simulation(build_simulation(scenario), 0.5, max_torque=bound)
    m = re.fullmatch(r"stopped: torque (-?\d+\.\d) on arm '(\w+)', joint '(iiwa_joint_\d)' exceeds the bound "
                     r"(\d+\.\d) at t = (\d+\.\d{4}) s"
                     r"(?:; its command .*)?(?:; the damping may be the cause.*)?",
                     log.status)  # + the gain hint, if any
    assert m, log.status
    assert float(m.group(5)) == pytest.approx(t[first], abs=1e-9) and log.end_time == pytest.approx(t[first])
    j = int(np.argmax(np.abs(reference["actuation"].values[first])))
    assert reference.joint_names[j] == f"{m.group(2)}/{m.group(3)}"
    assert float(m.group(1)) == pytest.approx(reference["actuation"].values[first, j], abs=0.051)
    assert log["actuation"].times[-1] == pytest.approx(t[first])  # the offending step is logged
    np.testing.assert_allclose(log["actuation"].values[-1], reference["actuation"].values[first], rtol=1e-12)


def test_the_step_monitor_reads_the_state_of_the_current_step(box):
    """The monitor reads [q; v] and [P̂; ∫e_f] through views of the context's storage: after
    every step they are the values Drake reports, and the checks see each step's time."""
    from coop_drake.app.step_checks import StepMonitor

    sim = build_simulation(box)
    simulator = sim.create_simulator()
    context = simulator.get_context()
    monitor = StepMonitor(sim, context, torque_bound=np.inf, max_grasp_drift=1.0)
    assert monitor._x is not None and monitor._xc is not None  # the copy-free path is the one in use
    plant_context = sim.handle.plant.GetMyContextFromRoot(context)
    controller_context = sim.controller.GetMyContextFromRoot(context)
    seen = []

    def check(root):
        seen.append(root.get_time())
        np.testing.assert_array_equal(monitor._x, sim.handle.plant.GetPositionsAndVelocities(plant_context))
        np.testing.assert_array_equal(monitor._xc, controller_context.get_continuous_state_vector().CopyToVector())
        return monitor(root)

    simulator.set_monitor(check)
    simulator.Initialize()
    simulator.AdvanceTo(0.02)
    assert seen == pytest.approx(np.arange(21) * box.time_step, abs=1e-12) and monitor.violation is None
    assert monitor.calls == 21


def _fast_scenario(tmp_path) -> Path:
    """The default scenario with its move squeezed into 0.4 s: joints exceed their speed limits."""
    data = yaml.safe_load(open(scenario_path("two_iiwa_box"), encoding="utf-8"))
    data["name"] = "two_iiwa_box_fast"
    data["trajectory"]["move_time"] = 0.4
    path = tmp_path / "fast.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_exit_codes_are_the_same_from_every_subcommand(tmp_path, capsys, box):
    # 1: usage errors (argparse's 2 is replaced), bad durations
    for argv in (["simulate", "--bogus"], ["no_such_command"], ["simulate", "--duration", "abc"], []):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == exit_codes.BAD_INPUT, argv
        capsys.readouterr()
    for value in ("inf", "nan", "0", "-1"):
        for command in (["simulate", "--output", str(tmp_path / "o")], ["faults", "--output", str(tmp_path / "f")],
                        ["experiment", "self_motion", "--output", str(tmp_path / "e")], ["bench"]):
            assert main([*command, "--duration", value]) == exit_codes.BAD_INPUT, (command, value)
            assert "--duration must be" in capsys.readouterr().err
    # from Python: a ValueError naming the argument
    sim = build_simulation(box)
    for kwargs, name in ((dict(duration=np.inf), "duration"), (dict(duration=0.0), "duration"),
                         (dict(duration=0.1, chunk=0.0), "chunk"), (dict(duration=0.1, chunk=np.nan), "chunk"),
                         (dict(duration="x"), "duration"), (dict(duration=0.1, max_torque=np.nan), "max_torque"),
                         (dict(duration=0.1, max_grasp_drift=0.0), "max_grasp_drift")):
        with pytest.raises(ValueError, match=f"^{name} must be"):
            run_simulation(sim, **kwargs)
    # 4: refused by the pre-flight (the replay exceeds a speed limit; nothing is run or written)
    out = tmp_path / "fast"
    assert main(["simulate", str(_fast_scenario(tmp_path)), "--duration", "0.3", "--quiet", "--output", str(out),
                 "--stop-at-speed-limit"]) == exit_codes.REFUSED
    assert "exceeds the velocity limit" in capsys.readouterr().err and not (out / "log.npz").exists()
    # 2: stopped by a divergence check (the log is still written); --no-check lets it run
    assert main(["simulate", str(_fast_scenario(tmp_path)), "--duration", "0.3", "--quiet", "--output", str(out),
                 "--stop-at-speed-limit", "--no-check"]) == exit_codes.STOPPED
    assert "coop-drake simulate: run stopped: speed " in capsys.readouterr().err
    assert str(np.load(out / "log.npz")["meta/status"]).startswith("stopped: speed ")
    # 0: completed
    assert main(["list"]) == exit_codes.COMPLETED


@pytest.mark.slow
def test_memory_stays_flat_over_a_long_streamed_run(tmp_path):
    """A 600 s `simulate` (issue #13's figure) streams its log: its resident memory grows by
    < 50 MB after start-up, while it simulates (measured: ~0.1 MB) and including the summary,
    plots and log.npz written afterwards (measured: ~25 MB at 30 s). Start-up includes
    matplotlib (~40 MB, imported before the run so a broken install fails before it); the
    code before the streamed log held every sample, +171 MB at 120 s."""
    out = tmp_path / "long"
    proc = _start_simulate(out, "600")
    simulating, afterwards = [], []
    try:
        _wait_for_progress(proc, out, 1.0)
        while proc.poll() is None:
            status = Path(f"/proc/{proc.pid}/status").read_text()
            rss = int(re.search(r"VmRSS:\s+(\d+) kB", status).group(1)) / 1024
            if afterwards or _streamed_time(out) >= 600.0 - 1e-9:  # (the stream is removed at the very end)
                afterwards.append(rss)
            else:
                simulating.append(rss)
            time.sleep(0.5)
    except (OSError, AttributeError):  # the process ended between two samples
        pass
    finally:
        stdout, stderr = proc.communicate(timeout=1800)
    assert proc.returncode == 0, stderr
    assert len(simulating) > 20
    assert max(simulating) - simulating[0] < 50.0, (simulating[0], max(simulating))
    assert afterwards, "no sample after the simulation: the post-processing was not measured"
    assert max(simulating + afterwards) - simulating[0] < 50.0, (simulating[0], max(afterwards))
