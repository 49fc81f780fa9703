"""The array types of the package's annotations (numpy.typing): float64, int64 and bool
arrays of any shape, and what the functions that convert their inputs with ``np.asarray``
accept."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ArrayLike", "BoolArray", "FloatArray", "IntArray"]

#: A float64 array (any shape): what the math layers compute with.
FloatArray = NDArray[np.float64]
#: An int64 array (indices, counts).
IntArray = NDArray[np.int64]
#: A bool array (masks, per-matrix answers).
BoolArray = NDArray[np.bool_]
