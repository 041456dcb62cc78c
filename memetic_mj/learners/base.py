"""The shape every learner shares: an ask/tell strategy over arrays of runs (after evosax).

A learner is one module with its frozen params dataclass (its TOML section), and one
:class:`Learner` object in the registry (:mod:`memetic_mj.learners`). The experiment driver owns
the only training loop; a learner only says what to try next and learns from what happened:

* ``init(cfg, rngs, steps)`` -> state: arrays over all R runs of the experiment (or chunk);
* ``ask(cfg, state, runs, rngs)`` -> :class:`Ask`: the next step's trials of each of ``runs``
  (a step is one trial per robot for RL, one generation for the population learners);
* ``tell(cfg, state, runs, rngs, told, last)``: learn from the step's outcomes, updating the
  state's rows ``runs`` in place (``last``: the budget's final step);
* ``act(cfg, state, runs, t, states)``: per-step learners only (``Ask.tables is None``): the
  action of each active trial of ``runs`` at its step ``t`` in discrete ``states``;
* ``policies(cfg, state)`` -> ``tables`` (R, P, S), ``best`` (R, S) and any extras to save.

A population learner may also learn without generations (Sec. 4; ``schedule(cfg)`` "async"):
each robot's step (one evaluation) is asked and told on its own, as its trials end on the fleet
clock (:mod:`memetic_mj.experiments.asynchronous`):

* ``ask_robots(cfg, state, runs, robots, rngs)`` -> :class:`Ask` of (n, k) trials: the next
  evaluation of robot ``robots[i]`` of run ``runs[i]`` (one robot per run per call);
* ``tell_robots(cfg, state, runs, robots, rngs, told, last)``: learn from those evaluations
  (``told`` (n, k); ``last[i]``: that robot's budget is spent);
* ``finish(cfg, state, runs, rngs)``: once every robot of ``runs`` is done (e.g. pick the best).

``rngs`` are the :class:`~memetic_mj.rng.RunRngs` of exactly ``runs``, in that order; a run's
numbers are drawn from its own stream in a fixed order (init, then per step ask, tell), so a
run's results never depend on which runs share a call, or when.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from memetic_mj.config import ConfigError
from memetic_mj.jit import compiled
from memetic_mj.rig.task import Outcome, random_tables
from memetic_mj.rng import Rng


@dataclass(frozen=True)
class State(Mapping):
    """Base of a learner's typed state (after evosax's ``State``): a frozen dataclass of arrays
    over the R runs of an experiment (or chunk), each (R, ...). ``ask``/``tell`` update the
    arrays' rows in place and never rebind a field, so the state a client holds is the one the
    learner updates. Fields are read by name too (``state["tables"]``), as warm starts
    (``warm_keys``) and code written for any learner do; a plug-in learner may keep a plain
    dict of arrays instead."""

    def __getitem__(self, key: str) -> Any:
        if key not in self.keys():
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self):
        return iter(self.keys())

    def __len__(self) -> int:
        return len(self.keys())

    def keys(self) -> tuple[str, ...]:
        """The fields that hold arrays (an optional field left None is absent)."""
        return tuple(f.name for f in dataclasses.fields(self) if getattr(self, f.name) is not None)


@dataclass
class Ask:
    """The next step's trials for ``n`` runs: start angles (n, m) in rad and policy tables
    (n, m, S), or ``tables=None`` for a learner that acts per step."""

    goal: np.ndarray
    hitch: np.ndarray
    tables: np.ndarray | None = None


@dataclass
class Told:
    """What a step's trials did, for ``n`` runs: outcome codes and lengths (n, m), and the final
    eligibility traces (n, m, S) if the learner asked for them."""

    outcome: np.ndarray
    length: np.ndarray
    traces: np.ndarray | None = None

    @property
    def success(self) -> np.ndarray:
        return self.outcome == Outcome.SUCCESS

    @property
    def feedback(self) -> np.ndarray:
        """+1 for success, -1 for failure (Eq. 3's f)."""
        return np.where(self.success, 1.0, -1.0)


@dataclass
class EventClock:
    """What a learner's compiled event handler (:meth:`Learner.compiled_events`) works on: the
    asynchronous client's fleet clock and trial buffers, and each run's pre-drawn uniforms.

    ``key``/``pending`` (R, P): each robot's event key (time * P + robot) and whether its
    evaluation has ended; ``outcome``/``length``: the flat trial buffers, (R, steps, P, k);
    ``step``/``began`` (R, P): evaluations completed and the fleet step the current one began.
    ``u`` (R, B): run r's next uniforms from its own stream are ``u[r, pos[r]:fill[r]]``. A
    handler goes through each run's events in (time, robot) order as long as they may go (no
    other robot of the run can still end before), and stops a run (``starved[r] = True``)
    rather than start an event whose draws are not all in ``u``. It writes each next evaluation
    to ``out_*`` (``n_out[0]`` of them: run, robot, start angles (k,) and table) and returns the
    number of events handled."""

    key: np.ndarray
    pending: np.ndarray
    outcome: np.ndarray
    length: np.ndarray
    step: np.ndarray
    began: np.ndarray
    steps: int
    k: int
    u: np.ndarray
    pos: np.ndarray
    fill: np.ndarray
    starved: np.ndarray
    out_run: np.ndarray
    out_robot: np.ndarray
    out_goal: np.ndarray
    out_hitch: np.ndarray
    out_tables: np.ndarray
    n_out: np.ndarray
    traces: np.ndarray
    """(R x P x k, S): each robot's last trials' final eligibility traces, if the learner asks
    for them (else an empty array)."""

    def bundle(self) -> tuple:
        """The clock as one argument of a compiled handler: its fields in order (key, pending,
        outcome, length, step, began, steps, k, u, pos, fill, starved, out_run, out_robot,
        out_goal, out_hitch, out_tables, n_out, traces), the arrays themselves."""
        return tuple(getattr(self, f.name) for f in dataclasses.fields(self))


def next_event(key, pending, run):  # pragma: no cover - compiled
    """For a compiled event handler: the robot of run ``run`` whose event may go now (the least
    key among the ``pending`` robots, if no other robot of the run has a lower one), and its
    key; (-1, 0) if none may."""
    never = np.iinfo(np.int64).max
    first, first_key, others = -1, never, never
    for robot in range(key.shape[1]):
        kk = key[run, robot]
        if pending[run, robot]:
            if kk < first_key:
                first, first_key = robot, kk
        elif kk < others:
            others = kk
    if first < 0 or first_key >= others:
        return -1, 0
    return first, first_key


next_event = compiled(next_event, inline=True)


def roulette_pick(cum, x):  # pragma: no cover - compiled
    """The roulette's pick: how many of the cumulative weights ``cum`` (never decreasing) are
    <= ``x``, capped at the last index, as ``min((cum <= x).sum(), len(cum) - 1)``; by bisection."""
    lo, hi = 0, cum.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if cum[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    return min(lo, cum.shape[0] - 1)


roulette_pick = compiled(roulette_pick, inline=True)


def end_event(
    key,
    pending,
    step,
    began,
    run,
    i,
    end,
    steps,
    u,
    at,
    out_run,
    out_robot,
    out_goal,
    out_hitch,
    out_tables,
    n_out,
    table,
    goal_scale,
    hitch_scale,
):  # pragma: no cover - compiled
    """For a compiled event handler, once robot ``i`` of run ``run`` has been told of its
    evaluation that ended at fleet step ``end``: advance its clock, and unless that was its last
    evaluation, write its next one (the start angles of :func:`~memetic_mj.rig.task.sample_start`
    from the run's uniforms at ``at``, and ``table``) to the clock's ``out_*``. Returns the
    position after the uniforms used."""
    p, k = key.shape[1], out_goal.shape[1]
    s = step[run, i]
    step[run, i] = s + 1
    began[run, i] = end
    pending[run, i] = False
    if s == steps - 1:
        key[run, i] = np.iinfo(np.int64).max
        return at
    key[run, i] = end * p + i  # its next evaluation starts now
    o = n_out[0]
    out_run[o], out_robot[o] = run, i
    for j in range(k):
        out_goal[o, j] = goal_scale * (2 * u[run, at + 2 * j] - 1)
        out_hitch[o, j] = hitch_scale * (2 * u[run, at + 2 * j + 1] - 1)
    out_tables[o] = table
    n_out[0] = o + 1
    return at + 2 * k


end_event = compiled(end_event, inline=True)


SCHEDULES = ("generational", "async")
"""How a population's trials are scheduled on the fleet clock (:mod:`memetic_mj.analysis.fleet`)."""


class Learner:
    """Base of the registry's learner objects. Subclasses set the class attributes and
    implement the methods; see the module docstring for the protocol."""

    name: str = ""
    title: str = ""
    sections: tuple[str, ...] = ()
    """Config sections the learner reads (saved in config.json beside its results)."""
    default_trials: int = 500
    """Default trial budget per robot of ``train``."""
    curve_block: int = 1
    """Steps per point of curve.csv (RL: blocks of 10 trials, as in Figure 2)."""
    generational: bool = True
    """Steps are generations: curve.csv gets a ``generation`` column."""
    options: dict[str, tuple[str, str]] = {}
    """Command-line overrides this learner takes: option name -> (section, key); ``train`` gets
    a flag ``--option-name`` for each, typed by the field."""
    warm_keys: tuple[str, ...] = ("tables",)
    """The arrays of a saved experiment's policies.npz a warm start (``train --init-from``) puts
    into the state, run r from run r (:meth:`warm_start`)."""
    vote_key: str | None = None
    """Under an encoding that votes (several memes a step): the state's array (runs, population,
    S) of each meme's score, which weighs its vote (RL's and memetic learning's "scores"); None
    (the GA): every vote weighs the same."""
    params: type | None = None
    """A plug-in learner's params dataclass (its TOML section ``sections[0]``); the built-in
    learners' are listed in :data:`memetic_mj.learners.SECTIONS`."""

    def schedule(self, cfg) -> str:
        """The schedule of this config: "generational" (every robot waits for its generation; a
        single robot's trials simply follow one another) or "async"."""
        return "generational"

    def population(self, cfg) -> int:
        return 1

    def trials_per_step(self, cfg) -> int:
        """Trials per robot in one step (RL: 1 trial; GA: k trials; memetic: 1)."""
        return 1

    def trace_config(self, cfg):
        """The eligibility traces the engine must compute for this learner's trials, or None."""
        return None

    @property
    def x_axes(self) -> tuple[str, ...]:
        return ("generation",) * self.generational + ("trials_per_robot", "total_trials")

    def check_budget(self, cfg, trials: int) -> None:
        """Refuse a trial budget that does not fit one step."""
        k = self.trials_per_step(cfg)
        if trials < k:
            raise ConfigError(f"a budget of {trials} trials per robot is less than one step of {self.name} ({k} trials)")

    def init(self, cfg, rngs: Rng, steps: int) -> dict[str, Any]:
        raise NotImplementedError

    def ask(self, cfg, state: dict, runs: np.ndarray, rngs: Rng) -> Ask:
        raise NotImplementedError

    def tell(self, cfg, state: dict, runs: np.ndarray, rngs: Rng, told: Told, last: bool) -> None:
        raise NotImplementedError

    def act(self, cfg, state: dict, runs: np.ndarray, t: np.ndarray, states: np.ndarray) -> np.ndarray:
        raise NotImplementedError(f"{self.name} uses policy tables; it does not act per step")

    def policies(self, cfg, state: dict) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def ask_robots(self, cfg, state: dict, runs: np.ndarray, robots: np.ndarray, rngs: Rng) -> Ask:
        raise NotImplementedError(f"{self.name} has no asynchronous schedule")

    def tell_robots(self, cfg, state: dict, runs: np.ndarray, robots: np.ndarray, rngs: Rng, told: Told, last: np.ndarray):
        raise NotImplementedError(f"{self.name} has no asynchronous schedule")

    def vote_scores(self, state: dict, runs: np.ndarray, robots: np.ndarray | None = None) -> np.ndarray | None:
        """The scores that weigh the votes of each trial asked for ``runs`` (n, population, S),
        or of robot ``robots[i]`` of run ``runs[i]`` (n, 1, S); None without :attr:`vote_key`."""
        if self.vote_key is None:
            return None
        scores = state[self.vote_key]
        return scores[runs] if robots is None else scores[runs, robots][:, None]

    def saved_votes(self, task, policies: dict[str, np.ndarray]) -> np.ndarray:
        """(R, S) each run's best policy's signed meme votes (+ for action 1) under an encoding
        that votes, as the learner acts on them: by default the best table's actions weighed by
        its scores (:meth:`confidence`) where the learner's votes are weighed (:attr:`vote_key`),
        else equal votes. For ``policy.png`` and ``render``."""
        scores = self.confidence(policies) if self.vote_key is not None else None
        return task.encoding.vote_weights(policies["best"], scores)

    def warm_start(self, cfg, state: dict, saved: dict[str, np.ndarray]) -> None:
        """Start from saved arrays (``warm_keys``, each (runs, ...) as the state's) instead of the
        initial ones, in place; every random draw of ``init`` has been made already."""
        for key in self.warm_keys:
            state[key][...] = saved[key]

    def compiled_events(self, cfg) -> tuple[int, Any] | None:
        """The asynchronous schedule's fast path, if this learner has one for ``cfg``: (the
        uniforms one event draws at most, ``handle(cfg, state, clock)``), where ``handle`` does
        what ``tell_robots`` then ``ask_robots`` do, event by event and with the same draws, on
        an :class:`EventClock` (its doc); ``handle`` is always called with the ``cfg`` given
        here, so it may read its settings once. None (the default): the client calls ``tell_robots``
        and ``ask_robots`` on one event per run at a time."""
        return None

    def finish(self, cfg, state: dict, runs: np.ndarray, rngs: Rng) -> None:
        """After the asynchronous schedule's last event of ``runs`` (default: nothing to do)."""

    def confidence(self, policies: dict[str, np.ndarray]) -> np.ndarray | None:
        """(R, S) confidence in [0, 1] of each run's best table's actions, from saved policies
        (default: the best individual's scores, the one with the highest total score), or None."""
        scores = policies.get("scores")
        if scores is None or scores.ndim != 3:
            return None
        return scores[np.arange(len(scores)), scores.sum(axis=2).argmax(axis=1)]


__all__ = ["SCHEDULES", "Ask", "Learner", "State", "Told", "random_tables"]
