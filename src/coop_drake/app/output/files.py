"""Output locations, checked before a run, and atomic file writes.

* :func:`prepare_output_folder` checks an output folder before anything runs (it
  is not a file nor below one, it can be created and written, its file system is
  not read-only, the files a command writes there are not folders) and locks it
  (``fcntl.flock`` on ``.coop-drake.lock`` in the folder) so that two runs cannot
  write into the same folder at once. The lock is released when the returned
  :class:`OutputFolder` is closed or the process ends.
* :func:`check_free_space` refuses a run whose outputs would not fit
  (``shutil.disk_usage``).
* :func:`check_output_file` checks a single output file (``--html``, ``--json``).
* :func:`atomic_write` writes a file so that readers see either the previous file
  or the complete new one: a temporary file in the same folder, flushed and
  fsync'ed, then ``os.replace`` d over the target. A failure (a full disk, an
  exception, a signal) removes the temporary file and leaves the previous one.

Every problem raises :class:`~coop_drake.errors.OutputError` naming the path.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
from pathlib import Path

from coop_drake.errors import OutputError

#: The lock file :func:`prepare_output_folder` holds in an output folder.
LOCK_FILE_NAME = ".coop-drake.lock"
#: Free space always kept in reserve beyond a run's estimated outputs (bytes).
FREE_SPACE_MARGIN = 16 * 2**20
_UMASK = os.umask(0o022)
os.umask(_UMASK)


def describe_os_error(err: OSError) -> str:
    """A short reason for an OSError: ``the file system is read-only``, ``permission denied``, ..."""
    if err.errno == errno.EROFS:
        return "the file system is read-only"
    if err.errno in (errno.EACCES, errno.EPERM):
        return "permission denied"
    if err.errno == errno.ENOSPC:
        return "no space left on the device"
    if err.errno == errno.ENOTDIR:
        return "a part of the path is a file, not a folder"
    return err.strerror or str(err)


def _existing_file_above(path: Path) -> Path | None:
    """The first component of ``path`` (itself included) that exists and is not a folder."""
    for p in reversed([path, *path.parents]):
        try:
            if p.exists() and not p.is_dir():
                return p
        except OSError:  # e.g. a name too long: creating the folder then says so
            return None
    return None


def _probe_writable(folder: Path, what: str) -> None:
    """Creates, writes and removes a small file in ``folder`` (the real test: permissions,
    read-only mounts, a full disk and ACLs all show up here)."""
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".coop-drake-probe-", delete=True) as f:
            f.write(b"\0" * 4096)
            f.flush()
            os.fsync(f.fileno())
    except OSError as err:
        raise OutputError(f"{what} {folder} is not writable: {describe_os_error(err)}") from None


class OutputFolder:
    """A checked and locked output folder (from :func:`prepare_output_folder`).

    Attributes:
        path: the folder.
    """

    def __init__(self, path: Path, lock_fd: int | None):
        self.path = path
        self._lock_fd = lock_fd

    def close(self) -> None:
        """Releases the lock (the lock file stays: removing it would race with a waiting run)."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # closing the descriptor releases the flock
            self._lock_fd = None

    def __enter__(self) -> OutputFolder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _lock(folder: Path) -> int:
    import fcntl

    path = folder / LOCK_FILE_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as err:
        raise OutputError(f"cannot create the lock file {path}: {describe_os_error(err)}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as err:
        holder = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
        os.close(fd)
        if err.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            who = f" (process {holder})" if holder else ""
            raise OutputError(
                f"output folder {folder} is in use by another coop-drake run{who}; "
                "wait for it to finish or choose another --output"
            ) from None
        raise OutputError(f"cannot lock {path}: {describe_os_error(err)}") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd


def prepare_output_folder(path, *, files=(), folders=(), lock: bool = True) -> OutputFolder:
    """Checks (and creates) an output folder before a run; locks it.

    Args:
        path: the folder.
        files: names of files the command will write there: each must not exist as
            a folder (an atomic replace could not overwrite it).
        folders: names of sub-folders the command will write: each must not exist
            as a file.
        lock: take the folder's lock (another run into the same folder is refused).

    Returns:
        The :class:`OutputFolder` (close it, or use it as a context manager, to
        release the lock).

    Raises:
        OutputError: ``path`` is a file or below a file, cannot be created or
            written (permissions, read-only file system, full disk), one of
            ``files`` is a folder, one of ``folders`` is a file, or another run
            holds the lock.
    """
    folder = Path(path)
    blocker = _existing_file_above(folder)
    if blocker == folder:
        raise OutputError(f"output folder {folder} exists and is a file, not a folder")
    if blocker is not None:
        raise OutputError(f"output folder {folder} is below {blocker}, which is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"cannot create the output folder {folder}: {describe_os_error(err)}") from None
    _probe_writable(folder, "output folder")
    for name in files:
        if (folder / name).is_dir():
            raise OutputError(f"{folder / name} is a folder; the run writes a file there (remove or rename it)")
    for name in folders:
        p = folder / name
        if p.exists() and not p.is_dir():
            raise OutputError(f"{p} is a file; the run writes a folder there (remove or rename it)")
    return OutputFolder(folder, _lock(folder) if lock else None)


def check_output_file(path, what: str = "output file") -> Path:
    """Checks that ``path`` can be written as a file (its folder is created).

    Raises:
        OutputError: ``path`` is a folder, below a file, or its folder is not writable.
    """
    p = Path(path)
    if p.is_dir() or str(path).endswith(os.sep):
        raise OutputError(f"{what} {p} is a folder; give a file name (e.g. {p / 'replay.html'})")
    blocker = _existing_file_above(p.parent)
    if blocker is not None:
        raise OutputError(f"{what} {p} is below {blocker}, which is a file, not a folder")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"cannot create the folder of the {what} {p}: {describe_os_error(err)}") from None
    _probe_writable(p.parent, f"the folder of the {what}")
    return p


def available_memory_bytes() -> int | None:
    """The memory the system can give a process without swapping (Linux's ``MemAvailable``),
    else the free physical pages; None where neither is known. (What a log held in memory,
    or a log.npz unpacked, may take: :func:`~coop_drake.app.logged_signals.check_log_fits_in_memory`,
    :func:`~coop_drake.app.output.log.load_log`.)"""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return None


def check_free_space(folder, needed_bytes: int) -> None:
    """Refuses a run when the file system of ``folder`` has less than
    ``needed_bytes`` + :data:`FREE_SPACE_MARGIN` free.

    Raises:
        OutputError: too little free space (the message gives both numbers in MB).
    """
    free = shutil.disk_usage(folder).free
    need = int(needed_bytes) + FREE_SPACE_MARGIN
    if free < need:
        raise OutputError(
            f"output folder {folder} has {free / 1e6:.1f} MB free; this run needs about {need / 1e6:.1f} MB "
            f"(its log and plots, plus a {FREE_SPACE_MARGIN / 1e6:.0f} MB reserve); free some space or "
            "choose another --output"
        )


@contextlib.contextmanager
def atomic_write(path, mode: str = "wb", *, durable: bool = True, **open_kwargs):
    """A file object to write ``path`` atomically (see the module docstring).

    ``durable=False`` skips the fsync before the rename: the replace is still atomic
    for every reader and survives the writer being killed (SIGKILL), but not an OS
    crash or power loss (for files rewritten often, e.g. a running log's status: an
    fsync costs milliseconds).

    Example::

        with atomic_write(folder / "summary.json", "w") as f:
            f.write(text)

    Raises:
        OutputError: the write, the flush or the replace failed (the previous file
            is intact and no temporary file is left).
    """
    target = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as err:
        raise OutputError(f"cannot write {target}: {describe_os_error(err)}") from None
    try:
        with os.fdopen(fd, mode, **open_kwargs) as f:
            yield f
            f.flush()
            if durable:
                os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; outputs are ordinary files
        os.replace(tmp, target)
    except BaseException as err:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(err, OSError) and not isinstance(err, OutputError):
            raise OutputError(f"cannot write {target}: {describe_os_error(err)}") from err
        raise


def atomic_write_text(path, text: str, *, durable: bool = True) -> None:
    """Writes ``text`` (UTF-8) to ``path`` with :func:`atomic_write` (``durable``: see there)."""
    with atomic_write(path, "w", durable=durable, encoding="utf-8") as f:
        f.write(text)
