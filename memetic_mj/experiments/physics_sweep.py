"""Physics cost vs fidelity: a sweep of timesteps and rig settings (``validate --sweep``).

Each variant is the rig's MJCF with a few settings changed (through ``mujoco.MjSpec``, written
to a scratch folder); every other setting, the geometry and the task stay as they are. For each:

* fidelity: :func:`memetic_mj.experiments.validation.fidelity` at the validation's minimum sizes
  (200 closed-loop states, 1 s horizon; 10 tables x 500 shared start states), seed 0;
* cost: microseconds of one rig's control step in the streaming engine's closed loop on one
  thread (200 rigs streaming random tables for 300 control steps, best of 3), and the speed-up
  over the rig's committed settings measured in the same sweep.

A variant *passes* when hitch and goal RMS <= 1.0 deg, trailer-rear error <= 0.02 of the path,
the success-rate difference <= 3 pp mean and 6 pp max, and none of its 5,000 MuJoCo trials of
the success test diverged.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from memetic_mj.analysis.plotting import one_at_a_time, pyplot, save_figure
from memetic_mj.results_io import write_csv

BOUNDS = {
    "hitch_rms_deg": 1.0,
    "goal_rms_deg": 1.0,
    "rear_err_rel": 0.02,
    "diff_pp_mean": 3.0,
    "diff_pp_max": 6.0,
    "diverged": 0,
}

# name: settings (timestep s; spin_armature of every wheel's spin joint; steer_kp and steer_kv,
# the steering servos' stiffness (400 unless named) and damping; drive_kv and drive_forcerange of the rear wheels' velocity
# servos; optionally noslip iterations; a wheel group's own spin armature, e.g. front_spin_armature). The first is the
# first wave's rig, RIG_12P5 the second's, RIG_25 the third's (committed; the candidate benchmarks/rig_candidates.py found).
_FIRST = {"timestep": 0.005, "spin_armature": 0.001, "steer_kv": 8.0, "drive_kv": 30.0, "drive_forcerange": True}
RIG_12P5 = "12.5 ms, wheel armature 0.3, steering kp 100 kv 1.5"  # models/rig_12p5ms/
RIG_25 = "25 ms, steering kv 2.6, drive kv 60, wheel armature 0.45 (front 0.1)"  # models/truck_trailer.xml
CHOSEN = RIG_25  # the committed rig
_SOFT = {"spin_armature": 0.3, "steer_kp": 100.0, "steer_kv": 1.5}
_25MS = {"timestep": 0.025, "drive_kv": 60.0, "spin_armature": 0.45, "front_spin_armature": 0.1}
SWEEP: dict[str, dict] = {
    "5 ms (first wave)": _FIRST,
    "10 ms": _FIRST | {"timestep": 0.01},
    "20 ms": _FIRST | {"timestep": 0.02},
    "10 ms, drive without forcerange": _FIRST | {"timestep": 0.01, "drive_forcerange": False},
    "10 ms, noslip 5": _FIRST | {"timestep": 0.01, "noslip": 5},
    "10 ms, drive kv 3": _FIRST | {"timestep": 0.01, "drive_kv": 3.0, "drive_forcerange": False},
    "10 ms, steering kv 3": _FIRST | {"timestep": 0.01, "steer_kv": 3.0},
    "10 ms, wheel armature 0.3": _FIRST | {"timestep": 0.01, "spin_armature": 0.3},
    "10 ms, wheel armature 0.3, steering kv 3": _FIRST | {"timestep": 0.01, "spin_armature": 0.3, "steer_kv": 3.0},
    "12.5 ms, wheel armature 0.3, steering kv 3": _FIRST | {"timestep": 0.0125, "spin_armature": 0.3, "steer_kv": 3.0},
    "10 ms, wheel armature 0.3, steering kp 100 kv 1.5": _FIRST | _SOFT | {"timestep": 0.01},
    RIG_12P5: _FIRST | _SOFT | {"timestep": 0.0125},
    "20 ms, wheel armature 0.3, steering kp 100 kv 1.5": _FIRST | _SOFT | {"timestep": 0.02},
    "25 ms, wheel armature 0.3, steering kp 100 kv 1.5": _FIRST | _SOFT | {"timestep": 0.025},
    "25 ms, steering kv 2.2, drive kv 60, wheel armature 0.45 (front 0.1)": _FIRST | _SOFT | _25MS | {"steer_kv": 2.2},
    RIG_25: _FIRST | _SOFT | _25MS | {"steer_kv": 2.6},
    "5 ms, wheel armature 0.3, steering kv 3": _FIRST | {"spin_armature": 0.3, "steer_kv": 3.0},
}


def variant_xml(model_file: Path, over: dict) -> str:
    """The MJCF of the rig with the overrides applied (see :data:`SWEEP`)."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(model_file))
    spec.option.timestep = over["timestep"]
    spec.option.noslip_iterations = over.get("noslip", 0)
    if "cone" in over:
        spec.option.cone = over["cone"]
    for key in ("iterations", "ls_iterations", "tolerance", "ls_tolerance"):  # the constraint solver
        if key in over:
            setattr(spec.option, key, over[key])
    if "solver" in over:
        spec.option.solver = over["solver"]
    if "jacobian" in over:
        spec.option.jacobian = over["jacobian"]
    for j in spec.joints:
        if j.name.endswith("_spin"):  # one wheel group's own armature ("front_spin_armature") over all wheels'
            group = j.name.split("_")[0]
            j.armature = over.get(f"{group}_spin_armature", over["spin_armature"])
        if j.name.endswith("_steer") and "steer_armature" in over:
            j.armature = over["steer_armature"]
    for a in spec.actuators:
        if a.name.startswith("steer"):
            a.gainprm[0], a.biasprm[1] = over.get("steer_kp", 400.0), -over.get("steer_kp", 400.0)
            a.biasprm[2] = -over["steer_kv"]
        if a.name.startswith("drive"):
            a.gainprm[0], a.biasprm[2] = over["drive_kv"], -over["drive_kv"]
            a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE if over["drive_forcerange"] else mujoco.mjtLimited.mjLIMITED_FALSE
    return spec.to_xml()


def cost_us_per_step(task, rigs: int = 200, control_steps: int = 300, repeats: int = 3) -> float:
    """Microseconds per rig per control step of the closed loop on one thread (best of ``repeats``)."""
    from memetic_mj.engine.random_client import RandomTableStream
    from memetic_mj.engine.trials import Engine
    from memetic_mj.rig.mujoco_backend import MujocoBackend

    mj = MujocoBackend(task, threads=1)
    best = np.inf
    for r in range(repeats):
        eng = Engine(mj, task, rigs)
        t0 = time.perf_counter()
        stats = eng.run([RandomTableStream(_cfg_with(task), rigs, np.random.default_rng(r))], max_control_steps=control_steps)
        best = min(best, (time.perf_counter() - t0) / stats.rig_steps * 1e6)
    return float(best)


def _cfg_with(task):
    from memetic_mj.learners import Config

    return dataclasses.replace(Config(), task=task)


def fidelity_row(f: dict) -> dict:
    """The bounded numbers of :func:`memetic_mj.experiments.validation.fidelity`'s result ``f``, as a
    row of the sweep (rounded as the CSVs keep them; :data:`BOUNDS`' keys)."""
    return {
        "hitch_rms_deg": round(f["horizon_hitch_rms_deg"], 3),
        "goal_rms_deg": round(f["horizon_goal_rms_deg"], 3),
        "rear_err_rel": round(f["horizon_rear_err_rel"], 4),
        "diff_pp_mean": round(f["success_rate_diff_pp_mean"], 2),
        "diff_pp_max": round(f["success_rate_diff_pp_max"], 2),
        "diverged": f["diverged_trials_mujoco"],
    }


def passes(row: dict) -> bool:
    return all(row[k] <= v for k, v in BOUNDS.items())


def run_sweep(cfg, fidelity, variants: dict | None = None, progress=print) -> list[dict]:
    """Fidelity and cost of every variant; rows in :data:`SWEEP` order. ``fidelity(cfg)`` gives
    the validation's numbers of a config (:func:`memetic_mj.experiments.validation.fidelity` at the
    minimum sizes)."""
    variants = variants or SWEEP
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (name, over) in enumerate(variants.items()):
            path = Path(tmp) / f"variant_{i}" / Path(cfg.task.model_file).name
            path.parent.mkdir()
            path.write_text(variant_xml(cfg.task.model_file, over))
            task = dataclasses.replace(cfg.task, model_path=str(path))
            progress(f"physics sweep {i + 1}/{len(variants)}: {name}")
            f = fidelity(dataclasses.replace(cfg, task=task))
            row = {
                "variant": name,
                "timestep_ms": round(1000 * over["timestep"], 3),
                "substeps": int(round(cfg.task.control_period_s / over["timestep"])),
                "spin_armature": over["spin_armature"],
                "steer_kp": over.get("steer_kp", 400.0),
                "steer_kv": over["steer_kv"],
                "drive_kv": over["drive_kv"],
                "drive_forcerange": over["drive_forcerange"],
                "noslip_iterations": over.get("noslip", 0),
                "cost_us_per_step": round(cost_us_per_step(task), 1),
            } | fidelity_row(f)
            row["passes"] = passes(row)
            rows.append(row)
    base = rows[0]["cost_us_per_step"]
    for row in rows:
        row["speedup"] = round(base / row["cost_us_per_step"], 2)
    return rows


@one_at_a_time
def plot_frontier(path: Path, rows: list[dict]) -> None:
    """Cost per control step against each fidelity metric, with its bound; passing variants filled."""
    plt = pyplot()
    metrics = [
        ("hitch_rms_deg", "hitch RMS at 1 s (deg)"),
        ("goal_rms_deg", "goal angle RMS at 1 s (deg)"),
        ("rear_err_rel", "trailer-rear error / path"),
        ("diff_pp_max", "success difference, max (pp)"),
    ]
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.2), dpi=110)
    cost = np.array([r["cost_us_per_step"] for r in rows])
    ok = np.array([r["passes"] for r in rows])
    for ax, (key, label) in zip(axes, metrics, strict=True):
        v = np.array([r[key] for r in rows])
        ax.scatter(cost[~ok], v[~ok], facecolors="none", edgecolors="C3", label="fails a bound")
        ax.scatter(cost[ok], v[ok], color="C2", label="within every bound")
        for r, x, y in zip(rows, cost, v, strict=True):
            ax.annotate(r["variant"], (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points")
        ax.axhline(BOUNDS[key], color="black", linestyle=":", linewidth=0.8)
        ax.set_yscale("log")
        ax.set_xlabel("cost (µs per rig per control step, 1 thread)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("MuJoCo rig vs the kinematic model: cost and fidelity of each physics variant (dotted: the bound)")
    save_figure(fig, path)


def write_sweep(out: Path, rows: list[dict]) -> None:
    write_csv(out / "physics_sweep.csv", rows)
    plot_frontier(out / "physics_frontier.png", rows)
