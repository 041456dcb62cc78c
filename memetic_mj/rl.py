"""Reinforcement learning with saturating eligibility traces (Hougen et al., Sec. 3.1.1).

Each run is one robot: a random initial policy table (left/right per state) with scores 0, then
a series of trials; after each, Eq. 3 updates every score by its final eligibility times the
feedback (+1 success, -1 failure) and flips actions whose score went negative. R independent
runs are trained together: each trial is one lockstep batch of R rigs.
"""

from __future__ import annotations

import numpy as np

from memetic_mj.config import TaskConfig, TraceConfig
from memetic_mj.eligibility import apply_feedback
from memetic_mj.rng import Rng, uniform
from memetic_mj.task import sample_start
from memetic_mj.trials import Backend, run_trials


def random_tables(rng: Rng, shape: tuple[int, ...]) -> np.ndarray:
    """Policy tables with each action drawn left/right with probability 1/2 (int8 0/1)."""
    return (uniform(rng, shape) < 0.5).astype(np.int8)


def train_rl(
    backend: Backend,
    task: TaskConfig,
    trace: TraceConfig,
    rngs: Rng,
    runs: int,
    trials: int,
    progress=None,
) -> dict[str, np.ndarray]:
    """Train ``runs`` independent robots for ``trials`` trials each.

    Returns per-run arrays: ``outcome``/``length`` (runs, trials), final ``tables`` and ``scores``
    (runs, S). ``progress(n_trials_done)`` is called after each batch of trials.
    """
    s = task.n_states
    tables = random_tables(rngs, (runs, s))
    scores = np.zeros((runs, s))
    outcome = np.zeros((runs, trials), dtype=np.int8)
    length = np.zeros((runs, trials), dtype=np.uint16)
    for k in range(trials):
        goal, hitch = sample_start(rngs, (runs,), task)
        res = run_trials(backend, tables, goal, hitch, task, trace)
        feedback = np.where(res.success, 1.0, -1.0)
        scores, tables = apply_feedback(scores, tables, res.traces, feedback)
        outcome[:, k], length[:, k] = res.outcome, res.length
        if progress is not None:
            progress(runs)
    return {"outcome": outcome, "length": length, "tables": tables, "scores": scores}
