"""What a simulation logs: each signal's port, unit and column labels
(:func:`logged_signal_catalogue`), and the one shared log sink that records them all
(:func:`AddSignalLoggers`, :class:`SignalLogger`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from coop_drake.law.signals import SIGNALS, SignalDimensions

#: The sampling period of the loggers (s) unless a caller gives another.
DEFAULT_LOG_PERIOD = 0.005


class LoggedSignal(NamedTuple):
    """One logged signal of a diagram: the output port it reads, its unit (the one-line
    form the log keeps) and its column labels (from :data:`coop_drake.law.signals.SIGNALS`)."""

    port: object
    unit: str
    labels: list


def logged_signal_catalogue(arm_names, num_joints, *, controller, arm_state_port, load_state_port,
                            desired_load_state_port, measured_wrenches_port, estimator,
                            true_wrenches_port=None, measured_arm_state_port=None) -> dict:
    """Every signal a simulation logs, ``{name: LoggedSignal}``, in the order of the log:
    the rows of :data:`coop_drake.law.signals.SIGNALS` (units, labels), each read from its
    port (the controller's outputs by name).

    ``measured_wrenches_port`` is what the controller sees (after a wrench fault, if any).
    With faults, ``true_wrenches_port`` (the sensor before the fault) adds ``true_wrenches``
    and the estimator's ``true_internal_force_error``; ``measured_arm_state_port`` (after a
    velocity noise) adds ``measured_arm_state``.
    """
    dims = SignalDimensions(tuple(arm_names), tuple(num_joints), tuple(controller.robot_parameter_labels(arm_names)))
    ports = {
        "arm_state": arm_state_port, "load_state": load_state_port, "desired_load_state": desired_load_state_port,
        "measured_wrenches": measured_wrenches_port, "internal_force": estimator.get_internal_force_output_port(),
        "object_wrench": estimator.get_object_wrench_output_port(), "true_wrenches": true_wrenches_port,
        "true_internal_force_error": None if true_wrenches_port is None
        else estimator.get_internal_force_error_output_port(),
        "measured_arm_state": measured_arm_state_port,
    }
    catalogue = {}
    for spec in SIGNALS:
        port = controller.GetOutputPort(spec.name) if spec.in_controller else ports[spec.name]
        if port is None and spec.optional:
            continue
        catalogue[spec.name] = LoggedSignal(port, spec.unit, spec.labels(dims))
    return catalogue


class SignalLogger:
    """One logged signal's rows of the shared ``VectorLogSink`` of :func:`AddSignalLoggers`.

    ``FindLog(context)`` works as ``VectorLogSink.FindLog``: the returned log has
    ``sample_times()`` (N,) and ``data()`` (width, N), this signal's rows only.

    Attributes:
        sink: the shared ``VectorLogSink``.
        rows: this signal's rows in the sink's data.
    """

    def __init__(self, sink, start: int, size: int):
        self.sink = sink
        self.rows = slice(start, start + size)

    def FindLog(self, context) -> SignalLog:
        """This signal's samples in the log held by the root ``context``."""
        return SignalLog(self.sink.FindLog(context), self.rows)


class SignalLog:
    """A view of some rows of a ``VectorLog`` (see :class:`SignalLogger`)."""

    def __init__(self, log, rows: slice):
        self._log = log
        self._rows = rows

    def sample_times(self) -> np.ndarray:
        """The sample times (N,)."""
        return self._log.sample_times()

    def data(self) -> np.ndarray:
        """The samples (width, N)."""
        return self._log.data()[self._rows]

    def num_samples(self) -> int:
        """N."""
        return self._log.num_samples()


def AddSignalLoggers(builder, controller, catalogue: dict, log_period: float) -> dict:
    """Logs every signal of ``catalogue`` every ``log_period`` s into one shared sink;
    returns ``{name: SignalLogger}``.

    One sink for all signals (a C++ Multiplexer in front): the same samples as one
    sink per signal, but one periodic event instead of ~20 to schedule every step.
    The controller's outputs among them (all but ``actuation``) reach the Multiplexer
    through its one ``logged_signals`` port (the same values: one Python call per sample
    instead of one per signal), placed where the first of them is; every other port is
    wired as it is.
    """
    in_controller = controller.logged_signal_rows()
    inputs, rows, start = [], {}, 0
    controller_start = None  # where logged_signals begins in the Multiplexer's output
    for name, signal in catalogue.items():
        port = signal.port
        if port.get_system() is controller and port.get_name() in in_controller:
            if controller_start is None:
                inputs.append(controller.get_logged_signals_output_port())
                controller_start = start
                start += inputs[-1].size()
            r = in_controller[port.get_name()]
            rows[name] = slice(controller_start + r.start, controller_start + r.stop)
            continue
        inputs.append(port)
        rows[name] = slice(start, start + port.size())
        start += port.size()
    mux = builder.AddSystem(Multiplexer([port.size() for port in inputs]))
    mux.set_name("logged_signals")
    for i, port in enumerate(inputs):
        builder.Connect(port, mux.get_input_port(i))
    sink = LogVectorOutput(mux.get_output_port(), builder, log_period)
    sink.set_name("log")
    return {name: SignalLogger(sink, r.start, r.stop - r.start) for name, r in rows.items()}


def logged_columns(sim) -> int:
    """Values per log sample: every logged signal's width (the shared sink's input size)."""
    return sum(logger.rows.stop - logger.rows.start for logger in sim.loggers.values())


def estimated_log_bytes(sim, duration: float) -> int:
    """Bytes of a run's streamed log: 8 × (columns + 1) per sample, one sample per log period."""
    samples = int(math.ceil(duration / sim.log_period)) + 2
    return 8 * (logged_columns(sim) + 1) * samples


#: How many times its samples' bytes a log held in memory may need at its peak: Drake's
#: ``VectorLog`` doubles its buffer when full (``Reserve(2 × capacity)``, a
#: ``conservativeResize`` that holds the old buffer and the new one at once).
IN_MEMORY_LOG_PEAK_FACTOR = 3


def check_log_fits_in_memory(sim, duration: float, what: str = "duration") -> None:
    """Refuses, before the run, a duration whose log, held in memory, would not fit in the
    memory available (at its peak, :data:`IN_MEMORY_LOG_PEAK_FACTOR` × its samples' bytes).

    Raises:
        ValueError: ``what`` (e.g. ``--duration``) named with the run's estimated log size and
            the memory available, and what to do (a shorter run, a longer log period, or a
            streamed log: ``run_simulation(..., stream=FOLDER)``, as ``coop-drake simulate`` does).
    """
    from coop_drake.app.output.files import available_memory_bytes

    available = available_memory_bytes()
    needed = IN_MEMORY_LOG_PEAK_FACTOR * estimated_log_bytes(sim, duration)
    if available is not None and needed > available:
        raise ValueError(
            f"{what} {duration:g} s: its log, held in memory, would need about {needed / 2**30:.3g} GiB "
            f"(one sample every {sim.log_period:g} s), more than the {available / 2**30:.3g} GiB available; run "
            "a shorter time, log less often, or stream the log to disk (run_simulation(..., stream=FOLDER), "
            "as coop-drake simulate does)")
