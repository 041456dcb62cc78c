"""GA operators on tiny hand-built populations (Sec. 3.1.2)."""

import dataclasses

import numpy as np
import pytest
from conftest import train
from numpy.testing import assert_array_equal

from memetic_mj.learners.genetic import (
    GAConfig,
    crossover_points,
    mutate,
    n_elites,
    next_generation,
    proportional_select,
    select_elites,
    two_point_crossover,
)


def test_two_point_crossover_swaps_the_middle_segment():
    p1 = np.zeros((1, 8), dtype=np.int8)
    p2 = np.ones((1, 8), dtype=np.int8)
    c1, c2 = two_point_crossover(p1, p2, np.array([2]), np.array([5]))
    assert c1.tolist() == [[0, 0, 1, 1, 1, 0, 0, 0]]
    assert c2.tolist() == [[1, 1, 0, 0, 0, 1, 1, 1]]
    p1 = np.arange(8)[None]
    p2 = 10 + np.arange(8)[None]
    c1, c2 = two_point_crossover(p1, p2, np.array([1]), np.array([7]))
    assert c1.tolist() == [[0, 11, 12, 13, 14, 15, 16, 7]]
    assert sorted(c1[0].tolist() + c2[0].tolist()) == sorted(p1[0].tolist() + p2[0].tolist())


def test_crossover_points_are_distinct_inner_cuts_uniform_over_pairs():
    a, b = crossover_points(np.random.default_rng(0), (60000,), 5)
    assert (1 <= a).all() and (a < b).all() and (b <= 4).all()
    pairs, counts = np.unique(a * 10 + b, return_counts=True)
    assert pairs.tolist() == [12, 13, 14, 23, 24, 34]
    chi2 = ((counts - 10000) ** 2 / 10000).sum()
    assert chi2 < 20.5  # chi-square, 5 dof, p = 0.001


def test_mutation_rate_within_binomial_bounds():
    tables = np.zeros((100, 50, 200), dtype=np.int8)  # 1e6 loci
    out = mutate(np.random.default_rng(1), tables, 0.002)
    n = out.sum()
    mean, sd = 1e6 * 0.002, np.sqrt(1e6 * 0.002 * 0.998)
    assert abs(n - mean) < 4.5 * sd
    assert mutate(np.random.default_rng(1), tables, 0.0).sum() == 0
    assert mutate(np.random.default_rng(1), tables, 1.0).min() == 1


def test_proportional_selection_frequencies_within_chi_square_bounds():
    w = np.array([[1.0, 2.0, 3.0, 4.0]])
    idx = proportional_select(np.random.default_rng(2), w, 100000)
    counts = np.bincount(idx[0], minlength=4)
    expected = 100000 * w[0] / w.sum()
    assert ((counts - expected) ** 2 / expected).sum() < 16.27  # 3 dof, p = 0.001


def test_elites_are_the_fittest_with_random_tie_breaks():
    fit = np.array([[0.25, 1.25, 0.25, 2.25, 1.25]])
    assert select_elites(np.random.default_rng(0), fit, 1).tolist() == [[3]]
    picks = [select_elites(np.random.default_rng(s), fit, 2)[0, 1] for s in range(200)]
    assert set(picks) == {1, 4}  # the tie between individuals 1 and 4 goes either way


def test_next_generation_copies_elites_and_fills_with_offspring():
    cfg = GAConfig(population=50).validate()
    rng = np.random.default_rng(3)
    tables = (rng.random((2, 50, 64)) < 0.5).astype(np.int8)
    fitness = np.tile(np.linspace(0.25, 10.25, 50), (2, 1))
    nxt = next_generation(rng, tables, fitness, cfg)
    assert nxt.shape == (2, 50, 64) and nxt.dtype == np.int8
    assert n_elites(cfg) == 5
    for r in range(2):
        assert_array_equal(nxt[r, :5], tables[r, [49, 48, 47, 46, 45]])
    # with no mutation, every offspring locus comes from some parent in the population
    cfg0 = GAConfig(population=50, mutation_rate=0.0)
    kids = next_generation(np.random.default_rng(4), tables, fitness, cfg0)[:, 5:]
    for r in range(2):
        for loc in range(64):
            assert set(kids[r, :, loc]) <= set(tables[r, :, loc])


def test_ga_is_deterministic_by_seed(cfg, geom):
    c6 = dataclasses.replace(cfg, ga=GAConfig(population=6, fitness_trials=2))
    a = train("ga", c6, 1, 3, 6)
    b = train("ga", c6, 1, 3, 6)
    c = train("ga", c6, 2, 3, 6)
    assert_array_equal(a["outcome"], b["outcome"])
    assert_array_equal(a["tables"], b["tables"])
    assert not np.array_equal(a["outcome"], c["outcome"])
    assert a["outcome"].shape == (3, 3, 6, 2) and a["best"].shape == (3, 64)
    # a run's numbers do not depend on which runs share its batch
    d = train("ga", c6, 1, 3, 6, subset=[1])
    assert_array_equal(d["outcome"][0], a["outcome"][1])


@pytest.mark.parametrize(
    "bad", [{"population": 1}, {"fitness_trials": 0}, {"elite_fraction": 1.0}, {"elite_fraction": -0.1}, {"mutation_rate": 1.5}]
)
def test_bad_ga_config(bad):
    from memetic_mj.config import ConfigError

    with pytest.raises(ConfigError):
        GAConfig(**bad).validate()


def test_bootstrap_and_rank_tests_on_hand_built_groups():
    from memetic_mj.analysis.stats import bootstrap_diff, bootstrap_lower_bound

    hi, lo = np.linspace(0.6, 0.9, 30), np.linspace(0.1, 0.4, 30)
    assert bootstrap_diff(hi, lo)["p"] < 0.001 and bootstrap_diff(lo, hi)["p"] > 0.999
    same = bootstrap_diff(hi, hi)
    assert same["ci"][0] < 0 < same["ci"][1]
    # coarse binary blocks at 1.0 vs a finer, lower mean: the mean test sees the difference the way
    # the paper's averaged curves do
    coarse = np.array([1.0] * 90 + [0.4] * 10)  # mean 0.94
    fine = np.full(100, 0.99)
    assert bootstrap_diff(fine, coarse)["p"] < 0.05
    assert bootstrap_lower_bound(np.full(50, 0.95)) == pytest.approx(0.95)


@pytest.mark.parametrize("streams", ["per_run", "one"])
@pytest.mark.parametrize(
    ("population", "elite_fraction", "mutation_rate"),
    [(50, 0.1, 0.002), (7, 0.3, 0.05), (6, 0.0, 0.5), (5, 0.5, 0.0), (2, 0.5, 1.0)],
)
def test_compiled_generation_is_next_generation_bit_for_bit(streams, population, elite_fraction, mutation_rate):
    """next_generation_in_place (GA.tell's paper path) writes exactly next_generation's tables
    into the rows it is given, leaves the other rows alone, and each stream where the NumPy
    code leaves it; fitness ties (many equal fitnesses), odd child counts and no elites included."""
    from memetic_mj.learners.genetic import next_generation_in_place
    from memetic_mj.rng import RunRngs

    cfg = GAConfig(population=population, elite_fraction=elite_fraction, mutation_rate=mutation_rate).validate()
    rng = np.random.default_rng(5)
    r_all, n_loci = 5, 64
    tables = (rng.random((r_all, population, n_loci)) < 0.5).astype(np.int8)
    runs = np.array([3, 0, 4])
    fitness = rng.integers(0, 3, (3, population)) + cfg.fitness_bonus  # mostly ties

    def streams_of():
        return RunRngs.from_seed(2, 3) if streams == "per_run" else np.random.default_rng(2)

    want_rng, got_rng = streams_of(), streams_of()
    want = next_generation(want_rng, tables[runs], fitness, cfg)
    got = tables.copy()
    next_generation_in_place(got_rng, got, runs, fitness, cfg)
    assert got.dtype == np.int8
    assert_array_equal(got[runs], want)
    assert_array_equal(got[[1, 2]], tables[[1, 2]])
    assert (got[runs] != tables[runs]).any()
    gens = got_rng.generators if streams == "per_run" else [got_rng]
    wants = want_rng.generators if streams == "per_run" else [want_rng]
    assert [g.bit_generator.state for g in gens] == [g.bit_generator.state for g in wants]


def test_compiled_roulette_counts_parents_at_most_the_draw_including_ties():
    """At the roulette's boundaries: fitness 1 each makes the cumulative sums 1, 2, 3, 4 exactly,
    and a draw u = k / 4 lands on one; the parent is how many sums are <= 4 u (capped at the
    last). Each table holds its own index, so a child's loci name their parents."""
    from memetic_mj.learners.genetic import _next_generation_kernel

    p, n_loci = 4, 6
    tables = np.broadcast_to(np.arange(p, dtype=np.int8)[None, :, None], (1, p, n_loci)).copy()
    parents_u = [0.0, 0.25, 0.5, 0.999]  # -> parents 0, 1, 2, 3 (pairs (0, 1) and (2, 3))
    cuts_u = [0.5, 0.5, 0.0, 0.99]  # pair 0: a = 3, b = 3 -> 4: [3, 4); pair 1: a = 1, b = 4 -> 5: [1, 5)
    u = np.array([parents_u + cuts_u + [0.5] * (p * n_loci)])
    _next_generation_kernel(
        tables, np.array([0]), np.ones((1, p)), u, 0, 2, 0.0,
        np.empty((p, n_loci), np.int8), np.empty(p), np.zeros(p, np.bool_), np.empty(0, np.int64), np.empty(2, np.int64),
    )  # fmt: skip
    assert tables[0].tolist() == [
        [0, 0, 0, 1, 0, 0],
        [1, 1, 1, 0, 1, 1],
        [2, 3, 3, 3, 3, 2],
        [3, 2, 2, 2, 2, 3],
    ]
