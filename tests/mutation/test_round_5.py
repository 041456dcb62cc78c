"""Round 5: tests against survivors of the mutation run resumed in the fifth wave's fourth session
(see test_round_1.py's doc: a file here is added, then never edited).

Checks on their boundary: runs that all sit exactly on a threshold or on an equivalence margin
(every value exactly representable, no variance, so the interval is the point itself). The claim
is false there ("mean > t" with mean t; |A - B| < margin with |A - B| the margin), and the whole
interval says so: the verdict is "contradicted", on both sides of an equivalence margin."""

import dataclasses

import numpy as np
import pytest

from memetic_mj.analysis import claims as claims_mod
from memetic_mj.learners import Config

# Rewritten in the fourth wave (the one edit of this file): these two pinned the third wave's
# rule that runs all exactly on a threshold or a margin, with no variance, are *contradicted* by
# their point interval. A zero-variance sample now decides nothing (issue "Decide the paper on
# the rig"); the boundary itself is pinned in tests/test_claims.py on runs that vary.


@pytest.mark.parametrize("t", [0.5, 0.75])
def test_runs_exactly_at_a_threshold_decide_nothing_without_spread(t):
    from test_claims import PAPER, STUDY, world

    from memetic_mj.analysis.checks import Context

    e = world(Config().validate(), dict(PAPER, rl=lambda x: np.full(x.shape, t)))["rl"]
    check = dataclasses.replace(STUDY.claims[0].checks[0], threshold=t)
    v = np.full(len(claims_mod.value(e, check.axis, 500, check.window)), t)
    c = claims_mod._threshold(e, v, check, "trial 500", "RL", Context(STUDY.power))
    assert c["verdict"] == claims_mod.NOT_RESOLVED and "no spread" in c["why"]
    assert (c["lower_bound"], c["upper_bound"]) == (t, t) and "runs_needed" not in c
    assert c["first_window_reaching_threshold"] == check.window  # reaching is >=: every window reaches it


@pytest.mark.parametrize(("a", "b"), [(0.75, 0.5), (0.25, 0.5)], ids=["at +margin", "at -margin"])
def test_a_difference_exactly_on_the_equivalence_margin_without_spread_decides_nothing(a, b):
    from memetic_mj.analysis.checks import Context

    c = claims_mod._equivalence(np.full(10, a), np.full(10, b), "A - B", "here", 0.25, 0.05, Context(0.8))
    assert c["ci"] == [a - b, a - b] and c["verdict"] == claims_mod.NOT_RESOLVED and c["why"]
    # with spread, a difference well beyond the margin is contradicted and one well inside holds
    rng = np.random.default_rng(0)
    noise = rng.normal(0, 0.01, 300)
    far = claims_mod._equivalence(a + noise, np.full(300, b), "A - B", "here", 0.125, 0.05, Context(0.8))
    near = claims_mod._equivalence(a + noise, np.full(300, b), "A - B", "here", 0.375, 0.05, Context(0.8))
    assert far["verdict"] == claims_mod.CONTRADICTED and near["verdict"] == claims_mod.HOLDS


def test_sarsa_starts_each_asked_run_afresh_and_leaves_the_others(cfg):
    """ask: the asked runs' traces are cleared and their per-step uniforms are their streams' next
    draws after the start angles; the runs not asked keep both."""
    from memetic_mj.learners.sarsa import LEARNER as SARSA
    from memetic_mj.rig.task import sample_start
    from memetic_mj.rng import RunRngs, uniform

    state = SARSA.init(cfg, [None] * 3, steps=1)
    state["z"][:], state["u"][:] = 0.5, -1.0
    runs = np.array([0, 2])
    ask = SARSA.ask(cfg, state, runs, RunRngs.from_seed(7, 3, subset=[0, 2]))
    twin = RunRngs.from_seed(7, 3, subset=[0, 2])
    goal, hitch = sample_start(twin, (2, 1), cfg.task)
    np.testing.assert_array_equal(ask.goal, goal)
    np.testing.assert_array_equal(ask.hitch, hitch)
    assert ask.tables is None
    np.testing.assert_array_equal(state["u"][runs], uniform(twin, (2, cfg.task.max_steps, 2)))
    assert (state["z"][runs] == 0).all() and (state["z"][1] == 0.5).all() and (state["u"][1] == -1).all()


def test_sarsa_updates_only_the_runs_whose_trial_took_a_step(cfg):
    """tell: the terminal update (target = the reward, Q(S', .) = 0) of each run's last pair, for
    every run whose trial took at least one step (one step is enough); a trial of no steps has
    no pair, so its run's values stay as they are."""
    from memetic_mj.learners.base import Told
    from memetic_mj.learners.sarsa import LEARNER as SARSA
    from memetic_mj.learners.sarsa import SarsaConfig
    from memetic_mj.rig.task import LEFT, RIGHT, Outcome

    c = dataclasses.replace(cfg, sarsa=SarsaConfig(alpha=0.5, lam=0.5, epsilon=0.0, gamma=1.0))
    state = SARSA.init(c, [None] * 3, steps=1)
    state["prev_state"][:], state["prev_action"][:] = [[3], [4], [5]], [RIGHT, LEFT, RIGHT]
    told = Told(np.array([[Outcome.SUCCESS], [Outcome.JACKKNIFE], [Outcome.SUCCESS]], np.int8), np.array([[0], [1], [2]]))
    SARSA.tell(c, state, np.arange(3), None, told, last=False)
    want = np.zeros_like(state["q"])
    want[1, 4, LEFT], want[2, 5, RIGHT] = 0.5 * (-1 - 0), 0.5 * (1 - 0)
    np.testing.assert_array_equal(state["q"], want)


def test_a_compiled_memetic_event_waits_for_all_its_draws():
    """An event of the paper's splicing draws 2 uniforms per locus and 2 start angles: a run with
    one uniform fewer left is starved and left alone, one with exactly that many goes."""
    from numpy.testing import assert_array_equal
    from test_async import _clock, _spec

    rng = np.random.default_rng(8)
    spec = _spec("memetic", runs=4, trials=3, population=5, schedule="async")
    algo, cfg, n_states = spec.algo, spec.config, spec.config.task.n_states
    draws, handle = algo.compiled_events(cfg)
    assert draws == 2 * n_states + 2
    clock, robot, _ = _clock(4, 5, 1, 3, n_states, [1, 2, 3, 4], draws, rng)
    clock.fill[:] = [draws, draws - 1, draws, draws - 1]
    state = {"tables": np.zeros((4, 5, n_states), np.int8), "scores": np.zeros((4, 5, n_states))}
    before = clock.step.copy()
    assert handle(cfg, state, clock) == 2
    assert_array_equal(clock.starved, [False, True, False, True])
    assert_array_equal(clock.step == before, [[j != robot[r] or r % 2 == 1 for j in range(5)] for r in range(4)])


def test_the_ga_refuses_the_channels_settings_and_an_asynchronous_neighbourhood(cfg):
    """The GA reads comms.topology only: a bandwidth, loss or latency is refused, and so is the
    neighbourhood GA on the asynchronous schedule; the neighbourhood GA on generations and the
    asynchronous GA of the whole fleet are accepted."""
    from memetic_mj.config import ConfigError
    from memetic_mj.learners.comms import CommsConfig
    from memetic_mj.learners.genetic import LEARNER as GA

    channel = "comms.bandwidth, comms.loss and comms.latency apply to memetic learning; the GA reads comms.topology only"
    hood = "the neighbourhood GA (comms.topology other than 'all') runs on the generational schedule only"
    ga_async = dataclasses.replace(cfg.ga, schedule="async")
    ring = CommsConfig(topology="ring", neighbours=2)
    for comms, ga, message in [
        (CommsConfig(bandwidth=2), cfg.ga, channel),
        (CommsConfig(loss=0.25), ga_async, channel),
        (CommsConfig(latency=3), cfg.ga, channel),
        (ring, ga_async, hood),
    ]:
        with pytest.raises(ConfigError) as e:
            GA.check_budget(dataclasses.replace(cfg, comms=comms.validate(), ga=ga), 100)
        assert str(e.value) == message
    GA.check_budget(dataclasses.replace(cfg, comms=ring.validate()), 100)
    GA.check_budget(dataclasses.replace(cfg, ga=ga_async), 100)


@pytest.mark.parametrize("exact", [True, False], ids=["compiled", "numpy"])
def test_the_kinematic_backend_shows_each_step_to_its_observers(cfg, exact):
    """Observers see every control step of the rigs stepped (their ids, and a bool flag per rig,
    never set on this backend), on the compiled step and on its NumPy twin; both paths observe
    the same outcomes and states."""
    from numpy.testing import assert_array_equal

    from memetic_mj.rig import make_backend
    from memetic_mj.rig.observers import BackendObserver
    from memetic_mj.rig.task import sample_start, start_pose

    class Seen(BackendObserver):
        def __init__(self):
            self.steps = []

        def on_step(self, backend, ids, diverged):
            self.steps.append((backend, np.array(ids), np.array(diverged)))

    task, rng = cfg.task, np.random.default_rng(5)
    be, twin = make_backend("kinematic", task), make_backend("kinematic", task)
    be.exact = exact
    seen = be.add_observer(Seen())
    for b in (be, twin):
        b.allocate(40)
    g, h = sample_start(rng, (40,), task)
    h[10:15] = np.radians(task.max_hitch_angle_deg) * 1.25  # jackknifed
    g[15:20] = -np.radians(task.max_goal_angle_deg) * 1.25  # the goal missed
    near = dataclasses.replace(task, start_distance_m=task.goal_radius_m / 2)  # at the goal
    for b in (be, twin):
        b.reset(np.arange(40), start_pose(g, h, b.geometry_of(np.arange(40)), task))
        b.reset(np.arange(10), start_pose(g[:10], h[:10], b.geometry_of(np.arange(10)), near))
    codes, _ = twin.observe_states(np.arange(40))
    assert len(set(codes.tolist())) == 4  # success, jackknife, missed goal, still running
    for got, want in zip(be.observe_states(np.arange(40)), twin.observe_states(np.arange(40)), strict=True):
        assert_array_equal(got, want)
    steps = [np.sort(rng.choice(40, 25, replace=False)) for _ in range(3)]
    for ids in steps:
        actions = rng.integers(0, 2, len(ids)).astype(np.int8)
        out = be.step_actions(ids, actions)
        twin.step_actions(ids, actions)
        assert out.dtype == np.bool_ and not out.any()
    assert [s[0] for s in seen.steps] == [be] * 3
    for (_, ids, diverged), want in zip(seen.steps, steps, strict=True):
        assert_array_equal(ids, want)
        assert diverged.dtype == np.bool_ and diverged.shape == want.shape and not diverged.any()
    for got, want in zip(be.observe_states(np.arange(40)), twin.observe_states(np.arange(40)), strict=True):
        assert_array_equal(got, want)


@pytest.mark.parametrize("traces", [False, True], ids=["no traces", "RL traces"])
def test_a_trial_whose_simulation_diverges_ends_there_as_diverged(cfg, traces):
    """The engine's generic step (a backend whose step does not compile into the pass, as
    MuJoCo's): a rig flagged diverged by its step ends its trial at that step as DIVERGED, with
    that step's length; every other trial is what it is without the flag."""
    from numpy.testing import assert_array_equal

    from memetic_mj.engine.trials import run_trials
    from memetic_mj.learners.base import random_tables
    from memetic_mj.rig import make_backend
    from memetic_mj.rig.kinematic import KinematicBackend
    from memetic_mj.rig.task import Outcome, sample_start

    class Generic(KinematicBackend):
        def fused_state(self):
            return None

    class Diverging(Generic):
        """Slots 0, 5, 10, ... diverge at their third step."""

        def allocate(self, n):
            super().allocate(n)
            self.count = np.zeros(n, np.int64)

        def step_actions(self, ids, actions):
            diverged = super().step_actions(ids, actions)
            self.count[ids] += 1
            return diverged | ((self.count[ids] == 3) & (ids % 5 == 0))

    task, rng = cfg.task, np.random.default_rng(6)
    n = 60
    tables = random_tables(rng, (n, task.n_states))
    g, h = sample_start(rng, (n,), task)
    trace = cfg.rl if traces else None
    geom = make_backend("kinematic", task).geom
    base = run_trials(Generic(task, geom), tables, g, h, task, trace)
    got = run_trials(Diverging(task, geom), tables, g, h, task, trace)
    hit = (np.arange(n) % 5 == 0) & (base.length >= 3)
    assert hit.sum() >= 8
    assert (got.outcome[hit] == Outcome.DIVERGED).all() and (got.length[hit] == 3).all()
    assert_array_equal(got.outcome[~hit], base.outcome[~hit])
    assert_array_equal(got.length[~hit], base.length[~hit])
    if traces:
        assert_array_equal(got.traces[~hit], base.traces[~hit])


# every range the learners' settings are checked against: (section, field, lo, hi, interval as
# the message shows it, integer); an open end is the interval's round bracket
RANGES = [
    ("rl", "increment", 0, 1, "(0, 1]", False),
    ("rl", "decay", 0, 1, "(0, 1]", False),
    ("ga", "population", 2, 100_000, "[2, 100000]", True),
    ("ga", "fitness_trials", 1, 100_000, "[1, 100000]", True),
    ("ga", "fitness_bonus", 0, 1e6, "(0, 1e+06]", False),
    ("ga", "elite_fraction", 0, 1, "[0, 1)", False),
    ("ga", "mutation_rate", 0, 1, "[0, 1]", False),
    ("memetic", "population", 2, 100_000, "[2, 100000]", True),
    ("memetic", "allele_bonus", 0, 1e6, "(0, 1e+06]", False),
    ("memetic", "donor_threshold", -1, 1, "[-1, 1]", False),
    ("memetic", "build_scale", 0, 1e6, "[0, 1e+06]", False),
    ("memetic", "generalization", 0, 1, "[0, 1]", False),
    ("comms", "neighbours", 1, 100_000, "[1, 100000]", True),
    ("comms", "range_m", 0, 1e6, "[0, 1e+06]", False),
    ("comms", "yard_spacing_m", 0, 1e6, "(0, 1e+06]", False),
    ("comms", "bandwidth", 0, 1_000_000, "[0, 1e+06]", True),
    ("comms", "loss", 0, 1, "[0, 1)", False),
    ("comms", "latency", 0, 1000, "[0, 1000]", True),
    ("sarsa", "alpha", 0, 1, "(0, 1]", False),
    ("sarsa", "lam", 0, 1, "[0, 1]", False),
    ("sarsa", "epsilon", 0, 1, "[0, 1]", False),
    ("sarsa", "gamma", 0, 1, "(0, 1]", False),
]


def _check(cfg, section, **values):
    """The section's settings with ``values``, validated: None if accepted, else the message."""
    from memetic_mj.config import ConfigError

    try:
        dataclasses.replace(getattr(cfg, section), **values).validate()
    except ConfigError as e:
        return str(e)
    return None


@pytest.mark.parametrize(("section", "field", "lo", "hi", "interval", "integer"), RANGES, ids=[f"{r[0]}.{r[1]}" for r in RANGES])
def test_each_learner_setting_is_checked_at_its_exact_limits_with_its_message(cfg, section, field, lo, hi, interval, integer):
    """Both ends of each range, on both sides: the end itself is accepted where the interval is
    closed and refused where it is open, the nearest value outside is refused; the message names
    the setting, the interval and the value. A wrong type and a non-finite number are refused."""
    name = f"{section}.{field}"
    outside = [lo - 1, hi + 1] if integer else [float(np.nextafter(lo, -np.inf)), float(np.nextafter(hi, np.inf))]
    inside = [lo, hi] if integer else [float(np.nextafter(lo, np.inf)), float(np.nextafter(hi, -np.inf))]
    if interval.startswith("("):
        outside.append(lo)
    else:
        inside.append(lo)
    if interval.endswith(")"):
        outside.append(hi)
    else:
        inside.append(hi)
    for v in inside:
        assert _check(cfg, section, **{field: v}) is None, (name, v)
    for v in outside:
        assert _check(cfg, section, **{field: v}) == f"{name} must be in {interval}, got {v!r}"
    kind = "an integer" if integer else "a number"
    for v in [True, "1", None] + ([1.5] if integer else []):
        assert _check(cfg, section, **{field: v}) == f"{name} must be {kind}, got {v!r}"
    if not integer:
        for v in (float("nan"), float("inf")):
            assert _check(cfg, section, **{field: v}) == f"{name} must be a finite number, got {v!r}"


CHOICES = [
    ("rl", "mode", ["every_step", "on_entry"], "rl.mode must be 'every_step' or 'on_entry', got 'x'"),
    ("ga", "schedule", ["generational", "async"], "ga.schedule must be one of generational, async, got 'x'"),
    ("ga", "steady_state", ["matched", "keep_if_top"], "ga.steady_state must be one of matched, keep_if_top, got 'x'"),
    (
        "memetic",
        "imitated_score",
        ["keep", "donor", "reset"],
        "memetic.imitated_score must be 'keep', 'donor' or 'reset', got 'x'",
    ),  # noqa: E501
    ("memetic", "schedule", ["generational", "async"], "memetic.schedule must be one of generational, async, got 'x'"),
    ("memetic", "splicing", ["cell", "region"], "memetic.splicing must be one of cell, region, got 'x'"),
    ("comms", "topology", ["all", "ring", "random", "range"], "comms.topology must be one of all, ring, random, range, got 'x'"),
]


@pytest.mark.parametrize(("section", "field", "ok", "message"), CHOICES, ids=[f"{c[0]}.{c[1]}" for c in CHOICES])
def test_each_learner_choice_accepts_its_values_only(cfg, section, field, ok, message):
    for v in ok:
        assert _check(cfg, section, **{field: v}) is None, (field, v)
    assert _check(cfg, section, **{field: "x"}) == message
    assert _check(cfg, section, **{field: ok[0].upper()}) == message.replace("'x'", repr(ok[0].upper()))


def test_the_combinations_the_settings_refuse(cfg):
    """An odd neighbourhood on a ring (half on each side), a non-boolean imitate_before_flip, and
    imitate_before_flip with any splicing variant; each alone is accepted."""
    odd = "comms.neighbours must be even on a ring (half on each side), got 3"
    assert _check(cfg, "comms", topology="ring", neighbours=3) == odd
    assert _check(cfg, "comms", topology="ring", neighbours=2) is None
    assert _check(cfg, "comms", topology="all", neighbours=3) is None
    assert _check(cfg, "memetic", imitate_before_flip=1) == "memetic.imitate_before_flip must be true or false, got 1"
    assert _check(cfg, "memetic", imitate_before_flip=True) is None
    ablation = (
        "memetic.imitate_before_flip is an ablation of the paper's splicing: it does not combine with "
        "memetic.splicing, donor_threshold, build_scale or generalization"
    )
    for variant in ({"splicing": "region"}, {"donor_threshold": 0.0}, {"build_scale": 1.0}, {"generalization": 0.5}):
        assert _check(cfg, "memetic", imitate_before_flip=True, **variant) == ablation
        assert _check(cfg, "memetic", **variant) is None
