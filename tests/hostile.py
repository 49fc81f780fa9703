"""The hostile-input harness (issue 25): one :class:`Case` per thing a careless or hostile
user does, replayed by ``tests/test_hostile_*.py`` (``pytest tests -k hostile``; the slow
ones with ``-m slow``).

A case is a command line (``coop-drake ...``) run against files it writes into a fresh
folder first, and what must come of it:

- the documented exit status (:mod:`coop_drake.app.exit_codes`);
- the last line the command prints on stderr matches ``message`` (a regular expression
  that names what is wrong: the file, field, trial, channel or value), is one line, and
  no ``Traceback`` and no third-party warning (``...Warning:``) appear anywhere;
- it answers within ``seconds`` (10 s unless told: issue 25, "every command answers bad
  input within 10 s");
- nothing already written is lost or mixed: every file named in ``unchanged`` holds the
  same bytes afterwards, and ``after(folder)`` (any further check) passes.

Cases run in the test's process (``coop_drake.app.cli.main``) unless ``subprocess=True``
(signals, hangs, process limits): then in a child ``python -m coop_drake.app.cli`` in its
own session, killed at ``seconds`` + the interpreter's start-up.

In a case's strings ``{dir}`` stands for the case's folder (a ``tmp_path``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

#: A file's content in a case: text, bytes, or a function of the case's folder that writes it.
Content = str | bytes | Callable[[Path], None]

#: The command line of the installed tool, for cases run in a child process.
CLI = [sys.executable, "-m", "coop_drake.app.cli"]

#: What a child's Python start-up and imports may add to a case's ``seconds`` (measured:
#: 1.4–2.6 s idle for ``python -m coop_drake.app.cli --help`` on the 2-core machine, 4.1 s busy).
CHILD_START_S = 6.0

#: Lines that must never reach the user: a traceback, or a library's warning.
FORBIDDEN = re.compile(r"Traceback \(most recent call last\)|^\S*Warning: |\bwarnings\.warn\b", re.MULTILINE)


@dataclasses.dataclass(frozen=True)
class Case:
    """One hostile input and what must come of it (see the module docstring)."""

    id: str
    argv: tuple[str, ...]
    exit: int
    message: str
    files: dict[str, Content] = dataclasses.field(default_factory=dict)
    unchanged: tuple[str, ...] = ()
    after: Callable[[Path], None] | None = None
    seconds: float = 10.0
    subprocess: bool = False
    slow: bool = False
    env: dict[str, str] = dataclasses.field(default_factory=dict)
    stdin: str | None = None

    def param(self):
        """The case as a ``pytest.param`` (marked slow when it is)."""
        return pytest.param(self, id=self.id, marks=[pytest.mark.slow] if self.slow else [])


@dataclasses.dataclass
class Outcome:
    """What a case's command did."""

    status: int
    stdout: str
    stderr: str
    seconds: float


def _expand(text: str, folder: Path) -> str:
    return text.replace("{dir}", str(folder))


def write_files(folder: Path, files: dict[str, Content]) -> None:
    """Writes a case's files (in their order: a later one may read an earlier one)."""
    for name, content in files.items():
        path = folder / _expand(name, folder)
        path.parent.mkdir(parents=True, exist_ok=True)
        if callable(content):
            content(path)
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(_expand(content, folder))


def run_command(argv: list[str], *, in_subprocess: bool = False, timeout: float = 10.0,
                env: dict[str, str] | None = None, stdin: str | None = None, cwd: Path | None = None) -> Outcome:
    """Runs ``coop-drake ARGV`` in this process (``main``) or in a child; returns its outcome.

    In this process, a usage error's ``SystemExit`` gives its code; any other exception
    propagates (the test fails with its traceback, which is what a user would have seen).
    """
    start = time.monotonic()
    if in_subprocess:
        child_env = {**os.environ, **(env or {})}
        proc = subprocess.Popen(CLI + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                stdin=subprocess.PIPE, text=True, env=child_env, cwd=cwd,
                                start_new_session=True)
        try:
            out, err = proc.communicate(stdin, timeout=timeout + CHILD_START_S)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
            out, err = proc.communicate()
            pytest.fail(f"coop-drake {' '.join(argv)} did not answer in {timeout + CHILD_START_S:g} s; "
                        f"stderr: {err[-2000:]}")
        return Outcome(proc.returncode, out, err, time.monotonic() - start)
    from coop_drake.app.cli import main

    out, err = io.StringIO(), io.StringIO()
    saved = {k: os.environ.get(k) for k in (env or {})}
    old_cwd = os.getcwd()
    try:
        os.environ.update(env or {})
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            old_stdin = sys.stdin
            sys.stdin = io.StringIO(stdin or "")
            try:
                status = main(argv)
            except SystemExit as e:
                status = e.code if isinstance(e.code, int) else 1
            finally:
                sys.stdin = old_stdin
    finally:
        os.chdir(old_cwd)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return Outcome(int(status), out.getvalue(), err.getvalue(), time.monotonic() - start)


def last_line(text: str) -> str:
    """The last non-empty line of ``text`` ('' if none)."""
    lines = [line for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else ""


def check_outcome(case: Case, outcome: Outcome, folder: Path) -> None:
    """Asserts what ``case`` promises of ``outcome`` (see the module docstring)."""
    where = f"case {case.id}: coop-drake {' '.join(case.argv)}"
    bad = FORBIDDEN.search(outcome.stderr) or FORBIDDEN.search(outcome.stdout)
    assert bad is None, f"{where} printed {bad.group(0)!r}:\n{outcome.stderr[-3000:]}"
    assert outcome.status == case.exit, (
        f"{where} exited {outcome.status}, not {case.exit}; stderr:\n{outcome.stderr[-3000:]}")
    line = last_line(outcome.stderr) if case.exit else last_line(outcome.stderr) or last_line(outcome.stdout)
    pattern = _expand(case.message, folder)
    assert re.search(pattern, line), f"{where}: last stderr line {line!r} does not match {pattern!r}"
    assert outcome.seconds <= case.seconds + (CHILD_START_S if case.subprocess else 0.0), (
        f"{where} took {outcome.seconds:.1f} s (at most {case.seconds:g} s)")


def snapshot(folder: Path, names: tuple[str, ...]) -> dict[str, bytes]:
    """The bytes of each of ``names`` (relative to ``folder``; ``{dir}`` expanded) now."""
    return {name: (folder / _expand(name, folder)).read_bytes() for name in names}


def replay(case: Case, folder: Path) -> Outcome:
    """Writes the case's files into ``folder``, runs it and checks all it promises."""
    write_files(folder, case.files)
    before = snapshot(folder, case.unchanged)
    argv = [_expand(a, folder) for a in case.argv]
    env = {k: _expand(v, folder) for k, v in case.env.items()}
    outcome = run_command(argv, in_subprocess=case.subprocess, timeout=case.seconds, env=env,
                          stdin=case.stdin, cwd=folder)
    check_outcome(case, outcome, folder)
    after = snapshot(folder, case.unchanged)
    changed = [name for name in case.unchanged if after[name] != before[name]]
    assert not changed, f"case {case.id}: {changed} changed (nothing already written may be lost or mixed)"
    if case.after is not None:
        case.after(folder)
    return outcome


def check_ids(cases: list[Case]) -> None:
    """Each case's id is unique (a replayed list names every case once)."""
    ids = [c.id for c in cases]
    duplicates = sorted({i for i in ids if ids.count(i) > 1})
    assert not duplicates, f"case ids used twice: {duplicates}"


class CommandProcess:
    """A ``coop-drake`` child in its own session (so a signal reaches it and its children as
    a Ctrl-C would), its output lines collected by threads as they come."""

    def __init__(self, *args: str):
        import threading

        self.proc = subprocess.Popen([*CLI, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     start_new_session=True)
        self.out: list[str] = []
        self.err: list[str] = []
        self._threads = [threading.Thread(target=self._read, args=(s, lines), daemon=True)
                         for s, lines in ((self.proc.stdout, self.out), (self.proc.stderr, self.err))]
        for t in self._threads:
            t.start()

    @staticmethod
    def _read(stream, lines: list[str]) -> None:
        for line in stream:
            lines.append(line.rstrip("\n"))

    def wait_for(self, text: str, timeout: float = 240.0) -> str:
        """The first stdout line containing ``text``, waited for; fails if the child ends first."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in list(self.out):
                if text in line:
                    return line
            assert self.proc.poll() is None, f"exited {self.proc.returncode} before {text!r}: {self.err[-5:]}"
            time.sleep(0.02)
        raise AssertionError(f"{text!r} not seen; stdout: {self.out[-20:]}, stderr: {self.err[-20:]}")

    def signal(self, signum: int) -> None:
        """Sends ``signum`` to the child's process group."""
        os.killpg(self.proc.pid, signum)

    def interrupt(self) -> None:
        """Ctrl-C: SIGINT to the child's process group."""
        self.signal(2)

    def finish(self, timeout: float = 120.0) -> int:
        """The child's exit status, once it has ended (killed, and the wait failed, after ``timeout``)."""
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, 9)
            raise
        for t in self._threads:
            t.join(5)
        return code

    def kill(self) -> None:
        """SIGKILL to the child's group, if it still runs."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, 9)
            self.proc.wait(30)
