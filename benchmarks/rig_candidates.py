"""A cheaper rig, checked against every bound of ``validate`` (issue: physics per control step
>= 1.5x cheaper than the 12.5 ms rig). Writes ``results/validation/rig_candidates.csv``.

For the 12.5 ms rig (committed when this was measured; ``models/rig_12p5ms/`` since the first
candidate replaced it) and each candidate of :data:`CANDIDATES` (settings over the 12.5 ms rig's,
as in :data:`memetic_mj.experiments.physics_sweep.SWEEP`):

* fidelity at the sweep's size (200 states; 10 tables x 500 starts) for seeds 0, 1 and 2, and at
  ``validate``'s own size (256 states; 12 tables x 600 starts), seed 0, the committed
  validation's;
* cost: microseconds of one rig's control step on one thread, in the engine's closed loop
  (:func:`memetic_mj.experiments.physics_sweep.cost_us_per_step`, best of 3) and open loop (``mj_step``
  on one ``MjData``, best of 3), and the speed-up over the 12.5 ms rig in the same run.

A row passes when every bound of :data:`memetic_mj.experiments.physics_sweep.BOUNDS` holds.

    python benchmarks/rig_candidates.py [--out results/validation/rig_candidates.csv] [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from memetic_mj.experiments.physics_sweep import RIG_12P5, SWEEP, cost_us_per_step, fidelity_row, passes, variant_xml
from memetic_mj.experiments.validation import ValidationConfig, fidelity
from memetic_mj.learners import Config
from memetic_mj.results_io import write_csv

COMMITTED = SWEEP[RIG_12P5]  # the baseline: the rig committed when the candidates were measured
# 25 ms: 4 physics steps per 0.1 s control step instead of 8. The steering servo's damping, the
# drive's gain and the wheels' spin armature retuned for the longer step (a screen of about 130
# settings by their 1 s horizon errors; the front wheels, which are not driven, spin up faster
# with a lighter armature, which keeps the steered tires from slipping).
CANDIDATES = {
    "25 ms, steering kv 2.6, drive kv 60, wheel armature 0.45 (front 0.1)": COMMITTED
    | {"timestep": 0.025, "steer_kv": 2.6, "drive_kv": 60.0, "spin_armature": 0.45, "front_spin_armature": 0.1},
    "25 ms, steering kv 2.2, drive kv 60, wheel armature 0.45 (front 0.1)": COMMITTED
    | {"timestep": 0.025, "steer_kv": 2.2, "drive_kv": 60.0, "spin_armature": 0.45, "front_spin_armature": 0.1},
    "20 ms, steering kv 1.8, drive kv 60": COMMITTED | {"timestep": 0.02, "steer_kv": 1.8, "drive_kv": 60.0},
}
SMALL = {"n_states": 200, "n_tables": 10, "n_starts": 500}


def open_loop_us(model_path: Path, control_period_s: float, steps: int = 3000, repeats: int = 3) -> float:
    """Microseconds of one control step of ``mj_step`` on one ``MjData`` (steering reversed
    every 7 control steps, rear wheels driven backwards), best of ``repeats``."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(model_path))
    d = mujoco.MjData(m)
    sub = int(round(control_period_s / m.opt.timestep))
    best = np.inf
    for _ in range(repeats):
        mujoco.mj_resetData(m, d)
        d.ctrl[2:] = -5.0
        t0 = time.perf_counter()
        for k in range(steps):
            d.ctrl[0] = d.ctrl[1] = 0.3 if (k // 7) % 2 else -0.3
            for _ in range(sub):
                mujoco.mj_step(m, d)
        best = min(best, (time.perf_counter() - t0) / steps * 1e6)
    return float(best)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("results/validation/rig_candidates.csv"))
    ap.add_argument("--quick", action="store_true", help="one seed at the sweep's size and no full-size check (a smoke run)")
    a = ap.parse_args()
    cfg = Config().validate()
    rigs = {f"{RIG_12P5} (committed)": COMMITTED} | CANDIDATES  # the label as the committed CSV has it
    sizes = [("sweep", s, SMALL) for s in ((0,) if a.quick else (0, 1, 2))]
    if not a.quick:
        sizes.append(("validate", 0, {}))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tasks, cost = {}, {}
        for i, (name, over) in enumerate(rigs.items()):  # every cost first, in one stretch of the run
            path = Path(tmp) / f"rig_{i}" / Path(cfg.task.model_file).name
            path.parent.mkdir()
            path.write_text(variant_xml(cfg.task.model_file, over))
            tasks[name] = dataclasses.replace(cfg.task, model_path=str(path))
            print(f"cost of rig {i + 1}/{len(rigs)}: {name}", file=sys.stderr, flush=True)
            cost[name] = cost_us_per_step(tasks[name]), open_loop_us(path, cfg.task.control_period_s)
        for i, (name, over) in enumerate(rigs.items()):
            task, (closed, opened) = tasks[name], cost[name]
            for size, seed, kw in sizes:
                print(f"rig {i + 1}/{len(rigs)}: {name}, {size} size, seed {seed}", file=sys.stderr, flush=True)
                f = fidelity(dataclasses.replace(cfg, task=task), ValidationConfig(seed=seed, **kw))
                row = {
                    "rig": name,
                    "timestep_ms": round(1000 * over["timestep"], 3),
                    "substeps": int(round(cfg.task.control_period_s / over["timestep"])),
                    "size": size,
                    "seed": seed,
                    **fidelity_row(f),
                    "closed_loop_us_per_step": round(closed, 1),
                    "open_loop_us_per_step": round(opened, 1),
                }
                row["passes"] = passes(row)
                rows.append(row)
    base = rows[0]
    for row in rows:
        row["speedup_closed"] = round(base["closed_loop_us_per_step"] / row["closed_loop_us_per_step"], 2)
        row["speedup_open"] = round(base["open_loop_us_per_step"] / row["open_loop_us_per_step"], 2)
    write_csv(a.out, rows)
    for row in rows:
        print(f"{row['rig'][:60]:60s} {row['size']:8s} seed {row['seed']} passes {row['passes']!s:5s} x{row['speedup_closed']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
