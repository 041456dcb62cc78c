"""Learning curves: success rate over runs with 95% confidence intervals (Figures 2-6).

Every learner's raw outcomes are (runs, steps, ...) where a step is one trial per robot (RL) or
one generation (GA: k trials per robot; memetic: 1). A curve point averages each run's successes
over a block of steps (10 trials for RL, as in Figure 2; one generation for the population
learners), then averages over runs. The 95% interval is the normal approximation over runs,
mean +- 1.96 * sd / sqrt(runs), clipped to [0, 1].
"""

from __future__ import annotations

import numpy as np

from memetic_mj.rig.task import Outcome


def mean_ci95(per_run: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over axis 0 and its 95% interval (normal approximation)."""
    per_run = np.asarray(per_run, float)
    r = per_run.shape[0]
    mean = per_run.mean(axis=0)
    if r < 2:
        return mean, mean.copy(), mean.copy()
    half = 1.96 * per_run.std(axis=0, ddof=1) / np.sqrt(r)
    return mean, np.clip(mean - half, 0, 1), np.clip(mean + half, 0, 1)


def per_step_success(outcome: np.ndarray) -> np.ndarray:
    """(runs, steps) fraction of successful trials in each step (over population and k)."""
    o = outcome.reshape(outcome.shape[0], outcome.shape[1], -1)
    return (o == Outcome.SUCCESS).mean(axis=2)


def block_means(values: np.ndarray, block: int) -> np.ndarray:
    """Means over consecutive blocks of ``block`` steps along axis 1 (a partial last block is dropped)."""
    nb = values.shape[1] // block
    return values[:, : nb * block].reshape(values.shape[0], nb, block, *values.shape[2:]).mean(axis=2)


def curve(
    outcome: np.ndarray,
    length: np.ndarray,
    trials_per_step: int,
    population: int,
    block: int,
    generations: bool,
    end_s: np.ndarray | None = None,
) -> list[dict]:
    """Rows of curve.csv. ``trials_per_step``: trials per robot in one step (RL 1, GA k, memetic 1).
    With ``end_s`` (each trial's end on the fleet clock, shaped as ``outcome``), each row also
    gets ``fleet_time_s``: the mean over runs of the time by which the block's last trial ended."""
    runs, steps = outcome.shape[:2]
    block_end = None
    if end_s is not None:
        nb = steps // block
        e = end_s.reshape(runs, steps, -1).max(axis=2)[:, : nb * block].reshape(runs, nb, block)
        block_end = e[:, :, -1].mean(axis=0) if nb else np.zeros(0)
    succ = block_means(per_step_success(outcome), block)
    mean, lo, hi = mean_ci95(succ)
    o = outcome.reshape(runs, steps, -1)
    ln = length.reshape(runs, steps, -1).astype(float)
    rows = []
    for b in range(succ.shape[1]):
        sl = slice(b * block, (b + 1) * block)
        tpr = (b + 1) * block * trials_per_step
        row = {"generation": (b + 1) * block} if generations else {}
        row |= {
            "trials_per_robot": tpr,
            "total_trials": tpr * population,
        }
        if block_end is not None:
            row["fleet_time_s"] = round(float(block_end[b]), 6)
        row |= {
            "success_rate": float(mean[b]),
            "ci95_low": float(lo[b]),
            "ci95_high": float(hi[b]),
            "runs": runs,
            "capped": int((o[:, sl] == Outcome.CAPPED).sum()),
            "diverged": int((o[:, sl] == Outcome.DIVERGED).sum()),
            "mean_length_steps": float(ln[:, sl].mean()),
        }
        rows.append(row)
    return rows


def rl_curve(outcome: np.ndarray, length: np.ndarray, block: int = 10) -> list[dict]:
    """RL: blocks of ``block`` trials (Figure 2)."""
    return curve(outcome, length, 1, 1, block, generations=False)
