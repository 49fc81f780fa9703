"""Prints one JSON object: sweep throughput (trials per minute) with 1 and 2 local Dask
workers for the same sweep, their ratio, and the per-trial overhead beyond the simulation
(coop_drake.app.sweeps.bench). Needs the extra coop_drake[sweep].

Usage: python benchmarks/bench_sweep.py [--trials 16] [--duration 3.0] [--workers 1 2] [--rounds 3]
"""

import argparse
import json

from coop_drake.app.sweeps.bench import sweep_throughput

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=16)
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--rounds", type=int, default=3, help="alternations of the worker counts (best of each)")
    args = parser.parse_args()
    print(json.dumps(sweep_throughput(args.trials, args.duration, tuple(args.workers), args.rounds), indent=1))
