"""Every exception coop_drake raises on purpose, under one base class.

::

    CoopDrakeError
    ├── ConfigurationError (also a ValueError): bad input before anything runs
    │   ├── ScenarioError: a scenario file or object (names the file and the field)
    │   │   ├── TrajectoryConfigError: its ``trajectory:`` section
    │   │   ├── FaultConfigError: its ``faults:`` section
    │   │   ├── MissingPackageError: a ``package://`` URL names a package that is not
    │   │   │   available (says how to provide it)
    │   │   └── UnreachableGraspError: an arm cannot reach its grasp (names the arm)
    │   ├── GainError: a controller gain has the wrong size, sign or value
    │   ├── ParameterEstimateError: an initial estimate P̂_r(0), P̂_o(0) is malformed
    │   ├── ExperimentError: an experiment asked for by a bad name or arguments
    │   ├── SweepError: a sweep or tune spec (an axis path, a value, a trial's scenario), or
    │   │   a Dask scheduler that cannot be reached
    │   └── LogError: a file or folder read as a run's log is not one (``load_log``, ``plot``;
    │       names the file and what is wrong)
    ├── RunError (also a RuntimeError): a failure while the closed loop runs
    │   ├── InputError: a system's input port carried NaN/Inf or an invalid value
    │   ├── SingularJacobianError: J_i J_iᵀ (or G Gᵀ) singular and no damping set
    │   │   (the same type from the compiled and the numpy law)
    │   ├── WeightOverflowError (also an OverflowError): w_t² of eq. (46) would overflow
    │   ├── BudgetExceededError: a sweep trial ran past its wall-clock budget (raised by its
    │   │   simulator monitor, ends the run at that step)
    │   └── RunStopped: a run stopped early (raised by ``SimulationLog.raise_if_stopped``;
    │       carries the log, which keeps everything recorded up to the stop)
    ├── ArgumentTypeError (also a TypeError and a ValueError): an argument of the wrong
    │   type (``run_simulation(sim, "2")``, ``build_simulation(None)``); names the argument
    ├── BadModelReference (also a FileNotFoundError): a model reference or URL that cannot
    │   name a model file (a folder, an unsupported URL scheme, no package name or path)
    ├── PreflightRefused: the pre-flight replay of a scenario's desired load motion
    │   exceeds a joint's position, speed or effort limit, so the run was not started
    │   (carries the report; ``coop-drake simulate`` exits 4, ``--no-check`` runs anyway)
    └── OutputError (also an OSError): an output location cannot be written (it is a
        file, below a file, not writable, on a read-only file system, too little free
        space, locked by another run, or a write failed); names the path

``except coop_drake.CoopDrakeError`` catches all of them; the built-in bases keep
``except ValueError`` / ``except RuntimeError`` working as before. Plain ``ValueError``
is still raised by the low-level math functions for a wrongly shaped or non-finite
argument (as numpy does).
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "CoopDrakeError",
    "ConfigurationError",
    "ScenarioError",
    "TrajectoryConfigError",
    "FaultConfigError",
    "MissingPackageError",
    "BadModelReference",
    "ArgumentTypeError",
    "UnreachableGraspError",
    "GainError",
    "ParameterEstimateError",
    "ExperimentError",
    "SweepError",
    "LogError",
    "RunError",
    "InputError",
    "SingularJacobianError",
    "WeightOverflowError",
    "BudgetExceededError",
    "RunStopped",
    "PreflightRefused",
    "OutputError",
]


class CoopDrakeError(Exception):
    """Base class of every error coop_drake raises on purpose."""


class ConfigurationError(CoopDrakeError, ValueError):
    """Invalid input found before a run starts; the message names what and where."""


class ScenarioError(ConfigurationError):
    """A scenario file or object is invalid; the message says what and where."""


class TrajectoryConfigError(ScenarioError):
    """The ``trajectory:`` section of a scenario is invalid."""


class FaultConfigError(ScenarioError):
    """The ``faults:`` section (a FaultConfig) is invalid; the message names the field and what is allowed."""


class MissingPackageError(ScenarioError):
    """A ``package://NAME/...`` URL names a package that is not available: not in the
    scenario's ``packages:``, on ``COOP_DRAKE_PACKAGE_PATH`` or ``ROS_PACKAGE_PATH``, nor one
    of Drake's own (for Drake's remote ``drake_models``: not downloaded, or its download
    failed). The message says how to provide it.

    Attributes:
        package: the package's name ("" when the error is not about one package, e.g. a
            package.xml without a name).
    """

    def __init__(self, message: str, package: str = ""):
        super().__init__(message)
        self.package = package

    def __reduce__(self):  # keeps ``package`` across processes (sweep workers)
        return type(self), (str(self), self.package)


class BadModelReference(CoopDrakeError, FileNotFoundError):
    """A model reference or URL that cannot name a model file: a folder, a URL scheme other
    than ``package://``, a package URL without a package name or a path. A FileNotFoundError
    (as a reference that does not resolve always was); the scenario's messages do not call it
    a missing file."""


class ArgumentTypeError(CoopDrakeError, TypeError, ValueError):
    """An argument of the wrong type (a string for a number, None for a scenario): a TypeError
    naming the argument, and a ValueError too, so that the callers that catch bad values catch it."""


class UnreachableGraspError(ScenarioError):
    """An arm cannot reach its grasp; the message names the arm."""


class GainError(ConfigurationError):
    """A controller gain has the wrong size, sign or value."""


class ParameterEstimateError(ConfigurationError):
    """An initial parameter estimate (P̂_r(0) or P̂_o(0)) has the wrong size or non-finite entries."""


class ExperimentError(ConfigurationError):
    """An experiment was asked for with a bad name or bad arguments."""


class SweepError(ConfigurationError):
    """A sweep or tune spec is invalid (names the spec, the axis path and the trials), or
    the Dask scheduler it is to run on cannot be reached; found before any trial runs."""


class LogError(ConfigurationError):
    """A file or folder read as a run's log (:func:`coop_drake.app.output.log.load_log`,
    ``coop-drake plot``) is not a log this version reads: the message names the path (and
    the member, signal or field) and what is wrong."""


class RunError(CoopDrakeError, RuntimeError):
    """A failure while the closed loop runs."""


class InputError(RunError):
    """An input port carried NaN/Inf or an invalid value during a simulation."""


class SingularJacobianError(RunError):
    """J_i J_iᵀ (or G Gᵀ) is not positive definite and no damping is configured."""

    #: The arm's index in the stacked order (None: not about one arm, e.g. G Gᵀ).
    arm: int | None = None

    @classmethod
    def for_arm(cls, arm: int, name: str | None = None) -> SingularJacobianError:
        """The error for arm ``arm`` (its index in the stacked order; ``name``, if known, is
        added) at a singular posture (assumption A4) with no damping configured, naming
        the arm and the fix."""
        label = f"arm {arm}" if name is None else f"arm {arm} ({name!r})"
        error = cls(
            f"{label}: J J^T is singular (the arm is at a singular posture, assumption A4) and "
            "no damping is configured; set the controller's singularity_threshold and singularity_damping"
        )
        error.arm = int(arm)
        return error


class WeightOverflowError(RunError, OverflowError):
    """``w_t`` (or ``w_t**2`` in eq. 46) would overflow float64."""


class BudgetExceededError(RunError):
    """A sweep trial ran past its wall-clock budget; raised at a plant step by the trial's
    simulator monitor, it ends the run there (the log up to that step is kept)."""


class RunStopped(RunError):
    """A run stopped before its end (divergence, an error inside the diagram).

    Attributes:
        log: the :class:`~coop_drake.app.simulation.SimulationLog` recorded up to
            the stop (``log.status`` says why).
    """

    def __init__(self, message: str, log=None):
        super().__init__(message)
        self.log = log


class PreflightRefused(CoopDrakeError):
    """A run refused before its first step: the pre-flight replay
    (:func:`coop_drake.app.preflight.preflight_check`) exceeds a joint's position, speed
    or effort limit; the message names each arm, joint, limit and time.

    Attributes:
        report: the :class:`~coop_drake.app.preflight.PreflightReport`.
        seconds: what the pre-flight cost (wall-clock s).
    """

    def __init__(self, message: str, report=None, seconds: float = 0.0):
        super().__init__(message)
        self.report = report
        self.seconds = seconds


class OutputError(CoopDrakeError, OSError):
    """An output file or folder cannot be written; the message names the path and why.

    Raised before a run when the location is unusable (a file where a folder is
    needed, a path below a file, no write permission, a read-only file system, too
    little free space, a folder locked by another run) and when a write fails
    (e.g. the disk filled up); ``coop-drake`` exits 3 on it.

    Attributes:
        log: when a run's streamed log could not be written, the
            :class:`~coop_drake.app.output.log.SimulationLog` recorded up to then; else None.
    """

    #: typed Any: the log's class lives in app/, the top layer, and errors.py is the bottom one
    log: Any = None

