"""``coop-drake bench --lcm``: a loopback run of ``hardware-sim`` and ``control`` as two
processes on this machine, and the control loop's timing (latency p50/p99/max, loop
period, missed cycles) as the control process reports it."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from coop_drake.config.model_files import DEFAULT_SCENARIO

#: The goal of the issue: a 1 kHz FCI loop leaves ≤ 300 µs from status to command.
LATENCY_GOAL_P99_US = 300.0
#: Control time of a loopback run (s), unless told otherwise (and the least the benchmark runs).
LOOPBACK_DURATION = 3.0


def lcm_loopback_benchmark(scenario: str = DEFAULT_SCENARIO, duration: float = LOOPBACK_DURATION,
                           port: int | None = None, realtime_priority: int = 0, busy_wait: bool = False) -> dict:
    """Runs the two processes for ``duration`` s of control time on loopback LCM (a port of
    its own; the control with ``--realtime-priority``) and returns the control's timing
    report, the hardware's summary line (real-time factor, late steps) and whether the p99
    latency meets the goal."""
    port = port or 7600 + os.getpid() % 400
    url, prefix = f"udpm://239.255.76.67:{port}?ttl=0", f"BENCH{os.getpid()}_"
    cli = [sys.executable, "-m", "coop_drake.app.cli"]
    common = [scenario, "--lcm-url", url, "--channel-prefix", prefix]
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "control"
        hw = subprocess.Popen([*cli, "hardware-sim", *common], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, start_new_session=True)
        try:
            ctl = subprocess.run([*cli, "control", *common, "--duration", str(duration), "--output", str(out),
                                  "--realtime-priority", str(realtime_priority),
                                  *(["--busy-wait"] if busy_wait else [])],
                                 capture_output=True, text=True, timeout=600 + 60 * duration)
        finally:
            time.sleep(0.1)
            os.killpg(hw.pid, signal.SIGINT)
            hw_out, _ = hw.communicate(timeout=120)
        timing_file = out / "timing.json"
        if not timing_file.is_file():
            return {"scenario": scenario, "error": f"control exited {ctl.returncode}: {ctl.stderr.strip()[-500:]}"}
        report = json.loads(timing_file.read_text())
    summary = [line for line in hw_out.splitlines() if line.startswith("coop-drake hardware-sim:")]
    rtf = re.search(r"real-time factor ([0-9.]+)", summary[-1]) if summary else None
    p99 = report.get("latency_us", {}).get("p99")
    return {
        "scenario": scenario,
        "control_exit": ctl.returncode,
        "control": report,
        "hardware_summary": summary[-1] if summary else None,
        "hardware_real_time_factor": float(rtf.group(1)) if rtf else None,
        "latency_goal_p99_us": LATENCY_GOAL_P99_US,
        "latency_goal_met": p99 is not None and p99 <= LATENCY_GOAL_P99_US,
    }


def lcm_loopback_benchmarks(duration: float = LOOPBACK_DURATION) -> dict:
    """:func:`lcm_loopback_benchmark` side by side: the control loop blocking on LCM between
    cycles (``normal``), at SCHED_FIFO priority 50 (where the machine grants it), and polling
    without blocking (``busy_wait``: its core stays busy, so a cycle starts on a running,
    warm CPU instead of one woken from idle)."""
    return {"normal": lcm_loopback_benchmark(duration=duration),
            "sched_fifo_50": lcm_loopback_benchmark(duration=duration, realtime_priority=50),
            "busy_wait": lcm_loopback_benchmark(duration=duration, busy_wait=True)}
