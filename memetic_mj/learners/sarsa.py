"""SARSA(lambda), the textbook baseline (Sutton & Barto 2018, Sec. 12.7), on the paper's task.

Tabular action values Q(s, a) over the same 64 states x 2 actions, one robot per run like the
paper's RL. Each control step the robot picks its action epsilon-greedily from its current Q
(ties between the two actions broken at random) and learns at once:

    delta = R + gamma Q(S', A') - Q(S, A),   z(S, A) = 1 (replacing trace),
    Q += alpha delta z,   z *= gamma lambda,

with reward R = 0 on every step but the last: +1 when the trial succeeds, -1 when it fails
(jackknife, missed goal, step cap or a diverged simulation), after which Q(S', .) = 0. Traces
start at zero each trial. Under an encoding of several tilings (tile coding), Q is linear in the
active memes: Q(S, A) is the sum of the K active memes' values, each gets a replacing trace and
the step is alpha / K (Sutton & Barto's tile-coded SARSA). gamma = 1 by default: the task is
episodic and the reward comes only
at the end.

The two uniforms each step needs (explore?, which action / tie-break) are drawn when the trial is
asked for, (max_steps, 2) per trial from the run's own stream, so a run's numbers never depend
on how its trials interleave with other runs'.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from memetic_mj.config import check_range
from memetic_mj.jit import compiled
from memetic_mj.learners.base import Ask, Learner, State, Told
from memetic_mj.rig.task import LEFT, RIGHT, sample_start
from memetic_mj.rng import uniform


@dataclass(frozen=True)
class SarsaConfig:
    """SARSA(lambda) with replacing traces and epsilon-greedy exploration; TOML section [sarsa]."""

    alpha: float = 0.1
    """Step size of the TD update."""
    lam: float = 0.99041915
    """lambda: per-step trace decay (default: the paper's delta, a 72-step half-life)."""
    epsilon: float = 0.05
    """Probability of a uniformly random action each step."""
    gamma: float = 1.0
    """Discount per step (1: undiscounted, the reward comes only at the end)."""

    def validate(self) -> SarsaConfig:
        check_range("sarsa.alpha", self.alpha, 0, 1, lo_open=True)
        check_range("sarsa.lam", self.lam, 0, 1)
        check_range("sarsa.epsilon", self.epsilon, 0, 1)
        check_range("sarsa.gamma", self.gamma, 0, 1, lo_open=True)
        return self


def epsilon_greedy(q: np.ndarray, u: np.ndarray, epsilon: float) -> np.ndarray:
    """Actions from action values ``q`` (n, 2) and uniforms ``u`` (n, 2): random with
    probability ``epsilon`` (u[:, 0] < epsilon; then u[:, 1] picks), else greedy, with ties also
    broken by u[:, 1]."""
    coin = np.where(u[:, 1] < 0.5, LEFT, RIGHT)
    greedy = np.where(q[:, LEFT] > q[:, RIGHT], LEFT, np.where(q[:, RIGHT] > q[:, LEFT], RIGHT, coin))
    return np.where(u[:, 0] < epsilon, coin, greedy).astype(np.int8)


def td_update(q, z, runs, s, a, target, alpha, gamma_lambda) -> None:
    """One SARSA(lambda) update of runs ``runs`` in place: delta = target - Q(s, a), replacing
    trace z(s, a) = 1, Q += alpha delta z, z *= gamma lambda. ``s`` (n,) states, or (n, K) memes
    active together (an encoding of K tilings: Q(s, a) is the sum of their values, each gets a
    replacing trace, and the step is alpha / K)."""
    s = _i64(s)
    s = s.reshape(len(s), -1)
    _td_kernel(q, z, _i64(runs), s, _i64(a), np.ascontiguousarray(target, dtype=float), float(alpha), float(gamma_lambda))


def _i64(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.int64)


def q_value(q, r, s, a):  # pragma: no cover - compiled
    """Q(s, a) of run ``r`` at memes ``s`` (K,): the sum of their values (one meme: its value)."""
    v = q[r, s[0], a]
    for p in range(1, s.shape[0]):
        v += q[r, s[p], a]
    return v


q_value = compiled(q_value, inline=True)


def _td_run(q, z, r, s, a, target, alpha, gamma_lambda):  # pragma: no cover - compiled
    step = alpha * (target - q_value(q, r, s, a)) / s.shape[0]
    for p in range(s.shape[0]):
        z[r, s[p], a] = 1.0
    for i in range(q.shape[1]):
        for k in range(q.shape[2]):
            q[r, i, k] += step * z[r, i, k]
            z[r, i, k] *= gamma_lambda


_td_run = compiled(_td_run)


def _td_kernel(q, z, runs, s, a, target, alpha, gamma_lambda):  # pragma: no cover - compiled
    for j in range(runs.shape[0]):
        _td_run(q, z, runs[j], s[j, :], a[j], target[j], alpha, gamma_lambda)


_td_kernel = compiled(_td_kernel)


def _act_kernel(q, z, u, prev_s, prev_a, runs, t, states, epsilon, alpha, gamma, gamma_lambda, actions):  # pragma: no cover
    """:func:`epsilon_greedy` from each run's current Q, then the TD update of its previous pair."""
    for j in range(runs.shape[0]):
        r, s = runs[j], states[j, :]
        u0, u1 = u[r, t[j], 0], u[r, t[j], 1]
        coin = LEFT if u1 < 0.5 else RIGHT
        q_left, q_right = q_value(q, r, s, LEFT), q_value(q, r, s, RIGHT)
        if u0 < epsilon:
            act = coin
        elif q_left > q_right:
            act = LEFT
        elif q_right > q_left:
            act = RIGHT
        else:
            act = coin
        if t[j] > 0:  # the first step has no previous pair to update
            _td_run(q, z, r, prev_s[r, :], prev_a[r], gamma * q_value(q, r, s, act), alpha, gamma_lambda)
        prev_s[r, :] = s
        prev_a[r] = act
        actions[j] = act


_act_kernel = compiled(_act_kernel)


@dataclass(frozen=True)
class SarsaState(State):
    """Each run's robot: action values ``q`` and traces ``z`` (R, S, 2), its previous step's
    memes (R, k) and action (R,), and the uniforms of its current trial (R, max_steps, 2)."""

    q: np.ndarray
    z: np.ndarray
    prev_state: np.ndarray
    prev_action: np.ndarray
    u: np.ndarray


class Sarsa(Learner):
    name = "sarsa"
    title = "SARSA(lambda)"
    sections = ("sarsa",)
    warm_keys = ("q",)
    default_trials = 1000
    curve_block = 10
    generational = False

    def init(self, cfg, rngs, steps):
        r, s = len(rngs), cfg.task.n_states
        return SarsaState(
            q=np.zeros((r, s, 2)),
            z=np.zeros((r, s, 2)),
            prev_state=np.zeros((r, cfg.task.memes_per_step), dtype=np.int64),
            prev_action=np.zeros(r, dtype=np.int64),
            u=np.zeros((r, cfg.task.max_steps, 2)),
        )

    def ask(self, cfg, state, runs, rngs):
        goal, hitch = sample_start(rngs, (len(runs), 1), cfg.task)
        state["u"][runs] = uniform(rngs, (len(runs), cfg.task.max_steps, 2))
        state["z"][runs] = 0.0
        return Ask(goal, hitch, None)

    def act(self, cfg, state, runs, t, states):
        sc = cfg.sarsa
        actions = np.empty(len(runs), dtype=np.int8)
        _act_kernel(
            state["q"], state["z"], state["u"], state["prev_state"], state["prev_action"],
            _i64(runs), _i64(t), _i64(states).reshape(len(runs), -1), sc.epsilon, sc.alpha, sc.gamma, sc.gamma * sc.lam, actions,
        )  # fmt: skip
        return actions

    def tell(self, cfg, state, runs, rngs, told: Told, last):
        sc = cfg.sarsa
        acted = told.length[:, 0] > 0
        r = runs[acted]
        reward = told.feedback[acted, 0]  # terminal: Q(S', .) = 0
        td_update(state["q"], state["z"], r, state["prev_state"][r], state["prev_action"][r], reward, sc.alpha, sc.gamma * sc.lam)

    def confidence(self, policies):
        q = policies.get("q")
        return None if q is None else np.clip(np.abs(q[..., RIGHT] - q[..., LEFT]), 0.0, 1.0)

    def saved_votes(self, task, policies):
        """Q(right) - Q(left) of each meme: their sum over the active memes is the greedy choice."""
        q = policies["q"]
        return q[..., RIGHT] - q[..., LEFT]

    def policies(self, cfg, state):
        q = state["q"]
        greedy = np.where(q[..., RIGHT] > q[..., LEFT], RIGHT, LEFT).astype(np.int8)  # ties: left
        return {"tables": greedy[:, None, :], "q": q, "best": greedy}


LEARNER = Sarsa()
