"""A client of the trials engine that never runs dry: trials of fresh random tables.

Used where the engine itself is measured (``bench``: the closed loop against ``Batch.step``) or
exercised, with no learner behind it."""

from __future__ import annotations

import numpy as np

from memetic_mj.engine.trials import Job
from memetic_mj.rig.task import random_tables, sample_start


class RandomTableStream:
    """An endless client of the engine: trials of fresh random tables from random starts, one
    job each, ``n`` queued ahead, so a freed slot never waits for work."""

    def __init__(self, cfg, n: int, rng: np.random.Generator):
        self.cfg, self.n, self.rng = cfg, n, rng
        self.outcome = np.zeros(1, dtype=np.int8)
        self.length = np.zeros(1, dtype=np.int32)
        self.traces, self.trace_config = None, None

    def _jobs(self, k: int):
        g, h = sample_start(self.rng, (k, 1), self.cfg.task)
        tables = random_tables(self.rng, (k, 1, self.cfg.task.n_states))
        return [Job(g[i], h[i], tables[i], dest=0) for i in range(k)]

    def start(self):
        return self._jobs(2 * self.n)

    def done(self, jobs):
        return self._jobs(len(jobs))
