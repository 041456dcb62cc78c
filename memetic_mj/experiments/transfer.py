"""Transfer of learned policies across physics regimes (``memetic-mj transfer``).

Each run's best table of each source experiment (e.g. every learner of ``results/kinematic``,
all its runs) is driven on the MuJoCo rig in every regime of a grid, and on the kinematic model,
from the same start states for every table and regime (common random numbers). Per source and
regime: the success rate with its 95 % interval over runs, the kinematic model's (at the regime's
speed: the only setting it has), and the drop from it (paired per run, same starts). Per source
and grid parameter, the **boundary**: the first value in the grid's order (list each parameter
from mild to harsh) at which the mean success falls more than 5 points below the kinematic
model's, with the drop's interval; or none within the grid.

The grid varies one setting at a time from the nominal rig (which is always evaluated). The
work is split into jobs (a source on one backend in one regime), each chunked over runs like an
experiment: on the executors, checkpointed, resumable (:mod:`memetic_mj.experiments.execution`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from memetic_mj.config import ConfigError, Regime, TaskConfig
from memetic_mj.report import Doc, Report

DROP_PP = 5.0
"""A regime is past the boundary when success falls more than this many points below kinematic."""
STAND_IN_PP = 3.0
"""The kinematic model may stand in for the rig in a regime where every source's mean success
there is within this many points of the kinematic model's (either way)."""
DEFAULT_GRID: dict[str, list[float]] = {
    "friction": [1.0, 0.6, 0.3, 0.15],
    "speed_mps": [0.75, 1.0, 1.5, 2.0],
    "payload_kg": [10.0, 25.0, 50.0, 100.0],
}
"""The grid when none is given: the rig's nominal values are friction 1.5, speed 0.5 m/s and no
payload; each list runs from mild to harsh."""
POOL = 512
"""Rig slots per chunk of a job (MuJoCo memory: 512 rigs about 0.25 GiB)."""
TRANSFER_FILES = ("transfer.json", "TRANSFER.md", "transfer.png", "transfer.csv")


# -- the grid -----------------------------------------------------------------------------------


def check_grid(grid: dict, where: str) -> dict[str, list[float]]:
    """A grid of regime settings to lists of values, each a valid regime on its own."""
    if not isinstance(grid, dict) or not grid:
        raise ConfigError(f"{where}: the grid must name at least one regime setting with a list of values")
    out: dict[str, list[float]] = {}
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{where}: {key} must have a non-empty list of values")
        vals = []
        for v in values:
            vals.append(float(getattr(Regime.from_table({key: v}, where), key)))
        if len(set(vals)) != len(vals):
            raise ConfigError(f"{where}: {key} lists a value twice")
        out[key] = vals
    return out


def parse_grid(text: str) -> dict[str, list[float]]:
    """``friction=1,0.5,0.2;speed_mps=1,2`` (``;`` between settings, ``,`` between values)."""
    grid: dict[str, list] = {}
    for item in text.split(";"):
        key, eq, vals = (p.strip() for p in item.partition("="))
        if not key or not eq or not vals:
            raise ConfigError(f"--values: {item.strip()!r} is not KEY=V,V,... (e.g. friction=1,0.5;speed_mps=1,2)")
        if key in grid:
            raise ConfigError(f"--values: {key} is given twice")
        try:
            grid[key] = [float(v) for v in vals.split(",")]
        except ValueError:
            raise ConfigError(f"--values: {key}={vals!r} holds something that is not a number") from None
    return check_grid(grid, "--values")


def read_grid(path: str | Path) -> dict[str, list[float]]:
    """A TOML file with a ``[grid]`` table of setting = [values]."""
    from memetic_mj.config import read_toml

    data = read_toml(path, "grid file")
    unknown = sorted(set(data) - {"grid"})
    if unknown or "grid" not in data:
        raise ConfigError(f"grid file {path}: expected one [grid] table, got {', '.join(map(str, unknown)) or 'none'}")
    return check_grid(data["grid"], f"grid file {path}")


def regimes(grid: dict[str, list[float]]) -> list[tuple[str | None, float | None, Regime]]:
    """(parameter, value, regime) of the nominal rig and each grid point, one setting at a time."""
    out: list[tuple[str | None, float | None, Regime]] = [(None, None, Regime())]
    out += [(k, v, Regime(**{k: v}).validate()) for k, vals in grid.items() for v in vals]
    return out


# -- sources ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Source:
    name: str
    folder: str
    learner: str
    runs: int
    sha256: str
    task: TaskConfig


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def sources(folders: list[str], model: str | None = None) -> list[Source]:
    """The experiments of ``folders``: an experiment folder itself, or each experiment in a
    reproduce folder (its sub-folders with config.json and policies.npz, by name). ``model``: the
    MJCF rig to drive them on instead of the one each config.json names."""
    from memetic_mj.readers import experiment_config, read_policies_npz

    found: list[Source] = []
    for f in folders:
        d = Path(f)
        if not d.is_dir():
            raise ConfigError(
                f"{f}: {'a file, not' if d.exists() else 'no such folder; expected'} an experiment or reproduce folder"
            )
        if (d / "config.json").is_file():
            dirs = [d]
        else:
            dirs = sorted(p for p in d.iterdir() if (p / "config.json").is_file() and (p / "policies.npz").is_file())
            if not dirs:
                raise ConfigError(
                    f"{f}: no experiment in it (no config.json, and no sub-folder with config.json and policies.npz)"
                )
        for e in dirs:
            meta, cfg = experiment_config(e / "config.json", "transfer")
            if meta.get("status", "complete") != "complete":
                raise ConfigError(f"{e}: the experiment is not finished (status {meta.get('status')!r})")
            read_policies_npz(e / "policies.npz", meta, cfg.task.n_states, "transfer")
            name = e.name
            if any(s.name == name for s in found):
                raise ConfigError(f"{e}: two sources are named {name}; give folders with different names")
            if cfg.task.regime.physics_settings():
                raise ConfigError(
                    f"{e}: trained in regime {cfg.task.regime.label()}; transfer starts from results of the nominal rig"
                )
            task = cfg.task if model is None else cfg.task.with_model(model)
            found.append(Source(name, str(e), meta["learner"], int(meta["runs"]), _sha(e / "policies.npz"), task))
    return found


def best_tables(src: Source) -> tuple[np.ndarray, np.ndarray | None]:
    """(runs, states) each run's best table, from a source whose policies.npz is unchanged, and
    its memes' votes under an encoding that votes (else None;
    :func:`memetic_mj.learners.best_policies`)."""
    from memetic_mj.learners import best_policies

    path = Path(src.folder) / "policies.npz"
    if _sha(path) != src.sha256:
        raise ConfigError(f"{path} changed while transfer was running")
    with np.load(path) as z:
        return best_policies(src.task, src.learner, {k: z[k] for k in z.files})


def start_states(task: TaskConfig, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``n`` start states every table is driven from, in every regime (common random numbers)."""
    from memetic_mj.rig.task import sample_start

    return sample_start(np.random.default_rng(seed), (n,), task)


# -- jobs -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TransferJob:
    """One source on one backend in one regime: runs x starts trials, chunked over runs (the
    protocol :func:`memetic_mj.experiments.execution.execute` runs: ``runs``,
    ``trials_per_run`` and ``run_chunk``)."""

    source: Source
    backend: str
    regime: Regime
    n_starts: int
    seed: int

    @property
    def runs(self) -> int:
        return self.source.runs

    @property
    def trials_per_run(self) -> int:
        return self.n_starts

    @property
    def task(self) -> TaskConfig:
        return self.source.task.in_regime(self.regime)

    def meta(self) -> dict:
        from memetic_mj.rig.geometry import model_fingerprint

        return {
            "transfer_job": 1,
            "source": self.source.name,
            "policies_sha256": self.source.sha256,
            "backend": self.backend,
            "regime": self.regime.settings(),
            "n_starts": self.n_starts,
            "seed": self.seed,
            "model_sha256": model_fingerprint(self.task.model_file),
        }

    def run_chunk(self, a: int, b: int, ex=None, progress=None) -> dict[str, np.ndarray]:
        from memetic_mj.engine.trials import run_trials
        from memetic_mj.rig import make_backend

        task = self.task
        tables, votes = best_tables(self.source)
        tables, votes = tables[a:b], None if votes is None else np.repeat(votes[a:b], self.n_starts, axis=0)
        g, h = start_states(task, self.n_starts, self.seed)
        n = (b - a) * self.n_starts
        be = make_backend(self.backend, task, threads=getattr(ex, "threads", None))
        res = run_trials(
            be,
            np.repeat(tables, self.n_starts, axis=0),
            np.tile(g, b - a),
            np.tile(h, b - a),
            task,
            pool_size=min(n, POOL),
            votes=votes,
        )
        if progress is not None:
            progress(n)
        shape = (b - a, self.n_starts)
        return {"outcome": res.outcome.reshape(shape).astype(np.int8), "length": res.length.reshape(shape).astype(np.uint16)}


def jobs(srcs: list[Source], grid: dict[str, list[float]], n_starts: int, seed: int) -> list[TransferJob]:
    """Every source on MuJoCo in every regime, and on the kinematic model at the nominal speed
    and each speed of the grid (its only setting)."""
    out = []
    for s in srcs:
        for _, _, r in regimes(grid):
            out.append(TransferJob(s, "mujoco", r, n_starts, seed))
        speeds = [Regime()] + [Regime(speed_mps=v) for v in grid.get("speed_mps", [])]
        out += [TransferJob(s, "kinematic", r, n_starts, seed) for r in speeds]
    return out


def job_dir(out: Path, job: TransferJob) -> Path:
    return out / "jobs" / job.source.name / f"{job.backend}-{job.regime.label()}"


def run_job(job: TransferJob, out: Path, ex, bar, log, shared=None) -> dict[str, np.ndarray]:
    """A job's arrays: loaded when its result file holds this job, else computed (resuming from
    its chunks) and saved."""
    from memetic_mj.experiments.execution import Checkpoints, execute
    from memetic_mj.results_io import own_folder, write_npz

    d = job_dir(out, job)
    meta = job.meta()
    ck = Checkpoints(d, meta)
    done = d / "result.npz"
    if done.is_file():
        try:
            with np.load(done) as z:
                if str(z["_key"]) == ck.key:
                    arrays = {k: z[k] for k in ("outcome", "length")}
                    if arrays["outcome"].shape == (job.runs, job.n_starts):
                        bar.update(job.runs * job.n_starts)
                        return arrays
        except Exception:  # corrupt or foreign: computed again
            log(f"{done} is unreadable; computing it again")
    d.mkdir(parents=True, exist_ok=True)
    own_folder(d)  # this command's own job folder (its chunks, then its result)
    arrays = execute(job, d, ex, meta, bar, log, shared)
    write_npz(done, _key=np.array(ck.key), **arrays)
    ck.clear()
    return arrays


# -- the summary ----------------------------------------------------------------------------------


def _interval(x: np.ndarray) -> tuple[float, float]:
    from memetic_mj.analysis.stats import welch_test

    if len(x) < 2:
        return float(x.mean()), float(x.mean())
    return welch_test(x, None, 0.95)["ci"]


def _row(s: Source, param: str | None, value: float | None, r: Regime, results: dict) -> dict:
    """One source in one regime: its success on the rig with its interval, the kinematic model's
    on the same starts, and the drop paired per run."""
    from memetic_mj.rig.task import Outcome

    mj = results[(s.name, "mujoco", r.label())]["outcome"]
    kin_regime = Regime(speed_mps=r.speed_mps) if r.speed_mps is not None else Regime()
    kin = results[(s.name, "kinematic", kin_regime.label())]["outcome"]
    per_run = (mj == Outcome.SUCCESS).mean(axis=1)
    kin_run = (kin == Outcome.SUCCESS).mean(axis=1)
    drop = 100 * (kin_run - per_run)
    lo, hi = _interval(per_run)
    dlo, dhi = _interval(drop)
    return {
        "source": s.name,
        "learner": s.learner,
        "parameter": param or "nominal",
        "value": value,
        "regime": r.label(),
        "success": round(float(per_run.mean()), 4),
        "ci95": [round(max(lo, 0.0), 4), round(min(hi, 1.0), 4)],
        "kinematic": round(float(kin_run.mean()), 4),
        "drop_pp": round(float(drop.mean()), 2),
        "drop_ci95_pp": [round(dlo, 2), round(dhi, 2)],
        "abs_diff_pp": round(float(np.abs(drop).mean()), 2),
        "diverged": int((mj == Outcome.DIVERGED).sum()),
        "capped": int((mj == Outcome.CAPPED).sum()),
    }


def summarize(results: dict, srcs: list[Source], grid: dict, n_starts: int, seed: int) -> dict:
    """transfer.json's content from the jobs' outcomes (``results[(source, backend, label)]``)."""
    rows, boundaries = [], []
    for s in srcs:
        rows += [_row(s, param, value, r, results) for param, value, r in regimes(grid)]
        for param in grid:
            mine = [x for x in rows if x["source"] == s.name and x["parameter"] == param]
            first = next((x for x in mine if x["drop_pp"] > DROP_PP), None)
            boundaries.append(
                {
                    "source": s.name,
                    "learner": s.learner,
                    "parameter": param,
                    "boundary": None if first is None else first["value"],
                    "drop_pp": None if first is None else first["drop_pp"],
                    "drop_ci95_pp": None if first is None else first["drop_ci95_pp"],
                    "confident": bool(first is not None and first["drop_ci95_pp"][0] > DROP_PP),
                }
            )
    stand_in = []
    for param, value, r in regimes(grid):
        here = [x for x in rows if x["regime"] == r.label()]
        outside = {x["source"]: x["drop_pp"] for x in here if abs(x["drop_pp"]) > STAND_IN_PP}
        stand_in.append(
            {"parameter": param or "nominal", "value": value, "regime": r.label(), "stands_in": not outside, "outside": outside}
        )
    return {
        "grid": grid,
        "stand_in_pp": STAND_IN_PP,
        "stand_in": stand_in,
        "nominal_values": {k: v for k, v in nominal_values(srcs[0].task).items() if k in grid},
        "n_starts": n_starts,
        "seed": seed,
        "drop_threshold_pp": DROP_PP,
        "sources": [
            {"name": s.name, "folder": s.folder, "learner": s.learner, "runs": s.runs, "policies_sha256": s.sha256} for s in srcs
        ],
        "rows": rows,
        "boundaries": boundaries,
    }


def report(summary: dict) -> str:
    """TRANSFER.md: one table per parameter (success with CI, kinematic, drop), then the boundaries."""
    return document(summary).markdown()


def document(summary: dict) -> Doc:
    """TRANSFER.md as a :class:`~memetic_mj.report.Doc`."""
    rows, grid = summary["rows"], summary["grid"]
    srcs = [s["name"] for s in summary["sources"]]
    doc = Doc("Transfer of learned policies across physics regimes")
    doc.para(
        f"Each run's best table of {', '.join(f'`{s}`' for s in srcs)} on the MuJoCo rig, {summary['n_starts']} start "
        f"states per table (the same for every table and regime, seed {summary['seed']}), against the kinematic model on "
        "the same starts (at the regime's speed; it has no other setting). Success: mean over runs with its 95 % "
        "interval; drop: kinematic minus MuJoCo in points, paired per run, with its 95 % interval."
    )
    runs = {s["name"]: s["runs"] for s in summary["sources"]}
    doc.heading("The nominal rig").table(
        ["source", "runs", "success (95 % CI)", "kinematic", "drop (pp)", "mean abs. difference (pp)", "diverged"],
        [
            [
                x["source"],
                runs[x["source"]],
                f"{x['success']:.3f} [{x['ci95'][0]:.3f}, {x['ci95'][1]:.3f}]",
                f"{x['kinematic']:.3f}",
                f"{x['drop_pp']:+.1f} [{x['drop_ci95_pp'][0]:+.1f}, {x['drop_ci95_pp'][1]:+.1f}]",
                f"{x['abs_diff_pp']:.1f}",
                x["diverged"],
            ]
            for x in rows
            if x["parameter"] == "nominal"
        ],
    )

    def at(s, param, v):
        x = next(r for r in rows if r["source"] == s and r["parameter"] == param and r["value"] == v)
        return f"{x['success']:.3f} (kin {x['kinematic']:.3f}, {x['drop_pp']:+.1f} pp)"

    for param, values in grid.items():
        doc.heading(param).table(["source", *(f"{v:g}" for v in values)], [[s, *(at(s, param, v) for v in values)] for s in srcs])

    def boundary(s, param):
        b = next(x for x in summary["boundaries"] if x["source"] == s and x["parameter"] == param)
        if b["boundary"] is None:
            return "none within the grid"
        lo, hi = b["drop_ci95_pp"]
        sure = "" if b["confident"] else "; its interval reaches below the threshold"
        return f"**{b['boundary']:g}** (drop {b['drop_pp']:+.1f} pp, 95 % CI [{lo:+.1f}, {hi:+.1f}]{sure})"

    doc.heading(f"Boundaries: the first value where success falls more than {summary['drop_threshold_pp']:g} pp below kinematic")
    doc.table(["source", *grid], [[s, *(boundary(s, param) for param in grid)] for s in srcs])
    doc.heading(f"Where the kinematic model may stand in for the rig (every source within {summary['stand_in_pp']:g} pp)")
    return doc.table(
        ["regime", "stands in", "sources further than that (drop, pp)"],
        [[x["regime"], "yes" if x["stands_in"] else "**no**", _outside(x)] for x in summary["stand_in"]],
    )


def _outside(x: dict) -> str:
    return ", ".join(f"{k} {v:+.1f}" for k, v in x["outside"].items()) or "-"


def nominal_values(task: TaskConfig) -> dict[str, float]:
    """Where the nominal rig sits on each regime setting's axis (the figure's first point), from
    each setting's declared nominal (:meth:`memetic_mj.config.Regime.declared`): the task's speed,
    a number (no payload), or the model's own friction and contact time constant. A setting whose
    nominal is None (the steering rate: unlimited in the model) has no point on its axis, so none
    is given."""
    from memetic_mj.rig.physics import model_layout_geometry

    model = model_layout_geometry(task)[0]
    hit = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    of = {
        "task speed": lambda: task.speed_mps,
        "model friction": lambda: float(model.geom_friction[hit, 0].max()),
        "model contact time constant": lambda: float(model.geom_solref[hit, 0].max()),
    }
    out = {}
    for name, d in Regime.declared().items():
        nominal = d["nominal"]
        if nominal is None:
            continue
        out[name] = float(nominal) if isinstance(nominal, (int, float)) else of[nominal]()
    return out


def plot(path: Path, summary: dict) -> None:
    """Success against each parameter (one panel each), a line per source with its interval,
    the kinematic value dashed in the same colour."""
    from memetic_mj.analysis.plotting import pyplot, save_figure

    plt = pyplot()
    grid = summary["grid"]
    fig, axes = plt.subplots(1, len(grid), figsize=(5.2 * len(grid), 4.4), dpi=110, sharey=True, squeeze=False)
    srcs = [s["name"] for s in summary["sources"]]
    nominal = summary.get("nominal_values", {})
    for ax, param in zip(axes[0], grid, strict=True):
        for s in srcs:
            pts = [x for x in summary["rows"] if x["source"] == s and x["parameter"] == param]
            nom = next(x for x in summary["rows"] if x["source"] == s and x["parameter"] == "nominal")
            if param in nominal:
                pts = [dict(nom, value=nominal[param])] + pts
            pts.sort(key=lambda x: x["value"])
            xs = [x["value"] for x in pts]
            (line,) = ax.plot(xs, [x["success"] for x in pts], "o-", markersize=3, label=s)
            ax.fill_between(xs, [x["ci95"][0] for x in pts], [x["ci95"][1] for x in pts], color=line.get_color(), alpha=0.2, lw=0)
            ax.plot(xs, [x["kinematic"] for x in pts], "--", color=line.get_color(), lw=0.9)
        ax.set_xlabel(param)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("success rate (MuJoCo; dashed: kinematic)")
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"Learned tables on the MuJoCo rig across regimes ({summary['n_starts']} starts per table)")
    save_figure(fig, path)


def csv_rows(summary: dict) -> list[dict]:
    return [
        {
            "source": x["source"],
            "parameter": x["parameter"],
            "value": "" if x["value"] is None else x["value"],
            "success_rate": x["success"],
            "ci95_low": x["ci95"][0],
            "ci95_high": x["ci95"][1],
            "kinematic": x["kinematic"],
            "drop_pp": x["drop_pp"],
            "drop_ci95_low_pp": x["drop_ci95_pp"][0],
            "drop_ci95_high_pp": x["drop_ci95_pp"][1],
            "diverged": x["diverged"],
        }
        for x in summary["rows"]
    ]


def transfer(
    folders: list[str], grid: dict, n_starts: int, seed: int, out: Path, ex, bar_factory, log, model: str | None = None
) -> dict:
    """Evaluate every job (resuming), then write transfer.json, TRANSFER.md, transfer.csv and
    transfer.png to ``out``; on ``model`` where given (:func:`sources`)."""
    from memetic_mj.experiments.execution import executor_for

    srcs = sources(folders, model)
    todo = jobs(srcs, grid, n_starts, seed)
    check_jobs(todo)
    total = sum(j.runs * j.n_starts for j in todo)
    results = {}
    with bar_factory(total, "transfer") as bar:
        with executor_for(ex).session() as shared:  # one worker pool (or Ray session) for every job
            for j in todo:
                results[(j.source.name, j.backend, j.regime.label())] = run_job(j, out, ex, bar, log, shared)
    summary = summarize(results, srcs, grid, n_starts, seed)
    written(summary).write(out)  # the four files appear together, or none of them
    return summary


def written(summary: dict) -> Report:
    """The transfer's files (:data:`TRANSFER_FILES`) from its summary."""
    return Report(
        data=summary,
        json="transfer.json",
        doc=document(summary),
        md="TRANSFER.md",
        csv_rows=csv_rows(summary),
        csv="transfer.csv",
        figures={"transfer.png": lambda path: plot(path, summary)},
    )


def check_jobs(todo: list) -> None:
    """Every job's rig compiles in its regime (each rig model once), before any job folder is
    made: a regime the rig refuses (a contact time constant under twice its timestep...) is one
    error and leaves nothing behind."""
    from memetic_mj.rig.physics import model_layout_geometry

    seen = set()
    for j in todo:
        key = (str(j.task.model_file), j.task.regime)
        if j.backend == "mujoco" and key not in seen:
            seen.add(key)
            model_layout_geometry(j.task)


__all__ = ["DEFAULT_GRID", "TransferJob", "check_grid", "jobs", "parse_grid", "read_grid", "report", "summarize", "transfer"]
