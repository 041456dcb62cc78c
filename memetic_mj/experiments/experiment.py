"""Experiments: R independent, seeded runs of one learner on one backend, and their outputs.

Outputs in the experiment folder (each written atomically; ``config.json`` last):

* ``config.json`` - everything resolved: learner, backend, runs, trials, seed, the learner's
  config sections, the geometry read from the model, the package version and the command line;
* ``curve.csv`` - the learning curve with 95% intervals over runs;
* ``curve_time.csv`` - the learning curve on the fleet clock: success of the trials that end in
  each window of simulated time (:mod:`memetic_mj.analysis.fleet`);
* ``runs.npz`` - per-run raw outcomes (``outcome`` codes, ``length`` in control steps) and each
  trial's ``start_s``/``end_s`` on the fleet clock (simulated seconds), shaped (runs, steps,
  population, trials per evaluation) for every learner;
* ``policies.npz`` - the learned ``tables`` (runs, population, states) and each run's ``best``
  (runs, states), with the learner's extras (scores, fitness, action values);
* ``curve.png`` - the plot; ``policy.png`` - run 0's best table, the share of runs choosing left
  and the visits of each of the 64 cells.

A rerun on a finished folder writes nothing, except a derived file (curve, plots) that is
missing, which is made again from the saved arrays. A folder saved before the fleet clock
existed (no ``start_s`` in runs.npz) is brought up to date the same way: the times follow from
the saved lengths and the schedule, so nothing is trained again.
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from memetic_mj.analysis.curves import curve, per_step_success
from memetic_mj.analysis.fleet import TIME_FIELDS, fleet_steps, time_curve
from memetic_mj.analysis.loaded import Loaded
from memetic_mj.analysis.plotting import plot_curves, series_from_rows
from memetic_mj.analysis.policy_plot import plot_encoded_policy, plot_policy
from memetic_mj.config import ConfigError, TaskConfig
from memetic_mj.experiments.context import RunContext
from memetic_mj.experiments.execution import Checkpoints, busy_seconds, execute, executor_for, preflight
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.readers import experiment_config, read_policies_npz, read_runs_npz
from memetic_mj.resources import check_fits
from memetic_mj.results_io import check_out_dir, check_output_dir, load_json, same_experiment, write_csv, write_json, write_npz
from memetic_mj.rig.geometry import model_fingerprint
from memetic_mj.tracking import TrackedBar, experiment_tags, open_run, params_of

POLICY_LAYOUT = (
    "state = hitch_bin * n_bins + goal_bin, bins of equal width over (-90, 90) deg; action 0 = steer left "
    "(+steer_deg), 1 = steer right. tables[run, individual, state] is each run's final population (one "
    "individual for rl and sarsa), best[run, state] each run's best individual"
)
RAW = ("outcome", "length", "start_s", "end_s")


def recorded_command(argv: list[str] | None = None) -> list[str]:
    """The command line as config.json records it: without ``--track``, which never changes a
    result (so a tracked run's files are byte-identical to an untracked one's)."""
    argv = list(sys.argv if argv is None else argv)
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg == "--track":
            skip = True
        elif not arg.startswith("--track="):
            out.append(arg)
    return out


def with_fleet_clock(spec: ExperimentSpec, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``arrays`` with every trial's ``start_s``/``end_s`` on the fleet clock (from the lengths and
    the spec's schedule) and ``end_step`` (the end in control steps, not saved); computed once:
    arrays that already carry them are returned as they are."""
    if "end_step" in arrays:
        return arrays
    start, end = fleet_steps(arrays["length"], spec.schedule)
    dt = spec.config.task.control_period_s
    return arrays | {"start_s": start * dt, "end_s": end * dt, "end_step": end}


def curve_rows(spec: ExperimentSpec, arrays: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    # the learner's block of steps per point (RL: 10 trials, as in Figure 2; fewer if the budget
    # is smaller); a partial last block is left out of the curve, never out of runs.npz
    algo = spec.algo
    block = min(algo.curve_block, spec.steps)
    return curve(
        arrays["outcome"],
        arrays["length"],
        spec.trials_per_step,
        spec.population,
        block,
        algo.generational,
        end_s=with_fleet_clock(spec, arrays)["end_s"],
    )


def time_rows(spec: ExperimentSpec, arrays: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    return time_curve(arrays["outcome"], with_fleet_clock(spec, arrays)["end_step"], spec.config.task.control_period_s)


DERIVED = ("curve.csv", "curve_time.csv", "curve.png", "policy.png")


def write_derived(
    out: Path, spec: ExperimentSpec, arrays: dict[str, np.ndarray], only_missing: bool = False, rows: list | None = None
) -> list[str]:
    """The files computed from runs.npz and policies.npz: the curve (CSV and plot) and the
    policy picture (``rows``: the curve's, if already computed). Returns the names written."""
    todo = [f for f in DERIVED if not (only_missing and (out / f).is_file())]
    rows = curve_rows(spec, arrays) if rows is None else rows
    if "curve.csv" in todo:
        write_csv(out / "curve.csv", rows)
    if "curve_time.csv" in todo:
        write_csv(out / "curve_time.csv", time_rows(spec, arrays), TIME_FIELDS)
    if "curve.png" in todo:
        plot_curves(
            out / "curve.png",
            [series_from_rows(rows, "trials_per_robot", f"{spec.learner} ({spec.runs} runs)", "o")],
            xlabel="trials per robot",
            title=f"{spec.algo.title}, {spec.backend} backend (mean of {spec.runs} runs, 95% CI)",
        )
    if "policy.png" in todo and not spec.config.task.encoding.default:
        plot_encoded_policy(
            out / "policy.png",
            arrays["best"],
            spec.algo.saved_votes(spec.config.task, arrays),
            arrays.get("visits"),
            spec.config.task,
            f"{spec.algo.title}, {spec.backend} backend, {spec.runs} runs x {spec.trials} trials per robot",
        )
    elif "policy.png" in todo:
        plot_policy(
            out / "policy.png",
            arrays["best"],
            spec.algo.confidence(arrays),
            arrays.get("visits"),
            spec.config.task.n_bins,
            f"{spec.algo.title}, {spec.backend} backend, {spec.runs} runs x {spec.trials} trials per robot",
        )
    return todo


def save_experiment(
    out: Path, spec: ExperimentSpec, arrays: dict[str, np.ndarray], elapsed_s: float | None = None, queue_s: float | None = None
):
    """Write every output; ``config.json`` (status complete) last, once everything is in place."""
    meta = spec.meta() | {"command": recorded_command(), "elapsed_s": elapsed_s, "status": "complete"}
    if queue_s is not None:
        meta["queue_s"] = queue_s
    check_out_dir(out, meta)
    arrays = with_fleet_clock(spec, arrays)
    policies = {k: v for k, v in arrays.items() if k not in RAW and k != "end_step"}
    policies |= {
        "layout": np.array(POLICY_LAYOUT),
        "learner": np.array(spec.learner),
        "n_bins": np.array(spec.config.task.n_bins),
        "steer_deg": np.array(spec.config.task.steer_deg),
    }
    # the two archives are compressed in threads (zlib lets go of the GIL) while the curves and
    # figures are made: the same bytes, the serial end of an experiment about 1.7 s shorter
    with ThreadPoolExecutor(2) as pool:
        npz = [pool.submit(write_npz, out / "runs.npz", **{k: arrays[k] for k in RAW})]
        npz.append(pool.submit(write_npz, out / "policies.npz", **policies))
        rows = curve_rows(spec, arrays)
        write_derived(out, spec, arrays, rows=rows)
        for f in npz:
            f.result()  # a failed write raises here, before config.json marks the folder complete
    write_json(out / "config.json", meta)
    return rows


def is_complete(out: Path, meta: dict[str, Any]) -> bool:
    """``out`` holds this experiment's finished results."""
    cfg = out / "config.json"
    if not all((out / f).is_file() for f in ("config.json", "runs.npz", "policies.npz")):
        return False
    try:
        old = load_json(cfg)
    except ConfigError:
        return False
    return old.get("status") == "complete" and same_experiment(old, meta)


def _locates(saved: dict[str, Any]) -> bool:
    """Whether a saved config.json's model path still finds the model it ran on: the file is
    there and, for a MuJoCo experiment, holds the SHA-256 it recorded."""
    try:
        f = TaskConfig(model_path=saved["config"]["task"]["model_path"]).model_file
        return f.is_file() and ("model_sha256" not in saved or saved["model_sha256"] == model_fingerprint(f))
    except (KeyError, TypeError, OSError):
        return False


def relocate(out: Path, meta: dict[str, Any]) -> list[str]:
    """Point a finished experiment's config.json at where its model lies now, when the path it
    saved no longer finds that model (a rig file moved, or another rig took its name) and this
    run's model is the same one (:func:`memetic_mj.results_io.same_experiment`). Nothing else in
    the folder changes. Returns the names written."""
    saved = load_json(out / "config.json")
    was, now = saved["config"]["task"].get("model_path"), meta["config"]["task"]["model_path"]
    if was == now or _locates(saved):
        return []
    task = saved["config"]["task"] | {"model_path": now}
    write_json(out / "config.json", saved | {"config": saved["config"] | {"task": task}})
    return [f"config.json (its model moved from {was} to {now})"]


def upgrade(out: Path, spec: ExperimentSpec, arrays: dict[str, np.ndarray]) -> list[str]:
    """Bring a folder saved before the fleet clock up to date: runs.npz gains ``start_s`` and
    ``end_s`` (computed from its lengths) and curve.csv its ``fleet_time_s``; nothing is
    trained. Returns the names written (none for a folder that is up to date)."""
    if "start_s" in arrays:
        return []
    full = with_fleet_clock(spec, arrays)
    write_npz(out / "runs.npz", **{k: full[k] for k in RAW})
    write_csv(out / "curve.csv", curve_rows(spec, arrays))
    arrays.update({k: full[k] for k in ("start_s", "end_s")})
    return ["runs.npz", "curve.csv"]


def load_arrays(out: Path, meta: dict | None = None) -> dict[str, np.ndarray]:
    """The per-run arrays of a finished experiment folder, each file through its reader (with
    ``meta``, its config.json record, the run counts must match it)."""
    arrays = read_runs_npz(out / "runs.npz", meta)
    return arrays | {k: v for k, v in read_policies_npz(out / "policies.npz", meta).items() if v.ndim >= 2}


def check_memory(spec: ExperimentSpec, ex) -> None:
    """Refuse, before anything is written, an experiment that cannot fit in memory."""
    runner = executor_for(ex)
    need = spec.memory_bytes(runner.chunk_runs(spec.runs), runner.concurrent())
    check_fits(
        need, f"this experiment ({spec.runs} runs x {spec.trials_per_run} trials per run)", "use fewer runs or a smaller budget"
    )


def check_train(spec: ExperimentSpec, out: Path, ctx: RunContext) -> tuple[ExperimentSpec, dict]:
    """Everything :func:`train` refuses before it starts (the spec, the executor's preflight, the
    output folder, the memory), as (the pinned spec, its config.json record)."""
    spec = spec.validate().pinned()
    preflight(ctx.ex)
    check_output_dir(out)
    check_memory(spec, ctx.ex)
    meta = spec.meta()
    check_out_dir(out, meta)
    return spec, meta


def train(spec: ExperimentSpec, out: Path, ctx: RunContext | None = None) -> list[dict[str, Any]]:
    """Validate, refuse a conflicting output folder up front, run (resuming from finished chunks),
    and save. A folder that already holds this experiment's finished results is left as it is."""
    ctx = (ctx or RunContext()).validate()
    spec, meta = check_train(spec, out, ctx)
    run = open_run(ctx.track, out, out.name)
    if run is None:
        return _train(spec, out, ctx, meta, None)[0]
    try:
        run.start(params_of(meta), experiment_tags(spec))
        rows, arrays = _train(spec, out, ctx, meta, run)
        run.log_curve(rows, time_rows(spec, arrays))
        run.log_files([out / "curve.png", out / "policy.png"], "images")
    except BaseException:
        run.close("KILLED")  # Ctrl-C or a failure: the rerun continues this run
        raise
    run.close()
    return rows


def _train(spec: ExperimentSpec, out: Path, ctx: RunContext, meta: dict, run) -> tuple[list[dict[str, Any]], dict]:
    """The curve rows and the per-run arrays of ``out``'s experiment: loaded if it is complete,
    else trained (resuming from finished chunks) and saved."""
    if is_complete(out, meta):
        try:
            arrays = load_arrays(out, meta)
        except ConfigError as exc:  # truncated or corrupt: train again
            ctx.log(f"{exc}; training again")
        else:
            Checkpoints(out, meta).clear()  # left over from an interrupted save
            repaired = relocate(out, meta) + upgrade(out, spec, arrays) + write_derived(out, spec, arrays, only_missing=True)
            ctx.log(f"{out}: repaired {', '.join(repaired)}" if repaired else f"{out} already holds this experiment's results")
            return curve_rows(spec, arrays), arrays
    write_json(out / "config.json", meta | {"command": recorded_command(), "status": "running"})
    t0 = time.time()
    spans: list[tuple[float, float]] = []
    bar = ctx.bar(spec.runs * spec.trials_per_run, f"{spec.learner}/{spec.backend}")
    with bar if run is None else TrackedBar(bar, run) as bar:
        arrays = execute(spec, out, ctx.ex, meta, bar, ctx.log, ctx.pool, spans)
    # the training time is while a chunk of it ran; the rest of the wall time (waiting for a
    # worker of a pool shared with other experiments, loading checkpoints) is recorded apart
    trained = busy_seconds(spans)
    rows = save_experiment(out, spec, arrays, round(trained, 2), round(max(0.0, time.time() - t0 - trained), 2))
    Checkpoints(out, meta).clear()
    return rows, arrays


def load_experiment(folder, runs: int | None = None):
    """(config.json, :class:`Loaded`) of the experiment in ``folder``, cut to its first ``runs``
    runs."""
    folder = Path(folder)
    meta, cfg = experiment_config(folder / "config.json")
    z = read_runs_npz(folder / "runs.npz", meta)
    n = runs or meta["runs"]
    spec = ExperimentSpec(meta["learner"], meta["backend"], n, meta["trials"], meta["seed"], cfg)
    outcome, length = z["outcome"][:n], z["length"][:n]
    return meta, Loaded(spec, per_step_success(outcome), outcome, length)
