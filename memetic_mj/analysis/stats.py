"""Statistical tests over independent runs, with NumPy only.

The claims report uses the skewness-corrected t tests below (:func:`welch_test`,
:func:`welch_arrays`); the percentile bootstraps (:func:`bootstrap_diff`,
:func:`bootstrap_lower_bound`) were the second wave's tests and remain for comparison, and
:func:`bootstrap_paired` is ``validate``'s curve TOST. The tests are of means: the paper's
claims are about mean success rates over runs, and per-run values of different learners have
different granularity (an RL run's 10-trial window takes values in steps of 0.1, a population's
averages 500 trials), so a rank test would answer a different question (an earlier report used Mann-Whitney tests
and read coarse RL windows wrongly; they were removed).
"""

from __future__ import annotations

import math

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


# -- skewness-corrected t tests (the claims' tests since the third wave) ------------------------
#
# At 10 runs the percentile bootstrap above is too liberal: its intervals are too narrow (no t
# quantile, and the plug-in variance) and per-run success rates are skewed (bounded at 1, most
# runs near it, a few behind). The claims use Welch's t for two groups and Student's t for one,
# each with Hall's (1992) transformation of the studentized statistic, which removes the
# first-order effect of skewness: with A = k3 / se^3 (k3 the third cumulant of the estimate,
# se its standard error), T -> T + A (2 T^2 + 1) / 6 + A^2 T^3 / 27, a monotone map inverted in
# closed form for the interval. Their size is measured by simulation
# (:mod:`memetic_mj.analysis.size`, ``benchmarks/size.py``, the README's table). Student's t
# distribution is computed here (NumPy only) from the regularized incomplete beta function.

LEVEL_FACTOR = 0.9
"""The claims' tests run at LEVEL_FACTOR x alpha (0.045 for alpha = 0.05): at 10 runs, on per-run
values shaped like the studies' (skewed population windows), Hall's correction leaves the size at
up to 5.7 % at the nominal level; at 0.9 alpha the largest measured rate is 5.2 % (the README's
table, ``benchmarks/size.py``), at the price of a little power where the data are symmetric."""

_LGAMMA = np.vectorize(math.lgamma, otypes=[float])


def _betacf(a: np.ndarray, b: np.ndarray, x: np.ndarray, iterations: int = 300) -> np.ndarray:
    """The continued fraction of the incomplete beta function (modified Lentz), elementwise."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c = np.ones_like(x)
    d = 1.0 - qab * x / qap
    d = np.where(np.abs(d) < tiny, tiny, d)
    d = 1.0 / d
    h = d.copy()
    for m in range(1, iterations + 1):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = np.where(np.abs(d) < tiny, tiny, d)
        c = 1.0 + aa / c
        c = np.where(np.abs(c) < tiny, tiny, c)
        d = 1.0 / d
        h = h * d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = np.where(np.abs(d) < tiny, tiny, d)
        c = 1.0 + aa / c
        c = np.where(np.abs(c) < tiny, tiny, c)
        d = 1.0 / d
        delta = d * c
        h = h * delta
        if np.all(np.abs(delta - 1.0) < 1e-14):
            break
    return h


def _betacf_scalar(a: float, b: float, x: float, iterations: int = 300) -> float:
    """:func:`_betacf` for one value, in plain floats (the claims' scalar tests: ~100x faster)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) >= tiny else tiny)
    h = d
    for m in range(1, iterations + 1):
        m2 = 2 * m
        for aa in (m * (b - m) * x / ((qam + m2) * (a + m2)), -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))):
            d = 1.0 + aa * d
            d = 1.0 / (d if abs(d) >= tiny else tiny)
            c = 1.0 + aa / c
            c = c if abs(c) >= tiny else tiny
            delta = d * c
            h *= delta
        if abs(delta - 1.0) < 1e-14:
            break
    return h


def _betainc_scalar(a: float, b: float, x: float) -> float:
    if x <= 0:
        return 0.0
    if x >= 1:
        return 1.0
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1) / (a + b + 2):
        return front * _betacf_scalar(a, b, x) / a
    return 1.0 - front * _betacf_scalar(b, a, 1.0 - x) / b


def betainc(a, b, x) -> np.ndarray:
    """The regularized incomplete beta function I_x(a, b), elementwise (a, b > 0, 0 <= x <= 1)."""
    a, b, x = np.broadcast_arrays(*(np.asarray(v, float) for v in (a, b, x)))
    if a.size <= 4:  # the claims' tests: one value at a time
        return np.array([_betainc_scalar(*v) for v in zip(a.ravel(), b.ravel(), x.ravel(), strict=True)]).reshape(a.shape)
    out = np.where(x <= 0, 0.0, 1.0)
    inner = (x > 0) & (x < 1)
    if inner.any():
        ai, bi, xi = a[inner], b[inner], x[inner]
        ln_front = _LGAMMA(ai + bi) - _LGAMMA(ai) - _LGAMMA(bi) + ai * np.log(xi) + bi * np.log1p(-xi)
        front = np.exp(ln_front)
        direct = xi < (ai + 1) / (ai + bi + 2)
        val = np.empty_like(xi)
        if direct.any():
            val[direct] = front[direct] * _betacf(ai[direct], bi[direct], xi[direct]) / ai[direct]
        if (~direct).any():
            nd = ~direct
            val[nd] = 1.0 - front[nd] * _betacf(bi[nd], ai[nd], 1.0 - xi[nd]) / bi[nd]
        out[inner] = val
    return out


def t_sf(t, df) -> np.ndarray:
    """P(T > t) for Student's t with ``df`` degrees of freedom (elementwise; +-inf allowed)."""
    t, df = np.broadcast_arrays(np.asarray(t, float), np.asarray(df, float))
    with np.errstate(over="ignore", invalid="ignore"):
        x = np.where(np.isinf(t), 0.0, df / (df + t * t))
    tail = 0.5 * betainc(df / 2, 0.5, x)
    return np.where(t > 0, tail, 1.0 - tail)


def norm_ppf(q) -> np.ndarray:
    """The standard normal quantile (Acklam's rational approximation, relative error < 1.2e-9)."""
    q = np.asarray(q, float)
    a = (
        -3.969683028665376e01,
        2.209460984245205e02,
        -2.759285104469687e02,
        1.383577518672690e02,
        -3.066479806614716e01,
        2.506628277459239e00,
    )
    b = (-5.447609879822406e01, 1.615858368580409e02, -1.556989798598866e02, 6.680131188771972e01, -1.328068155288572e01)
    c = (
        -7.784894002430293e-03,
        -3.223964580411365e-01,
        -2.400758277161838e00,
        -2.549732539343734e00,
        4.374664141464968e00,
        2.938163982698783e00,
    )
    d = (7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e00, 3.754408661907416e00)
    lo = np.minimum(q, 1 - q)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.sqrt(-2 * np.log(lo))
        tail = (((((c[0] * r + c[1]) * r + c[2]) * r + c[3]) * r + c[4]) * r + c[5]) / (
            (((d[0] * r + d[1]) * r + d[2]) * r + d[3]) * r + 1
        )
        tail = np.where(q < 0.5, tail, -tail)
        u = q - 0.5
        v = u * u
        mid = (
            (((((a[0] * v + a[1]) * v + a[2]) * v + a[3]) * v + a[4]) * v + a[5])
            * u
            / (((((b[0] * v + b[1]) * v + b[2]) * v + b[3]) * v + b[4]) * v + 1)
        )
    return np.where(lo < 0.02425, tail, mid)


def t_pdf(t, df) -> np.ndarray:
    t, df = np.broadcast_arrays(np.asarray(t, float), np.asarray(df, float))
    ln = _LGAMMA((df + 1) / 2) - _LGAMMA(df / 2) - 0.5 * np.log(df * np.pi) - (df + 1) / 2 * np.log1p(t * t / df)
    return np.exp(ln)


def t_ppf(q, df) -> np.ndarray:
    """The ``q`` quantile of Student's t with ``df`` degrees of freedom (0 < q < 1): a
    Cornish-Fisher start from the normal quantile, then Newton steps on :func:`t_sf`. Quantiles
    those steps have not reached after 50 (the far tails of few degrees of freedom: t(0.999, 1)
    is 318) are found by bisection on a bracket doubled until it holds them."""
    q, df = np.broadcast_arrays(np.asarray(q, float), np.asarray(df, float))
    z = norm_ppf(q)
    x = z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)
    x = np.clip(x, -50.0, 50.0)
    for _ in range(50):
        step = (1.0 - t_sf(x, df) - q) / t_pdf(x, df)
        x = x - np.clip(step, -5.0, 5.0)
        ok = np.abs(step) < 1e-12 * np.maximum(1.0, np.abs(x))
        if np.all(ok):
            return x
    far = ~ok
    x = np.array(x, copy=True)
    x[far] = _t_ppf_bisect(q[far], df[far])
    return x


def _t_ppf_bisect(q: np.ndarray, df: np.ndarray) -> np.ndarray:
    """:func:`t_ppf` by bisection (the far tails): the cdf is monotone, so this always converges."""
    lo, hi = np.full(q.shape, -1.0), np.full(q.shape, 1.0)
    for _ in range(1100):  # the bracket doubles until it holds q (|t| < 2^1100 covers every float)
        low = 1.0 - t_sf(lo, df) > q
        high = 1.0 - t_sf(hi, df) < q
        if not (low.any() or high.any()):
            break
        lo, hi = np.where(low, 2 * lo, lo), np.where(high, 2 * hi, hi)
    for _ in range(200):
        mid = (lo + hi) / 2
        below = 1.0 - t_sf(mid, df) < q
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        if np.all(hi - lo <= 1e-13 * np.maximum(1.0, np.abs(mid))):
            break
    return (lo + hi) / 2


def _cumulants(x: np.ndarray):
    """Per row of ``x`` (N, n): the mean, the variance of the mean, its third cumulant
    (unbiased k3 / n^2) and the Welch-Satterthwaite term (var of the mean)^2 / (n - 1)."""
    n = x.shape[1]
    m = x.mean(axis=1)
    if n < 2:
        z = np.zeros(len(x))
        return m, z, z, z
    v = x.var(axis=1, ddof=1) / n
    k3 = ((x - m[:, None]) ** 3).mean(axis=1) * n**2 / ((n - 1) * (n - 2)) / n**2 if n > 2 else np.zeros(len(x))
    return m, v, k3, v**2 / (n - 1)


def _hall(t: np.ndarray, a: np.ndarray) -> np.ndarray:
    return t + a * (2 * t**2 + 1) / 6 + a**2 * t**3 / 27


def _hall_inverse(g: np.ndarray, a: np.ndarray) -> np.ndarray:
    small = np.abs(a) < 1e-12
    a1 = np.where(small, 1.0, a)
    return np.where(small, g, 3 / a1 * (np.cbrt(1 + a1 * (g - a1 / 6)) - 1))


def welch_arrays(a: np.ndarray, b: np.ndarray | None = None, level: float = 0.90) -> dict[str, np.ndarray]:
    """The skewness-corrected t test (module comment) for many data sets at once: ``a`` (N, na)
    and ``b`` (N, nb) (Welch's, for mean(a) - mean(b)), or ``a`` alone (Student's, for mean(a)).
    Per data set: the estimate ``diff``, its standard error ``se``, degrees of freedom ``df``, the
    two-sided ``level`` interval (``lo``, ``hi``) and the one-sided p values of H1: > 0 (``p``)
    and H1: < 0 (``p_reverse``). A data set of zero variance has the point as its interval and p
    0 or 1 by the sign of the estimate (1 both ways when it is 0)."""
    a = np.atleast_2d(np.asarray(a, float))
    ma, va, ka, wa = _cumulants(a)
    if b is None:
        d, se2, k3, w = ma, va, ka, wa
    else:
        b = np.atleast_2d(np.asarray(b, float))
        mb, vb, kb, wb = _cumulants(b)
        d, se2, k3, w = ma - mb, va + vb, ka - kb, wa + wb
    zero = se2 <= 0
    safe = np.where(zero, 1.0, se2)
    df = np.where(zero | (w <= 0), 1.0, np.maximum(safe**2 / np.where(w > 0, w, 1.0), 1.0))
    se = np.sqrt(se2)
    skew = np.where(zero, 0.0, k3 / safe**1.5)
    t = np.where(zero, 0.0, d / np.sqrt(safe))
    h = _hall(t, skew)
    c = t_ppf(np.full(len(d), (1 + level) / 2), df)
    lo = np.where(zero, d, d - se * _hall_inverse(c, skew))
    hi = np.where(zero, d, d - se * _hall_inverse(-c, skew))
    p = np.where(zero, np.where(d > 0, 0.0, 1.0), t_sf(h, df))
    p_rev = np.where(zero, np.where(d < 0, 0.0, 1.0), t_sf(-h, df))
    return {"diff": d, "se": se, "df": df, "lo": lo, "hi": hi, "p": p, "p_reverse": p_rev}


def welch_test(a, b=None, level: float = 0.90) -> dict:
    """:func:`welch_arrays` for one data set: ``diff``, ``ci`` (two-sided ``level``), ``p`` (H1:
    mean(a) > mean(b), or mean(a) > 0 without ``b``), ``p_reverse`` (H1: <), ``se`` and ``df``."""
    rows = None if b is None else np.asarray(b, float).ravel()[None]
    r = welch_arrays(np.asarray(a, float).ravel()[None], rows, level)
    return {
        "diff": float(r["diff"][0]),
        "ci": (float(r["lo"][0]), float(r["hi"][0])),
        "p": float(r["p"][0]),
        "p_reverse": float(r["p_reverse"][0]),
        "se": float(r["se"][0]),
        "df": float(r["df"][0]),
    }


def t_bound_arrays(a: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """One-sided ``level`` lower and upper bounds of the mean of each row of ``a`` (N, n), each
    with error probability 1 - level (the one-group test of :func:`welch_arrays`); a row of zero
    variance: both are its mean."""
    r = welch_arrays(a, None, 2 * level - 1)
    return r["lo"], r["hi"]


def t_bounds(a, level: float = 0.95) -> tuple[float, float]:
    """:func:`t_bound_arrays` for one group of runs."""
    lo, hi = t_bound_arrays(np.asarray(a, float).ravel()[None], level)
    return float(lo[0]), float(hi[0])


RUNS_LIMIT = 100_000
"""The most runs per experiment :func:`runs_needed` reports; beyond it no practical number
would resolve the check (a difference at, or within a hair of, zero or the margin)."""


def runs_needed(gap: float, variances: tuple[float, ...], alpha: float, power: float = 0.8, limit: int = RUNS_LIMIT):
    """The fewest runs per experiment with which a one-sided t test at ``alpha`` detects a true
    ``gap`` (mean difference, or distance from a margin or threshold) with probability
    ``power``, given the per-run ``variances`` of the groups (one for a one-group test, two for
    Welch's): the smallest n >= 2 with gap / se(n) >= t(1 - alpha, df) + t(power, df). None when
    no number would (gap 0, or above ``limit``)."""
    gap = abs(float(gap))
    if gap == 0 or not math.isfinite(gap):
        return None
    v = float(sum(variances))
    if v == 0:
        return 2
    za, zb = 1.6448536269514722 if alpha == 0.05 else float(t_ppf(1 - alpha, 1e7)), float(t_ppf(power, 1e7))
    n = max(2, math.ceil((za + zb) ** 2 * v / gap**2))
    if n > limit:
        return None
    k = len(variances)
    while n <= limit:
        se = math.sqrt(v / n)
        if k == 1:
            df = n - 1
        else:  # Welch's df with n runs in each group
            df = (v / n) ** 2 / sum((vi / n) ** 2 / (n - 1) for vi in variances) if any(variances) else n - 1
        if gap / se >= float(t_ppf(1 - alpha, df)) + float(t_ppf(power, df)):
            return n
        n += max(1, n // 50)
    return None
