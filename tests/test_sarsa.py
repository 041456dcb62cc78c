"""SARSA(lambda) (Sutton & Barto 2018, Sec. 12.7) on hand-worked episodes."""

import dataclasses

import numpy as np
import pytest
from conftest import train
from numpy.testing import assert_allclose, assert_array_equal

from memetic_mj.learners.base import Told
from memetic_mj.learners.sarsa import LEARNER, SarsaConfig, epsilon_greedy
from memetic_mj.rig.task import LEFT, RIGHT, Outcome

L, R = LEFT, RIGHT


def _episode(cfg, state, states, u, outcome):
    """Drive one run through ``states`` with per-step uniforms ``u``, then end with ``outcome``."""
    run = np.array([0])
    state["z"][:] = 0.0
    state["u"][0, : len(u)] = u
    actions = [int(LEARNER.act(cfg, state, run, np.array([t]), np.array([s]))[0]) for t, s in enumerate(states)]
    told = Told(np.array([[outcome]], np.int8), np.array([[len(states)]]))
    LEARNER.tell(cfg, state, run, None, told, last=False)
    return actions


def test_hand_worked_episodes(cfg):
    c = dataclasses.replace(cfg, sarsa=SarsaConfig(alpha=0.5, lam=0.5, epsilon=0.0, gamma=1.0))
    state = LEARNER.init(c, [None], steps=2)
    q = state["q"]
    # Episode 1: states 0 -> 1 -> 2, then success. All Q = 0: ties go to the coin (u1 = 0.7 -> right).
    # t=1: delta = Q(1,R) - Q(0,R) = 0, z(0,R) = 1 then *0.5; t=2: delta = 0, z(1,R) = 1, all *0.5;
    # end: delta = +1 - Q(2,R) = 1, z(2,R) = 1: Q(.,R) += 0.5 * z = (0.125, 0.25, 0.5).
    acts = _episode(c, state, [0, 1, 2], [(0.9, 0.7)] * 3, Outcome.SUCCESS)
    assert acts == [R, R, R]
    assert_allclose(q[0, :3, R], [0.125, 0.25, 0.5])
    assert_allclose(q[0, :, L], 0.0)
    # Episode 2: 0 -> 1, then a jackknife. Greedy now picks right in 0 and 1 (coin would say left).
    # t=1: delta = Q(1,R) - Q(0,R) = 0.125 -> Q(0,R) = 0.1875, z(0,R) = 0.5;
    # end: delta = -1 - Q(1,R) = -1.25, z(1,R) = 1: Q(0,R) -= 0.3125, Q(1,R) -= 0.625.
    acts = _episode(c, state, [0, 1], [(0.9, 0.2)] * 2, Outcome.JACKKNIFE)
    assert acts == [R, R]
    assert_allclose(q[0, :3, R], [-0.125, -0.375, 0.5])
    assert_allclose(q[0, :, L], 0.0)
    assert_array_equal(LEARNER.policies(c, state)["best"][0, :3], [L, L, R])  # greedy, ties to left


def test_epsilon_greedy_explores_with_probability_epsilon():
    q = np.array([[0.0, 1.0]] * 4)
    u = np.array([[0.01, 0.2], [0.01, 0.8], [0.5, 0.2], [0.5, 0.8]])
    assert epsilon_greedy(q, u, 0.1).tolist() == [L, R, R, R]  # explore by the coin, else greedy
    rng = np.random.default_rng(0)
    a = epsilon_greedy(np.tile([[0.0, 1.0]], (100000, 1)), rng.random((100000, 2)), 0.2)
    assert abs((a == L).mean() - 0.1) < 0.005  # half the exploring steps pick the worse action


def test_sarsa_learns_and_is_deterministic(cfg):
    a = train("sarsa", cfg, 3, 4, 60)
    b = train("sarsa", cfg, 3, 4, 60)
    assert_array_equal(a["outcome"], b["outcome"])
    assert_array_equal(a["q"], b["q"])
    assert a["outcome"].shape == (4, 60, 1, 1) and a["tables"].shape == (4, 1, 64)
    assert np.abs(a["q"]).max() > 0


def test_epsilon_greedy_on_hand_built_values_and_draws():
    """Greedy where one action is better, the coin (u1 < 0.5: left) on ties and when exploring
    (u0 < epsilon), at the boundaries exactly."""
    q = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [0.5, 0.5], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    u = np.array([[0.9, 0.9], [0.9, 0.1], [0.9, 0.1], [0.9, 0.5], [0.1, 0.9], [0.2, 0.1], [0.1, 0.1]])
    a = epsilon_greedy(q, u, 0.2)
    assert a.dtype == np.int8
    assert_array_equal(a, [LEFT, RIGHT, LEFT, RIGHT, RIGHT, LEFT, LEFT])
    # u0 == epsilon is greedy (explore only below it); u1 == 0.5 is right
    assert_array_equal(epsilon_greedy(q[4:6], np.array([[0.2, 0.9], [0.2, 0.9]]), 0.2), [LEFT, LEFT])


def test_the_compiled_act_step_chooses_as_epsilon_greedy_does():
    """The compiled per-step kernel picks exactly :func:`epsilon_greedy`'s actions on hand-built
    values and draws (ties, exploration, both boundaries), and leaves Q alone on a first step."""
    from memetic_mj.learners.sarsa import _act_kernel

    rows = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [0.5, 0.5], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    draws = np.array([[0.9, 0.9], [0.9, 0.1], [0.9, 0.1], [0.9, 0.5], [0.1, 0.9], [0.2, 0.9], [0.1, 0.1], [0.9, 0.1]])
    n = len(rows)
    q = np.zeros((n, 3, 2))
    q[:, 1] = rows
    z = np.zeros_like(q)
    u = draws[:, None, :].copy()
    prev_s, prev_a = np.full((n, 1), -1, np.int64), np.full(n, -1, np.int64)
    actions = np.full(n, -1, np.int8)
    runs, t, states = np.arange(n, dtype=np.int64), np.zeros(n, np.int64), np.ones((n, 1), np.int64)
    _act_kernel(q, z, u, prev_s, prev_a, runs, t, states, 0.2, 0.1, 1.0, 0.9, actions)
    assert_array_equal(actions, epsilon_greedy(rows, draws, 0.2))
    assert_array_equal(actions, [LEFT, RIGHT, LEFT, RIGHT, RIGHT, LEFT, LEFT, LEFT])
    assert_array_equal(prev_s, 1)
    assert_array_equal(prev_a, actions)
    assert np.array_equal(q[:, 1], rows) and not z.any()  # no previous pair: no update


def test_policies_are_greedy_with_ties_left_and_confidence_is_the_clipped_gap(cfg):
    q = np.zeros((2, 4, 2))
    q[0, :, R] = [0.3, -0.2, 0.0, 2.0]
    q[0, :, L] = [0.1, 0.4, 0.0, -1.5]
    q[1, :, R] = [-0.5, 0.5, 0.25, 0.0]
    q[1, :, L] = [-0.4, 0.5, 0.75, 0.0]
    p = LEARNER.policies(cfg, {"q": q})
    want = np.array([[R, L, L, R], [L, L, L, L]], np.int8)
    assert_array_equal(p["best"], want)
    assert p["best"].dtype == np.int8 and p["tables"].shape == (2, 1, 4)
    assert_array_equal(p["tables"][:, 0], want)
    assert p["q"] is q
    assert_allclose(LEARNER.confidence(p), [[0.2, 0.6, 0.0, 1.0], [0.1, 0.0, 0.5, 0.0]])
    assert LEARNER.confidence({"best": want}) is None


@pytest.mark.parametrize(
    "field,ok,bad",
    [
        ("alpha", (1e-9, 1.0), (0.0, 1.0 + 1e-9, -0.1, float("nan"))),
        ("lam", (0.0, 1.0), (-1e-9, 1.0 + 1e-9, float("inf"))),
        ("epsilon", (0.0, 1.0), (-1e-9, 1.0 + 1e-9)),
        ("gamma", (1e-9, 1.0), (0.0, 1.0 + 1e-9)),
    ],
)
def test_sarsa_settings_are_checked_at_their_exact_limits(field, ok, bad):
    """alpha and gamma in (0, 1], lambda and epsilon in [0, 1]: each limit is tested on both sides."""
    from memetic_mj.config import ConfigError

    for v in ok:
        assert dataclasses.replace(SarsaConfig(), **{field: v}).validate() is not None
    for v in bad:
        with pytest.raises(ConfigError, match=f"sarsa.{field}"):
            dataclasses.replace(SarsaConfig(), **{field: v}).validate()
