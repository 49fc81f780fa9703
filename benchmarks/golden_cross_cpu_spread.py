"""How far the golden closed-loop runs move when the kernels are compiled for another CPU.

numba compiles the kernels for the host CPU (``NUMBA_CPU_NAME`` overrides it); the
machine code, and so the rounding of the law, differs between CPU targets. This script
runs the golden scenarios of ``tests/test_golden_closed_loop.py`` once per target, each
in a fresh process with an EMPTY kernel cache of its own (``COOP_DRAKE_CACHE_DIR``), keeps
every logged sample (not only the recorded ones) and reports, per scenario and signal,
the largest difference between targets relative to the column's scale (the same scale
the test uses), and how that difference grows with time.

    python benchmarks/golden_cross_cpu_spread.py [--targets host generic OPENBLAS_CORETYPE=Prescott ...]
        [--runs earlier.npz ...] [--keep FOLDER] [--out spread.json]

A target is ``host``, a numba CPU name (``generic``, ``haswell`` …: ``NUMBA_CPU_NAME``) or
environment assignments ``VAR=VALUE;VAR=VALUE`` (``OPENBLAS_CORETYPE=Prescott``: the
OpenBLAS kernel numpy's matrix products use, chosen at run time by CPU otherwise). The
recorded golden file counts as one more machine (the one it was recorded on).

Each target costs one first-run compile of the kernels (20–60 s on the 2-core machine).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
TESTS = HERE.parent / "tests"

_DUMP = """
import sys
sys.path.insert(0, {tests!r})
import numpy as np
import test_golden_closed_loop as g
out = {{}}
for name in g.SCENARIOS:
    log = g._run(name)
    for signal, s in log.signals.items():
        out[f"{{name}}/{{signal}}/t"] = s.times
        out[f"{{name}}/{{signal}}/values"] = s.values
np.savez(sys.argv[1], **out)
"""


#: Environment variables that change which machine code runs: numba's CPU target, and the
#: runtime CPU dispatch of OpenBLAS (numpy's matrix products) and of numpy's own loops.
DISPATCH_VARIABLES = ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")


def target_environment(target: str) -> dict:
    """``host``: numba's default; a bare name: ``NUMBA_CPU_NAME=<name>``; else
    ``VAR=VALUE[;VAR=VALUE…]`` (e.g. ``OPENBLAS_CORETYPE=Prescott``)."""
    if target == "host":
        return {}
    if "=" not in target:
        return {"NUMBA_CPU_NAME": target}
    return dict(item.split("=", 1) for item in target.split(";"))


def run_target(target: str, folder: pathlib.Path) -> pathlib.Path:
    """Runs the golden scenarios with ``target``'s environment (:func:`target_environment`)
    and an empty kernel cache; returns the .npz of every logged sample."""
    env = {k: v for k, v in os.environ.items() if k not in DISPATCH_VARIABLES}
    env.update(target_environment(target))
    label = "".join(c if c.isalnum() else "_" for c in target)
    cache = folder / f"cache-{label}"
    cache.mkdir()
    env["COOP_DRAKE_CACHE_DIR"] = str(cache)
    env["COOP_DRAKE_PRECOMPILED"] = "0"  # compiled here, not the kernels compiled at install
    out = folder / f"{label}.npz"
    subprocess.run([sys.executable, "-c", _DUMP.format(tests=str(TESTS)), str(out)], env=env, check=True)
    return out


def column_scale(v_ref: np.ndarray) -> np.ndarray:
    """The test's scale of each column: its largest magnitude, or the signal's if it stays zero."""
    column = np.abs(v_ref).max(axis=0)
    whole = max(float(np.abs(v_ref).max()), 0.0)
    return np.where(column > 0, column, whole)


def spread(runs: dict) -> dict:
    """Per scenario/signal: the largest |difference| over all pairs of targets relative to the
    column scale, overall and at t ≤ 0.1, 0.2, 0.3 s, and the column where it is largest."""
    names = list(runs)
    ref = runs[names[0]]
    keys = sorted({k[: -len("/values")] for k in ref.files if k.endswith("/values")})
    report = {}
    for key in keys:
        t = ref[f"{key}/t"]
        values = np.stack([runs[n][f"{key}/values"] for n in names])
        scale = column_scale(values[0])
        scale = np.where(scale > 0, scale, 1.0)
        diff = (values.max(axis=0) - values.min(axis=0)) / scale  # (samples, columns)
        worst = diff.max(axis=0)
        by_time = {f"t<={edge:.1f}": float(diff[t <= edge + 1e-12].max()) for edge in (0.1, 0.2, 0.3)}
        report[key] = {"max_relative": float(worst.max()), "column": int(worst.argmax()), **by_time}
    return report


def recorded_as_a_run(golden: pathlib.Path) -> dict:
    """The recorded golden file as one more "target" (the machine it was recorded on), at its
    samples; the runs are compared with it at the same samples (every SAMPLE_EVERY-th)."""
    data = np.load(golden)
    return {k: data[k] for k in data.files}


def signal_spread_table(runs: dict, sample_every: int, recorded: dict | None = None) -> dict:
    """Per signal name: the largest |difference| between any two runs (and the recording),
    at the recorded samples, relative to the column scale of the test, over all scenarios."""
    arrays = [{k: np.asarray(v)[::sample_every] for k, v in run.items()} for run in runs.values()]
    if recorded is not None:
        arrays.append(recorded)
    table: dict = {}
    for key in (k for k in arrays[0] if k.endswith("/values")):
        signal = key.split("/")[1]
        values = np.stack([a[key] for a in arrays])
        scale = column_scale(recorded[key] if recorded is not None else values[0])
        scale = np.where(scale > 0, scale, 1.0)
        worst = float(((values.max(axis=0) - values.min(axis=0)) / scale).max())
        table[signal] = max(table.get(signal, 0.0), worst)
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", nargs="*", default=["host", "generic"])
    parser.add_argument("--out", type=pathlib.Path, default=None)
    parser.add_argument("--keep", type=pathlib.Path, default=None, help="folder to keep the per-target .npz in")
    parser.add_argument("--runs", type=pathlib.Path, nargs="*", default=(),
                        help=".npz files of earlier runs (from --keep) to compare as well")
    args = parser.parse_args()
    sys.path.insert(0, str(TESTS))
    import test_golden_closed_loop as golden_test

    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or pathlib.Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        runs = {target: np.load(run_target(target, folder)) for target in args.targets}
        runs.update({path.stem: np.load(path) for path in args.runs})
        recorded = recorded_as_a_run(golden_test.GOLDEN)
        report = {"targets": list(runs), "signals": spread(runs),
                  "spread_per_signal_with_the_recording": signal_spread_table(runs, golden_test.SAMPLE_EVERY, recorded)}
    text = json.dumps(report, indent=1)
    if args.out:
        args.out.write_text(text)
    width = max(len(k) for k in report["signals"])
    print(f"{'scenario/signal':<{width}}  max rel.    t<=0.1     t<=0.2     t<=0.3")
    for key, r in report["signals"].items():
        print(f"{key:<{width}}  {r['max_relative']:.2e}   {r['t<=0.1']:.2e}   {r['t<=0.2']:.2e}   {r['t<=0.3']:.2e}")
    print("\nper signal, all scenarios, runs and the recording (at the recorded samples):")
    for signal, value in sorted(report["spread_per_signal_with_the_recording"].items()):
        print(f"    {signal!r}: {value:.2e},")


if __name__ == "__main__":
    main()
