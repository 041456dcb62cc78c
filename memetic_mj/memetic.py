"""Memetic learning by splicing (Hougen et al., Sec. 3.1.3).

All individuals are kept; a generation is one trial for each. Every individual first learns by
direct experience: exactly the RL update of Sec. 3.1.1 (saturating traces, Eq. 3 with the score
flip; :func:`memetic_mj.eligibility.apply_feedback`). Then each individual that failed imitates,
locus by locus: it keeps its allele with probability max(s, 0) (its score after the direct
update); otherwise a donor is chosen among *all* individuals of the run (itself included) with
probability proportional to the donor's score at that locus + 0.05, and the donor's allele is
copied (it may well be the same allele).

What happens to the imitator's score at a copied locus is not said in the paper:
``imitated_score`` = 'keep' (default: its own score stays), 'donor' (copy the donor's score) or
'reset' (0).
"""

from __future__ import annotations

import numpy as np

from memetic_mj.config import MemeticConfig, TaskConfig, TraceConfig
from memetic_mj.eligibility import apply_feedback
from memetic_mj.rl import random_tables
from memetic_mj.rng import Rng, uniform
from memetic_mj.task import sample_start
from memetic_mj.trials import Backend, run_trials


def choose_donors(rng: Rng, scores: np.ndarray, bonus: float) -> np.ndarray:
    """For every (run, individual, locus), a donor index drawn over the run's individuals with
    probability proportional to the donor's score at that locus + ``bonus``. (R, P, L) -> (R, P, L)."""
    w = scores + bonus
    cum = np.cumsum(w, axis=1)  # over donors
    u = uniform(rng, scores.shape) * cum[:, -1:, :]
    donors = (cum[:, None, :, :] <= u[:, :, None, :]).sum(axis=2)
    return np.minimum(donors, scores.shape[1] - 1)


def imitate(
    rng: Rng, tables: np.ndarray, scores: np.ndarray, failed: np.ndarray, cfg: MemeticConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Imitation by splicing for the ``failed`` (R, P) individuals; returns new (tables, scores)."""
    retain = uniform(rng, scores.shape) < np.maximum(scores, 0.0)
    donors = choose_donors(rng, scores, cfg.allele_bonus)
    replace = failed[..., None] & ~retain
    r, _, n_loci = tables.shape
    runs = np.arange(r)[:, None, None]
    loci = np.arange(n_loci)[None, None, :]
    new_tables = np.where(replace, tables[runs, donors, loci], tables).astype(tables.dtype)
    if cfg.imitated_score == "keep":
        new_scores = scores
    elif cfg.imitated_score == "donor":
        new_scores = np.where(replace, scores[runs, donors, loci], scores)
    else:
        new_scores = np.where(replace, 0.0, scores)
    return new_tables, new_scores


def train_memetic(
    backend: Backend,
    task: TaskConfig,
    trace: TraceConfig,
    cfg: MemeticConfig,
    rngs: Rng,
    runs: int,
    generations: int,
    progress=None,
) -> dict[str, np.ndarray]:
    """Run ``runs`` independent memetic populations for ``generations`` generations.

    Returns ``outcome``/``length`` (runs, generations, pop), final ``tables``/``scores``
    (runs, pop, S), and each run's ``best`` table (highest total score; ties to the lowest index).
    """
    p, s = cfg.population, task.n_states
    tables = random_tables(rngs, (runs, p, s))
    scores = np.zeros((runs, p, s))
    outcome = np.zeros((runs, generations, p), dtype=np.int8)
    length = np.zeros((runs, generations, p), dtype=np.uint16)
    for gen in range(generations):
        goal, hitch = sample_start(rngs, (runs, p), task)
        res = run_trials(backend, tables.reshape(runs * p, s), goal.ravel(), hitch.ravel(), task, trace)
        success = res.success.reshape(runs, p)
        feedback = np.where(success, 1.0, -1.0)
        scores, tables = apply_feedback(scores, tables, res.traces.reshape(runs, p, s), feedback)
        tables, scores = imitate(rngs, tables, scores, ~success, cfg)
        outcome[:, gen] = res.outcome.reshape(runs, p)
        length[:, gen] = res.length.reshape(runs, p)
        if progress is not None:
            progress(runs * p)
    best = tables[np.arange(runs), scores.sum(axis=2).argmax(axis=1)]
    return {"outcome": outcome, "length": length, "tables": tables, "scores": scores, "best": best}
