"""Memetic learning by splicing (Sec. 3.1.3) on hand-built populations."""

import dataclasses

import numpy as np
import pytest
from conftest import train
from numpy.testing import assert_allclose, assert_array_equal

from memetic_mj.config import ConfigError
from memetic_mj.learners.memetic import MemeticConfig, choose_donors, imitate


def test_imitation_probabilities_on_a_hand_built_population():
    # one locus, three individuals; individual 0 failed. Scores and alleles:
    scores = np.array([0.3, 0.6, 0.1])
    alleles = np.array([0, 1, 0], dtype=np.int8)
    n = 200000  # independent replicas as runs
    tables = np.tile(alleles[None, :, None], (n, 1, 1))
    sc = np.tile(scores[None, :, None], (n, 1, 1))
    failed = np.zeros((n, 3), dtype=bool)
    failed[:, 0] = True
    new, _ = imitate(np.random.default_rng(0), tables, sc, failed, MemeticConfig())
    w = scores + 0.05
    p_switch = (1 - 0.3) * w[1] / w.sum()  # not retained, then the donor holding allele 1 is picked
    got = new[:, 0, 0].mean()
    assert abs(got - p_switch) < 4.5 * np.sqrt(p_switch * (1 - p_switch) / n)
    assert_array_equal(new[:, 1:, 0], tables[:, 1:, 0])  # successful individuals do not imitate


def test_donor_choice_is_proportional_to_score_plus_bonus():
    scores = np.tile(np.array([0.0, 0.2, 0.8])[None, :, None], (50000, 1, 1))
    d = choose_donors(np.random.default_rng(1), scores, 0.05)
    counts = np.bincount(d.ravel(), minlength=3)
    expected = d.size * np.array([0.05, 0.25, 0.85]) / 1.15
    assert ((counts - expected) ** 2 / expected).sum() < 13.8  # 2 dof, p = 0.001


def test_no_failures_means_no_imitation():
    rng = np.random.default_rng(2)
    tables = (rng.random((4, 5, 64)) < 0.5).astype(np.int8)
    scores = rng.random((4, 5, 64))
    new_t, new_s = imitate(rng, tables, scores, np.zeros((4, 5), dtype=bool), MemeticConfig())
    assert_array_equal(new_t, tables)
    assert_array_equal(new_s, scores)


def test_fully_confident_individual_keeps_its_alleles():
    tables = np.array([[[0, 1], [1, 0]]], dtype=np.int8)
    scores = np.array([[[1.0, 1.0], [1.0, 1.0]]])
    new, _ = imitate(np.random.default_rng(3), tables, scores, np.ones((1, 2), dtype=bool), MemeticConfig())
    assert_array_equal(new, tables)


def test_score_switches():
    tables = np.array([[[0], [1]]], dtype=np.int8)
    scores = np.array([[[0.0], [0.9]]])
    failed = np.array([[True, False]])
    rng_seed = 4
    for mode, expect0 in (("keep", 0.0), ("reset", 0.0), ("donor", None)):
        t, s = imitate(np.random.default_rng(rng_seed), tables, scores, failed, MemeticConfig(imitated_score=mode))
        if mode == "donor":
            donor_alleles = t[0, 0, 0]
            assert s[0, 0, 0] == (0.9 if donor_alleles == 1 else 0.0)
        else:
            assert s[0, 0, 0] == expect0
        assert s[0, 1, 0] == 0.9
    with pytest.raises(ConfigError):
        MemeticConfig(imitated_score="average").validate()
    with pytest.raises(ConfigError):
        MemeticConfig(population=1).validate()


def test_memetic_is_deterministic_and_uses_the_rl_update(cfg, geom):
    c5 = dataclasses.replace(cfg, memetic=MemeticConfig(population=5))
    a = train("memetic", c5, 3, 2, 4)
    b = train("memetic", c5, 3, 2, 4)
    assert_array_equal(a["outcome"], b["outcome"])
    assert_allclose(a["scores"], b["scores"])
    assert a["outcome"].shape == (2, 4, 5, 1)
    assert (a["scores"] >= 0).all() and (a["scores"] <= 1).all() and a["scores"].max() > 0


def test_donors_worked_out_only_where_needed_are_the_same_donors():
    rng = np.random.default_rng(7)
    scores = rng.random((3, 6, 10))
    where = rng.random((3, 6, 10)) < 0.3
    full = choose_donors(np.random.default_rng(1), scores, 0.05)
    part = choose_donors(np.random.default_rng(1), scores, 0.05, where=where)
    assert_array_equal(part[where], full[where])
    assert (part[~where] == 0).all()


def test_imitation_before_the_flip_never_keeps_a_negatively_scored_allele(cfg):
    """Variant (b): on signed scores, retention is max(s, 0) and donor weights max(s, 0) + bonus.
    Individual 0 failed with s = -0.3 on allele 0; individual 1 holds allele 1 at s = 0.9 and
    individual 2 allele 0 at s = 0.2. It never keeps its allele; it copies allele 1 with
    probability 0.95 / (0.05 + 0.95 + 0.25)."""
    from memetic_mj.learners.memetic import imitate_before_flip

    n = 200000
    signed = np.tile(np.array([-0.3, 0.9, 0.2])[None, :, None], (n, 1, 1))
    tables = np.tile(np.array([0, 1, 0], dtype=np.int8)[None, :, None], (n, 1, 1))
    failed = np.zeros((n, 3), dtype=bool)
    failed[:, 0] = True
    mc = MemeticConfig(imitate_before_flip=True)
    new, sc = imitate_before_flip(np.random.default_rng(5), tables, signed, failed, mc)
    p = 0.95 / 1.25
    got = new[:, 0, 0].mean()
    assert abs(got - p) < 4.5 * np.sqrt(p * (1 - p) / n)
    assert_array_equal(new[:, 1:], tables[:, 1:])
    assert_allclose(sc[:, 0, 0], 0.3)  # 'keep': the imitator's own |s|
    assert_allclose(sc[:, 1:, 0], signed[:, 1:, 0])
    # 'donor' copies max(donor s, 0); 'reset' zeroes
    new_d, sc_d = imitate_before_flip(
        np.random.default_rng(5), tables, signed, failed, dataclasses.replace(mc, imitated_score="donor")
    )
    want = np.array([0.0, 0.9, 0.2])
    # the donor index is not returned: recover it from the copied allele where it is unambiguous
    ones = new_d[:, 0, 0] == 1
    assert_allclose(sc_d[ones, 0, 0], want[1])
    assert set(np.round(sc_d[~ones, 0, 0], 6)) <= {0.0, 0.2}
    _, sc_r = imitate_before_flip(
        np.random.default_rng(5), tables, signed, failed, dataclasses.replace(mc, imitated_score="reset")
    )
    assert_allclose(sc_r[:, 0, 0], 0.0)
    # the default (imitation after the flip) keeps the flipped allele 1 with probability 0.3 more
    from memetic_mj.learners.memetic import imitate

    flipped_tables = tables.copy()
    flipped_tables[:, 0, 0] = 1
    new_a, _ = imitate(np.random.default_rng(5), flipped_tables, np.abs(signed), failed, MemeticConfig())
    w = np.array([0.35, 0.95, 0.25])
    p_a = 0.3 + 0.7 * (w[0] + w[1]) / w.sum()
    assert abs(new_a[:, 0, 0].mean() - p_a) < 4.5 * np.sqrt(p_a * (1 - p_a) / n)


def test_imitate_before_flip_trains_and_differs_from_the_default(cfg):
    base = train("memetic", cfg, 4, 3, 6)
    var = train("memetic", dataclasses.replace(cfg, memetic=MemeticConfig(imitate_before_flip=True)), 4, 3, 6)
    assert (base["tables"] != var["tables"]).any()
    assert var["scores"].min() >= 0 and var["scores"].max() <= 1


def test_memetic_tell_takes_the_chosen_order_of_update_and_imitation(cfg):
    """Memetic.tell is apply_feedback then imitate by default, and imitate_before_flip on the
    signed scores s + e f with the option; same draws, run by run."""
    from memetic_mj.engine.eligibility import apply_feedback
    from memetic_mj.learners.base import Told
    from memetic_mj.learners.memetic import LEARNER, imitate_before_flip
    from memetic_mj.rig.task import Outcome
    from memetic_mj.rng import RunRngs

    rng = np.random.default_rng(9)
    r, p, s = 3, 4, cfg.task.n_states
    tables = (rng.random((r, p, s)) < 0.5).astype(np.int8)
    scores = rng.random((r, p, s)) * 0.6
    traces = rng.random((r, p, s)) * 0.8
    outcome = rng.choice([int(Outcome.SUCCESS), int(Outcome.JACKKNIFE)], size=(r, p)).astype(np.int8)
    told = Told(outcome, np.full((r, p), 50), traces)
    runs = np.arange(r)
    for before in (False, True):
        mc = MemeticConfig(population=p, imitate_before_flip=before)
        c = dataclasses.replace(cfg, memetic=mc)
        state = {"tables": tables.copy(), "scores": scores.copy()}
        LEARNER.tell(c, state, runs, RunRngs.from_seed(5, r), told, False)
        if before:
            signed = scores + traces * np.where(outcome == Outcome.SUCCESS, 1.0, -1.0)[..., None]
            want = imitate_before_flip(RunRngs.from_seed(5, r), tables, signed, outcome != Outcome.SUCCESS, mc)
        else:
            sc, tb = apply_feedback(scores, tables, traces, np.where(outcome == Outcome.SUCCESS, 1.0, -1.0))
            want = imitate(RunRngs.from_seed(5, r), tb, sc, outcome != Outcome.SUCCESS, mc)
        assert_array_equal(state["tables"], want[0])
        assert_allclose(state["scores"], want[1])


def test_imitate_before_flip_keeps_table_dtype_and_clips_copied_scores():
    """A donor whose signed score is 1.5 (1 + a full trace) gives score 1 ('donor'); tables stay int8."""
    from memetic_mj.learners.memetic import imitate_before_flip

    n = 2000
    signed = np.tile(np.array([-0.5, 1.5])[None, :, None], (n, 1, 1))
    tables = np.tile(np.array([0, 1], dtype=np.int8)[None, :, None], (n, 1, 1))
    failed = np.zeros((n, 2), dtype=bool)
    failed[:, 0] = True
    new, sc = imitate_before_flip(np.random.default_rng(2), tables, signed, failed, MemeticConfig(imitated_score="donor"))
    assert new.dtype == np.int8
    copied_from_1 = new[:, 0, 0] == 1
    assert copied_from_1.mean() > 0.9
    assert_allclose(sc[copied_from_1, 0, 0], 1.0)
    assert_allclose(sc[:, 1, 0], 1.0)  # the successful donor's own score is clipped at 1 too


def test_imitate_before_flip_must_be_a_boolean():
    with pytest.raises(ConfigError) as e:
        MemeticConfig(imitate_before_flip="yes").validate()
    assert str(e.value) == "memetic.imitate_before_flip must be true or false, got 'yes'"


def test_count_at_most_is_the_roulette_count_including_ties_and_ends():
    from memetic_mj.learners.memetic import count_at_most

    rng = np.random.default_rng(0)
    cum = np.cumsum(rng.integers(0, 3, (3, 7, 5)).astype(float) / 2, axis=1)  # steps of 0: ties
    runs, loci = rng.integers(0, 3, 200), rng.integers(0, 5, 200)
    u = rng.choice(np.unique(cum), 200) + rng.choice([-1e-12, 0.0, 1e-12], 200)  # at, just under and over a value
    u[:3] = [-1.0, 0.0, 1e9]
    want = (cum[runs, :, loci] <= u[:, None]).sum(axis=1)
    got = count_at_most(cum, runs, loci, u)
    assert got.dtype == np.int64 and (got == want).all()
    assert got[0] == 0 and got[2] == 7


@pytest.mark.parametrize("mode", ["keep", "donor", "reset"])
@pytest.mark.parametrize("streams", ["per_run", "one"])
def test_compiled_generational_update_is_apply_feedback_then_imitate_bit_for_bit(mode, streams):
    """learn_and_imitate (Memetic.tell's default path) gives the same tables and score bits as
    apply_feedback then imitate, on the rows it is given only, and leaves each stream where the
    NumPy code does; flips, failures, successes and zero scores included."""
    from memetic_mj.engine.eligibility import apply_feedback
    from memetic_mj.learners.memetic import learn_and_imitate
    from memetic_mj.rng import RunRngs

    rng = np.random.default_rng(3)
    r_all, p, s = 6, 7, 64
    tables = (rng.random((r_all, p, s)) < 0.5).astype(np.int8)
    scores = np.where(rng.random((r_all, p, s)) < 0.2, 0.0, rng.random((r_all, p, s)))
    runs = np.array([4, 1, 2])
    traces = np.where(rng.random((3, p, s)) < 0.5, 0.0, rng.random((3, p, s)) * 1.5)
    feedback = np.where(rng.random((3, p)) < 0.4, 1.0, -1.0)
    mc = MemeticConfig(population=p, imitated_score=mode, allele_bonus=0.05)

    def streams_of():
        return RunRngs.from_seed(11, 3) if streams == "per_run" else np.random.default_rng(11)

    sc, tb = apply_feedback(scores[runs], tables[runs], traces, feedback)
    want_rng = streams_of()
    want_t, want_s = imitate(want_rng, tb, sc, feedback < 0, mc)
    got_t, got_s, got_rng = tables.copy(), scores.copy(), streams_of()
    learn_and_imitate(got_rng, got_t, got_s, runs, traces, feedback, feedback < 0, mc)
    assert got_t.dtype == np.int8
    assert_array_equal(got_t[runs], want_t)
    assert_array_equal(got_s[runs].view(np.int64), want_s.view(np.int64))  # the same bits
    rest = np.setdiff1d(np.arange(r_all), runs)
    assert_array_equal(got_t[rest], tables[rest])
    assert_array_equal(got_s[rest], scores[rest])
    assert (got_t[runs] != tables[runs]).any() and (got_s[runs] != scores[runs]).any()
    gens = got_rng.generators if streams == "per_run" else [got_rng]
    wants = want_rng.generators if streams == "per_run" else [want_rng]
    assert [g.bit_generator.state for g in gens] == [g.bit_generator.state for g in wants]


def test_compiled_roulette_counts_donors_at_most_the_draw_including_ties():
    """At the roulette's boundaries: scores 0.5 and bonus 0.5 make every weight 1, so the
    cumulative sums are 1, 2, 3, 4 exactly and a draw u = k / 4 lands on one of them; the
    donor is how many sums are <= u * 4 (capped at the last robot), and 'donor' copies its score."""
    from memetic_mj.learners.memetic import _learn_and_imitate_kernel

    p, n_loci = 4, 5
    tables = np.tile(np.arange(p, dtype=np.int8)[None, :, None], (1, 1, n_loci)) % 2
    scores = np.full((1, p, n_loci), 0.5)
    scores[0, :, 4] = [0.5, 0.5, 0.5, 0.25]  # locus 4: the last robot's own score differs
    u = np.zeros((1, 2, p, n_loci))
    u[0, 0] = 0.75  # retention uniforms above every score: every failed locus is replaced
    u[0, 0, 1] = 0.0  # robot 1 keeps its alleles (0 < 0.5)
    u[0, 1, :, 0], u[0, 1, :, 1], u[0, 1, :, 2], u[0, 1, :, 3] = 0.0, 0.25, 0.5, 0.999
    u[0, 1, :, 4] = 0.75
    failed = np.array([[True, True, True, False]])
    t, sc = tables.copy(), scores.copy()
    _learn_and_imitate_kernel(
        t, sc, np.array([0]), np.zeros((1, p, n_loci)), np.ones((1, p)), failed, u, 0.5, 1,
        np.empty((p, n_loci), np.int8), np.empty((p, n_loci)), np.empty(p),
    )  # fmt: skip
    donors = {0: 0, 1: 1, 2: 2, 3: 3}  # u*4 = 0 -> none <= 0; 1 -> one sum; 2 -> two; 3.996 -> three
    for q in (0, 2):
        for loc, d in donors.items():
            assert t[0, q, loc] == tables[0, d, loc]
    # locus 4: weights 1, 1, 1, 0.75, sums 1, 2, 3, 3.75; u * 3.75 = 2.8125 -> donor 2, score 0.5
    assert t[0, 0, 4] == tables[0, 2, 4] and sc[0, 0, 4] == 0.5
    assert_array_equal(t[0, 1], tables[0, 1])  # kept
    assert_array_equal(t[0, 3], tables[0, 3])  # succeeded: not imitating
    assert sc[0, 3, 4] == 0.25
