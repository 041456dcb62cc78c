"""Experiments: R independent, seeded runs of one learner on one backend, and their outputs.

Outputs in the experiment folder (each written atomically):

* ``config.json`` - everything resolved: learner, backend, runs, trials, seed, the full config,
  the geometry read from the model, the package version and the command line;
* ``curve.csv`` - the learning curve with 95% intervals over runs;
* ``runs.npz`` - per-run raw outcomes (``outcome`` codes, ``length`` in control steps);
* ``policies.npz`` - the learned tables (and scores) of every run;
* ``curve.png`` - the plot.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from memetic_mj import __version__
from memetic_mj.config import Config, ConfigError
from memetic_mj.curves import curve
from memetic_mj.execution import Checkpoints, ExecConfig, execute
from memetic_mj.genetic import train_ga
from memetic_mj.geometry import load_geometry
from memetic_mj.memetic import train_memetic
from memetic_mj.plotting import plot_curves, series_from_rows
from memetic_mj.results_io import check_out_dir, check_writable, identity, write_csv, write_json, write_npz
from memetic_mj.rl import train_rl
from memetic_mj.task import Outcome

LEARNERS = ("rl", "ga", "memetic")
LEARNER_TITLES = {
    "rl": "RL with eligibility traces",
    "ga": "genetic algorithm",
    "memetic": "memetic learning (splicing)",
}
OUTCOME_NAMES = {int(o): o.name.lower() for o in Outcome}


@dataclass(frozen=True)
class ExperimentSpec:
    learner: str
    backend: str
    runs: int
    trials: int
    seed: int
    config: Config
    threads: int | None = None  # MuJoCo batch threads; results do not depend on it

    def validate(self) -> ExperimentSpec:
        if self.learner not in LEARNERS:
            raise ConfigError(f"unknown learner '{self.learner}' (choose from: {', '.join(LEARNERS)})")
        if self.runs < 1:
            raise ConfigError(f"--runs must be a positive integer, got {self.runs}")
        if self.trials < 1:
            raise ConfigError(f"--trials must be a positive integer, got {self.trials}")
        if self.seed < 0:
            raise ConfigError(f"--seed must be a non-negative integer, got {self.seed}")
        self.config.validate()
        if self.learner == "ga" and self.trials < self.config.ga.fitness_trials:
            raise ConfigError(f"--trials ({self.trials}) must be at least ga.fitness_trials ({self.config.ga.fitness_trials})")
        return self

    @property
    def population(self) -> int:
        return {"rl": 1, "ga": self.config.ga.population, "memetic": self.config.memetic.population}[self.learner]

    @property
    def trials_per_step(self) -> int:
        """Trials per robot in one step of the learner (a trial for RL, a generation otherwise)."""
        return self.config.ga.fitness_trials if self.learner == "ga" else 1

    @property
    def steps(self) -> int:
        """RL trials, or generations of the population learners, within the trial budget."""
        return self.trials // self.trials_per_step

    def learner_config(self) -> dict[str, Any]:
        c = self.config
        return {
            "rl": {"rl": dataclasses.asdict(c.rl)},
            "ga": {"ga": dataclasses.asdict(c.ga)},
            "memetic": {"rl": dataclasses.asdict(c.rl), "memetic": dataclasses.asdict(c.memetic)},
        }[self.learner]

    def meta(self) -> dict[str, Any]:
        geom = load_geometry(str(self.config.task.model_file))
        return {
            "learner": self.learner,
            "backend": self.backend,
            "runs": self.runs,
            "trials": self.trials,
            "seed": self.seed,
            "population": self.population,
            "generations": self.steps if self.learner != "rl" else None,
            "config": {"task": dataclasses.asdict(self.config.task)} | self.learner_config(),
            "geometry": dataclasses.asdict(geom),
            "outcome_codes": OUTCOME_NAMES,
            "memetic_mj_version": __version__,
        }


def _progress_bar(total: int, desc: str, enabled: bool | None):
    from tqdm.auto import tqdm

    # disable=None: tqdm shows the bar only when stderr is a terminal.
    return tqdm(total=total, desc=desc, unit="trial", disable=None if enabled is None else not enabled)


def run_learner(spec: ExperimentSpec, backend, rngs, progress=None) -> dict[str, np.ndarray]:
    """Train the spec's learner for runs ``len(rngs)`` on ``backend``."""
    cfg, runs = spec.config, len(rngs)
    if spec.learner == "rl":
        return train_rl(backend, cfg.task, cfg.rl, rngs, runs, spec.steps, progress=progress)
    if spec.learner == "ga":
        return train_ga(backend, cfg.task, cfg.ga, rngs, runs, spec.steps, progress=progress)
    return train_memetic(backend, cfg.task, cfg.rl, cfg.memetic, rngs, runs, spec.steps, progress=progress)


def curve_rows(spec: ExperimentSpec, arrays: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    # RL: blocks of 10 trials as in Figure 2 (fewer if the budget is smaller; a partial last
    # block is left out of the curve, never out of runs.npz)
    block = min(10, spec.steps) if spec.learner == "rl" else 1
    return curve(
        arrays["outcome"],
        arrays["length"],
        spec.trials_per_step,
        spec.population,
        block,
        generations=spec.learner != "rl",
    )


POLICY_LAYOUT = (
    "state = hitch_bin * n_bins + goal_bin, bins of equal width over (-90, 90) deg; action 0 = steer left "
    "(+steer_deg), 1 = steer right. rl: tables[run, state]; ga/memetic: tables[run, individual, state] is the "
    "final population, best[run, state] each run's best individual"
)


def save_experiment(out: Path, spec: ExperimentSpec, arrays: dict[str, np.ndarray], elapsed_s: float | None = None):
    meta = spec.meta() | {"command": sys.argv, "elapsed_s": elapsed_s, "status": "complete"}
    check_out_dir(out, meta)
    rows = curve_rows(spec, arrays)
    write_npz(out / "runs.npz", outcome=arrays["outcome"], length=arrays["length"])
    policies = {k: arrays[k] for k in ("tables", "scores", "fitness", "best") if k in arrays}
    write_npz(
        out / "policies.npz",
        **policies,
        layout=np.array(POLICY_LAYOUT),
        learner=np.array(spec.learner),
        n_bins=np.array(spec.config.task.n_bins),
        steer_deg=np.array(spec.config.task.steer_deg),
    )
    write_csv(out / "curve.csv", rows)
    write_json(out / "config.json", meta)  # last: "complete" only once everything is in place
    x_key = "trials_per_robot"
    plot_curves(
        out / "curve.png",
        [series_from_rows(rows, x_key, f"{spec.learner} ({spec.runs} runs)", "o")],
        xlabel="trials per robot",
        title=f"{LEARNER_TITLES[spec.learner]}, {spec.backend} backend (mean of {spec.runs} runs, 95% CI)",
    )
    return rows


def is_complete(out: Path, meta: dict[str, Any]) -> bool:
    """``out`` holds this experiment's finished results."""
    cfg = out / "config.json"
    if not all((out / f).is_file() for f in ("config.json", "runs.npz", "policies.npz", "curve.csv")):
        return False
    try:
        old = json.loads(cfg.read_text())
    except (OSError, json.JSONDecodeError):
        return False
    return old.get("status") == "complete" and identity(old) == identity(json.loads(json.dumps(meta)))


def load_arrays(out: Path) -> dict[str, np.ndarray]:
    """The per-run arrays of a finished experiment folder."""
    arrays = {}
    with np.load(out / "runs.npz") as z:
        arrays |= {k: z[k] for k in z.files}
    with np.load(out / "policies.npz") as z:
        arrays |= {k: z[k] for k in z.files if k in ("tables", "scores", "fitness", "best")}
    return arrays


def train(
    spec: ExperimentSpec, out: Path, progress: bool | None = None, ex: ExecConfig | None = None, log=None
) -> list[dict[str, Any]]:
    """Validate, refuse a conflicting output folder up front, run (resuming from finished chunks),
    and save. A folder that already holds this experiment's finished results is left as it is."""
    log = log or (lambda msg: print(f"memetic-mj: {msg}", file=sys.stderr))
    ex = (ex or ExecConfig()).validate()
    spec.validate()
    ex.preflight()
    check_writable(out)
    meta = spec.meta()
    check_out_dir(out, meta)
    if is_complete(out, meta):
        log(f"{out} already holds this experiment's results; nothing to do")
        return curve_rows(spec, load_arrays(out))
    write_json(out / "config.json", meta | {"command": sys.argv, "status": "running"})
    t0 = time.perf_counter()
    total = spec.runs * spec.population * spec.steps * spec.trials_per_step
    with _progress_bar(total, f"{spec.learner}/{spec.backend}", progress) as bar:
        arrays = execute(spec, out, ex, meta, bar, log)
    rows = save_experiment(out, spec, arrays, round(time.perf_counter() - t0, 2))
    Checkpoints(out, meta).clear()
    return rows
