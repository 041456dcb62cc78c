"""The statistics the claims rest on, pinned to closed forms and to hand-worked values: the
incomplete beta function and Student's t (both code paths), the normal quantile, the cumulants
and Hall's transformation, the skewness-corrected tests, the one-group bounds, the runs-needed
search and the percentile bootstraps."""

import math

import numpy as np
import pytest

from memetic_mj.analysis import stats as S

# -- the incomplete beta function -----------------------------------------------------------------

GRID = [(a, b, x) for a in (0.5, 1.0, 2.5, 7.0, 40.0) for b in (0.5, 1.0, 3.0, 12.0) for x in (1e-6, 0.05, 0.3, 0.5, 0.77, 0.999)]


def _grid():
    a, b, x = (np.array(v) for v in zip(*GRID, strict=True))
    return a, b, x


def test_betainc_closed_forms_on_both_paths():
    """I_x(1, 1) = x, I_x(a, 1) = x^a, I_x(1, b) = 1 - (1 - x)^b, I_x(1/2, 1/2) = 2 asin(sqrt x) / pi,
    on the scalar path (at most 4 values) and the vectorized one (more), to 1e-12."""
    x = np.array([1e-6, 0.01, 0.2, 0.49, 0.5, 0.51, 0.8, 0.999])
    for a, b, want in (
        (1.0, 1.0, x),
        (3.0, 1.0, x**3),
        (0.5, 1.0, np.sqrt(x)),
        (1.0, 4.0, 1 - (1 - x) ** 4),
        (1.0, 0.5, 1 - np.sqrt(1 - x)),
        (0.5, 0.5, 2 * np.arcsin(np.sqrt(x)) / np.pi),
    ):
        vec = S.betainc(a, b, x)  # 8 values: the array path
        assert vec.shape == x.shape
        np.testing.assert_allclose(vec, want, rtol=1e-11, atol=1e-13)
        for xi, wi in zip(x, want, strict=True):  # one at a time: the scalar path
            assert float(S.betainc(a, b, xi)) == pytest.approx(wi, rel=1e-11, abs=1e-13)


def test_betainc_binomial_identity_for_integer_parameters():
    """For integers a, b: I_x(a, b) = P(Binomial(a + b - 1, x) >= a)."""
    rows = []
    for a in (1, 2, 5, 9, 30):
        for b in (1, 3, 8, 25):
            for x in (0.02, 0.2, 0.45, 0.6, 0.9, 0.98):
                n = a + b - 1
                want = sum(math.comb(n, j) * x**j * (1 - x) ** (n - j) for j in range(a, n + 1))
                rows.append((a, b, x, want))
    a, b, x, want = (np.array(v, float) for v in zip(*rows, strict=True))
    np.testing.assert_allclose(S.betainc(a, b, x), want, rtol=1e-10, atol=1e-14)
    for ai, bi, xi, wi in rows[::7]:
        assert float(S.betainc(ai, bi, xi)) == pytest.approx(wi, rel=1e-10, abs=1e-14)


def test_betainc_paths_agree_and_reflect():
    a, b, x = _grid()
    vec = S.betainc(a, b, x)
    one = np.array([float(S.betainc(*v)) for v in GRID])
    np.testing.assert_allclose(vec, one, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(vec + S.betainc(b, a, 1 - x), 1.0, rtol=0, atol=1e-12)  # I_x(a,b) = 1 - I_{1-x}(b,a)
    assert np.all(np.diff(S.betainc(2.5, 3.0, np.linspace(0, 1, 41))) > 0)


def test_betainc_ends_and_shape():
    x = np.array([[0.0, 1.0, 0.0], [1.0, 0.5, 0.0]])
    out = S.betainc(2.0, 3.0, x)
    assert out.shape == (2, 3)
    assert out[0, 0] == 0.0 and out[0, 1] == 1.0 and out[1, 0] == 1.0 and out[1, 2] == 0.0
    assert out[1, 1] == pytest.approx(11 / 16, abs=1e-14)  # I_0.5(2, 3) = 11/16
    assert float(S.betainc(2.0, 3.0, 0.0)) == 0.0 and float(S.betainc(2.0, 3.0, 1.0)) == 1.0
    assert float(S.betainc(2.0, 3.0, -0.5)) == 0.0 and float(S.betainc(2.0, 3.0, 1.5)) == 1.0
    np.testing.assert_array_equal(S.betainc(2.0, 3.0, np.array([0.0, 0.0, 1.0, 1.0, 1.0])), [0, 0, 1, 1, 1])


def test_betainc_continued_fraction_needs_its_iterations():
    """Large parameters near the mean converge slowly: the fraction cut at a few terms is wrong,
    and its result at the default count matches the binomial sum."""
    a, b = np.full(5, 200.0), np.full(5, 300.0)
    x = np.full(5, 0.399)
    n = 499
    want = sum(math.comb(n, j) * 0.399**j * 0.601 ** (n - j) for j in range(200, n + 1))
    assert float(S.betainc(a, b, x)[0]) == pytest.approx(want, rel=1e-9)
    assert float(S.betainc(200.0, 300.0, 0.399)) == pytest.approx(want, rel=1e-9)
    short = S._betacf(a, b, x, iterations=3)
    full = S._betacf(a, b, x)
    assert abs(short[0] / full[0] - 1) > 1e-3
    assert S._betacf_scalar(200.0, 300.0, 0.399) == pytest.approx(float(full[0]), rel=1e-12)
    assert abs(S._betacf_scalar(200.0, 300.0, 0.399, iterations=3) / float(full[0]) - 1) > 1e-3


# -- Student's t and the normal quantile ----------------------------------------------------------


def test_t_sf_and_pdf_closed_forms():
    t = np.array([-30.0, -3.0, -1.0, -0.2, 0.0, 0.2, 1.0, 2.5, 40.0])
    np.testing.assert_allclose(S.t_sf(t, 1), 0.5 - np.arctan(t) / np.pi, rtol=1e-11, atol=1e-14)  # Cauchy
    np.testing.assert_allclose(S.t_sf(t, 2), 0.5 - t / (2 * np.sqrt(2 + t * t)), rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(S.t_pdf(t, 1), 1 / (np.pi * (1 + t * t)), rtol=1e-12)
    np.testing.assert_allclose(S.t_pdf(t, 2), (2 + t * t) ** -1.5, rtol=1e-12)
    for ti in (-2.0, 0.7, 3.3):  # the scalar path
        assert float(S.t_sf(ti, 1)) == pytest.approx(0.5 - math.atan(ti) / math.pi, rel=1e-11)
    assert float(S.t_sf(np.inf, 3)) == 0.0 and float(S.t_sf(-np.inf, 3)) == 1.0
    big = S.t_sf(np.array([1.0, 2.0, 0.5, -1.0, 1.5]), 1e7)  # df -> inf: the normal tail
    np.testing.assert_allclose(big, [0.5 * math.erfc(v / math.sqrt(2)) for v in (1.0, 2.0, 0.5, -1.0, 1.5)], rtol=1e-6)


def test_t_pdf_is_the_derivative_of_the_cdf():
    t, h = np.linspace(-4, 4, 17), 1e-3
    for df in (1.5, 4.0, 23.0):
        slope = (S.t_sf(t - h, df) - S.t_sf(t + h, df)) / (2 * h)
        np.testing.assert_allclose(S.t_pdf(t, df), slope, rtol=1e-5, atol=1e-9)


def test_norm_ppf_by_known_quantiles_in_both_regions():
    q = np.array([1e-9, 1e-4, 0.001, 0.01, 0.02, 0.0242, 0.0243, 0.1, 0.25, 0.5, 0.75, 0.9, 0.975, 0.99, 0.999999])
    want = np.array([math.sqrt(2) * _erfinv(2 * v - 1) for v in q])
    np.testing.assert_allclose(S.norm_ppf(q), want, rtol=2e-9, atol=1e-12)
    assert float(S.norm_ppf(0.975)) == pytest.approx(1.959963984540054, abs=3e-9)
    assert float(S.norm_ppf(0.001)) == pytest.approx(-3.090232306167813, abs=4e-9)
    assert float(S.norm_ppf(0.5)) == 0.0
    np.testing.assert_allclose(S.norm_ppf(q) + S.norm_ppf(1 - q), 0.0, atol=1e-8)


def _erfinv(y: float) -> float:
    """erf^-1 by bisection then Newton on math.erf (the reference for norm_ppf)."""
    lo, hi = -6.0, 6.0
    for _ in range(200):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if math.erf(mid) < y else (lo, mid)
    x = (lo + hi) / 2
    for _ in range(3):
        x -= (math.erf(x) - y) / (2 / math.sqrt(math.pi) * math.exp(-x * x))
    return x


def test_t_ppf_inverts_t_sf_and_matches_closed_forms():
    q = np.array([0.001, 0.02, 0.1, 0.3, 0.5, 0.7, 0.9, 0.975, 0.9995])
    np.testing.assert_allclose(S.t_ppf(q, 1), np.tan(np.pi * (q - 0.5)), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(S.t_ppf(q, 2), (2 * q - 1) * np.sqrt(2 / (4 * q * (1 - q))), rtol=1e-9, atol=1e-12)
    for df, tol in ((1.3, 1e-12), (3.0, 1e-12), (9.0, 1e-12), (57.5, 1e-12), (1e6, 1e-10)):
        x = S.t_ppf(q, df)
        np.testing.assert_allclose(1 - S.t_sf(x, df), q, rtol=0, atol=tol)
    assert float(S.t_ppf(0.995, 9)) == pytest.approx(3.249835541592, abs=1e-8)


# -- cumulants, Hall's transformation, the tests --------------------------------------------------


def test_cumulants_by_hand():
    x = np.array([[1.0, 2.0, 6.0], [3.0, 3.0, 3.0]])
    m, v, k3, w = S._cumulants(x)
    np.testing.assert_allclose(m, [3.0, 3.0])
    np.testing.assert_allclose(v, [7.0 / 3, 0.0])  # sample variance 7, over n = 3
    # unbiased k3 = n / ((n-1)(n-2)) * sum (x - m)^3 = 3 / 2 * (-8 - 1 + 27) = 27; over n^2
    np.testing.assert_allclose(k3, [27.0 / 9, 0.0])
    np.testing.assert_allclose(w, [(7.0 / 3) ** 2 / 2, 0.0])
    m, v, k3, w = S._cumulants(np.array([[1.0, 5.0]]))
    assert (m[0], v[0], k3[0], w[0]) == (3.0, 4.0, 0.0, 16.0)
    m, v, k3, w = S._cumulants(np.array([[4.0], [2.0]]))
    np.testing.assert_array_equal(m, [4.0, 2.0])
    assert not v.any() and not k3.any() and not w.any() and v.shape == (2,)


def test_hall_transformation_and_its_inverse():
    t = np.linspace(-3, 3, 13)
    for a in (0.0, 1e-13, 0.2, -0.5, 1.5):
        g = S._hall(t, np.full_like(t, a))
        np.testing.assert_allclose(g, t + a * (2 * t**2 + 1) / 6 + a**2 * t**3 / 27)
        np.testing.assert_allclose(S._hall_inverse(g, np.full_like(t, a)), t, atol=1e-9)
    np.testing.assert_array_equal(S._hall_inverse(t, np.zeros_like(t)), t)


def test_welch_by_hand_with_skew():
    a, b = np.array([1.0, 2.0, 6.0]), np.array([0.0, 1.0, 1.0, 2.0])
    r = S.welch_test(a, b, level=0.8)
    va, vb = 7.0 / 3, (2.0 / 3) / 4
    se = math.sqrt(va + vb)
    df = se**4 / (va**2 / 2 + vb**2 / 3)
    k3 = 27.0 / 9 - 0.0  # b is symmetric
    skew = k3 / se**3
    t = 2.0 / se
    h = t + skew * (2 * t * t + 1) / 6 + skew**2 * t**3 / 27
    c = float(S.t_ppf(0.9, df))
    inv = lambda g: 3 / skew * (np.cbrt(1 + skew * (g - skew / 6)) - 1)  # noqa: E731
    assert r["diff"] == pytest.approx(2.0) and r["se"] == pytest.approx(se) and r["df"] == pytest.approx(df)
    assert r["ci"] == pytest.approx((2.0 - se * inv(c), 2.0 - se * inv(-c)))
    assert r["p"] == pytest.approx(float(S.t_sf(h, df))) and r["p_reverse"] == pytest.approx(float(S.t_sf(-h, df)))
    assert r["ci"][0] < 2.0 < r["ci"][1] and r["p"] < 0.5 < r["p_reverse"]


def test_one_group_test_is_student_t_with_n_minus_1_df():
    x = np.array([0.2, 0.5, 0.5, 0.8])  # symmetric: no correction
    r = S.welch_test(x)
    se = math.sqrt(x.var(ddof=1) / 4)
    assert r["df"] == pytest.approx(3.0) and r["diff"] == pytest.approx(0.5)
    half = float(S.t_ppf(0.95, 3)) * se
    assert r["ci"] == pytest.approx((0.5 - half, 0.5 + half))
    assert r["p"] == pytest.approx(float(S.t_sf(0.5 / se, 3)))
    assert r["p"] + r["p_reverse"] == pytest.approx(1.0)


def test_zero_variance_and_degenerate_groups():
    x = np.array([[0.75, 0.75, 0.75], [-0.25, -0.25, -0.25], [0.0, 0.0, 0.0]])  # exact in binary: variance 0
    r = S.welch_arrays(x)
    np.testing.assert_array_equal(r["lo"], [0.75, -0.25, 0.0])  # the point is the interval
    np.testing.assert_array_equal(r["hi"], [0.75, -0.25, 0.0])
    np.testing.assert_array_equal(r["p"], [0.0, 1.0, 1.0])
    np.testing.assert_array_equal(r["p_reverse"], [1.0, 0.0, 1.0])
    np.testing.assert_array_equal(r["se"], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(r["df"], [1.0, 1.0, 1.0])
    # one group varies, the other does not: Welch's df is the varying group's n - 1
    w = S.welch_test(np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.5, 0.5, 0.5]))
    assert w["df"] == pytest.approx(2.0) and w["diff"] == pytest.approx(1.5)


def test_welch_df_never_below_one_and_level_widens():
    a, b = np.array([0.0, 10.0]), np.array([5.0, 5.0001])
    r = S.welch_test(a, b)
    assert r["df"] >= 1.0
    wide, narrow = S.welch_test([1.0, 2.0, 4.0, 3.5], level=0.99), S.welch_test([1.0, 2.0, 4.0, 3.5], level=0.5)
    assert wide["ci"][0] < narrow["ci"][0] < narrow["ci"][1] < wide["ci"][1]
    assert wide["p"] == narrow["p"]


def test_t_bounds_default_to_95_percent():
    rows = np.random.default_rng(3).normal(0.5, 0.1, (4, 10))
    lo, hi = S.t_bound_arrays(rows)
    lo95, hi95 = S.t_bound_arrays(rows, 0.95)
    np.testing.assert_array_equal(lo, lo95)
    np.testing.assert_array_equal(hi, hi95)
    assert S.t_bounds(rows[0]) == (lo95[0], hi95[0])


def test_t_bounds_are_one_sided_at_their_level():
    x = np.array([0.3, 0.6, 0.9, 0.6])  # symmetric
    lo, hi = S.t_bounds(x, level=0.9)
    se = math.sqrt(x.var(ddof=1) / 4)
    q = float(S.t_ppf(0.9, 3))
    assert (lo, hi) == pytest.approx((0.6 - q * se, 0.6 + q * se))
    lo95, hi95 = S.t_bounds(x)
    assert lo95 < lo and hi95 > hi
    rows = np.array([[0.3, 0.6, 0.9, 0.6], [0.5, 0.5, 0.5, 0.5]])
    los, his = S.t_bound_arrays(rows, 0.9)
    assert los[0] == pytest.approx(lo) and his[0] == pytest.approx(hi) and los[1] == his[1] == 0.5
    sim = np.random.default_rng(5).normal(0.0, 1.0, (4000, 8))  # coverage: 1 - level each side
    lo, hi = S.t_bound_arrays(sim, 0.9)
    assert 0.08 < (lo > 0).mean() < 0.12 and 0.08 < (hi < 0).mean() < 0.12


# -- runs needed ------------------------------------------------------------------------------


def _resolves(n, gap, variances, alpha, power=0.8):
    v = sum(variances)
    se = math.sqrt(v / n)
    if len(variances) == 1:
        df = n - 1
    else:
        df = (v / n) ** 2 / sum((vi / n) ** 2 / (n - 1) for vi in variances)
    return gap / se >= float(S.t_ppf(1 - alpha, df)) + float(S.t_ppf(power, df))


@pytest.mark.parametrize(
    "gap,variances,alpha",
    [
        (0.05, (0.01, 0.01), 0.045),
        (0.2, (0.04,), 0.05),
        (-0.1, (0.02, 0.005), 0.05),
        (0.5, (0.3, 0.1), 0.01),
        # a few runs, where the t quantiles' degrees of freedom decide the answer
        (0.5, (0.04,), 0.05),
        (0.6, (0.04, 0.01), 0.05),
        (0.4, (0.02, 0.02), 0.05),
    ],
)
def test_runs_needed_is_the_smallest_that_resolves(gap, variances, alpha):
    n = S.runs_needed(gap, variances, alpha)
    assert n is not None and n >= 2
    assert _resolves(n, abs(gap), variances, alpha)
    if n <= 50:  # below 50 the search steps by one run: n - 1 does not resolve
        assert n == 2 or not _resolves(n - 1, abs(gap), variances, alpha)
    assert S.runs_needed(-gap, variances, alpha) == n


def test_runs_needed_grows_with_power_and_shrinks_with_gap():
    base = S.runs_needed(0.1, (0.02, 0.02), 0.05)
    assert S.runs_needed(0.1, (0.02, 0.02), 0.05, power=0.95) > base
    assert S.runs_needed(0.2, (0.02, 0.02), 0.05) < base
    assert S.runs_needed(0.1, (0.02, 0.02), 0.01) > base
    assert S.runs_needed(0.1, (0.02, 0.02), 0.05, limit=base) == base
    assert S.runs_needed(0.1, (0.02, 0.02), 0.05, limit=base - 1) is None
    assert S.runs_needed(math.inf, (0.01,), 0.05) is None and S.runs_needed(math.nan, (0.01,), 0.05) is None
    assert S.runs_needed(0.3, (0.0,), 0.05) == 2
    assert S.runs_needed(0.3, (0.0, 0.02), 0.05) == S.runs_needed(0.3, (0.02, 0.0), 0.05)


def test_runs_needed_large_n_steps_and_limit():
    n = S.runs_needed(0.01, (0.05, 0.05), 0.05)  # a large answer: the search steps by n // 50
    assert n is not None and n > 1000 and _resolves(n, 0.01, (0.05, 0.05), 0.05)
    assert not _resolves(int(n / 1.03), 0.01, (0.05, 0.05), 0.05)
    assert S.runs_needed(1e-4, (0.05, 0.05), 0.05) is None  # beyond RUNS_LIMIT
    assert S.RUNS_LIMIT == 100_000


# -- the percentile bootstraps ------------------------------------------------------------------


def test_bootstrap_diff_by_its_definition():
    a, b = np.array([0.91, 0.83, 0.97, 0.72, 0.88]), np.array([0.51, 0.64, 0.37, 0.55])  # no lattice of means
    r = S.bootstrap_diff(a, b, n_boot=2000, seed=3, level=0.8)
    rng = np.random.default_rng(3)
    ma = a[rng.integers(0, 5, size=(2000, 5))].mean(axis=1)
    mb = b[rng.integers(0, 4, size=(2000, 4))].mean(axis=1)
    d = ma - mb
    assert r["diff"] == pytest.approx(a.mean() - b.mean())
    assert r["ci"] == pytest.approx(tuple(np.quantile(d, [0.1, 0.9])), rel=1e-12)
    assert r["p"] == pytest.approx((np.count_nonzero(d <= 0) + 1) / 2001)
    assert r["p"] == pytest.approx(1 / 2001)  # a is above b in every resample
    rev = S.bootstrap_diff(b, a, n_boot=2000, seed=3)
    assert rev["p"] == pytest.approx(1.0) and rev["ci"][1] < 0
    tie = S.bootstrap_diff(np.array([1.0, 2.0]), np.array([1.0, 2.0]), n_boot=999, seed=1)
    assert 0.4 < tie["p"] < 0.9 and tie["diff"] == 0.0
    # the report's defaults: 10,000 resamples, seed 0, a 90 % interval
    assert S.bootstrap_diff(a, b) == S.bootstrap_diff(a, b, n_boot=10000, seed=0, level=0.9)
    assert S.bootstrap_diff(a, b) != S.bootstrap_diff(a, b, n_boot=10001, seed=0, level=0.9)
    assert S.bootstrap_diff(a, b)["ci"] != S.bootstrap_diff(a, b, seed=1)["ci"]


def test_bootstrap_lower_bound_and_paired_by_their_definition():
    x = np.random.default_rng(8).uniform(0.2, 0.95, 12)  # many distinct resample means
    rng = np.random.default_rng(4)
    m = x[rng.integers(0, 12, size=(3000, 12))].mean(axis=1)
    assert S.bootstrap_lower_bound(x, level=0.9, n_boot=3000, seed=4) == pytest.approx(float(np.quantile(m, 0.1)), rel=1e-12)
    assert S.bootstrap_lower_bound(x, 0.99) < S.bootstrap_lower_bound(x, 0.9) < x.mean()
    lb = S.bootstrap_lower_bound(x)  # the defaults: a 95 % bound, 10,000 resamples, seed 0
    assert lb == S.bootstrap_lower_bound(x, 0.95, 10000, 0)
    assert lb != S.bootstrap_lower_bound(x, 0.95, 10001, 0) and lb != S.bootstrap_lower_bound(x, 0.95, 10000, 1)
    assert lb != S.bootstrap_lower_bound(x, 0.96, 10000, 0)
    r = S.bootstrap_paired(x - 0.5, n_boot=3000, seed=4, level=0.8)
    assert r["diff"] == pytest.approx(x.mean() - 0.5)
    assert r["ci"] == pytest.approx(tuple(np.quantile(m - 0.5, [0.1, 0.9])), rel=1e-12)
    assert S.bootstrap_paired(np.full(6, 0.25))["ci"] == (0.25, 0.25)
    d = S.bootstrap_paired(x)
    assert d == S.bootstrap_paired(x, 10000, 0, 0.9) and d != S.bootstrap_paired(x, 10001, 0, 0.9)
    assert d != S.bootstrap_paired(x, seed=10) and d != S.bootstrap_paired(x, level=0.91)
    ints = S.bootstrap_paired(np.array([1, 0, 1, 1, 0]), seed=2)  # integer input: the same as float
    assert ints == S.bootstrap_paired(np.array([1.0, 0.0, 1.0, 1.0, 0.0]), seed=2)


def test_t_ppf_far_tails_one_at_a_time():
    """The bisection of the far tails, each quantile alone (an array can hide a bracket bug)."""
    for q, df, want in ((0.001, 1, -318.30883898555), (0.9995, 1, 636.61924876568), (0.0001, 1.5, -156.8)):
        got = float(S.t_ppf(q, df))
        if df == 1:
            assert got == pytest.approx(want, rel=1e-9)
        assert 1 - float(S.t_sf(got, df)) == pytest.approx(q, rel=1e-9)
    far = S._t_ppf_bisect(np.array([0.001, 0.999, 1e-6]), np.array([1.0, 1.0, 2.0]))
    np.testing.assert_allclose(far[:2], [np.tan(np.pi * (0.001 - 0.5)), np.tan(np.pi * (0.999 - 0.5))], rtol=1e-11)
    assert far[2] == pytest.approx((2 * 1e-6 - 1) * np.sqrt(2 / (4 * 1e-6 * (1 - 1e-6))), rel=1e-9)
    near = S._t_ppf_bisect(np.array([0.6, 0.4]), np.array([3.0, 3.0]))  # inside the first bracket
    np.testing.assert_allclose(1 - S.t_sf(near, 3.0), [0.6, 0.4], atol=1e-13)


def test_runs_needed_lands_where_its_search_lands():
    """From the normal approximation upward, one run at a time below 50 and 2 % at a time above:
    the numbers the claims reports give (start and step pinned, so the reports regenerate)."""
    assert S.runs_needed(0.01, (0.05, 0.05), 0.05) == 6306
    assert S.runs_needed(0.02, (0.03, 0.01), 0.045) == 656
    assert S.runs_needed(0.005, (0.01,), 0.045) == 2626
    assert S.runs_needed(0.03, (0.2, 0.1), 0.01) == 3412
    assert S.runs_needed(0.03, (0.2, 0.1), 0.01, power=0.9) > 3412
    assert S.runs_needed(5.0, (0.01, 0.01), 0.05) == 2  # the search's floor
    assert S.runs_needed(1.0, (0.01,), 0.05) == 2
