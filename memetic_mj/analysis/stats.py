"""Statistical tests over independent runs, with NumPy only.

The claims report uses :func:`bootstrap_diff` and :func:`bootstrap_lower_bound`: the paper's
claims are about mean success rates over runs, and per-run values of different learners have
different granularity (an RL run's 10-trial window takes values in steps of 0.1, a population's
averages 500 trials), so a rank test would answer a different question (an earlier report used Mann-Whitney tests
and read coarse RL windows wrongly; they were removed).
"""

from __future__ import annotations

import numpy as np


def bootstrap_diff(a: np.ndarray, b: np.ndarray, n_boot: int = 10000, seed: int = 0, level: float = 0.90) -> dict:
    """Bootstrap over runs of mean(a) - mean(b): the difference, its two-sided ``level`` percentile
    interval, and the one-sided p-value of H1: mean(a) > mean(b), p = P*(diff* <= 0).

    Each group is resampled with replacement on its own; a fixed seed makes the report
    deterministic.
    """
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    rng = np.random.default_rng(seed)
    ma = a[rng.integers(0, len(a), size=(n_boot, len(a)))].mean(axis=1)
    mb = b[rng.integers(0, len(b), size=(n_boot, len(b)))].mean(axis=1)
    d = ma - mb
    lo, hi = np.quantile(d, [(1 - level) / 2, (1 + level) / 2])
    p = (np.count_nonzero(d <= 0) + 1) / (n_boot + 1)
    return {"diff": float(a.mean() - b.mean()), "ci": (float(lo), float(hi)), "p": float(p)}


def bootstrap_lower_bound(a: np.ndarray, level: float = 0.95, n_boot: int = 10000, seed: int = 0) -> float:
    """One-sided lower ``level`` percentile-bootstrap bound of the mean over runs."""
    a = np.asarray(a, float).ravel()
    rng = np.random.default_rng(seed)
    m = a[rng.integers(0, len(a), size=(n_boot, len(a)))].mean(axis=1)
    return float(np.quantile(m, 1 - level))


def bootstrap_paired(d: np.ndarray, n_boot: int = 10000, seed: int = 0, level: float = 0.90) -> dict:
    """Bootstrap over pairs of the mean paired difference ``d`` (one value per pair): the mean and
    its two-sided ``level`` percentile interval (pairs resampled with replacement, fixed seed)."""
    d = np.asarray(d, float).ravel()
    rng = np.random.default_rng(seed)
    m = d[rng.integers(0, len(d), size=(n_boot, len(d)))].mean(axis=1)
    lo, hi = np.quantile(m, [(1 - level) / 2, (1 + level) / 2])
    return {"diff": float(d.mean()), "ci": (float(lo), float(hi))}
