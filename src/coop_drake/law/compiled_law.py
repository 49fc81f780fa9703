"""The control law of :mod:`coop_drake.law.reference_law`, compiled with numba: its
Python face, :class:`CompiledControlLaw`.

Same equations, same inputs and outputs, as :func:`coop_drake.law.reference_law.measure_arms`
and :func:`coop_drake.law.reference_law.evaluate_control_law`; those numpy functions (and,
behind them, Drake's own dynamics and the AutoDiff regressor) are the exact
reference this module is tested against. Why compile: at this size (two 7-DOF arms,
6 x 7 Jacobians, 6 x 6 inverses) the numpy path is bound by per-call overhead
(about 200 calls of ~1 µs per evaluation); written as loops and compiled, one
evaluation takes a few µs. The control loop of a real arm runs at 1 kHz, so this is
what makes the controller usable beyond simulation (paper, Section 6).

Conventions follow :mod:`coop_drake.dynamics.arm_set_state`: spatial vectors are angular first,
``[w; v]``, in world-origin Pluecker coordinates inside the kernels; Jacobians and
twists returned to the caller are linear first. No ``fastmath``: results agree with
the numpy reference to rounding (about 1e-13 relative in the tests).

Kernels (compiled at import, :data:`KERNEL_SIGNATURES`):

* :mod:`coop_drake.law.measurement_kernels` — the state-only half (``_measure_kernel``):
  kinematics, load Jacobians, J_i⁺ and its derivative (eqs. 21–26), the null-space term
  (eqs. 33, 88), G (9) and G⁺ (16).
* :mod:`coop_drake.law.law_kernels` — the time-dependent half (``_law_kernel``): e (29)
  … Ṗ (46)–(47).

Each fills one flat buffer whose layout, and the kernels' views of it, are generated
from :data:`coop_drake.law.layout.MEASUREMENT` and :data:`coop_drake.law.layout.LAW_OUTPUT`
(the desired load state's from :data:`coop_drake.law.layout.DESIRED_LOAD_STATE`). Numba
caches these kernels with the layouts compiled in; each kernel module checks at import
that the cache matches the descriptions (see :mod:`coop_drake.numerics.buffer_layout`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, cast

import numpy as np

from coop_drake.dynamics.compiled_chain import CompiledArmSet, all_finite, checked_vector
from coop_drake.errors import SingularJacobianError
from coop_drake.law.adaptation_modifications import adaptation_modifier
from coop_drake.law.composite_adaptation import (
    COMPOSITE_KERNEL_SIGNATURES,
    FILTER_STATE_SIZE,
    composite_term_kernel,
    filter_rate_kernel,
)
from coop_drake.law.law_kernels import LAW_KERNEL_SIGNATURES, GainOperand, _law_kernel, quaternion_norm_if_finite
from coop_drake.law.layout import (
    ARM_1_LOAD_POSE,
    DESIRED_LOAD_STATE_SIZE,
    LAW_OUTPUT,
    LOAD_PARAMETER_COUNT,
    MEASUREMENT,
    PARAMETER_RATE_FIELDS,
)
from coop_drake.law.measurement_kernels import (
    MEASUREMENT_KERNEL_SIGNATURES,
    _diagnostics_kernel,
    _internal_force_kernel,
    _measure_kernel,
)
from coop_drake.numerics.array_types import ArrayLike, FloatArray
from coop_drake.numerics.kernel_cache import compile_kernels

if TYPE_CHECKING:
    from coop_drake.dynamics.arm_chain import ArmSet
    from coop_drake.law.gains import ControllerGains
    from coop_drake.law.reference_law import ArmLayout

    class _FieldViews(Protocol):
        """What BufferLayout.views returns (declared a tuple of arrays): a named tuple made at run time."""

        def _asdict(self) -> dict[str, FloatArray]: ...

__all__ = ["CompiledArmSet", "CompiledControlLaw", "SingularJacobianError", "all_finite", "quaternion_norm_if_finite",
           "KERNEL_SIGNATURES"]


class CompiledControlLaw:
    """The two halves of the control law for one arm set, compiled.

    Drop-in for :func:`coop_drake.law.reference_law.measure_arms`,
    :func:`coop_drake.law.reference_law.evaluate_control_law` and
    :func:`coop_drake.law.reference_law.internal_force_error` (the interface of
    :class:`coop_drake.law.reference_law.NumpyControlLaw`): its results carry the same
    attributes as :class:`~coop_drake.law.reference_law.ArmMeasurement` and
    :class:`~coop_drake.law.reference_law.ControlLawOutput`, each held in one flat
    buffer (returning two arrays instead of thirty saves more than the kernels cost).

    Args:
        arm_set: the :class:`coop_drake.dynamics.arm_chain.ArmSet` of the k arms.
        layout: their :class:`coop_drake.law.reference_law.ArmLayout` (with M_h of eq. 88).
        p_tool_load, R_tool_load: (k, 3), (k, 3, 3) load COM and orientation in each tool frame.
        gains: the validated :class:`coop_drake.law.gains.ControllerGains`.
        initial_estimates: (P̂_r(0), P̂_o(0)), needed when ``gains.modifications`` is on.
    """

    def __init__(self, arm_set: ArmSet, layout: ArmLayout, p_tool_load: ArrayLike, R_tool_load: ArrayLike,
                 gains: ControllerGains, initial_estimates: tuple[ArrayLike, ArrayLike] | None = None) -> None:
        self.arms = A = CompiledArmSet(arm_set)
        k = A.k
        self.k, self.n, self.m = k, A.n, layout.m
        if layout.k != k or layout.n != A.n:
            raise ValueError("layout and arm set describe different arms")
        self.p_tool_load = np.ascontiguousarray(p_tool_load, dtype=float)
        self.R_tool_load = np.ascontiguousarray(R_tool_load, dtype=float)
        if self.p_tool_load.shape != (k, 3) or self.R_tool_load.shape != (k, 3, 3):
            raise ValueError(f"p_tool_load must be ({k}, 3) and R_tool_load ({k}, 3, 3)")
        self.gains = gains
        self.q_c = np.ascontiguousarray(gains.q_c, dtype=float)
        self.M_h = np.ascontiguousarray(layout.M_h)
        self.mu = np.ascontiguousarray(gains.mu, dtype=float)
        self.s0 = float(gains.singularity_threshold) ** 2
        self.max_damping = float(gains.singularity_damping)
        self._K_r = _gain_operand(gains.K_r)
        self._adaptation_r = _gain_operand(gains.adaptation_r)
        self._adaptation_o = _gain_operand(gains.adaptation_o)
        self._K_o = np.ascontiguousarray(gains.K_o, dtype=float)
        self._gamma = float(gains.gamma)
        self._K_f = np.ascontiguousarray(gains.K_f, dtype=float)
        self._F_Id_load = np.ascontiguousarray(np.reshape(gains.internal_force_load, (k, 6)), dtype=float)
        self._B = A.parent.shape[1]
        self._measurement_size = MEASUREMENT.size(k=k, m=self.m, B=self._B)
        law_dims = {"n": A.n, "s_r": A.n_params}
        self._law_size = LAW_OUTPUT.size(**law_dims)
        self._law_slices = LAW_OUTPUT.slices(**law_dims)
        # [P̂_r rate; P̂_o rate] are adjacent: the state derivative without a copy.
        self._law_slices["parameter_rates"] = LAW_OUTPUT.span(PARAMETER_RATE_FIELDS[0], PARAMETER_RATE_FIELDS[-1],
                                                              **law_dims)
        #: The bound robustness modifications of (46)–(47), or None (the paper's law).
        self.modifier = adaptation_modifier(
            gains, arm_set.parameter_layout, initial_estimates)
        self._composite_weights = np.ascontiguousarray(gains.composite.weights)
        self._composite_lam = float(gains.composite.filter_bandwidth)

    def measure(self, q: FloatArray, qdot: FloatArray, *, validate: bool = True) -> CompiledMeasurement:
        """The state-only half (see :func:`coop_drake.law.reference_law.measure_arms`).

        Args:
            q, qdot: (n,) stacked joint positions and velocities.
            validate: check sizes and finiteness (the controller passes False: its
                ports fix the sizes and it checks its inputs itself). Without
                validation, arrays of the wrong size or dtype are undefined behaviour.

        Raises:
            ValueError: wrong sizes or NaN/Inf in q, q̇.
            SingularJacobianError: J_i J_iᵀ singular with no damping configured.
        """
        A = self.arms
        if validate:
            q = checked_vector("q", q, self.n)
            qdot = checked_vector("qdot", qdot, self.n)
        buf = np.zeros(self._measurement_size)
        status = _measure_kernel(
            q, qdot, A.nbody, A.parent, A.jtype, A.axis, A.X_PF, A.X_MC, A.qidx, A.qoff, A.dofs, A.tool,
            self.p_tool_load, self.R_tool_load, self.q_c, self.M_h, self.mu, self.s0, self.max_damping, buf)
        if status > 0:
            raise SingularJacobianError.for_arm(status - 1)
        if status < 0:  # G G^T >= k I for finite grasp offsets: only non-finite input gets here
            raise SingularJacobianError("G G^T is not positive definite: the grasp offsets r_i are not finite")
        return CompiledMeasurement(buf, qdot, self.k, self.m, self._B)

    def evaluate(self, meas: CompiledMeasurement, t: float, desired: FloatArray, P_r: FloatArray, P_o: FloatArray,
                 int_e_f: FloatArray, *, validate: bool = True,
                 filter_state: FloatArray | None = None) -> CompiledLawOutput:
        """The time-dependent half (see :func:`coop_drake.law.reference_law.evaluate_control_law`
        and, for ``filter_state`` and composite adaptation,
        :meth:`coop_drake.law.reference_law.NumpyControlLaw.evaluate`); ``validate`` as in :meth:`measure`."""
        A = self.arms
        g = self.gains
        w, lam = g.weighting.weight_and_rate(t)
        if validate:
            desired = checked_vector("desired", desired, DESIRED_LOAD_STATE_SIZE)
            P_r = checked_vector("P_r", P_r, A.n_params)
            P_o = checked_vector("P_o", P_o, LOAD_PARAMETER_COUNT)
            int_e_f = checked_vector("int_e_f", int_e_f, 6 * self.k)
        out = np.empty(self._law_size)
        _law_kernel(
            A.nbody, A.parent, A.qidx, A.pofs, A.joint_params, A.qoff, A.dofs, A.gravity, meas.buffer, self.m,
            meas.qdot, float(w), float(lam), desired, P_r, P_o, int_e_f, self._gamma, self._K_r, self._adaptation_r,
            self._adaptation_o, self._K_o, self._K_f, self._F_Id_load, out)
        if g.composite.enabled:  # beyond the paper (off by default): eq. (47c), into Ṗ̂_o in the buffer
            if filter_state is None:
                raise ValueError("composite adaptation is on: evaluate needs its filter_state")
            if validate:
                filter_state = checked_vector("filter_state", filter_state, FILTER_STATE_SIZE)
            composite_term_kernel(meas.buffer, self.k, self.m, self._B, filter_state, P_o, self._composite_lam,
                                  A.gravity, self._composite_weights, self._adaptation_o[0], self._adaptation_o[1],
                                  out[self._law_slices["P_o_dot"]])
        if self.modifier is not None:  # beyond the paper (off by default): modifies Ṗ̂ in the buffer
            sl = self._law_slices
            self.modifier.apply_compiled(np.concatenate((P_r, P_o)), out[sl["parameter_rates"]], out[sl["s_r"]],
                                         out[sl["s_o"]], w)
        return CompiledLawOutput(out, self._law_slices, w, lam)

    def internal_force_error(self, meas: CompiledMeasurement, F_e: FloatArray, *,
                             validate: bool = True) -> tuple[FloatArray, FloatArray]:
        """F_I = (I − G⁺G)F_e (eq. 16) and e_f = F_I − F_I,d, both (6k,)
        (see :func:`coop_drake.law.reference_law.internal_force_error`); ``validate`` as in
        :meth:`measure`."""
        if validate:
            F_e = checked_vector("F_e", F_e, 6 * self.k)
        return _internal_force_kernel(meas.buffer, self.k, self.m, self._B, F_e, self._F_Id_load)

    def composite_filter_rate(self, meas: CompiledMeasurement, F_e: FloatArray, filter_state: FloatArray, *,
                              validate: bool = True) -> FloatArray:
        """d/dt of composite adaptation's filter state, λ([Φ; 1; G F_e] − state)
        (:func:`coop_drake.law.composite_adaptation.filter_rate_kernel`); ``validate`` as in :meth:`measure`."""
        if validate:
            F_e = checked_vector("F_e", F_e, 6 * self.k)
            filter_state = checked_vector("filter_state", filter_state, FILTER_STATE_SIZE)
        out = np.empty(FILTER_STATE_SIZE)
        filter_rate_kernel(meas.buffer, self.k, self.m, self._B, F_e, filter_state, self._composite_lam, out)
        return out


class CompiledMeasurement:
    """The state-only half of the law in one flat buffer (layout :data:`coop_drake.law.layout.MEASUREMENT`).

    Has the attributes of :class:`coop_drake.law.reference_law.ArmMeasurement` (``J``,
    ``J_pinv``, ``G``, ``R_load``, ``jacobian_condition`` …) and the arms' kinematics
    (``R_bodies``, ``p_bodies``, ``S``, ``Sdot``, ``V``), all views of the buffer; the
    views are made the first time one is asked for, since the compiled law reads the
    buffer itself.
    """

    __slots__ = ("buffer", "qdot", "_dims", "_views", "_diagnostics")

    def __init__(self, buffer: FloatArray, qdot: FloatArray, k: int, m: int, B: int) -> None:
        self.buffer = buffer
        self.qdot = qdot
        self._dims = (k, m, B)
        self._views: dict[str, FloatArray] | None = None
        self._diagnostics: FloatArray | None = None

    def _diagnostic(self, part: int) -> FloatArray:
        d = self._diagnostics
        if d is None:
            d = self._diagnostics = _diagnostics_kernel(self.buffer, *self._dims)
        k = self._dims[0]
        return d[part * k: part * k + k] if part < 3 else d[3 * k:]

    @property
    def null_space_residual(self) -> FloatArray:
        """(k,) ‖P_Ji ∇H_i‖ (Proposition 5)."""
        return self._diagnostic(0)

    @property
    def jacobian_condition(self) -> FloatArray:
        """(k,) condition number of each J_i (large: near a singular posture)."""
        return self._diagnostic(1)

    @property
    def damping(self) -> FloatArray:
        """(k,) damped-least-squares damping in use (0: plain J⁺)."""
        return self._diagnostic(2)

    @property
    def load_pose_disagreement(self) -> FloatArray:
        """(2,) see :func:`coop_drake.law.reference_law.load_pose_disagreement`."""
        return self._diagnostic(3)

    def __getattr__(self, name: str) -> FloatArray:
        if name.startswith("_"):
            raise AttributeError(name)
        views = self._views
        if views is None:
            field_views = MEASUREMENT.views(self.buffer, **dict(zip(MEASUREMENT.dimensions, self._dims)))
            views = cast("_FieldViews", field_views)._asdict()
            for attribute, field in ARM_1_LOAD_POSE.items():
                views[attribute] = views[field][0]
            self._views = views
        try:
            return views[name]
        except KeyError:
            raise AttributeError(f"CompiledMeasurement has no attribute {name!r}") from None


class CompiledLawOutput:
    """One evaluation of the compiled law in one flat buffer (layout
    :data:`coop_drake.law.layout.LAW_OUTPUT`), with the attributes of
    :class:`coop_drake.law.reference_law.ControlLawOutput`: its fields and
    ``parameter_rates`` (the [Ṗ_r; Ṗ_o] slice, no copy) as views of the buffer."""

    __slots__ = ("buffer", "_slices", "w", "rate")

    def __init__(self, buffer: FloatArray, slices: dict[str, slice], w: float, rate: float) -> None:
        self.buffer = buffer
        self._slices = slices
        self.w = w
        self.rate = rate

    def __getattr__(self, name: str) -> FloatArray:
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self.buffer[self._slices[name]]
        except KeyError:
            raise AttributeError(f"CompiledLawOutput has no attribute {name!r}") from None


def _gain_operand(M: ArrayLike) -> GainOperand:
    """(diagonal, empty) for a diagonal gain matrix, (empty, Mᵀ) otherwise (see _gain_times)."""
    M = np.asarray(M, dtype=float)
    if np.array_equal(M, np.diag(np.diag(M))):
        return np.ascontiguousarray(np.diag(M)), np.zeros((0, 0))
    return np.zeros(0), np.ascontiguousarray(M.T)


# --------------------------------------------------------------------------------------
# The one specialisation of each kernel, compiled at import (see
# coop_drake.numerics.kernel_cache.compile_kernels): the argument types the methods above pass.
# On a fresh cache the time-dependent half compiles in a child process while this one
# compiles the state-only half (the two largest kernels, side by side on 2 cores).
# --------------------------------------------------------------------------------------

#: Kernel name → (dispatcher, signature).
KERNEL_SIGNATURES = {**MEASUREMENT_KERNEL_SIGNATURES, **LAW_KERNEL_SIGNATURES, **COMPOSITE_KERNEL_SIGNATURES}
compile_kernels(__name__, KERNEL_SIGNATURES, background=("_law_kernel",))
