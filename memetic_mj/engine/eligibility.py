"""Saturating eligibility traces and the score update (Hougen et al., Sec. 3.1.1, Eq. 1-3).

Eq. 1: visiting a state raises its eligibility by I, saturating at 1.
Eq. 2: every control step, all eligibilities decay by delta.
Eq. 3: on success (f = +1) or failure (f = -1), every score s += e * f; a negative score flips
the table's action for that state and s = |s|; scores are kept in [0, 1] (clipped at 1).

Within a step, all traces first decay, then the current state's trace is raised. No decay is
applied between the last decision and the feedback.

:class:`SlotTraces` computes exactly this for the rig slots of the streaming engine, each on its
own trial clock, without touching every trace every step: since a slot's traces all decay
alike, it stores e / delta**(t - t0) and only writes the visited entry (renormalizing every
``RENORM_STEPS`` steps of the slot's trial to stay in range). :func:`trace_reference` is the
plain recursion it is tested against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from memetic_mj.config import check, check_range
from memetic_mj.jit import compiled

RENORM_STEPS = 256


@dataclass(frozen=True)
class TraceConfig:
    """Saturating eligibility traces and score update (Sec. 3.1.1, Eq. 1-3); TOML section [rl]."""

    increment: float = 0.1
    """I in Eq. 1: eligibility added when a state is visited (saturates at 1)."""
    decay: float = 0.99041915
    """delta in Eq. 2: per-step decay (half-life 72 steps)."""
    mode: str = "every_step"
    """'every_step': each control step spent in a state adds I; 'on_entry': only entering a new state."""

    def validate(self) -> TraceConfig:
        check_range("rl.increment", self.increment, 0, 1, lo_open=True)
        check_range("rl.decay", self.decay, 0, 1, lo_open=True)
        check(self.mode in ("every_step", "on_entry"), f"rl.mode must be 'every_step' or 'on_entry', got {self.mode!r}")
        return self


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


class SlotTraces:
    """Eligibility traces of ``n`` rig slots, each slot on its own trial clock ``t`` (0-based),
    with ``k`` memes active per step (an encoding's tilings; each raised, each tiling's entry
    judged on its own for ``on_entry``)."""

    def __init__(self, n: int, n_states: int, cfg: TraceConfig, k: int = 1):
        self.cfg, self.k = cfg, k
        self.scaled = np.zeros((n, n_states))
        self.prev = np.full((n, k), -1, dtype=np.int64)
        self.t0 = np.zeros(n, dtype=np.int64)
        # delta**k for k = -1 .. RENORM_STEPS and delta**-k, as Python scalar powers (exactly the
        # numbers a scalar d ** k gives), looked up per slot
        ks = range(-1, RENORM_STEPS + 1)
        self._pow = np.array([cfg.decay**k for k in ks])
        self._inv = np.array([cfg.decay ** (-k) for k in ks])

    def start(self, ids: np.ndarray) -> None:
        """Slots ``ids`` begin a new trial: all their traces are zero."""
        self.scaled[ids] = 0.0
        self.prev[ids] = -1
        self.t0[ids] = 0

    def visit(self, ids: np.ndarray, t: np.ndarray, states: np.ndarray) -> None:
        """Step ``t`` of slots ``ids`` in ``states`` ((n,), or (n, k) memes): decay all their
        traces, raise the active ones."""
        _visit_kernel(
            self.scaled,
            self.prev,
            self.t0,
            np.ascontiguousarray(ids, dtype=np.int64),
            np.ascontiguousarray(t, dtype=np.int64),
            np.ascontiguousarray(states, dtype=np.int64).reshape(len(ids), self.k),
            self._pow,
            self._inv,
            float(self.cfg.increment),
            self.cfg.mode == "on_entry",
        )

    def final(self, ids: np.ndarray, t: np.ndarray) -> np.ndarray:
        """True traces of slots ``ids`` whose trials ended after ``t`` steps (last raise at t - 1)."""
        return self.scaled[ids] * self._pow[t - 1 - self.t0[ids] + 1][:, None]


def _visit_kernel(scaled, prev, t0, ids, t, states, pow_, inv, increment, on_entry):  # pragma: no cover - compiled
    for j in range(ids.shape[0]):
        i = ids[j]
        k = t[j] - t0[i]
        if k >= RENORM_STEPS:  # fold the decay so far into the stored traces
            scaled[i, :] *= pow_[k + 1]
            t0[i] = t[j]
            k = 0
        for q in range(states.shape[1]):
            s = states[j, q]
            if on_entry:
                entered = s != prev[i, q]
                prev[i, q] = s
                if not entered:
                    continue
            true = scaled[i, s] * pow_[k + 1]
            scaled[i, s] = min(true + increment, 1.0) * inv[k + 1]


_visit_kernel = compiled(_visit_kernel)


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
