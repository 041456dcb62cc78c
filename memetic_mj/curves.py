"""Learning curves: success rate over runs with 95% confidence intervals (Figures 2-6).

A curve point averages each run's successes over a block (10 trials for RL, as in Figure 2),
then averages over runs. The 95% interval is the normal approximation over runs,
mean +- 1.96 * sd / sqrt(runs), clipped to [0, 1].
"""

from __future__ import annotations

import numpy as np


def mean_ci95(per_run: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over axis 0 and its 95% interval (normal approximation)."""
    per_run = np.asarray(per_run, float)
    r = per_run.shape[0]
    mean = per_run.mean(axis=0)
    if r < 2:
        return mean, mean.copy(), mean.copy()
    half = 1.96 * per_run.std(axis=0, ddof=1) / np.sqrt(r)
    return mean, np.clip(mean - half, 0, 1), np.clip(mean + half, 0, 1)


def rl_curve(outcome: np.ndarray, length: np.ndarray, block: int = 10, capped_code: int = 4, diverged_code: int = 5):
    """Rows of curve.csv for RL: one per block of ``block`` trials (runs, trials) arrays."""
    runs, trials = outcome.shape
    nb = trials // block
    succ = (outcome[:, : nb * block] == 1).reshape(runs, nb, block).mean(axis=2)
    mean, lo, hi = mean_ci95(succ)
    oc = outcome[:, : nb * block].reshape(runs, nb, block)
    ln = length[:, : nb * block].reshape(runs, nb, block)
    rows = []
    for b in range(nb):
        x = (b + 1) * block
        rows.append(
            {
                "trials_per_robot": x,
                "total_trials": x,
                "success_rate": float(mean[b]),
                "ci95_low": float(lo[b]),
                "ci95_high": float(hi[b]),
                "runs": runs,
                "capped": int((oc[:, b] == capped_code).sum()),
                "diverged": int((oc[:, b] == diverged_code).sum()),
                "mean_length_steps": float(ln[:, b].mean()),
            }
        )
    return rows
