"""Data out of a run and figures redrawn from a saved log (issue 17): ``coop-drake plot`` on a
saved, an interrupted (SIGINT) and a killed (SIGKILL, stream only) run, ``--csv``,
``SimulationLog.to_pandas`` and ``load_log``, ``coop-drake --version``."""

from __future__ import annotations

import csv
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_reliability import CLI, _start_simulate, _wait_for_progress

import coop_drake
from coop_drake.app import exit_codes
from coop_drake.app.cli import main
from coop_drake.app.output.figures import FIGURES, standard_figures
from coop_drake.app.output.log_stream import STREAM_FOLDER_NAME
from coop_drake.app.output.log_table import TIDY_COLUMNS, component_units
from coop_drake.app.simulation import SimulationLog, build_simulation, load_log, run_simulation
from coop_drake.config.scenario import load_scenario


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("saved")
    assert main(["simulate", "--duration", "0.2", "--quiet", "--csv", "--output", str(out)]) == exit_codes.COMPLETED
    return out


def _redrawn(folder: Path, before: dict | None = None) -> dict:
    stamps = {name: (folder / name).stat().st_mtime_ns for name in FIGURES}
    if before is not None:
        assert all(stamps[n] > before.get(n, -1) for n in FIGURES), (stamps, before)
    assert all((folder / name).stat().st_size > 10_000 for name in FIGURES)
    return stamps


def test_version_has_one_source():
    from importlib.metadata import version

    assert version("coop_drake") == coop_drake.__version__
    run = subprocess.run([*CLI, "--version"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and run.stdout.strip() == f"coop-drake {coop_drake.__version__}"


def test_plot_redraws_a_saved_run(saved_run, tmp_path):
    for name in FIGURES:
        (saved_run / name).unlink()
    assert main(["plot", str(saved_run)]) == exit_codes.COMPLETED
    _redrawn(saved_run)
    # into another folder, from the log.npz itself
    assert main(["plot", str(saved_run / "log.npz"), "--output", str(tmp_path / "figs")]) == exit_codes.COMPLETED
    _redrawn(tmp_path / "figs")


def test_plot_without_a_log_is_bad_input(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == exit_codes.BAD_INPUT
    err = capsys.readouterr().err
    assert "coop-drake plot:" in err and "holds no log" in err and "Traceback" not in err


def test_plot_redraws_an_interrupted_and_a_killed_run(tmp_path):
    """Real runs stopped by SIGINT (log.npz of the run up to the stop) and by SIGKILL (only the
    streamed log.stream/, unfinished): ``coop-drake plot`` (a child process) redraws every figure
    of each, and the figures end at the log's last sample."""
    procs = {sig: _start_simulate(tmp_path / sig.name) for sig in (signal.SIGINT, signal.SIGKILL)}
    try:
        for sig, proc in procs.items():
            _wait_for_progress(proc, tmp_path / sig.name, 0.3)
            proc.send_signal(sig)
        for proc in procs.values():
            proc.communicate(timeout=240)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
    assert procs[signal.SIGINT].returncode == exit_codes.interrupted(signal.SIGINT)
    assert procs[signal.SIGKILL].returncode == -signal.SIGKILL
    interrupted, killed = tmp_path / "SIGINT", tmp_path / "SIGKILL"
    assert (interrupted / "log.npz").is_file() and not (killed / "log.npz").exists()
    assert (killed / STREAM_FOLDER_NAME).is_dir() and not any((killed / n).exists() for n in FIGURES)
    before = {n: (interrupted / n).stat().st_mtime_ns for n in FIGURES}  # written by the interrupted run
    for folder, stamps in ((interrupted, before), (killed, {})):
        run = subprocess.run([*CLI, "plot", str(folder)], capture_output=True, text=True, timeout=240)
        assert run.returncode == 0, run.stderr
        assert "wrote 4 file(s)" in run.stdout
        _redrawn(folder, stamps)
        log = load_log(folder)
        assert log.interrupted if folder is interrupted else log.status.startswith("unfinished")
        for name, fig in standard_figures(log).items():
            ends = {float(line.get_xdata()[-1]) for a in fig.axes for line in a.get_lines()
                    if len(line.get_xdata()) > 1 and line.get_transform() == a.transData}  # not the limits
            assert max(ends) == pytest.approx(log.last_sample_time), name


def test_load_log_returns_what_the_run_returned(saved_run):
    log = load_log(saved_run)
    assert type(log) is SimulationLog
    sim = build_simulation(load_scenario("two_iiwa_box"))
    live = run_simulation(sim, 0.2)
    assert type(live) is SimulationLog and set(live.signals) == set(log.signals)
    for name, s in live.signals.items():
        assert np.array_equal(s.values, log[name].values) and s.labels == log[name].labels and s.unit == log[name].unit
    assert log.arm_names == live.arm_names and log.joint_names == live.joint_names


def test_csv_is_the_tidy_table_with_exact_values(saved_run):
    log = load_log(saved_run)
    with open(saved_run / "log.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == TIDY_COLUMNS
    rows = rows[1:]
    assert len(rows) == sum(s.values.shape[0] * s.values.shape[1] for s in log.signals.values())
    by_signal: dict = {}
    for t, name, component, value, unit in rows:
        by_signal.setdefault(name, []).append((float(t), component, float(value), unit))
    assert set(by_signal) == set(log.signals)
    for name, entries in by_signal.items():
        s = log[name]
        n, w = s.values.shape
        assert [e[1] for e in entries[:w]] == list(s.labels)
        assert np.array_equal(np.array([e[2] for e in entries]).reshape(n, w), s.values)  # repr round-trips
        assert np.array_equal(np.array([e[0] for e in entries]).reshape(n, w)[:, 0], s.times)
        assert [e[3] for e in entries[:w]] == component_units(name, s)


def test_component_units(saved_run):
    log = load_log(saved_run)
    assert component_units("load_state",
                           log["load_state"]) == ["quaternion"] * 4 + ["m"] * 3 + ["rad/s"] * 3 + ["m/s"] * 3
    units = component_units("internal_force", log["internal_force"])
    assert units == (["N"] * 3 + ["N·m"] * 3) * len(log.arm_names)
    P = component_units("parameter_estimates", log["parameter_estimates"])
    labels = log["parameter_estimates"].labels
    assert {u for u, label in zip(P, labels) if label.endswith(".m") or label == "P_o/m"} == {"kg"}
    assert {u for u, label in zip(P, labels) if label.rsplit(".", 1)[-1] in ("hx", "hy", "hz")} == {"kg·m"}
    assert {u for u, label in zip(P, labels) if "I" in label.rsplit("/", 1)[-1].rsplit(".", 1)[-1]} == {"kg·m²"}
    n = sum(log.dofs)
    assert component_units("arm_state", log["arm_state"])[:n] == ["rad"] * n
    assert component_units("weight", log["weight"]) == ["1", "1/s"]


def test_to_pandas_is_tidy(saved_run):
    pd = pytest.importorskip("pandas", reason="SimulationLog.to_pandas needs the optional extra coop_drake[data]")
    log = load_log(saved_run)
    df = log.to_pandas()
    assert tuple(df.columns) == TIDY_COLUMNS
    assert len(df) == sum(s.values.size for s in log.signals.values())
    tau = df[df["signal"] == "actuation"].pivot(index="time", columns="component", values="value")
    s = log["actuation"]
    assert np.array_equal(tau[s.labels].to_numpy(), s.values) and np.array_equal(tau.index.to_numpy(), s.times)
    assert set(df.loc[df["signal"] == "actuation", "unit"]) == {s.unit}
    sub = log.to_pandas(signals=["load_pose_error"])
    assert set(sub["signal"]) == {"load_pose_error"} and set(sub["unit"]) == {"m", "rad"}
    assert isinstance(sub["signal"].dtype, pd.CategoricalDtype)
    with pytest.raises(KeyError, match="no signal"):
        log.to_pandas(signals=["nope"])


def test_to_pandas_without_pandas_names_the_extra(saved_run, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # as if pandas were not installed
    with pytest.raises(ModuleNotFoundError, match=r"coop_drake\[data\]"):
        load_log(saved_run).to_pandas()
