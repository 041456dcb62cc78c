"""Why the rig's fidelity breaks as the timestep grows: speed and side slip of each physics variant.

For each variant of ``validate --sweep`` (``memetic_mj.experiments.physics_sweep.SWEEP``), 300 rigs start
at random task start states and take 40 random left/right commands. Per control step it measures
the truck's rear-axle speed (the kinematic model's is exactly the task speed) and the side slip of
the rear axle and of the trailer axle: displacement across the body's heading, as a share of the
path (the kinematic model's is 0). The first 5 steps are left out.

    python benchmarks/physics_slip.py [--variants "10 ms" "10 ms, wheel armature 0.3"] [--csv F]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

from memetic_mj.experiments.physics_sweep import SWEEP, variant_xml
from memetic_mj.learners import Config
from memetic_mj.results_io import write_csv
from memetic_mj.rig.mujoco_backend import MujocoBackend
from memetic_mj.rig.task import sample_start, start_pose, steer_command


def slip(task, n: int = 300, steps: int = 40, seed: int = 0) -> dict:
    be = MujocoBackend(task, threads=1)
    be.allocate(n)
    ids, rng = np.arange(n), np.random.default_rng(seed)
    g, h = sample_start(rng, (n,), task)
    be.reset(ids, start_pose(g, h, be.geom, task))
    back = be.geom.rear_overhang_m

    def across(d, heading):
        return np.abs(-d[:, 0] * np.sin(heading) + d[:, 1] * np.cos(heading))

    import mujoco

    m = be.model
    knuckles = [
        int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]) for j in ("front_left_steer", "front_right_steer")
    ]
    truck, trailer, speed, lag = [], [], [], []
    for _ in range(steps):
        a0 = be.rear_axle_xy(ids).copy()
        r0, y0, y1 = (x.copy() for x in be.observe(ids))
        t0 = r0 + back * np.stack([np.cos(y1), np.sin(y1)], axis=1)
        be.step(ids, steer_command(rng.integers(0, 2, n), task))
        a1 = be.rear_axle_xy(ids)
        r1, z0, z1 = be.observe(ids)
        t1 = r1 + back * np.stack([np.cos(z1), np.sin(z1)], axis=1)
        truck.append(across(a1 - a0, (y0 + z0) / 2))
        trailer.append(across(t1 - t0, (y1 + z1) / 2))
        speed.append(np.hypot(*(a1 - a0).T) / task.control_period_s)
        lag.append(be.qpos(ids)[:, knuckles] - np.array(be._ctrl[ids])[:, list(be.layout.ctrl[:2])])
    path = task.speed_mps * task.control_period_s
    truck, trailer, speed, lag = (np.array(x)[5:] for x in (truck, trailer, speed, lag))
    return {
        "speed_mps_mean": round(float(speed.mean()), 4),
        "speed_mps_sd": round(float(speed.std()), 4),
        "truck_side_slip_per_path": round(float(truck.mean() / path), 4),
        "trailer_side_slip_per_path": round(float(trailer.mean() / path), 4),
        "steer_err_rms_deg": round(float(np.degrees(np.sqrt((lag**2).mean()))), 3),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", nargs="*", default=list(SWEEP), help="names from SWEEP (default: all)")
    ap.add_argument("--csv", help="also write the rows to this CSV")
    a = ap.parse_args(argv)
    unknown = [v for v in a.variants if v not in SWEEP]
    if unknown:
        print(f"physics_slip: unknown variant(s) {unknown}; choose from {list(SWEEP)}", file=sys.stderr)
        return 2
    cfg, rows = Config(), []
    with tempfile.TemporaryDirectory() as tmp:
        for i, name in enumerate(a.variants):
            path = Path(tmp) / f"v{i}.xml"
            path.write_text(variant_xml(cfg.task.model_file, SWEEP[name]))
            row = {"variant": name} | slip(dataclasses.replace(cfg.task, model_path=str(path)))
            print(", ".join(f"{k} {v}" for k, v in row.items()), flush=True)
            rows.append(row)
    if a.csv:
        write_csv(Path(a.csv), rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
