"""Prints one JSON object: controller evaluation time (1-4 arms, by stage), closed-loop vs
plant-only wall time, regressor vs Drake dynamics, evaluations per plant step.

Usage: python benchmarks/bench_controller.py [--duration 2.0] [--repeats 300] [--loop-repeats 3]
"""

import argparse
import json

from coop_drake.app.benchmark import run_benchmark

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--repeats", type=int, default=300)
    parser.add_argument("--loop-repeats", type=int, default=3)
    args = parser.parse_args()
    print(json.dumps(run_benchmark(duration=args.duration, repeats=args.repeats, loop_repeats=args.loop_repeats),
                     indent=1))
