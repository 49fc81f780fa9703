"""The sweep engine: a Dask client, warm workers, the results table and resume.

* :func:`dask_client` connects to a scheduler (``--scheduler ADDRESS``: a clear
  :class:`~coop_drake.errors.SweepError` within the connect timeout when it cannot be
  reached) or starts the default ``LocalCluster`` of worker processes with one thread
  each; both follow the same code path afterwards.
* :class:`WarmTrialRunners` is a Dask worker plugin: each worker, when it joins, starts
  its trial process and warms the compiled kernels once
  (:func:`~coop_drake.app.sweeps.runner.warm_runner`), not once per trial.
* :class:`ResultsTable` is ``DIR/results.parquet`` and ``DIR/results.csv``, both
  rewritten atomically (:func:`~coop_drake.app.output.atomic_write`) after every
  finished trial, so a sweep killed with SIGKILL loses only the trials in flight;
  a trial already in the table (same key: hash of its resolved scenario and the
  package version) is not run again. Each trial's row is also ``row.json`` in its
  folder: a table that is damaged (truncated, not parquet, not a results table) or
  lacks rows is rebuilt from them when it is opened, and said so.
* :func:`claim_output` makes an output folder one spec's: ``DIR/spec.yaml`` is the
  spec's copy with a first line naming the command and the spec file; another spec
  into the same folder is refused, naming both.
* :class:`TrialEngine` submits trials and records their results: per trial
  ``DIR/trials/<key16>/`` holds ``scenario.yaml`` (the resolved scenario: ``coop-drake
  simulate`` runs it), ``summary.json`` and the requested log and plots.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import logging
import os
import re
import signal
import sys
import threading
import time
import uuid
import warnings
from pathlib import Path

try:  # the extra coop_drake[sweep]; without it this module still imports (its API is documented), and
    # the sweep commands say which of the extra's packages are missing before they would be used
    import distributed
    import pandas as pd
    from distributed import WorkerPlugin
except ImportError:  # pragma: no cover - exercised where the extra is not installed
    distributed = pd = None  # type: ignore[assignment, unused-ignore]  # the optional extra's modules: None when absent (the ignore is unused where the extra is absent: its names are Any then)
    WorkerPlugin = object  # type: ignore[misc, assignment, unused-ignore]  # a plain base class in its place

from coop_drake.app.output.files import atomic_write, atomic_write_text, describe_os_error
from coop_drake.app.sweeps.runner import close_runners, execute_trial, hard_limit_s, warm_runner
from coop_drake.app.sweeps.spec import Trial
from coop_drake.app.sweeps.trial import flat_metrics
from coop_drake.errors import OutputError, SweepError

__all__ = ["dask_client", "WarmTrialRunners", "ResultsTable", "TrialEngine", "RESULTS_PARQUET", "RESULTS_CSV",
           "TRIALS_FOLDER", "ROW_FILE", "SPEC_COPY", "DEFAULT_CONNECT_TIMEOUT_S", "trial_folder", "ProgressBar",
           "claim_output", "available_cores", "Interrupts"]

RESULTS_PARQUET = "results.parquet"
RESULTS_CSV = "results.csv"
TRIALS_FOLDER = "trials"
#: A trial's row of the results table, in its folder (the table is rebuilt from them).
ROW_FILE = "row.json"
#: The copy of the spec in an output folder (its first line names the command and the spec).
SPEC_COPY = "spec.yaml"
_SPEC_HEADER = re.compile(r"# coop-drake (sweep|tune) of the spec (.+)")
#: How long ``--scheduler`` may take to answer (s).
DEFAULT_CONNECT_TIMEOUT_S = 5.0
#: How long a reached scheduler may take to have a worker (s).
DEFAULT_WORKER_WAIT_S = 60.0


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None,
                connect_timeout: float = DEFAULT_CONNECT_TIMEOUT_S, worker_wait: float = DEFAULT_WORKER_WAIT_S):
    """A Dask client: to ``scheduler`` (an address like ``tcp://host:8786``), or to a new
    ``LocalCluster`` of ``workers`` processes (default: the number of cores), one thread
    each. Closed (and the local cluster shut down) on exit.

    Raises:
        SweepError: the scheduler cannot be reached within ``connect_timeout`` seconds,
            or has no worker after ``worker_wait`` seconds.
    """
    import dask

    if scheduler:
        try:
            with dask.config.set({"distributed.comm.timeouts.connect": f"{connect_timeout}s"}):
                client = distributed.Client(scheduler, timeout=connect_timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as e:
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler!r} within {connect_timeout:g} s: {e}. "
                             "Start one with `dask scheduler` (and workers with `dask worker ADDRESS`), or leave "
                             "out --scheduler to run on a local cluster") from None
        try:
            try:
                client.wait_for_workers(1, timeout=worker_wait)
            except TimeoutError:
                raise SweepError(f"the Dask scheduler at {scheduler!r} has no worker after {worker_wait:g} s; "
                                 "start one with `dask worker " + scheduler + "`") from None
            yield client
        finally:
            client.close()
        return
    n = workers or available_cores()
    _quiet_resource_tracker()
    with warnings.catch_warnings(), _children_ignore_interrupts():
        # The scheduler's HTTP server (health routes; the dashboard is off) binds a free port:
        # its default, 8787, is often taken, and distributed warns when it moves off it.
        warnings.filterwarnings("ignore", message=r"Port \d+ is already in use", category=UserWarning)
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=logging.ERROR,
                                           scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
    with cluster:
        with distributed.Client(cluster, set_as_default=False) as client:
            yield client


#: The resource tracker's warning after a kill (our worker processes' semaphores, which it
#: then cleans up): ``-W`` for the tracker process, which multiprocessing starts with this
#: interpreter's warning options.
_TRACKER_WARNING = "ignore::UserWarning:multiprocessing.resource_tracker"


def _quiet_resource_tracker() -> None:
    """Keeps multiprocessing's resource tracker from warning about leaked semaphores when a
    sweep is killed: they are the local cluster's, and the tracker removes them."""
    if _TRACKER_WARNING not in sys.warnoptions:
        sys.warnoptions.append(_TRACKER_WARNING)


@contextlib.contextmanager
def _children_ignore_interrupts():
    """SIGINT ignored while the local cluster starts its processes, which inherit that (an
    ignored signal stays ignored across ``exec``, and Python then installs no handler of its
    own): a Ctrl-C, sent to the whole process group, interrupts the command, which stops
    them, instead of printing a traceback from each. SIGTERM stays (Dask stops its workers
    with it). A Ctrl-C during those seconds of start-up is lost (press it again)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity; ``os.cpu_count()`` where the
    system has no affinity)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - macOS, Windows
        return os.cpu_count() or 1


class WarmTrialRunners(WorkerPlugin):
    """Dask worker plugin: at a worker's start, warm its trial process with a short run of
    ``request``'s scenario; at its end, stop the trial processes."""

    name = "coop-drake-warm-trial-runners"

    def __init__(self, request: dict):
        self.request = request

    async def setup(self, worker):
        await asyncio.get_running_loop().run_in_executor(None, warm_runner, self.request)

    def teardown(self, worker):
        close_runners()


def trial_folder(output: Path, key: str) -> Path:
    """The folder of a trial's files."""
    return Path(output) / TRIALS_FOLDER / key[:16]


def _cell(value):
    """A table cell: a list value as JSON text, anything else as it is."""
    return json.dumps(value) if isinstance(value, (list, tuple, dict)) else value


def claim_output(folder: Path, command: str, source: str, text: str) -> None:
    """Makes ``folder`` the output of the spec ``source`` (its ``text``): writes
    ``folder/spec.yaml``, the spec's copy headed by a line naming ``command`` and ``source``.
    A folder that holds the results of the same spec (the same file, or the same text)
    is resumed.

    Raises:
        SweepError: the folder holds the output of another spec or of the other command.
    """
    path = folder / SPEC_COPY
    header = f"# coop-drake {command} of the spec {source}\n"
    first, _, rest = text.partition("\n")
    if _SPEC_HEADER.fullmatch(first):  # the spec is a copy written here
        text = rest
    if path.is_file():
        try:
            old = path.read_text(encoding="utf-8", errors="replace")
        except OSError as err:
            raise OutputError(f"cannot read {path}, the copy of the spec the folder holds: "
                              f"{describe_os_error(err)}") from None
        first, _, rest = old.partition("\n")
        match = _SPEC_HEADER.fullmatch(first)
        old_command, old_source, old_text = (match.group(1), match.group(2), rest) if match else (None, None, old)
        owner = f"the spec {old_source}" if old_source else f"the spec copied in {path}"
        if old_command not in (None, command):
            raise SweepError(f"{folder}: holds the {old_command} of {owner}; give `coop-drake {command}` "
                             "another --output")
        if old_text != text and old_source != source:
            raise SweepError(f"{folder}: holds the results of {owner}, not of {source}; give another --output "
                             f"(the same spec resumes the folder)")
    atomic_write_text(path, header + text)


def _read_parquet(path: Path) -> tuple[list[dict] | None, str | None]:
    """The rows of a results table, or ``(None, what is wrong with it)``."""
    try:
        frame = pd.read_parquet(path)
    except Exception as e:  # pyarrow's ArrowInvalid (not parquet, truncated), OSError, ...
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        return None, f"{path} is not a readable parquet table ({reason})"
    if "key" not in frame.columns:
        return None, f"{path} is not a results table of coop-drake (no 'key' column)"
    if not all(isinstance(key, str) and len(key) == 64 for key in frame["key"]):
        return None, f"{path} is not a results table of coop-drake (its 'key' column holds other than trial keys)"
    return frame.to_dict("records"), None


def _recorded_rows(folder: Path) -> list[dict]:
    """The rows in the trial folders' ``row.json`` files (unreadable ones, and ones that are
    not a row of their folder's trial, left out: those trials are not recorded, and run again)."""
    rows = []
    for path in sorted((folder / TRIALS_FOLDER).glob(f"*/{ROW_FILE}")):
        try:
            row = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if (isinstance(row, dict) and isinstance(row.get("key"), str) and len(row["key"]) == 64
                and isinstance(row.get("trial"), int) and isinstance(row.get("status"), str)
                and row["key"].startswith(path.parent.name)):
            rows.append(row)
    return rows


class ResultsTable:
    """``results.parquet`` + ``results.csv`` of an output folder, one row per finished trial.

    Opened, it reads ``results.parquet``; a table that cannot be read, or that lacks rows
    recorded in the trial folders (``trials/*/row.json``), is rebuilt from those folders
    and rewritten; :attr:`notice` then says what was repaired (None otherwise).
    """

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = Path(folder)
        self.rows: list[dict] = []
        self.notice: str | None = None
        path = self.folder / RESULTS_PARQUET
        problem = None
        if path.is_file():
            rows, problem = _read_parquet(path)
            self.rows = rows or []
        self.by_key = {row["key"]: row for row in self.rows}
        recorded = _recorded_rows(self.folder)
        missing = self.merge(recorded)
        if problem is not None:
            self.notice = (f"{problem}: rebuilt from the {len(recorded)} trial{'s' if len(recorded) != 1 else ''} "
                           "recorded in "
                           f"{self.folder / TRIALS_FOLDER}")
        elif missing:
            self.notice = (f"{path} lacked {len(missing)} of the trials recorded in {self.folder / TRIALS_FOLDER}: "
                           "added back")
        if self.notice is not None:
            self.write()

    def merge(self, recorded: list[dict] | None = None) -> list[dict]:
        """Adds the rows of ``recorded`` (default: the trial folders' ``row.json``) that the
        table lacks; returns them."""
        recorded = _recorded_rows(self.folder) if recorded is None else recorded
        missing = [row for row in recorded if row["key"] not in self.by_key]
        for row in sorted(missing, key=lambda r: (r.get("trial", 0), r["key"])):
            self.rows.append(row)
            self.by_key[row["key"]] = row
        return missing

    def add(self, row: dict) -> None:
        """Appends a row (a trial key seen before replaces its row) and rewrites both files."""
        if row["key"] in self.by_key:
            self.rows = [r for r in self.rows if r["key"] != row["key"]]
        self.rows.append(row)
        self.by_key[row["key"]] = row
        self.write()

    def frame(self):
        """The table as a ``pandas.DataFrame``."""
        return pd.DataFrame(self.rows)

    def write(self) -> None:
        """Writes both files atomically (a reader sees the previous table or the new one)."""
        frame = self.frame()
        with atomic_write(self.folder / RESULTS_PARQUET, "wb") as f:
            frame.to_parquet(f, index=False)
        with atomic_write(self.folder / RESULTS_CSV, "w", encoding="utf-8", newline="") as f:
            frame.to_csv(f, index=False)

    @property
    def files(self) -> tuple[Path, Path]:
        return self.folder / RESULTS_PARQUET, self.folder / RESULTS_CSV


class Interrupts:
    """While a run waits for its trials: notes each stop signal (SIGINT, SIGTERM, SIGHUP) and
    passes it on to the handler before (the command's, which raises ``KeyboardInterrupt``).

    That exception may be raised inside a garbage-collector callback or a finaliser of a
    library (Dask's), which swallows it and prints it as "Exception ignored": such a
    report of this interrupt is not printed, and :meth:`check`, called between waits,
    raises it again. A context manager; a no-op off the main thread.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self) -> None:
        self.received: int | None = None
        self._previous: dict = {}
        self._hook = sys.unraisablehook

    def __enter__(self) -> Interrupts:
        if threading.current_thread() is threading.main_thread():
            for signum in self.SIGNALS:
                previous = signal.getsignal(signum)
                if callable(previous):
                    self._previous[signum] = previous
                    signal.signal(signum, self._handler(previous))
        self._hook = sys.unraisablehook
        sys.unraisablehook = self._unraisable
        return self

    def __exit__(self, *exc) -> None:
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)
        self._previous.clear()
        sys.unraisablehook = self._hook

    def _handler(self, previous):
        def handle(signum, frame):
            if self.received is None:
                self.received = signum
            previous(signum, frame)
        return handle

    def _unraisable(self, unraisable) -> None:
        if not (self.received is not None and isinstance(unraisable.exc_value, KeyboardInterrupt)):
            self._hook(unraisable)

    def check(self) -> None:
        """Raises ``KeyboardInterrupt`` if a stop signal came (its first raise may have been
        swallowed)."""
        if self.received is not None:
            raise KeyboardInterrupt(signal.Signals(self.received).name)

    def next_finished(self, queue):
        """The next finished future of a ``distributed.as_completed`` queue, waiting in short
        steps with :meth:`check` between them."""
        while not queue.has_ready():
            self.check()
            time.sleep(0.05)
        self.check()
        return next(queue)


class ProgressBar:
    """A progress bar on stderr (tqdm) over the trials of a run."""

    def __init__(self, total: int, done: int, enabled: bool, what: str):
        from tqdm import tqdm

        self._bar = tqdm(total=total, initial=done, disable=not enabled, file=sys.stderr, unit="trial", desc=what,
                         dynamic_ncols=True)

    def update(self, status: str) -> None:
        self._bar.set_postfix_str(status[:40], refresh=False)
        self._bar.update(1)

    def close(self) -> None:
        self._bar.close()


class TrialEngine:
    """Submits trials to a Dask client and records each result in the output folder.

    Args:
        client: from :func:`dask_client`.
        output: the (locked) output folder.
        timeout_s: each trial's wall-clock budget; its trial process is killed at
            :func:`~coop_drake.app.sweeps.runner.hard_limit_s` of it.
        outputs: per-trial files besides summary.json (``log``, ``plots``).
    """

    def __init__(self, client, output, timeout_s: float, outputs=(), table: ResultsTable | None = None):
        self.client = client
        self.output = Path(output)
        self.timeout_s = float(timeout_s)
        self.outputs = list(outputs)
        self.table = table if table is not None else ResultsTable(self.output)
        self._warmed = False

    def request(self, trial: Trial) -> dict:
        return {"scenario_yaml": trial.scenario_yaml, "timeout_s": self.timeout_s, "outputs": self.outputs,
                "label": f"trial {trial.index}"}

    def warm(self, trial: Trial) -> None:
        """Registers :class:`WarmTrialRunners` (every worker warms its trial process, now and
        when it joins later) with ``trial``'s scenario; returns when the current workers are warm."""
        if not self._warmed:
            self.client.register_plugin(WarmTrialRunners(self.request(trial)), name=WarmTrialRunners.name)
            self._warmed = True

    def submit(self, trial: Trial):
        """The Dask future of one trial (its answer: :func:`~coop_drake.app.sweeps.trial.run_trial`'s dict)."""
        self.warm(trial)
        return self.client.submit(execute_trial, self.request(trial), hard_limit_s(self.timeout_s), pure=False,
                                  key=f"coop-drake-trial-{trial.index}-{trial.key[:12]}-{uuid.uuid4().hex[:8]}")

    @staticmethod
    def answer(future) -> dict:
        """A finished future's answer; a task that Dask could not run becomes an ``error`` status."""
        try:
            return future.result()
        except Exception as e:
            return {"status": f"error: {type(e).__name__}: {e}", "summary": None, "trial_wall_s": float("nan"),
                    "files": {}}

    def record(self, trial: Trial, answer: dict, extra: dict | None = None) -> dict:
        """Writes the trial's folder, then its row in the results table; returns the row."""
        folder = trial_folder(self.output, trial.key)
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise OutputError(f"cannot create the trial folder {folder}: {describe_os_error(err)}") from None
        atomic_write_text(folder / "scenario.yaml", trial.scenario_yaml)
        summary = answer["summary"] if answer["summary"] is not None else {"status": answer["status"]}
        atomic_write_text(folder / "summary.json", json.dumps(summary, indent=2, allow_nan=True) + "\n")
        for name, data in answer.get("files", {}).items():
            with atomic_write(folder / name, "wb") as f:
                f.write(base64.b64decode(data))
        row = {"trial": trial.index, "key": trial.key, "seed": trial.seed}
        row.update({path: _cell(value) for path, value in trial.values.items()})
        row.update(extra or {})
        row["status"] = answer["status"]
        row["trial_wall_s"] = float(answer["trial_wall_s"])
        if answer["summary"] is not None:
            row.update({k: v for k, v in flat_metrics(answer["summary"]).items() if k not in row})
        atomic_write_text(folder / ROW_FILE, json.dumps(row, allow_nan=True) + "\n")
        self.table.add(row)
        return row

    def run(self, trials: list[Trial], progress: bool = True, what: str = "sweep") -> list[dict]:
        """Runs the trials not yet in the table; returns the rows of all ``trials``."""
        pending = [t for t in trials if t.key not in self.table.by_key]
        bar = ProgressBar(len(trials), len(trials) - len(pending), progress, what)
        try:
            if pending:
                with Interrupts() as interrupts:
                    futures = {self.submit(t): t for t in pending}
                    queue = distributed.as_completed(futures, loop=self.client.loop)
                    for _ in range(len(futures)):
                        future = interrupts.next_finished(queue)
                        trial = futures[future]
                        row = self.record(trial, self.answer(future))
                        bar.update(f"trial {trial.index}: {row['status']}")
            else:
                self.table.write()  # both files as the table is (a damaged results.csv is rewritten)
        except BaseException:  # interrupted (KeyboardInterrupt from a signal): every recorded trial in the table
            self.table.merge()
            self.table.write()
            raise
        finally:
            bar.close()
        return [self.table.by_key[t.key] for t in trials if t.key in self.table.by_key]
