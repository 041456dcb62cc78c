"""The claims' tests are of the right size: at 10 runs per group no test rejects a true null
hypothesis much more often than alpha = 5 % (the README's table at 20,000 data sets per row is
`benchmarks/size.py`; this is the same simulation, smaller). And they are tests: they reject a
false one."""

import numpy as np
import pytest

from memetic_mj.analysis.size import SCENARIOS, draw, simulate
from memetic_mj.analysis.stats import betainc, t_bounds, t_ppf, t_sf, welch_arrays, welch_test


def test_student_t_by_known_values():
    assert t_ppf(0.95, 9) == pytest.approx(1.833113, abs=1e-6)
    assert t_ppf(0.975, 1) == pytest.approx(12.706205, abs=1e-5)
    assert t_ppf(0.8, 30) == pytest.approx(0.853767, abs=1e-5)
    assert t_ppf(0.05, 4) == pytest.approx(-2.131847, abs=1e-6)
    assert float(t_sf(2.262157, 9)) == pytest.approx(0.025, abs=1e-7)
    assert float(t_sf(0.0, 5)) == pytest.approx(0.5) and float(t_sf(np.inf, 5)) == 0.0
    assert float(betainc(2.0, 3.0, 0.4)) == pytest.approx(0.5248, abs=1e-4)  # I_0.4(2, 3), by hand


def test_symmetric_data_give_the_plain_welch_interval():
    """With no skewness, Hall's correction is the identity: the plain Welch interval."""
    a, b = np.array([1.0, 2, 3, 4]), np.array([0.0, 1, 1, 2])
    t = welch_test(a, b)
    se = np.sqrt(a.var(ddof=1) / 4 + b.var(ddof=1) / 4)
    df = se**4 / ((a.var(ddof=1) / 4) ** 2 / 3 + (b.var(ddof=1) / 4) ** 2 / 3)
    half = t_ppf(0.95, df) * se
    assert t["ci"] == pytest.approx((1.5 - half, 1.5 + half)) and t["p"] == pytest.approx(float(t_sf(1.5 / se, df)))
    lo, hi = t_bounds(np.array([0.8, 0.9, 1.0, 0.9]))
    assert (lo + hi) / 2 == pytest.approx(0.9)


def test_skewed_data_move_the_interval_the_way_of_the_tail():
    x = np.array([1.0] * 8 + [0.5, 0.6])  # a long left tail
    lo, hi = t_bounds(x)
    m = x.mean()
    assert m - lo > hi - m > 0  # the bound below reaches further than the one above


@pytest.fixture(scope="module")
def table():
    return simulate(np.random.default_rng(7), 3000, runs=(10,))


def test_every_test_keeps_its_size_at_10_runs(table):
    assert len(table) == len(SCENARIOS)
    for r in table:  # 3,000 data sets: a true 5 % reads within about +-0.8 points
        assert r["holds"] <= 0.062 and r["contradicted"] <= 0.062, r


def test_the_tests_have_power():
    rng = np.random.default_rng(3)
    a, b = draw(rng, "pop500", 0.9, (2000, 10)), draw(rng, "pop500", 0.8, (2000, 10))
    t = welch_arrays(a, b)
    assert (t["p"] < 0.05).mean() > 0.9 and (t["p_reverse"] < 0.05).mean() < 0.01
    lo, _ = welch_arrays(draw(rng, "window10", 0.97, (2000, 30)), None, 0.9)["lo"], None
    assert (lo > 0.9).mean() > 0.5


def test_runs_needed_gives_the_stated_power():
    """The runs the report says would resolve a check do resolve it about 80 % of the time when
    the difference and variances are what was observed; none for a difference of zero."""
    from memetic_mj.analysis.stats import RUNS_LIMIT, runs_needed

    n = runs_needed(0.05, (0.01, 0.01), 0.045)
    rng = np.random.default_rng(11)
    a, b = rng.normal(0.55, 0.1, (4000, n)), rng.normal(0.5, 0.1, (4000, n))
    power = (welch_arrays(a, b)["p"] < 0.045).mean()
    assert 0.76 < power < 0.86, (n, power)
    fewer = (welch_arrays(a[:, : n // 2], b[:, : n // 2])["p"] < 0.045).mean()
    assert fewer < 0.65  # half the runs fall clearly short
    assert runs_needed(0.0, (0.01, 0.01), 0.045) is None and runs_needed(1e-4, (0.01, 0.01), 0.045) is None
    assert runs_needed(0.3, (0.0, 0.0), 0.045) == 2 and RUNS_LIMIT == 100_000
    one = runs_needed(0.05, (0.01,), 0.045)
    assert one < n  # one group's mean against a fixed threshold needs fewer runs than a difference


def test_the_betting_tests_keep_their_size_on_every_shape_where_the_others_lose_it():
    """The fourth wave's family (outliers, non-learning runs, ties, different shapes) at 10 runs:
    every null error of the claims' betting tests within 5.5 %; the third wave's Hall t and the
    studentized permutation test each far above it somewhere (why they were not chosen)."""
    from memetic_mj.analysis.size import FAMILY, POWER, simulate_family

    rows = simulate_family(np.random.default_rng(7), 600, (10,))
    assert {r["kind"] for r in rows} == {k for k, *_ in FAMILY}

    def err(r):
        return r["contradicted"] if r["kind"] == "sesoi" else max(r["holds"], r["contradicted"])

    worst = {m: max(err(r) for r in rows if r["method"] == m) for m in ("betting", "permutation", "hall")}
    assert worst["betting"] <= 0.055
    assert worst["permutation"] > 0.1 and worst["hall"] > 0.1
    power = simulate_family(np.random.default_rng(8), 300, (10,), methods=("betting",), scenarios=POWER[:1])
    assert power[0]["holds"] > 0.4  # a 0.4 difference is shown in about half the 10-run studies (SIZE.md: 55 %)
