"""What an experiment is: a learner, a backend, R independent seeded runs, a trial budget per
robot and the full config. Everything that identifies its results goes into ``config.json``."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from memetic_mj import __version__
from memetic_mj.config import BUILD_PARAMS, TASK_SECTIONS, ConfigError, task_sections
from memetic_mj.learners import Config, get_learner
from memetic_mj.learners.base import Learner
from memetic_mj.rig import BACKENDS, check_kinematic_regime
from memetic_mj.rig.geometry import load_geometry, model_fingerprint
from memetic_mj.rig.task import Outcome

OUTCOME_NAMES = {int(o): o.name.lower() for o in Outcome}


@dataclass(frozen=True)
class ExperimentSpec:
    learner: str
    backend: str
    runs: int
    trials: int
    seed: int
    config: Config
    init_from: str | None = None
    """A saved experiment folder each run starts from (``train --init-from``; :mod:`.warm`)."""
    init_sha256: str | None = None
    """The fingerprint of ``init_from``'s policies.npz this experiment started from (set by
    :meth:`pinned`; workers check it)."""
    first_run: int = 0
    """The experiment-wide index of this spec's first run: its runs are runs [first_run,
    first_run + runs) of ``SeedSequence(seed).spawn(...)`` (a sequential study's later looks add
    runs this way; 0 everywhere else, and then absent from config.json)."""

    def pinned(self) -> ExperimentSpec:
        """This spec with its warm start's source fingerprint fixed (no warm start: itself)."""
        if self.init_from is None or self.init_sha256 is not None:
            return self
        from memetic_mj.experiments.warm import fingerprint

        return dataclasses.replace(self, init_sha256=fingerprint(self.init_from))

    def validate(self, budget: bool = True) -> ExperimentSpec:
        """Check every setting (``budget=False``: all but whether the budget holds one step of
        the learner, which a caller may check first with its own message)."""
        lrn = get_learner(self.learner)
        if self.backend not in BACKENDS:
            raise ConfigError(f"unknown backend '{self.backend}' (choose from: {', '.join(BACKENDS)})")
        if self.runs < 1:
            raise ConfigError(f"runs must be a positive integer, got {self.runs}")
        if self.first_run < 0:
            raise ConfigError(f"the first run's index must be a non-negative integer, got {self.first_run}")
        if self.trials < 1:
            raise ConfigError(f"trials per robot must be a positive integer, got {self.trials}")
        if self.seed < 0:
            raise ConfigError(f"the seed must be a non-negative integer, got {self.seed}")
        self.config.validate()
        if self.backend == "kinematic":
            check_kinematic_regime(self.config.task)
        elif self.config.task.regime.physics_settings():  # the regime's model compiles, before any folder is made
            from memetic_mj.rig.physics import model_layout_geometry

            model_layout_geometry(self.config.task)
        if budget:
            lrn.check_budget(self.config, self.trials)
        if self.init_from is not None:
            from memetic_mj.experiments.warm import source_record

            source_record(self)
        return self

    @property
    def algo(self) -> Learner:
        return get_learner(self.learner)

    @property
    def population(self) -> int:
        return self.algo.population(self.config)

    @property
    def trials_per_step(self) -> int:
        """Trials per robot in one step of the learner (a trial for RL, a generation otherwise)."""
        return self.algo.trials_per_step(self.config)

    @property
    def schedule(self) -> str:
        """ "generational" or "async" (:mod:`memetic_mj.analysis.fleet`)."""
        return self.algo.schedule(self.config)

    @property
    def steps(self) -> int:
        """Steps (RL trials, or generations) within the trial budget."""
        return self.trials // self.trials_per_step

    def builds_of(self, runs: np.ndarray, robots: np.ndarray) -> np.ndarray:
        """The build (an index into the fleet, :class:`~memetic_mj.config.Fleet`) of robot
        ``robots[i]`` of run ``runs[i]`` (experiment-wide run indices): robot i drives build
        i % fleet size, where a single-robot learner's robot is its run."""
        robot = np.asarray(runs if self.population == 1 else robots, dtype=np.int64)
        return robot % self.config.task.fleet.size

    @property
    def trials_per_run(self) -> int:
        return self.population * self.steps * self.trials_per_step

    def memory_bytes(self, chunk_runs: int | None = None, concurrent: int = 1) -> int:
        """A generous estimate of the memory training needs: the per-trial outcomes of all runs
        (twice, while chunks are merged), and per chunk in flight the learner's state, traces,
        rig slots and random streams."""
        r, s = self.runs, self.config.task.n_states
        per_trial = 3  # outcome int8 + length uint16
        m = self.population * self.trials_per_step  # trials per run per step
        c = min(chunk_runs or r, r)
        chunk = c * (
            self.trials_per_run * per_trial
            + self.population * s * (1 + 8) * 2  # tables, scores (and their next generation)
            + m * s * (8 + 9)
            + m * 200  # traces buffer; engine slots (table, traces, bookkeeping)
            + s * 16
            + 2 * self.config.task.max_steps * 8
            + 4096  # visits, per-step draws, a stream
        )
        fleet = 64  # start/end in steps and seconds, and their intermediates, per trial
        return r * self.trials_per_run * (2 * per_trial + fleet) + min(concurrent, -(-r // c)) * chunk + r * 1024

    def _task_settings(self) -> dict[str, Any]:
        task = recorded(self.config.task)
        for part in TASK_SECTIONS:  # each its own section, where it is not the default
            task.pop(part)
        if self.backend != "kinematic":
            task.pop("kinematic_integrator", None)  # a kinematic-backend setting only
        return task

    def _builds(self) -> dict[str, Any]:
        """Each robot's build, where the robots are not all the model's (column by parameter)."""
        if self.config.task.fleet.identical:
            return {}
        from memetic_mj.rig.geometry import fleet_builds

        builds = fleet_builds(self.config.task)
        return {"builds": {name: builds[:, j].tolist() for j, name in enumerate(BUILD_PARAMS)}}

    def _warm(self) -> dict[str, Any]:
        if self.init_from is None:
            return {}
        from memetic_mj.experiments.warm import source_record

        record = source_record(self)
        if self.init_sha256 is not None and record["policies_sha256"] != self.init_sha256:
            raise ConfigError(f"--init-from {self.init_from}: its policies.npz changed since this experiment began")
        return {"init_from": record, "init_from_folder": str(self.init_from)}

    def meta(self) -> dict[str, Any]:
        geom = load_geometry(str(self.config.task.model_file))
        c = self.config
        physics = {} if self.backend == "kinematic" else {"model_sha256": model_fingerprint(self.config.task.model_file)}
        return {
            "learner": self.learner,
            "backend": self.backend,
            "runs": self.runs,
            **({"first_run": self.first_run} if self.first_run else {}),
            "trials": self.trials,
            "seed": self.seed,
            "population": self.population,
            "generations": self.steps if self.algo.generational else None,
            "config": {"task": self._task_settings()}
            | task_sections(self.config.task)
            | {s: rec for s in self.algo.sections if (rec := recorded(getattr(c, s))) or not _optional(getattr(c, s))},
            "geometry": dataclasses.asdict(geom),
            **self._builds(),
            **physics,
            **self._warm(),
            "outcome_codes": OUTCOME_NAMES,
            "memetic_mj_version": __version__,
        }


def _optional(params) -> bool:
    """Whether a params section may be left out of config.json when all of it is at its defaults
    (a section added after the first results, whose fields are all ``omit_if_default``)."""
    return all(f.metadata.get("omit_if_default") for f in dataclasses.fields(params))


def recorded(params) -> dict[str, Any]:
    """A params dataclass as config.json records it: every field, except a field added after the
    first results that is marked ``omit_if_default`` and still at its default (so results that
    predate it keep their identity and regenerate byte-identically)."""
    out = {}
    for f in dataclasses.fields(params):
        v = getattr(params, f.name)
        if f.metadata.get("omit_if_default") and v == f.default:
            continue
        out[f.name] = v
    return out
