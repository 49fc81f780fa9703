"""The build step that compiles the numba kernels at install (everything else is in pyproject.toml).

``pip install .`` builds the package, then runs ``python -m coop_drake.numerics.precompile`` on
the built copy: the kernels are compiled for this machine into ``coop_drake/_kernels`` of the
wheel, and the first run copies them into the user's kernel cache instead of compiling
(docs/performance.md). If that compile fails, the package is built without them and the
kernels compile at their first use, as before. ``COOP_DRAKE_PRECOMPILE=0`` skips it; an
editable install never runs it (its sources change).
"""

import os
import pathlib
import shutil
import subprocess
import sys

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildPyWithKernels(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False) or os.environ.get("COOP_DRAKE_PRECOMPILE") == "0":
            return
        build_lib = pathlib.Path(self.build_lib).resolve()
        shipped = build_lib / "coop_drake" / "_kernels"
        shutil.rmtree(shipped, ignore_errors=True)
        env = {**os.environ, "COOP_DRAKE_CACHE_DIR": str(shipped),
               "PYTHONPATH": os.pathsep.join(p for p in (str(build_lib), os.environ.get("PYTHONPATH")) if p)}
        print("coop_drake: compiling the numba kernels for this machine (once, at install)", file=sys.stderr, flush=True)
        run = subprocess.run([sys.executable, "-m", "coop_drake.numerics.precompile", str(shipped)], env=env,
                             stdin=subprocess.DEVNULL, capture_output=True, text=True)
        sys.stderr.write(run.stderr)
        if run.returncode != 0:
            shutil.rmtree(shipped, ignore_errors=True)
            print("coop_drake: WARNING: the kernels were not compiled at install; they compile at first use",
                  file=sys.stderr, flush=True)


setup(cmdclass={"build_py": BuildPyWithKernels})
