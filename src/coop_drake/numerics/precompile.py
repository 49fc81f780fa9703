"""``python -m coop_drake.numerics.precompile DIR``: compiles every numba kernel of the package
for this machine into ``DIR/kernels-<digest>`` (:func:`coop_drake.numerics.kernel_cache.precompile`).

``setup.py``'s build step runs it into the built package (``coop_drake/_kernels``), so that
``pip install`` compiles the kernels once and the first run loads them; an image builder can
run it into a cache folder (``COOP_DRAKE_CACHE_DIR``) for the same effect.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

from coop_drake.numerics.kernel_cache import precompile


def main(argv: Sequence[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if len(args) != 1 or args[0].startswith("-"):
        print("usage: python -m coop_drake.numerics.precompile DIR", file=sys.stderr)
        return 2
    started = time.perf_counter()
    try:
        folder = precompile(args[0])
    except (RuntimeError, OSError) as error:
        print(f"coop_drake: {error}", file=sys.stderr)
        return 1
    print(f"coop_drake: compiled the numba kernels into {folder} in {time.perf_counter() - started:.1f} s",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
