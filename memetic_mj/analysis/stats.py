"""Statistical tests over independent runs, with NumPy only.

The claims report uses :func:`bootstrap_diff` and :func:`bootstrap_lower_bound`: the paper's
claims are about mean success rates over runs, and per-run values of different learners have
different granularity (an RL run's 10-trial window takes values in steps of 0.1, a population's
averages 500 trials), so a rank test would answer a different question.

* :func:`mann_whitney_greater`: one-sided Mann-Whitney U test that values in ``a`` tend to exceed
  those in ``b`` (normal approximation with tie correction and continuity correction; adequate
  for the 10-100 runs per group used here).
"""

from __future__ import annotations

import math

import numpy as np


def _norm_sf(z: float) -> float:
    return 0.5 * math.erfc(z / math.sqrt(2))


def rankdata(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n with ties given their average rank."""
    x = np.asarray(x, float)
    order = np.argsort(x, kind="mergesort")
    ranks = np.empty(len(x))
    sx = x[order]
    i = 0
    while i < len(x):
        j = i
        while j + 1 < len(x) and sx[j + 1] == sx[i]:
            j += 1
        ranks[order[i : j + 1]] = 0.5 * (i + j) + 1
        i = j + 1
    return ranks


def mann_whitney_greater(a: np.ndarray, b: np.ndarray) -> dict:
    """One-sided test of H1: a is stochastically greater than b. Returns U, z and p."""
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    n1, n2 = len(a), len(b)
    ranks = rankdata(np.concatenate([a, b]))
    u = ranks[:n1].sum() - n1 * (n1 + 1) / 2
    n = n1 + n2
    _, counts = np.unique(np.concatenate([a, b]), return_counts=True)
    tie = (counts**3 - counts).sum() / (n * (n - 1)) if n > 1 else 0.0
    var = n1 * n2 / 12 * ((n + 1) - tie)
    if var <= 0:
        return {"U": float(u), "z": 0.0, "p": 1.0}
    z = (u - n1 * n2 / 2 - 0.5) / math.sqrt(var)
    return {"U": float(u), "z": float(z), "p": float(_norm_sf(z))}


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
