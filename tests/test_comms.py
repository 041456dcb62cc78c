"""Communication limits ([comms]) and the splicing variants ([memetic]), each on a hand-built
fleet: who can be heard, bandwidth, loss, latency, region and confidence-gated splicing,
build-aware donors, generalization, and the neighbourhood GA."""

import dataclasses

import numpy as np
import pytest

from memetic_mj.config import ConfigError
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.learners import config_from_dict, with_fleet
from memetic_mj.learners.base import Told
from memetic_mj.learners.comms import CommsConfig, History, hearing, yard_positions
from memetic_mj.learners.genetic import GAConfig, neighbourhood_generation, next_generation
from memetic_mj.learners.memetic import (
    LEARNER as MEMETIC,
)
from memetic_mj.learners.memetic import (
    MemeticConfig,
    build_similarity,
    generalize,
    imitate,
    neighbourhood,
    splice_fleet,
    splice_robot,
)
from memetic_mj.rng import RunRngs

R, P, L = 3, 12, 64


def _fleet(rng, r=R, p=P):
    tables = rng.integers(0, 2, (r, p, L)).astype(np.int8)
    scores = rng.uniform(0, 1, (r, p, L))
    failed = rng.random((r, p)) < 0.7
    return tables, scores, failed


def _labelled(r=R, p=P):
    """Tables whose every allele is its robot's index: a copied allele names its donor."""
    return np.broadcast_to(np.arange(p, dtype=np.int8)[None, :, None], (r, p, L)).copy()


def test_everyone_heard_and_no_variant_is_the_papers_splicing_bit_for_bit(rng):
    tables, scores, failed = _fleet(rng)
    mc = MemeticConfig()
    want_t, want_s = imitate(RunRngs.from_seed(4, R), tables, scores, failed, mc)
    hears = np.ones((R, P, P), dtype=bool)
    got_t, got_s, _ = splice_fleet(RunRngs.from_seed(4, R), tables, scores, tables, scores, failed, hears, mc, CommsConfig(), 8)
    assert np.array_equal(got_t, want_t) and np.array_equal(got_s, want_s)
    # the asynchronous schedule's one imitator per run, too
    robots = np.array([3, 0, 11])
    rows = (np.arange(R), robots)
    new, replace, _ = splice_robot(RunRngs.from_seed(5, R), tables, scores, np.arange(R), robots, failed[rows], mc.allele_bonus)
    got, _, copied = splice_fleet(
        RunRngs.from_seed(5, R),
        tables[rows][:, None],
        scores[rows][:, None],
        tables,
        scores,
        failed[rows][:, None],
        np.ones((R, 1, P), dtype=bool),
        mc,
        CommsConfig(),
        8,
    )
    assert np.array_equal(got[:, 0], new) and np.array_equal(copied[:, 0], replace)


@pytest.mark.parametrize(
    "comms",
    [
        CommsConfig(topology="ring", neighbours=2),
        CommsConfig(topology="ring", neighbours=4),
        CommsConfig(topology="random", neighbours=3),
        CommsConfig(topology="range", range_m=10.0, yard_spacing_m=10.0),
    ],
)
def test_a_robot_never_copies_from_a_robot_it_cannot_hear(rng, comms):
    r, p = 20, P
    tables, scores, failed = _fleet(rng, r, p)
    failed[:] = True
    scores *= 0.2  # most loci are replaced
    labelled = _labelled(r, p)
    rngs = RunRngs.from_seed(1, r)
    hears = hearing(rngs, comms, r, p)
    assert hears[:, np.arange(p), np.arange(p)].all()  # a robot always hears itself
    if comms.topology != "random":
        assert (hears.sum(axis=2) <= 1 + max(comms.neighbours, 4)).all()
    else:
        assert (hears.sum(axis=2) == 1 + comms.neighbours).all()
    new, _, copied = splice_fleet(rngs, labelled, scores, labelled, scores, failed, hears, MemeticConfig(), comms, 8)
    rr, qq, ll = np.nonzero(copied)
    assert len(rr) > 1000
    assert hears[rr, qq, new[rr, qq, ll]].all()
    assert not np.all(new[copied] == qq)  # copies do come from others


def test_ring_and_range_hear_exactly_their_neighbours():
    ring = hearing(None, CommsConfig(topology="ring", neighbours=2), 1, 6)[0]
    assert np.array_equal(np.flatnonzero(ring[0]), [0, 1, 5]) and np.array_equal(np.flatnonzero(ring[3]), [2, 3, 4])
    xy = yard_positions(9, 10.0)  # a 3 x 3 yard
    assert np.array_equal(xy[4], [10.0, 10.0])
    near = hearing(None, CommsConfig(topology="range", range_m=10.0), 1, 9)[0]
    assert np.array_equal(np.flatnonzero(near[4]), [1, 3, 4, 5, 7])  # the centre hears its 4 edge neighbours
    assert np.array_equal(np.flatnonzero(near[0]), [0, 1, 3])


def test_bandwidth_is_never_exceeded_and_keeps_as_many_as_it_may(rng):
    tables, scores, failed = _fleet(rng)
    scores *= 0.3
    hears = np.ones((R, P, P), dtype=bool)
    _, _, free = splice_fleet(
        RunRngs.from_seed(2, R), tables, scores, tables, scores, failed, hears, MemeticConfig(), CommsConfig(), 8
    )
    for b in (1, 5, 20):
        _, _, capped = splice_fleet(
            RunRngs.from_seed(2, R), tables, scores, tables, scores, failed, hears, MemeticConfig(), CommsConfig(bandwidth=b), 8
        )
        n_free, n_capped = free.sum(axis=2), capped.sum(axis=2)
        assert (n_capped <= b).all()
        assert np.array_equal(n_capped, np.minimum(n_free, b))
        assert not (capped & ~free).any()  # only what would have been copied


@pytest.mark.parametrize("p_loss", [0.1, 0.5, 0.9])
def test_loss_drops_that_fraction_of_alleles_and_the_imitator_keeps_its_own(rng, p_loss):
    r, p = 40, 50
    tables, scores, failed = _fleet(rng, r, p)
    failed[:] = True
    scores *= 0.5
    labelled = _labelled(r, p)
    hears = np.ones((r, p, p), dtype=bool)
    mc = MemeticConfig()
    _, _, sent = splice_fleet(RunRngs.from_seed(3, r), labelled, scores, labelled, scores, failed, hears, mc, CommsConfig(), 8)
    new, new_s, got = splice_fleet(
        RunRngs.from_seed(3, r), labelled, scores, labelled, scores, failed, hears, mc, CommsConfig(loss=p_loss), 8
    )
    assert not (got & ~sent).any()
    n, lost = sent.sum(), (sent & ~got).sum()
    sigma = np.sqrt(p_loss * (1 - p_loss) / n)
    assert abs(lost / n - p_loss) <= 3 * sigma
    own = np.broadcast_to(np.arange(p)[None, :, None], new.shape)
    assert np.array_equal(new[~got], own[~got])  # a lost allele is the imitator's own


def test_history_offers_what_each_robot_had_l_trials_earlier():
    r, p, s, lat = 2, 3, 4, 3
    t0 = np.zeros((r, p, s), dtype=np.int8)
    h = History(t0, np.zeros((r, p, s)), lat)
    runs = np.arange(r)
    robots = np.broadcast_to(np.arange(p), (r, p))
    rows = (np.broadcast_to(runs[:, None], (r, p)), robots)
    seen = []
    for k in range(1, 8):  # before trial k each robot has table k - 1 (table j: all alleles j)
        h.push(*rows, np.full((r, p, s), k - 1, dtype=np.int8), np.full((r, p, s), float(k - 1)))
        view_t, view_s = h.view(runs)
        seen.append(int(view_t[0, 0, 0]))
    # told of trial k, the robots offer what they had after k - L trials, or the initial table
    assert seen == [max(0, k - lat) for k in range(1, 8)]
    # one robot told alone (the asynchronous schedule) moves only its own ring
    h.push(np.array([1]), np.array([2]), np.full((1, s), 99, dtype=np.int8), np.full((1, s), 9.0))
    assert h.count[1, 2] == 8 and h.count[1, 1] == 7 and h.count[0, 2] == 7


@pytest.mark.parametrize("schedule", ["generational", "async"])
@pytest.mark.parametrize("lat", [1, 3])
def test_latency_l_offers_the_donors_tables_of_l_trials_ago(cfg, monkeypatch, schedule, lat):
    """Each imitation sees, for every donor, the table and scores that donor had L of its own
    trials earlier (before that trial's direct update; the initial ones before its first)."""
    import memetic_mj.learners.memetic as mm

    c = dataclasses.replace(
        cfg, memetic=dataclasses.replace(cfg.memetic, population=6, schedule=schedule), comms=CommsConfig(latency=lat)
    )
    rngs = RunRngs.from_seed(0, 2)
    state = MEMETIC.init(c, rngs, 8)
    past = [[[(state["tables"][r_, i].copy(), state["scores"][r_, i].copy())] for i in range(6)] for r_ in range(2)]
    seen = []
    real = mm.splice_fleet
    monkeypatch.setattr(mm, "splice_fleet", lambda *a, **k: (seen.append((a[3].copy(), a[4].copy())), real(*a, **k))[1])
    rng = np.random.default_rng(1)
    for step in range(8):
        traces = rng.uniform(0, 1, (2, 6, 64)) * (rng.random((2, 6, 64)) < 0.2)
        outcome = np.where(rng.random((2, 6)) < 0.3, 1, 2).astype(np.int8)
        if schedule == "generational":
            MEMETIC.tell(c, state, np.arange(2), rngs, Told(outcome, np.ones((2, 6), np.int16), traces), False)
            told_robots = [(r_, i) for r_ in range(2) for i in range(6)]
            view_t, view_s = seen[-1]
            for r_ in range(2):
                for d in range(6):
                    t_want, s_want = past[r_][d][max(0, len(past[r_][d]) - lat)]
                    assert np.array_equal(view_t[r_, d], t_want) and np.array_equal(view_s[r_, d], s_want)
        else:
            robot = np.array([step % 6, (step * 5) % 6])
            one = Told(outcome[:, :1], np.ones((2, 1), np.int16), traces[:, :1])
            before = {
                (r_, robot[r_]): (state["tables"][r_, robot[r_]].copy(), state["scores"][r_, robot[r_]].copy()) for r_ in range(2)
            }
            MEMETIC.tell_robots(c, state, np.arange(2), robot, rngs, one, np.zeros(2, bool))
            view_t, view_s = seen[-1]
            for r_ in range(2):
                for d in range(6):
                    told = int(d == robot[r_])  # the imitator has just been told of its trial
                    t_want, s_want = past[r_][d][max(0, len(past[r_][d]) - 1 + told - lat)]
                    assert np.array_equal(view_t[r_, d], t_want) and np.array_equal(view_s[r_, d], s_want)
            told_robots = list(before)
        for r_, i in told_robots:  # what each told robot had before this trial joins its history
            past[r_][i].append((state["tables"][r_, i].copy(), state["scores"][r_, i].copy()))
    assert len(seen) == 8


def _one_imitator(n_bins=8):
    """Robot 0 (all alleles 0, sure of every cell but one) and robot 1 (all 1, sure of all)."""
    s = n_bins * n_bins
    tables = np.zeros((1, 2, s), dtype=np.int8)
    tables[0, 1] = 1
    scores = np.ones((1, 2, s))
    return tables, scores


@pytest.mark.parametrize("cell, region", [(27, {18, 19, 20, 26, 27, 28, 34, 35, 36}), (0, {0, 1, 8, 9}), (63, {54, 55, 62, 63})])
def test_region_splicing_brings_the_cells_3x3_neighbourhood_from_its_donor(cell, region):
    tables, scores = _one_imitator()
    scores[0, 0, cell] = 0.0  # the one cell robot 0 replaces
    scores[0, 0, :] = np.where(np.arange(64) == cell, 0.0, 1.0)
    mc = MemeticConfig(splicing="region", allele_bonus=1e-12)
    failed = np.array([[True, False]])
    hears = np.ones((1, 2, 2), dtype=bool)
    new, _, copied = splice_fleet(np.random.default_rng(0), tables, scores, tables, scores, failed, hears, mc, CommsConfig(), 8)
    assert set(np.flatnonzero(new[0, 0])) == region
    assert set(np.flatnonzero(copied[0, 0])) == region
    assert (new[0, 1] == 1).all()  # robot 1 did not fail
    plain = dataclasses.replace(mc, splicing="cell")
    new, _, _ = splice_fleet(np.random.default_rng(0), tables, scores, tables, scores, failed, hears, plain, CommsConfig(), 8)
    assert set(np.flatnonzero(new[0, 0])) == {cell}


def test_neighbourhoods_on_the_state_grid():
    nb = neighbourhood(8)
    assert nb.shape == (9, 64) and (nb[0] == np.arange(64)).all()
    assert set(nb[:, 9]) == {0, 1, 2, 8, 9, 10, 16, 17, 18}
    assert sorted(set(nb[:, 7]) - {-1}) == [6, 7, 14, 15]


def test_confidence_gated_splicing_copies_only_from_confident_donors(rng):
    r, p = 10, P
    tables, scores, failed = _fleet(rng, r, p)
    failed[:] = True
    scores = scores * 0.6
    labelled = _labelled(r, p)
    hears = np.ones((r, p, p), dtype=bool)
    mc = MemeticConfig(donor_threshold=0.4)
    new, _, copied = splice_fleet(
        RunRngs.from_seed(6, r), labelled, scores, labelled, scores, failed, hears, mc, CommsConfig(), 8
    )
    rr, qq, ll = np.nonzero(copied)
    assert len(rr) > 100 and (scores[rr, new[rr, qq, ll], ll] > 0.4).all()
    _, _, ungated = splice_fleet(
        RunRngs.from_seed(6, r), labelled, scores, labelled, scores, failed, hears, MemeticConfig(), CommsConfig(), 8
    )
    assert copied.sum() < ungated.sum() and not (copied & ~ungated).any()


def test_build_aware_donors_prefer_robots_of_the_same_build(cfg):
    c = with_fleet(cfg, {"trailer_length_m": [1.0, 2.0, 1.0, 2.0]})
    sim = build_similarity(c.task, 4, 0.01)
    assert np.allclose(sim[[0, 1, 2, 3], [2, 3, 0, 1]], 1.0) and (sim[0, [1, 3]] < 1e-20).all()
    tables, scores, failed = _fleet(np.random.default_rng(1), 30, 4)
    failed[:] = True
    scores *= 0.3
    labelled = _labelled(30, 4)
    hears = np.ones((30, 4, 4), dtype=bool)
    new, _, copied = splice_fleet(
        RunRngs.from_seed(7, 30),
        labelled,
        scores,
        labelled,
        scores,
        failed,
        hears,
        MemeticConfig(build_scale=0.01),
        CommsConfig(),
        8,
        np.broadcast_to(sim, (30, 4, 4)),
    )
    rr, qq, ll = np.nonzero(copied)
    assert len(rr) > 500
    assert (new[rr, qq, ll] % 2 == qq % 2).all()  # robots 0 and 2 share a build, 1 and 3 the other


def test_generalization_moves_each_cells_neighbours_by_the_fraction():
    e = np.zeros(64)
    e[27] = 0.8
    e[0] = 0.5
    g = generalize(e, 0.25, 8)
    assert g[27] == 0.8 and g[0] == 0.5
    for n in (18, 19, 20, 26, 28, 34, 35, 36):
        assert g[n] == pytest.approx(0.25 * 0.8)
    assert g[1] == pytest.approx(0.25 * 0.5) and g[9] == pytest.approx(0.25 * 0.5)
    assert g[8] == pytest.approx(0.25 * 0.5)
    assert g[63] == 0 and g[37] == 0
    assert np.array_equal(generalize(e, 0.0, 8), e)


def test_the_neighbourhood_ga_mates_only_among_those_heard():
    r, p = 30, 10
    rng = np.random.default_rng(3)
    labelled = np.broadcast_to(np.arange(p, dtype=np.int8)[None, :, None], (r, p, L)).copy()
    fitness = rng.integers(0, 2, (r, p)) + 0.25
    ga = GAConfig(population=p, mutation_rate=0.0)
    comms = CommsConfig(topology="ring", neighbours=2)
    hears = hearing(None, comms, r, p)
    nxt = neighbourhood_generation(RunRngs.from_seed(8, r), labelled, fitness, hears, ga)
    for i in range(p):
        assert set(np.unique(nxt[:, i])) <= set(np.flatnonzero(hears[0, i]))
    kept = (nxt == labelled).all(axis=2)
    assert not kept.all()
    for rr in range(r):
        for i in range(p):
            heard = np.flatnonzero(hears[rr, i])
            if (fitness[rr, heard] < fitness[rr, i]).all():
                assert kept[rr, i]  # strictly the best of those it hears: an elite


def test_the_neighbourhood_ga_with_everyone_heard_keeps_the_papers_elites():
    r, p = 5, 50
    rng = np.random.default_rng(4)
    tables = rng.integers(0, 2, (r, p, L)).astype(np.int8)
    fitness = rng.permutation(p)[None, :].repeat(r, 0) + 0.25
    ga = GAConfig(mutation_rate=0.0)
    nxt = neighbourhood_generation(RunRngs.from_seed(9, r), tables, fitness, np.ones((r, p, p), dtype=bool), ga)
    top = np.argsort(-fitness, axis=1)[:, :5]
    for rr in range(r):
        assert (nxt[rr, top[rr]] == tables[rr, top[rr]]).all()
    paper = next_generation(RunRngs.from_seed(9, r), tables, fitness, ga)
    assert paper.shape == nxt.shape


@pytest.mark.parametrize(
    "table, words",
    [
        ({"comms": {"topology": "mesh"}}, "comms.topology"),
        ({"comms": {"topology": "ring", "neighbours": 3}}, "even on a ring"),
        ({"comms": {"loss": 1.0}}, "comms.loss"),
        ({"comms": {"bandwidth": -1}}, "comms.bandwidth"),
        ({"comms": {"latency": 1.5}}, "comms.latency"),
        ({"memetic": {"splicing": "block"}}, "memetic.splicing"),
        ({"memetic": {"donor_threshold": 2.0}}, "memetic.donor_threshold"),
        ({"memetic": {"generalization": 0.3, "imitate_before_flip": True}}, "does not combine"),
    ],
)
def test_bad_comms_and_splicing_settings_are_one_clear_error(table, words):
    with pytest.raises(ConfigError, match=words):
        config_from_dict(table)


def test_the_ga_refuses_channel_settings_it_does_not_read(cfg):
    bad = config_from_dict({"comms": {"loss": 0.2}})
    with pytest.raises(ConfigError, match="apply to memetic learning"):
        ExperimentSpec("ga", "kinematic", 2, 10, 0, bad).validate()


def test_comms_is_recorded_only_where_it_is_not_the_papers(cfg):
    c = config_from_dict({"comms": {"topology": "ring", "neighbours": 4}, "memetic": {"splicing": "region"}})
    meta = ExperimentSpec("memetic", "kinematic", 2, 10, 0, c).validate().meta()
    assert meta["config"]["comms"] == {"topology": "ring", "neighbours": 4}
    assert meta["config"]["memetic"]["splicing"] == "region"
    plain = ExperimentSpec("memetic", "kinematic", 2, 10, 0, cfg).validate().meta()
    assert "comms" not in plain["config"] and "splicing" not in plain["config"]["memetic"]


def test_generalization_applies_to_every_robot_of_every_run_alike():
    rng = np.random.default_rng(5)
    e = rng.uniform(0, 1, (2, 3, 64)) * (rng.random((2, 3, 64)) < 0.1)
    g = generalize(e, 0.4, 8)
    assert g.shape == e.shape
    for i in range(2):
        for j in range(3):
            assert np.allclose(g[i, j], generalize(e[i, j], 0.4, 8))
    assert not np.allclose(g, e)


def _fleet_reference(c, state, runs, robots, seed, traces, feedback, failed):
    """The documented fleet update on copies: generalize the traces, the direct update, then
    splicing from the updated tables of robots heard, weighted by build similarity."""
    from memetic_mj.engine.eligibility import apply_feedback

    mc = c.memetic
    tables, scores = state["tables"].copy(), state["scores"].copy()
    rngs = RunRngs.from_seed(seed, len(runs))
    rows = (np.broadcast_to(runs[:, None], robots.shape), robots)
    if mc.generalization:
        traces = generalize(traces, mc.generalization, c.task.n_bins)
    new_s, new_t = apply_feedback(scores[rows], tables[rows], traces, feedback)
    tables[rows], scores[rows] = new_t, new_s
    hears = hearing(rngs, c.comms, len(runs), mc.population, robots)
    sim = build_similarity(c.task, mc.population, mc.build_scale)[robots] if mc.build_scale else None
    t, s, _ = splice_fleet(rngs, new_t, new_s, tables[runs], scores[runs], failed, hears, mc, c.comms, c.task.n_bins, sim)
    tables[rows], scores[rows] = t, s
    return tables, scores


@pytest.mark.parametrize(
    "memetic, comms, fleet",
    [
        ({"generalization": 0.3}, {}, None),
        ({}, {"topology": "random", "neighbours": 3}, None),
        ({"build_scale": 0.5}, {}, {"trailer_length_m": [1.0, 2.0, 1.5]}),
        ({"splicing": "region"}, {"topology": "ring", "neighbours": 2}, None),
        ({"donor_threshold": 0.2, "generalization": 0.1}, {"bandwidth": 5, "loss": 0.2}, None),
    ],
)
@pytest.mark.parametrize("schedule", ["generational", "async"])
def test_the_learners_fleet_update_is_the_direct_update_then_splicing(cfg, memetic, comms, fleet, schedule):
    """Memetic learning's tell (both schedules) with each variant and channel setting equals the
    composition it documents, and that differs from the paper's splicing."""
    c = config_from_dict({"memetic": {"population": 6, "schedule": schedule, **memetic}, "comms": comms})
    if fleet:
        c = with_fleet(c, fleet)
    n_runs = 3
    rngs = RunRngs.from_seed(0, n_runs)
    state = MEMETIC.init(c, rngs, 8)
    rng = np.random.default_rng(2)
    state["scores"][:] = rng.uniform(0, 1, state["scores"].shape) * 0.4
    state["tables"][:] = rng.integers(0, 2, state["tables"].shape)
    runs = np.arange(n_runs)
    plain_c = config_from_dict({"memetic": {"population": 6, "schedule": schedule}})
    plain = {k: v.copy() for k, v in state.items()}
    for step in range(3):
        traces = rng.uniform(0, 1, (n_runs, 6, 64)) * (rng.random((n_runs, 6, 64)) < 0.3)
        outcome = np.where(rng.random((n_runs, 6)) < 0.3, 1, 2).astype(np.int8)
        told = Told(outcome, np.ones((n_runs, 6), np.int16), traces)
        if schedule == "generational":
            robots = np.broadcast_to(np.arange(6), (n_runs, 6))
            want = _fleet_reference(c, state, runs, robots, 10 + step, traces, told.feedback, ~told.success)
            MEMETIC.tell(c, state, runs, RunRngs.from_seed(10 + step, n_runs), told, False)
            MEMETIC.tell(plain_c, plain, runs, RunRngs.from_seed(10 + step, n_runs), told, False)
        else:
            robot = np.array([step, (step * 5) % 6, 5 - step])
            one = Told(outcome[:, :1], np.ones((n_runs, 1), np.int16), traces[:, :1])
            want = _fleet_reference(c, state, runs, robot[:, None], 10 + step, traces[:, :1], one.feedback, ~one.success)
            MEMETIC.tell_robots(c, state, runs, robot, RunRngs.from_seed(10 + step, n_runs), one, np.zeros(n_runs, bool))
            MEMETIC.tell_robots(plain_c, plain, runs, robot, RunRngs.from_seed(10 + step, n_runs), one, np.zeros(n_runs, bool))
        assert np.array_equal(state["tables"], want[0]) and np.array_equal(state["scores"], want[1])
    assert not (np.array_equal(state["tables"], plain["tables"]) and np.array_equal(state["scores"], plain["scores"]))


def test_hearing_for_some_imitators_is_their_rows_of_the_fleets():
    ring = CommsConfig(topology="ring", neighbours=2)
    robots = np.array([[3], [0]])
    some = hearing(None, ring, 2, 6, robots)
    assert some.shape == (2, 1, 6)
    full = hearing(None, ring, 2, 6)
    assert np.array_equal(some[0, 0], full[0, 3]) and np.array_equal(some[1, 0], full[1, 0])
    rand = hearing(RunRngs.from_seed(3, 2), CommsConfig(topology="random", neighbours=2), 2, 6, robots)
    assert rand.shape == (2, 1, 6) and rand[0, 0, 3] and rand[1, 0, 0] and (rand.sum(axis=2) == 3).all()


@pytest.mark.parametrize("k", [5, 6, 10])
def test_a_random_topology_with_as_many_neighbours_as_robots_hears_everyone(k):
    hears = hearing(RunRngs.from_seed(4, 3), CommsConfig(topology="random", neighbours=k), 3, 6)
    assert hears.all()
    fewer = hearing(RunRngs.from_seed(4, 3), CommsConfig(topology="random", neighbours=4), 3, 6)
    assert (fewer.sum(axis=2) == 5).all()


def test_the_neighbourhood_ga_by_hand_from_its_documented_draws():
    """Each robot by hand: an elite of the robots it hears keeps its table; any other gets the
    first child of two roulette parents among those it hears, cut and mutated from the run's
    draws in the documented order (P tie, 2P parent, 2P cut, P L mutation uniforms)."""
    from memetic_mj.rng import uniform

    r, p, rate = 6, 7, 0.05
    rng = np.random.default_rng(6)
    tables = rng.integers(0, 2, (r, p, L)).astype(np.int8)
    fitness = rng.uniform(0.25, 3.0, (r, p))  # distinct: the tie uniforms never decide
    hears = hearing(RunRngs.from_seed(1, r), CommsConfig(topology="random", neighbours=3), r, p)
    got = neighbourhood_generation(RunRngs.from_seed(2, r), tables, fitness, hears, GAConfig(population=p, mutation_rate=rate))
    draws = RunRngs.from_seed(2, r)
    uniform(draws, (r, p))
    u, cut, flip = uniform(draws, (r, p, 2)), uniform(draws, (r, p, 2)), uniform(draws, (r, p, L)) < rate
    n_elite = 0
    for rr in range(r):
        for i in range(p):
            heard = np.flatnonzero(hears[rr, i])
            assert len(heard) == 4
            if (fitness[rr, heard] > fitness[rr, i]).sum() < max(1, round(0.1 * len(heard))):
                n_elite += 1
                assert np.array_equal(got[rr, i], tables[rr, i])
                continue
            cum = np.cumsum(fitness[rr, heard])
            p1, p2 = (heard[np.searchsorted(cum, u[rr, i, k] * cum[-1], side="right")] for k in (0, 1))
            a = int(cut[rr, i, 0] * (L - 1)) + 1
            b = int(cut[rr, i, 1] * (L - 2)) + 1
            b += b >= a
            lo, hi = min(a, b), max(a, b)
            child = tables[rr, p1].copy()
            child[lo:hi] = tables[rr, p2, lo:hi]
            assert np.array_equal(got[rr, i], np.where(flip[rr, i], 1 - child, child)), (rr, i)
    assert 0 < n_elite < r * p


def test_overlapping_regions_take_the_nearest_centres_donor_robot_0_included():
    """Imitator 2 replaces cells 27 and 28 (side by side), from donors 0 and 1: each cell of the
    two 3 x 3 regions takes the donor of its nearest centre, in the offsets' order (so robot 0,
    the donor of cell 27, keeps cells 27's own column and those left of it)."""
    tables = _labelled(1, 3)
    scores = np.ones((1, 3, L))
    scores[0, 2, [27, 28]] = 0.0  # the imitator's two replaced cells
    scores[0, 0, 28] = scores[0, 1, 27] = 0.0  # only donor 0 is sure of 27, only donor 1 of 28
    failed = np.array([[False, False, True]])
    mc = MemeticConfig(splicing="region", allele_bonus=1e-12)
    new, _, copied = splice_fleet(
        np.random.default_rng(0), tables, scores, tables, scores, failed, np.ones((1, 3, 3), bool), mc, CommsConfig(), 8
    )
    from_0, from_1 = {18, 19, 26, 27, 34, 35}, {20, 21, 28, 29, 36, 37}
    assert set(np.flatnonzero(new[0, 2] == 0)) == from_0 and set(np.flatnonzero(new[0, 2] == 1)) == from_1
    assert set(np.flatnonzero(copied[0, 2])) == from_0 | from_1


def test_a_donor_exactly_at_the_threshold_is_not_copied():
    tables = _labelled(1, 2)
    scores = np.full((1, 2, L), 0.4)  # donor 1 sits exactly on the threshold everywhere
    scores[0, 0] = 0.0
    mc = MemeticConfig(donor_threshold=0.4, allele_bonus=1e-12)
    hears = np.ones((1, 2, 2), bool)
    _, _, copied = splice_fleet(
        np.random.default_rng(1), tables, scores, tables, scores, np.array([[True, False]]), hears, mc, CommsConfig(), 8
    )
    assert not copied.any()
    lower = MemeticConfig(donor_threshold=0.39, allele_bonus=1e-12)
    _, _, copied = splice_fleet(
        np.random.default_rng(1), tables, scores, tables, scores, np.array([[True, False]]), hears, lower, CommsConfig(), 8
    )
    assert copied[0, 0].sum() > 50


@pytest.mark.parametrize("mode", ["keep", "donor", "reset"])
def test_everyone_heard_is_the_papers_splicing_for_each_imitated_score(rng, mode):
    tables, scores, failed = _fleet(rng)
    mc = MemeticConfig(imitated_score=mode)
    want_t, want_s = imitate(RunRngs.from_seed(4, R), tables, scores, failed, mc)
    hears = np.ones((R, P, P), dtype=bool)
    got_t, got_s, _ = splice_fleet(RunRngs.from_seed(4, R), tables, scores, tables, scores, failed, hears, mc, CommsConfig(), 8)
    assert np.array_equal(got_t, want_t) and np.array_equal(got_s, want_s)
    if mode != "keep":
        assert not np.array_equal(got_s, scores)
