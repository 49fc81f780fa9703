"""The control loop's log, streamed as the loop runs (``coop-drake control --output DIR``).

The same crash-safe streamed log as ``simulate`` writes
(:mod:`coop_drake.app.output.log_stream`, in ``DIR/log.stream``): the loop's samples (one
every log period of control time) are kept in memory only until the next block, which is
appended every :data:`STREAM_CHUNK` s of control time, so a ``control`` killed at any moment
(even by SIGKILL) keeps its log up to at most one block before the kill;
:func:`coop_drake.load_log` reads ``DIR`` then. When the loop ends (its duration, a stop,
SIGINT/SIGTERM/SIGHUP) the stream is closed with the run's status and converted into
``DIR/log.npz`` (a :class:`~coop_drake.app.output.log.SimulationLog` with the simulation's
signal names, units and labels), and the stream is removed.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from coop_drake.app.output.files import OutputFolder, check_free_space, describe_os_error, prepare_output_folder
from coop_drake.app.output.log import SimulationLog, log_from_stream
from coop_drake.app.output.log_stream import STREAM_FOLDER_NAME, LogStreamWriter, is_log_stream
from coop_drake.errors import OutputError
from coop_drake.law.signals import SignalDimensions, signal

#: The signals of the loop's log: rows of :data:`coop_drake.law.signals.SIGNALS` (the same
#: units and labels as a simulation's log).
HARDWARE_LOGGED_SIGNALS = ("arm_state", "actuation", "load_pose_error", "measured_wrenches")
#: Control time (s) between two blocks appended to the stream: what a SIGKILL may lose at most.
STREAM_CHUNK = 0.05
#: The files ``control`` writes into its output folder.
CONTROL_FILES = ("log.npz", "timing.json")


def prepare_control_output(path) -> OutputFolder:
    """Checks and locks ``control``'s output folder before the loop starts
    (:func:`~coop_drake.app.output.files.prepare_output_folder`: not a file, writable, not in
    use by another run, ``log.npz`` / ``timing.json`` not folders, ``log.stream`` not a file;
    and 16 MB free), and that it holds no stream of an earlier run that did not end (a
    killed run's log, which the new run would replace). Raises OutputError naming the path."""
    folder = prepare_output_folder(path, files=CONTROL_FILES, folders=(STREAM_FOLDER_NAME,))
    try:
        check_free_space(folder.path, 0)
        stream = folder.path / STREAM_FOLDER_NAME
        if is_log_stream(stream):  # a run that did not end (killed): its log is all there is of it
            raise OutputError(f"{stream} holds the streamed log of an earlier run that did not end (killed?); "
                              "coop_drake.load_log reads it: move it away, or choose another --output")
    except OutputError:
        folder.close()
        raise
    return folder


class ControlLog:
    """The loop's samples, streamed into ``folder/log.stream`` (see the module docstring).

    Args:
        folder: the output folder (checked and locked by the caller).
        meta: the log's metadata (:meth:`SimulationLog.metadata` of a log without samples).
        arm_names, dofs: the arms (for the signals' widths and labels).
        log_period: control time between samples (recorded in the stream's header).
    """

    def __init__(self, folder: Path, meta: dict, arm_names, dofs, log_period: float):
        self.folder = Path(folder)
        self.stream = self.folder / STREAM_FOLDER_NAME
        dims = SignalDimensions(tuple(arm_names), tuple(dofs))
        columns, start = {}, 0
        for name in HARDWARE_LOGGED_SIGNALS:
            spec = signal(name)
            width = spec.size(dims)
            columns[name] = (start, width, spec.unit, spec.labels(dims))
            start += width
        self.width = start
        meta = {k: v for k, v in meta.items() if k not in ("status", "end_time", "wall_time", "compile_time", "events")}
        meta["log_period"] = log_period
        try:
            self.writer = LogStreamWriter(self.stream, columns, meta)
        except OSError as err:
            raise OutputError(f"cannot start the streamed log in {self.stream}: {describe_os_error(err)}") from None
        self._times: list[float] = []
        self._rows: list[np.ndarray] = []
        self.last_time = 0.0
        self._flushed_to = -np.inf

    def add(self, t: float, *values) -> None:
        """One sample at control time ``t``: the signals of :data:`HARDWARE_LOGGED_SIGNALS`, in order."""
        self._times.append(t)
        self._rows.append(np.concatenate(values))
        self.last_time = t

    def due(self, t: float) -> bool:
        """True when the samples held reach :data:`STREAM_CHUNK` past the last block."""
        return bool(self._times) and t - self._flushed_to >= STREAM_CHUNK - 1e-9

    def flush(self, wall: float) -> None:
        """Appends the samples held to the stream and updates its status (``running``)."""
        if not self._times:
            return
        try:
            self.writer.append(np.array(self._times), np.array(self._rows).reshape(len(self._times), self.width))
            self.writer.write_status("running", self.last_time, wall, [], durable=False)
        except OSError as err:
            raise OutputError(f"cannot write the streamed log in {self.stream}: {describe_os_error(err)}") from None
        self._flushed_to = self._times[-1]
        self._times.clear()
        self._rows.clear()

    @property
    def empty(self) -> bool:
        """True while no sample has been logged (the loop never started)."""
        return not self._times and self.writer.samples == 0

    def discard(self) -> None:
        """Closes and removes the stream of a run that logged nothing: an earlier run's
        ``log.npz`` in the folder stays as it is."""
        try:
            self.writer.close()
        except OSError:
            pass
        shutil.rmtree(self.stream, ignore_errors=True)

    def finish(self, status: str, wall: float, interrupt_signal: str | None = None) -> SimulationLog:
        """Closes the stream with the run's final status and writes ``log.npz`` from it (the
        stream is then removed); returns the log. An OutputError keeps the stream."""
        self.flush(wall)
        try:
            self.writer.write_status(status, self.last_time, wall, [], finished=True,
                                     interrupt_signal=interrupt_signal)
            self.writer.close()
        except OSError as err:
            raise OutputError(f"cannot close the streamed log in {self.stream}: {describe_os_error(err)}") from None
        log = log_from_stream(self.stream)
        try:
            log.save_npz(self.folder / "log.npz")
        except OutputError as e:
            raise OutputError(f"{e}; the streamed log {self.stream} is kept (coop_drake.load_log reads it)") from e
        shutil.rmtree(self.stream, ignore_errors=True)  # log.npz holds it all now
        return log
