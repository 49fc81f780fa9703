"""The adaptive cooperative controller of Theorem 1 (eqs. 44–47) as a Drake LeafSystem."""

from __future__ import annotations

import math
from collections import namedtuple
from collections.abc import Sequence

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, InputPort, LeafSystem, OutputPort

from coop_drake.dynamics.arm_chain import ArmSet, true_parameters
from coop_drake.dynamics.compiled_chain import all_finite
from coop_drake.dynamics.inertial_parameters import load_parameter_violation, robot_parameter_violations
from coop_drake.dynamics.robot_parameters import checked_joint_term_rule
from coop_drake.errors import GainError, InputError, ParameterEstimateError, SingularJacobianError
from coop_drake.law.compiled_law import CompiledControlLaw, quaternion_norm_if_finite
from coop_drake.law.controller_kinds import AdaptiveLaw, ControllerLaw, LawSetup
from coop_drake.law.gains import ControllerGains
from coop_drake.law.layout import COMPOSITE_FILTER_STATE, ESTIMATOR_STATE, LOAD_PARAMETER_COUNT, LOAD_PARAMETER_NAMES
from coop_drake.law.reference_law import ArmLayout
from coop_drake.law.signals import SignalDimensions, controller_signals, port_list_lines
from coop_drake.plant.arm_model import arm_chain_of
from coop_drake.systems.cache_entries import object_value_producer
from coop_drake.trajectories.load_state_layout import DESIRED_LOAD_STATE_COMPONENTS, DESIRED_LOAD_STATE_SIZE, QUATERNION

_InternalForceEstimate = namedtuple("_InternalForceEstimate", ("F_I", "e_f"))  # (6k,) each (eq. 16)


def _field_reader(field: tuple):
    """The value of an output from its source's value: the attribute ``field[0]``, or the
    attributes of ``field`` stacked (``("w", "rate")``: [w_t, λ_t])."""
    if len(field) == 1:
        name = field[0]
        return lambda source: getattr(source, name)
    return lambda source: np.hstack([getattr(source, name) for name in field])


class AdaptiveCooperativeController(LeafSystem):
    """Adaptive velocity-tracking control of k redundant arms holding one load.

    Implements eqs. (29)–(47) of Zribi, Ahmad & Luo (1996): torque (44) with the
    force term (45), and the parameter update laws (46)–(47) as continuous state.
    With ``gains.composite`` on (beyond the paper, off by default), (47) gains the
    prediction-error term of composite adaptation and the continuous state its filter
    states, after the kind's own state (:mod:`coop_drake.law.composite_adaptation`,
    ``state_slices()["composite_filter"]``). Given another ``law`` (a controller kind of
    :mod:`coop_drake.law.controller_kinds`: the baselines), the same system runs that law
    instead, with the same ports.

    .. pydrake_system::

        name: AdaptiveCooperativeController
        input_ports:
        - arm_state
        - desired_load_state
        - measured_wrenches
        output_ports:
{pydrake_output_ports}

    Each port has one getter named after it, ``get_<name>_input_port()`` /
    ``get_<name>_output_port()``: {getters}.

    Input ports:
        arm_state: (2n) stacked [q_1 … q_k; q̇_1 … q̇_k], arms in construction order.
        desired_load_state: (19) [p_d (3), unit quaternion w, x, y, z (4), v_d (3),
            ω_d (3), a_d (3), α_d (3)], world frame. A quaternion whose norm is off
            by more than 1e-3 is rejected; a smaller deviation is normalised.
            :data:`coop_drake.systems.trajectory_source.DesiredLoadState` names its
            components (``DesiredLoadState(v).quaternion_w`` …).
        measured_wrenches: (6k) F_e per arm, [f; η] that the arm applies ON the
            load, at its grasp point, in the world frame (eqs. 2, 4).

    Output ports:
{output_ports}

    The outputs are {table} (:func:`coop_drake.law.signals.controller_signals`: sizes,
    units, labels and this list); ``logged_signals`` holds the same values as the others
    in one port (one Python call per sample) for loggers, rows of each:
    :meth:`logged_signal_rows`.

    State (continuous): [P̂_r (s_r); P̂_o (7); ∫e_f (6k)] with derivatives (46),
    (47) and e_f; then another ``law``'s own state, if it has one.

    Evaluation and caching. The law is split in two cache entries: the kinematic
    half (Jacobians, pseudo-inverses, null-space terms, grasp matrix) depends on
    ``arm_state`` only; the other half on time, state and ``desired_load_state``.
    ``actuation`` does not depend on ``measured_wrenches`` (only ∫e_f does), so
    there is no direct feedthrough from the wrench sensor. On a discrete plant,
    Drake's simulator asks for the state derivative right after the plant step
    and for the actuation at the start of the next step: the same measured state
    at two times, so the kinematic half is computed once per step.

    Args:
        arm_plants: one finalized, unconstrained MultibodyPlant per arm holding that
            arm alone with its base welded at its true base pose (the controller's
            kinematic model; its inertias are the TRUE values, used only for
            :func:`true_parameters`, never by the law): from
            :func:`~coop_drake.plant.cooperative_plant.arm_controller_plant` for a
            scenario, :func:`~coop_drake.plant.arm_model.arm_controller_plants` for
            a plant built in pydrake.
        grasp_poses: X_LT_i, the pose of each arm's tool frame in the load frame.
        initial_robot_parameters: P̂_r(0), length s_r, in the layout
            ``self.arm_set.parameter_layout`` (:mod:`coop_drake.dynamics.robot_parameters`):
            per arm 10 per moving body (each a rigid body: mass > 0, inertia about its COM
            positive definite and satisfying the triangle inequality; all zeros for a body
            that is massless in the model), then the armatures, then the frictions.
        initial_load_parameters: P̂_o(0) = [m, Ixx, Iyy, Izz, Ixy, Ixz, Iyz], a
            rigid body too.
        gains: validated :class:`ControllerGains` (build it with
            :meth:`ControllerGains.build`, or with :func:`make_gains`).
        tool_body: the name of the body that carries the grasp in each arm plant: one name for
            every arm, or one per arm (arms of different models may name their tool bodies
            differently).
        check_inputs: stop with :class:`InputError` on NaN/Inf inputs.
        engine: the class of the adaptive law's implementation that computes ``measure`` and
            ``evaluate`` (``self.law``), called as ``engine(arm_set, layout, p_tool_load,
            R_tool_load, gains, initial_estimates=(P̂_r(0), P̂_o(0)))``. None (default): the
            numba kernels, :class:`~coop_drake.law.compiled_law.CompiledControlLaw` (a few µs
            per evaluation). Tests pass the numpy reference,
            :class:`~coop_drake.law.reference_law.NumpyControlLaw` (the oracle: same results
            to rounding, several times slower); it is not a user option.
        model_armature, model_friction: which joints of each arm get an armature
            I_a,j and a viscous friction b_j parameter in P_r (``"auto"``: those whose
            arm plant declares a nonzero reflected inertia / damping; ``"all"``;
            ``"none"``; see :func:`coop_drake.plant.arm_model.arm_chain_from_plant`).
        law: the controller kind the system runs, a
            :class:`~coop_drake.law.controller_kinds.ControllerLaw` (its own continuous state,
            if any, follows ∫e_f); None (default): :class:`~coop_drake.law.controller_kinds.AdaptiveLaw`,
            the paper's law. The system calls it through one interface: ``evaluate`` for the
            outputs, ``state_rate`` for the state derivative.

    Raises:
        ParameterEstimateError: P̂_r(0) or P̂_o(0) of the wrong size, non-finite, or
            not physically valid (the message names the arm and body, or the load).
        GainError: gains built for other arms, or composite adaptation with another kind
            than the adaptive law.
    """

    def __init__(
        self,
        arm_plants: Sequence[MultibodyPlant],
        grasp_poses: Sequence[RigidTransform],
        initial_robot_parameters,
        initial_load_parameters,
        gains: ControllerGains,
        *,
        tool_body: str | Sequence[str] = "tool",
        check_inputs: bool = True,
        engine: type | None = None,
        model_armature: str = "auto",
        model_friction: str = "auto",
        law: ControllerLaw | None = None,
    ):
        super().__init__()
        if len(arm_plants) == 0:
            raise ValueError("at least one arm is required")
        if len(grasp_poses) != len(arm_plants):
            raise ValueError(f"{len(arm_plants)} arm plants but {len(grasp_poses)} grasp poses")
        rules = {"armature": checked_joint_term_rule("model_armature", model_armature),
                 "friction": checked_joint_term_rule("model_friction", model_friction)}
        tool_bodies = [tool_body] * len(arm_plants) if isinstance(tool_body, str) else list(tool_body)
        if len(tool_bodies) != len(arm_plants):
            raise ValueError(f"{len(arm_plants)} arm plants but {len(tool_bodies)} tool body names")
        self.arm_set = ArmSet([arm_chain_of(p, body, **rules) for p, body in zip(arm_plants, tool_bodies)])
        dofs = [c.n for c in self.arm_set.chains]
        for i, d in enumerate(dofs):
            if d < 6:
                raise ValueError(f"arm {i} ({self.arm_set.chains[i].name!r}) has {d} joints; at least 6 are needed "
                                 "for a 6-D load task")
        self.k = len(dofs)
        self.n = int(sum(dofs))
        self.num_robot_parameters = self.arm_set.n_params
        P_r0 = np.asarray(initial_robot_parameters, dtype=float).reshape(-1)
        P_o0 = np.asarray(initial_load_parameters, dtype=float).reshape(-1)
        if P_r0.shape != (self.num_robot_parameters,):
            raise ParameterEstimateError(
                f"initial_robot_parameters: {self.num_robot_parameters} values "
                f"({self.arm_set.parameter_layout.description()}) are required, got {P_r0.size}"
            )
        if P_o0.shape != (LOAD_PARAMETER_COUNT,):
            raise ParameterEstimateError(
                f"initial_load_parameters: {LOAD_PARAMETER_COUNT} values [{', '.join(LOAD_PARAMETER_NAMES)}] are "
                f"required, got {P_o0.size}")
        if not (np.all(np.isfinite(P_r0)) and np.all(np.isfinite(P_o0))):
            raise ParameterEstimateError("initial parameter estimates contain NaN or Inf")
        _check_rigid_body_estimates(self.arm_set.chains, P_r0, P_o0)
        if gains.K_r.shape != (self.n, self.n) or gains.mu.shape != (self.k,):
            raise GainError("gains were built for a different number of arms or joints")
        if gains.adaptation_r.shape[0] != self.num_robot_parameters:
            raise GainError("gains were built for a different robot parameter count")
        self.gains = gains
        self.layout = ArmLayout(dofs, gains.q_c, gains.M_h)
        X_TL = [X.inverse() for X in grasp_poses]
        self._p_tool_load = np.array([X.translation() for X in X_TL])
        self._R_tool_load = np.array([X.rotation().matrix() for X in X_TL])
        self.grasp_offsets_load = np.array([X.translation() for X in grasp_poses])  # r_i in the load frame
        self._initial_estimates = (P_r0, P_o0)  # P̂(0), for gains.modifications
        #: The adaptive law's implementation (``measure`` and ``evaluate``), see ``engine``; a test
        #: may replace it by another :meth:`make_engine` before the first evaluation.
        self.law = self.make_engine(CompiledControlLaw if engine is None else engine)
        self._check = bool(check_inputs)
        #: How often each half of the law was computed (for benchmarks and tests).
        self.evaluation_counts = {"measurement": 0, "law": 0}
        k, n, s_r = self.k, self.n, self.num_robot_parameters
        state = ESTIMATOR_STATE.slices(s_r=s_r, k=k)
        self._slice_P_r, self._slice_P_o, self._slice_int = state["P_r"], state["P_o"], state["int_e_f"]
        #: The controller kind this system runs (:mod:`coop_drake.law.controller_kinds`).
        self.controller_law = AdaptiveLaw() if law is None else law
        own_state = np.asarray(self.controller_law.initial_own_state(), float).reshape(-1)
        own_end = self._slice_int.stop + own_state.size
        # Composite adaptation's filter states (beyond the paper, off by default), after the own state.
        filter_size = COMPOSITE_FILTER_STATE.size() if gains.composite.enabled else 0
        if filter_size and not isinstance(self.controller_law, AdaptiveLaw):
            raise GainError(f"composite adaptation modifies the update law (47): it needs the adaptive kind, not "
                            f"{self.controller_law.kind!r}")
        self._slice_filter = slice(own_end, own_end + filter_size)
        self.controller_law.bind(LawSetup(
            arm_set=self.arm_set, gains=gains, grasp_offsets_load=self.grasp_offsets_load,
            R_tool_load=self._R_tool_load, initial_robot_parameters=P_r0, initial_load_parameters=P_o0,
            P_r=self._slice_P_r, P_o=self._slice_P_o, int_e_f=self._slice_int,
            own_state=slice(self._slice_int.stop, own_end), composite_filter=self._slice_filter))

        self._arm_state_port = self.DeclareVectorInputPort("arm_state", 2 * n)
        self._desired_load_state_port = self.DeclareVectorInputPort("desired_load_state", DESIRED_LOAD_STATE_SIZE)
        self._measured_wrenches_port = self.DeclareVectorInputPort("measured_wrenches", 6 * k)
        x0 = np.concatenate((P_r0, P_o0, np.zeros(6 * k), own_state, np.zeros(filter_size)))
        self.DeclareContinuousState(BasicVector(x0))
        state_ticket = self.xc_ticket()

        self._measurement_cache = self.DeclareCacheEntry(
            "arm measurement (state-only half of the law)",
            object_value_producer(self._calc_measurement),
            {self.input_port_ticket(self._arm_state_port.get_index())},
        )
        self._law_cache = self.DeclareCacheEntry(
            "control law (eqs. 29-47)",
            object_value_producer(self._calc_law),
            {
                self._measurement_cache.ticket(),
                self.time_ticket(),
                state_ticket,
                self.input_port_ticket(self._desired_load_state_port.get_index()),
            },
        )
        self._force_cache = self.DeclareCacheEntry(
            "internal force error",
            object_value_producer(self._calc_force),
            {self._measurement_cache.ticket(), self.input_port_ticket(self._measured_wrenches_port.get_index())},
        )
        # Every output is a row of the signal table (coop_drake.law.signals), read from one of
        # four sources; the same rows make the named ports and ``logged_signals`` (all of them
        # but ``actuation`` in one port, for loggers).
        self._signal_sources = {
            "law": (self._law, self._law_cache.ticket()),
            "measurement": (self._meas, self._measurement_cache.ticket()),
            "force": (self._force_estimate, self._force_cache.ticket()),
            "state": (self._state_views, state_ticket),
        }
        dims = SignalDimensions(tuple(c.name for c in self.arm_set.chains), tuple(dofs),
                                tuple(self.robot_parameter_labels()))
        self._logged_layout, self._output_ports, rows = [], {}, 0
        for spec in controller_signals():
            read, ticket = self._signal_sources[spec.source]
            size, value = spec.size(dims), _field_reader(spec.field)
            self._output_ports[spec.name] = self.DeclareVectorOutputPort(
                spec.name, size, lambda c, o, read=read, value=value: o.SetFromVector(value(read(c))), {ticket})
            if spec.bundled:
                self._logged_layout.append((spec.name, slice(rows, rows + size), spec.source, value))
                rows += size
        self._actuation_port = self._output_ports["actuation"]
        self._logged_signals_port = self.DeclareVectorOutputPort(
            "logged_signals", rows, self._calc_logged_signals,
            {ticket for _, ticket in self._signal_sources.values()})

    # --- ports: one getter per port, named get_<port name>_<input|output>_port ----------
    def get_arm_state_input_port(self) -> InputPort:
        """``arm_state`` (2n): stacked [q; q̇]."""
        return self._arm_state_port

    def get_desired_load_state_input_port(self) -> InputPort:
        """``desired_load_state`` (19): [p_d, quaternion, v_d, ω_d, a_d, α_d]."""
        return self._desired_load_state_port

    def get_measured_wrenches_input_port(self) -> InputPort:
        """``measured_wrenches`` (6k): F_e per arm (eqs. 2, 4)."""
        return self._measured_wrenches_port

    # get_<name>_output_port() of each output of the signal table: generated below the class.

    def get_logged_signals_output_port(self) -> OutputPort:
        """``logged_signals``: every output but ``actuation``, stacked (rows: :meth:`logged_signal_rows`)."""
        return self._logged_signals_port

    def logged_signal_rows(self) -> dict:
        """{output port name: its rows in ``logged_signals``}, in the port's order."""
        return {name: rows for name, rows, _, _ in self._logged_layout}

    # --- parameters -------------------------------------------------------------------
    def true_robot_parameters(self) -> np.ndarray:
        """P_r of the arm plants the controller was built from (for reporting only)."""
        return np.concatenate([true_parameters(c) for c in self.arm_set.chains])

    def robot_parameter_count(self) -> int:
        """s_r = Σ (10·b_i + n_a,i + n_f,i): bodies, armature joints and friction joints."""
        return self.num_robot_parameters

    def robot_parameter_labels(self, arm_names=None) -> tuple:
        """One label per entry of P̂_r (``<arm>/<body>.m``, ``<arm>/<joint>.armature`` …,
        :meth:`coop_drake.dynamics.robot_parameters.RobotParameterLayout.labels`)."""
        return self.arm_set.parameter_layout.labels(arm_names)

    def state_slices(self) -> dict:
        """Slices of [P̂_r; P̂_o; ∫e_f] in the controller's continuous state (and of composite
        adaptation's filter state, ``composite_filter``, when it is on)."""
        out = {"P_r": self._slice_P_r, "P_o": self._slice_P_o, "int_e_f": self._slice_int}
        if self._slice_filter.stop > self._slice_filter.start:
            out["composite_filter"] = self._slice_filter
        return out

    # --- calculations -----------------------------------------------------------------
    def _input_entry_names(self, port: str) -> list[str]:
        """Names of the entries of an input port, e.g. ``qdot left/iiwa_joint_4``, ``right fz``."""
        chains = self.arm_set.chains
        if port == "arm_state":
            joints = [f"{c.name}/{joint}" for c in chains for joint in c.position_names]
            return [f"q {j}" for j in joints] + [f"qdot {j}" for j in joints]
        if port == "measured_wrenches":
            return [f"{c.name} {axis}" for c in chains for axis in ("fx", "fy", "fz", "tx", "ty", "tz")]
        return list(DESIRED_LOAD_STATE_COMPONENTS)

    def _fail_if_not_finite(self, context, name: str, x: np.ndarray) -> None:
        if self._check and not all_finite(x):
            bad = np.flatnonzero(~np.isfinite(x))
            names = self._input_entry_names(name)
            raise InputError(
                f"{type(self).__name__}: input port '{name}' has NaN/Inf at t = "
                f"{context.get_time():.6f} s in {', '.join(names[j] for j in bad[:8])}"
                f"{' …' if bad.size > 8 else ''} (entries {bad[:8].tolist()})"
            )

    def _meas(self, context):
        return self._measurement_cache.Eval(context)

    def _law(self, context):
        return self._law_cache.Eval(context)

    def _calc_measurement(self, context, value) -> None:
        self.evaluation_counts["measurement"] += 1
        x = self._arm_state_port.Eval(context)
        self._fail_if_not_finite(context, "arm_state", x)
        n = self.n
        try:
            meas = self.law.measure(x[:n], x[n:], validate=False)  # sizes fixed by the port
        except SingularJacobianError as e:
            if e.arm is None:
                raise
            raise SingularJacobianError.for_arm(e.arm, self.arm_set.chains[e.arm].name) from None
        value.set_value(meas)

    def make_engine(self, engine: type):
        """An implementation of the adaptive law for this controller: ``engine`` (a class,
        :class:`~coop_drake.law.compiled_law.CompiledControlLaw` or the numpy reference
        :class:`~coop_drake.law.reference_law.NumpyControlLaw`) built with the controller's
        arms, layout, grasps, gains and P̂(0)."""
        return engine(self.arm_set, self.layout, self._p_tool_load, self._R_tool_load, self.gains,
                      initial_estimates=self._initial_estimates)

    def _calc_law(self, context, value) -> None:
        """The law cache entry: the kind's ``evaluate`` on this context."""
        self.evaluation_counts["law"] += 1
        desired = self._checked_desired(context)
        value.set_value(self.controller_law.evaluate(
            self.law, self._meas(context), context.get_time(), desired, self.estimator_state(context),
            lambda: self._joint_state(context)))

    def _joint_state(self, context) -> tuple:
        """(q, q̇) of ``arm_state``."""
        x = self._arm_state_port.Eval(context)
        return x[:self.n], x[self.n:]

    def _checked_desired(self, context) -> np.ndarray:
        """``desired_load_state`` at ``context``, its quaternion normalised; InputError on NaN/Inf
        or a quaternion norm off by more than 1e-3."""
        desired = self._desired_load_state_port.Eval(context)
        qn = quaternion_norm_if_finite(desired) if self._check else 1.0
        if not math.isfinite(qn):
            self._fail_if_not_finite(context, "desired_load_state", desired)
        if abs(qn - 1.0) > 1e-3:
            raise InputError(
                f"{type(self).__name__}: desired_load_state quaternion has norm {qn:.6f} "
                f"at t = {context.get_time():.6f} s (a unit quaternion w, x, y, z is required)"
            )
        if qn != 1.0:
            desired[QUATERNION] /= qn  # Eval returned a copy
        return desired

    def _calc_force(self, context, value) -> None:
        value.set_value(self._internal_force(context))

    def _internal_force(self, context) -> tuple:
        """(F_I, e_f) (eq. 16) at ``context``, computed (the cache entry behind
        ``internal_force_error`` holds the same values)."""
        F_e = self._measured_wrenches_port.Eval(context)
        self._fail_if_not_finite(context, "measured_wrenches", F_e)
        return self.law.internal_force_error(self._meas(context), F_e, validate=False)

    def _state_views(self, context):
        """The estimator state [P̂_r; P̂_o; ∫e_f] at ``context`` as named views (layout ESTIMATOR_STATE)."""
        xc = self.estimator_state(context)
        return ESTIMATOR_STATE.views(xc[:self._slice_int.stop], s_r=self.num_robot_parameters, k=self.k)

    def _force_estimate(self, context) -> _InternalForceEstimate:
        """(F_I, e_f) of the cache entry behind ``internal_force_error``, named."""
        return _InternalForceEstimate(*self._force_cache.Eval(context))

    def estimator_state(self, context) -> np.ndarray:
        """[P̂_r; P̂_o; ∫e_f; the kind's own state], the controller's continuous state, at ``context``."""
        return context.get_continuous_state_vector().CopyToVector()

    def state_derivative(self, context) -> np.ndarray:
        """d/dt [P̂_r; P̂_o; ∫e_f; own state] at ``context`` (the adaptive law: [(46); (47); e_f])."""
        e_f = self._internal_force(context)[1]  # once per step: no cache entry in between
        rate = self.controller_law.state_rate(self._law(context), e_f)
        if self._slice_filter.stop == self._slice_filter.start:
            return rate
        # composite adaptation's filters, λ([Φ; 1; G F_e] − state) (the port was checked by _internal_force)
        F_e = self._measured_wrenches_port.Eval(context)
        xc = context.get_continuous_state_vector().CopyToVector()
        return np.concatenate((rate, self.law.composite_filter_rate(self._meas(context), F_e, xc[self._slice_filter],
                                                                    validate=False)))

    def _calc_logged_signals(self, context, output) -> None:
        """``logged_signals``: each source evaluated once, each output's value copied to its rows."""
        sources = {source: read(context) for source, (read, _) in self._signal_sources.items()}
        out = output.get_mutable_value()
        for _, rows, source, value in self._logged_layout:
            out[rows] = value(sources[source])

    def DoCalcTimeDerivatives(self, context, derivatives) -> None:
        derivatives.get_mutable_vector().SetFromVector(self.state_derivative(context))


def _output_getter(name: str, size, description: str):
    def getter(self) -> OutputPort:
        return self._output_ports[name]

    getter.__name__ = getter.__qualname__ = f"get_{name}_output_port"
    getter.__doc__ = f"``{name}`` ({size}): {description}."
    return getter


def _generate_output_getters(cls) -> None:
    """``get_<name>_output_port()`` for each controller output of the signal table
    (:func:`coop_drake.law.signals.controller_signals`), and the class docstring's port lists."""
    specs = controller_signals()
    for spec in specs:
        getter = _output_getter(spec.name, spec.size, spec.description)
        getter.__qualname__ = f"{cls.__name__}.{getter.__name__}"
        setattr(cls, getter.__name__, getter)
    names = [s.name for s in specs] + ["logged_signals"]
    cls.__doc__ = (cls.__doc__
                   .replace("{pydrake_output_ports}", "\n".join(f"        - {n}" for n in names))
                   .replace("{getters}", ", ".join(f"``get_{n}_input_port()``" for n in
                                                  ("arm_state", "desired_load_state", "measured_wrenches"))
                            + ", " + ", ".join(f"``get_{n}_output_port()``" for n in names))
                   .replace("{table}", "the rows of :data:`coop_drake.law.signals.SIGNALS` whose source is the "
                                       "controller")
                   .replace("{output_ports}", "\n".join(port_list_lines("        "))))


_generate_output_getters(AdaptiveCooperativeController)


def _check_rigid_body_estimates(chains, P_r0: np.ndarray, P_o0: np.ndarray) -> None:
    """Raises ParameterEstimateError naming the first arm body (or the load) whose initial
    estimate is not a rigid body (:mod:`coop_drake.dynamics.inertial_parameters`); an all-zero
    body is accepted where the model's body is massless."""
    start = 0
    for i, chain in enumerate(chains):
        block = P_r0[start:start + 10 * chain.b]
        for j, reason in robot_parameter_violations(block, massless=~np.any(chain.inertia, axis=1)):
            first = start + 10 * j
            raise ParameterEstimateError(
                f"initial_robot_parameters: arm {i} ({chain.name!r}), body {chain.body_names[j]!r} (entries "
                f"{first}-{first + 9}) is not a physically valid estimate: {reason}"
            )
        start += chain.parameter_layout.size  # the bodies, then armatures and frictions
    reason = load_parameter_violation(P_o0)
    if reason:
        raise ParameterEstimateError(f"initial_load_parameters: the load is not a physically valid estimate: {reason}")


def AddAdaptiveCooperativeController(builder, *args, **kwargs) -> AdaptiveCooperativeController:
    """Adds an :class:`AdaptiveCooperativeController` to ``builder`` and returns it, named
    after its law's kind (``adaptive_cooperative_controller`` for the paper's law,
    ``<kind>_controller`` for another ``law=``).

    The ports are not connected; see :func:`coop_drake.app.simulation.build_simulation`
    for the full wiring.
    """
    controller = builder.AddSystem(AdaptiveCooperativeController(*args, **kwargs))
    law = controller.controller_law
    controller.set_name(law.system_name or f"{law.kind}_controller")
    return controller
