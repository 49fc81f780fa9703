"""``coop-drake sweep`` / ``tune`` on real Dask: a ``dask scheduler`` and a ``dask worker``
started as processes, the default local cluster, SIGKILL and resume, the hard and the
soft trial timeouts, an unreachable scheduler, the Optuna study, the notebook.

Needs the optional extra ``coop_drake[sweep]``; skipped (with the reason) without it."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from coop_drake.app.sweeps.commands import missing_sweep_modules
from coop_drake.app.sweeps.trial import TIMING_METRICS

MISSING = missing_sweep_modules()
pytestmark = pytest.mark.skipif(bool(MISSING), reason=f"needs the extra coop_drake[sweep] (missing: {MISSING})")

REPO = Path(__file__).resolve().parents[1]
DASK = Path(sys.executable).parent / "dask"
#: The summary's timing figures differ from run to run; every other number is deterministic.
TIMING = TIMING_METRICS

SMALL_SPEC = """
scenario: two_iiwa_box
duration: 0.15
axes:
  controller.gamma: [1.0, 3.0]
  faults.wrench_noise_std[0]: [0.0, 2.0]
seeds: [4]
timeout_s: 120
outputs: [log]
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cli(*args, timeout=600, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "coop_drake.app.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, **kwargs)


def _summaries(folder: Path) -> dict:
    """trial key (16 hex) -> summary.json without the timing figures."""
    out = {}
    for path in sorted((folder / "trials").glob("*/summary.json")):
        summary = json.loads(path.read_text())
        out[path.parent.name] = {k: v for k, v in summary.items() if k not in TIMING}
    return out


def _table(folder: Path):
    """The results table, read from one snapshot of its bytes: pyarrow opens a path more
    than once (its footer, then its pages), and a running sweep may replace the file in
    between (atomically, but the two opens would see two tables)."""
    import io

    import pandas as pd

    data = (folder / "results.parquet").read_bytes()
    return pd.read_parquet(io.BytesIO(data)).sort_values("key").reset_index(drop=True)


@pytest.fixture
def dask_cluster(tmp_path):
    """A real ``dask scheduler`` and ``dask worker`` (one process, one thread) on a free port."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = [open(tmp_path / name, "w") for name in ("scheduler.log", "worker.log")]
    procs = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=logs[0], stderr=subprocess.STDOUT, start_new_session=True)]
    deadline = time.monotonic() + 60
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            assert time.monotonic() < deadline, (tmp_path / "scheduler.log").read_text()
            time.sleep(0.2)
    procs.append(subprocess.Popen([str(DASK), "worker", address, "--nworkers", "1", "--nthreads", "1",
                                   "--no-dashboard"], stdout=logs[1], stderr=subprocess.STDOUT,
                                  start_new_session=True))
    try:
        yield address
    finally:
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        for f in logs:
            f.close()


def test_scheduler_local_cluster_and_serial_agree_to_the_bit(tmp_path, dask_cluster):
    from coop_drake.app.sweeps.spec import load_spec
    from coop_drake.app.sweeps.trial import run_trial

    spec_file = tmp_path / "small.yaml"
    spec_file.write_text(SMALL_SPEC)
    remote, local = tmp_path / "remote", tmp_path / "local"
    run = _cli("sweep", spec_file, "--scheduler", dask_cluster, "--output", remote, "--quiet")
    assert run.returncode == 0, run.stderr
    assert "4 trials recorded (4 completed)" in run.stdout
    run = _cli("sweep", spec_file, "--workers", 2, "--output", local, "--plot", "--quiet")
    assert run.returncode == 0, run.stderr
    assert (local / "sweep_heatmap.png").stat().st_size > 0 and (local / "sweep_scatter.png").stat().st_size > 0

    spec = load_spec(spec_file)
    serial = {}
    for trial in spec.trials():
        answer = run_trial({"scenario_yaml": trial.scenario_yaml, "timeout_s": spec.timeout_s})
        serial[trial.key[:16]] = {k: v for k, v in answer["summary"].items() if k not in TIMING}
    remote_summaries, local_summaries = _summaries(remote), _summaries(local)
    assert len(serial) == 4 and set(remote_summaries) == set(local_summaries) == set(serial)
    for key, expected in serial.items():
        assert expected["status"] == "completed"
        assert remote_summaries[key] == expected, key  # every float equal: same bits
        assert local_summaries[key] == expected, key
    a, b = _table(remote), _table(local)
    deterministic = [c for c in a.columns if c not in TIMING + ("trial_wall_s",)]
    assert a[deterministic].equals(b[deterministic])
    noisy = a[a["faults.wrench_noise_std[0]"] == 2.0]
    assert len(noisy) == 2 and (noisy["seed"] == 4).all()
    for key in serial:  # the requested per-trial log, written from the bytes the worker sent back
        assert (remote / "trials" / key / "log.npz").stat().st_size > 0
    csv = (remote / "results.csv").read_text().splitlines()
    assert len(csv) == 5 and csv[0].startswith("trial,key,seed,controller.gamma,faults.wrench_noise_std[0],status")


def test_sigkill_mid_sweep_then_resume_runs_only_the_missing_trials(tmp_path):
    spec_file = tmp_path / "six.yaml"
    spec_file.write_text("""
scenario: two_iiwa_box
duration: 0.4
axes:
  controller.gamma: [1.0, 1.5, 2.0, 2.5, 3.0, 3.5]
timeout_s: 120
""")
    out = tmp_path / "out"
    args = [sys.executable, "-m", "coop_drake.app.cli", "sweep", str(spec_file), "--workers", "1", "--output",
            str(out), "--quiet"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 300
    try:
        while True:  # wait until two trials are in the table, then kill the whole process group
            assert proc.poll() is None, proc.communicate()
            if (out / "results.parquet").is_file() and len(_table(out)) >= 2:
                break
            assert time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    before = _table(out)
    assert 2 <= len(before) < 6
    run = _cli("sweep", spec_file, "--workers", 1, "--output", out, "--quiet")
    assert run.returncode == 0, run.stderr
    assert f"6 trials, {len(before)} already recorded" in run.stdout
    assert f"running {6 - len(before)} on" in run.stdout
    after = _table(out)
    assert len(after) == 6 and sorted(after["trial"]) == list(range(6)) and after["key"].is_unique
    assert (after["status"] == "completed").all()
    kept = after[after["key"].isin(before["key"])].reset_index(drop=True)
    assert kept.equals(before)  # their timings too: those trials were not run again
    run = _cli("sweep", spec_file, "--workers", 1, "--output", out, "--quiet")
    assert run.returncode == 0 and "6 already recorded" in run.stdout and "running 0\n" in run.stdout
    assert _table(out).equals(after)


def test_unreachable_scheduler_is_reported_after_the_connect_timeout(tmp_path):
    """The client gives up after its own connect timeout (5 s), not Dask's default (30 s):
    checked with a timeout of 0.5 s against a Dask default raised to 600 s (a hang would
    meet the 600 s; no figure here depends on the machine's speed)."""
    import dask

    from coop_drake.app.sweeps.engine import dask_client
    from coop_drake.errors import SweepError

    address = f"tcp://127.0.0.1:{_free_port()}"
    with pytest.raises(SweepError, match=r"cannot reach the Dask scheduler at 'tcp://127.0.0.1:\d+' within 5 s"):
        with dask_client(address):
            pass
    with dask.config.set({"distributed.comm.timeouts.connect": "600s"}):
        t0 = time.monotonic()
        with pytest.raises(SweepError, match="within 0.5 s"):
            with dask_client(address, connect_timeout=0.5):
                pass
        assert time.monotonic() - t0 < 300  # the given timeout applied, not the 600 s default
    spec_file = tmp_path / "small.yaml"
    spec_file.write_text(SMALL_SPEC)
    run = _cli("sweep", spec_file, "--scheduler", address, "--output", tmp_path / "out", timeout=600)
    assert run.returncode == 1, run.stderr
    assert f"cannot reach the Dask scheduler at '{address}'" in run.stderr and "start one with" in run.stderr.lower()
    assert "Traceback" not in run.stderr
    assert not (tmp_path / "out" / "results.parquet").exists()


def test_a_stuck_trial_process_is_killed_at_the_hard_limit():
    from coop_drake.app.sweeps.runner import TrialRunner

    runner = TrialRunner()
    try:
        answer = runner.run({"sleep_s": 60}, 1.0)  # blocks in C, past any per-step check
        assert answer["status"].startswith("timed out: no answer within the hard limit of 1 s")
        assert runner.pid is None
        answer = runner.run({"scenario_yaml": "scenario: [", "timeout_s": 10}, 60)  # a new runner answers
        assert answer["status"].startswith("error: ") and "not valid YAML" in answer["status"]
        pid = runner.pid
        assert pid is not None
    finally:
        runner.close()
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_the_wall_clock_budget_ends_a_trial_at_a_step_with_its_log():
    from coop_drake.app.sweeps.spec import load_spec
    from coop_drake.app.sweeps.trial import run_trial

    (trial,) = load_spec("gain_grid").trials()[:1]
    # 1 ms: used up by the build on any machine, so the run stops at its first step (a budget
    # meant to end mid-run would end it at a time that depends on the machine's speed)
    answer = run_trial({"scenario_yaml": trial.scenario_yaml, "timeout_s": 0.001})
    assert (
        answer["status"].startswith("timed out: at t = ") and "wall-clock budget of 0.001 s used up" in answer["status"]
    )
    summary = answer["summary"]
    assert 0 < summary["simulated_time_s"] < 3.0 and summary["samples"] > 0
    assert summary["status"] == answer["status"]


def test_tune_finds_a_feasible_best_scenario_and_resumes(tmp_path):
    from coop_drake.config.scenario import load_scenario

    spec_file = tmp_path / "tune.yaml"
    spec_file.write_text("""
scenario: two_iiwa_box
duration: 0.1
timeout_s: 120
tune:
  metric: rms_position_error_m
  parameters:
    controller.gamma: {low: 0.5, high: 8.0, log: true}
    controller.mu: {low: -4.0, high: -0.1}
  constraints:
    completed: true
    below: {max_internal_force_error_N: 100.0}
  seed: 1
""")
    out = tmp_path / "tune"
    run = _cli("tune", spec_file, "--trials", 3, "--workers", 2, "--output", out, "--quiet")
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout[run.stdout.index("{"):run.stdout.index("\nbest scenario")])
    assert result["trials"] == 3 and result["feasible"] >= 1
    best = load_scenario(out / "best_scenario.yaml")
    assert best.controller.gamma == result["best"]["params"]["controller.gamma"]
    assert best.controller.mu == result["best"]["params"]["controller.mu"]
    first = _table(out)
    assert len(first) == 3 and sorted(first["optuna_trial"]) == [0, 1, 2]
    run = _cli("tune", spec_file, "--trials", 5, "--workers", 2, "--output", out, "--quiet")
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout[run.stdout.index("{"):run.stdout.index("\nbest scenario")])
    assert result["trials"] == 5
    after = _table(out)
    assert len(after) == 5 and sorted(after["optuna_trial"]) == [0, 1, 2, 3, 4]
    assert after[after["key"].isin(first["key"])].reset_index(drop=True).equals(first)


def test_sweeps_notebook_executes(tmp_path, monkeypatch):
    import nbformat
    from nbclient import NotebookClient

    monkeypatch.setenv("COOP_DRAKE_NOTEBOOK_DURATION", "0.1")
    monkeypatch.setenv("COOP_DRAKE_NOTEBOOK_OUTPUT", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(REPO / "notebooks" / "sweeps.ipynb", as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert len([o for o in outputs if "image/png" in o.get("data", {})]) >= 2  # the heat map and the scatter
    assert (tmp_path / "results.parquet").is_file()


def test_sweep_benchmark_reports_throughput_and_overhead():
    from coop_drake.app.sweeps.bench import sweep_throughput

    result = sweep_throughput(trials=2, duration=0.05, workers=(1, 2), rounds=1)
    assert [r["workers"] for r in result["runs"]] == [1, 2]
    for run in result["runs"]:
        assert run["trials"] == run["completed"] == 2
        assert run["trials_per_minute"] > 0 and run["simulation_s"] > 0 and run["in_runner_overhead_s"] > 0
    assert result["speedup_2_over_1"] > 0 and "per_trial_overhead_beyond_simulation_s" in result
