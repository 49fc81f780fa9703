"""The one interface between the controller system and the law it runs (no pydrake).

:class:`ControllerLaw` is the base class of every controller kind
(:mod:`coop_drake.law.controller_kinds` registers them by ``controller.kind``): the
controller system (:class:`coop_drake.systems.controller.AdaptiveCooperativeController`)
computes the state-only half of the law (Jacobians, pseudo-inverses, grasp matrix: the
engine's ``measure``), then calls the kind's :meth:`ControllerLaw.evaluate` once per
context for the torque and the other outputs, and :meth:`ControllerLaw.state_rate` for
the derivative of its continuous state [P̂_r; P̂_o; ∫e_f; the kind's own state].
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, ClassVar, Protocol, TypeVar

import numpy as np

from coop_drake.numerics.array_types import FloatArray

if TYPE_CHECKING:
    from coop_drake.dynamics.arm_chain import ArmSet
    from coop_drake.law.gains import ControllerGains

__all__ = ["BaselineGains", "ControllerLaw", "LawEngine", "LawMeasurement", "LawOutput", "LawSetup"]


class BaselineGains(Protocol):
    """What the kinds read of a scenario's ``controller.baseline`` section in
    :meth:`ControllerLaw.from_scenario` (the section is
    :class:`~coop_drake.config.baseline_config.BaselineConfig`, a layer above: the law
    names only what it reads, and mypy checks the section against it where it is passed)."""

    @property
    def joint_frequency(self) -> float: ...
    @property
    def ik_gain(self) -> float: ...
    @property
    def integral_gain(self) -> float: ...
    @property
    def null_stiffness(self) -> float: ...
    def cartesian_gains(self) -> tuple[FloatArray, FloatArray]: ...


class LawMeasurement(Protocol):
    """The state-only half of the law as the kinds read it (the engine's ``measure``:
    :class:`~coop_drake.law.compiled_law.CompiledMeasurement` or the reference's
    :class:`~coop_drake.law.reference_law.ArmMeasurement`; fields of
    :data:`coop_drake.law.layout.MEASUREMENT`)."""

    @property
    def R_load_arms(self) -> FloatArray: ...
    @property
    def p_load_arms(self) -> FloatArray: ...
    @property
    def R_load(self) -> FloatArray: ...
    @property
    def p_load(self) -> FloatArray: ...
    @property
    def xdot(self) -> FloatArray: ...
    @property
    def J(self) -> FloatArray: ...
    @property
    def J_pinv(self) -> FloatArray: ...
    @property
    def null_velocity(self) -> FloatArray: ...
    @property
    def G_pinv(self) -> FloatArray: ...


class LawOutput(Protocol):
    """One evaluation of a law: the fields the controller's outputs read
    (:class:`~coop_drake.law.compiled_law.CompiledLawOutput`, the reference's
    :class:`~coop_drake.law.reference_law.ControlLawOutput`,
    :class:`~coop_drake.law.baseline_laws.BaselineLawOutput`)."""

    @property
    def tau(self) -> FloatArray: ...
    @property
    def e(self) -> FloatArray: ...
    @property
    def v_r(self) -> FloatArray: ...
    @property
    def s_r(self) -> FloatArray: ...
    @property
    def s_o(self) -> FloatArray: ...
    @property
    def parameter_rates(self) -> FloatArray: ...
    @property
    def w(self) -> float: ...
    @property
    def rate(self) -> float: ...


#: The engine's measurement type (what its ``measure`` returns and its ``evaluate`` takes).
Meas = TypeVar("Meas", bound=LawMeasurement)


class LawEngine(Protocol[Meas]):
    """The adaptive law's implementation a controller system holds (its ``law``:
    :class:`~coop_drake.law.compiled_law.CompiledControlLaw` or the reference's
    :class:`~coop_drake.law.reference_law.NumpyControlLaw`)."""

    def measure(self, q: FloatArray, qdot: FloatArray, *, validate: bool = ...) -> Meas: ...

    def evaluate(self, meas: Meas, t: float, desired: FloatArray, P_r: FloatArray, P_o: FloatArray,
                 int_e_f: FloatArray, *, validate: bool = ...,
                 filter_state: FloatArray | None = ...) -> LawOutput: ...

    def composite_filter_rate(self, meas: Meas, F_e: FloatArray, filter_state: FloatArray, *,
                              validate: bool = ...) -> FloatArray: ...


@dataclasses.dataclass(frozen=True)
class LawSetup:
    """What the controller system hands its law once, when it is built (:meth:`ControllerLaw.bind`).

    Attributes:
        arm_set: the arms' :class:`~coop_drake.dynamics.arm_chain.ArmSet` (kinematics, dynamics).
        gains: the validated :class:`~coop_drake.law.gains.ControllerGains`.
        grasp_offsets_load: (k, 3) r_i, each grasp point in the load frame.
        R_tool_load: (k, 3, 3) each tool's load orientation in the tool frame (R_TL).
        initial_robot_parameters: (s_r,) P̂_r(0).
        initial_load_parameters: (7,) P̂_o(0).
        P_r, P_o, int_e_f: slices of P̂_r, P̂_o and ∫e_f in the continuous state.
        own_state: slice of the kind's own state (after ∫e_f; empty for none).
        composite_filter: slice of composite adaptation's filter state (after the own
            state; empty when ``gains.composite`` is off,
            :data:`coop_drake.law.layout.COMPOSITE_FILTER_STATE`).
    """

    arm_set: ArmSet
    gains: ControllerGains
    grasp_offsets_load: FloatArray
    R_tool_load: FloatArray
    initial_robot_parameters: FloatArray
    initial_load_parameters: FloatArray
    P_r: slice
    P_o: slice
    int_e_f: slice
    own_state: slice
    composite_filter: slice = dataclasses.field(default_factory=lambda: slice(0, 0))


class ControllerLaw:
    """A controller kind: the law a controller system runs (one subclass per ``controller.kind``).

    A subclass sets :attr:`kind` and implements :meth:`evaluate`; it may have its own
    continuous state (:meth:`initial_own_state`, :meth:`own_state_rate`), take its gains
    from the scenario (:meth:`from_scenario`) and check them against the controller
    (:meth:`bind`). Register it in :data:`coop_drake.law.controller_kinds.CONTROLLER_KINDS`.

    Class attributes:
        kind: the ``controller.kind`` that selects it.
        label: how tables and figures name it (the ``baselines`` experiment).
        uses_baseline_gains: the scenario's ``controller.baseline`` gains are checked for it.
        zero_adaptation_gains: the scenario's gains are built with Γ_r⁻¹ = Γ_o⁻¹ = 0 for it.
        system_name: the controller system's name in a diagram (default ``<kind>_controller``).
    """

    kind: ClassVar[str] = ""
    label: ClassVar[str] = ""
    uses_baseline_gains: ClassVar[bool] = True
    zero_adaptation_gains: ClassVar[bool] = False
    system_name: ClassVar[str] = ""

    #: What the controller system gave (:meth:`bind`).
    setup: LawSetup

    @classmethod
    def from_scenario(cls, baseline: BaselineGains, *, gains: ControllerGains, mass_matrices: Sequence[FloatArray],
                      initial_posture: FloatArray) -> ControllerLaw:
        """The law with its gains from a scenario.

        Args:
            baseline: the scenario's ``controller.baseline`` section
                (:class:`~coop_drake.config.baseline_config.BaselineConfig`).
            gains: the scenario's :class:`~coop_drake.law.gains.ControllerGains`.
            mass_matrices: each arm's (n_i, n_i) mass matrix at its nominal posture.
            initial_posture: (n,) the plant's initial arm posture.
        """
        return cls()

    def bind(self, setup: LawSetup) -> None:
        """Takes what the controller system gives (called once, by the system's constructor).

        Raises:
            ValueError: the law cannot run with these gains or arms (the message says why).
        """
        self.setup = setup

    def initial_own_state(self) -> FloatArray:
        """Initial values of the law's own continuous state (after ∫e_f); none by default."""
        return np.zeros(0)

    def evaluate(self, engine: LawEngine[Meas], meas: Meas, t: float, desired: FloatArray, xc: FloatArray,
                 joint_state: Callable[[], tuple[FloatArray, FloatArray]]) -> LawOutput:
        """One evaluation: an output with ``tau``, ``e``, ``v_r``, ``s_r``, ``s_o``,
        ``parameter_rates``, ``w`` and ``rate`` (the fields the controller's outputs read).

        Args:
            engine: the adaptive law's implementation (``measure``, ``evaluate``;
                :class:`~coop_drake.law.compiled_law.CompiledControlLaw` or the numpy reference).
            meas: ``engine.measure`` of the arm state (the state-only half).
            t: time (s).
            desired: (19,) the desired load state, its quaternion a unit one.
            xc: the controller's continuous state.
            joint_state: returns (q, q̇) of the arms, evaluated when called.
        """
        raise NotImplementedError(f"{type(self).__name__} does not implement evaluate")

    def own_state_rate(self, output: LawOutput) -> FloatArray:
        """Derivative of the law's own state from an :meth:`evaluate` output; none by default."""
        return np.zeros(0)

    def state_rate(self, output: LawOutput, e_f: FloatArray) -> FloatArray:
        """d/dt [P̂_r; P̂_o; ∫e_f; own state] = [parameter rates; e_f; :meth:`own_state_rate`]."""
        return np.concatenate((output.parameter_rates, e_f, self.own_state_rate(output)))
