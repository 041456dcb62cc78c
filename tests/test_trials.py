"""The trials engine on the kinematic backend."""

import numpy as np
from numpy.testing import assert_allclose

from memetic_mj.engine.eligibility import trace_reference
from memetic_mj.engine.trials import run_trials
from memetic_mj.learners.base import random_tables
from memetic_mj.rig.kinematic import KinematicBackend
from memetic_mj.rig.task import Outcome, sample_start


def test_engine_outcomes_lengths_and_traces(cfg, geom):
    rng = np.random.default_rng(3)
    n = 40
    tables = random_tables(rng, (n, 64))
    g, h = sample_start(rng, (n,), cfg.task)
    seen = {i: [] for i in range(n)}

    def on_step(t, ids, states, actions):
        assert (actions == tables[ids, states]).all()
        for i, s in zip(ids, states, strict=True):
            seen[int(i)].append(int(s))

    res = run_trials(KinematicBackend(cfg.task, geom), tables, g, h, cfg.task, cfg.rl, on_step=on_step)
    assert set(np.unique(res.outcome)) <= {Outcome.SUCCESS, Outcome.JACKKNIFE, Outcome.MISSED_GOAL}
    assert (res.length >= 1).all()
    for i in range(n):
        assert len(seen[i]) == res.length[i]  # a finished rig takes no further decisions
        assert_allclose(res.traces[i], trace_reference(seen[i], 64, cfg.rl), rtol=1e-9, atol=1e-15)


def test_engine_is_deterministic_and_rows_independent(cfg, geom):
    rng = np.random.default_rng(5)
    tables = random_tables(rng, (10, 64))
    g, h = sample_start(rng, (10,), cfg.task)
    a = run_trials(KinematicBackend(cfg.task, geom), tables, g, h, cfg.task, cfg.rl)
    b = run_trials(KinematicBackend(cfg.task, geom), tables[3:5], g[3:5], h[3:5], cfg.task, cfg.rl)
    assert (a.outcome[3:5] == b.outcome).all() and (a.length[3:5] == b.length).all()
    assert_allclose(a.traces[3:5], b.traces)


def test_step_cap_is_reported_separately(cfg, geom):
    import dataclasses

    task = dataclasses.replace(cfg.task, max_steps=5)
    tables = np.zeros((3, 64), dtype=np.int8)
    res = run_trials(KinematicBackend(task, geom), tables, np.zeros(3), np.zeros(3), task)
    assert (res.outcome == Outcome.CAPPED).all() and (res.length == 5).all() and res.traces is None
