"""Non-generational learning on the fleet clock (Sec. 4): the clock, the asynchronous event
order, and the asynchronous memetic and steady-state GA operators on hand-built cases."""

import dataclasses
import heapq

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from memetic_mj.analysis.fleet import fleet_steps, fleet_times, horizon, time_curve, waiting_fraction, window_success
from memetic_mj.config import ConfigError
from memetic_mj.engine.trials import run_trials
from memetic_mj.experiments.driver import run_learner
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.learners import Config
from memetic_mj.learners.base import Told
from memetic_mj.learners.genetic import GAConfig, steady_state_replace
from memetic_mj.learners.memetic import MemeticConfig, splice_robot
from memetic_mj.rig import make_backend
from memetic_mj.rng import RunRngs

# -- the fleet clock on hand-made trial lengths ------------------------------------------------

# one run, 2 generations, 3 robots, k = 2 trials per evaluation: lengths (runs, steps, P, k)
LENGTHS = np.array([[[[3, 1], [2, 2], [5, 1]], [[1, 1], [4, 4], [2, 0]]]])


def test_generational_clock_waits_for_the_slowest_robot():
    start, end = fleet_steps(LENGTHS, "generational")
    # generation 1: robots take 4, 4 and 6 steps (k trials back to back); it ends at 6
    assert_array_equal(start[0, 0], [[0, 3], [0, 2], [0, 5]])
    assert_array_equal(end[0, 0], [[3, 4], [2, 4], [5, 6]])
    # generation 2 starts for every robot at 6 and ends at 6 + 8
    assert_array_equal(start[0, 1], [[6, 7], [6, 10], [6, 8]])
    assert_array_equal(end[0, 1], [[7, 8], [10, 14], [8, 8]])
    # busy 4+4+6 + 2+8+2 = 26 of 3 robots x 14 steps
    assert_allclose(waiting_fraction(LENGTHS, "generational"), [1 - 26 / 42])


def test_async_clock_never_waits():
    start, end = fleet_steps(LENGTHS, "async")
    assert_array_equal(end[0, :, 0], [[3, 4], [5, 6]])  # robot 0: 3, 1, 1, 1 back to back
    assert_array_equal(end[0, :, 1], [[2, 4], [8, 12]])
    assert_array_equal(end[0, :, 2], [[5, 6], [8, 8]])
    assert_array_equal(start, end - LENGTHS)
    assert_allclose(waiting_fraction(LENGTHS, "async"), [0.0])
    assert_array_equal(horizon(end), [6])  # robot 0 is the first out of budget
    s, e = fleet_times(LENGTHS, "async", 0.1)
    assert_allclose(e[0, 1, 1], [0.8, 1.2])
    with pytest.raises(ValueError, match="schedule"):
        fleet_steps(LENGTHS, "lockstep")


def test_a_single_robot_has_one_clock_whatever_the_schedule():
    ln = np.array([[[[4]], [[2]], [[7]]]])  # one run, 3 trials, one robot
    for sched in ("generational", "async"):
        start, end = fleet_steps(ln, sched)
        assert_array_equal(end.ravel(), [4, 6, 13])
        assert waiting_fraction(ln, sched)[0] == 0


def test_time_windows_count_the_trials_that_end_in_them():
    outcome = np.array([[[[1]], [[2]], [[1]], [[1]]]])  # success, failure, success, success
    end = np.array([[[[3]], [[5]], [[6]], [[11]]]])
    # windows of 5 steps (0.5 s at 0.1 s): (0, 5] holds trials 1-2, (5, 10] trial 3
    assert_allclose(window_success(outcome, end, [0.5, 1.0], 0.5, 0.1), [[0.5, 1.0]])
    rows = time_curve(outcome, end, 0.1, width_s=0.5)
    assert [r["fleet_time_s"] for r in rows] == [0.5, 1.0]  # the horizon (1.1 s) ends the curve
    assert [r["success_rate"] for r in rows] == [0.5, 1.0]
    assert [r["trials_per_run"] for r in rows] == [2.0, 1.0]
    assert np.isnan(window_success(outcome, end, [1.5], 0.5, 0.1)[0, 0])  # past the horizon


def test_clock_arrays_and_errors():
    start, end = fleet_steps(LENGTHS.astype(np.uint16), "generational")  # runs.npz stores uint16
    assert start.dtype == end.dtype == np.int64
    s, e = fleet_times(LENGTHS, "generational", 0.5)
    assert_allclose(s, start * 0.5) and assert_allclose(e, end * 0.5)
    with pytest.raises(ValueError, match=r"\(runs, steps, population, k\), got shape \(2, 3\)"):
        fleet_steps(np.ones((2, 3)), "async")
    # each run has its own horizon
    two = np.concatenate([LENGTHS, 2 * LENGTHS])
    assert_array_equal(horizon(fleet_steps(two, "async")[1]), [6, 12])
    # one robot, one step, one trial of one step: nothing to wait for
    assert_array_equal(waiting_fraction(np.ones((1, 1, 1, 1), np.int64), "generational"), [0.0])


def test_time_windows_at_their_edges():
    """Windows of one control step, empty windows, a window ending at the horizon, a curve of one
    window, and a last run whose last window is empty."""
    import warnings

    outcome = np.array([[[[1]], [[2]]], [[[1]], [[1]]]])
    end = np.array([[[[2]], [[4]]], [[[3]], [[6]]]])  # run 0 ends its trials at 2, 4; run 1 at 3, 6
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an empty window is NaN without a 0/0
        got = window_success(outcome, end, [0.1, 0.2, 0.3, 0.4], 0.1, 0.1)
        rows = time_curve(outcome, end, 0.1, width_s=0.1)
    assert_array_equal(np.isnan(got), [[True, False, True, False], [True, True, False, True]])
    assert got[0, 1] == 1.0 and got[0, 3] == 0.0 and got[1, 2] == 1.0  # (T - 1, T]: 4 is in the window at 0.4, the horizon
    assert [r["fleet_time_s"] for r in rows] == [0.1, 0.2, 0.3, 0.4]  # up to the earlier horizon (4)
    assert [r["runs"] for r in rows] == [0, 1, 1, 1]
    assert np.isnan(rows[0]["success_rate"]) and [r["success_rate"] for r in rows[1:]] == [1.0, 1.0, 0.0]
    assert [r["trials_per_run"] for r in rows] == [0.0, 0.5, 0.5, 0.5]
    one = time_curve(outcome[:1], end[:1], 0.1, width_s=0.4)  # the horizon is exactly one window
    assert [(r["fleet_time_s"], r["trials_per_run"]) for r in one] == [(0.4, 2.0)]
    assert time_curve(outcome[:1], end[:1], 0.1, width_s=0.5) == []


# -- the event order is the fleet clock's ----------------------------------------------------


def _spec(learner, runs=3, trials=10, population=6, **over):
    cfg = Config()
    section = "ga" if learner == "ga" else "memetic"
    cfg = dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), population=population, **over)})
    return ExperimentSpec(learner, "kinematic", runs, trials, 11, cfg).validate()


def _reference(spec):
    """The asynchronous schedule one run and one trial at a time: a heap of (end, robot) events,
    each robot's evaluation run alone; the independent statement of what the engine must do."""
    algo, cfg, p, k = spec.algo, spec.config, spec.population, spec.trials_per_step
    rngs = RunRngs.from_seed(spec.seed, spec.runs)
    state = algo.init(cfg, rngs, spec.steps)
    shape = (spec.runs, spec.steps, p, k)
    outcome, length, end_at = np.zeros(shape, np.int8), np.zeros(shape, np.int64), np.zeros(shape, np.int64)
    first = algo.ask(cfg, state, np.arange(spec.runs), rngs)
    be = make_backend("kinematic", cfg.task)
    trace = algo.trace_config(cfg)

    def evaluate(r, i, s, goal, hitch, tables, t0):
        res = run_trials(be, tables, goal, hitch, cfg.task, trace=trace)
        outcome[r, s, i], length[r, s, i] = res.outcome, res.length
        end_at[r, s, i] = t0 + np.cumsum(res.length)
        return res

    for r in range(spec.runs):
        one = rngs.subset([r])
        heap, told = [], {}
        for i in range(p):
            sl = slice(i * k, (i + 1) * k)
            res = evaluate(r, i, 0, first.goal[r, sl], first.hitch[r, sl], first.tables[r, sl], 0)
            told[i] = res
            heapq.heappush(heap, (int(end_at[r, 0, i, -1]), i, 0))
        while heap:
            t, i, s = heapq.heappop(heap)
            res = told[i]
            traces = None if res.traces is None else res.traces[None]
            told_i = Told(res.outcome[None], res.length[None], traces)
            algo.tell_robots(cfg, state, np.array([r]), np.array([i]), one, told_i, np.array([s == spec.steps - 1]))
            if s + 1 < spec.steps:
                a = algo.ask_robots(cfg, state, np.array([r]), np.array([i]), one)
                told[i] = evaluate(r, i, s + 1, a.goal[0], a.hitch[0], a.tables[0], t)
                heapq.heappush(heap, (int(end_at[r, s + 1, i, -1]), i, s + 1))
        algo.finish(cfg, state, np.array([r]), one)
    return outcome, length, end_at, algo.policies(cfg, state)


@pytest.mark.parametrize(
    "learner, over",
    [
        ("memetic", {}),
        ("memetic", {"imitated_score": "donor"}),
        ("ga", {"fitness_trials": 2}),
        ("ga", {}),
        ("ga", {"steady_state": "keep_if_top"}),
    ],
)
def test_engine_follows_the_fleet_clock_event_order(learner, over, monkeypatch):
    """Whatever the pool size and however often the events are handled while trials run
    (every control step, every 3, the default), the results are the one-robot-at-a-time event
    simulation's."""
    import memetic_mj.experiments.asynchronous as A

    spec = _spec(learner, schedule="async", **over)
    outcome, length, end_at, pol = _reference(spec)
    for pool, every in ((None, A.POLL_EVERY), (4, 1), (1, 3), (None, 1)):
        monkeypatch.setattr(A, "POLL_EVERY", every)
        be = make_backend("kinematic", spec.config.task)
        got = run_learner(spec, be, RunRngs.from_seed(spec.seed, spec.runs), pool_size=pool)
        assert_array_equal(got["outcome"], outcome)
        assert_array_equal(got["length"], length)
        for key in ("tables", "best"):
            assert_array_equal(got[key], pol[key])
    assert_array_equal(fleet_steps(length, "async")[1], end_at)  # the saved clock is the one events followed


COMPILED_CASES = [
    ("ga", {}),
    ("ga", {"steady_state": "keep_if_top"}),
    ("ga", {"fitness_trials": 3}),
    ("ga", {"population": 7, "elite_fraction": 0.3, "mutation_rate": 0.3}),
    ("ga", {"elite_fraction": 0.0, "fitness_bonus": 2.0}),
    ("ga", {"steady_state": "keep_if_top", "elite_fraction": 0.5, "fitness_trials": 2}),
    ("memetic", {}),
    ("memetic", {"imitated_score": "donor"}),
    ("memetic", {"imitated_score": "reset", "allele_bonus": 0.5}),
    ("memetic", {"imitate_before_flip": True}),
    ("memetic", {"imitate_before_flip": True, "imitated_score": "donor"}),
]


@pytest.mark.parametrize("learner, over", COMPILED_CASES)
def test_the_compiled_event_handler_is_the_learners_own_tell_and_ask(learner, over, monkeypatch):
    """A learner's compiled event handler gives the results of its ``tell_robots`` and
    ``ask_robots`` called one event at a time, and leaves every run's stream where they leave
    it, however few events' uniforms are drawn ahead (1: a run's draws run out at almost every
    event and the unused ones are given back)."""
    import memetic_mj.experiments.asynchronous as A

    spec = _spec(learner, runs=3, trials=12, schedule="async", **over)
    assert spec.algo.compiled_events(spec.config) is not None

    def run(fast: bool, per_draw: int = A.EVENTS_PER_DRAW):
        monkeypatch.setattr(A, "EVENTS_PER_DRAW", per_draw)
        if not fast:
            monkeypatch.setattr(type(spec.algo), "compiled_events", lambda self, cfg: None)
        rngs = RunRngs.from_seed(spec.seed, spec.runs)
        got = run_learner(spec, make_backend("kinematic", spec.config.task), rngs, pool_size=5)
        monkeypatch.undo()
        return got, rngs.state()

    want, want_streams = run(False)
    for per_draw in (A.EVENTS_PER_DRAW, 1):
        got, streams = run(True, per_draw)
        assert got.keys() == want.keys()
        for key in want:
            assert_array_equal(got[key], want[key], err_msg=key)
        assert streams == want_streams


def _clock(runs, p, k, steps, n_states, seeds, draws, rng):
    """An EventClock with one ended evaluation per run (robot ``robot[r]``, at step ``at[r]``),
    every other robot of the run still running with a later bound; run r's uniforms drawn
    from a Generator seeded ``seeds[r]``."""
    from memetic_mj.learners.base import EventClock

    robot = rng.integers(0, p, runs)
    at = rng.integers(0, steps, runs)
    at[:3] = steps - 1  # some runs' last evaluation: told, not asked again
    step = np.tile(at[:, None], (1, p))
    began = rng.integers(0, 50, (runs, p))
    key = (began + 100) * p + np.arange(p)
    end = rng.integers(0, 50, runs)
    key[np.arange(runs), robot] = end * p + robot
    pending = np.zeros((runs, p), bool)
    pending[np.arange(runs), robot] = True
    outcome = rng.integers(1, 4, runs * steps * p * k).astype(np.int8)
    u = np.stack([np.random.default_rng(sd).random(draws) for sd in seeds])
    n = runs * p
    clock = EventClock(
        key=key, pending=pending, outcome=outcome, length=np.ones_like(outcome, np.uint16), step=step, began=began,
        steps=steps, k=k, u=u, pos=np.zeros(runs, np.int64), fill=np.full(runs, draws, np.int64),
        starved=np.zeros(runs, bool), out_run=np.empty(n, np.int64), out_robot=np.empty(n, np.int64),
        out_goal=np.empty((n, k)), out_hitch=np.empty((n, k)), out_tables=np.empty((n, n_states), np.int8),
        n_out=np.zeros(1, np.int64), traces=rng.random((n * k, n_states)),
    )  # fmt: skip
    return clock, robot, end


@pytest.mark.parametrize("over", [{}, {"steady_state": "keep_if_top"}, {"fitness_trials": 2, "elite_fraction": 0.34}])
def test_the_compiled_ga_event_is_tell_robots_then_ask_robots_on_any_state(over):
    """On arbitrary states (fitness with ties, robots without a fitness holding one, some runs'
    last evaluation), one event per run through the compiled handler leaves the state, the
    clock and the next evaluations exactly as ``tell_robots`` then ``ask_robots`` do with the
    same streams, and uses exactly their draws."""
    rng = np.random.default_rng(5)
    runs, p, steps = 400, 6, 4
    spec = _spec("ga", runs=runs, trials=steps, population=p, schedule="async", **over)
    algo, cfg, k, n_states = spec.algo, spec.config, spec.trials_per_step, spec.config.task.n_states
    draws, handle = algo.compiled_events(cfg)
    seeds = rng.integers(0, 2**32, runs)
    clock, robot, end = _clock(runs, p, k, steps, n_states, seeds, draws + 3, rng)
    state = {
        "tables": rng.integers(0, 2, (runs, p, n_states)).astype(np.int8),
        "fitness": cfg.ga.fitness_bonus + rng.integers(0, k + 1, (runs, p)).astype(float),
        "evaluated": rng.random((runs, p)) < 0.7,
        "best": np.zeros((runs, n_states), np.int8),
    }
    want = {key: v.copy() for key, v in state.items()}
    at = clock.step[np.arange(runs), robot].copy()
    base = ((np.arange(runs) * steps + at) * p + robot) * k
    dest = base[:, None] + np.arange(k)
    streams = RunRngs([np.random.default_rng(sd) for sd in seeds])
    told = Told(clock.outcome[dest], clock.length[dest])
    last = at == steps - 1
    all_runs = np.arange(runs)
    algo.tell_robots(cfg, want, all_runs, robot, streams, told, last)
    more = np.flatnonzero(~last)
    ask = algo.ask_robots(cfg, want, more, robot[more], streams.subset(more))
    assert handle(cfg, state, clock) == runs
    for key in want:
        assert_array_equal(state[key], want[key], err_msg=key)
    n = int(clock.n_out[0])
    assert n == len(more)
    assert_array_equal(clock.out_run[:n], more)
    assert_array_equal(clock.out_robot[:n], robot[more])
    assert_array_equal(clock.out_goal[:n], ask.goal)
    assert_array_equal(clock.out_hitch[:n], ask.hitch)
    assert_array_equal(clock.out_tables[:n], ask.tables[:, 0])
    probe = np.stack([g.random(1) for g in streams.generators])[:, 0]  # each stream's next uniform ...
    assert_array_equal(probe, clock.u[all_runs, clock.pos])  # ... is the first the handler left unused
    assert_array_equal(clock.step[all_runs, robot], at + 1)
    assert_array_equal(clock.began[all_runs, robot], end)
    assert not clock.pending.any() and not clock.starved.any()
    assert_array_equal(clock.key[all_runs, robot], np.where(last, np.iinfo(np.int64).max, end * p + robot))


@pytest.mark.parametrize(
    "over",
    [{}, {"imitated_score": "donor"}, {"imitated_score": "reset", "allele_bonus": 0.3}, {"imitate_before_flip": True},
     {"imitate_before_flip": True, "imitated_score": "donor"}],
)  # fmt: skip
def test_the_compiled_memetic_event_is_tell_robots_then_ask_robots_on_any_state(over):
    """On arbitrary states (signed scores, ties, some runs' last trial), one event per run
    through the compiled handler leaves tables, scores, the clock and the next trials exactly
    as ``tell_robots`` then ``ask_robots`` do with the same streams, and uses their draws."""
    rng = np.random.default_rng(8)
    runs, p, steps = 300, 5, 4
    spec = _spec("memetic", runs=runs, trials=steps, population=p, schedule="async", **over)
    algo, cfg, n_states = spec.algo, spec.config, spec.config.task.n_states
    draws, handle = algo.compiled_events(cfg)
    seeds = rng.integers(0, 2**32, runs)
    clock, robot, end = _clock(runs, p, 1, steps, n_states, seeds, draws + 2, rng)
    scores = rng.random((runs, p, n_states)) * 1.4 - 0.2
    scores[rng.random(scores.shape) < 0.2] = 0.5  # ties
    state = {"tables": rng.integers(0, 2, (runs, p, n_states)).astype(np.int8), "scores": scores}
    want = {key: v.copy() for key, v in state.items()}
    all_runs = np.arange(runs)
    at = clock.step[all_runs, robot].copy()
    dest = ((all_runs * steps + at) * p + robot)[:, None]
    streams = RunRngs([np.random.default_rng(sd) for sd in seeds])
    told = Told(clock.outcome[dest], clock.length[dest], clock.traces[all_runs * p + robot][:, None])
    last = at == steps - 1
    algo.tell_robots(cfg, want, all_runs, robot, streams, told, last)
    more = np.flatnonzero(~last)
    ask = algo.ask_robots(cfg, want, more, robot[more], streams.subset(more))
    assert handle(cfg, state, clock) == runs
    for key in want:
        assert_array_equal(state[key], want[key], err_msg=key)
    n = int(clock.n_out[0])
    assert_array_equal(clock.out_run[:n], more)
    assert_array_equal(clock.out_robot[:n], robot[more])
    assert_array_equal(clock.out_goal[:n], ask.goal)
    assert_array_equal(clock.out_hitch[:n], ask.hitch)
    assert_array_equal(clock.out_tables[:n], ask.tables[:, 0])
    probe = np.stack([g.random(1) for g in streams.generators])[:, 0]
    assert_array_equal(probe, clock.u[all_runs, clock.pos])
    assert_array_equal(clock.key[all_runs, robot], np.where(last, np.iinfo(np.int64).max, end * p + robot))


def test_the_fleets_communication_and_splicing_variants_have_no_compiled_handler():
    """Memetic learning with a splicing variant or an imperfect channel runs tell_robots per
    pass (the compiled handler is the paper's splicing only)."""
    for over in ({"splicing": "region"}, {"donor_threshold": 0.5}, {"generalization": 0.1}):
        assert _spec("memetic", schedule="async", **over).algo.compiled_events(_spec("memetic", **over).config) is None
    cfg = dataclasses.replace(_spec("memetic").config, comms=dataclasses.replace(Config().comms, loss=0.5))
    assert _spec("memetic").algo.compiled_events(cfg) is None
    assert _spec("memetic").algo.compiled_events(_spec("memetic").config) is not None


def test_async_client_shares_an_engine_with_other_clients():
    from memetic_mj.engine.trials import Engine
    from memetic_mj.experiments.asynchronous import AsyncClient
    from memetic_mj.experiments.driver import LearnerClient

    a, g = _spec("memetic", schedule="async"), _spec("ga", fitness_trials=2)
    alone = [run_learner(s, make_backend("kinematic", s.config.task), RunRngs.from_seed(s.seed, s.runs)) for s in (a, g)]
    clients = [AsyncClient(a, RunRngs.from_seed(a.seed, a.runs)), LearnerClient(g, RunRngs.from_seed(g.seed, g.runs))]
    Engine(make_backend("kinematic", a.config.task), a.config.task, 7).run(clients)
    for client, want in zip(clients, alone, strict=True):
        got = client.arrays()
        for key in ("outcome", "length", "tables", "best"):
            assert_array_equal(got[key], want[key])


def test_async_results_do_not_depend_on_chunks():
    spec = _spec("memetic", runs=4, schedule="async")
    whole = run_learner(spec, make_backend("kinematic", spec.config.task), RunRngs.from_seed(spec.seed, 4))
    part = run_learner(spec, make_backend("kinematic", spec.config.task), RunRngs.from_seed(spec.seed, 4, subset=[2, 3]))
    assert_array_equal(part["outcome"], whole["outcome"][2:])
    assert_array_equal(part["scores"], whole["scores"][2:])


def test_schedule_is_validated():
    with pytest.raises(ConfigError, match="ga.schedule must be one of generational, async"):
        GAConfig(schedule="steady").validate()
    with pytest.raises(ConfigError, match="memetic.schedule must be one of generational, async, got ''"):
        MemeticConfig(schedule="").validate()


# -- asynchronous memetic learning: the imitation probabilities ------------------------------


def test_async_imitation_probabilities_on_a_hand_built_population():
    # one locus, three robots; robot 0 failed, scores 0.3, 0.6, 0.1 and alleles 0, 1, 0
    n = 200000  # independent replicas as runs
    tables = np.tile(np.array([0, 1, 0], np.int8)[None, :, None], (n, 1, 1))
    scores = np.tile(np.array([0.3, 0.6, 0.1])[None, :, None], (n, 1, 1))
    runs, robots = np.arange(n), np.zeros(n, np.int64)
    new, replace, donors = splice_robot(np.random.default_rng(0), tables, scores, runs, robots, np.ones(n, bool), 0.05)
    w = np.array([0.35, 0.65, 0.15])
    assert abs(replace.mean() - 0.7) < 4.5 * np.sqrt(0.21 / n)  # kept with probability s = 0.3
    counts = np.bincount(donors[replace], minlength=3)
    expected = replace.sum() * w / w.sum()  # the donor: score + 0.05, itself included
    assert ((counts - expected) ** 2 / expected).sum() < 13.8  # chi-square, 2 dof, p = 0.001
    assert_array_equal(new[:, 0], np.where(replace[:, 0] & (donors[:, 0] == 1), 1, 0))
    # a robot that succeeded never imitates, and a score of 1 is always kept
    new, replace, _ = splice_robot(np.random.default_rng(1), tables, scores, runs[:100], robots[:100], np.zeros(100, bool), 0.05)
    assert not replace.any() and (new == 0).all()
    full = scores.copy()
    full[:, 0] = 1.0
    sure = (tables[:100], full[:100], runs[:100], robots[:100], np.ones(100, bool), 0.05)
    _, replace, _ = splice_robot(np.random.default_rng(2), *sure)
    assert not replace.any()


def test_async_memetic_learns_first_then_imitates_from_the_current_population():
    # robot 1 of a 3-robot run fails: Eq. 3 then splicing with scores as they are now
    cfg = dataclasses.replace(Config(), memetic=MemeticConfig(population=3, schedule="async"))
    algo = _spec("memetic", schedule="async").algo
    state = {"tables": np.zeros((1, 3, 2), np.int8), "scores": np.zeros((1, 3, 2))}
    state["tables"][0, 2] = 1
    state["scores"][0, 2] = 1.0  # robot 2 is sure of allele 1 at both loci
    state["scores"][0, 1] = [0.2, 0.0]
    traces = np.array([[[0.5, 0.0]]])  # robot 1 visited locus 0: s = 0.2 - 0.5 -> flipped to 0.3
    told = Told(np.array([[2]]), np.array([[10]]), traces)
    rng = np.random.default_rng(3)
    algo.tell_robots(cfg, state, np.array([0]), np.array([1]), RunRngs([rng]), told, np.array([False]))
    rng2 = np.random.default_rng(3)
    keep = rng2.random(2) < np.array([0.3, 0.0])
    u = rng2.random(2)
    w = np.array([[0.05, 0.35, 1.05], [0.05, 0.05, 1.05]])  # donors' scores (robot 1 after Eq. 3) + 0.05
    donor = (np.cumsum(w, axis=1) <= (u * w.sum(axis=1))[:, None]).sum(axis=1)
    flipped = np.array([1, 0])  # locus 0 flipped by Eq. 3
    donor_allele = np.where(donor == 2, 1, np.where(donor == 1, flipped, 0))
    assert_array_equal(state["tables"][0, 1], np.where(keep, flipped, donor_allele))
    assert_allclose(state["scores"][0, 1], [0.3, 0.0])  # 'keep': its own score stays
    assert_array_equal(state["tables"][0, [0, 2]], [[0, 0], [1, 1]])  # nobody else changes
    assert rng.random() == rng2.random()  # 2 L uniforms for the robot, drawn in one call


# -- the steady-state GA ---------------------------------------------------------------------


def test_keep_if_top_keeps_an_elite_and_every_tie_at_the_top():
    cfg = GAConfig(population=10, steady_state="keep_if_top")  # one elite (10%)
    tables = np.random.default_rng(5).integers(0, 2, (1, 10, 16)).astype(np.int8)  # ten different tables
    fitness = np.array([[1.25, 0.25, 3.25, 0.25, 1.25, 0.25, 0.25, 2.25, 0.25, 0.25]])
    evaluated = np.ones((1, 10), bool)
    many = np.repeat(tables, 200, axis=0), np.repeat(fitness, 200, axis=0), np.repeat(evaluated, 200, axis=0)
    nxt, elite = steady_state_replace(np.random.default_rng(0), *many, np.full(200, 2), cfg)
    assert elite.all() and (nxt == tables[0, 2]).all()  # its own table, never a child
    # the second best is not an elite with one elite place
    _, elite = steady_state_replace(np.random.default_rng(0), tables, fitness, evaluated, np.array([7]), cfg)
    assert not elite[0]
    # ties at the top are all kept
    tie = fitness.copy()
    tie[0, 7] = 3.25
    _, elite = steady_state_replace(np.random.default_rng(0), tables, tie, evaluated, np.array([7]), cfg)
    assert elite[0]


@pytest.mark.parametrize(("rule", "ties"), [("keep_if_top", 0), ("matched", 10)])
def test_steady_state_draws_ties_then_two_parents_two_cuts_and_one_uniform_per_locus(rule, ties):
    g = np.random.default_rng(8)
    tables, fitness = g.integers(0, 2, (2, 10, 16)).astype(np.int8), g.random((2, 10)) + 0.25
    rngs, ref = RunRngs.from_seed(3, 2), RunRngs.from_seed(3, 2)
    cfg = GAConfig(population=10, steady_state=rule)
    steady_state_replace(rngs, tables, fitness, np.ones((2, 10), bool), np.array([1, 4]), cfg)
    for a, b in zip(rngs.generators, ref.generators, strict=True):
        b.random(ties + 2 + 2 + 16)
        assert a.random() == b.random()


def test_matched_keeps_exactly_the_elite_count_ties_broken_from_the_stream():
    cfg = GAConfig(population=10)  # matched, one elite place
    tables = np.random.default_rng(5).integers(0, 2, (1, 10, 16)).astype(np.int8)
    fitness = np.array([[1.25, 0.25, 3.25, 0.25, 1.25, 0.25, 0.25, 3.25, 0.25, 0.25]])  # 2 and 7 tie at the top
    evaluated = np.ones((1, 10), bool)
    n = 4000
    many = np.repeat(tables, n, axis=0), np.repeat(fitness, n, axis=0), np.repeat(evaluated, n, axis=0)
    nxt, elite = steady_state_replace(np.random.default_rng(0), *many, np.full(n, 7), cfg)
    assert abs(elite.mean() - 0.5) < 0.03  # one place for two tied robots: half the time
    assert (nxt[elite] == tables[0, 7]).all()
    # the tie is broken by the uniforms the run's stream gives first: robot 7 wins where its is lower
    tie = np.random.default_rng(0).random((n, 10))
    assert_array_equal(elite, tie[:, 7] < tie[:, 2])
    # an unevaluated robot does not hold a place, however high its stale fitness
    ev = evaluated.copy()
    ev[0, 2] = False
    _, elite = steady_state_replace(np.random.default_rng(1), tables, fitness, ev, np.array([7]), cfg)
    assert elite[0]
    # two places (P = 20): the robot third by fitness is not kept, the second is
    cfg20 = GAConfig(population=20)
    f20 = np.concatenate([fitness, np.full((1, 10), 0.25)], axis=1)
    t20 = np.concatenate([tables, tables], axis=1)
    for robot, kept in ((0, False), (2, True)):
        _, elite = steady_state_replace(np.random.default_rng(2), t20, f20, np.ones((1, 20), bool), np.array([robot]), cfg20)
        assert elite[0] == kept


@pytest.mark.parametrize("rule", ["matched", "keep_if_top"])
def test_a_replaced_robots_child_carries_no_fitness_under_matched_only(rule):
    cfg = dataclasses.replace(Config(), ga=GAConfig(population=10, schedule="async", steady_state=rule))
    algo = _spec("ga", schedule="async").algo
    rngs = RunRngs.from_seed(0, 1)
    state = algo.init(cfg, rngs, 5)
    state["fitness"][0] = 1.25
    state["evaluated"][0] = True  # every robot has succeeded once
    told = Told(np.array([[2]], np.int8), np.array([[10]]))  # robot 4 fails: not an elite under either rule
    algo.tell_robots(cfg, state, np.array([0]), np.array([4]), rngs, told, np.array([False]))
    if rule == "matched":
        assert not state["evaluated"][0, 4] and state["fitness"][0, 4] == 0.0
    else:  # the second wave's rule: the child keeps its predecessor's fitness
        assert state["evaluated"][0, 4] and state["fitness"][0, 4] == 0.25
    assert state["evaluated"][0, :4].all() and state["evaluated"][0, 5:].all()
    # the robot's last evaluation is never followed by a replacement: its fitness stays
    told = Told(np.array([[2]], np.int8), np.array([[10]]))
    algo.tell_robots(cfg, state, np.array([0]), np.array([5]), rngs, told, np.array([True]))
    assert state["evaluated"][0, 5] and state["fitness"][0, 5] == 0.25


def test_async_ga_marks_a_robot_evaluated_once_it_has_a_fitness():
    cfg = dataclasses.replace(Config(), ga=GAConfig(population=3, schedule="async", steady_state="keep_if_top"))
    algo = _spec("ga", schedule="async").algo
    rngs = RunRngs.from_seed(0, 2)
    state = algo.init(cfg, rngs, 5)
    assert not state["evaluated"].any()
    told = Told(np.array([[1], [2]], np.int8), np.array([[10], [12]]))  # run 0's robot 2 succeeds, run 1's robot 0 fails
    algo.tell_robots(cfg, state, np.array([0, 1]), np.array([2, 0]), rngs, told, np.array([False, False]))
    assert_array_equal(state["evaluated"], [[False, False, True], [True, False, False]])
    assert_allclose(state["fitness"], [[0, 0, 1.25], [0.25, 0, 0]])


@pytest.mark.parametrize("rule", ["matched", "keep_if_top"])
def test_steady_state_child_comes_from_roulette_parents_among_the_evaluated(rule):
    cfg = GAConfig(population=10, mutation_rate=0.0, steady_state=rule)
    n, loci = 20000, 8
    tables = np.zeros((n, 10, loci), np.int8)
    tables[:, 3] = 1  # robot 3's table is all 1, robot 5's all 0, the others 0 too
    fitness = np.zeros((n, 10))
    fitness[:, 3], fitness[:, 5], fitness[:, 9] = 3.25, 1.25, 9.0
    evaluated = np.zeros((n, 10), bool)
    evaluated[:, [3, 5]] = True  # robot 9 has not completed an evaluation: no say
    tables[:, 9] = 1
    robots = np.full(n, 5)
    nxt, elite = steady_state_replace(np.random.default_rng(4), tables, fitness, evaluated, robots, cfg)
    assert not elite.any()  # robot 3 ranks higher, and there is one elite place
    ones = nxt.sum(axis=1)
    # parents: 3 with p = 3.25 / 4.5, 5 with p = 1.25 / 4.5; child = p1 outside the cut, p2 inside
    p3 = 3.25 / 4.5
    both3, both5 = (ones == loci).mean(), (ones == 0).mean()
    assert abs(both3 - p3**2) < 0.015 and abs(both5 - (1 - p3) ** 2) < 0.015
    # a mixed child is the first parent's table outside the cut [a, b), 1 <= a < b <= L - 1, and
    # the second's inside: both ends come from the first parent, one run from the second
    mixed = nxt[(ones > 0) & (ones < loci)]
    assert len(mixed) > 0.3 * n
    assert_array_equal(mixed[:, 0], mixed[:, -1])
    assert ((np.diff(mixed.astype(int), axis=1) != 0).sum(axis=1) == 2).all()
    assert abs(mixed[:, 0].mean() - 0.5) < 0.02  # (3, 5) and (5, 3) are equally likely


@pytest.mark.parametrize("mode", ["keep", "donor", "reset"])
def test_async_imitated_score_modes(mode):
    n = 4000  # replicas as runs; robot 0 fails with score 0.4 at the one locus, robot 1 holds allele 1 at 0.9
    cfg = dataclasses.replace(Config(), memetic=MemeticConfig(population=2, schedule="async", imitated_score=mode))
    algo = _spec("memetic", schedule="async").algo
    state = {"tables": np.tile(np.array([0, 1], np.int8)[None, :, None], (n, 1, 1))}
    state["scores"] = np.tile(np.array([0.4, 0.9])[None, :, None], (n, 1, 1))
    told = Told(np.full((n, 1), 2, np.int8), np.full((n, 1), 10), np.zeros((n, 1, 1)))  # no trace: Eq. 3 changes nothing
    algo.tell_robots(cfg, state, np.arange(n), np.zeros(n, np.int64), np.random.default_rng(6), told, np.zeros(n, bool))
    took = state["tables"][:, 0, 0] == 1
    assert abs(took.mean() - 0.6 * 0.95 / 1.4) < 0.03  # not kept (0.6), then robot 1 (0.95 of 1.4)
    assert_allclose(state["scores"][took, 0, 0], {"keep": 0.4, "reset": 0.0, "donor": 0.9}[mode])
    own = state["scores"][~took, 0, 0]  # kept (0.4), or copied from itself: 0.4, its own 0.4, or 0
    if mode == "reset":
        assert set(np.round(own, 6)) == {0.0, 0.4}
    else:
        assert_allclose(own, 0.4)
    assert_allclose(state["scores"][:, 1, 0], 0.9)


def test_async_imitation_before_the_flip_never_keeps_a_negative_score():
    n = 4000
    over = MemeticConfig(population=2, schedule="async", imitate_before_flip=True)
    cfg = dataclasses.replace(Config(), memetic=over)
    algo = _spec("memetic", schedule="async").algo
    state = {"tables": np.tile(np.array([0, 1], np.int8)[None, :, None], (n, 1, 1))}
    state["scores"] = np.tile(np.array([0.2, 0.9])[None, :, None], (n, 1, 1))
    told = Told(np.full((n, 1), 2, np.int8), np.full((n, 1), 10), np.full((n, 1, 1), 0.5))  # signed 0.2 - 0.5 = -0.3
    algo.tell_robots(cfg, state, np.arange(n), np.zeros(n, np.int64), np.random.default_rng(7), told, np.zeros(n, bool))
    took = state["tables"][:, 0, 0] == 1
    assert abs(took.mean() - 0.95) < 0.015  # always replaced; donors weighted 0 + 0.05 (itself) and 0.9 + 0.05
    assert_allclose(state["scores"][:, 0, 0], 0.3)  # 'keep': its own |s|, not flipped back
    assert (state["tables"][~took, 0, 0] == 0).all()  # its own pre-flip allele, copied from itself
    # a success is never imitated; its signed score saturates at 1 as Eq. 3's does
    state = {"tables": np.zeros((1, 2, 1), np.int8), "scores": np.array([[[0.9], [0.0]]])}
    told = Told(np.full((1, 1), 1, np.int8), np.full((1, 1), 10), np.full((1, 1, 1), 0.5))
    algo.tell_robots(cfg, state, np.array([0]), np.array([0]), np.random.default_rng(7), told, np.array([False]))
    assert_allclose(state["scores"][0, 0], [1.0])


def test_async_ga_best_is_the_fittest_robot_at_the_end():
    algo = _spec("ga", schedule="async").algo
    cfg = dataclasses.replace(Config(), ga=GAConfig(population=3, schedule="async"))
    state = {
        "tables": np.arange(2 * 3 * 4).reshape(2, 3, 4).astype(np.int8),
        "fitness": np.array([[0.25, 1.25, 0.25], [2.25, 0.25, 1.25]]),
    }
    state["best"] = np.zeros((2, 4), np.int8)
    algo.finish(cfg, state, np.array([0, 1]), RunRngs([np.random.default_rng(0), np.random.default_rng(1)]))
    assert_array_equal(state["best"], [state["tables"][0, 1], state["tables"][1, 0]])


def test_async_ga_keeps_a_robots_table_after_its_last_evaluation():
    algo = _spec("ga", schedule="async").algo
    cfg = dataclasses.replace(Config(), ga=GAConfig(population=10, schedule="async", mutation_rate=1.0))
    rngs = RunRngs([np.random.default_rng(0), np.random.default_rng(1)])
    state = algo.init(cfg, rngs, 5)
    state["evaluated"][:] = True
    state["fitness"][:] = 5.25  # everyone ranks above the robot about to report 0 successes
    before = state["tables"].copy()
    told = Told(np.full((2, 1), 2, np.int8), np.full((2, 1), 10))
    algo.tell_robots(cfg, state, np.array([0, 1]), np.array([3, 3]), rngs, told, np.array([True, False]))
    assert_array_equal(state["tables"][0], before[0])  # run 0: robot 3's last evaluation, no replacement
    assert (state["tables"][1, 3] != before[1, 3]).any()  # run 1: replaced (mutation flips every allele)
    assert state["fitness"][0, 3] == 0.25 and state["evaluated"][0, 3]  # run 0 keeps its robot's fitness
    assert not state["evaluated"][1, 3]  # run 1's untested child has none
