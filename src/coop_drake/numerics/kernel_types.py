"""The numba argument types of the package's kernel signatures (see
:func:`coop_drake.numerics.kernel_cache.compile_kernels`): C-contiguous float64 and int64
arrays of 1–4 dimensions, and the read-only float64 vector Drake's context values are."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, TypeVar

import numba

f8, i8 = numba.types.float64, numba.types.int64
F1, F2, F3, F4 = f8[::1], f8[:, ::1], f8[:, :, ::1], f8[:, :, :, ::1]
I1, I2 = i8[::1], i8[:, ::1]
#: A read-only float64 vector (a Drake context's ``value()``).
F1_READONLY = numba.types.Array(f8, 1, "C", readonly=True)

# --- for mypy -------------------------------------------------------------------------------

_Kernel = TypeVar("_Kernel", bound=Callable[..., Any])


class KernelDecorator(Protocol):
    """What ``numba.njit(...)`` returns, as mypy sees it: numba has no type hints, so a
    module's ``_jit: KernelDecorator = numba.njit(...)`` lets its kernels keep their Python
    signatures (annotations numba ignores; it compiles the signatures given to
    :func:`coop_drake.numerics.kernel_cache.compile_kernels`)."""

    def __call__(self, kernel: _Kernel, /) -> _Kernel: ...
