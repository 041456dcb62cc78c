"""Tests whose size holds whatever the shape of the per-run values: the claims' tests since the
fourth wave.

The per-run success rates of a study are skewed, bounded at 1, tied and sometimes hold a run or
two far behind the rest (a run that did not learn). At 10 runs a t test's size depends on that
shape; the tests here do not:

- **two groups** (superiority, equivalence, interaction): the *studentized permutation test*
  (Janssen 1997) of the Welch statistic. When the two groups have the same distribution
  (the null of "no difference between the learners") it is exact at any n and for any shape:
  its Monte Carlo p value ``(1 + #{T* >= T}) / (B + 1)`` over ``B`` random relabellings is a
  valid p value. Studentizing keeps it asymptotically valid when the groups differ in spread.
  A null of a non-zero difference (a smallest effect of interest, an equivalence margin) is
  tested on ``A - delta`` against ``B``.
- **one group against a threshold** (a success rate above 0.9): a *betting* test (Waudby-Smith
  & Ramdas, JRSS-B 2024): the capital ``K_t(m) = prod_i (1 + lambda_i (x_i - m))`` of a bet
  against "mean <= m", with ``lambda_i`` fixed from the runs before i (their predictable
  plug-in), is a nonnegative supermartingale for any distribution on [0, 1] with mean <= m, so
  by Ville's inequality it ever reaches 1 / alpha with probability at most alpha. The test is
  valid at every n, for every shape, at every look of a sequential design at once (no error
  spending needed), and inverted it gives the bounds the report shows.

Both are deterministic given their seed (the permutations come from an explicit
``numpy.random.Generator``). Their measured size and power on the studies' shapes are in
``results/stats/SIZE.md`` (``make size``).
"""

from __future__ import annotations

import math

import numpy as np

PERMUTATIONS = 9999
"""Random relabellings per two-group test in a claims report (p values to 1e-4)."""
TIE = 1e-9
"""Relative tolerance within which a relabelled statistic ties the observed one (counted as at
least as extreme): relabellings that swap equal values give the same statistic up to rounding."""
BET_TRUNCATION = 0.9
"""c in lambda <= c / m: every factor of the capital stays >= 1 - c > 0 (WSR 2024, Sec. 5). 0.9
rather than their 0.5-0.75: a success rate near 1 tested against 0.9 can gain only x - m <= 0.1 a
run, so the cap binds; measured on the studies' shapes, 0.9 keeps the size and doubles the power
at 40 runs (results/stats/SIZE.md)."""


def _welch_stats(sa, qa, na, sb, qb, nb):
    """The Welch statistic from group sums ``s`` and sums of squares ``q`` (any shapes)."""
    ma, mb = sa / na, sb / nb
    va = np.maximum(qa - sa * ma, 0.0) / (na - 1)
    vb = np.maximum(qb - sb * mb, 0.0) / (nb - 1)
    se = np.sqrt(va / na + vb / nb)
    d = ma - mb
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(se > 0, d / np.where(se > 0, se, 1.0), np.sign(d) * np.inf)
    return np.where((se == 0) & (d == 0), 0.0, t)


def permutation_arrays(
    a: np.ndarray, b: np.ndarray, rng: np.random.Generator, shift: float = 0.0, n_perm: int = PERMUTATIONS
) -> dict[str, np.ndarray]:
    """The studentized permutation test of ``mean(a) - mean(b) = shift`` for many data sets at
    once: ``a`` (N, na), ``b`` (N, nb), each at least 2 runs. Per data set: ``t`` (the Welch
    statistic of ``a - shift`` against ``b``), ``p`` (H1: the difference > shift) and
    ``p_reverse`` (H1: < shift), each ``(1 + #{T* at least as extreme}) / (B + 1)``. The ``B``
    relabellings are drawn from ``rng`` and shared by the data sets (each data set's p value is
    valid on its own)."""
    a = np.atleast_2d(np.asarray(a, float)) - shift
    b = np.atleast_2d(np.asarray(b, float))
    na, nb = a.shape[1], b.shape[1]
    if na < 2 or nb < 2:
        raise ValueError("the permutation test needs at least 2 runs in each group")
    x = np.concatenate([a, b], axis=1)
    n = na + nb
    t_obs = _welch_stats(a.sum(1), (a * a).sum(1), na, b.sum(1), (b * b).sum(1), nb)
    perms = rng.permuted(np.tile(np.arange(n), (n_perm, 1)), axis=1)
    mask = np.zeros((n_perm, n))
    np.put_along_axis(mask, perms[:, :na], 1.0, axis=1)  # 1 where a relabelling puts a run in group A
    s, q = x.sum(1, keepdims=True), (x * x).sum(1, keepdims=True)
    sa, qa = x @ mask.T, (x * x) @ mask.T
    t = _welch_stats(sa, qa, na, s - sa, q - qa, nb)
    tol = TIE * np.maximum(1.0, np.abs(np.where(np.isfinite(t_obs), t_obs, 0.0)))[:, None]
    ge = np.count_nonzero(t >= t_obs[:, None] - tol, axis=1)
    le = np.count_nonzero(t <= t_obs[:, None] + tol, axis=1)
    return {"t": t_obs, "p": (1 + ge) / (n_perm + 1), "p_reverse": (1 + le) / (n_perm + 1)}


def permutation_test(a, b, rng: np.random.Generator, shift: float = 0.0, n_perm: int = PERMUTATIONS) -> dict:
    """:func:`permutation_arrays` for one data set (``p``, ``p_reverse`` as floats)."""
    r = permutation_arrays(np.asarray(a, float).ravel()[None], np.asarray(b, float).ravel()[None], rng, shift, n_perm)
    return {"p": float(r["p"][0]), "p_reverse": float(r["p_reverse"][0])}


# -- betting -------------------------------------------------------------------------------------


def _lambdas(x: np.ndarray, alpha: float, n_plan: int) -> np.ndarray:
    """The predictable plug-in bets (WSR 2024, eq. 26, for a planned n): lambda_i from the runs
    before i, (N, n)."""
    n = x.shape[1]
    csum = np.cumsum(x, axis=1)
    t = np.arange(1, n + 1)
    mu = (0.5 + csum) / (t + 1)  # mu_hat_t after t runs
    dev = np.cumsum((x - mu) ** 2, axis=1)
    var = (0.25 + dev) / (t + 1)  # sigma_hat^2_t
    prev = np.concatenate([np.full((x.shape[0], 1), 0.25), var[:, :-1]], axis=1)  # sigma_hat^2_{i-1}
    return np.sqrt(2 * math.log(1 / alpha) / (n_plan * prev))


def _capital_max(x: np.ndarray, lam: np.ndarray, m: np.ndarray) -> np.ndarray:
    """max_t of the capital of betting against "mean <= m" (per data set, ``m`` (N,))."""
    with np.errstate(divide="ignore"):
        cap = np.minimum(lam, BET_TRUNCATION / np.maximum(m, 1e-12)[:, None])
    log_k = np.cumsum(np.log1p(cap * (x - m[:, None])), axis=1)
    with np.errstate(over="ignore"):  # a capital past the float range is inf: its p value is 0
        return np.exp(np.maximum(0.0, np.max(log_k, axis=1)))  # the capital starts at 1


def betting_arrays(x: np.ndarray, m, alpha: float, n_plan: int | None = None) -> dict[str, np.ndarray]:
    """The betting test of a mean on [0, 1] for many data sets (``x`` (N, n), runs in their
    order): per data set, whether "mean > m" is shown (``above``: the capital against mean <= m
    reached 1 / alpha) and whether "mean < m" is (``below``), each an error of at most alpha
    over every n and look; ``n_plan`` is the run count the bets are tuned for (default n)."""
    x = np.clip(np.atleast_2d(np.asarray(x, float)), 0.0, 1.0)
    n_plan = n_plan or x.shape[1]
    m = np.broadcast_to(np.asarray(m, float), (x.shape[0],))
    lam = _lambdas(x, alpha, n_plan)
    lam_low = _lambdas(1 - x, alpha, n_plan)
    above = _capital_max(x, lam, m) >= 1 / alpha
    below = _capital_max(1 - x, lam_low, 1 - m) >= 1 / alpha
    return {"above": above, "below": below}


def betting_bounds(x: np.ndarray, alpha: float, n_plan: int | None = None, iterations: int = 40) -> tuple:
    """The one-sided (1 - alpha) lower and upper bounds of the mean from the betting test (its
    inversion: the smallest m it cannot place the mean above, the largest it cannot place it
    below), per data set, by bisection (the capital falls as m rises)."""
    x = np.clip(np.atleast_2d(np.asarray(x, float)), 0.0, 1.0)
    n_plan = n_plan or x.shape[1]
    lam, lam_low = _lambdas(x, alpha, n_plan), _lambdas(1 - x, alpha, n_plan)
    out = []
    for data, bets in ((x, lam), (1 - x, lam_low)):
        lo, hi = np.zeros(len(x)), np.ones(len(x))
        for _ in range(iterations):
            mid = (lo + hi) / 2
            shown = _capital_max(data, bets, mid) >= 1 / alpha
            lo, hi = np.where(shown, mid, lo), np.where(shown, hi, mid)
        out.append(lo)
    return out[0], 1 - out[1]


# -- error spending over the looks of a sequential design ----------------------------------------


def spent(rule: str, t, alpha: float) -> np.ndarray:
    """The error spent by information fraction ``t`` (Lan-DeMets): ``pocock``
    alpha ln(1 + (e - 1) t); ``obrien_fleming`` 2 - 2 Phi(z_{1 - alpha/2} / sqrt(t))."""
    t = np.clip(np.asarray(t, float), 0.0, 1.0)
    if rule == "pocock":
        return alpha * np.log1p((math.e - 1) * t)
    if rule == "obrien_fleming":
        from memetic_mj.analysis.stats import norm_ppf

        z = float(norm_ppf(1 - alpha / 2))
        with np.errstate(divide="ignore"):
            return np.where(t > 0, 2 - 2 * _norm_cdf(z / np.sqrt(np.where(t > 0, t, 1.0))), 0.0)
    raise ValueError(f"unknown spending rule {rule!r}")


def _norm_cdf(z):
    return 0.5 * np.vectorize(math.erfc)(-np.asarray(z, float) / math.sqrt(2))


def look_levels(looks: tuple[int, ...], alpha: float, rule: str) -> tuple[float, ...]:
    """Each look's share of alpha: spent(t_k) - spent(t_{k-1}), t_k = looks[k] / looks[-1]. A
    test at look k at its share keeps the error over all looks at most alpha (their sum)."""
    t = np.asarray(looks, float) / looks[-1]
    s = spent(rule, t, alpha)
    return tuple(float(v) for v in np.diff(np.concatenate([[0.0], s])))


# -- the decisions of each check kind, for one data set or many ---------------------------------


def no_spread(*groups: np.ndarray) -> np.ndarray:
    """Per data set, whether every group is constant (the check's data have no spread: a test
    would rest on a point interval, so no verdict is given)."""
    out = None
    for g in groups:
        g = np.atleast_2d(g)
        flat = np.ptp(g, axis=1) == 0
        out = flat if out is None else out & flat
    return out


def permutation_superiority(a, b, rng: np.random.Generator, level: float, sesoi: float = 0.0, n_perm: int = PERMUTATIONS) -> dict:
    """ "mean(a) > mean(b)" by the studentized permutation test at ``level`` (a candidate measured
    in ``make size``; it loses its size where the groups differ in shape, see SIZE.md): ``holds``
    where p <= level, ``contradicted`` where the difference is shown below the sesoi."""
    a, b = np.atleast_2d(np.asarray(a, float)), np.atleast_2d(np.asarray(b, float))
    r = permutation_arrays(a, b, rng, 0.0, n_perm)
    below = permutation_arrays(a, b, rng, sesoi, n_perm)["p_reverse"] if sesoi > 0 else r["p_reverse"]
    flat = no_spread(a, b)
    contra = (below <= level) & ~flat
    return {"holds": (r["p"] <= level) & ~flat & ~contra, "contradicted": contra}


def permutation_equivalence(a, b, rng: np.random.Generator, level: float, margin: float, n_perm: int = PERMUTATIONS) -> dict:
    """|mean(a) - mean(b)| < margin by two shifted studentized permutation tests (the candidate)."""
    a, b = np.atleast_2d(np.asarray(a, float)), np.atleast_2d(np.asarray(b, float))
    lower = permutation_arrays(a, b, rng, -margin, n_perm)
    upper = permutation_arrays(a, b, rng, margin, n_perm)
    flat = no_spread(a, b)
    holds = (lower["p"] <= level) & (upper["p_reverse"] <= level) & ~flat
    return {"holds": holds, "contradicted": ((upper["p"] <= level) | (lower["p_reverse"] <= level)) & ~flat}


def paired(a, b, span: float = 1.0) -> np.ndarray:
    """The per-run differences of two groups of independent runs, paired by index (the first
    min(na, nb) runs of each), on [0, 1]: (a_i - b_i + span) / (2 span), ``span`` the largest
    |a_i - b_i| can be (1 for success rates; 2 for differences of them). Its mean is
    (difference + span) / (2 span)."""
    a, b = np.atleast_2d(np.asarray(a, float)), np.atleast_2d(np.asarray(b, float))
    n = min(a.shape[1], b.shape[1])
    return (a[:, :n] - b[:, :n] + span) / (2 * span)


def evidence(z: np.ndarray, m, level: float, n_plan: int | None = None) -> dict[str, np.ndarray]:
    """The betting evidence about the mean of ``z`` (N, n) on [0, 1] against ``m``: the largest
    capital against "mean <= m" (``e_above``) and against "mean >= m" (``e_below``); each is an
    e-value, so 1 / e is an anytime-valid p value, and a capital >= 1 / level shows the side."""
    z = np.clip(np.atleast_2d(np.asarray(z, float)), 0.0, 1.0)
    n_plan = n_plan or z.shape[1]
    m = np.broadcast_to(np.asarray(m, float), (z.shape[0],))
    up = _capital_max(z, _lambdas(z, level, n_plan), m)
    down = _capital_max(1 - z, _lambdas(1 - z, level, n_plan), 1 - m)
    return {"e_above": up, "e_below": down}


def superiority_decisions(a, b, level: float, sesoi: float = 0.0, n_plan: int | None = None, span: float = 1.0) -> dict:
    """ "mean(a) > mean(b)" at ``level``, valid for any distributions on [0, 1]: the betting
    test of the paired differences (:func:`paired`). ``p`` (H1: difference > 0), ``p_reverse``
    (H1: < 0) and ``p_below_sesoi`` (H1: < sesoi), each 1 / capital capped at 1; ``holds``
    where the difference is shown above 0, ``contradicted`` where it is shown below the sesoi
    (below 0 without one: the advantage, if any, is too small to matter). Data sets whose groups
    are all constant get neither. ``span``: as :func:`paired` (the sesoi is on the differences'
    own scale)."""
    z = paired(a, b, span)
    zero = evidence(z, 0.5, level, n_plan)
    low = evidence(z, (1 + sesoi / span) / 2, level, n_plan) if sesoi > 0 else zero
    flat = no_spread(np.atleast_2d(a), np.atleast_2d(b))
    contra = (low["e_below"] >= 1 / level) & ~flat
    out = {
        "p": np.minimum(1.0, 1 / zero["e_above"]),
        "p_reverse": np.minimum(1.0, 1 / zero["e_below"]),
        "contradicted": contra,
        "holds": (zero["e_above"] >= 1 / level) & ~flat & ~contra,
    }
    if sesoi > 0:
        out["p_below_sesoi"] = np.minimum(1.0, 1 / low["e_below"])
    return out


def equivalence_decisions(a, b, level: float, margin: float, n_plan: int | None = None) -> dict:
    """|mean(a) - mean(b)| < margin at ``level`` (two one-sided betting tests of the paired
    differences): ``p_above_lower`` (H1: diff > -margin), ``p_below_upper`` (H1: diff < margin);
    ``holds`` where both are shown, ``contradicted`` where the difference is shown beyond either
    side of the margin."""
    z = paired(a, b)
    lower = evidence(z, (1 - margin) / 2, level, n_plan)
    upper = evidence(z, (1 + margin) / 2, level, n_plan)
    flat = no_spread(np.atleast_2d(a), np.atleast_2d(b))
    shown = 1 / level
    holds = (lower["e_above"] >= shown) & (upper["e_below"] >= shown) & ~flat
    contra = ((upper["e_above"] >= shown) | (lower["e_below"] >= shown)) & ~flat
    return {
        "p_above_lower": np.minimum(1.0, 1 / lower["e_above"]),
        "p_below_upper": np.minimum(1.0, 1 / upper["e_below"]),
        "holds": holds,
        "contradicted": contra,
    }


def threshold_decisions(x, threshold: float, level: float, n_plan: int | None = None) -> dict:
    """ "mean(x) > threshold" by the betting test at ``level``: ``holds`` where the mean is shown
    above it, ``contradicted`` where shown below; constant data sets get neither."""
    x = np.atleast_2d(np.asarray(x, float))
    r = betting_arrays(x, threshold, level, n_plan)
    flat = no_spread(x)
    return {"holds": r["above"] & ~flat, "contradicted": r["below"] & ~flat}


# -- runs needed, on the data's own shape --------------------------------------------------------

RESAMPLES = 100
"""Resampled studies per run count when :func:`runs_to` estimates a test's power."""
RUNS_CAP = 20_000
"""The most runs per experiment :func:`runs_to` looks at; beyond it: no practical number."""
RESAMPLE_SEED = 20261222


def runs_to(shown, z: np.ndarray, power: float, start: int = 2, cap: int = RUNS_CAP) -> int | None:
    """The fewest runs per experiment n with which a study drawing its runs from the observed
    per-run values ``z`` (resampled with replacement: the data's own shape) would show what
    ``shown(samples (R, n), n) -> (R,) bool`` asks with probability ``power`` (None: not within
    ``cap`` runs). Deterministic (a fixed seed)."""
    z = np.asarray(z, float).ravel()
    if z.size < 2:
        return None
    rng = np.random.default_rng(RESAMPLE_SEED)

    def ok(n: int) -> bool:
        return float(np.mean(shown(z[rng.integers(0, z.size, (RESAMPLES, n))], n))) >= power

    lo, n = max(1, start - 1), max(2, start)
    while not ok(n):
        lo, n = n, 2 * n
        if n > cap:
            return None
    while n - lo > max(1, n // 50):  # bisection to 2 %
        mid = (lo + n) // 2
        lo, n = (lo, mid) if ok(mid) else (mid, n)
    return n
