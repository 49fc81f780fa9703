"""Numerics: argument checks and small dense linear algebra (6 x 6 and below).

The lowest layer: imports numpy and numba only.
"""
