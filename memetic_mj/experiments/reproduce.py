"""``memetic-mj reproduce``: run a study file's experiments, then write its figures and the
report of which of its claims hold (``claims.json`` / ``CLAIMS.md``).

The default study is the paper's (:data:`memetic_mj.analysis.study.PAPER`: Figures 2-6, Figure 7
on the fleet clock, claims 1-7); ``--study FILE`` runs any other. Each experiment is a normal
``train`` experiment in its own sub-folder (so each can be inspected, rendered, or rerun alone
with the command recorded in its config.json); its seed is the command's seed plus the
experiment's ``seed``. An experiment whose folder already holds its complete results is loaded,
not recomputed. Every claim is decided by the tests of :mod:`memetic_mj.analysis.claims`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from memetic_mj import __version__
from memetic_mj.analysis.claims import evaluate_claims, write_claims
from memetic_mj.analysis.curves import mean_ci95, per_step_success
from memetic_mj.analysis.fleet import time_curve
from memetic_mj.analysis.loaded import Loaded
from memetic_mj.analysis.plotting import plot_curves, plot_panels, plot_sweep
from memetic_mj.analysis.study import STEP, Study, load_study
from memetic_mj.config import ConfigError, Fleet, Regime
from memetic_mj.experiments.context import RunContext
from memetic_mj.experiments.execution import WorkerPool, executor_for, preflight
from memetic_mj.experiments.experiment import train
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.learners import Config, get_learner, with_fleet, with_options, with_regime
from memetic_mj.readers import read_experiment_config, read_runs_npz
from memetic_mj.resources import check_fits
from memetic_mj.results_io import check_out_dir, check_output_dir, write_csv


def _with(cfg: Config, sections: dict) -> Config:
    """``cfg`` with a study experiment's ``config`` overrides: each section's keys checked as a
    config file's are (unknown keys and wrong types named, the known ones listed)."""
    from memetic_mj.config import TASK_SECTIONS, section_values, with_encoding_task
    from memetic_mj.learners import SECTIONS

    for section, values in sections.items():
        if section == "regime":  # a study experiment's own physics regime (joins the command's)
            cfg = with_regime(cfg, Regime.from_table(values, "config.regime"))
            continue
        if section == "fleet":  # a study experiment's robots of different build
            cfg = with_fleet(cfg, Fleet.from_table(values, "config.fleet"))
            continue
        if section == "encoding":  # a study experiment's meme encoding
            cfg = dataclasses.replace(cfg, task=with_encoding_task(cfg.task, values, "config.encoding"))
            continue
        if section not in SECTIONS:
            known = ", ".join([*SECTIONS, *TASK_SECTIONS])
            raise ConfigError(f"unknown config section 'config.{section}' (known: {known})")
        kwargs = section_values(SECTIONS[section], f"config.{section}", values)
        cfg = dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), **kwargs)})
    return cfg.validate()


_STUDY_KEYS = {"--init-from": "init_from", "--schedule": "schedule"}
"""The command-line flags whose messages a study experiment's key stands for."""


@contextlib.contextmanager
def study_experiment(study: Study, name: str):
    """Any error in building or checking experiment ``name`` of ``study`` names the study file,
    the experiment (its index and name) and then the key, never a Python internal."""
    index = list(study.experiments).index(name)
    where = f"study file {study.path}: experiments[{index}] ('{name}')"
    try:
        yield
    except ConfigError as exc:
        msg = str(exc)
        if msg.startswith("study file "):
            raise
        for prefix in (f"{study.path}: experiment {name}: ", f"config file {study.path}: "):
            msg = msg.removeprefix(prefix)
        for flag, key in _STUDY_KEYS.items():
            if msg.startswith(flag):
                msg = key + msg[len(flag) :]
        raise ConfigError(f"{where}: {msg}") from None


def experiment_specs(
    study: Study, backend: str, runs: int, seed: int, cfg: Config, budgets: dict[str, int] | None = None
) -> dict[str, ExperimentSpec]:
    """Every experiment of ``study`` as a checked spec: ``cfg`` with the experiment's config
    overrides, schedule and options, on ``backend`` unless it pins its own, its budget there
    (``budgets`` overrides by name), and seed ``seed`` + its own. A problem with an experiment is
    one error naming the study file, the experiment and the key (:func:`study_experiment`)."""
    unknown = sorted(set(budgets or {}) - set(study.budgets))
    if unknown:
        raise ConfigError(f"unknown budget {unknown[0]} (the study's budgets: {', '.join(study.budgets)})")
    specs = {}
    for name, e in study.experiments.items():
        with study_experiment(study, name):
            try:
                learner = get_learner(e.learner)
            except ConfigError as exc:
                raise ConfigError(f"learner: {exc}") from None
            c = _with(cfg, e.config)
            options = dict(e.options) | ({"schedule": e.schedule} if e.schedule else {})
            for opt, val in options.items():
                try:
                    c = with_options(c, learner, **{opt: val})
                except ConfigError as exc:
                    key = "schedule" if opt == "schedule" and e.schedule else f"options.{opt}"
                    raise ConfigError(f"{key}: {exc}") from None
            on = e.backend or backend  # an experiment may pin its backend (e.g. a kinematic reference)
            trials = study.budget(e.budget, on, budgets)
            spec = ExperimentSpec(e.learner, on, runs, trials, seed + e.seed, c, init_from=e.init_from)
            specs[name] = spec.validate(budget=False)  # the budget's floor: budget_floor, named by the caller
    return specs


def budget_floor(study: Study, specs: dict[str, ExperimentSpec]) -> dict[str, int]:
    """The smallest value of each budget that gives every experiment using it at least one step."""
    floor: dict[str, int] = {}
    for name, spec in specs.items():
        budget = study.experiments[name].budget
        floor[budget] = max(floor.get(budget, 1), spec.trials_per_step)
    return floor


def run_all(
    specs: dict[str, ExperimentSpec],
    out: Path,
    ctx: RunContext,
    dirs: dict[str, Path] | None = None,
    before=None,
) -> dict[str, Loaded]:
    """Train (or load) every experiment, under one overall progress bar (all runs' trials).

    With an executor that shares (processes, Ray) the experiments run at once, largest first,
    their chunks sharing its session (:meth:`~memetic_mj.experiments.execution.Executor.session`:
    one pool of workers, with chunks as large as the workers allow, or one Ray session, whose
    scheduler shares the cluster), so a core never idles while one experiment's last chunk
    finishes. Results never depend on any of this.
    Experiment ``name`` lives in ``dirs[name]`` if given, else ``out / name``; ``before`` (if
    given) is called once every check has passed, before the first experiment starts."""
    folder = {n: (dirs or {}).get(n, out / n) for n in specs}
    for n, spec in specs.items():  # refuse a conflicting folder before any experiment starts
        spec.validate()
        check_output_dir(folder[n])
        check_out_dir(folder[n], spec.meta())
    runner = executor_for(ctx.ex)
    # all at once, loaded together, with as many chunks in flight as this executor runs at once
    need = sum(s.memory_bytes(ctx.ex.chunk_runs, runner.concurrent()) for s in specs.values())
    runs = max((s.runs for s in specs.values()), default=0)
    check_fits(need, f"this study ({len(specs)} experiments, up to {runs} runs each)", "use fewer runs or a smaller budget")
    if before is not None:
        before()
    total = sum(s.runs * s.trials_per_run for s in specs.values())
    with ctx.bar(total, "reproduce") as overall:
        if not runner.shares or len(specs) < 2:
            for name, spec in specs.items():
                _train_one(name, spec, folder[name], ctx, overall)
        else:
            order = sorted(specs, key=lambda n: -_cost(specs[n]))
            with contextlib.ExitStack() as stack:
                # one pool of workers (processes) or one session (Ray, whose scheduler shares the cluster)
                shared = stack.enter_context(runner.session())
                threads = stack.enter_context(ThreadPoolExecutor(len(specs)))
                futures = {}
                for rank, name in enumerate(order):  # the pool's queue takes chunks largest experiment first
                    spec = specs[name]
                    ex = ctx.ex
                    chunk = runner.study_chunk_runs(spec, len(specs))
                    if chunk is not None:
                        ex = dataclasses.replace(ex, chunk_runs=chunk)
                    pool = shared.at(rank) if isinstance(shared, WorkerPool) else None
                    sctx = dataclasses.replace(ctx, ex=ex, pool=pool)
                    futures[name] = threads.submit(_train_one, name, spec, folder[name], sctx, overall)
                for f in futures.values():
                    f.result()
    loaded = {}
    for name, spec in specs.items():
        z = read_runs_npz(folder[name] / "runs.npz", {"runs": spec.runs, "population": spec.population})
        loaded[name] = Loaded(spec, per_step_success(z["outcome"]), z["outcome"], z["length"])
    return loaded


def _cost(spec: ExperimentSpec) -> float:
    """A rough relative time of one chunk (for the order of submission only): a population
    learner's chunk time grows with its trials, a single robot's with its sequential trials."""
    if spec.population == 1:
        return 1200.0 * spec.trials_per_run
    return spec.runs * spec.trials_per_run / (2 * spec.trials_per_step**0.5)  # longer jobs stream better


class _Counting:
    """An overall bar's view that counts one experiment's updates."""

    def __init__(self, outer):
        self.outer, self.n = outer, 0

    def update(self, n: int = 1) -> None:
        self.n += n
        if hasattr(self.outer, "update"):
            self.outer.update(n)

    def set_description_str(self, s: str) -> None:
        if hasattr(self.outer, "set_description_str"):
            self.outer.set_description_str(s)

    def set_postfix_str(self, s: str) -> None:
        if hasattr(self.outer, "set_postfix_str"):
            self.outer.set_postfix_str(s)


def _train_one(name: str, spec: ExperimentSpec, folder: Path, ctx: RunContext, overall) -> None:
    view = _Counting(overall)
    sctx = ctx.prefixed(name).with_outer(view)
    sctx.log(f"{spec.learner}, {spec.runs} runs x {spec.trials} trials per robot")
    t0 = time.perf_counter()
    train(spec, folder, sctx)
    view.update(spec.runs * spec.trials_per_run - view.n)  # a loaded experiment counts as done
    sctx.log(f"done in {time.perf_counter() - t0:.0f} s")


def _ends(e: Loaded, axis, every, limit: float) -> np.ndarray:
    x = axis.xs(e)
    if every == STEP:
        return x[x <= limit]
    return np.arange(every, limit + 1, every)


def _series(study: Study, s, e: Loaded, axis: str, loaded: dict[str, Loaded]) -> dict:
    meta = study.experiments[s.experiment]
    x = axis.xs(e)
    width = axis.step_width(e.spec) if s.window == STEP else s.window
    caps = [axis.xs(loaded[n])[-1] for n in s.until if n in loaded]
    ends = _ends(e, axis, s.every, max(caps) if caps else x[-1])
    vals = [e.window(x, end, width) for end in ends]
    ok = [i for i, v in enumerate(vals) if v is not None]
    mean, lo, hi = mean_ci95(np.stack([vals[i] for i in ok], axis=1)) if ok else ([], [], [])
    return {
        "name": s.experiment,
        "x": ends[ok].tolist(),
        "y": list(mean),
        "lo": list(lo),
        "hi": list(hi),
        "label": meta.label,
        "marker": meta.marker,
        "runs": e.spec.runs,
    }


def _time_series(study: Study, name: str, e: Loaded) -> dict:
    rows = time_curve(e.outcome, e.end, e.period)
    meta = study.experiments[name]
    label = meta.label
    w = e.waiting()
    if e.spec.population > 1 and w is not None and e.spec.schedule == "generational":
        label += f" (waits {100 * w.mean():.0f}% of robot time)"
    return {
        "name": name,
        "x": [r["fleet_time_s"] for r in rows],
        "y": [r["success_rate"] for r in rows],
        "lo": [r["ci95_low"] for r in rows],
        "hi": [r["ci95_high"] for r in rows],
        "label": label,
        "marker": meta.marker,
        "runs": e.spec.runs,
    }


def figures(study: Study, loaded: dict[str, Loaded], out: Path, backend: str) -> list[str]:
    """Draw every figure of the study whose experiments are loaded (PNG + the CSV behind it);
    returns the files written (without extension)."""
    written = []
    for fig in study.figures:
        if fig.only_with and not any(n in loaded for n in fig.only_with):
            continue
        panels = []
        for panel in fig.panels:
            if panel.axis.clock:
                series = [
                    _time_series(study, s.experiment, loaded[s.experiment])
                    for s in panel.series
                    if s.experiment in loaded and loaded[s.experiment].end is not None
                ]
            else:
                series = [
                    _series(study, s, loaded[s.experiment], panel.axis, loaded)
                    for s in panel.series
                    if s.experiment in loaded and panel.axis.applies(loaded[s.experiment].spec)
                ]
            panels.append((panel, series))
        if not any(series for _, series in panels):
            continue
        runs = sorted({s["runs"] for _, series in panels for s in series})
        on = sorted({loaded[s.experiment].spec.backend for p in fig.panels for s in p.series if s.experiment in loaded})
        on_words = f"{backend} backend" if on == [backend] else f"{' and '.join(on)} backends"
        tail = f"{on_words}, mean of {'/'.join(map(str, runs))} runs, 95% CI"
        if len(panels) == 1:
            panel, series = panels[0]
            plot_curves(out / f"{fig.file}.png", series, xlabel=panel.xlabel, title=f"{fig.title}\n{tail}")
            axis_names = [panel.xlabel.replace(" ", "_")]
        else:
            plot_panels(out / f"{fig.file}.png", [(series, p.xlabel, p.title) for p, series in panels], f"{fig.title}; {tail}")
            axis_names = [p.axis for p, _ in panels]
        rows = [
            {
                "series": s["name"],
                "x_axis": axis,
                "x": x,
                "success_rate": float(y),
                "ci95_low": float(lo),
                "ci95_high": float(hi),
                "runs": s["runs"],
            }
            for axis, (_, series) in zip(axis_names, panels, strict=True)
            for s in series
            for x, y, lo, hi in zip(s["x"], s["y"], s["lo"], s["hi"], strict=True)
        ]
        write_csv(out / f"{fig.file}.csv", rows)
        written.append(fig.file)
    return written + sweep_figures(study, loaded, out, backend)


def sweep_figures(study: Study, loaded: dict[str, Loaded], out: Path, backend: str) -> list[str]:
    """Draw every sweep of the study (success at one position against a setting) with a point
    for each of its experiments that is loaded (PNG + the CSV behind it)."""
    from memetic_mj.analysis.checks import value

    written = []
    for sw in study.sweeps:
        lines, rows = [], []
        for line in sw.lines:
            pts = []
            for x, name in line.points:
                v = value(loaded.get(name), sw.axis, sw.at, sw.window)
                if v is None:
                    continue
                mean, lo, hi = (float(a[0]) for a in mean_ci95(np.asarray(v, float)[:, None]))
                pts.append((x, mean, lo, hi))
                rows.append(
                    {
                        "line": line.label,
                        "x": x,
                        "experiment": name,
                        "success_rate": mean,
                        "ci95_low": lo,
                        "ci95_high": hi,
                        "runs": len(v),
                    }
                )
            if pts:
                xs, ys, los, his = (list(c) for c in zip(*pts, strict=True))
                lines.append({"x": xs, "y": ys, "lo": los, "hi": his, "label": line.label, "marker": line.marker})
        if not lines:
            continue
        runs = sorted({r["runs"] for r in rows})
        on = sorted({loaded[r["experiment"]].spec.backend for r in rows})
        on_words = f"{backend} backend" if on == [backend] else f"{' and '.join(on)} backends"
        where = sw.axis.at_label.format(int(sw.at) if float(sw.at).is_integer() else sw.at)
        w = int(sw.window) if float(sw.window).is_integer() else sw.window
        tail = f"at {where} (window {w}), {on_words}, mean of {'/'.join(map(str, runs))} runs, 95% CI"
        plot_sweep(out / f"{sw.file}.png", lines, xlabel=sw.xlabel, title=f"{sw.title}\n{tail}")
        write_csv(out / f"{sw.file}.csv", rows)
        written.append(sw.file)
    return written


def provenance(specs: dict[str, ExperimentSpec], backend: str) -> dict:
    """What the results ran on: the package version and, on MuJoCo, the model fingerprint and its
    physics values (timestep, substeps, wheel armature, steering and drive gains, and a regime's
    settings with what the model holds for them) for each distinct rig (model and regime) of the
    study."""
    out: dict = {"memetic_mj_version": __version__, "backend": backend}
    if backend != "kinematic":
        from memetic_mj.rig.physics import physics_values

        rigs = {}
        for spec in specs.values():
            if spec.backend == "kinematic":  # a study's pinned kinematic reference has no rig
                continue
            pv = physics_values(spec.config.task)
            rigs.setdefault((pv["model_sha256"], spec.config.task.regime), pv)  # a rig: a model in a regime
        out["rigs"] = list(rigs.values())
    return out


STUDY_FILE = "study.json"
"""A study folder's identity while its study runs (its claims.json, once written, says the same)."""


def study_of_folder(out: Path) -> dict | None:
    """The study a folder holds (its name, file and SHA-256, and the backend it ran on): from its
    claims.json, or from the :data:`STUDY_FILE` a run that has not finished left; None for a
    folder that holds none."""
    import json

    for name, key in (("claims.json", "study"), (STUDY_FILE, None)):
        path = out / name
        if not path.is_file():
            continue
        try:  # read directly: the folder's own record, which this command may go on to rewrite
            data = json.loads(path.read_bytes().decode("utf-8"))
        except (OSError, ValueError, RecursionError):
            raise ConfigError(f"{path}: not readable JSON, so the study this folder holds is unknown") from None
        record = data.get(key) if key and isinstance(data, dict) else data
        if record is None and key:
            return None  # a claims report written without a study
        if not isinstance(record, dict) or not isinstance(record.get("name"), str):
            raise ConfigError(f"{path}: it does not name its study (an object with the study's name)")
        backend = data.get("backend") if key else record.get("backend")
        return record | ({"backend": backend} if isinstance(backend, str) else {})
    return None


def check_study_folder(out: Path, study: Study, backend: str | None = None) -> None:
    """One folder holds one study on one backend: refuse ``out`` where it holds another study (by
    name), the same study on another backend, or another command's reports."""
    from memetic_mj.results_io import guard_command_folder

    guard_command_folder(out, "reproduce")
    held = study_of_folder(out)
    if held is not None and held.get("name") != study.name:
        raise ConfigError(
            f"--out {out} holds the study '{held.get('name')}' ({held.get('file')}); this is the study '{study.name}' "
            f"({study.path}): one folder holds one study (choose another --out)"
        )
    if held is not None and backend is not None and held.get("backend") not in (None, backend):
        raise ConfigError(
            f"--out {out} holds the study '{study.name}' on the {held['backend']} backend; this run is on {backend}: "
            "one folder holds one study on one backend (choose another --out)"
        )


def mark_study_folder(out: Path, study: Study, backend: str | None = None) -> None:
    """Record the study ``out`` holds and its backend (:data:`STUDY_FILE`) once every check has
    passed and before any experiment starts, unless its claims.json already names it."""
    from memetic_mj.results_io import write_json

    check_study_folder(out, study, backend)
    if study_of_folder(out) is None:
        write_json(out / STUDY_FILE, study.provenance() | ({"backend": backend} if backend else {}))


def reproduce(
    backend: str,
    runs: int,
    out: Path,
    seed: int,
    cfg: Config,
    budgets: dict[str, int] | None = None,
    ctx: RunContext | None = None,
    only: list[str] | None = None,
    study: Study | None = None,
    command: str | None = None,
) -> list[dict]:
    """Run (or load) the study's experiments into sub-folders of ``out``, then write the figures
    and the claims report. ``ctx`` (execution settings, progress, log) is used for every one;
    ``only`` limits the run to those experiments (claims needing another are not evaluated)."""
    study = study or load_study()
    ctx = (ctx or RunContext()).validate()
    specs = experiment_specs(study, backend, runs, seed, cfg, budgets)
    if only is not None:
        unknown = sorted(set(only) - set(specs))
        if unknown or not only:
            raise ConfigError(f"the experiments to run must be among {', '.join(specs)}; got {','.join(only) or 'none'}")
        specs = {k: v for k, v in specs.items() if k in only}
    for s in specs.values():
        s.validate()
    preflight(ctx.ex)
    check_study_folder(out, study, backend)
    parent = None
    if ctx.track is not None:
        from memetic_mj.tracking import TrackedRun

        parent = ctx.track if isinstance(ctx.track, TrackedRun) else ctx.track.open(out, out.name)
        ctx = dataclasses.replace(ctx, track=parent)
        parent.start({"study": study.name, "backend": backend, "runs": str(runs), "experiments": ",".join(specs)}, {})
    try:
        claims = _reproduce(study, specs, backend, runs, out, ctx, command)
    except BaseException:
        if parent is not None:
            parent.close("KILLED")
        raise
    if parent is not None:
        parent.log_tags({f"claim_{c['id']}": c["verdict"] for c in claims})
        parent.log_files(sorted(out.glob("*.png")) + [out / "CLAIMS.md"], "figures")
        parent.close()
    return claims


def _reproduce(study, specs, backend, runs, out, ctx, command) -> list[dict]:
    loaded = run_all(specs, out, ctx, before=lambda: mark_study_folder(out, study, backend))
    figures(study, loaded, out, backend)
    claims = evaluate_claims(study, loaded)
    trained_s = {n: read_experiment_config(out / n / "config.json").get("elapsed_s") for n in loaded}
    # the time recorded is the experiments' training time, so a rerun that loads them all
    # rewrites nothing
    total_s = sum(v for v in trained_s.values() if v)
    write_claims(
        out,
        claims,
        backend,
        runs,
        {n: e.spec for n, e in loaded.items()},
        total_s,
        trained_s,
        study,
        provenance(specs, backend),
        command,
    )
    (out / STUDY_FILE).unlink(missing_ok=True)  # claims.json now says which study the folder holds
    return claims
