"""The divergence checks of every plant step, run as the Drake ``Simulator``'s monitor.

:class:`StepMonitor` is installed with ``Simulator.set_monitor``; Drake calls it at
the end of ``Initialize()`` and of every step, with the context at the step's end
time t. It reads the commanded torque τ(t) (the controller's ``actuation`` output, which the
next step computes anyway at that same context: Drake caches it, so the next step
reuses it), the plant's state [q; v] and the controller's state [P̂; ∫e_f]; the
tool and load positions of the drift check are computed from [q] in the same
compiled call.
It stops the run (``EventStatus.ReachedTermination``) on the first of:

* a non-finite entry of the plant state, the controller state or τ;
* |τ_j| above its joint's torque bound (a :class:`TorqueBound`: by default
  :data:`TORQUE_STOP_FACTOR` × that joint's own effort limit; the joint with the
  largest |τ_j| / bound is named);
* a joint speed |q̇_j| above its bound (when a speed bound is given);
* a closed-chain drift ‖p_tool,i − X_WL p_grasp,i‖ above ``max_grasp_drift`` (the arm
  with the largest drift is named);
* a stop signal recorded by a :class:`~coop_drake.app.interrupts.StopSignals`.

The message (:attr:`StepMonitor.violation`) names the exact step time and the arm
and joint (or the arm, or the controller state entry). The controller's arithmetic
is not touched: the checks only read its output.

All the checks, the drift's forward kinematics included, are one compiled call
(:func:`first_violation`) on views of the context's storage; the Python callback
around it is the rest of the cost (see docs/performance.md). The torque evaluation
is not extra work: Drake reuses it for the next step.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import EventStatus

from coop_drake.dynamics.compiled_chain import CompiledArmSet
from coop_drake.dynamics.step_violation import (
    GRASP_DRIFT,
    NONFINITE_CONTROLLER_STATE,
    NONFINITE_PLANT_STATE,
    NONFINITE_TORQUE,
    OK,
    TORQUE_BOUND,
    first_violation,
)
from coop_drake.plant.joint_limits import describe_stacked_joint

#: The default torque stop: a joint's commanded |τ_j| above this many times its own effort
#: limit τ_max,j ends the run. The plant clamps the applied torque to ±τ_max,j, so a
#: command beyond it is already saturated; 5× is far beyond what a saturated but sound
#: run commands (the fault study's wrist joint with its limit cut to 2.5 N·m: 1.9×, measured).
TORQUE_STOP_FACTOR = 5.0


@dataclasses.dataclass(frozen=True)
class TorqueBound:
    """The bound on each commanded |τ_j| that stops a run (one per stacked joint).

    Attributes:
        values: (n,) the bound of each joint (inf: none).
        factor: the factor of :meth:`per_joint` (None: one bound given for every joint).
        effort_limits: (n,) the joints' effort limits (:meth:`per_joint`), else None.
        fallback: the bound of a joint without an effort limit (:meth:`per_joint`).
    """

    values: np.ndarray
    factor: float | None = None
    effort_limits: np.ndarray | None = None
    fallback: float = math.inf

    @classmethod
    def per_joint(cls, effort_limits, factor: float = TORQUE_STOP_FACTOR) -> TorqueBound:
        """``factor`` × each joint's own effort limit. A joint without one (inf, or not
        positive) gets ``factor`` × the largest finite effort limit of all joints (the
        scale of the robots' actuators), so that a divergence there still stops the run;
        inf when no joint has a limit."""
        limits = np.asarray(effort_limits, dtype=float)
        finite = limits[np.isfinite(limits) & (limits > 0)]
        fallback = float(factor * finite.max()) if finite.size else math.inf
        values = np.where(np.isfinite(limits) & (limits > 0), factor * limits, fallback)
        return cls(values=values, factor=float(factor), effort_limits=limits, fallback=fallback)

    @classmethod
    def of(cls, effort_limits, max_torque: float | None = None) -> TorqueBound:
        """The torque stop of a run on joints with these ``effort_limits``: one bound
        ``max_torque`` on every joint when it is given (:meth:`uniform`), else the default
        :meth:`per_joint` one (the simulation's ``run_simulation(max_torque=...)`` and the LCM
        loop's ``hardware.max_torque`` alike)."""
        if max_torque is None:
            return cls.per_joint(effort_limits)
        return cls.uniform(max_torque, len(effort_limits))

    @classmethod
    def uniform(cls, max_torque: float, n: int) -> TorqueBound:
        """One bound ``max_torque`` on every |τ_j| (``run_simulation(max_torque=...)``)."""
        return cls(values=np.full(int(n), float(max_torque)))

    def describe(self, j: int, unit: str = "N·m") -> str:
        """``the bound 200.0 (5 × its effort limit 40 N·m)``: joint j's bound and where it comes from."""
        bound = f"the bound {self.values[j]:.1f}"
        if self.factor is None or self.effort_limits is None:  # per_joint sets both
            return bound
        limit = self.effort_limits[j]
        if math.isfinite(limit) and limit > 0:
            return f"{bound} ({self.factor:g} × its effort limit {limit:.4g} {unit})"
        return f"{bound} ({self.factor:g} × the largest effort limit of all joints; this joint has none)"


def arm_kinematics(arm_set) -> tuple:
    """The kinematic arguments (``nbody`` … ``tool``) of :func:`first_violation` for the
    arms of an ``ArmSet`` (e.g. a controller's ``arm_set``)."""
    arms = CompiledArmSet(arm_set)
    return (arms.nbody, arms.parent, arms.jtype, arms.axis, arms.X_PF, arms.X_MC, arms.qidx, arms.tool)


_NO_ARM_JOINTS = np.zeros(0, dtype=np.int64)
_NO_GRASPS = np.zeros((0, 3))


def first_violation_without_drift(x, xc, tau, torque_bound, kinematics, v_index, speed_bound):
    """:func:`first_violation` without the closed-chain drift check, for a state ``x``
    that holds no load pose (e.g. the arms' measured state on the LCM wire):
    non-finite x, xc, τ; the torque bound; the speed bounds. ``kinematics``:
    :func:`arm_kinematics` of the arms (only its types matter here: the same compiled
    specialisation as the simulation's checks)."""
    return first_violation(x, xc, tau, torque_bound, math.inf, _NO_ARM_JOINTS, 0, _NO_GRASPS, *kinematics, v_index,
                           speed_bound)


def _state_view(vector, values: np.ndarray):
    """A read-only numpy view of a context's ``BasicVector`` (``vector.value()``) if it holds
    exactly ``values`` (the state the checks read), else None (the state is then copied
    out at each step)."""
    value = getattr(vector, "value", None)
    if value is None:
        return None
    view = value()
    if view.shape != values.shape or not np.array_equal(view, values, equal_nan=True):
        return None
    return view


def time_digits(time_step: float) -> int:
    """Decimals that show every step time of a plant with this step (at least 4)."""
    return max(4, int(math.ceil(-math.log10(time_step) - 1e-9)) + 1) if time_step > 0 else 4


class StepMonitor:
    """A ``Simulator`` monitor that checks every step (see the module docstring).

    Args:
        sim: the :class:`~coop_drake.app.simulation.CooperativeSimulation`.
        root_context: the simulator's context (the monitor's sub-contexts are taken from it once).
        torque_bound: the :class:`TorqueBound` on each |τ_j| (or one number for every joint; inf: none).
        max_grasp_drift: bound on each arm's tool/grasp position mismatch (m); inf skips
            the check (and the position kinematics it evaluates at each step).
        speed_bound: (n,) bound on each stacked |q̇_j|, or None.
        max_speed_ratio: the ratio ``speed_bound`` came from (for the message).
        stop: a :class:`~coop_drake.app.interrupts.StopSignals` whose ``received`` ends the run, or None.

    Attributes:
        violation: the message of the bound that stopped the run, or None.
        violation_code, violation_index: that check's code and index (:func:`first_violation`).
        interrupted: the signal number that stopped the run, or None.
        stop_time: the step time at which the run was stopped, or None.
        calls: how many times Drake called the monitor.
    """

    def __init__(self, sim, root_context, *, torque_bound, max_grasp_drift: float,
                 speed_bound: np.ndarray | None = None, max_speed_ratio: float | None = None, stop=None):
        h = sim.cooperative_plant
        self._sim = sim
        self._diagram = sim.diagram
        self._plant = h.plant
        self._plant_context = h.plant.GetMyContextFromRoot(root_context)
        self._controller = sim.controller
        self._controller_context = sim.controller.GetMyContextFromRoot(root_context)
        self._actuation = sim.controller.get_actuation_output_port()
        if not isinstance(torque_bound, TorqueBound):
            torque_bound = TorqueBound.uniform(torque_bound, h.n)
        self._torque_bound = torque_bound
        self._torque_values = np.ascontiguousarray(torque_bound.values, dtype=float)
        self._max_grasp_drift = float(max_grasp_drift)
        # An infinite max_grasp_drift skips the drift check and its kinematics.
        checked_arms = range(h.k) if math.isfinite(self._max_grasp_drift) else range(0)
        self._grasp_in_load = np.array([h.X_LoadTool[i].translation() for i in checked_arms],
                                       dtype=float).reshape(-1, 3)
        # The arms' kinematics for the drift: the controller's arm models (the plant's arms
        # at their true base poses), compiled; the stacked arm joints' and the load's
        # places in the plant state.
        self._arm_q = np.concatenate(h.plant_q_indices).astype(np.int64)
        self._load_q = int(h.load_q_indices[0])
        self._kinematics = arm_kinematics(sim.controller.arm_set)
        nq = h.plant.num_positions()
        self._nq = nq
        self._v_index = (nq + np.concatenate(h.plant_v_indices)).astype(np.int64)
        self._speed_bound = np.zeros(0) if speed_bound is None else np.asarray(speed_bound, dtype=float)
        self._max_speed_ratio = max_speed_ratio
        # Read-only views of the plant's [q; v] and the controller's [P̂; ∫e_f] in the
        # context's own storage (Drake updates it in place): no copy, no call per step.
        # Where the layout differs, the values are copied out at each step instead.
        self._x = _state_view(self._plant_context.get_discrete_state_vector(),
                              h.plant.GetPositionsAndVelocities(self._plant_context))
        self._xc = _state_view(self._controller_context.get_continuous_state_vector(),
                               self._controller_context.get_continuous_state_vector().CopyToVector())
        self._digits = time_digits(sim.scenario.time_step)
        self._stop = stop
        self.violation: str | None = None
        self.violation_code: int = OK
        self.violation_index: int = -1
        self.interrupted: int | None = None
        self.stop_time: float | None = None
        self.calls = 0

    def __call__(self, root_context):
        """Drake's monitor callback: None (go on) or ``EventStatus.ReachedTermination``."""
        self.calls += 1
        stop = self._stop
        if stop is not None and stop.received is not None:
            self.interrupted = stop.received
            self.stop_time = root_context.get_time()
            return EventStatus.ReachedTermination(self._diagram, "stop signal")
        plant, context = self._plant, self._plant_context
        x = self._x if self._x is not None else plant.GetPositionsAndVelocities(context)
        xc = self._xc if self._xc is not None else self._controller_context.get_continuous_state_vector().CopyToVector()
        tau = self._actuation.Eval(self._controller_context)
        code, index, value = first_violation(x, xc, tau, self._torque_values, self._max_grasp_drift, self._arm_q,
                                             self._load_q, self._grasp_in_load, *self._kinematics, self._v_index,
                                             self._speed_bound)
        if code == OK:
            return None
        self.violation_code, self.violation_index = int(code), int(index)
        self.violation = self._message(code, index, value, root_context.get_time())
        self.stop_time = root_context.get_time()
        return EventStatus.ReachedTermination(self._diagram, self.violation)

    def _at(self, t: float) -> str:
        return f"at t = {t:.{self._digits}f} s"

    def _joint(self, j: int) -> str:
        return describe_stacked_joint(self._sim.joint_limits, j)

    def _plant_state_entry(self, i: int) -> str:
        """``q of arm 'left', joint 'iiwa_joint_2'`` or ``the load's v[3]`` for plant state entry i."""
        h = self._sim.cooperative_plant
        part, k = ("q", i) if i < self._nq else ("v", i - self._nq)
        indices = h.plant_q_indices if part == "q" else h.plant_v_indices
        start = 0
        for arm_indices in indices:
            hits = np.flatnonzero(np.asarray(arm_indices) == k)
            if hits.size:
                return f"{part} of {self._joint(start + int(hits[0]))}"
            start += len(arm_indices)
        return f"the load's {part}[{k}] (plant {part} index {k})"

    def _message(self, code: int, j: int, value: float, t: float) -> str:
        if code == NONFINITE_PLANT_STATE:
            return f"non-finite plant state ({self._plant_state_entry(j)} = {value}) {self._at(t)}"
        if code == GRASP_DRIFT:
            name = self._sim.cooperative_plant.arm_names[j]
            return (f"closed-chain drift {value:.3g} m of arm {name!r} exceeds {self._max_grasp_drift:.3g} m "
                    f"{self._at(t)}")
        return violation_message(code, j, value, self._at(t), self._controller, self._sim.joint_limits,
                                 self._torque_bound, self._speed_bound, self._max_speed_ratio)


def controller_state_entry(controller, i: int) -> str:
    """``P̂_r[3]``, ``P̂_o[0]`` or ``∫e_f[5]``: the name of entry i of the controller's state."""
    for name, s in controller.state_slices().items():
        if s.start <= i < s.stop:
            label = {"P_r": "P̂_r", "P_o": "P̂_o", "int_e_f": "∫e_f"}.get(name, name)
            return f"{label}[{i - s.start}]"
    return f"entry {i}"


def violation_message(code: int, j: int, value: float, at: str, controller, joint_limits,
                      torque_bound: TorqueBound, speed_bound, max_speed_ratio) -> str:
    """The words of a failed check of :func:`first_violation` about the controller's state, the
    torque or a joint's speed (the simulation's step monitor and the LCM control loop say
    the same): ``j`` and ``value`` as :func:`first_violation` returns them, ``at`` the time
    (``"at t = 1.2340 s"``), ``joint_limits`` the stacked joints' limits (their names),
    ``torque_bound`` the :class:`TorqueBound` in use."""
    if code == NONFINITE_CONTROLLER_STATE:
        return f"non-finite controller state ({controller_state_entry(controller, j)} = {value}) {at}"
    if code == NONFINITE_TORQUE:
        return f"non-finite torque {value} on {describe_stacked_joint(joint_limits, j)} {at}"
    if code == TORQUE_BOUND:
        unit = joint_limits[j].effort_unit if 0 <= j < len(joint_limits) else "N·m"
        return (f"torque {value:.1f} on {describe_stacked_joint(joint_limits, j)} "
                f"exceeds {torque_bound.describe(j, unit)} {at}")
    lim = joint_limits[j]
    return (f"speed {value:.4g} {lim.velocity_unit} of {lim.describe()} exceeds {speed_bound[j]:.4g} "
            f"{lim.velocity_unit} (its limit {lim.velocity_limit:.4g}) {at} (max_speed_ratio {max_speed_ratio:g})")

