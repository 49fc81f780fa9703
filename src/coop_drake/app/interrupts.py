"""Stop signals (SIGINT, SIGTERM, SIGHUP) that end a run cleanly instead of killing it.

Two context managers:

* :class:`StopSignals` — used by :func:`coop_drake.app.simulation.run_simulation`
  around its loop. Its handler only records the signal (a flag); the run's per-step
  monitor sees the flag at the next plant step and ends the run there with status
  ``interrupted at t = … s (SIGINT)``. Nothing is raised inside Drake or a compiled
  kernel. The previous handlers are restored when the run ends, so a Python or
  Jupyter session is affected only during the run.
* :class:`CommandSignals` — used by the ``coop-drake`` command line around a whole
  subcommand. Outside a run its handler records the signal and raises
  ``KeyboardInterrupt`` (so building a diagram or writing plots is interrupted too;
  the command line reports it in one line, without a traceback); after a run that a
  signal ended it either lets the command keep the run's log and write it
  (``simulate``) or raises ``KeyboardInterrupt`` at once (commands that chain
  several runs: ``experiment``, ``faults``, ``bench``).

Handlers can only be installed from the main thread; elsewhere both managers do
nothing (a run in a worker thread is not interruptible by signals).
"""

from __future__ import annotations

import signal
import threading

#: The signals that stop a run: Ctrl-C, ``kill``, a closed terminal.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def signal_name(signum: int) -> str:
    """``"SIGINT"`` for 2, etc."""
    return signal.Signals(signum).name


class _SignalScope:
    """Installs one handler for :data:`STOP_SIGNALS` while active; restores the previous ones."""

    def __init__(self):
        self.received: int | None = None
        self._previous: dict = {}

    def _handle(self, signum, frame) -> None:  # pragma: no cover - replaced in subclasses
        raise NotImplementedError

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in STOP_SIGNALS:
                try:
                    self._previous[s] = signal.signal(s, self._handle)
                except (ValueError, OSError):  # not settable here (e.g. an embedded interpreter)
                    pass
        return self

    def _restore(self) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)

    @property
    def received_name(self) -> str | None:
        """The name of the first signal received (``"SIGTERM"``), or None."""
        return None if self.received is None else signal_name(self.received)


class StopSignals(_SignalScope):
    """While active, SIGINT, SIGTERM and SIGHUP only set :attr:`received` (the first one wins).

    Attributes:
        received: the number of the first stop signal received, or None.
    """

    def _handle(self, signum, frame) -> None:
        if self.received is None:
            self.received = signum

    def __init__(self):
        super().__init__()
        self._outer = None

    def __exit__(self, *exc) -> None:
        owners = (getattr(handler, "__self__", None) for handler in self._previous.values())
        outer = next((o for o in owners if isinstance(o, CommandSignals)), None)
        if outer is not None and outer.keep_run_logs:
            outer.defer()  # before its handlers are back: from now on a signal is recorded, not raised
        if self.received is not None:
            self._outer = outer
        self._restore()
        self._previous.clear()

    def pass_on(self) -> None:
        """After the scope: tells an enclosing :class:`CommandSignals` (if the handlers
        replaced were its own) that a signal ended the run; it may raise
        ``KeyboardInterrupt``."""
        outer, self._outer = self._outer, None
        if outer is not None and self.received is not None:
            outer.run_interrupted(self.received)


class CommandSignals(_SignalScope):
    """A command's signal scope: outside a run a stop signal is recorded in
    :attr:`received` and raises ``KeyboardInterrupt`` (whichever signal it was).

    Args:
        keep_run_logs: after a run ended by a signal (inside a :class:`StopSignals`),
            True lets the command go on and write that run's log (it must then exit
            with 128 + :attr:`received`); False raises ``KeyboardInterrupt`` as the
            run returns.

    Attributes:
        received: the first stop signal received during the command, or None.
    """

    def __init__(self, keep_run_logs: bool = False):
        super().__init__()
        self.keep_run_logs = bool(keep_run_logs)

    #: True once a run of a command that keeps its run's log has ended (:meth:`defer`): a stop
    #: signal is then recorded in :attr:`pending`, not raised (a ``KeyboardInterrupt`` raised in
    #: the middle of writing the outputs may land in a garbage-collection callback, where Python
    #: prints it as "Exception ignored" with a traceback and drops it); the command checks
    #: :func:`pending_stop_signal` between its output files.
    deferring = False
    #: The first stop signal received while deferring, or None.
    pending: int | None = None

    def _handle(self, signum, frame) -> None:
        if self.received is None:
            self.received = signum
        if self.deferring:
            if self.pending is None:
                self.pending = signum
            return
        raise KeyboardInterrupt(signal_name(signum))

    def defer(self) -> None:
        """From now on a stop signal is recorded in :attr:`pending` instead of raised."""
        self.deferring = True

    def run_interrupted(self, signum: int) -> None:
        """Called by :class:`StopSignals` when a signal ended a run inside this scope."""
        if self.received is None:
            self.received = signum
        if not self.keep_run_logs:
            raise KeyboardInterrupt(signal_name(signum))

    def __exit__(self, *exc) -> None:
        self._restore()
        self._previous.clear()


def _command_signals() -> CommandSignals | None:
    """The CommandSignals whose handler is installed, if any."""
    for s in STOP_SIGNALS:
        owner = getattr(signal.getsignal(s), "__self__", None)
        if isinstance(owner, CommandSignals):
            return owner
    return None


def pending_stop_signal() -> str | None:
    """The name of a stop signal received (and deferred, see :attr:`CommandSignals.deferring`) since
    the run ended, e.g. the second Ctrl-C while ``simulate`` writes its outputs; None if none."""
    owner = _command_signals()
    return None if owner is None or owner.pending is None else signal_name(owner.pending)


def hold_stop_signals() -> None:
    """From now on the command's stop signals (its :class:`CommandSignals`, if one is installed) are
    only recorded, no longer raised: the command has written its outputs and prints its last line,
    which a late Ctrl-C (the second one of an impatient user) must not replace by a bare
    ``interrupted``. Outside a command (no CommandSignals installed) it does nothing."""
    owner = _command_signals()
    if owner is not None:
        owner.defer()


def resume_stop_signals() -> None:
    """A stop signal raises ``KeyboardInterrupt`` again (e.g. while ``simulate --meshcat`` waits
    for Enter after its outputs are written); nothing is pending any more."""
    owner = _command_signals()
    if owner is not None:
        owner.deferring, owner.pending = False, None
