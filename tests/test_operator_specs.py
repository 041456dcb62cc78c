"""Specifications of the pure operators that the distribution tests leave open: exact draw
order (what makes results reproducible), dtypes, boundaries of the paper's inequalities, and
the shapes of what is saved. Written against surviving mutants of `make mutants`."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from memetic_mj.analysis.curves import curve, mean_ci95, rl_curve
from memetic_mj.analysis.stats import bootstrap_diff, bootstrap_lower_bound
from memetic_mj.config import ConfigError, TaskConfig
from memetic_mj.engine.eligibility import SlotTraces, TraceConfig, apply_feedback, trace_reference
from memetic_mj.learners.base import Told
from memetic_mj.learners.genetic import LEARNER as GA
from memetic_mj.learners.genetic import GAConfig, crossover_points, mutate, next_generation, select_elites
from memetic_mj.learners.memetic import LEARNER as MEMETIC
from memetic_mj.learners.memetic import MemeticConfig, imitate
from memetic_mj.rig.task import Outcome, classify, goal_angle, goal_distance, sample_start


# -- draw order: each operator consumes exactly the uniforms its docstring implies ---------------
def _consumed(fn, rng):
    """How many doubles ``fn(rng)`` drew from ``rng``."""
    probe = np.random.default_rng(0)
    probe.bit_generator.state = rng.bit_generator.state
    fn(rng)
    n = 0
    while probe.bit_generator.state != rng.bit_generator.state:
        probe.random()
        n += 1
        assert n < 10**6
    return n


def test_start_states_are_the_next_two_uniforms():
    task = TaskConfig()
    g, h = sample_start(np.random.default_rng(1), (3,), task)
    u = np.random.default_rng(1).random((3, 2))
    assert_allclose(g, math.radians(15) * (2 * u[:, 0] - 1))
    assert_allclose(h, math.radians(45) * (2 * u[:, 1] - 1))


def test_ga_operators_draw_order():
    cfg = GAConfig(population=10)
    tables = np.zeros((1, 10, 8), np.int8)
    fit = np.linspace(0.25, 3, 10)[None]
    # ties 10, parents 2 x 5 pairs, cuts 5 x 2, mutation 9 children x 8 loci
    assert _consumed(lambda r: next_generation(r, tables, fit, cfg), np.random.default_rng(3)) == 10 + 10 + 10 + 72
    a, b = crossover_points(np.random.default_rng(4), (5,), 8)
    u = np.random.default_rng(4).random((5, 2))
    a0, b0 = np.floor(u[:, 0] * 7).astype(int) + 1, np.floor(u[:, 1] * 6).astype(int) + 1
    b0 = np.where(b0 >= a0, b0 + 1, b0)
    assert_array_equal(a, np.minimum(a0, b0))
    assert_array_equal(b, np.maximum(a0, b0))
    assert a.dtype == np.int64 and b.dtype == np.int64
    # an even number of children: 2 elites of 10 leave 8, in 4 pairs
    cfg2 = GAConfig(population=10, elite_fraction=0.2)
    assert _consumed(lambda r: next_generation(r, tables, fit, cfg2), np.random.default_rng(3)) == 10 + 8 + 8 + 64


def test_children_are_two_point_crossovers_of_their_own_run():
    cfg = GAConfig(population=10, mutation_rate=0.0)
    tables = np.zeros((2, 10, 16), np.int8)
    tables[0, 5:] = 1  # run 0: half all-left, half all-right; run 1: all left
    fit = np.ones((2, 10))
    kids = next_generation(np.random.default_rng(5), tables, fit, cfg)[:, 1:]
    assert (kids[1] == 0).all()  # nothing crosses from one run to another
    switches = np.abs(np.diff(kids[0].astype(int), axis=1)).sum(axis=1)
    assert (switches <= 2).all()  # one middle segment swapped: at most two changes along the chromosome
    assert (switches == 2).any()  # and some children do mix both parents


def test_mutation_flips_both_ways_and_keeps_the_dtype():
    t = np.array([[0, 1, 1, 0]], np.int8)
    out = mutate(np.random.default_rng(0), t, 1.0)
    assert out.tolist() == [[1, 0, 0, 1]] and out.dtype == np.int8


def test_no_elites():
    e = select_elites(np.random.default_rng(0), np.ones((3, 5)), 0)
    assert e.shape == (3, 0) and e.dtype == np.int64


def test_ga_tell_fitness_next_generation_and_best(cfg):
    import dataclasses

    c = dataclasses.replace(cfg, ga=GAConfig(population=4, fitness_trials=2))
    from memetic_mj.rng import RunRngs

    rng = RunRngs([np.random.default_rng(0)])
    state = GA.init(c, rng, steps=2)
    assert state["best"].dtype == np.int8 and state["best"].shape == (1, 64)
    first = state["tables"].copy()
    outcome = np.array([[1, 1, 1, 2, 2, 2, 2, 2]], np.int8)  # successes 2, 1, 0, 0
    told = Told(outcome, np.ones((1, 8)))
    GA.tell(c, state, np.array([0]), rng, told, last=False)
    assert_allclose(state["fitness"], [[2.25, 1.25, 0.25, 0.25]])
    assert not np.array_equal(state["tables"], first) and (state["best"] == 0).all()
    keep = state["tables"].copy()
    GA.tell(c, state, np.array([0]), rng, told, last=True)  # the last step: best of this population, no new one
    assert_array_equal(state["tables"], keep)
    assert_array_equal(state["best"][0], keep[0, 0])
    assert set(GA.policies(c, state)) == {"tables", "fitness", "best"}


def test_memetic_best_is_each_runs_highest_total_score(cfg):
    tables = (np.random.default_rng(0).random((2, 3, 64)) < 0.5).astype(np.int8)
    scores = np.zeros((2, 3, 64))
    scores[0, 2] = 0.5
    scores[1, 1] = 0.5
    pol = MEMETIC.policies(cfg, {"tables": tables, "scores": scores})
    assert set(pol) == {"tables", "scores", "best"}
    assert_array_equal(pol["best"], [tables[0, 2], tables[1, 1]])


def test_imitation_keeps_the_dtype():
    t = np.zeros((1, 2, 3), np.int8)
    new, _ = imitate(np.random.default_rng(0), t, np.zeros((1, 2, 3)), np.ones((1, 2), bool), MemeticConfig())
    assert new.dtype == np.int8


# -- the paper's inequalities at their boundaries -------------------------------------------------
def test_failure_is_exceeding_90_degrees_and_success_is_within_the_radius():
    task = TaskConfig()
    at = math.radians(90)
    out = classify(np.array([at, at + 1e-9, 0, 0]), np.array([0, 0, at, at + 1e-9]), np.full(4, 5.0), task)
    assert out.tolist() == [Outcome.RUNNING, Outcome.JACKKNIFE, Outcome.RUNNING, Outcome.MISSED_GOAL]
    assert out.dtype == np.int8
    edge = classify(np.zeros(2), np.zeros(2), np.array([task.goal_radius_m, task.goal_radius_m + 1e-9]), task)
    assert edge.tolist() == [Outcome.SUCCESS, Outcome.RUNNING]


def test_goal_angle_and_distance_for_a_turned_trailer_and_another_goal():
    # trailer heading 30 deg, rear at (2, 0): its rearward spine points at 210 deg; the goal at the origin is at 180 deg
    assert goal_angle(np.array([2.0, 0.0]), math.radians(30)) == pytest.approx(math.radians(-30))
    assert goal_distance(np.array([4.0, 1.0]), goal_xy=np.array([1.0, 5.0])) == pytest.approx(5.0)


# -- traces and the score update ----------------------------------------------------------------
def test_on_entry_counts_the_first_state_whatever_it_is():
    cfg = TraceConfig(increment=0.1, decay=0.5, mode="on_entry")
    for first in (0, 1, 2):
        assert trace_reference([first, first], 4, cfg)[first] == pytest.approx(0.05)
        st = SlotTraces(1, 4, cfg)
        st.start(np.array([0]))
        st.visit(np.array([0]), np.array([0]), np.array([first]))
        assert st.final(np.array([0]), np.array([1]))[0, first] == pytest.approx(0.1)
    assert SlotTraces(2, 4, cfg).prev.dtype == np.int64


def test_a_negative_score_flips_either_action():
    s, t = apply_feedback(np.array([[0.1, 0.1]]), np.array([[0, 1]], np.int8), np.array([[0.3, 0.3]]), np.array([-1.0]))
    assert t.tolist() == [[1, 0]] and t.dtype == np.int8
    assert_allclose(s, [[0.2, 0.2]])
    s, _ = apply_feedback(np.zeros((1, 1)), np.zeros((1, 1), np.int8), np.full((1, 1), 0.4), np.array([0.5]))
    assert_allclose(s, [[0.2]])  # the feedback multiplies the eligibility (Eq. 3)


# -- curves and statistics ------------------------------------------------------------------------
def test_intervals_are_clipped_to_0_1_and_two_runs_have_one():
    mean, lo, hi = mean_ci95(np.array([[0.9], [1.0], [1.0]]))
    assert hi[0] == 1.0 and lo[0] < mean[0] < 1.0
    _, lo2, hi2 = mean_ci95(np.array([[0.2], [0.6]]))
    assert lo2[0] < 0.4 < hi2[0]


def test_curve_of_a_population_and_rl_curve():
    outcome = np.full((2, 4, 2, 1), Outcome.SUCCESS, dtype=np.int8)
    outcome[0, 0, 1] = Outcome.CAPPED
    outcome[1, 3, 0] = Outcome.DIVERGED
    length = np.ones(outcome.shape, np.uint16)
    rows = curve(outcome, length, trials_per_step=1, population=2, block=1, generations=True)
    assert [r["capped"] for r in rows] == [1, 0, 0, 0] and [r["diverged"] for r in rows] == [0, 0, 0, 1]
    assert [r["generation"] for r in rows] == [1, 2, 3, 4] and all(type(r["generation"]) is int for r in rows)
    assert list(rows[0]) == [
        "generation", "trials_per_robot", "total_trials", "success_rate", "ci95_low", "ci95_high",
        "runs", "capped", "diverged", "mean_length_steps",
    ]  # fmt: skip
    length = np.arange(16, dtype=np.uint16).reshape(2, 4, 2, 1)
    rows = curve(outcome, length, trials_per_step=1, population=2, block=2, generations=True)
    assert [r["mean_length_steps"] for r in rows] == [np.mean([0, 1, 2, 3, 8, 9, 10, 11]), np.mean([4, 5, 6, 7, 12, 13, 14, 15])]
    rl = np.full((3, 20, 1, 1), Outcome.SUCCESS, np.int8)
    rl[:, :10] = Outcome.JACKKNIFE
    got = rl_curve(rl, np.ones(rl.shape, np.uint16))
    assert [r["trials_per_robot"] for r in got] == [10, 20] and [r["success_rate"] for r in got] == [0.0, 1.0]
    assert [r["total_trials"] for r in got] == [10, 20] and "generation" not in got[0]


def test_bootstrap_resamples_every_run():
    lone = np.array([1.0] + [0.0] * 9)  # only run 0 succeeds
    assert bootstrap_lower_bound(lone, level=0.05) > 0
    assert bootstrap_diff(lone, np.zeros(10))["ci"][1] > 0
    assert bootstrap_diff(np.zeros(10), lone)["ci"][0] < 0  # b's run 0 is drawn too
    a = np.linspace(0, 10, 11)
    d = bootstrap_diff(a, np.zeros(11), level=0.5)
    lo, hi = d["ci"]
    assert hi - lo > 0.5 and abs((d["diff"] - lo) - (hi - d["diff"])) < 0.15  # the central interval
    one = np.subtract(*bootstrap_diff(a, np.zeros(11))["ci"][::-1])
    two = np.subtract(*bootstrap_diff(a, a)["ci"][::-1])
    assert two > 1.2 * one  # both groups are resampled: their spreads add


def test_config_integers_and_choices():
    with pytest.raises(ConfigError, match="must be an integer"):
        GAConfig(population=5.0).validate()
    with pytest.raises(ConfigError, match="must be an integer"):
        GAConfig(fitness_trials=2.0).validate()
    with pytest.raises(ConfigError, match="must be an integer"):
        MemeticConfig(population=5.0).validate()
    for choice in ("keep", "donor", "reset"):
        MemeticConfig(imitated_score=choice).validate()
    for params in (GAConfig(fitness_bonus=1e6 + 1), MemeticConfig(allele_bonus=1e6 + 1)):
        with pytest.raises(ConfigError, match="got 1000001"):
            params.validate()
