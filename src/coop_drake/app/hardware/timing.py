"""The control loop's timing: loop period, status-to-command latency, missed cycles."""

from __future__ import annotations

from typing import Any

import numpy as np


class LoopTiming:
    """Records, per cycle, the status timestamp, the wall time the set's last message
    arrived and the wall time the last command was published.

    Latency: from the arrival (handler entry) of the message that completed a status set
    to the return of the last command's publish. Loop period: between consecutive set
    arrivals. Missed cycles: status periods without a cycle (timestamp gaps beyond 1.5
    periods, counted in periods).
    """

    #: The stages of a cycle between the arrival and the publish (``stages_us`` of the report).
    STAGES = ("wait for the loop", "message checks", "inputs and Euler step", "actuation", "bounds", "publish")

    def __init__(self, period: float):
        self.period = float(period)
        self.stamps: list = []
        self.arrivals: list = []
        self.published: list = []
        self.marks: list = []

    def record(self, stamp: int, arrival: float, published: float, marks=()) -> None:
        """One cycle: its status timestamp (µs), the set's arrival, the last publish's end and,
        optionally, the wall times at the ends of the stages before the publish."""
        self.stamps.append(stamp)
        self.arrivals.append(arrival)
        self.published.append(published)
        if marks:
            self.marks.append((arrival, *marks, published))

    def _latency_us(self) -> np.ndarray:
        return 1e6 * (np.array(self.published) - np.array(self.arrivals))

    def missed_cycles(self) -> int:
        if len(self.stamps) < 2:
            return 0
        gaps = np.diff(np.array(self.stamps, dtype=float)) * 1e-6 / self.period
        return int(np.sum(np.maximum(np.round(gaps) - 1, 0)))

    def report(self) -> dict:
        """``cycles``, ``missed_cycles``, ``status_period_ms``, ``loop_period_ms`` (mean, p50,
        p99, max of the arrival intervals), ``latency_us`` (p50, p99, max) and ``stages_us``
        (p50, p99 of each stage of :data:`STAGES`)."""
        lat = self._latency_us()
        out: dict[str, Any] = {"cycles": len(self.stamps), "missed_cycles": self.missed_cycles(),
                               "status_period_ms": 1e3 * self.period}
        if lat.size:
            out["latency_us"] = {"p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99)),
                                 "max": float(lat.max())}
        if self.marks:
            m = np.diff(np.array(self.marks), axis=1) * 1e6
            out["stages_us"] = {name: {"p50": float(np.percentile(m[:, j], 50)),
                                       "p99": float(np.percentile(m[:, j], 99))}
                                for j, name in enumerate(self.STAGES)}
        if len(self.arrivals) > 1:
            d = 1e3 * np.diff(np.array(self.arrivals))
            out["loop_period_ms"] = {"mean": float(d.mean()), "p50": float(np.percentile(d, 50)),
                                     "p99": float(np.percentile(d, 99)), "max": float(d.max())}
        return out

    def short(self) -> str:
        """One line for progress reports."""
        lat = self._latency_us()
        if not lat.size:
            return "no cycle yet"
        return f"latency p50 {np.percentile(lat, 50):.0f} µs, p99 {np.percentile(lat, 99):.0f} µs"

    def summary(self) -> str:
        """The report in words."""
        r = self.report()
        if "latency_us" not in r:
            return f"{r['cycles']} cycles"
        lat, per = r["latency_us"], r.get("loop_period_ms", {})
        period = (f"loop period {per['mean']:.3f} ms (p99 {per['p99']:.3f}, max {per['max']:.3f} ms)" if per else "")
        return (f"{r['cycles']} cycles, {r['missed_cycles']} missed; "
                f"status-to-command latency p50 {lat['p50']:.0f} µs, "
                f"p99 {lat['p99']:.0f} µs, max {lat['max']:.0f} µs; {period}")
