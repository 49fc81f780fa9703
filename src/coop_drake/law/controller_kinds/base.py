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
from collections.abc import Callable
from typing import ClassVar

import numpy as np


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
    """

    arm_set: object
    gains: object
    grasp_offsets_load: np.ndarray
    R_tool_load: np.ndarray
    initial_robot_parameters: np.ndarray
    initial_load_parameters: np.ndarray
    P_r: slice
    P_o: slice
    int_e_f: slice
    own_state: slice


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

    @classmethod
    def from_scenario(cls, baseline, *, gains, mass_matrices, initial_posture) -> ControllerLaw:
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

    def initial_own_state(self) -> np.ndarray:
        """Initial values of the law's own continuous state (after ∫e_f); none by default."""
        return np.zeros(0)

    def evaluate(self, engine, meas, t: float, desired: np.ndarray, xc: np.ndarray,
                 joint_state: Callable[[], tuple]):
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

    def own_state_rate(self, output) -> np.ndarray:
        """Derivative of the law's own state from an :meth:`evaluate` output; none by default."""
        return np.zeros(0)

    def state_rate(self, output, e_f: np.ndarray) -> np.ndarray:
        """d/dt [P̂_r; P̂_o; ∫e_f; own state] = [parameter rates; e_f; :meth:`own_state_rate`]."""
        return np.concatenate((output.parameter_rates, e_f, self.own_state_rate(output)))
