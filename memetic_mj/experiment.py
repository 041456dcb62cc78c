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
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from memetic_mj import __version__
from memetic_mj.backends import make_backend
from memetic_mj.config import Config, ConfigError
from memetic_mj.curves import rl_curve
from memetic_mj.geometry import load_geometry
from memetic_mj.plotting import plot_curves, series_from_rows
from memetic_mj.results_io import check_out_dir, check_writable, write_csv, write_json, write_npz
from memetic_mj.rl import train_rl
from memetic_mj.rng import RunRngs
from memetic_mj.task import Outcome

LEARNERS = ("rl",)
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
        return self

    def meta(self) -> dict[str, Any]:
        geom = load_geometry(str(self.config.task.model_file))
        return {
            "learner": self.learner,
            "backend": self.backend,
            "runs": self.runs,
            "trials": self.trials,
            "seed": self.seed,
            "config": self.config.to_dict(),
            "geometry": dataclasses.asdict(geom),
            "outcome_codes": OUTCOME_NAMES,
            "memetic_mj_version": __version__,
        }


def _progress_bar(total: int, desc: str, enabled: bool | None):
    from tqdm.auto import tqdm

    # disable=None: tqdm shows the bar only when stderr is a terminal.
    return tqdm(total=total, desc=desc, unit="trial", disable=None if enabled is None else not enabled)


def run_experiment(spec: ExperimentSpec, progress: bool | None = None) -> dict[str, np.ndarray]:
    """Run every run of the experiment; ``progress=None`` shows a bar only on a terminal."""
    spec.validate()
    cfg = spec.config
    backend = make_backend(spec.backend, cfg.task, threads=spec.threads)
    rngs = RunRngs.from_seed(spec.seed, spec.runs)
    with _progress_bar(spec.runs * spec.trials, f"{spec.learner}/{spec.backend}", progress) as bar:
        return train_rl(backend, cfg.task, cfg.rl, rngs, spec.runs, spec.trials, progress=bar.update)


def curve_rows(spec: ExperimentSpec, arrays: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    return rl_curve(arrays["outcome"], arrays["length"])


def save_experiment(out: Path, spec: ExperimentSpec, arrays: dict[str, np.ndarray], elapsed_s: float | None = None):
    meta = spec.meta() | {"command": sys.argv, "elapsed_s": elapsed_s}
    check_out_dir(out, meta)
    rows = curve_rows(spec, arrays)
    write_json(out / "config.json", meta)
    write_npz(out / "runs.npz", outcome=arrays["outcome"], length=arrays["length"])
    write_npz(
        out / "policies.npz",
        tables=arrays["tables"],
        scores=arrays["scores"],
        layout=np.array("tables[run, state]; state = hitch_bin * n_bins + goal_bin; action 0 = left, 1 = right"),
    )
    write_csv(out / "curve.csv", rows)
    plot_curves(
        out / "curve.png",
        [series_from_rows(rows, "trials_per_robot", f"{spec.learner} ({spec.runs} runs)", "o")],
        xlabel="trials",
        title=f"RL with eligibility traces, {spec.backend} backend (mean of {spec.runs} runs, 95% CI)",
    )
    return rows


def train(spec: ExperimentSpec, out: Path, progress: bool | None = None) -> list[dict[str, Any]]:
    """Validate, refuse a conflicting output folder up front, run, and save."""
    spec.validate()
    check_writable(out)
    check_out_dir(out, spec.meta())
    t0 = time.perf_counter()
    arrays = run_experiment(spec, progress)
    return save_experiment(out, spec, arrays, round(time.perf_counter() - t0, 2))
