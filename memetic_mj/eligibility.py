"""Saturating eligibility traces and the score update (Hougen et al., Sec. 3.1.1, Eq. 1-3).

Eq. 1: visiting a state raises its eligibility by I, saturating at 1.
Eq. 2: every control step, all eligibilities decay by delta.
Eq. 3: on success (f = +1) or failure (f = -1), every score s += e * f; a negative score flips
the table's action for that state and s = |s|; scores are kept in [0, 1] (clipped at 1).

Within a step, all traces first decay, then the current state's trace is raised. No decay is
applied between the last decision and the feedback.

:class:`ScaledTraces` computes exactly this for many rigs in lockstep without touching every
trace every step: since all active rigs decay alike, it stores e / delta**(t - t0) and only
writes the visited entry (renormalizing every ``RENORM_STEPS`` steps to stay in range).
:func:`trace_reference` is the plain recursion it is tested against.
"""

from __future__ import annotations

import numpy as np

from memetic_mj.config import TraceConfig

RENORM_STEPS = 256


def trace_reference(states: list[int], n_states: int, cfg: TraceConfig) -> np.ndarray:
    """Eq. 1-2 applied literally to one trial's state sequence; returns the final traces."""
    e = np.zeros(n_states)
    prev = -1
    for s in states:
        e *= cfg.decay
        if cfg.mode == "every_step" or s != prev:
            e[s] = min(e[s] + cfg.increment, 1.0)
        prev = s
    return e


class ScaledTraces:
    """Eligibility traces of N rigs that all start a trial at step 0 and step in lockstep."""

    def __init__(self, n: int, n_states: int, cfg: TraceConfig):
        self.cfg = cfg
        self.scaled = np.zeros((n, n_states))
        self.prev = np.full(n, -1, dtype=np.int64)
        self.t0 = 0

    def visit(self, t: int, ids: np.ndarray, states: np.ndarray) -> None:
        """Step ``t`` (0-based) for active rigs ``ids`` in ``states``: decay all, raise the visited."""
        d = self.cfg.decay
        if t - self.t0 >= RENORM_STEPS:
            self.scaled[ids] *= d ** (t - self.t0)
            self.t0 = t
        if self.cfg.mode == "on_entry":
            entered = states != self.prev[ids]
            self.prev[ids] = states
            ids, states = ids[entered], states[entered]
        k = t - self.t0
        true = self.scaled[ids, states] * d**k
        self.scaled[ids, states] = np.minimum(true + self.cfg.increment, 1.0) * d ** (-k)

    def final(self, t: int, ids: np.ndarray) -> np.ndarray:
        """True traces of rigs ``ids`` that terminated after ``t`` steps (last raise at t - 1)."""
        return self.scaled[ids] * self.cfg.decay ** (t - 1 - self.t0)


def apply_feedback(
    scores: np.ndarray, tables: np.ndarray, traces: np.ndarray, feedback: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 3 with the score flip: returns new (scores, tables); inputs are not modified.

    ``scores``/``traces`` are float (..., S), ``tables`` int8 (..., S) of actions 0/1,
    ``feedback`` (...) is +1 for success and -1 for failure.
    """
    s = scores + traces * np.asarray(feedback, float)[..., None]
    flip = s < 0
    new_tables = np.where(flip, 1 - tables, tables).astype(tables.dtype)
    return np.minimum(np.abs(s), 1.0), new_tables
