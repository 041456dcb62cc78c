"""Reinforcement learning with saturating eligibility traces (Hougen et al., Sec. 3.1.1).

Each run is one robot: a random initial policy table (left/right per state) with scores 0, then
a series of trials; after each, Eq. 3 updates every score by its final eligibility times the
feedback (+1 success, -1 failure) and flips actions whose score went negative
(:func:`memetic_mj.engine.eligibility.apply_feedback`). A step is one trial; run r starts trial
k + 1 as soon as its trial k ends.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from memetic_mj.engine.eligibility import apply_feedback
from memetic_mj.learners.base import Ask, Learner, State, Told, random_tables
from memetic_mj.rig.task import sample_start


@dataclass(frozen=True)
class RLState(State):
    """Each run's one robot: its table (R, 1, S) of actions 0/1 and its scores (R, 1, S)."""

    tables: np.ndarray
    scores: np.ndarray


class RL(Learner):
    name = "rl"
    title = "RL with eligibility traces"
    sections = ("rl",)
    warm_keys = ("tables", "scores")
    vote_key = "scores"
    default_trials = 1000
    curve_block = 10
    generational = False

    def trace_config(self, cfg):
        return cfg.rl

    def init(self, cfg, rngs, steps):
        s = cfg.task.n_states
        return RLState(random_tables(rngs, (len(rngs), 1, s)), np.zeros((len(rngs), 1, s)))

    def ask(self, cfg, state, runs, rngs):
        goal, hitch = sample_start(rngs, (len(runs), 1), cfg.task)
        return Ask(goal, hitch, state["tables"][runs])

    def tell(self, cfg, state, runs, rngs, told: Told, last):
        state["scores"][runs], state["tables"][runs] = apply_feedback(
            state["scores"][runs], state["tables"][runs], told.traces, told.feedback
        )

    def policies(self, cfg, state):
        return {"tables": state["tables"], "scores": state["scores"], "best": state["tables"][:, 0]}


LEARNER = RL()
