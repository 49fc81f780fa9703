"""The log data model of a run: :class:`Signal` (sample times, values, unit, labels),
:class:`SimulationLog` (every signal plus the facts needed to interpret them) and
:func:`load_log`, which reads a ``log.npz`` or a streamed log back.

A simulation (:func:`coop_drake.app.simulation.run_simulation`) and the hardware loop
(``coop-drake control``) both record one; the summary, the figures and the table read it.
"""

from __future__ import annotations

import dataclasses
import math
import os
import zipfile
import zlib
from pathlib import Path

import numpy as np

from coop_drake.app.output.files import atomic_write, available_memory_bytes
from coop_drake.app.output.log_checks import (
    NPZ_FORMAT,
    LogError,
    check_dimensions,
    check_format,
    check_npz_members,
    check_same_samples,
    check_signal_arrays,
    check_times,
    describe_read_error,
    meta_value,
    regular_file,
)
from coop_drake.app.output.log_stream import (
    HEADER_FILE,
    STREAM_FOLDER_NAME,
    TIMES_FILE,
    read_log_stream,
    row_blocks,
    write_npz,
)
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
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"the log of {self.scenario_name!r} has no signal {name!r}; it has "
                           f"{', '.join(self.signals) or 'none'}") from None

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
        data["meta/format"] = np.array(NPZ_FORMAT)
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
    of a run that was killed), or an output folder holding either (``simulate``'s,
    ``control``'s, a sweep trial's folder).

    In an output folder the newer of ``log.npz`` and ``log.stream`` is read (a run
    that is going, or was killed, has only its stream, or a stream newer than an
    earlier run's ``log.npz``). A streamed log's signals are read-only memory maps
    (read from disk as used). For a run that has not finished, ``status`` is
    ``"unfinished: …"`` and ``end_time`` is the time of its last sample.

    The log holds the signals its run logged (a ``control`` log fewer than a
    simulation's); everything read is checked first
    (:mod:`~coop_drake.app.output.log_checks`).

    Raises:
        FileNotFoundError: nothing at ``path``.
        LogError: ``path`` holds no log, or not one this version reads (an empty,
            damaged or half-written file, another program's ``.npz``, a newer
            format, arrays that disagree, times that are not finite): the message
            names the file and what is wrong.
    """
    p = Path(path)
    try:
        os.lstat(p)
    except FileNotFoundError:
        raise FileNotFoundError(f"{p}: no such file or folder (no log there)") from None
    except OSError as err:  # a name too long, a folder on the way not searchable, ...
        raise LogError(f"{p}: cannot be read: {describe_read_error(err)}") from None
    if not p.is_dir():
        return log_from_npz(p)
    if (p / HEADER_FILE).exists():
        return log_from_stream(p)
    npz, stream = p / "log.npz", p / STREAM_FOLDER_NAME
    if npz.is_dir():
        raise LogError(f"{npz}: a folder, not a log file (a run's log.npz is a file)")
    has_npz, has_stream = npz.exists() or npz.is_symlink(), (stream / HEADER_FILE).exists()
    if has_npz and has_stream:
        try:
            newer_stream = (stream / HEADER_FILE).stat().st_mtime > npz.stat().st_mtime
        except OSError:  # log.npz a dangling link: the stream is the log
            newer_stream = True
        return log_from_stream(stream) if newer_stream else log_from_npz(npz)
    if has_npz:
        return log_from_npz(npz)
    if has_stream:
        return log_from_stream(stream)
    raise LogError(_no_log_in(p))


def _no_log_in(folder: Path) -> str:
    """Why ``folder`` holds no log, and where the log would be."""
    stream = folder / STREAM_FOLDER_NAME
    if stream.is_dir():
        return (f"{stream}: a streamed log folder without its {HEADER_FILE} (the run was killed before it began "
                "logging, or the folder is damaged): no log to read")
    if (folder / "summary.json").is_file() and (folder / "scenario.yaml").is_file():
        return (f"{folder}: a sweep trial's folder without a log.npz: the sweep keeps a trial's log only when its "
                "spec's outputs include log (outputs: [log])")
    if (folder / "trials").is_dir() and any((folder / n).exists() for n in ("results.csv", "results.parquet")):
        return (f"{folder}: a sweep's output folder; each trial's log is in {folder / 'trials'}/<key>/log.npz "
                "(when the spec's outputs include log)")
    return f"{folder}: holds no log (neither log.npz nor a streamed log {STREAM_FOLDER_NAME}/)"


def _npz_member(path: Path, data, key: str) -> np.ndarray:
    try:
        return data[key]
    except ValueError as err:  # an object array (pickled) or a damaged .npy header
        raise LogError(f"{path}: member {key!r} cannot be read ({err}): not an array coop_drake writes") from None
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError) as err:
        raise LogError(f"{path}: member {key!r} is damaged ({type(err).__name__}: {err}): the file is truncated "
                       "or corrupt") from None
    except MemoryError:
        raise LogError(f"{path}: member {key!r} declares more values than this machine's memory holds: a damaged "
                       "or forged archive") from None


def log_from_npz(path) -> SimulationLog:
    """The log in the ``log.npz`` at ``path`` (:meth:`SimulationLog.save_npz`), checked
    (:func:`load_log`)."""
    path = Path(path)
    size = regular_file(path)
    if size == 0:
        raise LogError(f"{path}: the file is empty (0 bytes): not a log (a run killed before it wrote its log "
                       f"leaves its {STREAM_FOLDER_NAME}/ instead)")
    try:
        with open(path, "rb") as f:
            magic = f.read(6)
        zip_ok = zipfile.is_zipfile(path)
    except OSError as err:
        raise LogError(f"{path}: cannot be read: {describe_read_error(err)}") from None
    if not zip_ok:
        if magic.startswith(b"PK"):
            raise LogError(f"{path}: a truncated or damaged zip archive ({size} bytes; half-written?): not a "
                           "readable log.npz")
        if magic == b"\x93NUMPY":
            raise LogError(f"{path}: a single numpy array (.npy), not a log.npz archive")
        raise LogError(f"{path}: not a log.npz (not a numpy .npz archive: {size} bytes of another kind of file)")
    _check_unpacked_size(path)
    try:
        data = np.load(path, allow_pickle=False)
    except (ValueError, zipfile.BadZipFile, zlib.error, EOFError, OSError) as err:
        raise LogError(f"{path}: a damaged archive ({type(err).__name__}: {err})") from None
    with data:
        files = list(data.files)
        check_npz_members(path, files)
        if "meta/format" in files:
            check_format(path, str(_npz_member(path, data, "meta/format")), NPZ_FORMAT)
        meta = {}
        for key in files:
            if key.startswith("meta/") and key != "meta/format":
                value = _npz_member(path, data, key)
                meta[key[len("meta/"):]] = value.tolist() if value.ndim else value.item()
        names = [k[: -len("/values")] for k in files if k.endswith("/values") and not k.startswith("meta/")]
        if not names:
            raise LogError(f"{path}: a coop_drake log without any signal (no <signal>/values member)")
        signals = {}
        for n in names:
            missing = [f"{n}/{part}" for part in ("t", "unit", "labels") if f"{n}/{part}" not in files]
            if missing:
                raise LogError(f"{path}: signal {n!r} lacks {', '.join(missing)}: a damaged log")
            times, values = _npz_member(path, data, f"{n}/t"), _npz_member(path, data, f"{n}/values")
            unit, labels = _npz_member(path, data, f"{n}/unit"), _npz_member(path, data, f"{n}/labels")
            if unit.ndim or labels.ndim != 1 or unit.dtype.kind != "U" or labels.dtype.kind not in "U":
                raise LogError(f"{path}: signal {n!r}: its unit or labels are not text")
            label_texts = [str(x) for x in labels]
            check_signal_arrays(path, n, times, values, str(unit), label_texts)
            check_times(path, f"signal {n!r}", times)
            signals[n] = Signal(times=times.astype(float, copy=False), values=values.astype(float, copy=False),
                                unit=str(unit), labels=label_texts)
    return _checked(path, signals, meta)


def _check_unpacked_size(path: Path) -> None:
    """Refuses an archive whose members unpack to more than the memory available (a log.npz is
    read into memory whole; a zip bomb would exhaust it)."""
    try:
        with zipfile.ZipFile(path) as zf:
            unpacked = sum(info.file_size for info in zf.infolist())
    except (OSError, ValueError, zipfile.BadZipFile):
        return  # no size to compare (np.load then reports what is wrong with the archive)
    available = available_memory_bytes()
    if available is None:
        return
    if unpacked > available:
        raise LogError(f"{path}: its arrays unpack to {unpacked / 1e9:.1f} GB, more than the {available / 1e9:.1f} "
                       "GB of memory available: not read (a log that large is read from its log.stream/)")


def log_from_stream(folder) -> SimulationLog:
    """The log streamed into ``folder`` (:mod:`coop_drake.app.output.log_stream`); its signals are
    read-only memory maps, and a run that has not finished gets ``status = "unfinished: …"``."""
    stream = read_log_stream(folder)
    times = stream["times"]
    check_times(Path(folder) / TIMES_FILE, "the sample times", times)
    signals = {n: Signal(times=times, values=v, unit=u, labels=labels)
               for n, (v, u, labels) in stream["signals"].items()}
    meta = dict(stream["meta"])
    status = stream["status"]
    meta.update(status=status.get("status", "running"), end_time=status.get("end_time", 0.0),
                wall_time=status.get("wall_time", 0.0), events=status.get("events", []),
                interrupt_signal=status.get("interrupt_signal"))
    if not status.get("finished", False):
        last = float(times[-1]) if times.size else 0.0
        meta.update(status=f"unfinished: the log ends at t = {last:.4f} s (the run is still going, or was killed)",
                    end_time=last)
    return _checked(Path(folder) / HEADER_FILE, signals, meta)


def _checked(where: Path, signals: dict, meta: dict) -> SimulationLog:
    """The log of ``signals`` and ``meta``, its metadata and signals checked against each other."""
    check_same_samples(where, signals)
    log = _log_with_meta(where, signals, meta)
    check_dimensions(where, log)
    return log


def _text_list(x) -> list:
    if isinstance(x, (str, bytes)) or not isinstance(x, (list, tuple)):
        raise TypeError("not a list")
    return [str(a) for a in x]


def _int_list(x) -> list:
    out = []
    for d in x if isinstance(x, (list, tuple)) else [x]:
        if isinstance(d, (bool, str)) or not float(d).is_integer():
            raise ValueError("not an integer")
        out.append(int(d))
    return out


def _float_array(x) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim > 1:
        raise ValueError("not a vector")
    return a.reshape(-1)


def _log_with_meta(where, signals: dict, meta: dict) -> SimulationLog:
    """A SimulationLog from signals and the metadata of an npz or a stream header (each field
    converted, or a LogError naming it)."""
    def get(key, convert, default):
        return meta_value(where, meta, key, convert, default)

    optional = lambda key: get(key, _float_array, None)  # noqa: E731
    return SimulationLog(
        signals=signals, scenario_name=get("scenario", str, ""),
        true_robot_parameters=get("true_robot_parameters", _float_array, np.zeros(0)),
        true_load_parameters=get("true_load_parameters", _float_array, np.zeros(0)),
        arm_names=get("arm_names", _text_list, []), dofs=get("dofs", _int_list, []),
        status=get("status", str, "completed"), end_time=get("end_time", float, 0.0),
        wall_time=get("wall_time", float, 0.0), compile_time=get("compile_time", float, 0.0),
        effort_limits=optional("effort_limits"),
        events=get("events", _text_list, []),
        joint_names=get("joint_names", _text_list, None),
        velocity_limits=optional("velocity_limits"), interrupt_signal=get("interrupt_signal", str, None),
        wrench_measured_at_start=get("wrench_measured_at_start", bool, False),
    )
