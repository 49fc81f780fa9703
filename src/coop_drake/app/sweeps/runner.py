"""The trial process of a sweep worker: warm once, then one trial after another, killable.

A Dask task cannot be stopped while its thread is inside C++ (a Drake step) or a
compiled kernel. So a worker does not run trials in its own process: it keeps a
*runner*, a child process (``python -m coop_drake.app.sweeps.runner``) that imports
the package, warms the numba kernels once (a short run of the sweep's first trial:
the worker plugin of :mod:`~coop_drake.app.sweeps.engine` does this when the worker
joins) and then runs the trials it is sent, one JSON line in, one JSON line out, with
:func:`~coop_drake.app.sweeps.trial.run_trial`.

:meth:`TrialRunner.run` waits for the answer up to a hard limit; past it the runner
process is killed (SIGKILL) and the trial is recorded as timed out; the next trial
starts a new runner. The trial's own wall-clock budget (checked at every plant step,
:class:`~coop_drake.app.sweeps.trial.WallClockBudget`) normally ends it first, with
its log; the hard limit is for a trial stuck inside one step.

A runner exits when its stdin closes or its parent process is gone (checked every
second), so a killed worker leaves no runner behind.
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import threading
import time
from typing import Any

__all__ = ["TrialRunner", "execute_trial", "warm_runner", "close_runners", "hard_limit_s", "WARM_DURATION_S"]

#: Simulated time (s) of the warm-up run (every kernel the trials use is loaded or compiled).
WARM_DURATION_S = 0.01
#: Hard limit (s) of the warm-up: a first compilation of all kernels takes ~20-60 s.
WARM_LIMIT_S = 900.0


def hard_limit_s(timeout_s: float) -> float:
    """How long a trial with wall-clock budget ``timeout_s`` may take before its runner is
    killed: the budget plus a grace for the stop, the summary and the files."""
    return float(timeout_s) + max(30.0, 0.25 * float(timeout_s))


class TrialRunner:
    """A runner process (see the module docstring), started on first use."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen[bytes] | None = None

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def start(self) -> None:
        """Starts the runner process (its stderr is the caller's)."""
        self._proc = subprocess.Popen([sys.executable, "-m", "coop_drake.app.sweeps.runner", str(os.getpid())],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, close_fds=True)

    def kill(self) -> None:
        """Kills the runner process (SIGKILL) and reaps it."""
        if self._proc is not None:
            self._proc.kill()
            self._proc.wait()
            self._proc = None

    def close(self) -> None:
        """Ends the runner process: stdin closed (it exits), killed if it does not within 5 s."""
        if self._proc is None:
            return
        try:
            assert self._proc.stdin is not None  # started with stdin=PIPE
            self._proc.stdin.close()
            self._proc.wait(timeout=5)
        except (OSError, subprocess.TimeoutExpired):
            pass
        self.kill()

    def run(self, request: dict, limit_s: float) -> dict:
        """Sends one request and returns the runner's answer (:func:`run_trial`'s dict).

        Past ``limit_s`` seconds without an answer the runner is killed and the answer is
        a ``timed out`` status; a runner that died gives an ``error`` status.
        """
        if self._proc is None or self._proc.poll() is not None:
            self.start()
        proc = self._proc
        # start() set it, with stdin and stdout pipes
        assert proc is not None and proc.stdin is not None and proc.stdout is not None
        t0 = time.perf_counter()
        try:
            proc.stdin.write((json.dumps(request) + "\n").encode())
            proc.stdin.flush()
        except OSError:
            pass  # it died: readline below sees the end of its output
        ready, _, _ = select.select([proc.stdout], [], [], limit_s)
        if not ready:
            self.kill()
            return _failed(f"timed out: no answer within the hard limit of {limit_s:g} s (the trial process was "
                           "killed, stuck in one step)", t0)
        line = proc.stdout.readline()
        if not line:
            code = proc.wait()
            self._proc = None
            return _failed(f"error: the trial process died (exit status {code})", t0)
        return json.loads(line)


def _failed(status: str, t0: float) -> dict:
    return {"status": status, "summary": None, "trial_wall_s": time.perf_counter() - t0, "files": {}}


_IDLE: list[TrialRunner] = []
_ALL: list[TrialRunner] = []
_LOCK = threading.Lock()


def _acquire() -> TrialRunner:
    with _LOCK:
        if _IDLE:
            return _IDLE.pop()
        runner = TrialRunner()
        _ALL.append(runner)
        return runner


def _release(runner: TrialRunner) -> None:
    with _LOCK:
        _IDLE.append(runner)


def execute_trial(request: dict, limit_s: float) -> dict:
    """Runs a trial in one of this process's runners (a warm idle one, else a new one).
    The Dask task of a sweep; also the serial path."""
    runner = _acquire()
    try:
        return runner.run(request, limit_s)
    finally:
        _release(runner)


def warm_runner(request: dict) -> dict:
    """Starts a runner in this process and warms it with a short run of ``request``'s
    scenario (:data:`WARM_DURATION_S`); returns the warm-up's answer."""
    warm: dict[str, Any] = dict(request, duration=WARM_DURATION_S, outputs=[], label="warm-up",
                                preflight=False)  # it must run
    return execute_trial(warm, WARM_LIMIT_S)


def close_runners() -> None:
    """Ends every runner of this process."""
    with _LOCK:
        runners = list(_ALL)
        _ALL.clear()
        _IDLE.clear()
    for runner in runners:
        runner.close()


def _watch_parent(parent: int) -> None:
    """Exits this runner when its parent process is gone."""
    while True:
        time.sleep(1.0)
        if os.getppid() != parent:
            os._exit(1)


def _serve() -> None:
    """The runner's main loop: one JSON request per stdin line, one JSON answer per line on
    the original stdout (fd 1 is pointed at stderr so that nothing else lands there)."""
    import signal

    # A Ctrl-C reaches the whole process group: the sweep's command stops this runner (its
    # stdin closes, or it is killed), so the runner itself ignores the signal.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    answers = os.fdopen(os.dup(1), "w", encoding="utf-8")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    if len(sys.argv) > 1:
        threading.Thread(target=_watch_parent, args=(int(sys.argv[1]),), daemon=True).start()
    from coop_drake.app.sweeps.trial import run_trial

    for line in sys.stdin:
        request = json.loads(line)
        t0 = time.perf_counter()
        try:
            if request.get("sleep_s"):  # blocks in C (for the hard-limit check of the tests)
                time.sleep(float(request["sleep_s"]))
            answer = run_trial(request)
        except Exception as e:
            answer = _failed(f"error: {type(e).__name__}: {e}", t0)
        try:
            answers.write(json.dumps(answer) + "\n")
            answers.flush()
        except OSError:  # the worker that asked is gone (killed): nobody reads the answer
            os._exit(0)


if __name__ == "__main__":
    _serve()
