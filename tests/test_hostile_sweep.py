"""Hostile sweep and tune input (issue 25, items 2 and 3): cases replayed by :mod:`hostile`.

Spec files (encoding, YAML limits, trial counts), engine options, values and metric
names (all refused before any trial runs), a field given twice, an output folder that
belongs to another spec, a damaged results table (rebuilt from the trial folders), and,
slow-marked, real sweeps: library warnings kept from the user, SIGINT and SIGKILL of a
sweep in its own process group keeping every finished trial's row.

The recorded output folders the damaged-table cases start from are made by the real
code: each trial run by :func:`~coop_drake.app.sweeps.trial.run_trial` in this process
and recorded by :meth:`~coop_drake.app.sweeps.engine.TrialEngine.record` (which needs no
Dask client), once per test session, then copied.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import pytest
from hostile import CLI, FORBIDDEN, Case, check_ids, last_line, replay

from coop_drake.app import exit_codes
from coop_drake.app.sweeps.commands import missing_sweep_modules

MISSING = missing_sweep_modules()
pytestmark = pytest.mark.skipif(bool(MISSING), reason=f"needs the extra coop_drake[sweep] (missing: {MISSING})")

#: Two short trials (0.05 s simulated each).
TINY = """scenario: two_iiwa_box
duration: 0.05
axes:
  controller.gamma: [1.0, 2.0]
timeout_s: 120
"""
#: A spec with a tune: section over the same scenario.
TUNE = """scenario: two_iiwa_box
duration: 0.05
timeout_s: 120
tune:
  metric: {metric}
  parameters:
    controller.gamma: {gamma}
{extra}"""

ALIAS_BOMB = "a0: &a0 [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 10))


def spec(axes: str = "  controller.gamma: [1.0, 2.0]\n", extra: str = "") -> str:
    """A spec over two_iiwa_box with these axes (YAML lines) and further keys."""
    return f"scenario: two_iiwa_box\nduration: 0.05\naxes:\n{axes}{extra}"


def tune(metric: str = "rms_position_error_m", gamma: str = "{low: 0.5, high: 8.0, log: true}",
         extra: str = "") -> str:
    return TUNE.format(metric=metric, gamma=gamma, extra=extra)


_RECORDED: dict[str, Path] = {}


def _recorded(text: str) -> Path:
    """An output folder with every trial of the spec ``text`` run and recorded (see the module
    docstring); made once, then reused."""
    if text not in _RECORDED:
        from coop_drake.app.sweeps.engine import TrialEngine, claim_output
        from coop_drake.app.sweeps.spec import load_spec
        from coop_drake.app.sweeps.trial import run_trial

        folder = Path(tempfile.mkdtemp(prefix="coop-drake-hostile-sweep-"))
        (folder / "spec.yaml").write_text(text)
        out = folder / "out"
        out.mkdir()
        loaded = load_spec(folder / "spec.yaml")
        claim_output(out, "sweep", loaded.source, text)
        engine = TrialEngine(None, out, loaded.timeout_s)
        for trial in loaded.trials():
            engine.record(trial, run_trial(engine.request(trial)))
        _RECORDED[text] = folder
    return _RECORDED[text]


@pytest.fixture(scope="module", autouse=True)
def _remove_recorded():
    yield
    for folder in _RECORDED.values():
        shutil.rmtree(folder, ignore_errors=True)


def recorded_into(case_dir: Path, text: str = TINY) -> None:
    """Copies the recorded folder of ``text`` to ``case_dir`` (``spec.yaml`` and ``out/``),
    its spec copy naming the case's own spec file."""
    source = _recorded(text)
    shutil.copytree(source / "out", case_dir / "out")
    copy = case_dir / "out" / "spec.yaml"
    copy.write_text(copy.read_text().replace(str(source / "spec.yaml"), str(case_dir / "spec.yaml")))
    (case_dir / "spec.yaml").write_text(text)


def with_recorded(damage):
    """A Case file writer: the recorded folder, then ``damage(out folder)``."""
    def write(path: Path) -> None:
        recorded_into(path.parent)
        damage(path.parent / "out")
        path.write_text("done\n")
    return write


def _truncate(name: str, keep: float = 0.5):
    def damage(out: Path) -> None:
        data = (out / name).read_bytes()
        (out / name).write_bytes(data[:int(len(data) * keep)])
    return damage


def _replace(name: str, content: bytes):
    def damage(out: Path) -> None:
        (out / name).write_bytes(content)
    return damage


def _foreign_parquet(out: Path) -> None:
    import pandas as pd

    pd.DataFrame({"a": [1, 2], "b": ["x", "y"]}).to_parquet(out / "results.parquet")


def _foreign_keys(out: Path) -> None:
    import pandas as pd

    pd.DataFrame({"key": [1, 2], "status": ["x", "y"]}).to_parquet(out / "results.parquet")


def _drop_a_row(out: Path) -> None:
    import pandas as pd

    frame = pd.read_parquet(out / "results.parquet")
    frame.iloc[:1].to_parquet(out / "results.parquet", index=False)
    frame.iloc[:1].to_csv(out / "results.csv", index=False)


def _table_complete(folder: Path) -> None:
    """Both results files hold every recorded trial (2 rows, the keys of the trial folders)."""
    import pandas as pd

    out = folder / "out"
    keys = sorted(json.loads(p.read_text())["key"] for p in (out / "trials").glob("*/row.json"))
    assert len(keys) == 2
    assert sorted(pd.read_parquet(out / "results.parquet")["key"]) == keys
    assert sorted(pd.read_csv(out / "results.csv")["key"]) == keys


def _spec_copy_is(text: str):
    def check(folder: Path) -> None:
        assert (folder / "out" / "spec.yaml").read_text().split("\n", 1)[1] == text
    return check


def _nothing_written(folder: Path) -> None:
    assert not (folder / "out").exists(), sorted(p.name for p in (folder / "out").iterdir())


OTHER_SPEC_COPY = "# coop-drake sweep of the spec /elsewhere/other.yaml\n" + spec("  controller.mu: [-1.0]\n")
SWEEP = ("sweep", "{dir}/spec.yaml", "--output", "{dir}/out", "--quiet")
TUNE_ARGS = ("tune", "{dir}/spec.yaml", "--output", "{dir}/out", "--quiet", "--trials", "2")
BAD = exit_codes.BAD_INPUT

CASES = [
    # --- the spec file: encoding, YAML limits, shape (item 2) -------------------------------------------------
    Case("spec-not-utf8", SWEEP, BAD, r"spec\.yaml.*not UTF-8.*byte 0x9f",
         files={"spec.yaml": b"scenario: two_iiwa_box\naxes: {controller.gamma: [\x9f]}\n"},
         after=_nothing_written),
    Case("spec-axis-nested-5000", SWEEP, BAD, r"spec\.yaml: line 4: nested more than 64 levels",
         files={"spec.yaml": spec("  controller.gamma: " + "[" * 5000 + "1" + "]" * 5000 + "\n")},
         after=_nothing_written),
    Case("spec-alias-bomb", SWEEP, BAD, r"spec\.yaml: line \d+: its aliases .* expand to more than",
         files={"spec.yaml": ALIAS_BOMB}),
    Case("spec-too-large", SWEEP, BAD, r"spec\.yaml: \d+ bytes, more than the 1048576",
         files={"spec.yaml": spec() + "# " + "x" * (1024 * 1024) + "\n"}),
    Case("spec-invalid-yaml", SWEEP, BAD, r"spec\.yaml: not valid YAML", files={"spec.yaml": "axes: [1, 2\n"}),
    Case("spec-empty", SWEEP, BAD, r"spec\.yaml: the file is empty", files={"spec.yaml": ""}),
    Case("spec-duplicate-axis-key", SWEEP, BAD, r"spec\.yaml: line 5: duplicate key 'controller\.gamma'",
         files={"spec.yaml": spec("  controller.gamma: [1.0]\n  controller.gamma: [2.0]\n")}),
    Case("spec-a-list", SWEEP, BAD, r"spec\.yaml must be a YAML mapping", files={"spec.yaml": "- a\n- b\n"}),
    Case("spec-missing", ("sweep", "{dir}/absent.yaml", "--output", "{dir}/out"), BAD,
         r"spec file not found: '.*absent\.yaml'", after=_nothing_written),
    Case("spec-is-a-folder", ("sweep", "{dir}/folder.yaml", "--dry-run"), BAD, r"folder\.yaml: is a folder",
         files={"folder.yaml/x": "x"}),
    Case("spec-is-a-pipe", ("sweep", "{dir}/fifo.yaml", "--dry-run"), BAD, r"fifo\.yaml: is not a regular file",
         files={"fifo.yaml": lambda path: os.mkfifo(path)}),
    # --- trial counts, computed without making the trials, and the engine options (item 2) ----------------------
    Case("grid-of-1e7-trials-dry-run", ("sweep", "{dir}/spec.yaml", "--dry-run"), BAD,
         r"spec\.yaml: 10,000,000 trials \(10,000 \(controller\.gamma\) x 1,000 \(controller\.mu\)\), "
         r"more than --max-trials 10,000", seconds=5,
         files={"spec.yaml": spec("  controller.gamma: {grid: [1, 4], num: 10000}\n"
                                  "  controller.mu: {grid: [-4, -1], num: 1000}\n")}),
    Case("axis-of-1e12-values", SWEEP, BAD, r"1,000,000,000,000 trials .* more than --max-trials", seconds=5,
         files={"spec.yaml": spec("  controller.gamma: {uniform: [1, 4], num: 1000000000000}\n")},
         after=_nothing_written),
    Case("repeats-1e9", SWEEP, BAD, r"2,000,000,000 trials .* x 1,000,000,000 seeds\), more than --max-trials",
         seconds=5, files={"spec.yaml": spec(extra="repeats: 1000000000\n")}),
    Case("zip-of-1e6-dry-run", ("sweep", "{dir}/spec.yaml", "--dry-run"), BAD,
         r"1,000,000 trials \(zip of 1,000,000 \(controller\.gamma\)\)", seconds=5,
         files={"spec.yaml": spec("  controller.gamma: {grid: [1, 4], num: 1000000}\n"
                                  "  controller.mu: {grid: [-4, -1], num: 1000000}\n", "combine: zip\n")}),
    Case("max-trials-below-the-spec", SWEEP + ("--max-trials", "3"), BAD,
         r"spec\.yaml: 4 trials \(2 \(controller\.gamma\) x 2 \(controller\.mu\)\), more than --max-trials 3",
         files={"spec.yaml": spec("  controller.gamma: [1.0, 2.0]\n  controller.mu: [-1.0, -2.0]\n")},
         after=_nothing_written),
    Case("max-trials-zero", SWEEP + ("--max-trials", "0"), BAD, r"--max-trials must be >= 1, got 0",
         files={"spec.yaml": spec()}),
    Case("tune-trials-over-max", TUNE_ARGS[:-2] + ("--trials", "100000"), BAD,
         r"--trials 100,000 is more than --max-trials 10,000", files={"spec.yaml": tune()}),
    Case("tune-trials-zero", TUNE_ARGS[:-2] + ("--trials", "0"), BAD, r"--trials must be >= 1, got 0",
         files={"spec.yaml": tune()}),
    Case("workers-1000", SWEEP + ("--workers", "1000"), BAD,
         r"--workers 1000: this machine lets the command run on \d+ cores?, .*give at most \d+",
         files={"spec.yaml": spec()}, after=_nothing_written),
    Case("workers-zero", SWEEP + ("--workers", "0"), BAD, r"--workers must be >= 1, got 0",
         files={"spec.yaml": spec()}),
    Case("workers-with-a-scheduler", SWEEP + ("--workers", "1", "--scheduler", "tcp://127.0.0.1:9"), BAD,
         r"--workers sets the size of the local cluster; with --scheduler", files={"spec.yaml": spec()}),
    Case("connect-timeout-negative", SWEEP + ("--connect-timeout", "-1"), BAD,
         r"--connect-timeout must be in \(0, 3600\] s, got -1", files={"spec.yaml": spec()}),
    Case("scheduler-unknown-protocol", SWEEP + ("--scheduler", "notaurl://x"), BAD,
         r"--scheduler 'notaurl://x': Dask has no protocol 'notaurl' \(it has .*tcp.*\)", files={"spec.yaml": spec()},
         after=_nothing_written),
    Case("scheduler-empty", SWEEP + ("--scheduler", ""), BAD, r"--scheduler must be an address like tcp://host:8786",
         files={"spec.yaml": spec()}),
    Case("workers-not-a-number", SWEEP + ("--workers", "many"), exit_codes.BAD_INPUT,
         r"--workers: invalid int value: 'many'", files={"spec.yaml": spec()}),
    # --- values, checked before any trial (item 3) --------------------------------------------------------------
    Case("value-nan", SWEEP, BAD, r"spec\.yaml: axes\.controller\.gamma: the value nan is not a finite number",
         files={"spec.yaml": spec("  controller.gamma: [1.0, .nan]\n")}, after=_nothing_written),
    Case("value-inf", SWEEP, BAD, r"axes\.controller\.gamma: the value inf is not a finite number",
         files={"spec.yaml": spec("  controller.gamma: [.inf]\n")}),
    Case("value-minus-inf-in-a-list-entry", SWEEP, BAD,
         r"axes\.controller\.joint_damping\[2\]: the value -inf is not a finite number",
         files={"spec.yaml": spec("  controller.joint_damping[2]: [-.inf]\n")}),
    Case("value-nan-in-a-list", SWEEP, BAD, r"axes\.faults\.wrench_noise_std: the value nan is not a finite number",
         files={"spec.yaml": spec("  faults.wrench_noise_std: [[0.0, .nan, 0, 0, 0, 0]]\n")}),
    Case("grid-end-inf", SWEEP, BAD, r"axes\.controller\.gamma\.grid must be a finite number, got inf",
         files={"spec.yaml": spec("  controller.gamma: {grid: [1, .inf], num: 3}\n")}),
    Case("value-integer-beyond-float", SWEEP, BAD, r"axes\.controller\.gamma: the value 1000.*not a finite number",
         files={"spec.yaml": spec("  controller.gamma: [1" + "0" * 400 + "]\n")}),
    Case("set-nan", SWEEP, BAD, r"spec\.yaml: set: controller\.mu: the value nan is not a finite number",
         files={"spec.yaml": spec(extra="set: {controller.mu: .nan}\n")}),
    Case("value-wrong-type", SWEEP, BAD, r"the value 'fast' \(str\) is not a number",
         files={"spec.yaml": spec("  controller.gamma: [1.0, fast]\n")}),
    Case("value-out-of-the-scenario-range", SWEEP, BAD,
         r"trial 1 \(time_step = 0\.5\): .*time_step must be in \(0, 0\.002\]",
         files={"spec.yaml": spec("  time_step: [0.001, 0.5]\n")}, after=_nothing_written),
    Case("seed-not-an-integer", SWEEP, BAD, r"seeds entry must be an integer, got 'one'",
         files={"spec.yaml": spec(extra="seeds: [0, one]\n")}),
    Case("seed-negative", SWEEP, BAD, r"seeds entry must be an integer in \[0, 9,223,372,036,854,775,808\), got -1",
         files={"spec.yaml": spec(extra="seeds: [0, -1]\n")}),
    Case("uniform-seed-negative", SWEEP, BAD, r"axes\.controller\.gamma\.seed must be an integer in \[0, .*got -1",
         files={"spec.yaml": spec("  controller.gamma: {uniform: [1, 2], num: 2, seed: -1}\n")}),
    Case("tune-seed-negative", TUNE_ARGS, BAD, r"tune\.seed must be an integer in \[0, 4,294,967,296\), got -1",
         files={"spec.yaml": tune(extra="  seed: -1\n")}),
    Case("timeout-beyond-a-week", SWEEP, BAD, r"timeout_s must be in \(0, 604800\] s, got 1e\+300",
         files={"spec.yaml": spec(extra="timeout_s: 1.0e+300\n")}),
    Case("duration-nan", SWEEP, BAD, r"spec\.yaml: duration must be a finite number, got nan",
         files={"spec.yaml": spec().replace("duration: 0.05", "duration: .nan")}),
    # --- one field given twice (item 3) -------------------------------------------------------------------------
    Case("same-field-by-index-and-by-name", SWEEP, BAD,
         r"axes 'arms\[0\]\.base_pose\.xyz\[0\]' and axes 'arms\[left\]\.base_pose\.xyz\[0\]' name the same field",
         files={"spec.yaml": spec("  arms[0].base_pose.xyz[0]: [0.0]\n  arms[left].base_pose.xyz[0]: [0.1]\n")},
         after=_nothing_written),
    Case("20000-axes-one-given-twice", SWEEP, BAD,
         r"axes 'controller\.joint_damping\[17\]' and axes 'controller\.joint_damping\[ 17 \]' name the same field",
         files={"spec.yaml": spec("".join(f"  controller.joint_damping[{i}]: [1.0]\n" for i in range(20000))
                                  + "  controller.joint_damping[ 17 ]: [2.0]\n")}, after=_nothing_written,
         slow=True),  # ~6 s, most of it reading the YAML; two entries compared each with each took minutes
    Case("same-field-in-set-and-axes", SWEEP, BAD,
         r"set 'controller\.gamma' and axes 'controller\.gamma' name the same field",
         files={"spec.yaml": spec(extra="set: {controller.gamma: 3.0}\n")}),
    Case("same-index-spelt-twice", SWEEP, BAD,
         r"axes 'controller\.joint_damping\[2\]' and axes 'controller\.joint_damping\[ 2 \]' name the same field",
         files={"spec.yaml": spec("  controller.joint_damping[2]: [1.0]\n  controller.joint_damping[ 2 ]: [2.0]\n")}),
    Case("overlapping-fields", SWEEP, BAD,
         r"axes 'arms\[0\]\.base_pose\.xyz' and axes 'arms\[0\]\.base_pose\.xyz\[1\]' name overlapping fields",
         files={"spec.yaml": spec("  arms[0].base_pose.xyz: [[0.0, 0.0, 0.0]]\n  arms[0].base_pose.xyz[1]: [0.1]\n")}),
    Case("axis-on-the-seed-path", SWEEP, BAD,
         r"axes 'faults\.seed' and seed_path 'faults\.seed' name the same field",
         files={"spec.yaml": spec("  faults.seed: [1, 2]\n", "seeds: [0]\n")}),
    Case("tune-parameter-also-set", TUNE_ARGS, BAD,
         r"set 'controller\.gamma' and tune\.parameters 'controller\.gamma' name the same field",
         files={"spec.yaml": tune(extra="set: {controller.gamma: 3.0}\n")}),
    Case("same-value-twice", SWEEP, BAD,
         r"trial 2 \(controller\.gamma = 1\.0\) is the same scenario as trial 0 \(controller\.gamma = 1\.0\)",
         files={"spec.yaml": spec("  controller.gamma: [1, 2, 1.0]\n")}, after=_nothing_written),
    Case("same-seed-twice", SWEEP, BAD, r"trial 1 \(controller\.gamma = 1\.0, seed 3\) is the same scenario as "
         r"trial 0", files={"spec.yaml": spec("  controller.gamma: [1]\n", "seeds: [3, 3]\n")}),
    Case("axis-path-not-a-string", SWEEP, BAD, r"axes: an axis path must be a non-empty string .*, got 1",
         files={"spec.yaml": spec("  1: [2]\n")}),
    # --- tune: metrics and parameter ranges, before any trial (item 3) ------------------------------------------
    Case("tune-metric-misspelt", TUNE_ARGS, BAD,
         r"tune\.metric: 'rms_position_eror_m' is not a metric of a trial's summary; did you mean "
         r"'rms_position_error_m'", files={"spec.yaml": tune("rms_position_eror_m")}, after=_nothing_written),
    Case("tune-metric-not-numeric", TUNE_ARGS, BAD,
         r"tune\.metric: 'status' is text, e\.g\. 'completed' in a trial's results, not a number",
         files={"spec.yaml": tune("status")}, after=_nothing_written),
    Case("tune-metric-a-list", TUNE_ARGS, BAD, r"tune\.metric: 'final_null_space_residual' is a list",
         files={"spec.yaml": tune("final_null_space_residual")}),
    Case("tune-below-misspelt", TUNE_ARGS, BAD,
         r"tune\.constraints\.below: 'max_internal_force_eror_N' is not a metric.*'max_internal_force_error_N'",
         files={"spec.yaml": tune(extra="  constraints: {below: {max_internal_force_eror_N: 10}}\n")}),
    Case("tune-range-out-of-the-scenario-range", TUNE_ARGS, BAD,
         r"tune\.parameters\.time_step = 0\.5: .*time_step must be in \(0, 0\.002\]",
         files={"spec.yaml": tune().replace("controller.gamma: {low: 0.5, high: 8.0, log: true}",
                                            "time_step: {low: 0.001, high: 0.5}")}, after=_nothing_written),
    Case("tune-choice-nan", TUNE_ARGS, BAD, r"tune\.parameters\.controller\.gamma: controller\.gamma: the value "
         r"nan is not a finite number", files={"spec.yaml": tune(gamma="{choices: [1.0, .nan]}")}),
    Case("tune-bound-inf", TUNE_ARGS, BAD, r"tune\.constraints\.below\.max_internal_force_error_N must be a finite",
         files={"spec.yaml": tune(extra="  constraints: {below: {max_internal_force_error_N: .inf}}\n")}),
    Case("tune-without-a-tune-section", TUNE_ARGS, BAD, r"spec\.yaml: no 'tune:' section",
         files={"spec.yaml": spec()}),
    Case("plot-x-not-an-axis", SWEEP, BAD,
         r"plot\.x 'controller\.mu' is not an axis of the spec; give one of controller\.gamma, seed",
         files={"spec.yaml": spec(extra="plot: {x: controller.mu}\n")}),
    Case("plot-metric-a-number", SWEEP, BAD, r"plot\.metric must name a metric, got 3",
         files={"spec.yaml": spec(extra="plot: {metric: 3}\n")}),
    Case("outputs-unknown", SWEEP, BAD, r"outputs must be a list of log, plots, got \['video'\]",
         files={"spec.yaml": spec(extra="outputs: [video]\n")}),
    Case("base-scenario-missing", SWEEP, BAD, r"no shipped scenario named 'nope'",
         files={"spec.yaml": spec().replace("two_iiwa_box", "nope")}),
    Case("base-scenario-not-utf8", SWEEP, BAD, r"base\.yaml.*not UTF-8",
         files={"base.yaml": b"arms: \x9f\n", "spec.yaml": spec().replace("two_iiwa_box", "base.yaml")}),
    Case("timeout-zero", SWEEP, BAD, r"timeout_s must be in \(0, 604800\] s, got 0",
         files={"spec.yaml": spec(extra="timeout_s: 0\n")}),
    Case("sweep-plot-metric-misspelt", SWEEP + ("--plot",), BAD,
         r"plot\.metric: 'rms_eror' is not a metric of a trial's summary",
         files={"spec.yaml": spec(extra="plot: {metric: rms_eror}\n")}, after=_nothing_written),
    # --- an output folder belongs to one spec (item 3) ----------------------------------------------------------
    Case("another-spec-into-the-folder", SWEEP, BAD,
         r"out: holds the results of the spec /elsewhere/other\.yaml, not of .*spec\.yaml; give another --output",
         files={"spec.yaml": spec(), "out/spec.yaml": OTHER_SPEC_COPY, "out/results.csv": "trial,key\n"},
         unchanged=("out/spec.yaml", "out/results.csv")),
    Case("tune-into-a-sweep-folder", TUNE_ARGS, BAD,
         r"out: holds the sweep of the spec /elsewhere/other\.yaml; give `coop-drake tune` another --output",
         files={"spec.yaml": tune(), "out/spec.yaml": OTHER_SPEC_COPY}, unchanged=("out/spec.yaml",)),
    Case("another-spec-into-an-older-folder", SWEEP, BAD,
         r"holds the results of the spec copied in .*out/spec\.yaml, not of .*spec\.yaml",
         files={"spec.yaml": spec(), "out/spec.yaml": spec("  controller.mu: [-1.0]\n")},
         unchanged=("out/spec.yaml",)),
    # --- a damaged results table: rebuilt from the trial folders, nothing run again (item 3) --------------------
    Case("results-parquet-truncated", SWEEP, 0,
         r"results\.parquet is not a readable parquet table .*: rebuilt from the 2 trials recorded in",
         files={"done": with_recorded(_truncate("results.parquet"))}, after=_table_complete),
    Case("results-parquet-not-parquet", SWEEP, 0,
         r"results\.parquet is not a readable parquet table .*: rebuilt from the 2 trials",
         files={"done": with_recorded(_replace("results.parquet", b"trial,key\n1,2\n"))}, after=_table_complete),
    Case("results-parquet-empty", SWEEP, 0, r"results\.parquet is not a readable parquet table",
         files={"done": with_recorded(_replace("results.parquet", b""))}, after=_table_complete),
    Case("results-parquet-of-another-program", SWEEP, 0,
         r"results\.parquet is not a results table of coop-drake \(no 'key' column\): rebuilt from the 2 trials",
         files={"done": with_recorded(_foreign_parquet)}, after=_table_complete),
    Case("results-parquet-keys-not-trial-keys", SWEEP, 0,
         r"results\.parquet is not a results table of coop-drake \(its 'key' column holds other than trial keys\)",
         files={"done": with_recorded(_foreign_keys)}, after=_table_complete),
    Case("results-rows-missing", SWEEP, 0,
         r"results\.parquet lacked 1 of the trials recorded in .*trials: added back",
         files={"done": with_recorded(_drop_a_row)}, after=_table_complete),
    Case("results-csv-truncated", SWEEP, 0, r"2 trials recorded \(2 completed\): .*results\.csv",
         files={"done": with_recorded(_truncate("results.csv", 0.3))}, after=_table_complete),
    Case("results-csv-not-csv", SWEEP, 0, r"2 trials recorded \(2 completed\)",
         files={"done": with_recorded(_replace("results.csv", b"\x00\xff garbage"))}, after=_table_complete),
    Case("results-parquet-is-a-folder", SWEEP, exit_codes.OUTPUT_ERROR,
         r"out/results\.parquet is a folder; the run writes a file there",
         files={"spec.yaml": spec(), "out/results.parquet/x": "x"}),
    Case("trials-is-a-file", SWEEP, exit_codes.OUTPUT_ERROR, r"out/trials is a file; the run writes a folder there",
         files={"spec.yaml": spec(), "out/trials": "x"}),
    Case("output-is-a-file", SWEEP, exit_codes.OUTPUT_ERROR, r"output folder .*out exists and is a file",
         files={"spec.yaml": spec(), "out": "x"}),
    Case("tune-journal-not-a-journal", TUNE_ARGS, BAD,
         r"out/study\.journal: not a readable Optuna journal \(.*\); move it away to start a new study",
         files={"spec.yaml": tune(), "out/study.journal": b"garbage\x00\xff{{{\n"}, unchanged=("out/study.journal",)),
    Case("sweep-into-a-tune-folder", SWEEP, BAD, r"out: holds the tune of the spec .*; give `coop-drake sweep` another",
         files={"spec.yaml": spec(), "out/spec.yaml": "# coop-drake tune of the spec /x/t.yaml\n" + tune()},
         unchanged=("out/spec.yaml",)),
    Case("same-spec-resumes", SWEEP, 0, r"2 trials recorded \(2 completed\)",
         files={"done": with_recorded(lambda out: None)}, after=_spec_copy_is(TINY)),
]


def test_case_ids_are_unique():
    check_ids(CASES)
    assert len(CASES) >= 35


@pytest.mark.parametrize("case", [c.param() for c in CASES])
def test_hostile(case, tmp_path):
    replay(case, tmp_path)


def test_a_tune_journal_cut_short_is_resumed_without_its_last_line(tmp_path):
    """A journal written by Optuna, its last line cut (a tune killed while it was appended):
    the line is dropped, said, and the study loads with the trials before it."""
    import optuna
    import optuna.storages.journal

    from coop_drake.app.sweeps.spec import load_spec
    from coop_drake.app.sweeps.tune import STUDY_FILE, open_study

    (tmp_path / "spec.yaml").write_text(tune())
    loaded = load_spec(tmp_path / "spec.yaml")
    journal = tmp_path / STUDY_FILE
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(journal)))
    study = optuna.create_study(study_name=loaded.name, storage=storage)
    for value in (1.0, 2.0):
        study.tell(study.ask(), value)
    data = journal.read_bytes()
    journal.write_bytes(data[:-20])
    study, notice = open_study(loaded, tmp_path)
    assert notice is not None and "its last line was cut short" in notice and str(journal) in notice
    for line in journal.read_text().splitlines():  # every line whole (the cut one dropped)
        json.loads(line)
    trials = study.get_trials(deepcopy=False)
    assert [t.value for t in trials] == [1.0, None]  # the second one's end was in the cut line:
    assert trials[1].state == optuna.trial.TrialState.FAIL  # left running, then marked failed


# --- real sweeps and tunes (slow): library warnings, signals ---------------------------------------------------------

def _damage_a_row_and_the_table(out: Path) -> None:
    _truncate("results.parquet")(out)
    sorted((out / "trials").glob("*/row.json"))[0].write_bytes(b"{not json")


REAL = [
    Case("results-rebuilt-and-a-damaged-trial-run-again", SWEEP + ("--workers", "1"), 0,
         r"results\.parquet is not a readable parquet table .*: rebuilt from the 1 trial recorded in",
         files={"done": with_recorded(_damage_a_row_and_the_table)},
         seconds=150, subprocess=True, slow=True, after=_table_complete),
    Case("sweep-with-the-dashboard-port-taken", SWEEP + ("--workers", "1"), 0, r"2 trials recorded \(2 completed\)",
         files={"spec.yaml": TINY}, seconds=150, subprocess=True, slow=True, after=_spec_copy_is(TINY)),
    Case("tune-prints-no-optuna-warning", TUNE_ARGS + ("--workers", "1"), 0, r"best scenario: .*best_scenario\.yaml",
         files={"spec.yaml": tune(extra="  constraints: {below: {max_internal_force_error_N: 1000000.0}}\n")},
         seconds=150, subprocess=True, slow=True),
]


@pytest.fixture
def dashboard_port_taken():
    """Port 8787 (Dask's default dashboard port) held by another listener, if it is free."""
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", 8787))
            s.listen()
        except OSError:
            pass  # taken already: by someone else
        yield


@pytest.mark.slow
@pytest.mark.parametrize("case", [c.param() for c in REAL])
def test_real_runs_print_no_library_warning(case, tmp_path, dashboard_port_taken):
    outcome = replay(case, tmp_path)
    assert "Warning" not in outcome.stderr, outcome.stderr


#: Six trials, one worker: a signal sent after the first is recorded finds trials still to run.
SIX = spec("  controller.gamma: [1.0, 1.5, 2.0, 2.5, 3.0, 3.5]\n", "timeout_s: 120\n").replace("0.05", "0.3")


def _table_keys(out: Path) -> list[str]:
    import pandas as pd

    return sorted(pd.read_parquet(out / "results.parquet")["key"])


def _row_keys(out: Path) -> list[str]:
    return sorted(json.loads(p.read_text())["key"] for p in (out / "trials").glob("*/row.json"))


def _signalled_once_a_trial_is_recorded(argv, out: Path, signum: int, group: bool):
    """Starts ``coop-drake ARGV`` in its own process group and, once a trial folder holds its
    row, sends it ``signum`` (to the group, or to the command alone); returns
    ``(proc, stdout, stderr)`` once it and its children have ended (they hold stderr open)."""
    proc = subprocess.Popen(CLI + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 300
    try:
        while not ((out / "trials").is_dir() and _row_keys(out)):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no trial recorded in 300 s"
            time.sleep(0.05)
        os.killpg(proc.pid, signum) if group else os.kill(proc.pid, signum)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    return proc, stdout, stderr


@pytest.mark.slow
@pytest.mark.parametrize("signum, group", [(signal.SIGINT, True), (signal.SIGTERM, False), (signal.SIGKILL, False),
                                           (signal.SIGKILL, True)],
                         ids=["sigint-to-the-group", "sigterm-to-the-command", "sigkill-of-the-command-alone",
                              "sigkill-of-the-group"])
def test_a_signalled_sweep_keeps_every_finished_trial(tmp_path, signum, group):
    """A real sweep in its own process group, signalled once its first trial is recorded:
    one line (128 + signal) and no traceback or warning from it or its children; every
    trial recorded in a trial folder is in the table (at once, or when the same command
    resumes, which runs only the others)."""
    (tmp_path / "spec.yaml").write_text(SIX)
    out = tmp_path / "out"
    argv = [_arg.replace("{dir}", str(tmp_path)) for _arg in SWEEP + ("--workers", "1")]
    proc, stdout, stderr = _signalled_once_a_trial_is_recorded(argv, out, signum, group)
    bad = FORBIDDEN.search(stderr) or FORBIDDEN.search(stdout)
    assert bad is None, stderr
    if signum == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == 128 + signum, stderr
        assert last_line(stderr) == f"coop-drake sweep: interrupted ({signal.Signals(signum).name})", stderr
        assert _table_keys(out) == _row_keys(out)  # at once: the table holds every recorded trial
    recorded = _row_keys(out)
    assert 1 <= len(recorded) < 6
    kept = {k: (out / "trials" / k[:16] / "row.json").read_bytes() for k in recorded}
    run = subprocess.run(CLI + argv, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert FORBIDDEN.search(run.stderr) is None, run.stderr
    assert f"6 trials, {len(recorded)} already recorded" in run.stdout, run.stdout
    assert len(_table_keys(out)) == 6 and _table_keys(out) == _row_keys(out)
    assert {k: (out / "trials" / k[:16] / "row.json").read_bytes() for k in recorded} == kept  # not run again


@pytest.mark.slow
def test_an_interrupted_tune_keeps_every_finished_trial(tmp_path):
    """Ctrl-C (SIGINT to the process group) of a real tune once its first trial is recorded:
    one line, exit 130, no traceback or warning; the table holds every recorded trial, and
    the same command resumes the study up to --trials without running them again."""
    (tmp_path / "spec.yaml").write_text(tune().replace("0.05", "0.3"))
    out = tmp_path / "out"
    argv = [a.replace("{dir}", str(tmp_path)) for a in TUNE_ARGS[:-2] + ("--trials", "5", "--workers", "1")]
    proc, stdout, stderr = _signalled_once_a_trial_is_recorded(argv, out, signal.SIGINT, True)
    assert FORBIDDEN.search(stderr) is None and FORBIDDEN.search(stdout) is None, stderr
    assert proc.returncode == 130 and last_line(stderr) == "coop-drake tune: interrupted (SIGINT)", stderr
    recorded = _row_keys(out)
    assert 1 <= len(recorded) < 5 and _table_keys(out) == recorded
    kept = {k: (out / "trials" / k[:16] / "row.json").read_bytes() for k in recorded}
    run = subprocess.run(CLI + argv, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0 and FORBIDDEN.search(run.stderr) is None, run.stderr
    assert '"trials": 5' in run.stdout, run.stdout
    assert {k: (out / "trials" / k[:16] / "row.json").read_bytes() for k in recorded} == kept


@pytest.mark.parametrize("argv", [SWEEP, TUNE_ARGS], ids=["sweep", "tune"])
def test_a_folder_another_run_holds_is_refused(argv, tmp_path):
    """Another run holds the output folder's lock (taken here, as a running command does):
    exit 3 naming the folder, nothing of its files changed."""
    from coop_drake.app.output.files import prepare_output_folder

    case = Case(f"output-folder-in-use-{argv[0]}", argv, exit_codes.OUTPUT_ERROR,
                r"output folder .*out is in use by another coop-drake run \(process \d+\)",
                files={"spec.yaml": TINY if argv[0] == "sweep" else tune(), "out/results.csv": "trial,key\n"},
                unchanged=("out/results.csv",))
    (tmp_path / "out").mkdir()
    with prepare_output_folder(tmp_path / "out"):
        replay(case, tmp_path)
    assert not (tmp_path / "out" / "spec.yaml").exists()
