"""Internal-force estimation (Section 2.3, eqs. 13 and 16) as a Drake LeafSystem."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from coop_drake.adaptive_law import internal_force_world
from coop_drake.cache_entries import object_value_producer
from coop_drake.grasp import grasp_matrix, grasp_pinv
from coop_drake.rotation import quaternion_to_rotation_matrix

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
    """

    def __init__(self, grasp_offsets_load, desired_internal_force_load=None):
        super().__init__()
        r = np.asarray(grasp_offsets_load, dtype=float)
        if r.ndim != 2 or r.shape[1] != 3 or r.shape[0] < 1:
            raise ValueError(f"grasp_offsets_load must be (k, 3), got shape {r.shape}")
        self.k = r.shape[0]
        self._r_load = r
        F = np.zeros((self.k, 6)) if desired_internal_force_load is None else np.asarray(desired_internal_force_load, float)
        if F.size != 6 * self.k:
            raise ValueError(f"desired_internal_force_load must have 6k = {6 * self.k} values, got {F.size}")
        self._F_Id_load = F.reshape(self.k, 6)
        k = self.k
        self.wrench_port = self.DeclareVectorInputPort("measured_wrenches", 6 * k)
        self.load_port = self.DeclareVectorInputPort("load_state", FREE_BODY_STATE_SIZE)
        self._cache = self.DeclareCacheEntry(
            "wrench decomposition",
            object_value_producer(self._calc),
            {self.input_port_ticket(self.wrench_port.get_index()), self.input_port_ticket(self.load_port.get_index())},
        )
        t = {self._cache.ticket()}
        self.DeclareVectorOutputPort("internal_force", 6 * k, lambda c, o: o.SetFromVector(self._cache.Eval(c)[0]), t)
        self.DeclareVectorOutputPort("object_wrench", 6, lambda c, o: o.SetFromVector(self._cache.Eval(c)[1]), t)
        self.DeclareVectorOutputPort(
            "internal_force_error", 6 * k, lambda c, o: o.SetFromVector(self._cache.Eval(c)[2]), t
        )

    def _calc(self, context, value) -> None:
        F_e = self.wrench_port.Eval(context)
        x = self.load_port.Eval(context)
        R = quaternion_to_rotation_matrix(x[0:4], normalize=True)
        G = grasp_matrix(self._r_load @ R.T)  # eq. (9) with world-frame r_i
        F_o = G @ F_e  # eq. (13)
        F_I = F_e - grasp_pinv(G, validate=False) @ F_o  # eq. (16)
        value.set_value((F_I, F_o, F_I - internal_force_world(R, self._F_Id_load)))


def AddInternalForceEstimator(builder, grasp_offsets_load, desired_internal_force_load=None) -> InternalForceEstimator:
    """Adds an :class:`InternalForceEstimator` to ``builder`` and returns it (ports unconnected)."""
    est = builder.AddSystem(InternalForceEstimator(grasp_offsets_load, desired_internal_force_load))
    est.set_name("internal_force_estimator")
    return est
