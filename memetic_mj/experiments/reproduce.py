"""``memetic-mj reproduce``: the paper's Figures 2-6, Figure 7 (Sec. 4: generational vs
asynchronous learning on the fleet clock) and a report of which of its claims hold.

Eight experiments, each a normal ``train`` experiment in its own sub-folder (so each can be
inspected, rendered, or rerun alone with the command recorded in its config.json):

    rl        RL, ``trials_rl`` trials                       seed S
    ga_k1     GA, 1-trial fitness,  ``trials_pop`` trials/robot   seed S + 1
    ga_k5     GA, 5-trial fitness                            seed S + 2
    ga_k10    GA, 10-trial fitness                           seed S + 3
    memetic   memetic learning, ``trials_pop`` generations       seed S + 4
    sarsa     SARSA(lambda), ``trials_rl`` trials (an extra:     seed S + 5
              its curve joins Figures 2, 5 and 6, no claim is about it)
    ga_k1_async    GA k=1 on the asynchronous schedule (steady state)  seed S + 6
    memetic_async  memetic learning, asynchronous                     seed S + 7

An experiment whose folder already holds its complete results is loaded, not recomputed. Then
fig2..fig7 (PNG + the CSV behind each) and ``claims.json`` / ``CLAIMS.md`` are written. Every
claim is decided by a stated test over runs at stated x positions (see :mod:`memetic_mj.claims`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from memetic_mj.analysis.claims import evaluate_claims, write_claims
from memetic_mj.analysis.curves import mean_ci95, per_step_success
from memetic_mj.analysis.fleet import FLEET_WINDOW_S, fleet_steps, time_curve, waiting_fraction, window_success
from memetic_mj.analysis.plotting import plot_curves, plot_panels
from memetic_mj.config import ConfigError
from memetic_mj.experiments.context import RunContext
from memetic_mj.experiments.execution import WorkerPool, ray_session
from memetic_mj.experiments.experiment import train
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.learners import Config
from memetic_mj.results_io import check_out_dir, check_output_dir, load_json, write_csv

SERIES = {
    "rl": ("RL (eligibility traces)", "o"),
    "ga_k1": ("GA, 1-trial fitness", "s"),
    "ga_k5": ("GA, 5-trial fitness", "D"),
    "ga_k10": ("GA, 10-trial fitness", "d"),
    "memetic": ("memetic learning", "^"),
    "sarsa": ("SARSA(lambda) (extra)", "x"),
    "ga_k1_async": ("GA, 1-trial fitness, async (keep-if-top steady state)", "P"),
    "memetic_async": ("memetic learning, async", "v"),
    "ga_k1_async_matched": ("GA, 1-trial fitness, async (matched elites)", "X"),
}


@dataclass
class Loaded:
    """One finished experiment: its spec and per-run success per step; with ``outcome`` and
    ``length`` (each trial's outcome code and length in control steps, (runs, steps, population,
    k)) also its fleet clock."""

    spec: ExperimentSpec
    success: np.ndarray  # (runs, steps)
    outcome: np.ndarray | None = None
    length: np.ndarray | None = None

    @property
    def period(self) -> float:
        return self.spec.config.task.control_period_s

    @functools.cached_property
    def end(self) -> np.ndarray | None:
        """Each trial's end on the fleet clock in control steps (None without lengths)."""
        return None if self.length is None else fleet_steps(self.length, self.spec.schedule)[1]

    def at_time(self, t_s: float, width: float = FLEET_WINDOW_S) -> np.ndarray | None:
        """Per-run success of the trials ending in the fleet-time window (t - width, t] (None
        without a clock, or if a run has no trial there or is past its horizon)."""
        if self.end is None:
            return None
        v = window_success(self.outcome, self.end, [t_s], width, self.period)[:, 0]
        return None if np.isnan(v).any() else v

    def waiting(self) -> np.ndarray | None:
        """(runs,) share of robot time spent waiting for other robots."""
        return None if self.length is None else waiting_fraction(self.length, self.spec.schedule)

    @property
    def tpr(self) -> np.ndarray:
        """Trials per robot at the end of each step."""
        return self.spec.trials_per_step * np.arange(1, self.success.shape[1] + 1)

    @property
    def total(self) -> np.ndarray:
        return self.tpr * self.spec.population

    def window(self, x: np.ndarray, end: float, width: float) -> np.ndarray | None:
        """Per-run mean success over the steps with end - width < x <= end (None if out of range)."""
        sel = (x > end - width) & (x <= end)
        if not sel.any() or end > x[-1]:
            return None
        return self.success[:, sel].mean(axis=1)


# name: (learner, which budget, seed offset, config overrides by section)
EXPERIMENTS = {
    "rl": ("rl", "trials_rl", 0, {}),
    "ga_k1": ("ga", "trials_pop", 1, {"ga": {"fitness_trials": 1}}),
    "ga_k5": ("ga", "trials_pop", 2, {"ga": {"fitness_trials": 5}}),
    "ga_k10": ("ga", "trials_pop", 3, {"ga": {"fitness_trials": 10}}),
    "memetic": ("memetic", "trials_pop", 4, {}),
    "sarsa": ("sarsa", "trials_rl", 5, {}),
    "ga_k1_async": ("ga", "trials_pop", 6, {"ga": {"fitness_trials": 1, "schedule": "async", "steady_state": "keep_if_top"}}),
    "memetic_async": ("memetic", "trials_pop", 7, {"memetic": {"schedule": "async"}}),
    "ga_k1_async_matched": ("ga", "trials_pop", 8, {"ga": {"fitness_trials": 1, "schedule": "async", "steady_state": "matched"}}),
}


def experiment_specs(backend: str, runs: int, seed: int, cfg: Config, trials_rl: int, trials_pop: int):
    budgets = {"trials_rl": trials_rl, "trials_pop": trials_pop}
    specs = {}
    for name, (learner, budget, offset, over) in EXPERIMENTS.items():
        c = cfg
        for section, values in over.items():
            c = dataclasses.replace(c, **{section: dataclasses.replace(getattr(c, section), **values)})
        specs[name] = ExperimentSpec(learner, backend, runs, budgets[budget], seed + offset, c)
    return specs


def budget_floor(specs: dict[str, ExperimentSpec]) -> dict[str, int]:
    """The smallest value of each budget (trials_rl, trials_pop) that gives every experiment
    using it at least one step."""
    floor: dict[str, int] = {}
    for name, spec in specs.items():
        budget = EXPERIMENTS[name][1]
        floor[budget] = max(floor.get(budget, 1), spec.trials_per_step)
    return floor


def run_all(
    specs: dict[str, ExperimentSpec], out: Path, ctx: RunContext, dirs: dict[str, Path] | None = None
) -> dict[str, Loaded]:
    """Train (or load) every experiment, under one overall progress bar (all runs' trials).

    With the processes or Ray executor the experiments run at once, largest first, their chunks
    sharing one pool of workers (processes: chunks then as large as the workers allow,
    :func:`_chunk_runs`) or one Ray session (its scheduler shares the cluster), so a core never
    idles while one experiment's last chunk finishes. Results never depend on any of this.
    Experiment ``name`` lives in ``dirs[name]`` if given, else ``out / name``."""
    folder = {n: (dirs or {}).get(n, out / n) for n in specs}
    for n, spec in specs.items():  # refuse a conflicting folder before any experiment starts
        spec.validate()
        check_output_dir(folder[n])
        check_out_dir(folder[n], spec.meta())
    total = sum(s.runs * s.trials_per_run for s in specs.values())
    with ctx.bar(total, "reproduce") as overall:
        if ctx.ex.executor not in ("processes", "ray") or len(specs) < 2:
            for name, spec in specs.items():
                _train_one(name, spec, folder[name], ctx, overall)
        else:
            order = sorted(specs, key=lambda n: -_cost(specs[n]))
            processes = ctx.ex.executor == "processes"
            with contextlib.ExitStack() as stack:
                # processes: one shared pool of workers; Ray: one session, its scheduler shares the cluster
                pool = stack.enter_context(WorkerPool(ctx.ex.n_workers())) if processes else None
                if not processes:
                    stack.enter_context(ray_session(ctx.ex))
                threads = stack.enter_context(ThreadPoolExecutor(len(specs)))
                futures = {}
                for name in order:  # submitted largest first: the queue is first come, first served
                    spec = specs[name]
                    ex = ctx.ex
                    if ex.chunk_runs is None and processes:
                        ex = dataclasses.replace(ex, chunk_runs=_chunk_runs(spec, ctx.ex.n_workers(), len(specs)))
                    sctx = dataclasses.replace(ctx, ex=ex, pool=pool)
                    futures[name] = threads.submit(_train_one, name, spec, folder[name], sctx, overall)
                    time.sleep(0.05)  # keep the submission order in the shared queue
                for f in futures.values():
                    f.result()
    loaded = {}
    for name, spec in specs.items():
        with np.load(folder[name] / "runs.npz") as z:
            loaded[name] = Loaded(spec, per_step_success(z["outcome"]), z["outcome"], z["length"])
    return loaded


def _chunk_runs(spec: ExperimentSpec, workers: int, experiments: int) -> int:
    """Runs per chunk when experiments share the workers: a single robot's runs form one chunk
    (its time is its sequential control steps, which splitting its runs does not shorten); a
    population learner's runs are split only when there are more workers than experiments,
    since every chunk pays the engine's per-control-step cost again."""
    chunks = 1 if spec.population == 1 else max(1, workers // experiments)
    return -(-spec.runs // chunks)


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


def _series(name: str, e: Loaded, x: np.ndarray, ends: np.ndarray, width: float) -> dict:
    vals = [e.window(x, end, width) for end in ends]
    ok = [i for i, v in enumerate(vals) if v is not None]
    mean, lo, hi = mean_ci95(np.stack([vals[i] for i in ok], axis=1)) if ok else ([], [], [])
    label, marker = SERIES[name]
    return {
        "name": name,
        "x": ends[ok].tolist(),
        "y": list(mean),
        "lo": list(lo),
        "hi": list(hi),
        "label": label,
        "marker": marker,
        "runs": e.spec.runs,
    }


def figures(loaded: dict[str, Loaded], out: Path, backend: str) -> None:
    ga = [n for n in ("ga_k1", "ga_k5", "ga_k10") if n in loaded]
    figs = {}
    rl = loaded["rl"]
    extra = [n for n in ("sarsa",) if n in loaded]  # beside the paper's learners, in Figs. 2, 5 and 6
    figs["fig2"] = (
        "trials",
        "Fig. 2: RL with eligibility traces (every 10 trials)",
        [_series(n, loaded[n], loaded[n].tpr, np.arange(10, loaded[n].tpr[-1] + 1, 10), 10) for n in ["rl"] + extra],
    )
    if ga:  # Figures 3 and 4 need at least one GA experiment
        gmax = max(len(loaded[n].tpr) for n in ga if n != "ga_k1") if len(ga) > 1 else len(loaded[ga[0]].tpr)
        figs["fig3"] = (
            "generation",
            "Fig. 3: GA, success per generation, by trials per fitness evaluation",
            [_series(n, loaded[n], np.arange(1, len(loaded[n].tpr) + 1), np.arange(1, gmax + 1), 1) for n in ga],
        )
        figs["fig4"] = (
            "trials per robot",
            "Fig. 4: GA by trials per robot (every 10 trials per robot)",
            [_series(n, loaded[n], loaded[n].tpr, np.arange(10, loaded[n].tpr[-1] + 1, 10), 10) for n in ga],
        )
    pop = [n for n in ("ga_k1", "memetic") if n in loaded]
    figs["fig5"] = (
        "total trials",
        "Fig. 5: by total trials (RL every 10, GA and memetic every generation)",
        [_series(n, loaded[n], loaded[n].total, np.arange(10, loaded[n].total[-1] + 1, 10), 10) for n in ["rl"] + extra]
        + [
            _series(n, loaded[n], loaded[n].total, loaded[n].total[loaded[n].total <= rl.total[-1]], loaded[n].spec.population)
            for n in pop
        ],
    )
    figs["fig6"] = (
        "trials per robot",
        "Fig. 6: by trials per robot (every 10 trials per robot)",
        [_series(n, loaded[n], loaded[n].tpr, np.arange(10, loaded[n].tpr[-1] + 1, 10), 10) for n in ["rl"] + pop + extra],
    )
    _fig7(loaded, out, backend)
    for key, (xlabel, title, series) in figs.items():
        runs = sorted({s["runs"] for s in series})
        plot_curves(
            out / f"{key}.png",
            series,
            xlabel=xlabel,
            title=f"{title}\n{backend} backend, mean of {'/'.join(map(str, runs))} runs, 95% CI",
        )
        rows = [
            {
                "series": s["name"],
                "x_axis": xlabel.replace(" ", "_"),
                "x": x,
                "success_rate": float(y),
                "ci95_low": float(lo),
                "ci95_high": float(hi),
                "runs": s["runs"],
            }
            for s in series
            for x, y, lo, hi in zip(s["x"], s["y"], s["lo"], s["hi"], strict=True)
        ]
        write_csv(out / f"{key}.csv", rows)


FIG7 = ("rl", "ga_k1", "ga_k1_async_matched", "ga_k1_async", "memetic", "memetic_async")


def _time_series(name: str, e: Loaded) -> dict:
    rows = time_curve(e.outcome, e.end, e.period)
    label, marker = SERIES[name]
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
        "marker": marker,
        "runs": e.spec.runs,
    }


def _fig7(loaded: dict[str, Loaded], out: Path, backend: str) -> None:
    """Figure 7: generational vs asynchronous learning, by fleet time (RL on its own clock) and
    by trials per robot; written when at least one asynchronous experiment is loaded."""
    names = [n for n in FIG7 if n in loaded and loaded[n].end is not None]
    if not any(n.endswith("_async") for n in names):
        return
    by_time = [_time_series(n, loaded[n]) for n in names]
    by_trials = [_series(n, loaded[n], loaded[n].tpr, np.arange(10, loaded[n].tpr[-1] + 1, 10), 10) for n in names]
    runs = sorted({s["runs"] for s in by_time})
    plot_panels(
        out / "fig7.png",
        [
            (by_time, "fleet time (simulated s)", f"by fleet time ({FLEET_WINDOW_S:g} s windows of trial ends)"),
            (by_trials, "trials per robot", "by trials per robot (every 10 trials per robot)"),
        ],
        f"Fig. 7: generational vs asynchronous learning (Sec. 4); {backend} backend, mean of "
        f"{'/'.join(map(str, runs))} runs, 95% CI",
    )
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
        for axis, group in (("fleet_time_s", by_time), ("trials_per_robot", by_trials))
        for s in group
        for x, y, lo, hi in zip(s["x"], s["y"], s["lo"], s["hi"], strict=True)
    ]
    write_csv(out / "fig7.csv", rows)


def reproduce(
    backend: str,
    runs: int,
    out: Path,
    seed: int,
    cfg: Config,
    trials_rl: int = 1000,
    trials_pop: int = 500,
    ctx: RunContext | None = None,
    only: list[str] | None = None,
) -> dict:
    """Run (or load) the study's experiments into sub-folders of ``out``, then write the figures
    and the claims report. ``ctx`` (execution settings, progress, log) is used for every one."""
    ctx = (ctx or RunContext()).validate()
    specs = experiment_specs(backend, runs, seed, cfg, trials_rl, trials_pop)
    if only:
        unknown = sorted(set(only) - set(specs))
        if unknown or "rl" not in only:
            raise ConfigError(f"the experiments to run must be among {', '.join(specs)}, including rl; got {','.join(only)}")
        specs = {k: v for k, v in specs.items() if k in only}
    for s in specs.values():
        s.validate()
    ctx.ex.preflight()
    loaded = run_all(specs, out, ctx)
    figures(loaded, out, backend)
    claims = evaluate_claims(loaded)
    trained_s = {n: load_json(out / n / "config.json").get("elapsed_s") for n in loaded}
    # the time recorded is the experiments' training time, so a rerun that loads them all
    # rewrites nothing
    total_s = sum(v for v in trained_s.values() if v)
    write_claims(out, claims, backend, runs, {n: e.spec for n, e in loaded.items()}, total_s, trained_s)
    return claims
