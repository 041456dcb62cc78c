"""The bench's side-by-side comparisons (their numbers are timings, so only their shape and
consistency are checked here)."""

import pytest

from memetic_mj.learners import Config
from memetic_mj.tools import bench


def test_each_async_experiment_is_timed_beside_its_generational_twin():
    cfg = Config().validate()
    got = bench.async_pairs_trials_per_s(cfg, 1, 2, 1)
    assert got["runs"] == 1 and got["trials_per_robot"] == 2
    pairs = {"memetic_async": "memetic", "ga_k1_async_matched": "ga_k1"}
    assert set(got["async_over_generational"]) == set(pairs)
    assert set(got["trials_per_s"]) == set(pairs) | set(pairs.values())
    for a, g in pairs.items():
        assert got["trials_per_s"][a] > 0 and got["trials_per_s"][g] > 0
        assert got["async_over_generational"][a] == pytest.approx(got["trials_per_s"][a] / got["trials_per_s"][g])
