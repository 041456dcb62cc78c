"""The one training loop: any registered learner's runs, streamed through the trials engine.

:class:`LearnerClient` adapts a learner (ask/tell over runs) to the engine: it asks every run
for its first step, and whenever all trials of a run's step have ended it tells the learner at
once and asks for that run's next step, until the budget is spent. Outcomes land in one layout
for every learner, ``(runs, steps, population, trials per evaluation)``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from memetic_mj.engine.trials import Engine, Job
from memetic_mj.experiments.context import ExecConfig
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.experiments.warm import warm_start
from memetic_mj.learners.base import Told
from memetic_mj.rig import make_backend
from memetic_mj.rng import RunRngs

TELL_BATCH, TELL_WAIT = 16, 4


class LearnerClient:
    """Runs ``rngs`` (one stream per run) of ``spec``'s learner, as a client of the engine."""

    def __init__(self, spec: ExperimentSpec, rngs: RunRngs, progress=None, first: int = 0):
        self.spec, self.cfg, self.algo, self.rngs = spec, spec.config, spec.algo, rngs
        self.first = first
        self.progress = progress
        r, steps = len(rngs), spec.steps
        p, k = spec.population, spec.trials_per_step
        self.m = p * k  # trials per run per step
        self.state = self.algo.init(self.cfg, rngs, steps)
        warm_start(spec, self.state, first, r)  # runs [first, first + r) of a warm start: the source's arrays
        self.outcome = np.zeros(r * steps * self.m, dtype=np.int8)
        self.length = np.zeros(r * steps * self.m, dtype=np.uint16)
        self.trace_config = self.algo.trace_config(self.cfg)
        self.votes = self.cfg.task.memes_per_step > 1  # the encoding votes: jobs carry the scores
        self.traces = np.zeros((r * self.m, self.cfg.task.n_states)) if self.trace_config is not None else None
        self.step = np.zeros(r, dtype=np.int64)
        self.visits = np.zeros(r * self.cfg.task.n_states, dtype=np.int64)  # decisions per (run, state)
        # tell the learner of several runs' finished steps at once (fewer, larger updates: the
        # Python cost is per call); a run waits at most TELL_WAIT control steps for company, and
        # its results never depend on it (tests/test_engine.py)
        self.tell_batch, self.tell_wait = min(TELL_BATCH, r), TELL_WAIT

    def _ask(self, runs: np.ndarray) -> list[Job]:
        a = self.algo.ask(self.cfg, self.state, runs, self.rngs.subset(runs))
        steps, m = self.spec.steps, self.m
        builds = None
        if not self.cfg.task.fleet.identical:  # each trial on its robot's build
            robots = np.arange(m) // self.spec.trials_per_step
            builds = np.broadcast_to(self.spec.builds_of(self.first + runs[:, None], robots[None, :]), (len(runs), m))
        scores = self.algo.vote_scores(self.state, runs) if self.votes and a.tables is not None else None
        if scores is not None and scores.shape[1] != m:  # a robot's k trials share its scores
            scores = np.repeat(scores, m // scores.shape[1], axis=1)
        return [
            Job(
                goal=a.goal[i],
                hitch=a.hitch[i],
                tables=None if a.tables is None else a.tables[i],
                dest=(int(r) * steps + int(self.step[r])) * m,
                trace_row=int(r) * m,
                run=int(r),
                build=0 if builds is None else builds[i].copy(),
                scores=None if scores is None else scores[i],
            )
            for i, r in enumerate(runs)
        ]

    def start(self) -> list[Job]:
        return self._ask(np.arange(len(self.rngs)))

    def done(self, jobs: list[Job]) -> list[Job]:
        runs = np.sort(np.array([j.run for j in jobs]))
        steps, m = self.spec.steps, self.m
        last = self.step[runs] == steps - 1
        for sel in (~last, last):
            if not sel.any():
                continue
            rr = runs[sel]
            flat = ((rr * steps + self.step[rr])[:, None] * m + np.arange(m)).ravel()
            traces = None
            if self.traces is not None:
                traces = self.traces[(rr[:, None] * m + np.arange(m)).ravel()].reshape(len(rr), m, -1)
            told = Told(self.outcome[flat].reshape(len(rr), m), self.length[flat].reshape(len(rr), m), traces)
            self.algo.tell(self.cfg, self.state, rr, self.rngs.subset(rr), told, bool(last[sel][0]))
        self.step[runs] += 1
        if self.progress is not None:
            self.progress(len(runs) * m)
        more = runs[self.step[runs] < steps]
        return self._ask(more) if more.size else []

    def act(self, runs, t, states):
        return self.algo.act(self.cfg, self.state, runs, t, states)

    def arrays(self) -> dict[str, np.ndarray]:
        """Per-run results: ``outcome``/``length`` (runs, steps, population, k) and the policies."""
        shape = (len(self.rngs), self.spec.steps, self.spec.population, self.spec.trials_per_step)
        out = {"outcome": self.outcome.reshape(shape), "length": self.length.reshape(shape)}
        visits = {"visits": self.visits.reshape(len(self.rngs), -1)}
        return out | self.algo.policies(self.cfg, self.state) | visits


def run_learner(
    spec: ExperimentSpec,
    backend,
    rngs: RunRngs,
    progress=None,
    pool_size: int | None = None,
    lockstep: bool = False,
    first: int = 0,
) -> dict:
    """Train the spec's learner for the runs ``rngs`` on ``backend``. ``pool_size`` (rig slots;
    default: every run's step at once) and ``lockstep`` (the batch engine's schedule, for
    comparisons) never change the results. ``first``: the experiment's index of the first of
    ``rngs``' runs (a warm start takes the source's runs from there)."""
    if spec.schedule == "async":
        from memetic_mj.experiments.asynchronous import AsyncClient

        client = AsyncClient(spec, rngs, progress, first)
        pool = pool_size or len(rngs) * spec.population * spec.trials_per_step
        Engine(backend, spec.config.task, pool, lockstep=lockstep).run([client])
        return client.arrays()
    client = LearnerClient(spec, rngs, progress, first)
    Engine(backend, spec.config.task, pool_size or len(rngs) * client.m, lockstep=lockstep).run([client])
    return client.arrays()


def run_chunk(spec: ExperimentSpec, a: int, b: int, ex: ExecConfig | None = None, progress=None) -> dict[str, np.ndarray]:
    """Train runs [a, b) of the experiment ``spec`` (in any process) with the execution
    settings ``ex`` (MuJoCo threads, pool size; neither changes the results)."""
    ex = ex or ExecConfig()
    _fault_injection(a)
    if not isinstance(spec, ExperimentSpec):  # another chunked job (e.g. a transfer job): runs, trials_per_run, run_chunk
        return spec.run_chunk(a, b, ex, progress)
    backend = make_backend(spec.backend, spec.config.task, threads=ex.threads)
    f = spec.first_run  # a sequential look's part: runs [f, f + runs) of the experiment
    rngs = RunRngs.from_seed(spec.seed, f + spec.runs, subset=range(f + a, f + b))
    return run_learner(spec, backend, rngs, progress, ex.pool_size, first=f + a)


def _fault_injection(a: int) -> None:
    """Test hook: MEMETIC_MJ_FAULT_KILL_CHUNK="<a>:<marker file>" kills the worker running chunk a
    once (when the marker does not exist yet), as a crashed machine would."""
    spec = os.environ.get("MEMETIC_MJ_FAULT_KILL_CHUNK")
    if spec:
        start, marker = spec.split(":", 1)
        if int(start) == a and not os.path.exists(marker):
            Path(marker).write_text("killed")
            os._exit(17)
