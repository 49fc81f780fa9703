"""The streamed log of a run: written as the run goes, readable at every moment.

A run streaming into ``FOLDER`` (``run_simulation(..., stream=FOLDER)``; the command
line uses ``DIR/log.stream``) writes there:

* ``header.json`` — written first (atomically): the format tag
  (:data:`STREAM_FORMAT`), each signal's file, width, unit and column labels, and
  the run's metadata (scenario, arm names, dofs, true parameters, effort and
  velocity limits, joint names, log period).
* ``t.npy`` — the sample times (N,), and one ``<signal>.npy`` per signal (N, width).
  Each is an ordinary ``.npy`` file (float64, C order) with a fixed 128-byte header
  that is rewritten in place after every appended block: the data of a block is
  written first, then the header's row count. So ``numpy.load`` opens any of them
  at any moment; a process killed between the two writes leaves a few unannounced
  rows at the end, which numpy ignores.
* ``status.json`` — replaced atomically after every block: ``status``
  (``"running"`` until the run ends, then its final status), ``end_time``
  (simulated time reached), ``wall_time``, ``events``, ``samples``, ``finished``.

The run appends a block every ``chunk`` of simulated time (0.1 s by default), so a
run killed at any moment (even by SIGKILL) keeps its log up to at most one chunk
before the kill. The files of a killed run may differ by one block in length;
:func:`read_log_stream` trims them to the same number of rows.
:func:`coop_drake.app.simulation.load_log` reads a streamed log (finished or not)
or a ``log.npz`` into a :class:`~coop_drake.app.simulation.SimulationLog`.

:func:`write_npz` writes a ``.npz`` archive (as ``numpy.savez_compressed``) one block
of rows at a time, so that a long streamed log converts without being read into
memory at once; :func:`row_blocks` reads an array (a memory-mapped stream file is
read with ordinary file reads) in blocks of rows.
"""

from __future__ import annotations

import json
import os
import struct
import zipfile
from pathlib import Path

import numpy as np

from coop_drake.app.output.files import atomic_write_text
from coop_drake.app.output.log_checks import LogError, check_format, describe_read_error, read_json, regular_file

#: The ``format`` entry of a stream's ``header.json``.
STREAM_FORMAT = "coop_drake.log_stream/1"
#: Bytes of every stream file's .npy header (magic, length, dict, padding): data starts here.
NPY_HEADER_BYTES = 128
#: Bytes per block (at least 64 rows) when a memory-mapped stream file is read in blocks.
BLOCK_BYTES = 2**20
HEADER_FILE, STATUS_FILE, TIMES_FILE = "header.json", "status.json", "t.npy"
#: The streamed log's folder inside a ``coop-drake simulate`` output folder.
STREAM_FOLDER_NAME = "log.stream"


def _npy_header(rows: int, width: int | None) -> bytes:
    """A .npy version 1.0 header of exactly :data:`NPY_HEADER_BYTES` for float64 (rows, width) or (rows,)."""
    shape = (rows,) if width is None else (rows, width)
    text = f"{{'descr': '<f8', 'fortran_order': False, 'shape': {shape!r}, }}"
    text = text.ljust(NPY_HEADER_BYTES - 10 - 1) + "\n"
    if len(text) != NPY_HEADER_BYTES - 10:
        raise ValueError(f"a stream file of shape {shape} does not fit a {NPY_HEADER_BYTES}-byte header")
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text.encode("latin1")


def _pwrite_all(fd: int, data: bytes, offset: int) -> None:
    view = memoryview(data)
    while view:
        written = os.pwrite(fd, view, offset)
        view, offset = view[written:], offset + written


class GrowingNpy:
    """A float64 ``.npy`` file that grows by whole rows and is a valid ``.npy`` at every moment.

    :meth:`append` writes rows after the announced ones; :meth:`commit` then
    rewrites the header's row count in place (one small write).

    Attributes:
        path: the file.
        width: columns per row (None: a vector).
        rows: rows announced in the header.
    """

    def __init__(self, path, width: int | None):
        self.path = Path(path)
        self.width = width
        self.rows = 0
        self._pending = 0
        self._row_bytes = 8 * (1 if width is None else int(width))
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)  # None: closed
        _pwrite_all(self._fd, _npy_header(0, width), 0)

    def append(self, rows: np.ndarray) -> None:
        """Writes ``rows`` ((m, width) or (m,)) after the rows written so far (not yet announced)."""
        data = np.ascontiguousarray(rows, dtype="<f8")
        m = data.shape[0]
        if m == 0:
            return
        offset = NPY_HEADER_BYTES + (self.rows + self._pending) * self._row_bytes
        assert self._fd is not None, f"{self.path}: appended to after close()"
        _pwrite_all(self._fd, data.tobytes(), offset)
        self._pending += m

    def commit(self) -> None:
        """Announces the appended rows in the header."""
        if self._pending:
            assert self._fd is not None, f"{self.path}: committed to after close()"
            _pwrite_all(self._fd, _npy_header(self.rows + self._pending, self.width), 0)
            self.rows += self._pending
            self._pending = 0

    def close(self) -> None:
        """Commits and closes the file."""
        if self._fd is not None:
            try:
                self.commit()
                os.fsync(self._fd)
            finally:
                os.close(self._fd)
                self._fd = None


def _json_value(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.generic,)):
        return x.item()
    return x


class LogStreamWriter:
    """Writes a run's streamed log into a folder (see the module docstring).

    Args:
        folder: the stream folder (created; stream files of an earlier run in it are replaced).
        columns: signal name -> (first row in the logger's data, width, unit, labels).
        meta: the run's metadata (JSON-serialisable values or numpy arrays).
    """

    def __init__(self, folder, columns: dict, meta: dict):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        _remove_stream_files(self.folder)
        self._columns = {name: (slice(start, start + width), width) for name, (start, width, _, _) in columns.items()}
        header = {
            "format": STREAM_FORMAT,
            "times_file": TIMES_FILE,
            "signals": {name: {"file": f"{name}.npy", "width": int(width), "unit": unit, "labels": list(labels)}
                        for name, (_, width, unit, labels) in columns.items()},
            "meta": {k: _json_value(v) for k, v in meta.items()},
        }
        self._times = GrowingNpy(self.folder / TIMES_FILE, None)
        self._files = {name: GrowingNpy(self.folder / f"{name}.npy", width)
                       for name, (_, width) in self._columns.items()}
        self.write_status("running", 0.0, 0.0, [])
        atomic_write_text(self.folder / HEADER_FILE, json.dumps(header, indent=1, allow_nan=True) + "\n")
        self.samples = 0

    def append(self, times: np.ndarray, data: np.ndarray) -> None:
        """Appends samples: ``times`` (m,), ``data`` (m, all logged columns); every file
        gets its data first, then every header its new row count."""
        if len(times) == 0:
            return
        for name, (rows, _) in self._columns.items():
            self._files[name].append(data[:, rows])
        self._times.append(times)
        for f in self._files.values():
            f.commit()
        self._times.commit()
        self.samples += len(times)

    def write_status(self, status: str, end_time: float, wall_time: float, events, finished: bool = False,
                     interrupt_signal: str | None = None, durable: bool = True) -> None:
        """Replaces ``status.json`` atomically (``durable=False``: without an fsync, see
        :func:`coop_drake.app.output.atomic_write`; for the status of a running log)."""
        atomic_write_text(self.folder / STATUS_FILE, json.dumps({
            "status": status, "end_time": float(end_time), "wall_time": float(wall_time), "events": list(events),
            "samples": int(getattr(self, "samples", 0)), "finished": bool(finished),
            "interrupt_signal": interrupt_signal,
        }, indent=1) + "\n", durable=durable)

    def close(self) -> None:
        """Closes every file (committed and fsync'ed)."""
        for f in [self._times, *self._files.values()]:
            f.close()


def _remove_stream_files(folder: Path) -> None:
    """Removes the files of an earlier stream in ``folder`` (those its header lists; nothing else)."""
    header = folder / HEADER_FILE
    if is_log_stream(folder):
        data = json.loads(header.read_text())
        names = [data.get("times_file", TIMES_FILE)] + [s["file"] for s in data.get("signals", {}).values()]
        for name in names:
            if "/" not in name and name.endswith(".npy"):
                (folder / name).unlink(missing_ok=True)
    for name in (HEADER_FILE, STATUS_FILE):
        (folder / name).unlink(missing_ok=True)


def is_log_stream(folder) -> bool:
    """True if ``folder`` holds a streamed log (its ``header.json`` names :data:`STREAM_FORMAT`)."""
    path = Path(folder) / HEADER_FILE
    if not path.is_file():
        return False
    try:
        return json.loads(path.read_text()).get("format") == STREAM_FORMAT
    except (OSError, ValueError):
        return False


def _stream_file(folder: Path, header_path: Path, entry, what: str) -> Path:
    """A stream file the header names: a plain ``.npy`` name inside the folder."""
    if not isinstance(entry, str) or not entry.endswith(".npy") or Path(entry).name != entry or entry.startswith("."):
        raise LogError(f"{header_path}: {what} names the file {entry!r}, not a .npy file in the stream's folder: "
                       "the header is damaged")
    return folder / entry


def _stream_rows(path: Path, width: int | None) -> int:
    """The rows a stream file announces in its header, checked against its layout and its size:
    every announced row must be there (a killed run leaves unannounced rows, never missing ones)."""
    size = regular_file(path, "stream file")
    shape_text = "(rows,)" if width is None else f"(rows, {width})"
    try:
        with open(path, "rb") as f:
            version = np.lib.format.read_magic(f)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, fortran, dtype = read(f)
            data_start = f.tell()
    except OSError as err:
        raise LogError(f"{path}: cannot be read: {describe_read_error(err)}") from None
    except ValueError as err:
        raise LogError(f"{path}: not a .npy file ({err}; {size} bytes): the stream file is damaged") from None
    expected = (1,) if width is None else (2,)
    if dtype != np.dtype("<f8") or fortran or len(shape) != expected[0] or (width is not None and shape[1] != width):
        raise LogError(f"{path}: a {dtype} array of shape {shape}; the stream's header makes it float64 {shape_text}")
    row_bytes = 8 * (1 if width is None else int(width))
    present = (size - data_start) // row_bytes if row_bytes else shape[0]
    if shape[0] > present:
        raise LogError(f"{path}: its header announces {shape[0]} rows but the file holds {max(present, 0)}: a "
                       "truncated block (the file was cut short, e.g. copied incompletely or its disk filled up)")
    return int(shape[0])


def _open_rows(path: Path, rows: int, width: int | None) -> np.ndarray:
    """The first ``rows`` rows of a stream file, memory-mapped (read-only)."""
    if rows == 0:
        return np.zeros((0,) if width is None else (0, width))
    return np.load(path, mmap_mode="r")[:rows]


def _header_signals(header_path: Path, header: dict) -> dict:
    """``{name: (file name, width, unit, labels)}`` of a stream's header, checked."""
    signals = header.get("signals")
    if not isinstance(signals, dict) or not signals:
        raise LogError(f"{header_path}: no 'signals' table (name -> file, width, unit, labels): the header is damaged")
    out = {}
    for name, s in signals.items():
        what = f"signal {name!r}"
        if not isinstance(s, dict) or not {"file", "width", "unit", "labels"} <= set(s):
            raise LogError(f"{header_path}: {what} lacks one of file, width, unit, labels: the header is damaged")
        width, labels = s["width"], s["labels"]
        if isinstance(width, bool) or not isinstance(width, int) or width < 1:
            raise LogError(f"{header_path}: {what} has width {width!r}, not a positive whole number")
        if not isinstance(labels, list) or len(labels) != width or not isinstance(s["unit"], str):
            raise LogError(f"{header_path}: {what}: its unit must be a text and its labels {width} texts")
        out[name] = (s["file"], width, s["unit"], [str(x) for x in labels])
    return out


def read_log_stream(folder) -> dict:
    """Reads a streamed log, finished or not.

    Returns:
        ``{"times": (N,) array, "signals": {name: (values (N, width) read-only
        memory map, unit, labels)}, "meta": dict, "status": dict}`` with N the
        number of rows present in every file. ``status["finished"]`` is False for
        a run that is still going or was killed; its ``status`` is then
        ``"running"``.

    Raises:
        FileNotFoundError: ``folder`` holds no streamed log (no ``header.json``).
        LogError: it is not one this version reads: its header or status is not
            JSON or has another (e.g. a newer) format, a file it names is missing,
            damaged, of another layout or cut short (rows announced but not there).
    """
    folder = Path(folder)
    header_path = folder / HEADER_FILE
    if not header_path.exists():
        raise FileNotFoundError(f"{folder} holds no streamed log (no {HEADER_FILE})")
    header = read_json(header_path, "stream's header")
    check_format(header_path, header.get("format"), STREAM_FORMAT)
    status_path = folder / STATUS_FILE
    if status_path.exists():
        status = read_json(status_path, "stream's status")
    else:  # replaced atomically, so only missing if killed before the first one
        status = {"status": "running", "end_time": 0.0, "wall_time": 0.0, "events": [], "finished": False}
    meta = header.get("meta", {})
    if not isinstance(meta, dict):
        raise LogError(f"{header_path}: its 'meta' entry is not an object: the header is damaged")
    specs = _header_signals(header_path, header)
    times_path = _stream_file(folder, header_path, header.get("times_file", TIMES_FILE), "times_file")
    signal_paths = {name: _stream_file(folder, header_path, f, f"signal {name!r}")
                    for name, (f, _, _, _) in specs.items()}
    n = min([_stream_rows(times_path, None)] + [_stream_rows(signal_paths[name], specs[name][1]) for name in specs])
    times = np.array(_open_rows(times_path, n, None))
    signals = {name: (_open_rows(signal_paths[name], n, width), unit, labels)
               for name, (_, width, unit, labels) in specs.items()}
    return {"times": times, "signals": signals, "meta": meta, "status": status}


def row_blocks(array, rows: int | None = None):
    """Yields ``array`` in consecutive blocks of rows (in memory: views of it).

    A memory-mapped stream file (``np.memmap`` with a file name) is read with
    ordinary file reads of ``rows`` rows (default: about :data:`BLOCK_BYTES`), so
    the process's memory stays bounded; an in-memory array is yielded whole unless
    ``rows`` is given.
    """
    filename = getattr(array, "filename", None) if isinstance(array, np.memmap) else None
    if filename and array.flags.c_contiguous:
        total = array.shape[0]
        row_shape = array.shape[1:]
        per_row = int(np.prod(row_shape, dtype=np.int64))
        rows = max(64, BLOCK_BYTES // max(1, per_row * array.itemsize)) if rows is None else int(rows)
        with open(filename, "rb") as f:
            f.seek(_memmap_data_offset(array))
            for first in range(0, total, rows):
                m = min(rows, total - first)
                block = np.fromfile(f, dtype=array.dtype, count=m * per_row)
                yield block.reshape((m, *row_shape))
        return
    array = np.asarray(array)
    if rows is None or array.shape[0] <= rows:
        yield array
        return
    for first in range(0, array.shape[0], int(rows)):
        yield array[first:first + int(rows)]


def _memmap_data_offset(array: np.memmap) -> int:
    """The file offset of ``array[0]`` for a memory map opened by ``np.load`` (possibly sliced)."""
    base = array
    while isinstance(base.base, np.memmap):
        base = base.base
    # np.load maps the file from its header's end: offset is where element 0 of the full map lives.
    return int(array.offset + (array.__array_interface__["data"][0] - base.__array_interface__["data"][0]))


def write_npz(file, arrays: dict) -> None:
    """Writes ``arrays`` (key -> array) as a compressed ``.npz`` (like
    ``numpy.savez_compressed``), each array one block of rows at a time (see
    :func:`row_blocks`), so a memory-mapped stream is never read whole.

    Args:
        file: a path or a binary file object (e.g. from
            :func:`coop_drake.app.output.atomic_write`).
        arrays: key -> array; a key becomes the member ``key.npy``.
    """
    with zipfile.ZipFile(file, mode="w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
        for key, value in arrays.items():
            with zf.open(f"{key}.npy", "w", force_zip64=True) as member:
                if isinstance(value, np.memmap) and value.ndim >= 1 and value.dtype.kind == "f":
                    header = {"descr": np.lib.format.dtype_to_descr(value.dtype), "fortran_order": False,
                              "shape": tuple(int(s) for s in value.shape)}
                    np.lib.format.write_array_header_1_0(member, header)
                    for block in row_blocks(value):
                        member.write(np.ascontiguousarray(block).tobytes())
                else:
                    np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)
