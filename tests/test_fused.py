"""The engine's compiled fast path (memetic_mj.engine.fused) against its general path: the same
trials, bit for bit, wherever the fast path applies, and the general path where it does not."""

import dataclasses

import numpy as np
import pytest

from memetic_mj.engine import trials as engine_trials
from memetic_mj.engine.eligibility import RENORM_STEPS, TraceConfig
from memetic_mj.engine.trials import Engine, Job, run_trials
from memetic_mj.experiments.driver import run_learner
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.learners.base import random_tables
from memetic_mj.rig import make_backend
from memetic_mj.rig.kinematic import KinematicBackend
from memetic_mj.rig.task import Outcome, sample_start
from memetic_mj.rng import RunRngs


@pytest.fixture
def general(monkeypatch):
    """Run the engine on its general path only (the reference)."""

    def use():
        monkeypatch.setattr(engine_trials.Engine, "_fast_path", lambda self: None)

    return use


def _slow(task, max_steps):
    """The task at an eighth of its speed: trials past renormalization epochs, and capped ones."""
    return dataclasses.replace(task, speed_mps=task.speed_mps / 8, max_steps=max_steps)


def _long_trials(cfg, n=60, seed=4):
    """Random starts and tables (a third of them alternating left and right by state)."""
    rng = np.random.default_rng(seed)
    tables = random_tables(rng, (n, cfg.task.n_states))
    tables[: n // 3] = np.arange(cfg.task.n_states) % 2  # alternating: long, many capped
    g, h = sample_start(rng, (n,), cfg.task)
    return tables, g, h


@pytest.mark.parametrize("mode", ["every_step", "on_entry"])
def test_fused_trials_equal_the_general_path_bit_for_bit(cfg, geom, general, mode):
    task = _slow(cfg.task, 2 * RENORM_STEPS + 40)
    trace = TraceConfig(mode=mode)
    tables, g, h = _long_trials(cfg)
    calls = []
    real = engine_trials.Engine._fast_path

    def spy(self):
        f = real(self)
        calls.append(f is not None)
        return f

    engine_trials.Engine._fast_path = spy
    try:
        fast = run_trials(KinematicBackend(task, geom), tables, g, h, task, trace, pool_size=17)
    finally:
        engine_trials.Engine._fast_path = real
    assert calls == [True]  # the fast path ran
    general()
    ref = run_trials(KinematicBackend(task, geom), tables, g, h, task, trace, pool_size=17)
    assert (fast.outcome == ref.outcome).all() and (fast.length == ref.length).all()
    assert np.array_equal(fast.traces, ref.traces)  # bit for bit, not to rounding
    # the cases that matter were exercised: trials past one and two epochs, the cap, a success
    assert (ref.length > RENORM_STEPS).any() and (ref.length > 2 * RENORM_STEPS).any()
    assert (ref.outcome == Outcome.CAPPED).any() and (ref.outcome != Outcome.CAPPED).any()


def test_fused_mixed_fleet_equals_the_general_path(cfg, geom, general):
    from memetic_mj.config import Fleet

    fleet = Fleet(size=4, trailer_length_spread=0.3, wheelbase_spread=0.2, seed=2).validate()
    task = dataclasses.replace(_slow(cfg.task, 2 * RENORM_STEPS), fleet=fleet)
    tables, g, h = _long_trials(cfg, n=24)
    builds = np.arange(24) % 4
    fast = run_trials(KinematicBackend(task, geom), tables, g, h, task, cfg.rl, builds=builds)
    general()
    ref = run_trials(KinematicBackend(task, geom), tables, g, h, task, cfg.rl, builds=builds)
    assert (fast.length == ref.length).all() and np.array_equal(fast.traces, ref.traces)
    same = run_trials(KinematicBackend(task, geom), tables, g, h, task, cfg.rl)  # every rig of build 0
    assert (same.length != ref.length).any()  # the builds mattered


@pytest.mark.parametrize(
    "learner,schedule,budget",
    [("rl", None, 40), ("memetic", None, 6), ("memetic", "async", 6), ("ga", None, 4), ("sarsa", None, 6)],
)
def test_fused_learners_equal_the_general_path(cfg, general, learner, schedule, budget):
    c = cfg
    if schedule:
        c = dataclasses.replace(cfg, memetic=dataclasses.replace(cfg.memetic, schedule=schedule))
    if learner == "ga":
        c = dataclasses.replace(cfg, ga=dataclasses.replace(cfg.ga, fitness_trials=2))
    spec = ExperimentSpec(learner, "kinematic", 3, budget, 11, c).validate()

    def run(pool):
        return run_learner(spec, make_backend("kinematic", c.task), RunRngs.from_seed(11, 3), pool_size=pool)

    fast = run(None)
    small = run(7)  # a pool smaller than a generation: slots refilled as trials end
    general()
    ref = run(None)
    for k in ref:
        assert np.array_equal(fast[k], ref[k]), k
        assert np.array_equal(small[k], ref[k]), k


class _TablesThenPerStep:
    """A client whose first job runs tables and whose second acts per step (traces on): the
    engine leaves the fast path once the second starts, with the first's trials in flight."""

    def __init__(self, cfg, n):
        rng = np.random.default_rng(8)
        self.cfg, self.n = cfg, n
        self.tables, self.g, self.h = _long_trials(cfg, n=n, seed=9)
        self.outcome = np.zeros(2 * n, np.int8)
        self.length = np.zeros(2 * n, np.int32)
        self.trace_config = cfg.rl
        self.traces = np.zeros((2 * n, cfg.task.n_states))
        self.visits = np.zeros(cfg.task.n_states, np.int64)
        self.policy = rng.integers(0, 2, cfg.task.n_states).astype(np.int8)
        self.sent = False

    def start(self):
        return [Job(self.g, self.h, self.tables, dest=0, trace_row=0)]

    def done(self, jobs):
        return []

    def poll(self, progress):
        dest, lower = progress()
        if self.sent or not len(dest) or lower.max() < RENORM_STEPS + 10:
            return []
        self.sent = True  # the first job's long trials are past an epoch: start the per-step job
        return [Job(self.g[:5], self.h[:5], None, dest=self.n, trace_row=self.n)]

    def act(self, runs, t, states):
        return self.policy[states]


def test_leaving_the_fast_path_keeps_the_traces(cfg, geom, general):
    task = _slow(cfg.task, 3 * RENORM_STEPS)
    c = dataclasses.replace(cfg, task=task)
    a = _TablesThenPerStep(c, 12)
    Engine(KinematicBackend(task, geom), task, 20).run([a])
    general()
    b = _TablesThenPerStep(c, 12)
    Engine(KinematicBackend(task, geom), task, 20).run([b])
    assert a.sent and b.sent and (b.length[:12] > RENORM_STEPS + 10).any()
    assert (a.outcome == b.outcome).all() and (a.length == b.length).all()
    assert np.array_equal(a.traces, b.traces) and (a.visits == b.visits).all()


def test_fast_path_is_left_out_where_it_does_not_apply(cfg, geom):
    be = KinematicBackend(cfg.task, geom)
    be.allocate(4)
    stream = _TablesThenPerStep(cfg, 4)
    assert _fast(Engine(be, cfg.task, 4), [stream]) is not None
    assert _fast(Engine(be, cfg.task, 4, on_step=lambda *a: None), [stream]) is None
    assert _fast(Engine(be, cfg.task, 4), [stream, _TablesThenPerStep(cfg, 4)]) is None
    be.add_observer(object())
    assert _fast(Engine(be, cfg.task, 4), [stream]) is None


def _fast(eng, clients):
    """The engine's fast path for ``clients``, set up as :meth:`Engine.run` sets it up."""
    captured = []
    real = eng._fast_path

    def grab():
        captured.append(real())
        raise StopIteration

    eng._fast_path = grab
    with pytest.raises(StopIteration):
        eng.run(clients)
    return captured[0]


def _learner_engine(spec, pool=None, max_control_steps=None):
    """Run ``spec`` on the engine as run_learner does; (its arrays, the engine's stats)."""
    from memetic_mj.experiments.asynchronous import AsyncClient
    from memetic_mj.experiments.driver import LearnerClient

    rngs = RunRngs.from_seed(11, spec.runs)
    client = AsyncClient(spec, rngs) if spec.schedule == "async" else LearnerClient(spec, rngs)
    m = pool or spec.runs * spec.population * spec.trials_per_step
    stats = Engine(make_backend("kinematic", spec.config.task), spec.config.task, m).run([client], max_control_steps)
    out = {"outcome": client.outcome, "length": client.length}
    return (client.arrays() if max_control_steps is None else out), stats


@pytest.mark.parametrize(
    "learner,section,over,pool,cut",
    [
        ("ga", "ga", {"schedule": "async", "steady_state": "matched"}, None, None),  # polls every few steps
        ("memetic", "memetic", {"schedule": "async"}, 40, None),  # polls, and a queue for the slots
        ("memetic", "memetic", {}, None, None),  # generational: jobs held back to tell several at once
        ("ga", "ga", {"fitness_trials": 2}, 25, None),
        ("ga", "ga", {"schedule": "async"}, None, 150),  # stopped after a number of control steps
        ("memetic", "memetic", {}, 33, 97),
    ],
)
def test_several_fast_steps_per_call_equal_one_per_call(cfg, monkeypatch, learner, section, over, pool, cut):
    """The kinematic fast path runs control steps in one compiled call as long as Python would do
    nothing between them. Against one step per call: the same trials, learners and engine
    counts, and the calls did take several steps."""
    from memetic_mj.engine import fused

    c = dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), **over)})
    spec = ExperimentSpec(learner, "kinematic", 3, 6, 11, c).validate()
    taken = []
    real = fused.kinematic_steps_kernel

    def spy(*args):
        got = real(*args)
        taken.append(got[0])
        return got

    monkeypatch.setattr(fused, "kinematic_steps_kernel", spy)
    many, many_stats = _learner_engine(spec, pool, cut)
    assert max(taken) > 1 and len(taken) < many_stats.control_steps
    monkeypatch.setattr(engine_trials.Engine, "_budget", lambda self, step, limit: 1)
    taken.clear()
    one, one_stats = _learner_engine(spec, pool, cut)
    assert max(taken) == 1
    assert many_stats == one_stats
    if cut is not None:
        assert one_stats.control_steps == cut
    for k in one:
        assert np.array_equal(many[k], one[k]), k


@pytest.mark.parametrize(("learner", "section", "pool"), [("ga", "ga", None), ("memetic", "memetic", 40), ("ga", "ga", 7)])
def test_a_client_that_queues_nothing_on_done_is_told_of_its_jobs_at_the_next_stop(cfg, monkeypatch, learner, section, pool):
    """The asynchronous client decides in poll() (done_queues = False), so the fast path does not
    stop on a step that completed one of its jobs: it gathers them and the engine tells the client
    at the next stop. Against stopping on every completed job: the same trials, learners and
    engine counts, every job told exactly once (and released), in fewer compiled calls."""
    from memetic_mj.engine import fused
    from memetic_mj.experiments.asynchronous import AsyncClient

    c = dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), schedule="async")})
    spec = ExperimentSpec(learner, "kinematic", 3, 6, 11, c).validate()
    calls, told = [], []
    real_kernel, real_done, real_run = fused.kinematic_steps_kernel, AsyncClient.done, engine_trials.Engine.run
    engines = []

    def spy(*args):
        calls.append(1)
        return real_kernel(*args)

    def done(self, jobs):
        told.extend(j.id for j in jobs)
        return real_done(self, jobs)

    def run(self, clients, max_control_steps=None):
        engines.append(self)
        return real_run(self, clients, max_control_steps)

    monkeypatch.setattr(fused, "kinematic_steps_kernel", spy)
    monkeypatch.setattr(AsyncClient, "done", done)
    monkeypatch.setattr(engine_trials.Engine, "run", run)
    got = {}
    for queues in (False, True):
        monkeypatch.setattr(AsyncClient, "done_queues", queues)
        calls.clear(), told.clear()
        arrays, stats = _learner_engine(spec, pool)
        eng = engines[-1]
        assert sorted(told) == list(range(len(eng.jobs))) and all(j is None for j in eng.jobs)
        got[queues] = arrays, stats, len(calls)
    (late, late_stats, late_calls), (now, now_stats, now_calls) = got[False], got[True]
    assert late_stats == now_stats
    for k in now:
        assert np.array_equal(late[k], now[k]), k
    assert late_calls < now_calls
