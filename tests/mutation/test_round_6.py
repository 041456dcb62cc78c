"""Round 6: tests against survivors of the mutation run resumed in the fifth wave's fourth
session, written after round 5 had been seen by the run (see test_round_1.py's doc: a file here
is added, then never edited)."""

import warnings

import numpy as np
from numpy.testing import assert_allclose

from memetic_mj.analysis.stats import betainc, t_sf


def test_the_vectorized_incomplete_beta_takes_its_ends_without_a_warning():
    """I_0(a, b) = 0 and I_1(a, b) = 1 exactly, on the vectorized path (more than 4 values at
    once) as on the scalar one, without evaluating log(0) (no RuntimeWarning); the values inside
    are the scalar path's."""
    a, b = np.full(6, 2.5), np.full(6, 0.5)
    x = np.array([0.0, 1.0, 0.3, 0.7, 0.0, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = betainc(a, b, x)
    assert got[[0, 1, 4, 5]].tolist() == [0.0, 1.0, 0.0, 1.0]
    assert_allclose(got[2:4], [betainc(a[:1], b[:1], x[i : i + 1])[0] for i in (2, 3)], rtol=1e-13)


def test_the_vectorized_t_tail_of_infinite_huge_and_zero_t_without_a_warning():
    """t_sf on more than 4 values: P(T > +-inf) and P(T > +-1e200) are 0 and 1, P(T > 0) is 1/2,
    with no RuntimeWarning; a finite t gets the scalar path's tail."""
    t = np.array([np.inf, -np.inf, 1e200, -1e200, 0.0, 2.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = t_sf(t, np.full(6, 5.0))
    assert got[:5].tolist() == [0.0, 1.0, 0.0, 1.0, 0.5]
    assert_allclose(got[5], t_sf(np.array([2.0]), np.array([5.0]))[0], rtol=1e-13)
