"""Throughput of the kinematic trials engine: robot-control-steps per second at N = 5,000.

One "robot-control-step" is one decision of one rig (observe, discretize, trace update, table
lookup, one control period of the kinematic model). Prints a line per measurement; the README
quotes them. Not a test: timings depend on the machine.

    python benchmarks/bench_kinematic.py [--n 5000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from memetic_mj.config import Config
from memetic_mj.geometry import load_geometry
from memetic_mj.kinematic import KinematicBackend
from memetic_mj.rl import random_tables
from memetic_mj.task import sample_start
from memetic_mj.trials import run_trials


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=5000, help="rigs stepped together (default 5000 = 100 runs x 50)")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    cfg = Config().validate()
    backend = KinematicBackend(cfg.task, load_geometry(str(cfg.task.model_file)))
    rng = np.random.default_rng(0)
    best = 0.0
    for rep in range(a.repeats):
        tables = random_tables(rng, (a.n, cfg.task.n_states))
        g, h = sample_start(rng, (a.n,), cfg.task)
        t0 = time.perf_counter()
        res = run_trials(backend, tables, g, h, cfg.task, cfg.rl)
        dt = time.perf_counter() - t0
        steps = int(res.length.sum())
        rate = steps / dt
        best = max(best, rate)
        print(
            f"repeat {rep}: N={a.n} trials, {steps} robot-control-steps in {dt:.3f} s = {rate:,.0f} steps/s "
            f"(longest trial {res.length.max()} steps)"
        )
    print(f"kinematic engine, N={a.n}: best {best:,.0f} robot-control-steps/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
