"""The trials engine: one trial for each of N rigs in lockstep (Hougen et al., Sec. 3.1).

A trial starts the rig at the fixed distance from the goal at sampled goal and hitch angles, and
backs it under a policy table until it succeeds (trailer rear within the goal radius), fails
(|hitch| or |goal angle| past 90 deg), hits the step cap, or its simulation diverges. Every
control step: observe -> discretize -> (eligibility) -> table lookup -> steer -> backend step.

Rigs that finish stop stepping; the loop is over control steps only, never over rigs. The same
engine drives every backend (anything with ``reset``, ``observe`` and ``step``, see
:class:`Backend`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from memetic_mj.config import TaskConfig, TraceConfig
from memetic_mj.eligibility import ScaledTraces
from memetic_mj.geometry import Geometry
from memetic_mj.task import Outcome, Pose, classify, observe, start_pose, state_index, steer_command


class Backend(Protocol):
    """What the engine needs of a simulator of N rigs."""

    name: str
    geom: Geometry

    def reset(self, pose: Pose) -> None: ...

    def observe(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def step(self, ids: np.ndarray, steer_rad: np.ndarray) -> np.ndarray: ...


@dataclass
class TrialResult:
    """Per-rig outcome of one trial each."""

    outcome: np.ndarray  # (N,) int8, an Outcome code
    length: np.ndarray  # (N,) int32, control steps taken
    traces: np.ndarray | None  # (N, S) final eligibility traces, or None if not requested

    @property
    def success(self) -> np.ndarray:
        return self.outcome == Outcome.SUCCESS


def run_trials(
    backend: Backend,
    tables: np.ndarray,
    start_goal: np.ndarray,
    start_hitch: np.ndarray,
    task: TaskConfig,
    trace: TraceConfig | None = None,
    on_step=None,
) -> TrialResult:
    """Run one trial for each of N rigs with policy ``tables`` (N, S) of actions 0/1.

    ``start_goal``/``start_hitch`` (N,) are start angles (rad), usually from
    :func:`memetic_mj.task.sample_start`. With ``trace``, the final saturating eligibility traces
    (Eq. 1-2) are returned. ``on_step(t, ids, state, action)``, if given, sees every decision.
    """
    tables = np.asarray(tables)
    n, n_states = tables.shape
    if n_states != task.n_states:
        raise ValueError(f"tables have {n_states} states, the task has {task.n_states}")
    backend.reset(start_pose(start_goal, start_hitch, backend.geom, task))
    outcome = np.zeros(n, dtype=np.int8)
    length = np.zeros(n, dtype=np.int32)
    traces = ScaledTraces(n, n_states, trace) if trace is not None else None
    final = np.zeros((n, n_states)) if trace is not None else None
    ids = np.arange(n)
    diverged = np.zeros(n, dtype=bool)
    for t in range(task.max_steps + 1):
        hitch, goal, dist = observe(*backend.observe(ids))
        out = classify(hitch, goal, dist, task)
        out[diverged] = Outcome.DIVERGED
        if t == task.max_steps:
            out[out == Outcome.RUNNING] = Outcome.CAPPED
        fin = out != Outcome.RUNNING
        if fin.any():
            done = ids[fin]
            outcome[done], length[done] = out[fin], t
            if traces is not None:
                final[done] = traces.final(t, done)
            keep = ~fin
            ids, hitch, goal = ids[keep], hitch[keep], goal[keep]
        if ids.size == 0:
            break
        states = state_index(hitch, goal, task.n_bins)
        if traces is not None:
            traces.visit(t, ids, states)
        actions = tables[ids, states]
        if on_step is not None:
            on_step(t, ids, states, actions)
        diverged = backend.step(ids, steer_command(actions, task))
    return TrialResult(outcome, length, final)
