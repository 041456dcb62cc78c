"""The fleet clock (Hougen et al., Sec. 4): when each trial starts and ends, in simulated time.

A robot's trial takes ``length`` control steps of ``control_period_s`` each. A robot runs its
trials one after another; the schedule says when it may start the next:

* ``generational``: generation g+1 starts for every robot of a run when the slowest robot of
  generation g has ended (a robot's k fitness trials run back to back within its generation);
* ``async``: a robot starts its next trial when its own trial ends.

A single robot (RL, SARSA) is both: its clock is its own cumulative driving time. Start and end
times are pure functions of the lengths and the schedule, so they are computed from runs.npz's
``length`` (and saved beside it) rather than timed during training; the asynchronous learners'
event order (:mod:`memetic_mj.experiments.asynchronous`) follows the same clock and is tested
against it.

The *waiting fraction* of a run is the share of robot time spent waiting for other robots:
1 - (time driving) / (time until the end of each robot's last step), where a generational
step ends when its generation does. It is 0 for the asynchronous schedule and for one robot.
"""

from __future__ import annotations

import numpy as np

from memetic_mj.learners.base import SCHEDULES
from memetic_mj.rig.task import Outcome

FLEET_WINDOW_S = 150.0
"""Width of a fleet-time window of ``curve_time.csv``, Figure 7 and claim 7 (s): about 10 trials
of a robot at the mean trial length (14.7 s kinematic), as the 10-trial windows of Figs. 2, 4, 6."""


TIME_FIELDS = ["fleet_time_s", "success_rate", "ci95_low", "ci95_high", "runs", "trials_per_run"]
"""Columns of ``curve_time.csv``."""


def fleet_steps(length: np.ndarray, schedule: str) -> tuple[np.ndarray, np.ndarray]:
    """Start and end of every trial in control steps of the fleet clock, from the lengths
    (runs, steps, population, k) of an experiment: two int64 arrays of that shape."""
    if schedule not in SCHEDULES:
        raise ValueError(f"schedule must be one of {SCHEDULES}, got {schedule!r}")
    ln = np.asarray(length, dtype=np.int64)
    if ln.ndim != 4:
        raise ValueError(f"lengths must be (runs, steps, population, k), got shape {ln.shape}")
    within = np.cumsum(ln, axis=3)  # a robot's k trials of one step run back to back
    if schedule == "async":
        r, s, p, k = ln.shape
        chain = np.cumsum(np.moveaxis(ln, 2, 1).reshape(r, p, s * k), axis=2)  # each robot's own clock
        end = np.moveaxis(chain.reshape(r, p, s, k), 1, 2)
        return end - ln, end
    busy = within[..., -1]  # (runs, steps, population): each robot's time in each step
    gen_end = np.cumsum(busy.max(axis=2), axis=1)  # (runs, steps)
    gen_start = gen_end - busy.max(axis=2)
    end = gen_start[:, :, None, None] + within
    return end - ln, end


def fleet_times(length: np.ndarray, schedule: str, control_period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Start and end of every trial in simulated seconds (float64), shaped as ``length``."""
    start, end = fleet_steps(length, schedule)
    return start * control_period_s, end * control_period_s


def step_ends(length: np.ndarray, schedule: str) -> np.ndarray:
    """(runs, steps, population) control step at which each robot's step ends for the schedule:
    its generation's end (generational), or its own last trial's end (async)."""
    _, end = fleet_steps(length, schedule)
    if schedule == "async":
        return end[..., -1]
    gen_end = end[..., -1].max(axis=2)
    return np.broadcast_to(gen_end[:, :, None], end.shape[:3])


def waiting_fraction(length: np.ndarray, schedule: str) -> np.ndarray:
    """(runs,) share of each run's robot time spent waiting for other robots (see the module doc)."""
    ln = np.asarray(length, dtype=np.int64)
    busy = ln.sum(axis=(1, 3)).astype(float)  # (runs, population)
    horizon = step_ends(ln, schedule)[:, -1, :].astype(float)  # each robot's time to its last step's end
    return 1.0 - busy.sum(axis=1) / np.maximum(horizon.sum(axis=1), 1.0)


def horizon(end: np.ndarray) -> np.ndarray:
    """(runs,) the fleet time at which a run's first robot runs out of budget (the end of its last
    trial), in ``end``'s unit: a fleet-time curve stops there, while every robot is still learning."""
    return end[:, -1, :, -1].min(axis=1)


def _window_steps(width_s: float, control_period_s: float) -> int:
    return max(1, int(round(width_s / control_period_s)))


def window_success(outcome: np.ndarray, end: np.ndarray, at_s, width_s: float, control_period_s: float) -> np.ndarray:
    """(runs, len(at_s)) success rate of each run's trials that end in the fleet-time window
    (T - width, T] for each T in ``at_s`` (s); ``end`` in control steps (:func:`fleet_steps`).
    NaN where a run has no trial ending there, or T is past its horizon."""
    runs = outcome.shape[0]
    succ = (outcome.reshape(runs, -1) == Outcome.SUCCESS).astype(float)
    e = end.reshape(runs, -1)
    w = _window_steps(width_s, control_period_s)
    hz = horizon(end)
    out = np.full((runs, len(at_s)), np.nan)
    for j, t_s in enumerate(at_s):  # a few named times; vectorized over runs and trials
        t = int(round(t_s / control_period_s))
        sel = (e > t - w) & (e <= t)
        n = sel.sum(axis=1)
        ok = (n > 0) & (t <= hz)
        out[ok, j] = (succ * sel).sum(axis=1)[ok] / n[ok]
    return out


def time_curve(outcome: np.ndarray, end: np.ndarray, control_period_s: float, width_s: float = FLEET_WINDOW_S) -> list[dict]:
    """Rows of ``curve_time.csv``: consecutive fleet-time windows (T - width, T] up to the
    earliest horizon over runs (``end`` in control steps); per window the mean over runs of each
    run's success rate of the trials ending in it, its 95% interval (normal approximation over
    the runs with a trial there) and the mean trials per run."""
    from memetic_mj.analysis.curves import mean_ci95

    runs = outcome.shape[0]
    w = _window_steps(width_s, control_period_s)
    n = int(horizon(end).min() // w)
    if n < 1:
        return []
    succ = (outcome.reshape(runs, -1) == Outcome.SUCCESS).ravel()
    idx = (end.reshape(runs, -1) - 1) // w  # trial ending at e lies in window (idx w, (idx + 1) w]
    keep = ((idx >= 0) & (idx < n)).ravel()
    key = (np.arange(runs)[:, None] * n + idx).ravel()[keep]
    count = np.bincount(key, minlength=runs * n).reshape(runs, n)
    wins = np.bincount(key, weights=succ[keep], minlength=runs * n).reshape(runs, n)
    rows = []
    for j in range(n):
        has = count[:, j] > 0
        v = wins[has, j] / count[has, j]
        mean, lo, hi = mean_ci95(v[:, None]) if v.size else (np.array([np.nan]),) * 3
        rows.append(
            {
                "fleet_time_s": round(w * (j + 1) * control_period_s, 6),
                "success_rate": float(mean[0]),
                "ci95_low": float(lo[0]),
                "ci95_high": float(hi[0]),
                "runs": int(has.sum()),
                "trials_per_run": float(count[:, j].mean()),
            }
        )
    return rows
