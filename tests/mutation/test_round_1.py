"""Tests written against the survivors of a mutation run (``make mutants``).

A file here is added, then never edited: mutmut forgets every verdict of the functions an
edited test file covers, but keeps its kills when a file is new (only survivors are retried).
A later round of survivors gets a new file (``test_round_<n>.py``)."""

import numpy as np
from numpy.testing import assert_array_equal
from test_async import _clock, _spec


def test_a_compiled_event_without_all_its_draws_waits_for_more():
    """A run whose uniforms left are one fewer than an event may draw is not started on them:
    it is marked starved, and nothing of its state or clock changes."""
    rng = np.random.default_rng(6)
    spec = _spec("ga", runs=4, trials=3, population=5, schedule="async")
    algo, cfg, n_states = spec.algo, spec.config, spec.config.task.n_states
    draws, handle = algo.compiled_events(cfg)
    clock, robot, _ = _clock(4, 5, 1, 3, n_states, [1, 2, 3, 4], draws, rng)
    clock.fill[:] = [draws, draws - 1, draws, draws - 1]
    state = {"tables": np.zeros((4, 5, n_states), np.int8), "fitness": np.ones((4, 5)), "evaluated": np.ones((4, 5), bool)}
    before = clock.step.copy()
    assert handle(cfg, state, clock) == 2
    assert_array_equal(clock.starved, [False, True, False, True])
    assert_array_equal(clock.step == before, [[j != robot[r] or r % 2 == 1 for j in range(5)] for r in range(4)])
    assert_array_equal(clock.pos[[1, 3]], 0)
