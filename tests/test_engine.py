"""The streaming engine: per-rig resets, the same outcomes as a lockstep batch engine whatever
the pool size, and the learner registry seen from outside."""

import dataclasses

import numpy as np
import pytest
from conftest import train
from numpy.testing import assert_allclose, assert_array_equal

from memetic_mj.engine.eligibility import trace_reference
from memetic_mj.engine.trials import Engine, Job, run_trials
from memetic_mj.learners import REGISTRY
from memetic_mj.learners.base import random_tables
from memetic_mj.learners.genetic import GAConfig
from memetic_mj.learners.memetic import MemeticConfig
from memetic_mj.rig import make_backend
from memetic_mj.rig.task import Outcome, classify, observe, sample_start, start_pose, state_index, steer_command


def lockstep_reference(backend, tables, goal, hitch, task, trace):
    """The batch engine written out literally: one trial per rig, all from step 0, every rig
    stepped until it ends; traces by the plain recursion of Eq. 1-2."""
    n = len(tables)
    backend.allocate(n)
    backend.reset(np.arange(n), start_pose(goal, hitch, backend.geom, task))
    outcome, length = np.zeros(n, np.int8), np.zeros(n, np.int64)
    seqs = [[] for _ in range(n)]
    ids, diverged = np.arange(n), np.zeros(n, bool)
    for t in range(task.max_steps + 1):
        h, g, d = observe(*backend.observe(ids))
        out = classify(h, g, d, task)
        out[diverged] = Outcome.DIVERGED
        if t == task.max_steps:
            out[out == Outcome.RUNNING] = Outcome.CAPPED
        fin = out != Outcome.RUNNING
        outcome[ids[fin]], length[ids[fin]] = out[fin], t
        ids, h, g = ids[~fin], h[~fin], g[~fin]
        if not ids.size:
            break
        states = state_index(h, g, task.n_bins)
        for i, s in zip(ids, states, strict=True):
            seqs[i].append(int(s))
        diverged = backend.step(ids, steer_command(tables[ids, states], task))
    traces = np.array([trace_reference(s, task.n_states, trace) for s in seqs])
    return outcome, length, traces


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_run_trials_matches_the_literal_lockstep_engine(cfg, backend):
    rng = np.random.default_rng(11)
    n = 12 if backend == "kinematic" else 4
    tables = random_tables(rng, (n, 64))
    g, h = sample_start(rng, (n,), cfg.task)
    ref = lockstep_reference(make_backend(backend, cfg.task, threads=1), tables, g, h, cfg.task, cfg.rl)
    for pool in (None, 3, 1):  # one slot: the trials run one after another
        res = run_trials(make_backend(backend, cfg.task, threads=1), tables, g, h, cfg.task, cfg.rl, pool_size=pool)
        assert_array_equal(res.outcome, ref[0])
        assert_array_equal(res.length, ref[1])
        assert_allclose(res.traces, ref[2], rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_per_rig_reset_leaves_every_other_rig_bit_identical(cfg, backend):
    task = cfg.task
    rng = np.random.default_rng(2)
    g, h = sample_start(rng, (5,), task)
    steer = steer_command(rng.integers(0, 2, size=(12, 5)), task)
    runs = []
    for reset_some in (False, True):
        be = make_backend(backend, task, threads=2)
        be.allocate(5)
        be.reset(np.arange(5), start_pose(g, h, be.geom, task))
        obs = []
        for k in range(12):
            if reset_some and k == 6:  # rigs 1 and 3 start over mid-way; 0, 2, 4 drive on
                be.reset(np.array([1, 3]), start_pose(g[[1, 3]], h[[1, 3]], be.geom, task))
            be.step(np.arange(5), steer[k])
            obs.append(np.concatenate([np.ravel(a) for a in be.observe(np.array([0, 2, 4]))]))
        runs.append(np.array(obs))
        if reset_some:  # the reset rigs are back at their start, and drive as they did then
            be.reset(np.array([1, 3]), start_pose(g[[1, 3]], h[[1, 3]], be.geom, task))
            hh, gg, dd = observe(*be.observe(np.array([1, 3])))
            assert_allclose(hh, h[[1, 3]], atol=1e-9)
            assert_allclose(dd, task.start_distance_m, atol=1e-9)
    assert_array_equal(runs[0], runs[1])


LEARNERS = [
    ("rl", {}, 30),
    ("sarsa", {}, 30),
    ("ga", {"ga": GAConfig(population=8, fitness_trials=2)}, 8),
    ("memetic", {"memetic": MemeticConfig(population=8)}, 6),
]


@pytest.mark.parametrize("learner,sections,trials", LEARNERS)
def test_streaming_gives_the_lockstep_outcomes_whatever_the_pool(cfg, learner, sections, trials):
    c = dataclasses.replace(cfg, **sections)
    ref = train(learner, c, 7, 4, trials, lockstep=True)
    for pool in (None, 5, 1):
        got = train(learner, c, 7, 4, trials, pool_size=pool)
        assert_array_equal(got["outcome"], ref["outcome"])
        assert_array_equal(got["length"], ref["length"])
        assert_array_equal(got["best"], ref["best"])
    # nor on telling the learner of finished runs one at a time or in batches
    import memetic_mj.experiments.driver as drv

    for batch in (1, 3):
        old = drv.TELL_BATCH
        drv.TELL_BATCH = batch
        try:
            got = train(learner, c, 7, 4, trials)
        finally:
            drv.TELL_BATCH = old
        assert_array_equal(got["outcome"], ref["outcome"])
        assert_array_equal(got["best"], ref["best"])
    # a run's outcomes do not depend on which runs share the engine
    alone = train(learner, c, 7, 4, trials, subset=[2])
    assert_array_equal(alone["outcome"][0], ref["outcome"][2])


def test_runs_do_not_wait_for_each_other(cfg):
    """With trials of unequal length, a fast run finishes its budget while a slow one is still
    on an early trial: the engine needs fewer control steps than a lockstep batch."""
    c = cfg
    be = make_backend("kinematic", c.task)
    from memetic_mj.experiments.driver import LearnerClient
    from memetic_mj.experiments.spec import ExperimentSpec
    from memetic_mj.rng import RunRngs

    spec = ExperimentSpec("rl", "kinematic", 6, 20, 0, c)
    steps = {}
    for lock in (False, True):
        client = LearnerClient(spec, RunRngs.from_seed(0, 6))
        steps[lock] = Engine(be, c.task, 6, lockstep=lock).run([client]).control_steps
        lengths = client.arrays()["length"].reshape(6, 20)
    # streaming: as many control steps as the busiest run drives (plus one per restart, and at
    # most TELL_WAIT per step while a finished run waits to be told with others)
    from memetic_mj.experiments.driver import TELL_WAIT

    assert steps[False] <= lengths.sum(axis=1).max() + 20 * (1 + TELL_WAIT)
    assert steps[True] >= lengths.max(axis=0).sum()
    assert steps[False] < steps[True]


def test_an_endless_client_runs_for_a_fixed_number_of_control_steps(cfg):
    be = make_backend("kinematic", cfg.task)
    rng = np.random.default_rng(0)

    class Stream:  # single-trial jobs, 8 queued ahead: a freed slot never waits for work
        outcome, length, traces, trace_config = np.zeros(1, np.int8), np.zeros(1, np.int32), None, None
        batches = 0

        def job(self):
            self.batches += 1
            g, h = sample_start(rng, (1,), cfg.task)
            return Job(g, h, np.zeros((1, 64), np.int8), dest=0)  # always left: jackknifes soon

        def start(self):
            return [self.job() for _ in range(8)]

        def done(self, jobs):
            return [self.job() for _ in jobs]

    s = Stream()
    stats = Engine(be, cfg.task, 4).run([s], max_control_steps=200)
    # every slot drives every step but the one in which it restarts
    assert stats.control_steps == 200 and stats.rig_steps == 4 * 200 - (stats.trials - 4)
    assert stats.trials > 12  # trials ended and new ones started in the freed slots


def test_registry_is_the_only_place_that_knows_learner_names():
    for name, lrn in REGISTRY.items():
        assert lrn.name == name and lrn.title and lrn.default_trials > 0
        assert set(lrn.x_axes) >= {"trials_per_robot", "total_trials"}


class _SingleTrialJobs:
    """A client of ``n`` one-trial jobs that records the sizes of the batches it is told."""

    trace_config = None
    traces = None
    visits = None

    def __init__(self, tables, goal, hitch, batch, wait):
        self.tables, self.goal, self.hitch = tables, goal, hitch
        self.outcome = np.zeros(len(tables), dtype=np.int8)
        self.length = np.zeros(len(tables), dtype=np.int32)
        self.tell_batch, self.tell_wait = batch, wait
        self.told = []

    def start(self):
        return [Job(self.goal[i : i + 1], self.hitch[i : i + 1], self.tables[i : i + 1], dest=i) for i in range(len(self.tables))]

    def done(self, jobs):
        self.told.append(sorted(j.dest for j in jobs))
        return []


@pytest.mark.parametrize("batch,wait", [(4, 10_000), (4, 0), (100, 3)])
def test_a_client_can_be_told_of_finished_jobs_in_batches(cfg, batch, wait):
    """tell_batch / tell_wait: every job is told exactly once; with a long wait, each batch but
    the last (forced when nothing else is left to run) has at least tell_batch jobs; the
    outcomes are those of one batch of trials."""
    rng = np.random.default_rng(3)
    n = 11
    tables = random_tables(rng, (n, cfg.task.n_states))
    g, h = sample_start(rng, (n,), cfg.task)
    be = make_backend("kinematic", cfg.task)
    client = _SingleTrialJobs(tables, g, h, batch, wait)
    Engine(be, cfg.task, 3).run([client])
    assert sorted(sum(client.told, [])) == list(range(n))
    if wait == 10_000:
        assert all(len(b) >= batch for b in client.told[:-1]) and len(client.told) <= n // batch + 1
    if wait == 0:
        assert len(client.told) > n // batch + 1  # told after at most one control step, not held for company
    ref = run_trials(be, tables, g, h, cfg.task)
    assert_array_equal(client.outcome, ref.outcome)
    assert_array_equal(client.length, ref.length)


def test_visit_counts_count_every_index_each_time_it_occurs():
    from memetic_mj.engine.visits import count_visits

    counts = np.zeros(6, dtype=np.int64)
    count_visits(counts, np.array([0, 3, 3, 5, 3]))
    count_visits(counts, np.array([], dtype=np.int64))
    count_visits(counts, np.array([5]))
    np.testing.assert_array_equal(counts, [1, 0, 0, 3, 0, 2])
