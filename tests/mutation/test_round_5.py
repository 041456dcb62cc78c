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


@pytest.mark.parametrize("t", [0.5, 0.75])
def test_runs_exactly_at_a_threshold_contradict_mean_above_it(t):
    from test_claims import PAPER, STUDY, world

    e = world(Config().validate(), dict(PAPER, rl=lambda x: np.full(x.shape, t)))["rl"]
    check = dataclasses.replace(STUDY.claims[0].checks[0], threshold=t)
    v = claims_mod.value(e, check.axis, 500, check.window)
    assert v.min() == v.max() == t
    c = claims_mod._threshold(e, v, check, "trial 500", "RL", STUDY.power, "window")
    assert (c["lower_bound"], c["upper_bound"]) == (t, t)
    assert c["verdict"] == claims_mod.CONTRADICTED
    assert c["first_window_reaching_threshold"] == check.window  # reaching is >=: every window reaches it
    above = claims_mod._threshold(e, v, dataclasses.replace(check, threshold=t - 0.125), "trial 500", "RL", STUDY.power, "window")
    assert above["verdict"] == claims_mod.HOLDS


@pytest.mark.parametrize(("a", "b"), [(0.75, 0.5), (0.25, 0.5)], ids=["at +margin", "at -margin"])
def test_a_difference_exactly_on_the_equivalence_margin_contradicts_equivalence(a, b):
    c = claims_mod._equivalence(np.full(10, a), np.full(10, b), "A - B", "here", 0.25, 0.05, 0.8)
    assert c["ci"] == [a - b, a - b]
    assert c["verdict"] == claims_mod.CONTRADICTED
    inside = claims_mod._equivalence(np.full(10, a), np.full(10, b), "A - B", "here", 0.375, 0.05, 0.8)
    assert inside["verdict"] == claims_mod.HOLDS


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
    state["prev_state"][:], state["prev_action"][:] = [3, 4, 5], [RIGHT, LEFT, RIGHT]
    told = Told(np.array([[Outcome.SUCCESS], [Outcome.JACKKNIFE], [Outcome.SUCCESS]], np.int8), np.array([[0], [1], [2]]))
    SARSA.tell(c, state, np.arange(3), None, told, last=False)
    want = np.zeros_like(state["q"])
    want[1, 4, LEFT], want[2, 5, RIGHT] = 0.5 * (-1 - 0), 0.5 * (1 - 0)
    np.testing.assert_array_equal(state["q"], want)
