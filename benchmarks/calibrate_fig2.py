"""Calibrate the open task parameters against Figure 2 (the RL curve) only.

Runs the RL learner on the kinematic backend for each candidate environment and writes one row
per candidate: success in the block of 10 trials ending at trial 100/300/500/1000 (mean over
runs), the first trial block at which the mean passes 0.90, and the mean trial length. Every
candidate starts from the reference rig of the design notes (the model's geometry with an
on-axle hitch, 0.5 m/s, 0.1 s, 8 m, 1 m) and changes one thing; geometry variants apply to the
kinematic backend only. The chosen one (hitch 0.1 m behind the axle) is what
models/truck_trailer.xml now holds.

    python benchmarks/calibrate_fig2.py --runs 100 --trials 1000 --out results/calibration/fig2_calibration.csv
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from memetic_mj.experiments.driver import run_learner
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.learners import Config
from memetic_mj.rig.geometry import load_geometry
from memetic_mj.rig.kinematic import KinematicBackend
from memetic_mj.rng import RunRngs

# (name, task overrides, geometry overrides[, trace overrides])
CANDIDATES = [
    ("reference: on-axle, d=8 m, r=1 m", {}, {}),
    ("goal radius 1.5 m", {"goal_radius_m": 1.5}, {}),
    ("start distance 6 m", {"start_distance_m": 6.0}, {}),
    ("no rear overhang", {}, {"rear_overhang_m": 0.0}),
    ("trailer 2.0 m", {}, {"trailer_length_m": 2.0}),
    ("hitch 0.3 m behind axle", {}, {"hitch_offset_m": 0.3}),
    ("control period 0.05 s", {"control_period_s": 0.05}, {}),
    ("speed 0.25 m/s", {"speed_mps": 0.25}, {}),
    ("trailer 1.75 m", {}, {"trailer_length_m": 1.75}),
    ("hitch 0.1 m behind axle", {}, {"hitch_offset_m": 0.1}),
    ("control period 0.075 s", {"control_period_s": 0.075}, {}),
]


def evaluate(args):
    name, task_over, geom_over, trace_over, runs, trials, seed = args
    cfg = Config()
    trace = dataclasses.replace(cfg.rl, **trace_over).validate()
    task = dataclasses.replace(cfg.task, **task_over).validate()
    reference = dataclasses.replace(load_geometry(str(task.model_file)), hitch_offset_m=0.0)
    geom = dataclasses.replace(reference, **geom_over)
    spec = ExperimentSpec("rl", "kinematic", runs, trials, seed, dataclasses.replace(cfg, task=task, rl=trace))
    res = run_learner(spec, KinematicBackend(task, geom), RunRngs.from_seed(seed, runs))
    blocks = (res["outcome"] == 1).mean(0).reshape(-1, 10).mean(1)
    passed = np.flatnonzero(blocks >= 0.9)
    row = {"candidate": name, "task": task_over, "geometry": geom_over, "rl": trace_over, "runs": runs}
    for at in (100, 300, 500, 1000):
        if at <= trials:
            row[f"success_at_{at}"] = round(float(blocks[at // 10 - 1]), 4)
    row["first_trial_block_ge_0.90"] = int((passed[0] + 1) * 10) if passed.size else ""
    row["mean_length_steps"] = round(float(res["length"].mean()), 1)
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--trials", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1000, help="calibration seed (kept apart from the results' seed 0)")
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--out", default="results/calibration/fig2_calibration.csv")
    ap.add_argument("--only", default="", help="run only candidates whose name contains this text")
    a = ap.parse_args()
    jobs = [(c[0], c[1], c[2], c[3] if len(c) > 3 else {}, a.runs, a.trials, a.seed) for c in CANDIDATES if a.only in c[0]]
    with ProcessPoolExecutor(a.workers) as ex:
        rows = list(ex.map(evaluate, jobs))
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    tmp = a.out + ".tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, a.out)
    for r in rows:
        print(r, file=sys.stdout)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
