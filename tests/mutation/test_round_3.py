"""Round 3: tests against the survivors of the mutation run begun in the fifth wave's third
session (see test_round_1.py's doc: a file here is added, then never edited)."""

import warnings

import numpy as np
import pytest

from memetic_mj.analysis.stats import t_sf, welch_test


def _welch_df(a, b=None) -> float:
    """Welch-Satterthwaite degrees of freedom, written out: (sum of var/n)^2 / sum((var/n)^2 / (n - 1))."""
    groups = [np.asarray(a, float)] + ([] if b is None else [np.asarray(b, float)])
    v = [g.var(ddof=1) / len(g) for g in groups]
    return sum(v) ** 2 / sum(x**2 / (len(g) - 1) for x, g in zip(v, groups, strict=True))


@pytest.mark.parametrize(
    ("a", "b"),
    [([0.0, 1.0], None), ([0.0, 1.0], [0.0, 10.0]), ([3.0, 5.0, 4.0], [1.0, 9.0]), ([0.2, 0.4, 0.9, 0.1], [0.5, 0.3, 0.8])],
)
def test_welch_degrees_of_freedom_are_satterthwaites_down_to_one(a, b):
    """Two runs of one group leave 1 degree of freedom, and two groups of very different spread
    leave barely more than 1 (1.02 for [0, 1] against [0, 10]): the floor of df is 1, not more."""
    r = welch_test(a, b)
    assert r["df"] == pytest.approx(_welch_df(a, b), rel=1e-12)
    if b is None:
        assert r["df"] == 1.0


@pytest.mark.parametrize("folder", ["kinematic", "mujoco", "regimes", "fleets_rig"])
def test_the_committed_claims_regenerate_to_the_last_digit(folder):
    """The claims reports in results/ are what today's statistics give on the committed runs,
    every digit of every p-value and interval end (tests/test_committed_claims.py, here for the
    mutation run: a change of the t quantile's Newton start or stopping rule that moves a result
    in its last digit is a change of a committed result)."""
    from test_committed_claims import test_a_committed_claims_report_is_what_its_runs_give_today as check

    check(folder)


def test_the_t_tail_of_a_huge_t_is_zero_without_a_warning():
    """t * t overflows for |t| > 1.3e154; the tail is then 0 (or 1), with no RuntimeWarning on
    stderr (a claim's t can be that large when its runs barely vary)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = t_sf(np.array([1e200, -1e200, np.inf, -np.inf]), np.array([5.0, 5.0, 5.0, 5.0]))
    assert got.tolist() == [0.0, 1.0, 0.0, 1.0]


def test_a_compiled_ga_event_of_two_trial_fitness_waits_for_all_its_draws():
    """With 2-trial fitness an event may draw 2 * 2 start angles: a run whose uniforms left are
    one fewer than the event's most is starved and left alone, one with exactly that many goes."""
    from numpy.testing import assert_array_equal
    from test_async import _clock, _spec

    rng = np.random.default_rng(8)
    spec = _spec("ga", runs=4, trials=3, population=5, schedule="async", fitness_trials=2, elite_fraction=0.4)
    algo, cfg, n_states = spec.algo, spec.config, spec.config.task.n_states
    draws, handle = algo.compiled_events(cfg)
    assert draws == 4 + n_states + 2 * 2 + 5  # matched elites: P tie uniforms too
    clock, robot, _ = _clock(4, 5, 2, 3, n_states, [1, 2, 3, 4], draws, rng)
    clock.fill[:] = [draws, draws - 1, draws, draws - 1]
    state = {"tables": np.zeros((4, 5, n_states), np.int8), "fitness": np.ones((4, 5)), "evaluated": np.ones((4, 5), bool)}
    before = clock.step.copy()
    assert handle(cfg, state, clock) == 2
    assert_array_equal(clock.starved, [False, True, False, True])
    assert_array_equal(clock.step == before, [[j != robot[r] or r % 2 == 1 for j in range(5)] for r in range(4)])
