"""Internal-force estimation (Section 2.3, eqs. 13 and 16) as a Drake LeafSystem.

The decomposition runs in one compiled kernel (:func:`coop_drake.geometry.grasp.decompose_wrenches_kernel`) built from
the compiled grasp kernels of :mod:`coop_drake.geometry.grasp` (the same ones the compiled law
uses); the numpy versions (:func:`coop_drake.geometry.grasp.grasp_matrix`,
:func:`~coop_drake.geometry.grasp.grasp_pinv`) spend their time in per-call overhead at this
size (6 x 6k).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import InputPort, LeafSystem, OutputPort

from coop_drake.geometry.grasp import QUATERNION_NOT_FINITE, QUATERNION_ZERO, decompose_wrenches_kernel
from coop_drake.systems.cache_entries import object_value_producer

FREE_BODY_STATE_SIZE = 13
"""Drake's free-body state: [q_w, q_x, q_y, q_z, x, y, z, ω (3), v (3)], world frame."""

class InternalForceEstimator(LeafSystem):
    """Splits the measured wrenches into motion and internal parts.

    From F_e (eqs. 2, 4) and the load pose it outputs F_o = G F_e (eq. 13),
    F_I = (I − G⁺G) F_e (eq. 16) and e_f = F_I − F_I,d, with G built from the
    grasp offsets r_i rotated with the load.

    .. pydrake_system::

        name: InternalForceEstimator
        input_ports:
        - measured_wrenches
        - load_state
        output_ports:
        - internal_force
        - object_wrench
        - internal_force_error

    Input ports:
        measured_wrenches: (6k) F_e, [f; η] per arm on the load, world frame.
        load_state: (13) the load's free-body state in Drake's order
            [quaternion w, x, y, z; position; ω; v] (the plant's per-instance state
            output port of the load's model instance).

    Output ports:
        internal_force: (6k) F_I. By construction G F_I = 0 (to round-off).
        object_wrench: (6) F_o = G F_e, the net wrench on the load at its COM.
        internal_force_error: (6k) e_f = F_I − F_I,d.

    Args:
        grasp_offsets_load: (k, 3) r_i: each grasp point minus the load centre of
            mass, in the load frame.
        desired_internal_force_load: (k, 6) F_I,d per arm in the load frame
            (default zero); rotated with the load.

    Raises:
        ValueError: at construction, offsets not (k, 3) or F_I,d not 6k values; when
            an output is evaluated, a load quaternion with NaN/Inf or (near) zero norm.
    """

    def __init__(self, grasp_offsets_load, desired_internal_force_load=None):
        super().__init__()
        r = np.asarray(grasp_offsets_load, dtype=float)
        if r.ndim != 2 or r.shape[1] != 3 or r.shape[0] < 1:
            raise ValueError(f"grasp_offsets_load must be (k, 3), got shape {r.shape}")
        self.k = r.shape[0]
        self._r_load = np.ascontiguousarray(r)
        F = np.zeros((self.k, 6)) if desired_internal_force_load is None else np.asarray(desired_internal_force_load,
                                                                                         float)
        if F.size != 6 * self.k:
            raise ValueError(f"desired_internal_force_load must have 6k = {6 * self.k} values, got {F.size}")
        self._F_Id_load = np.ascontiguousarray(F.reshape(self.k, 6), dtype=float)
        k = self.k
        self._measured_wrenches_port = self.DeclareVectorInputPort("measured_wrenches", 6 * k)
        self._load_state_port = self.DeclareVectorInputPort("load_state", FREE_BODY_STATE_SIZE)
        self._cache = self.DeclareCacheEntry(
            "wrench decomposition",
            object_value_producer(self._calc),
            {
                self.input_port_ticket(self._measured_wrenches_port.get_index()),
                self.input_port_ticket(self._load_state_port.get_index()),
            },
        )
        t = {self._cache.ticket()}
        self._internal_force_port = self.DeclareVectorOutputPort(
            "internal_force", 6 * k, lambda c, o: o.SetFromVector(self._cache.Eval(c)[0]), t
        )
        self._object_wrench_port = self.DeclareVectorOutputPort(
            "object_wrench", 6, lambda c, o: o.SetFromVector(self._cache.Eval(c)[1]), t
        )
        self._internal_force_error_port = self.DeclareVectorOutputPort(
            "internal_force_error", 6 * k, lambda c, o: o.SetFromVector(self._cache.Eval(c)[2]), t
        )

    # --- ports: one getter per port, named get_<port name>_<input|output>_port ----------
    def get_measured_wrenches_input_port(self) -> InputPort:
        """``measured_wrenches`` (6k): F_e (eqs. 2, 4), world frame."""
        return self._measured_wrenches_port

    def get_load_state_input_port(self) -> InputPort:
        """``load_state`` (13): the load's free-body state, Drake's order."""
        return self._load_state_port

    def get_internal_force_output_port(self) -> OutputPort:
        """``internal_force`` (6k): F_I (eq. 16)."""
        return self._internal_force_port

    def get_object_wrench_output_port(self) -> OutputPort:
        """``object_wrench`` (6): F_o = G F_e (eq. 13)."""
        return self._object_wrench_port

    def get_internal_force_error_output_port(self) -> OutputPort:
        """``internal_force_error`` (6k): e_f = F_I − F_I,d."""
        return self._internal_force_error_port

    def _calc(self, context, value) -> None:
        F_I, F_o, e_f = np.empty(6 * self.k), np.empty(6), np.empty(6 * self.k)
        x = self._load_state_port.Eval(context)
        F_e = self._measured_wrenches_port.Eval(context)
        status = decompose_wrenches_kernel(F_e, x, self._r_load, self._F_Id_load, F_I, F_o, e_f)
        if status == QUATERNION_NOT_FINITE:
            raise ValueError(f"internal force estimator: load_state quaternion {x[0:4]} contains NaN or Inf")
        if status == QUATERNION_ZERO:
            raise ValueError(f"internal force estimator: load_state quaternion {x[0:4]} has (near) zero norm")
        value.set_value((F_I, F_o, e_f))


def AddInternalForceEstimator(builder, grasp_offsets_load, desired_internal_force_load=None) -> InternalForceEstimator:
    """Adds an :class:`InternalForceEstimator` to ``builder`` and returns it (ports unconnected)."""
    est = builder.AddSystem(InternalForceEstimator(grasp_offsets_load, desired_internal_force_load))
    est.set_name("internal_force_estimator")
    return est
