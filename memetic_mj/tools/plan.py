"""``memetic-mj plan``: what a ``reproduce`` study costs, and how long it takes on N cores.

The cost model, stated so it can be checked:

* **Work.** An experiment's work is its trials' simulated steps: for each run, each step
  (trial or generation) and each robot, the mean trial length there (control steps) times the
  substeps per decision (``control_period_s`` / the model's timestep; 1 on the kinematic
  backend). Mean lengths per step are read from a finished study of the same budgets
  (``--lengths-from``, default ``results/kinematic``: the backends' trials agree to a few percent,
  see ``validate``), averaged over its runs; past its budget the last 10 steps' mean is used, and
  an experiment it lacks is charged 150 control steps per trial.
* **Speed.** Physics steps per second on one core: the closed-loop figure of ``bench``
  (``mujoco_threads1.closed_loop``; kinematic: ``kinematic_robot_steps_per_s_N5000``) from
  ``--bench`` (default ``results/bench.json``), or ``--rate``.
* **Wall time on C cores.** Each run is one chunk on one core (``--executor ray --chunk-runs 1
  --threads 1``); chunks are placed largest first on the least loaded core (LPT), so the time is
  at least the longest run and at least the total work / C.
* **Overheads.** Where the bench file measured them (``executor_overheads.<backend>``: the
  processes executor's ``chunk_s`` on a warm worker, ``worker_start_s`` for a fresh one, and
  ``backend_build_s``, a chunk's building of its backend), each chunk costs ``chunk_s`` +
  ``backend_build_s`` more and each core that gets a chunk starts one worker first. The
  speed-up on C cores is one process's time for the whole work (no overheads) over that wall
  time, and the efficiency is the speed-up / C: the strong-scaling projection. A Ray cluster's
  scheduling and transfers add their own costs, which this does not measure.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from memetic_mj.config import ConfigError, TaskConfig
from memetic_mj.experiments.reproduce import experiment_specs
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.readers import read_bench_json, read_claims_json, read_experiment_config, read_runs_npz

DEFAULT_LENGTH = 150.0
"""Control steps charged per trial for an experiment with no reference (about the kinematic mean)."""
NOMINAL_SPEED = TaskConfig().speed_mps
"""The speed :data:`DEFAULT_LENGTH` and the lengths of a folder without a recorded speed are at."""


def substeps(spec: ExperimentSpec) -> int:
    """Physics steps per decision: control period / the model's timestep (1 for the kinematic backend)."""
    if spec.backend == "kinematic":
        return 1
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(spec.config.task.model_file))
    return max(1, int(round(spec.config.task.control_period_s / model.opt.timestep)))


def step_lengths(spec: ExperimentSpec, reference: Path | None) -> tuple[np.ndarray, str]:
    """(steps,) mean trial length (control steps) in each step of ``spec``, and where it came from.

    From ``reference`` (a finished experiment of the same name) if there is one; else, for a
    warm start, the last ten steps of its source (a warm run starts where its source ended); else
    :data:`DEFAULT_LENGTH`. A trial covers about the same ground whatever the speed, so lengths
    measured at another speed are scaled by that speed over the spec's."""
    speed = spec.config.task.speed_mps
    if reference is None or not (reference / "runs.npz").is_file():
        src = None if spec.init_from is None else Path(spec.init_from)
        if src is not None and (src / "runs.npz").is_file():
            per_step, note = _per_step(src, "--init-from", speed)
            return np.full(spec.steps, per_step[-10:].mean()), f"{src} (its end; warm start){note}"
        note = f" x {NOMINAL_SPEED:g}/{speed:g} m/s" if speed != NOMINAL_SPEED else ""
        return np.full(spec.steps, DEFAULT_LENGTH * NOMINAL_SPEED / speed), f"default {DEFAULT_LENGTH:g}{note}"
    per_step, note = _per_step(reference, "--lengths-from", speed)
    if len(per_step) >= spec.steps:
        return per_step[: spec.steps], f"{reference}{note}"
    tail = per_step[-10:].mean()
    return np.concatenate([per_step, np.full(spec.steps - len(per_step), tail)]), f"{reference} (extended){note}"


def _per_step(folder: Path, what: str, speed: float) -> tuple[np.ndarray, str]:
    """A finished experiment's mean trial length per step, scaled from the speed it ran at to
    ``speed``, and the note saying so (empty at the same speed)."""
    ln = read_runs_npz(folder / "runs.npz", what=what)["length"]
    at = _speed_of(folder)
    note = "" if at == speed else f" x {at:g}/{speed:g} m/s"
    return ln.reshape(ln.shape[0], ln.shape[1], -1).mean(axis=(0, 2)) * at / speed, note


def _speed_of(folder: Path) -> float:
    """The backing speed an experiment folder was trained at (its config.json)."""
    if not (folder / "config.json").is_file():
        return NOMINAL_SPEED
    cfg = read_experiment_config(folder / "config.json")
    try:
        return float(cfg["config"]["task"]["speed_mps"])
    except (KeyError, TypeError, ValueError):
        return NOMINAL_SPEED


def run_work(spec: ExperimentSpec, lengths: np.ndarray) -> float:
    """Simulated steps of one run: every robot's trials of every step, times the substeps."""
    return float(lengths.sum() * spec.population * spec.trials_per_step * substeps(spec))


def makespan(work: list[float], cores: int, per_chunk: float = 0.0, start: float = 0.0) -> float:
    """Time to finish chunks of ``work`` (in units of one core's time) on ``cores`` cores,
    largest first onto the least loaded core; each chunk costs ``per_chunk`` more, and each core
    that gets a chunk ``start`` once before its first."""
    if cores < 1:
        raise ValueError(f"cores must be positive, got {cores}")
    if not work:
        return 0.0
    load = np.full(min(cores, len(work)), float(start))
    for w in sorted(work, reverse=True):
        load[load.argmin()] += w + per_chunk
    return float(load.max())


def overheads_from_bench(path: Path, backend: str) -> dict | None:
    """The processes executor's measured ``chunk_s`` and ``worker_start_s`` on ``backend`` from
    a bench file, or None where it has none (an older bench)."""
    data = read_bench_json(path)
    o = data.get("executor_overheads", {})
    o = o.get(backend) if isinstance(o, dict) else None
    keys = ("chunk_s", "backend_build_s", "worker_start_s")
    if not isinstance(o, dict) or not set(keys) <= set(o):
        return None
    out = {k: float(o[k]) for k in keys} | {"from": str(path)}
    eff = _study_chunk(data).get("parallel_efficiency") if backend == "mujoco" else None
    return out | ({"parallel_efficiency": min(float(eff), 1.0)} if eff else {})


def _study_chunk(data: dict) -> dict:
    """The bench's ``mujoco_study_chunk`` (:func:`memetic_mj.tools.bench.study_chunk_rate`;
    its numbers checked by :func:`memetic_mj.readers.read_bench_json`), or {} where a bench file
    has none (an older bench)."""
    s = data.get("mujoco_study_chunk")
    return s if isinstance(s, dict) and {"one_process", "parallel_efficiency"} <= set(s) else {}


def rate_from_bench(path: Path, backend: str) -> float:
    """One core's speed on ``backend`` from a bench file: on MuJoCo a study chunk's physics
    steps/s in one process where the bench measured one, else its closed loop's."""
    data = read_bench_json(path)
    chunk = _study_chunk(data) if backend == "mujoco" else {}
    if chunk:
        return float(chunk["one_process"])
    try:
        return float(data["mujoco_threads1"]["closed_loop"] if backend == "mujoco" else data["kinematic_robot_steps_per_s_N5000"])
    except (KeyError, TypeError):
        raise ConfigError(f"{path} has no {backend} speed per core (run 'memetic-mj bench --json {path}')") from None


def plan(
    study,
    backend: str,
    runs: int,
    seed: int,
    cfg,
    budgets: dict[str, int] | None,
    only: list[str] | None,
    lengths_from: Path | None,
    rate: float,
    cores: list[int],
    runs_per_experiment: dict[str, int] | None = None,
    overheads: dict | None = None,
) -> dict:
    """The study's work per experiment and its projected wall time, speed-up and efficiency on
    each of ``cores`` (with ``overheads``' ``chunk_s`` and ``worker_start_s`` where given).
    ``runs_per_experiment`` (e.g. the extra runs a claims report's unresolved checks need)
    replaces ``runs`` for the experiments it names and leaves the others out."""
    specs = experiment_specs(study, backend, runs, seed, cfg, budgets)
    if only:
        specs = {k: v for k, v in specs.items() if k in only}
    if runs_per_experiment is not None:
        specs = {k: dataclasses.replace(v, runs=runs_per_experiment[k]) for k, v in specs.items() if runs_per_experiment.get(k)}
    rows, chunks = [], []
    # an experiment the study pins to another backend costs at that backend's rate, which the
    # bench file given is not: it is listed, and left out of the projection
    pinned = {k: v.backend for k, v in specs.items() if v.backend != backend}
    specs = {k: v for k, v in specs.items() if k not in pinned}
    for name, spec in specs.items():
        row, w = _experiment_row(name, spec, lengths_from, rate)
        chunks += [w] * spec.runs
        rows.append(row)
    total = sum(chunks)
    unit = "physics steps" if backend == "mujoco" else "robot-control steps"
    o = overheads or {}
    per_chunk = float(o.get("chunk_s", 0.0)) + float(o.get("backend_build_s", 0.0))
    start = float(o.get("worker_start_s", 0.0))
    eff = float(o.get("parallel_efficiency", 1.0))  # each of several workers' pace over one process's
    one = total / rate  # one process, no overheads: what the speed-up is measured against
    seconds = [w / rate for w in chunks]
    wall_s = {c: makespan([s / (eff if c > 1 else 1.0) for s in seconds], c, per_chunk, start) for c in cores}
    return {
        "backend": backend,
        "runs": runs,
        "unit": unit,
        "rate_per_core": rate,
        "experiments": rows,
        **({"left_out": pinned} if pinned else {}),
        "sim_steps": round(total),
        "core_hours": round(one / 3600, 2),
        "overheads": overheads,
        "wall_h": {str(c): round(wall_s[c] / 3600, 3) for c in cores},
        "speedup": {str(c): round(one / wall_s[c], 2) if wall_s[c] else None for c in cores},
        "efficiency": {str(c): round(one / wall_s[c] / c, 3) if wall_s[c] else None for c in cores},
    }


def _experiment_row(name: str, spec, lengths_from: Path | None, rate: float) -> tuple[dict, float]:
    """One experiment's row of :func:`plan`, and its work per run (simulation steps)."""
    spec.validate()
    lengths, source = step_lengths(spec, None if lengths_from is None else lengths_from / name)
    w = run_work(spec, lengths)
    row = {
        "experiment": name,
        "runs": spec.runs,
        "trials": spec.runs * spec.trials_per_run,
        "mean_trial_steps": round(float(lengths.mean()), 1),
        "lengths_from": source,
        "sim_steps": round(w * spec.runs),
        "core_hours": round(w * spec.runs / rate / 3600, 2),
        "longest_run_h": round(w / rate / 3600, 3),
    }
    return row, w


def extra_runs_from_claims(path: Path, study=None) -> dict[str, int]:
    """From a claims.json: per experiment, the runs beyond those done that its unresolved checks
    need (``runs_needed.per_experiment`` minus each experiment's runs). With ``study`` (the study
    being planned), a report of another study file, or one that names an experiment the study
    does not have, is refused: its runs would be costed against the wrong experiments."""
    data = read_claims_json(path)
    if "runs_needed" not in data or "experiments" not in data:
        raise ConfigError(f"{path} is not a claims report with runs needed (rerun reproduce to write one)")
    need = data["runs_needed"]["per_experiment"]
    if study is not None:
        theirs = data.get("study") or {}
        if theirs.get("sha256") not in (None, study.sha256):
            raise ConfigError(
                f"--claims {path}: that report is of the study file {theirs.get('file', '?')} (SHA-256 "
                f"{str(theirs.get('sha256'))[:12]}...), not of {study.path} ({study.sha256[:12]}...); give its study "
                "with --study"
            )
        unknown = sorted((set(need) | set(data["experiments"])) - set(study.experiments))
        if unknown:
            raise ConfigError(
                f"--claims {path}: it names the experiment '{unknown[0]}', which the study {study.path} does not have "
                f"(its experiments: {', '.join(study.experiments)})"
            )
    done = {n: int(m.get("runs", 0)) for n, m in data["experiments"].items()}
    return {n: v - done.get(n, 0) for n, v in need.items() if v > done.get(n, 0)}


def _hms(hours: float) -> str:
    s = int(round(hours * 3600))
    return f"{s // 3600} h {s % 3600 // 60:02d} min" if s >= 3600 else f"{s // 60} min {s % 60:02d} s"


def format_plan(p: dict) -> str:  # pragma: no mutate block (report wording)
    head = (
        f"the extra runs the unresolved checks of {p['claims']} need"
        if p.get("claims")
        else f"reproduce --backend {p['backend']} --runs {p['runs']}"
    )
    w = max([15, *(len(r["experiment"]) + 2 for r in p["experiments"])])  # the name column fits the longest name
    lines = [
        f"study: {head}; speed {p['rate_per_core']:,.0f} {p['unit']}/s per core",
        "",
        f"{'experiment':<{w}}{'trials':>12}{'steps/trial':>13}{p['unit']:>22}{'core-hours':>12}  lengths from",
    ]
    for r in p["experiments"]:
        lines.append(
            f"{r['experiment']:<{w}}{r['trials']:>12,}{r['mean_trial_steps']:>13.1f}{r['sim_steps']:>22,}"
            f"{r['core_hours']:>12.2f}  {r['lengths_from']}"
        )
    lines += [f"{'total':<{w}}{'':>12}{'':>13}{p['sim_steps']:>22,}{p['core_hours']:>12.2f}", ""]
    if p.get("left_out"):
        pins = ", ".join(f"{k} ({v})" for k, v in p["left_out"].items())
        lines += [f"left out (the study pins them to another backend, not costed at this rate): {pins}", ""]
    o = p.get("overheads")
    if o:
        lines.append(
            f"overheads (processes executor, measured in {o['from']}): {o['chunk_s'] + o['backend_build_s']:.3f} s "
            f"per chunk (its backend's build included), {o['worker_start_s']:.2f} s to start each core's worker"
        )
        if "parallel_efficiency" in o:
            eff = o["parallel_efficiency"]
            lines.append(f"each of several workers runs at {eff:.2f} of one process's speed (measured with 2)")
    else:
        lines.append("overheads: not counted (the bench file measured none; start-up and transfers come on top)")
    for c, h in p["wall_h"].items():
        s, e = p.get("speedup", {}).get(c), p.get("efficiency", {}).get(c)
        scaling = f"  ({s:,.1f}x one core, {e:.0%} efficiency)" if s is not None else ""
        lines.append(f"on {c:>4} cores: {_hms(h)}{scaling}")
    return "\n".join(lines)


def default_cores() -> list[int]:
    return sorted({os.cpu_count() or 1, 16, 64, 256})


def plan_transfer(
    folders: list[str], grid: dict, n_starts: int, chunk_runs: int, bench: Path, cores: list[int], model: str | None = None
) -> dict:
    """What the grid costs before it runs (``transfer --plan``): each job's trials times the mean
    length of its source's last-step trials (control steps; a regime's own lengths differ) times
    the substeps per decision, at ``bench``'s closed-loop speed per core; the wall time on each of
    ``cores`` places chunks of ``chunk_runs`` runs largest first (:func:`makespan`),
    each paying the processes executor's measured per-chunk cost and each core one worker start
    where the bench file has them (``overheads``; None: not counted)."""
    from memetic_mj.experiments.transfer import jobs, sources
    from memetic_mj.readers import read_runs_npz
    from memetic_mj.rig.physics import model_layout_geometry

    rates = {b: rate_from_bench(bench, b) for b in ("mujoco", "kinematic")}
    over = {b: overheads_from_bench(bench, b) for b in ("mujoco", "kinematic")}
    per_chunk = {b: (o["chunk_s"] + o["backend_build_s"]) if o else 0.0 for b, o in over.items()}
    srcs = sources(folders, model)
    length = {}
    for src in srcs:
        ln = read_runs_npz(Path(src.folder) / "runs.npz", what="transfer")["length"]
        length[src.name] = float(ln[:, -1].mean())
    chunks, charged, rows = [], [], []
    todo = jobs(srcs, grid, n_starts, 0)
    for j in todo:
        sub = model_layout_geometry(j.task)[1].nsub if j.backend == "mujoco" else 1
        per_run = j.n_starts * length[j.source.name] * sub / rates[j.backend]  # core-seconds
        chunks += [per_run * (min(a + chunk_runs, j.runs) - a) for a in range(0, j.runs, chunk_runs)]
        charged += [per_chunk[j.backend]] * len(range(0, j.runs, chunk_runs))
        rows.append(
            {"source": j.source.name, "backend": j.backend, "regime": j.regime.label(), "core_s": round(per_run * j.runs, 1)}
        )
    # each run-chunk pays its backend's hand-over and backend build, each used core one worker's start
    used = {j.backend for j in todo}
    start = max((over[b]["worker_start_s"] for b in used if over[b]), default=0.0)
    with_overheads = [w + x for w, x in zip(chunks, charged, strict=True)]
    return {
        "jobs": len(rows),
        "trials": int(sum(j.runs * j.n_starts for j in todo)),
        "mean_trial_steps": {k: round(v, 1) for k, v in length.items()},
        "core_hours": round(sum(chunks) / 3600, 2),
        "overheads": over if all(over.values()) else None,
        "wall_h": {str(c): round(makespan(with_overheads, c, 0.0, start) / 3600, 3) for c in cores},
        "rows": rows,
    }
