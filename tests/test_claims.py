"""The claims report, curves and learner updates pinned on hand-built cases, so that inverting a
verdict, breaking an axis or deleting an update turns a test red."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from memetic_mj.analysis.claims import evaluate_claims
from memetic_mj.analysis.curves import curve
from memetic_mj.engine.eligibility import apply_feedback
from memetic_mj.experiments.reproduce import Loaded, experiment_specs
from memetic_mj.learners.base import Told
from memetic_mj.learners.memetic import LEARNER as MEMETIC
from memetic_mj.learners.memetic import MemeticConfig, imitate
from memetic_mj.rig.task import Outcome

RUNS = 20


def world(cfg, rates):
    """Loaded experiments whose every run succeeds at rate ``rates[name](t)`` in step t = 1, 2, ..."""
    specs = experiment_specs("kinematic", RUNS, 0, cfg, 1000, 500)
    out = {}
    for name, spec in specs.items():
        t = np.arange(1, spec.steps + 1)
        out[name] = Loaded(spec, np.tile(np.clip(rates[name](t), 0, 1), (RUNS, 1)))
    return out


PAPER = {  # a world in which every claim of the paper is true
    "rl": lambda t: np.minimum(0.3 + 0.002 * t, 0.99),
    "ga_k1": lambda t: np.minimum(0.45 + 0.01 * t, 0.97),
    "ga_k5": lambda g: np.minimum(0.6 + 0.015 * g, 0.95),
    "ga_k10": lambda g: np.minimum(0.6 + 0.015 * g, 0.95),
    "memetic": lambda t: np.where(t < 30, 0.3 + 0.012 * t, 0.999),
    "sarsa": lambda t: np.full(t.shape, 0.5),
}
INVERTED = {  # ... and one in which every claim is false
    "rl": lambda t: np.full(t.shape, 0.5),
    "ga_k1": lambda t: np.full(t.shape, 0.3),
    "ga_k5": lambda g: np.full(g.shape, 0.6),
    "ga_k10": lambda g: np.full(g.shape, 0.9),
    "memetic": lambda t: np.where(t < 30, 0.9, 0.2),
    "sarsa": lambda t: np.full(t.shape, 0.5),
}


@pytest.mark.parametrize("rates,verdict", [(PAPER, True), (INVERTED, False)])
def test_each_claims_verdict_follows_the_numbers(cfg, rates, verdict):
    claims = evaluate_claims(world(cfg, rates))
    assert [c["id"] for c in claims] == [1, 2, 3, 4, 5, 6]
    assert [c["holds"] for c in claims] == [verdict] * 6
    for c in claims:
        assert all(ch["evaluated"] for ch in c["checks"])
        assert all(ch["holds"] for ch in c["checks"]) == verdict


def test_a_claim_beyond_the_budget_is_not_evaluated(cfg):
    w = world(cfg, PAPER)
    short = {k: Loaded(v.spec, v.success[:, : max(1, v.success.shape[1] // 10)]) for k, v in w.items()}
    claims = {c["id"]: c["holds"] for c in evaluate_claims(short)}
    assert claims[6] is None and claims[5] is None


def test_curve_axes_on_a_hand_built_population():
    # 2 runs, 3 generations, population 4, k = 2 trials per evaluation
    outcome = np.full((2, 3, 4, 2), Outcome.JACKKNIFE, dtype=np.int8)
    outcome[0, 1] = Outcome.SUCCESS  # run 0 succeeds in every trial of generation 2
    outcome[:, 2, :2] = Outcome.SUCCESS  # both runs: half the population in generation 3
    length = np.full(outcome.shape, 10, dtype=np.uint16)
    rows = curve(outcome, length, trials_per_step=2, population=4, block=1, generations=True)
    assert [r["generation"] for r in rows] == [1, 2, 3]
    assert [r["trials_per_robot"] for r in rows] == [2, 4, 6]
    assert [r["total_trials"] for r in rows] == [8, 16, 24]
    assert_allclose([r["success_rate"] for r in rows], [0.0, 0.5, 0.5])
    assert [r["mean_length_steps"] for r in rows] == [10.0] * 3


def test_memetic_learns_by_direct_experience_first(cfg):
    c = dataclasses.replace(cfg, memetic=MemeticConfig(population=3))
    rng = np.random.default_rng(0)
    state = {"tables": (rng.random((1, 3, 64)) < 0.5).astype(np.int8), "scores": rng.random((1, 3, 64)) * 0.5}
    traces = rng.random((1, 3, 64)) * 0.1
    want_s, want_t = apply_feedback(state["scores"], state["tables"], traces, np.ones((1, 3)))
    told = Told(np.full((1, 3), Outcome.SUCCESS, np.int8), np.full((1, 3), 50), traces)
    MEMETIC.tell(c, state, np.array([0]), np.random.default_rng(1), told, last=False)  # all succeed: no imitation
    assert_allclose(state["scores"], want_s)
    assert_array_equal(state["tables"], want_t)
    assert (state["scores"] > 0).all()


@pytest.mark.parametrize("mode", ["keep", "reset", "donor"])
def test_imitated_score_modes_on_an_imitator_with_its_own_score(mode):
    n = 4000  # replicas as runs; individual 0 fails, its score 0.4 at the one locus
    tables = np.tile(np.array([0, 1], np.int8)[None, :, None], (n, 1, 1))
    scores = np.tile(np.array([0.4, 0.9])[None, :, None], (n, 1, 1))
    failed = np.zeros((n, 2), bool)
    failed[:, 0] = True
    t, s = imitate(np.random.default_rng(5), tables, scores, failed, MemeticConfig(imitated_score=mode))
    took_donor = t[:, 0, 0] == 1  # allele 1 can only come from individual 1
    assert took_donor.any() and (~took_donor).any()
    expect = {"keep": 0.4, "reset": 0.0, "donor": 0.9}[mode]
    assert_allclose(s[took_donor, 0, 0], expect)
    assert_allclose(s[:, 1, 0], 0.9)  # the successful individual is untouched
