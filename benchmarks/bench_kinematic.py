"""Throughput of the kinematic trials engine: robot-control-steps per second at N = 5,000.

One "robot-control-step" is one decision of one rig (observe, discretize, trace update, table
lookup, one control period of the kinematic model). ``memetic-mj bench`` reports the same figure
beside the others; this script measures only it. Not a test: timings depend on the machine.

    python benchmarks/bench_kinematic.py [--n 5000] [--repeats 3]
"""

from __future__ import annotations

import argparse

from memetic_mj.learners import Config
from memetic_mj.tools.bench import kinematic_steps_per_s


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=5000, help="rigs stepped together (default 5000 = 100 runs x 50)")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    rate = kinematic_steps_per_s(Config().validate(), a.n, a.repeats)
    print(f"kinematic engine, N={a.n}: best of {a.repeats}: {rate:,.0f} robot-control-steps/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
