"""Geometry: rotations, quaternions, rotation vectors and the grasp matrix.

Rotation log/exp and the left Jacobian J_l(φ) (the orientation error of eq. 29), the
grasp matrix G, Ω(r_i), G⁺ and the internal-force projector I − G⁺G (eqs. 9, 13–16).
Imports only :mod:`coop_drake.numerics`; no pydrake.
"""
