"""Pre-flight check of a scenario: replay the desired load motion kinematically, before any
dynamics, and compare every arm joint with the limits of its model.

:func:`preflight_check` starts from the solved initial configuration and integrates
each arm's joints with the controller's own redundancy resolution (eqs. 33–34):

    q̇_i = v_r,i = J_i⁺ v_o,i + μ_i P_Ji ∇H_i,     v_o,i = ẋ_d − γ e_i,

where e_i is the load pose error seen through arm i's kinematics and grasp
(x = K_i(q_i), eq. 21), J_i the Jacobian of the load's centre of mass carried by arm
i's tool (eq. 21), J_i⁺ its right pseudo-inverse (eq. 22; damped below the
controller's ``singularity_threshold`` exactly as the controller does), P_Ji the
null-space projector (eq. 22) and ∇H_i = M_h (q_i − q_c) (eqs. 88, 92). The
numpy reference functions of :mod:`coop_drake.dynamics` and
:mod:`coop_drake.geometry` do the work.

Why this rather than inverse kinematics along the path: the arms are redundant
(n_i > 6), so an IK solution at each instant is one of infinitely many and a
per-sample IK (the initial-configuration solver, with its cost to the nominal
posture) need not pick the posture the controller steers to, nor give smooth joint
speeds between samples. Integrating eq. (33) reproduces the controller's choice in
the null space (the self-motion towards q_c with rate μ_i) and gives q̇ directly;
the error feedback −γe keeps the integrated chains on the desired load path (the
replay's own tracking error is reported), so explicit Euler at a small multiple of
the scenario's time step (:data:`REPLAY_STEP_MULTIPLE`) is accurate enough.

Along the replayed path, per arm and per joint (named ``arm/joint``):

* the joint-limit margin: the smallest distance to a position limit, when, and at
  which limit (negative: the limit is crossed);
* the peak joint speed |q̇_j| against the model's velocity limit;
* the smallest singular value of J_i, against :func:`sigma_min_threshold`;
* an inverse-dynamics torque estimate with the TRUE model, against the effort
  limit: τ_i = M_i(q_i) q̈_i + C_i(q_i, q̇_i) q̇_i + g_i(q_i) from Drake's
  ``CalcInverseDynamics`` on the arm's controller plant minus
  ``CalcGravityGeneralizedForces`` (``CalcInverseDynamics`` leaves gravity out;
  Drake's τ_g is the applied gravity force, so the torque that holds it is −τ_g),
  plus the arm's share of the load: J_eiᵀ F_ei with F_e = G⁺ Y_o(x_d, ẋ_d, ẍ_d) P_o
  + F_I,d (eqs. 16, 18, 44, 45 at zero error, true P_o). q̈ comes from central
  differences of the replayed q̇ (second order).

Every violation gives a warning line naming the arm and the joint (σ_min: the arm).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from coop_drake.app import exit_codes
from coop_drake.app.output.files import atomic_write_text
from coop_drake.app.scenario_controller import ScenarioGains, scenario_gains, true_load_parameters
from coop_drake.config.scenario import Scenario
from coop_drake.dynamics.arm_chain import ArmSet
from coop_drake.dynamics.load_regressor import load_regressor
from coop_drake.dynamics.redundancy import (
    nullspace_projector,
    reference_joint_velocity,
    singularity_robust_pinv_and_dot,
)
from coop_drake.dynamics.redundancy_cost import quadratic_cost_gradient
from coop_drake.errors import PreflightRefused, RunError
from coop_drake.geometry.grasp import grasp_matrix, grasp_pinv
from coop_drake.geometry.rotation import cross, quaternion_to_rotation_matrix, rotation_log
from coop_drake.law.reference_law import ArmLayout
from coop_drake.numerics.checks import positive_seconds, require_type
from coop_drake.plant.cooperative_plant import CooperativePlant
from coop_drake.plant.initial_configuration import InitialConfiguration
from coop_drake.plant.joint_limits import JointLimits, stacked_joint_limits

__all__ = [
    "JointPreflight",
    "ArmPreflight",
    "PreflightReport",
    "preflight_check",
    "sigma_min_threshold",
    "REPLAY_STEP_MULTIPLE",
    "DEFAULT_SIGMA_MIN_THRESHOLD",
    "PREFLIGHT_VIOLATION_EXIT_CODE",
    "preflight_of_simulation",
    "preflight_span",
    "PREFLIGHT_HOLD_S",
    "require_preflight",
    "preflight_entries",
]

#: The replay's step is this many scenario time steps (5 ms at the shipped 1 ms).
REPLAY_STEP_MULTIPLE = 5
#: The final hold a run's pre-flight replays after the desired motion (s; :func:`preflight_span`).
PREFLIGHT_HOLD_S = 1.0
#: σ_min(J_i) threshold when the controller's ``singularity_threshold`` is 0 (off):
#: the controller's default threshold.
DEFAULT_SIGMA_MIN_THRESHOLD = 0.02
#: Exit status of ``coop-drake check`` when the replay violates a limit (or passes near a
#: singular posture), and of ``coop-drake simulate`` when it refuses the run for a limit:
#: 4 (:data:`coop_drake.app.exit_codes.REFUSED`; 1 stays the build / grasp-check failure,
#: 2 a run that started and was stopped).
PREFLIGHT_VIOLATION_EXIT_CODE = exit_codes.REFUSED


def sigma_min_threshold(singularity_threshold: float) -> float:
    """The σ_min(J_i) below which the check warns: the controller's
    ``singularity_threshold`` (where it starts damping J_i⁺, so that eq. 35
    v_o = J_i v_r no longer holds exactly), or :data:`DEFAULT_SIGMA_MIN_THRESHOLD`
    when that is 0."""
    return float(singularity_threshold) if singularity_threshold > 0 else DEFAULT_SIGMA_MIN_THRESHOLD


@dataclasses.dataclass
class JointPreflight:
    """One joint's figures over the replayed path.

    Attributes:
        arm, joint: the arm's name (scenario) and the joint's name (model).
        unit: ``"rad"`` or ``"m"`` (speeds per s; torques N·m or N).
        position_lower, position_upper: the model's position limits.
        min_margin: smallest distance to a position limit (negative: crossed).
        margin_time: when; margin_position: q_j then; margin_limit: ``"lower"``/``"upper"``.
        velocity_limit: the model's speed limit (inf: none).
        peak_speed, peak_speed_time: max |q̇_j| and when.
        effort_limit: the actuator's effort limit (inf: none).
        peak_torque, peak_torque_time: max |τ_j| of the torque estimate and when.
    """

    arm: str
    joint: str
    unit: str
    position_lower: float
    position_upper: float
    min_margin: float
    margin_time: float
    margin_position: float
    margin_limit: str
    velocity_limit: float
    peak_speed: float
    peak_speed_time: float
    effort_limit: float
    peak_torque: float
    peak_torque_time: float

    @property
    def name(self) -> str:
        """``arm/joint``."""
        return f"{self.arm}/{self.joint}"

    @property
    def speed_ratio(self) -> float:
        """peak |q̇| / velocity limit (0 when unlimited)."""
        return _ratio(self.peak_speed, self.velocity_limit)

    @property
    def torque_ratio(self) -> float:
        """peak |τ| / effort limit (0 when unlimited)."""
        return _ratio(self.peak_torque, self.effort_limit)

    def violations(self) -> list[str]:
        """One message per limit this joint violates (naming the arm and the joint)."""
        who = f"arm {self.arm!r}, joint {self.joint!r}"
        u = self.unit
        out = []
        if self.min_margin < 0:
            out.append(
                f"{who}: {self.margin_limit} position limit crossed: q = {self.margin_position:.4g} {u} at "
                f"t = {self.margin_time:.3f} s, limits [{self.position_lower:.4g}, {self.position_upper:.4g}] {u} "
                f"({-self.min_margin:.3g} {u} beyond)"
            )
        if self.peak_speed > self.velocity_limit:
            out.append(
                f"{who}: speed {self.peak_speed:.4g} {u}/s at t = {self.peak_speed_time:.3f} s exceeds the velocity "
                f"limit {self.velocity_limit:.4g} {u}/s ({100 * self.speed_ratio:.0f} %)"
            )
        if self.peak_torque > self.effort_limit:
            tu = "N" if u == "m" else "N·m"
            out.append(
                f"{who}: torque estimate {self.peak_torque:.4g} {tu} at t = {self.peak_torque_time:.3f} s exceeds the "
                f"effort limit {self.effort_limit:.4g} {tu} ({100 * self.torque_ratio:.0f} %)"
            )
        return out


@dataclasses.dataclass
class ArmPreflight:
    """One arm's figures over the replayed path.

    Attributes:
        arm: its name.
        sigma_min, sigma_min_time: the smallest singular value of J_i (eq. 21) and when.
        max_position_error, max_orientation_error: the replay's own load pose error
            through this arm (m, rad): how closely the integrated joints follow x_d.
    """

    arm: str
    sigma_min: float
    sigma_min_time: float
    max_position_error: float
    max_orientation_error: float


@dataclasses.dataclass
class PreflightReport:
    """The result of :func:`preflight_check`.

    Attributes:
        scenario: the scenario's name.
        duration, step: the replayed time span and the integration step (s).
        sigma_threshold: σ_min(J_i) below which an arm is reported (see :func:`sigma_min_threshold`).
        joints: one :class:`JointPreflight` per joint, stacked order.
        arms: one :class:`ArmPreflight` per arm.
    """

    scenario: str
    duration: float
    step: float
    sigma_threshold: float
    joints: list
    arms: list

    @property
    def warnings(self) -> list[str]:
        """Every violation, one message each, naming the arm (and the joint)."""
        out = self.limit_violations
        for a in self.arms:
            if a.sigma_min < self.sigma_threshold:
                out.append(
                    f"arm {a.arm!r}: smallest singular value of J = {a.sigma_min:.3g} at t = {a.sigma_min_time:.3f} s "
                    f"is below {self.sigma_threshold:.3g} (near a singular posture; J⁺ is damped there)"
                )
        return out

    @property
    def ok(self) -> bool:
        """True when nothing is violated."""
        return not self.warnings

    @property
    def limit_violations(self) -> list[str]:
        """The warnings about a joint's position, speed or effort limit (not σ_min): what
        makes :func:`require_preflight` refuse a run."""
        return [m for j in self.joints for m in j.violations()]

    def joint(self, name: str) -> JointPreflight:
        """The joint ``arm/joint`` (KeyError naming the known ones otherwise)."""
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f"no joint {name!r}; joints: {[j.name for j in self.joints]}")

    def to_dict(self) -> dict:
        """A JSON-serialisable dict (the fields, plus each joint's ratios and the warnings)."""
        joints = [dict(dataclasses.asdict(j), name=j.name, speed_ratio=j.speed_ratio, torque_ratio=j.torque_ratio)
                  for j in self.joints]
        return {
            "scenario": self.scenario,
            "duration_s": self.duration,
            "step_s": self.step,
            "sigma_threshold": self.sigma_threshold,
            "joints": joints,
            "arms": [dataclasses.asdict(a) for a in self.arms],
            "warnings": self.warnings,
            "ok": self.ok,
        }

    @classmethod
    def from_dict(cls, data: dict) -> PreflightReport:
        """The report of :meth:`to_dict` (derived entries are recomputed, not read)."""
        fields = {f.name for f in dataclasses.fields(JointPreflight)}
        return cls(
            scenario=data["scenario"], duration=float(data["duration_s"]), step=float(data["step_s"]),
            sigma_threshold=float(data["sigma_threshold"]),
            joints=[JointPreflight(**{k: v for k, v in j.items() if k in fields}) for j in data["joints"]],
            arms=[ArmPreflight(**a) for a in data["arms"]],
        )

    def write_json(self, path) -> None:
        """Writes :meth:`to_dict` to ``path`` (unlimited values as ``Infinity``, as Python's json does),
        atomically (:func:`coop_drake.app.output.atomic_write`)."""
        atomic_write_text(path, json.dumps(self.to_dict(), indent=2, allow_nan=True) + "\n")

    @classmethod
    def read_json(cls, path) -> PreflightReport:
        """Reads a report written by :meth:`write_json`."""
        return cls.from_dict(json.loads(Path(path).read_text()))

    def format_table(self) -> str:
        """The compact text table printed by ``coop-drake check`` (no warning lines)."""
        lines = [
            f"pre-flight replay of the desired load motion: {self.duration:g} s, step {1e3 * self.step:g} ms "
            "(eq. 33, explicit Euler; torques: inverse dynamics with the true model)",
            f"{'joint':<24} {'limit margin (t)':>20} {'peak |qdot| / limit':>24} {'peak |tau| / limit':>26}",
        ]
        for j in self.joints:
            margin = f"{j.min_margin:.3f} {j.unit} ({j.margin_time:.2f} s)"
            speed = f"{j.peak_speed:.3f}/{_fmt(j.velocity_limit)} ({_pct(j.speed_ratio)})"
            torque = f"{j.peak_torque:.1f}/{_fmt(j.effort_limit)} ({_pct(j.torque_ratio)})"
            lines.append(f"{j.name:<24} {margin:>20} {speed:>24} {torque:>26}")
        lines.append(f"{'arm':<24} {'sigma_min(J) (t)':>20} {'replay pose error':>24}")
        for a in self.arms:
            sigma = f"{a.sigma_min:.3f} ({a.sigma_min_time:.2f} s)"
            err = f"{a.max_position_error:.1e} m {a.max_orientation_error:.1e} rad"
            lines.append(f"{a.arm:<24} {sigma:>20} {err:>24}")
        lines.append(f"sigma_min threshold {self.sigma_threshold:g}; "
                     f"{len(self.warnings)} violation(s)" if self.warnings else
                     f"sigma_min threshold {self.sigma_threshold:g}; no limit violated")
        return "\n".join(lines)


def _ratio(x: float, limit: float) -> float:
    return float(x / limit) if math.isfinite(limit) and limit > 0 else 0.0


def _fmt(limit: float) -> str:
    return f"{limit:.4g}" if math.isfinite(limit) else "inf"


def _pct(ratio: float) -> str:
    return f"{100 * ratio:.0f} %"


def preflight_check(
    scenario: Scenario,
    *,
    handle: CooperativePlant | None = None,
    initial: InitialConfiguration | None = None,
    design: ScenarioGains | None = None,
    step: float | None = None,
    duration: float | None = None,
) -> PreflightReport:
    """Replays the scenario's desired load motion kinematically and checks every joint.

    Args:
        scenario: the scenario (validated).
        handle: its cooperative plant (for the grasp poses and the load's true
            inertia); built on a fresh DiagramBuilder if None.
        initial: its solved initial configuration; solved if None.
        design: the controller's gains (:func:`~coop_drake.app.simulation.scenario_gains`,
            e.g. a built simulation's ``design``); built from ``scenario.controller``
            if None, exactly as :func:`~coop_drake.app.simulation.build_simulation`
            builds them (damping gains left out of the scenario are derived).
        step: integration step (s); default :data:`REPLAY_STEP_MULTIPLE` × the
            scenario's time step.
        duration: replayed time (s); default the scenario's duration.

    Returns:
        The :class:`PreflightReport` (its ``warnings`` list the violations).

    Raises:
        ScenarioError, GainError, UnreachableGraspError: a bad scenario (naming the
            field, the gain or the arm).
        ValueError: a non-positive step or duration.
        RunError: the replay produced a non-finite joint speed.
    """
    require_type("scenario", scenario, Scenario, "a Scenario (from load_scenario)")
    step = positive_seconds("pre-flight step", REPLAY_STEP_MULTIPLE * scenario.time_step if step is None else step)
    try:
        duration = scenario.run_duration(duration)
    except ValueError as e:  # an ArgumentTypeError (a TypeError too) stays one
        raise type(e)(f"pre-flight {e}") from None
    if handle is None:
        from pydrake.systems.framework import DiagramBuilder

        from coop_drake.plant.cooperative_plant import AddCooperativePlant

        handle = AddCooperativePlant(DiagramBuilder(), scenario)
    if design is None:
        design = scenario_gains(scenario, handle, initial=initial)  # the simulation's gains, derived ones included
    initial, arm_plants, gains = design.initial, design.arm_plants, design.gains
    limits = stacked_joint_limits(arm_plants, handle.arm_names)
    X_WL0 = initial.X_WLoad
    trajectory = scenario.trajectory.build(X_WL0.translation(), X_WL0.rotation().matrix())
    replay = _replay(ArmSet(design.chains), gains, handle, trajectory, initial.q, step, duration)
    tau = replay["tau_load"] + _arm_inverse_dynamics(arm_plants, replay, step)
    joints = [_joint_figures(lim, replay["t"], replay["q"][:, j], replay["qdot"][:, j], tau[:, j])
              for j, lim in enumerate(limits)]
    arms = []
    for i, name in enumerate(handle.arm_names):
        s = int(np.argmin(replay["sigma_min"][:, i]))
        arms.append(ArmPreflight(
            arm=name, sigma_min=float(replay["sigma_min"][s, i]), sigma_min_time=float(replay["t"][s]),
            max_position_error=float(replay["position_error"][:, i].max()),
            max_orientation_error=float(replay["orientation_error"][:, i].max()),
        ))
    return PreflightReport(scenario=scenario.name, duration=duration, step=step,
                           sigma_threshold=sigma_min_threshold(gains.singularity_threshold), joints=joints, arms=arms)


def _replay(arm_set: ArmSet, gains, handle: CooperativePlant, trajectory, q0: np.ndarray, step: float,
            duration: float) -> dict:
    """Explicit Euler of q̇ = v_r(q, t) (eq. 33) from q0; the samples and the load's torque share.

    Returns a dict of arrays over the N + 1 samples t_s = s·step (the last one at
    ``duration``): ``t``, ``q`` and ``qdot`` (N+1, n), ``sigma_min`` (N+1, k),
    ``position_error`` / ``orientation_error`` (N+1, k) of each arm's load pose, and
    ``tau_load`` (N+1, n), the joint torques of the arms' share of the load dynamics.
    """
    dofs = [c.n for c in arm_set.chains]
    layout = ArmLayout(dofs, gains.q_c, gains.M_h)
    k = len(dofs)
    X_TL = [X.inverse() for X in handle.X_LoadTool]
    p_tool_load = np.array([X.translation() for X in X_TL])
    R_tool_load = np.array([X.rotation().matrix() for X in X_TL])
    P_o = true_load_parameters(handle)  # the true load (eq. 18's P_o)
    F_Id_load = gains.internal_force_load
    gravity = arm_set.gravity
    times = np.linspace(0.0, duration, int(math.ceil(duration / step - 1e-9)) + 1)
    N = times.size
    q = np.array(q0, dtype=float)
    zero_qdot = np.zeros(layout.n)
    out = {name: np.zeros((N, layout.n)) for name in ("q", "qdot", "tau_load")}
    out.update({name: np.zeros((N, k)) for name in ("sigma_min", "position_error", "orientation_error")})
    out["t"] = times
    for s, t in enumerate(times):
        st = arm_set.kinematics(q, zero_qdot)
        R_tool = st.R_tool
        rp = (R_tool @ p_tool_load[..., None])[..., 0]
        p_load = st.p_tool + rp  # the load COM carried by each arm (assumption A1)
        R_load = R_tool @ R_tool_load
        J = st.point_jacobian(p_load)  # eq. (21): J_i = T_i^{-T} J_ei, (k, 6, m)
        # eq. (22) J_i⁺ (damped below the controller's threshold, as the controller does).
        J_pinv, _, JJt, _ = singularity_robust_pinv_and_dot(J, np.zeros_like(J), gains.singularity_threshold,
                                                            gains.singularity_damping)
        d = trajectory.evaluate_vector(t)
        R_d = quaternion_to_rotation_matrix(d[3:7], validate=False)
        E = R_load @ R_d.T
        phi = rotation_log(E, validate=False)  # (k, 3) orientation error of each arm's load pose
        e_p = p_load - d[0:3]
        v_o = np.concatenate((d[7:10] - gains.gamma * e_p, E @ d[10:13] - gains.gamma * phi), axis=1)  # eq. (34)
        grad_H = quadratic_cost_gradient(layout.pad(q), layout.q_c, layout.M_h)  # eqs. (88), (92)
        P = nullspace_projector(J, J_pinv, n_joints=dofs)  # eq. (22)
        qdot = layout.unpad(reference_joint_velocity(None, J_pinv, P, v_o, gains.mu, grad_H))  # eq. (33)
        # The arms' share of the load (eqs. 16, 18, 44, 45 at zero error, true P_o):
        # F_e = G⁺ Y_o P_o + F_I,d at the grasp points; J_eiᵀ F = J_iᵀ [f; η + r_i × f].
        twist_d, accel_d = d[7:13], d[13:19]
        F_o = load_regressor(R_d, d[10:13], twist_d, accel_d, gravity) @ P_o
        r = -rp  # grasp point minus load COM, world (eq. 6's r_i)
        F_Id = (F_Id_load.reshape(-1, 2, 3) @ R_d.T).reshape(-1)  # F_I,d carried to the world
        F = (grasp_pinv(grasp_matrix(r, validate=False), validate=False) @ F_o + F_Id).reshape(-1, 6)
        F[:, 3:] += cross(r, F[:, :3])
        out["tau_load"][s] = layout.unpad((np.swapaxes(J, 1, 2) @ F[..., None])[..., 0])
        out["q"][s] = q
        out["qdot"][s] = qdot
        out["sigma_min"][s] = np.sqrt(np.maximum(np.linalg.eigvalsh(JJt)[:, 0], 0.0))
        out["position_error"][s] = np.linalg.norm(e_p, axis=1)
        out["orientation_error"][s] = np.linalg.norm(phi, axis=1)
        if not np.all(np.isfinite(qdot)):
            raise RunError(f"pre-flight replay: non-finite joint speed at t = {t:.4f} s")
        q = q + step * qdot
    return out


def _arm_inverse_dynamics(arm_plants, replay: dict, step: float) -> np.ndarray:
    """(N+1, n) M(q)q̈ + C(q, q̇)q̇ + g(q) of each arm alone (its TRUE model, Drake), stacked.

    q̈ is the central difference of the replayed q̇ (second order, also at the ends).
    Drake's ``CalcInverseDynamics`` gives M q̈ + C q̇ − (applied forces, none here),
    without gravity; ``CalcGravityGeneralizedForces`` is the applied gravity force
    τ_g, so the torque that also holds the arm up is the former minus τ_g.
    """
    from pydrake.multibody.tree import MultibodyForces

    qdot = replay["qdot"]
    qddot = np.gradient(qdot, step, axis=0, edge_order=2) if qdot.shape[0] > 2 else np.zeros_like(qdot)
    tau = np.zeros_like(qdot)
    start = 0
    for plant in arm_plants:
        n_i = plant.num_positions()
        cols = slice(start, start + n_i)
        context = plant.CreateDefaultContext()
        forces = MultibodyForces(plant)
        for s in range(qdot.shape[0]):
            plant.SetPositions(context, replay["q"][s, cols])
            plant.SetVelocities(context, qdot[s, cols])
            tau[s, cols] = (plant.CalcInverseDynamics(context, qddot[s, cols], forces)
                            - plant.CalcGravityGeneralizedForces(context))
        start += n_i
    return tau


def _joint_figures(lim: JointLimits, t, q, qdot, tau) -> JointPreflight:
    """One joint's margins and peaks over the samples."""
    lower, upper = q - lim.position_lower, lim.position_upper - q
    margin = np.minimum(lower, upper)
    m = int(np.argmin(margin))
    v = int(np.argmax(np.abs(qdot)))
    f = int(np.argmax(np.abs(tau)))
    return JointPreflight(
        arm=lim.arm, joint=lim.joint, unit=lim.position_unit,
        position_lower=lim.position_lower, position_upper=lim.position_upper,
        min_margin=float(margin[m]), margin_time=float(t[m]), margin_position=float(q[m]),
        margin_limit="lower" if lower[m] <= upper[m] else "upper",
        velocity_limit=lim.velocity_limit, peak_speed=float(abs(qdot[v])), peak_speed_time=float(t[v]),
        effort_limit=lim.effort_limit, peak_torque=float(abs(tau[f])), peak_torque_time=float(t[f]),
    )


def preflight_span(scenario: Scenario, duration: float | None = None) -> float:
    """The time a run's pre-flight replays: the run's ``duration`` (default the scenario's), but
    at most the desired motion (``trajectory.motion_time()``) plus :data:`PREFLIGHT_HOLD_S` of
    its final hold. Past that the desired load is still: the replayed joint speeds and the
    pose error decay (−γe, eq. 34), the torques are those of holding, and the self-motion
    (μ P_J∇H, eq. 33) only moves the joints towards q_c; so a long run costs no more to
    check than its motion."""
    duration = scenario.run_duration(duration)
    return min(duration, scenario.trajectory.motion_time() + PREFLIGHT_HOLD_S)


def preflight_of_simulation(sim, duration: float | None = None) -> tuple[PreflightReport, float]:
    """The pre-flight of a built simulation (:func:`~coop_drake.app.simulation.build_simulation`):
    :func:`preflight_check` with the simulation's own plant, initial configuration and gains
    (nothing is built or solved again) over :func:`preflight_span` of a run of ``duration``
    (default the scenario's).

    Returns:
        ``(report, seconds)``: the report and what it cost (wall-clock s).
    """
    import time

    t0 = time.perf_counter()
    report = preflight_check(sim.scenario, handle=sim.cooperative_plant, initial=sim.initial_configuration,
                             design=sim.design, duration=preflight_span(sim.scenario, duration))
    return report, time.perf_counter() - t0


def require_preflight(sim, duration: float | None = None) -> tuple[PreflightReport, float]:
    """:func:`preflight_of_simulation`, refusing a scenario whose replay exceeds a joint's
    position, speed or effort limit (a σ_min below the threshold is only a warning).

    Returns:
        ``(report, seconds)`` when no limit is exceeded.

    Raises:
        PreflightRefused: naming each arm, joint, limit and time (it carries the report),
            or the replay's own failure (a non-finite joint speed).
    """
    try:
        report, seconds = preflight_of_simulation(sim, duration)
    except RunError as e:  # e.g. a non-finite joint speed: the motion cannot be followed
        raise PreflightRefused(f"pre-flight: the kinematic replay of scenario {sim.scenario.name!r} failed, so the "
                               f"run was not started: {e}") from None
    violations = report.limit_violations
    if violations:
        raise PreflightRefused(
            f"pre-flight: the kinematic replay of the desired load motion of scenario {report.scenario!r} over "
            f"{report.duration:g} s exceeds {len(violations)} joint limit(s), so the run was not started: "
            + "; ".join(violations), report=report, seconds=seconds)
    return report, seconds


def preflight_entries(report: PreflightReport | None = None, seconds: float | None = None, *,
                      reason: str | None = None) -> dict:
    """The pre-flight's entries of a run's summary.json: ``preflight``, ``{"ran": false,
    "reason": …}`` when it was skipped, else ``{"ran": true, "ok", "refused", "duration_s",
    "step_s", "limit_violations", "warnings"}`` (``refused``: a limit was exceeded;
    ``warnings`` also holds a σ_min below the threshold); and ``preflight_cost_s``, what it
    cost (wall-clock s; 0 when skipped), a timing figure like ``wall_time_s``."""
    if report is None:
        return {"preflight": {"ran": False, "reason": reason or "not run"}, "preflight_cost_s": 0.0}
    return {"preflight": {"ran": True, "ok": report.ok, "refused": bool(report.limit_violations),
                          "duration_s": report.duration, "step_s": report.step,
                          "limit_violations": report.limit_violations, "warnings": report.warnings},
            "preflight_cost_s": float(seconds) if seconds is not None else math.nan}
