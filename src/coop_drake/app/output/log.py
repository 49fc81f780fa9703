"""The log data model of a run: :class:`Signal` (sample times, values, unit, labels),
:class:`SimulationLog` (every signal plus the facts needed to interpret them) and
:func:`load_log`, which reads a ``log.npz`` or a streamed log back.

A simulation (:func:`coop_drake.app.simulation.run_simulation`) and the hardware loop
(``coop-drake control``) both record one; the summary, the figures and the table read it.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from coop_drake.app.output.files import atomic_write
from coop_drake.app.output.log_stream import STREAM_FOLDER_NAME, is_log_stream, read_log_stream, row_blocks, write_npz
from coop_drake.errors import RunStopped


@dataclasses.dataclass
class Signal:
    """One logged signal: sample times (N,), values (N, width), unit and column labels.

    For a log read from a stream (:func:`load_log`, ``run_simulation(..., stream=...)``)
    ``values`` is a read-only ``np.memmap`` of the stream file: it is read from disk
    as it is used. :meth:`blocks` reads it in bounded blocks of rows.
    """

    times: np.ndarray
    values: np.ndarray
    unit: str
    labels: list[str]

    def blocks(self, rows: int | None = None):
        """Yields ``(times, values)`` in consecutive blocks of rows: the whole signal at
        once when it is in memory (unless ``rows`` is given), blocks of
        :data:`~coop_drake.app.output.log_stream.BLOCK_BYTES` read from the file when it
        is a memory-mapped stream."""
        first = 0
        for block in row_blocks(self.values, rows):
            m = block.shape[0]
            yield self.times[first:first + m], block
            first += m


@dataclasses.dataclass
class SimulationLog:
    """Everything a run recorded, plus the facts needed to interpret it.

    Attributes:
        signals: name -> :class:`Signal`.
        scenario_name: the scenario's name.
        true_robot_parameters, true_load_parameters: P_r, P_o of the simulated plant.
        arm_names, dofs: arm names and n_i.
        status: ``"completed"``, ``"stopped: <reason>"`` (a divergence check or an
            error inside the diagram), ``"interrupted at t = … s (SIGINT)"`` (a stop
            signal), or, for a streamed log whose run has not finished (still going,
            or killed), ``"unfinished: …"``.
        end_time: simulated time reached (s).
        wall_time: wall-clock time of the run (s), without the time spent compiling
            kernels during it (that is in ``compile_time``).
        compile_time: wall-clock seconds this process spent compiling the package's
            numba kernels for this run (at import, at build and during its steps) and
            not charged to an earlier run of the process
            (:func:`coop_drake.numerics.kernel_cache.claim_compile_seconds`): 0.0 when
            every kernel came from the cache. None of it is in ``wall_time``.
        effort_limits: (n,) the plant's actuator effort limits in the stacked
            joint order (N·m or N; inf where unlimited), None if unknown. The
            plant clamps the commanded torque (``actuation``) to ±these.
        events: what happened during the run besides the loop itself, e.g.
            ``"t = 0.5000 s: payload mass x1.5 (5 kg -> 7.5 kg)"``.
        joint_names: (n,) ``arm/joint`` names in the stacked joint order (the
            arm's name from the scenario, the joint's from the model), None if unknown.
        velocity_limits: (n,) the models' joint speed limits in the stacked order
            (rad/s or m/s; inf where unlimited), None if unknown.
        interrupt_signal: ``"SIGINT"``, ``"SIGTERM"`` or ``"SIGHUP"`` for a run a stop
            signal ended, else None.
        wrench_measured_at_start: True if the first sample already holds a measured
            wrist wrench (a hardware loop, which starts on a complete set of wrist
            messages); False for a simulation (see :meth:`first_measured_sample`).
    """

    signals: dict
    scenario_name: str
    true_robot_parameters: np.ndarray
    true_load_parameters: np.ndarray
    arm_names: list
    dofs: list
    status: str = "completed"
    end_time: float = 0.0
    wall_time: float = 0.0
    compile_time: float = 0.0
    effort_limits: np.ndarray | None = None
    events: list = dataclasses.field(default_factory=list)
    joint_names: list | None = None
    velocity_limits: np.ndarray | None = None
    interrupt_signal: str | None = None
    wrench_measured_at_start: bool = False

    def __getitem__(self, name: str) -> Signal:
        return self.signals[name]

    @property
    def stopped(self) -> bool:
        """True if the run ended before its duration (see ``status``)."""
        return self.status != "completed"

    @property
    def interrupted(self) -> bool:
        """True if a stop signal (SIGINT, SIGTERM, SIGHUP) ended the run."""
        return self.interrupt_signal is not None

    def raise_if_stopped(self) -> SimulationLog:
        """Returns the log of a completed run; raises :class:`~coop_drake.errors.RunStopped`
        (carrying this log, with everything recorded up to the stop) otherwise."""
        if self.stopped:
            raise RunStopped(f"run of {self.scenario_name!r} {self.status}", log=self)
        return self

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.end_time / self.wall_time if self.wall_time > 0 else math.nan

    @property
    def num_samples(self) -> int:
        """Samples per signal (every signal shares the sample times)."""
        return int(next(iter(self.signals.values())).times.shape[0]) if self.signals else 0

    @property
    def last_sample_time(self) -> float:
        """The time of the last sample (NaN for an empty log)."""
        return float(next(iter(self.signals.values())).times[-1]) if self.num_samples else math.nan

    def first_measured_sample(self) -> int:
        """Index of the first sample that holds a measured wrist wrench: every maximum of a
        run counts from it (:func:`coop_drake.app.output.reporting.summarize`, hence the sweeps'
        and ``tune``'s metrics, and the experiments' tables).

        The wrist sensors report the weld reaction forces of the discrete plant's last step
        (:mod:`coop_drake.systems.wrist_sensor`). The sample at the start is logged before
        the first step: its F_e is the tools' weight alone (no grasp force), so e_f = −F_I,d
        there (10 N on two_iiwa_box) and the torque of that sample is computed from it.
        Every later sample follows at least one step (the plant's update at t_0 runs before
        time advances). A log whose first sample holds a measured wrench
        (``wrench_measured_at_start``) counts from 0. ``num_samples`` if no sample holds one
        (a run stopped at its start): its maxima are then empty.
        """
        if self.wrench_measured_at_start or not self.num_samples:
            return 0
        times = next(iter(self.signals.values())).times
        return int(np.searchsorted(times, times[0], side="right"))  # the first t > t_0 (times ascend)

    def metadata(self) -> dict:
        """The ``meta/...`` entries of ``log.npz`` (and of a stream's header), as arrays."""
        data = {
            "scenario": np.array(self.scenario_name),
            "status": np.array(self.status),
            "end_time": np.array(self.end_time),
            "wall_time": np.array(self.wall_time),
            "compile_time": np.array(self.compile_time),
            "arm_names": np.array(self.arm_names),
            "dofs": np.array(self.dofs),
            "true_robot_parameters": np.asarray(self.true_robot_parameters, dtype=float),
            "true_load_parameters": np.asarray(self.true_load_parameters, dtype=float),
        }
        if self.effort_limits is not None:
            data["effort_limits"] = np.asarray(self.effort_limits, dtype=float)
        data["events"] = np.array(list(self.events), dtype=str)
        if self.joint_names is not None:
            data["joint_names"] = np.array(list(self.joint_names), dtype=str)
        if self.velocity_limits is not None:
            data["velocity_limits"] = np.asarray(self.velocity_limits, dtype=float)
        if self.interrupt_signal is not None:
            data["interrupt_signal"] = np.array(self.interrupt_signal)
        if self.wrench_measured_at_start:
            data["wrench_measured_at_start"] = np.array(True)
        return data

    def save_npz(self, path) -> None:
        """Writes every signal as ``<name>/t``, ``<name>/values`` plus units, labels and metadata.

        ``path`` (``.npz`` is appended if missing, as numpy does) is written
        atomically (:func:`coop_drake.app.output.files.atomic_write`): after a failure,
        e.g. a full disk, the previous file is intact. A streamed log is copied
        block by block (it is never read into memory whole). ``path`` may also be
        a binary file object.

        Raises:
            OutputError: the file could not be written.
        """
        data = {}
        for name, s in self.signals.items():
            data[f"{name}/t"] = s.times
            data[f"{name}/values"] = s.values
            data[f"{name}/unit"] = np.array(s.unit)
            data[f"{name}/labels"] = np.array(s.labels)
        data.update({f"meta/{k}": v for k, v in self.metadata().items()})
        if hasattr(path, "write"):
            write_npz(path, data)
            return
        path = str(path) if str(path).endswith(".npz") else f"{path}.npz"
        with atomic_write(path) as f:
            write_npz(f, data)

    def to_pandas(self, signals=None):
        """The log as one tidy ``pandas.DataFrame`` (columns time, signal, component,
        value, unit): see :func:`coop_drake.app.output.log_table.log_to_pandas` (pandas is
        the optional extra ``coop_drake[data]``, imported only here)."""
        from coop_drake.app.output.log_table import log_to_pandas

        return log_to_pandas(self, signals)

    def decimated(self, max_samples: int, names=None) -> SimulationLog:
        """This log with its signals (those in ``names``, default all) thinned to at
        most ``max_samples`` samples (every k-th sample, the last one always kept) and
        held in memory; the log itself when it has no more samples than that (e.g. for
        plots of a long run)."""
        n = self.num_samples
        if n <= max_samples:
            return self
        stride = int(math.ceil(n / max_samples))
        keep = np.unique(np.append(np.arange(0, n, stride), n - 1))
        signals = {}
        for name, s in self.signals.items():
            if names is not None and name not in names:
                continue
            values = np.empty((keep.size, *s.values.shape[1:]), dtype=s.values.dtype)
            first, filled = 0, 0
            for _, block in s.blocks():
                m = block.shape[0]
                inside = keep[(keep >= first) & (keep < first + m)] - first
                values[filled:filled + inside.size] = block[inside]
                first, filled = first + m, filled + inside.size
            signals[name] = Signal(times=np.asarray(s.times)[keep], values=values, unit=s.unit, labels=s.labels)
        return dataclasses.replace(self, signals=signals)


def load_log(path) -> SimulationLog:
    """Reads a run's log: a ``log.npz``, a streamed log folder (finished or not, e.g.
    of a run that was killed), or an output folder holding either.

    In an output folder the newer of ``log.npz`` and ``log.stream`` is read (a run
    that is going, or was killed, has only its stream, or a stream newer than an
    earlier run's ``log.npz``). A streamed log's signals are read-only memory maps
    (read from disk as used). For a run that has not finished, ``status`` is
    ``"unfinished: …"`` and ``end_time`` is the time of its last sample.

    Raises:
        FileNotFoundError: no log at ``path``.
    """
    p = Path(path)
    if p.is_dir():
        if is_log_stream(p):
            return log_from_stream(p)
        npz, stream = p / "log.npz", p / STREAM_FOLDER_NAME
        stream_ok = is_log_stream(stream)
        if npz.is_file() and not (stream_ok and (stream / "header.json").stat().st_mtime > npz.stat().st_mtime):
            return log_from_npz(npz)
        if stream_ok:
            return log_from_stream(stream)
        raise FileNotFoundError(f"{p} holds no log (neither log.npz nor a streamed log {STREAM_FOLDER_NAME}/)")
    if p.is_file():
        return log_from_npz(p)
    raise FileNotFoundError(f"no log at {p}")


def log_from_npz(path) -> SimulationLog:
    """The log in the ``log.npz`` at ``path`` (:meth:`SimulationLog.save_npz`)."""
    with np.load(path) as data:
        keys = set(data.files)
        meta = {k[len("meta/"):]: data[k] for k in keys if k.startswith("meta/")}
        names = [k[: -len("/values")] for k in data.files if k.endswith("/values") and not k.startswith("meta/")]
        signals = {n: Signal(times=data[f"{n}/t"], values=data[f"{n}/values"], unit=str(data[f"{n}/unit"]),
                             labels=[str(x) for x in data[f"{n}/labels"]]) for n in names}
    return _log_with_meta(signals, {k: (v.tolist() if v.ndim else v.item()) for k, v in meta.items()})


def log_from_stream(folder) -> SimulationLog:
    """The log streamed into ``folder`` (:mod:`coop_drake.app.output.log_stream`); its signals are
    read-only memory maps, and a run that has not finished gets ``status = "unfinished: …"``."""
    stream = read_log_stream(folder)
    times = stream["times"]
    signals = {n: Signal(times=times, values=v, unit=u, labels=labels)
               for n, (v, u, labels) in stream["signals"].items()}
    meta = dict(stream["meta"])
    status = stream["status"]
    meta.update(status=status["status"], end_time=status["end_time"], wall_time=status["wall_time"],
                events=status.get("events", []), interrupt_signal=status.get("interrupt_signal"))
    if not status.get("finished", False):
        last = float(times[-1]) if times.size else 0.0
        meta.update(status=f"unfinished: the log ends at t = {last:.4f} s (the run is still going, or was killed)",
                    end_time=last)
    return _log_with_meta(signals, meta)


def _log_with_meta(signals: dict, meta: dict) -> SimulationLog:
    """A SimulationLog from signals and the metadata of an npz or a stream header."""
    def optional_array(key):
        return None if meta.get(key) is None else np.asarray(meta[key], dtype=float)

    return SimulationLog(
        signals=signals, scenario_name=str(meta.get("scenario", "")),
        true_robot_parameters=np.asarray(meta.get("true_robot_parameters", []), dtype=float),
        true_load_parameters=np.asarray(meta.get("true_load_parameters", []), dtype=float),
        arm_names=[str(a) for a in meta.get("arm_names", [])], dofs=[int(d) for d in meta.get("dofs", [])],
        status=str(meta.get("status", "completed")), end_time=float(meta.get("end_time", 0.0)),
        wall_time=float(meta.get("wall_time", 0.0)), compile_time=float(meta.get("compile_time", 0.0)),
        effort_limits=optional_array("effort_limits"),
        events=[str(e) for e in meta.get("events", [])],
        joint_names=None if meta.get("joint_names") is None else [str(j) for j in meta["joint_names"]],
        velocity_limits=optional_array("velocity_limits"), interrupt_signal=meta.get("interrupt_signal"),
        wrench_measured_at_start=bool(meta.get("wrench_measured_at_start", False)),
    )
