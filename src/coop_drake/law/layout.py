"""The data layouts of the control law, described once.

Everything that names the law's quantities is generated from these descriptions:
the compiled kernels' views of their flat buffers and the attributes of
:class:`~coop_drake.law.compiled_law.CompiledMeasurement` and
:class:`~coop_drake.law.compiled_law.CompiledLawOutput`
(:mod:`coop_drake.law.compiled_law`); the fields of the reference law's
:class:`~coop_drake.law.reference_law.ArmMeasurement` and
:class:`~coop_drake.law.reference_law.ControlLawOutput`
(:mod:`coop_drake.law.reference_law`); the fields the tests compare.

* :data:`MEASUREMENT` — the state-only half of the law (dimensions k arms, m = max n_i
  joints per arm, B = max bodies per arm); arrays with an m axis are padded per arm.
* :data:`LAW_OUTPUT` — the time-dependent half (dimensions n = Σ n_i joints, s_r robot
  parameters).
* :data:`ESTIMATOR_STATE` — the controller's continuous state [P̂_r; P̂_o; ∫e_f].
* :data:`LOAD_PARAMETER_COUNT` — the 7 load parameters P_o = [m, Ixx, Iyy, Izz, Ixy,
  Ixz, Iyz] (:data:`LOAD_PARAMETER_NAMES`; defined with the load regressor, eq. 18).
* :data:`DESIRED_LOAD_STATE` — the (19,) desired load state (defined with the
  trajectories, :mod:`coop_drake.trajectories.load_state_layout`).

Editing a description changes buffers that cached numba kernels read: see
:mod:`coop_drake.numerics.buffer_layout` on clearing numba's cache (each module of the
compiled law's kernels checks at import that its cache matches these descriptions:
:func:`check_cached_layouts`).
"""

from __future__ import annotations

import pathlib
from typing import TYPE_CHECKING

from coop_drake.dynamics.load_regressor import LOAD_PARAMETER_COUNT, LOAD_PARAMETER_NAMES
from coop_drake.numerics.buffer_layout import BufferLayout
from coop_drake.trajectories.load_state_layout import DESIRED_LOAD_STATE, DESIRED_LOAD_STATE_SIZE

if TYPE_CHECKING:
    from numba.core.registry import CPUDispatcher

__all__ = [
    "MEASUREMENT",
    "ARM_MEASUREMENT_FIELDS",
    "ARM_1_LOAD_POSE",
    "CHAIN_KINEMATICS_FIELDS",
    "LAW_OUTPUT",
    "PARAMETER_RATE_FIELDS",
    "ESTIMATOR_STATE",
    "COMPOSITE_FILTER_STATE",
    "LAYOUT_FINGERPRINTS",
    "check_cached_layouts",
    "LOAD_PARAMETER_COUNT",
    "LOAD_PARAMETER_NAMES",
    "DESIRED_LOAD_STATE",
    "DESIRED_LOAD_STATE_SIZE",
]

_ARM_MEASUREMENT = (
    ("R_load_arms", ("k", 3, 3), "load orientation from each arm and its grasp (x = K_i(q_i), eq. 21); under "
                                 "assumption A1 they agree (see load_pose_disagreement)"),
    ("p_load_arms", ("k", 3), "load centre-of-mass position from each arm and its grasp (x = K_i(q_i))"),
    ("xdot", (6,), "load twist [ẋ_p; ω] = J_1 q̇_1 (eq. 15)"),
    ("r", ("k", 3), "world vectors from the load centre of mass to each grasp point (eq. 6's r_i)"),
    ("J", ("k", 6, "m"), "load Jacobians J_i = T_i⁻ᵀ J_ei (eq. 21): the Jacobian of the load's centre of mass "
                         "carried by arm i's tool"),
    ("J_pinv", ("k", "m", 6), "J_i⁺ (eqs. 22–26; damped near singular postures)"),
    ("J_pinv_dot", ("k", "m", 6), "the exact time derivative of J_i⁺"),
    ("null_velocity", ("k", "m"), "μ_i P_Ji ∇H_i (eqs. 33, 88)"),
    ("null_velocity_dot", ("k", "m"), "the exact time derivative of μ_i P_Ji ∇H_i"),
    ("null_space_residual", ("k",), "‖P_Ji ∇H_i‖ (Proposition 5)"),
    ("G", (6, "6*k"), "grasp matrix (eq. 9)"),
    ("G_pinv", ("6*k", 6), "G⁺ = Gᵀ(GGᵀ)⁻¹ (eq. 16)"),
    ("JJt", ("k", 6, 6), "J_i J_iᵀ (for the condition number, assumption A4)"),
    ("damping", ("k",), "damped-least-squares damping in use (0: plain J⁺)"),
)
_CHAIN_KINEMATICS = (  # of coop_drake.dynamics.compiled_chain.fill_forward_kinematics
    ("R_bodies", ("k", "B", 3, 3), "world orientation of every body"),
    ("p_bodies", ("k", "B", 3), "world position of every body"),
    ("S", ("k", "B", 6), "motion subspace of every body's joint [w; v] (world-origin Pluecker coordinates)"),
    ("Sdot", ("k", "B", 6), "dS/dt of every body's joint"),
    ("V", ("k", "B", 6), "twist [w; v] of every body (world-origin Pluecker coordinates)"),
)

MEASUREMENT = BufferLayout("measurement", _ARM_MEASUREMENT + _CHAIN_KINEMATICS, dimensions=("k", "m", "B"))
"""The state-only half of the law: :func:`coop_drake.law.reference_law.measure_arms`, and
the buffer of :func:`coop_drake.law.measurement_kernels._measure_kernel` (which also keeps the
arms' kinematics for the regressor products)."""

#: The fields of MEASUREMENT that the reference law's ArmMeasurement also has.
ARM_MEASUREMENT_FIELDS = tuple(name for name, *_ in _ARM_MEASUREMENT)
#: The compiled law's kinematic arrays in MEASUREMENT (the reference keeps an ``ArmSetState``).
CHAIN_KINEMATICS_FIELDS = tuple(name for name, *_ in _CHAIN_KINEMATICS)
#: Attributes of both measurements that are arm 1's row of a MEASUREMENT field: the load
#: pose x = K_1(q_1) the law uses (eq. 21).
ARM_1_LOAD_POSE = {"R_load": "R_load_arms", "p_load": "p_load_arms"}

LAW_OUTPUT = BufferLayout("law_output", (
    ("tau", ("n",), "joint torques τ (eq. 44), stacked"),
    ("P_r_dot", ("s_r",), "robot parameter update rate (eq. 46)"),
    ("P_o_dot", (LOAD_PARAMETER_COUNT,), "load parameter update rate (eq. 47)"),
    ("e", (6,), "load pose error [p − p_d; φ] (eq. 29 with a rotation-vector error)"),
    ("v_o", (6,), "load reference velocity (eq. 34)"),
    ("a_o", (6,), "load reference acceleration (eq. 43)"),
    ("v_r", ("n",), "joint reference velocity (eq. 33)"),
    ("a_r", ("n",), "joint reference acceleration (eq. 42)"),
    ("s_r", ("n",), "q̇ − v_r (eq. 36 without the weight)"),
    ("rho_r", ("n",), "ρ_r = w_t (q̇ − v_r) (eq. 36)"),
    ("s_o", (6,), "ẋ − v_o (eq. 37 without the weight)"),
), dimensions=("n", "s_r"))
"""One evaluation of the time-dependent half: :func:`coop_drake.law.reference_law.evaluate_control_law`
and the buffer of :func:`coop_drake.law.law_kernels._law_kernel`. Its dimension ``s_r`` is the
number of robot parameters (P_r ∈ R^{s_r}); its field ``s_r`` is the joint velocity error."""

#: [Ṗ_r; Ṗ_o] (eqs. 46–47), adjacent in LAW_OUTPUT: ``parameter_rates`` is their span.
PARAMETER_RATE_FIELDS = LAW_OUTPUT.fields_between("P_r_dot", "P_o_dot")

ESTIMATOR_STATE = BufferLayout("estimator_state", (
    ("P_r", ("s_r",), "robot parameter estimate P̂_r (eq. 46)"),
    ("P_o", (LOAD_PARAMETER_COUNT,), "load parameter estimate P̂_o (eq. 47)"),
    ("int_e_f", ("6*k",), "∫e_f, the integral of the internal force error (eq. 45)"),
), dimensions=("s_r", "k"))
"""The controller's continuous state; its derivative is [(46); (47); e_f]."""

COMPOSITE_FILTER_STATE = BufferLayout("composite_filter_state", (
    ("Phi_f", (6, LOAD_PARAMETER_COUNT), "H Φ, the load's momentum regressor Φ(R, ω, v) (h = Φ P_o) through "
                                         "H(s) = λ/(s + λ), from Φ(0) = 0 (the load at rest)"),
    ("unit_f", (1,), "H·1, the filtered constant (the gravity column of W_f)"),
    ("F_f", (6,), "H F_o, the filtered measured load wrench F_o = G F_e (eqs. 9, 13), from 0"),
))
"""The filter states of composite adaptation (:mod:`coop_drake.law.composite_adaptation`),
appended to the controller's continuous state when ``controller.composite`` is on; their
derivative is λ([Φ; 1; G F_e] − state)."""

if len(PARAMETER_RATE_FIELDS) != 2 or any(len(LAW_OUTPUT.shape_of(n)) != 1 for n in LAW_OUTPUT.names):
    raise ImportError("LAW_OUTPUT must hold vectors only, with P_r_dot and P_o_dot adjacent "
                      "(CompiledLawOutput slices it, the controller reads [P_r_dot; P_o_dot] as one slice)")

#: The layouts the law's kernels read, as numba freezes them into the cache of each kernel module.
LAYOUT_FINGERPRINTS = (MEASUREMENT.fingerprint(), LAW_OUTPUT.fingerprint(), DESIRED_LOAD_STATE.fingerprint())


def check_cached_layouts(cached_fingerprints: CPUDispatcher, module_file: str) -> None:
    """Raises ImportError if the kernels of ``module_file`` were compiled for other layouts.

    ``cached_fingerprints`` is a kernel of that module returning :data:`LAYOUT_FINGERPRINTS`:
    numba freezes the global into the kernel, so a cached copy returns the layouts of the
    time it was compiled, like the module's kernels' offsets; the module calls this at import.
    """
    if cached_fingerprints() == LAYOUT_FINGERPRINTS:
        return
    stem = pathlib.Path(module_file).stem
    raise ImportError(
        f"numba's cache of {module_file} was compiled for other data layouts than coop_drake.law.layout and "
        f"coop_drake.trajectories.load_state_layout describe now: delete the files {stem}.*.nbi and "
        f"{stem}.*.nbc in {cached_fingerprints.stats.cache_path} and import again")
