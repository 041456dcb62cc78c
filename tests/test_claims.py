"""The claims report, curves and learner updates pinned on hand-built cases, so that inverting a
verdict, breaking an axis or deleting an update turns a test red."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from memetic_mj.analysis import claims as claims_mod
from memetic_mj.analysis import robust
from memetic_mj.analysis.checks import Context
from memetic_mj.analysis.curves import curve
from memetic_mj.analysis.loaded import Loaded
from memetic_mj.analysis.study import load_study
from memetic_mj.engine.eligibility import apply_feedback
from memetic_mj.experiments.reproduce import experiment_specs
from memetic_mj.learners import Config
from memetic_mj.learners.base import Told
from memetic_mj.learners.memetic import LEARNER as MEMETIC
from memetic_mj.learners.memetic import MemeticConfig, imitate
from memetic_mj.rig.task import Outcome

RUNS = 200  # the betting tests decide differences of 0.03 and a 0.05 equivalence margin with these
STUDY = load_study()
SIGN = np.where(np.arange(RUNS) % 2 == 0, 1.0, -1.0)


def jittered(rate: np.ndarray) -> np.ndarray:
    """(RUNS, steps): each run at its world's rate, the odd runs a little below it and the even
    ones as far above (at most 0.01, inside [0, 1]), so the runs' mean is the rate and a check
    has spread (a check whose runs all had one value would be "not resolved", never decided)."""
    r = np.clip(rate, 0, 1)
    return r[None, :] + SIGN[:, None] * np.minimum(0.01, np.minimum(r, 1 - r))[None, :]


def evaluate_claims(loaded, points="window"):
    return claims_mod.evaluate_claims(STUDY, loaded, points)


CLOCKED = ("ga_k1", "memetic", "ga_k1_async", "memetic_async", "ga_k1_async_matched")  # claim 7's experiments


def _fleet_trials(rate, spec):
    """Outcomes and lengths of a population in which robot i takes 130 + 68 i / 49 control steps
    per trial (unequal lengths: a generation waits for its slowest robot), and the first
    round(rate(t) * P) robots succeed in step t."""
    p = spec.population
    t = np.arange(1, spec.steps + 1)
    r = np.clip(rate(t), 0, 1)
    spread = np.minimum(1 / p, np.minimum(r, 1 - r))  # one robot more in the even runs, one fewer in the odd
    wins = np.round((r[None, :] + SIGN[:, None] * spread[None, :]) * p).astype(int)  # (runs, steps)
    outcome = np.where(np.arange(p)[None, None, :] < wins[:, :, None], Outcome.SUCCESS, Outcome.JACKKNIFE).astype(np.int8)
    length = np.broadcast_to(130 + (68 * np.arange(p)) // (p - 1), (RUNS, spec.steps, p))[..., None]
    return outcome[..., None], length


def world(cfg, rates, trials_pop=500, clocked=CLOCKED):
    """Loaded experiments whose every run succeeds at rate ``rates[name](t)`` in step t = 1, 2, ...;
    claim 7's experiments also get trials on the fleet clock succeeding at ``rates[name + "@clock"]``."""
    specs = experiment_specs(STUDY, "kinematic", RUNS, 0, cfg, {"trials_rl": 1000, "trials_pop": trials_pop})
    out = {}
    for name, spec in specs.items():
        t = np.arange(1, spec.steps + 1)
        clock = _fleet_trials(rates.get(name + "@clock", _rising), spec) if name in clocked else (None, None)
        out[name] = Loaded(spec, jittered(rates[name](t)), *clock)
    return out


def _rising(t):
    return 1 - 0.5 * np.exp(-t / 300)


PAPER = {  # a world in which every claim of the paper is true
    "rl": lambda t: np.minimum(0.3 + 0.002 * t, 0.99),
    "ga_k1": lambda t: np.minimum(0.45 + 0.01 * t, 0.97),
    "ga_k5": lambda g: np.minimum(0.6 + 0.015 * g, 0.95),
    "ga_k10": lambda g: np.minimum(0.6 + 0.015 * g, 0.95),
    "memetic": lambda t: np.where(t < 30, 0.3 + 0.012 * t, 0.999),
    "sarsa": lambda t: np.full(t.shape, 0.5),
    "ga_k1_async": lambda t: np.minimum(0.45 + 0.01 * t, 0.97),
    "memetic_async": lambda t: np.where(t < 30, 0.3 + 0.012 * t, 0.999),
    "ga_k1_async_matched": lambda t: np.minimum(0.45 + 0.01 * t, 0.97),
    # on the fleet clock both schedules learn alike per trial: never waiting puts async ahead
    **{f"{n}@clock": _rising for n in CLOCKED},
}
INVERTED = {  # ... and one in which every claim is false
    "rl": lambda t: np.full(t.shape, 0.5),
    "ga_k1": lambda t: np.full(t.shape, 0.3),
    "ga_k5": lambda g: np.full(g.shape, 0.6),
    "ga_k10": lambda g: np.full(g.shape, 0.9),
    "memetic": lambda t: np.where(t < 30, 0.9, 0.2),
    "sarsa": lambda t: np.full(t.shape, 0.5),
    "ga_k1_async": lambda t: np.full(t.shape, 0.3),
    "memetic_async": lambda t: np.full(t.shape, 0.3),
    "ga_k1_async_matched": lambda t: np.full(t.shape, 0.3),
    "ga_k1@clock": _rising,
    "memetic@clock": _rising,
    "ga_k1_async@clock": lambda t: 0.5 * _rising(t),
    "memetic_async@clock": lambda t: 0.5 * _rising(t),
    "ga_k1_async_matched@clock": lambda t: 0.5 * _rising(t),
}


@pytest.mark.parametrize("rates,verdict", [(PAPER, "holds"), (INVERTED, "contradicted")])
def test_each_claims_verdict_follows_the_numbers(cfg, rates, verdict):
    claims = evaluate_claims(world(cfg, rates))
    assert [c["id"] for c in claims] == [1, 2, 3, 4, 5, 6, 7]
    assert [c["verdict"] for c in claims] == [verdict] * 7
    for c in claims:
        assert all(ch["evaluated"] for ch in c["checks"])
        words = {ch["verdict"] for ch in c["checks"]}
        assert words == {"holds"} if verdict == "holds" else "contradicted" in words
        assert "runs_needed" not in c and "not resolved" not in words  # identical runs: nothing is unresolved


def test_a_claim_beyond_the_budget_is_not_evaluated(cfg):
    w = world(cfg, PAPER)
    short = {k: Loaded(v.spec, v.success[:, : max(1, v.success.shape[1] // 10)]) for k, v in w.items()}
    claims = {c["id"]: c for c in evaluate_claims(short)}
    assert claims[6]["verdict"] == claims[5]["verdict"] == "not evaluated"
    partial = {k: v for k, v in w.items() if k not in ("ga_k5", "memetic")}  # reproduce --only rl,ga_k1,ga_k10
    pc = {c["id"]: c for c in evaluate_claims(partial)}
    assert [pc[i]["verdict"] for i in (1, 2, 4, 6)] == ["holds"] + ["not evaluated"] * 3
    assert not any(ch["evaluated"] for ch in pc[2]["checks"] if "k=5" in ch["comparison"])
    late = claims[5]["checks"][-1]  # 300 trials per robot: beyond RL's 100 here
    assert late == {
        "kind": "superiority",
        "comparison": "memetic > RL",
        "at": "300 trials per robot",
        "evaluated": False,
        "experiments": ["memetic", "rl"],
    }


@pytest.mark.parametrize("rates,verdict", [(PAPER, "holds"), (INVERTED, "contradicted")])
def test_the_physics_study_budget_drops_only_what_the_rule_allows(cfg, rates, verdict):
    """At 400 trials per robot claim 3's comparisons at 500 trials per robot and claim 7's at 6000 s
    fall outside: 6 of 8 evaluated each, so each is decided on those and lists the two it dropped."""
    claims = {c["id"]: c for c in evaluate_claims(world(cfg, rates, trials_pop=400))}
    assert all(c["verdict"] == verdict for c in claims.values())
    assert claims[3]["dropped"] == ["GA k=1 > GA k=5 at 500 trials per robot", "GA k=1 > GA k=10 at 500 trials per robot"]
    assert [i for i, c in claims.items() if "dropped" in c] == [3, 7]
    assert [d.split(" at ")[1] for d in claims[7]["dropped"]] == ["fleet time 6000 s"] * 2  # trials of 13-20 s
    full = {c["id"]: c for c in evaluate_claims(world(cfg, rates))}
    assert not any("dropped" in c for c in full.values())


def test_the_drop_rule_decides_on_three_quarters_and_never_hides_a_failure(cfg):
    w = world(cfg, PAPER, trials_pop=400)
    (c3,) = [c for c in evaluate_claims(w) if c["id"] == 3]
    assert sum(ch["evaluated"] for ch in c3["checks"]) == 6 and c3["verdict"] == "holds"
    # one evaluated comparison is contradicted: so is the claim, whatever was dropped
    worse = dict(w, ga_k5=world(cfg, dict(PAPER, ga_k5=lambda g: np.full(g.shape, 0.99)), trials_pop=400)["ga_k5"])
    (c3,) = [c for c in evaluate_claims(worse) if c["id"] == 3]
    assert c3["verdict"] == "contradicted" and len(c3["dropped"]) == 2
    # 5 of 8 evaluated (< 3/4): not evaluated, nothing listed as dropped
    short = dict(w, ga_k1=world(cfg, PAPER, trials_pop=240)["ga_k1"])
    (c3,) = [c for c in evaluate_claims(short) if c["id"] == 3]
    assert sum(ch["evaluated"] for ch in c3["checks"]) == 4 and c3["verdict"] == "not evaluated" and "dropped" not in c3
    short = dict(w, ga_k1=world(cfg, PAPER, trials_pop=260)["ga_k1"])  # 50, 100, 250 (x2) of 8
    (c3,) = [c for c in evaluate_claims(short) if c["id"] == 3]
    assert sum(ch["evaluated"] for ch in c3["checks"]) == 6 and c3["verdict"] == "holds"


T = (
    "betting tests over runs, valid for any distribution on [0, 1] (two groups: their runs' differences paired by index; "
    "Waudby-Smith & Ramdas 2024); "
)
SUP = "superiority, one-sided at 0.05, window "
TESTS = {  # how each claim is decided, as the report says it (each test at alpha itself)
    1: T + "threshold: the one-sided 95% bound of the mean against 0.9, window 10 (trials per robot)",
    2: T + "equivalence: the 90% interval of the difference within +-0.05, window 1 (generation); " + SUP + "1 (generation)",
    3: T + SUP + "10 (trials per robot)",
    4: T + SUP + "100 (total trials)",
    5: T + SUP + "10 (trials per robot)",
    6: T + SUP + "10 (trials per robot)",
    7: T + SUP + "150 (fleet time s)",
}


def test_each_claim_states_its_test(cfg):
    for c in evaluate_claims(world(cfg, PAPER)):
        assert c["test"] == TESTS[c["id"]]


def test_numbers_are_rounded_to_four_places(cfg):
    rates = dict(PAPER, rl=lambda t: np.full(t.shape, 0.9512345678), ga_k1=lambda t: np.full(t.shape, 0.123456789))
    claims = {c["id"]: c for c in evaluate_claims(world(cfg, rates))}
    c1 = claims[1]["checks"][0]
    assert (c1["mean"], c1["final_window_mean"]) == (0.9512, 0.9512)
    assert c1["lower_bound"] == round(c1["lower_bound"], 4)
    c5 = claims[5]["checks"][0]
    assert (c5["mean_a"], c5["mean_b"]) == (0.1235, 0.9512)
    rates = dict(PAPER, ga_k10=lambda g: PAPER["ga_k5"](g) + 0.0123456)
    eq = next(ch for ch in evaluate_claims(world(cfg, rates))[1]["checks"] if "ci" in ch)
    assert eq["diff"] == 0.0123 and eq["ci"] == [round(v, 4) for v in eq["ci"]] and eq["ci"][0] < 0.0123 < eq["ci"][1]


def test_claim_one_reports_the_rl_curve_blocks(cfg):
    rates = dict(PAPER, rl=lambda t: 0.35 + 0.0006 * t)  # rising to the end
    c1 = evaluate_claims(world(cfg, rates))[0]["checks"][0]
    assert c1["first_window_reaching_threshold"] == 930  # 0.35 + 0.0006 t averages >= 0.90 first over (920, 930]
    assert c1["final_window_mean"] == round(0.35 + 0.0006 * 995.5, 4)


def test_claim_one_is_read_at_trial_500(cfg):
    rates = dict(PAPER, rl=lambda t: np.minimum(0.5 + 0.0008 * t, 1.0))  # still rising at 500
    c1 = evaluate_claims(world(cfg, rates))[0]["checks"][0]
    assert c1["mean"] == pytest.approx(_window(rates["rl"], 500, 10), abs=1e-4)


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


# The claims as the report states them: every comparison, where it is made, and on what numbers.
SPEC = {
    1: ("Fig. 2", "RL passes 90% success in fewer than 500 trials", [("trial 500", None)]),
    2: (
        "Fig. 3",
        "GA: 10- and 5-trial fitness differ only slightly per generation, and more trials per evaluation need fewer generations",
        [(f"generation {g}", "|GA k=10 - GA k=5| small") for g in (5, 10, 20, 40)]
        + [(f"generation {g}", c) for g in (5, 10, 20) for c in ("GA k=10 > GA k=1", "GA k=5 > GA k=1")],
    ),
    3: (
        "Fig. 4",
        "GA per trials per robot: 1-trial fitness beats 5 and 10",
        [(f"{x} trials per robot", c) for x in (50, 100, 250, 500) for c in ("GA k=1 > GA k=5", "GA k=1 > GA k=10")],
    ),
    4: (
        "Fig. 5",
        "per total trials, RL beats GA and memetic learning",
        [(f"{x} total trials", c) for x in (250, 500, 1000) for c in ("RL > GA k=1", "RL > memetic")],
    ),
    5: (
        "Fig. 6",
        "per trials per robot, GA and memetic learning beat RL",
        [(f"{x} trials per robot", c) for x in (50, 100, 300) for c in ("GA k=1 > RL", "memetic > RL")],
    ),
    6: (
        "Figs. 5-6",
        "memetic learning starts slower than the GA (about the first 30 trials per robot), then surpasses it and stays "
        "better to at least 300 trials per robot",
        [(f"{x} trials per robot", "GA k=1 > memetic") for x in (10, 20)]
        + [(f"{x} trials per robot", "memetic > GA k=1") for x in (100, 200, 300)],
    ),
    7: (
        "Fig. 7",
        "with trials of unequal length, each non-generational variant learns faster per unit of robot time than its "
        "generational version",
        [(f"fleet time {t} s", c) for t in (750, 1500, 3000, 6000) for c in ("GA k=1 async > GA k=1", "memetic async > memetic")],
    ),
}


def test_claim_seven_reads_success_on_the_fleet_clock(cfg):
    w = world(cfg, PAPER)
    c7 = evaluate_claims(w)[6]
    ga, ga_async = w["ga_k1"], w["ga_k1_async_matched"]
    # robots take 13.0 .. 19.8 s per trial: a generation lasts 19.8 s, an async robot i 13 + 6.8 i / 49 s
    first = c7["checks"][0]  # GA at 750 s: the trials ending in (600, 750] s
    ends = [((g - 1) * 198 + 130 + (68 * i) // 49, i < round(_rising(g) * 50)) for g in range(1, 501) for i in range(50)]
    assert first["mean_b"] == round(np.mean([won for e, won in ends if 6000 < e <= 7500]), 4)
    assert first["mean_a"] > first["mean_b"]
    assert ga.waiting().mean() == pytest.approx(1 - np.mean(130 + (68 * np.arange(50)) // 49) / 198)
    assert (ga_async.waiting() == 0).all()
    wf = c7["waiting_fraction"]
    assert wf["ga_k1"]["mean"] == round(float(ga.waiting().mean()), 4) and wf["memetic_async"]["mean"] == 0
    # per trials per robot the worlds are alike: as found, no verdict
    found = {(x["at"], x["comparison"]): x for x in c7["per_trials_per_robot"]}
    assert set(found) == {
        (f"{x} trials per robot", c)
        for x in (50, 100, 300)
        for c in ("GA k=1 async - GA k=1", "memetic async - memetic", "GA k=1 async keep-if-top - GA k=1")
    }
    assert all("verdict" not in x and x["diff"] == 0 for x in found.values())
    # past the first robot's horizon (its 500th trial ends at 6500 s) nothing is decided
    short = dict(
        w,
        ga_k1_async_matched=Loaded(ga_async.spec, ga_async.success[:, :100], ga_async.outcome[:, :100], ga_async.length[:, :100]),
    )
    c7 = evaluate_claims(short)[6]
    assert c7["verdict"] == "not evaluated"  # 5 of 8 comparisons evaluated
    assert [ch["evaluated"] for ch in c7["checks"] if "GA" in ch["comparison"]] == [True, False, False, False]


def _window(rate, end, width):
    """The stated per-run value at ``end``: the mean success over steps end - width < t <= end."""
    t = np.arange(int(end - width) + 1, int(end) + 1)
    return float(np.clip(rate(t), 0, 1).mean())


def test_the_report_states_each_claim_and_where_it_is_tested(cfg):
    claims = evaluate_claims(world(cfg, PAPER))
    for c in claims:
        figure, text, checks = SPEC[c["id"]]
        assert (c["figure"], c["claim"]) == (figure, text)
        got = [(ch["at"], ch["comparison"]) for ch in c["checks"]]
        assert got[1:] == checks[1:] if c["id"] == 1 else got == checks
        assert c["checks"][0]["at"] == checks[0][0]
        assert all("p" in ch for ch in c["checks"]) == (c["id"] != 2)  # equivalence rows give their two one-sided p
    rl = claims[0]["checks"][0]
    assert rl["comparison"].startswith("RL success over trials 491-500 > 0.90")


def test_the_reported_numbers_are_the_stated_windows(cfg):
    """Each compared mean is the window the claim states: 10 trials per robot, 100 total trials
    (2 generations of 50 for the population learners), or one generation."""
    claims = {c["id"]: c for c in evaluate_claims(world(cfg, PAPER))}
    r = PAPER
    rl, g1, me = r["rl"], r["ga_k1"], r["memetic"]
    c1 = claims[1]["checks"][0]
    assert c1["mean"] == pytest.approx(_window(rl, 500, 10), abs=1e-4)
    ex = {ch["at"] + ch["comparison"]: ch for c in claims.values() for ch in c["checks"]}
    assert ex["300 trials per robotGA k=1 > RL"]["mean_b"] == pytest.approx(_window(rl, 300, 10), abs=1e-4)
    assert ex["20 trials per robotGA k=1 > memetic"]["mean_b"] == pytest.approx(_window(me, 20, 10), abs=1e-4)
    assert ex["250 total trialsRL > GA k=1"]["mean_a"] == pytest.approx(_window(rl, 250, 100), abs=1e-4)
    assert ex["250 total trialsRL > GA k=1"]["mean_b"] == pytest.approx(_window(g1, 5, 2), abs=1e-4)
    assert ex["1000 total trialsRL > memetic"]["mean_b"] == pytest.approx(_window(me, 20, 2), abs=1e-4)
    assert ex["generation 5GA k=10 > GA k=1"]["mean_a"] == pytest.approx(_window(r["ga_k10"], 5, 1), abs=1e-4)
    assert ex["50 trials per robotGA k=1 > GA k=5"]["mean_b"] == pytest.approx(_window(r["ga_k5"], 10, 2), abs=1e-4)
    eq = ex["generation 40|GA k=10 - GA k=5| small"]
    assert eq["diff"] == 0.0 and eq["ci"][0] < 0.0 < eq["ci"][1] and eq["verdict"] == "holds"
    for ch in ex.values():
        if "p" in ch:  # every check of this world holds: p below alpha, its reverse 1
            assert ch["p"] < 0.05 and ch["p_reverse"] == 1.0


def test_claim_one_needs_the_lower_bound_above_0_90(cfg):
    for level, verdict in ((0.97, "holds"), (0.83, "contradicted"), (0.905, "not resolved")):
        rates = dict(PAPER, rl=lambda t, v=level: np.full(t.shape, v))
        c = evaluate_claims(world(cfg, rates))[0]
        row = c["checks"][0]
        assert c["verdict"] == verdict
        assert row["mean"] == pytest.approx(level, abs=1e-9)
        assert row["lower_bound"] < row["mean"] < row["upper_bound"]
        assert (row["lower_bound"] > 0.9) == (verdict == "holds") and (row["upper_bound"] < 0.9) == (verdict == "contradicted")
    first = evaluate_claims(world(cfg, PAPER))[0]["checks"][0]
    assert first["first_window_reaching_threshold"] == 310  # 0.3 + 0.002 t averages 0.891 over (290, 300], 0.911 next
    assert "runs_needed" not in first
    assert first["final_window_mean"] == pytest.approx(0.99)


def test_equivalence_margin_is_five_points(cfg):
    for gap, verdict in ((0.0, "holds"), (-0.15, "contradicted")):
        rates = dict(PAPER, ga_k10=lambda g, d=gap: PAPER["ga_k5"](g) + d)
        c2 = evaluate_claims(world(cfg, rates))[1]
        eq = [ch for ch in c2["checks"] if "ci" in ch]
        assert len(eq) == 4 and all(ch["verdict"] == verdict for ch in eq)


def test_mean_ci95_by_hand():
    from memetic_mj.analysis.curves import block_means, mean_ci95

    v = np.array([[0.2, 1.0], [0.4, 1.0], [0.9, 1.0]])
    mean, lo, hi = mean_ci95(v)
    sd = np.std([0.2, 0.4, 0.9], ddof=1)
    assert_allclose(mean, [0.5, 1.0])
    assert_allclose(lo, [0.5 - 1.96 * sd / np.sqrt(3), 1.0])
    assert_allclose(hi, [min(1.0, 0.5 + 1.96 * sd / np.sqrt(3)), 1.0])
    one = mean_ci95(np.array([[0.3, 0.7]]))
    assert_allclose(one, [[0.3, 0.7]] * 3)  # a single run: no interval
    assert_allclose(mean_ci95(np.array([[0.0], [0.0], [0.1]]))[1], [0.0])  # clipped at 0
    x = np.arange(14, dtype=float)[None]
    assert_allclose(block_means(x, 5), [[2.0, 7.0]])  # the partial last block is dropped


def test_curve_counts_capped_and_diverged_and_blocks():
    outcome = np.full((2, 4, 1, 1), Outcome.SUCCESS, dtype=np.int8)
    outcome[0, 0] = Outcome.CAPPED
    outcome[1, 3] = Outcome.DIVERGED
    length = np.arange(8, dtype=np.uint16).reshape(2, 4, 1, 1)
    rows = curve(outcome, length, trials_per_step=1, population=1, block=2, generations=False)
    assert [r["trials_per_robot"] for r in rows] == [2, 4] and "generation" not in rows[0]
    assert [r["capped"] for r in rows] == [1, 0] and [r["diverged"] for r in rows] == [0, 1]
    assert_allclose([r["success_rate"] for r in rows], [0.75, 0.75])
    assert_allclose([r["mean_length_steps"] for r in rows], [np.mean([0, 1, 4, 5]), np.mean([2, 3, 6, 7])])
    assert [r["runs"] for r in rows] == [2, 2]


def test_point_estimates_read_single_curve_points():
    """Variant (d). RL succeeds on even trials only: every 10-trial window mean is 0.5, the point
    at trial 500 (even) is 1. GA k=1 succeeds in even generations only: windows of 10 trials per
    robot or 100 total trials (2 generations of 50) mean 0.5, the single generation ending at a
    position is a success or a failure."""
    specs = experiment_specs(STUDY, "kinematic", 20, 0, Config())
    rl = np.tile((np.arange(1, 1001) % 2 == 0).astype(float), (20, 1))
    ga = np.tile((np.arange(1, 501) % 2 == 0).astype(float), (20, 1))
    loaded = {"rl": Loaded(specs["rl"], rl), "ga_k1": Loaded(specs["ga_k1"], ga)}
    window, point = evaluate_claims(loaded), evaluate_claims(loaded, points="point")
    # every run alike: no spread, so no verdict (a zero-variance sample decides nothing)
    assert window[0]["checks"][0]["mean"] == 0.5 and window[0]["checks"][0]["verdict"] == "not resolved"
    assert point[0]["checks"][0]["mean"] == 1.0 and "no spread" in point[0]["checks"][0]["why"]

    def check(claims, cid, comparison, at):
        return next(c for c in claims[cid - 1]["checks"] if c["comparison"] == comparison and c["at"] == at)

    assert check(window, 3, "GA k=1 > GA k=5", "50 trials per robot") == {
        "kind": "superiority", "comparison": "GA k=1 > GA k=5", "at": "50 trials per robot", "evaluated": False,
        "experiments": ["ga_k1", "ga_k5"]}  # fmt: skip
    w5 = check(window, 5, "GA k=1 > RL", "50 trials per robot")
    p5 = check(point, 5, "GA k=1 > RL", "50 trials per robot")
    assert (w5["mean_a"], w5["mean_b"]) == (0.5, 0.5) and (p5["mean_a"], p5["mean_b"]) == (1.0, 1.0)
    w4 = check(window, 4, "RL > GA k=1", "250 total trials")
    p4 = check(point, 4, "RL > GA k=1", "250 total trials")
    assert (w4["mean_a"], w4["mean_b"]) == (0.5, 0.5)
    assert (p4["mean_a"], p4["mean_b"]) == (1.0, 0.0)  # RL trial 250 (even); GA generation 5 (odd)
    with pytest.raises(ValueError, match="points must be one of"):
        evaluate_claims(loaded, points="median")


def test_bootstrap_paired_by_hand():
    from memetic_mj.analysis.stats import bootstrap_paired

    d = np.linspace(-0.02, 0.06, 20)
    t = bootstrap_paired(d)
    assert t == bootstrap_paired(d, n_boot=10000, seed=0, level=0.90)
    assert t["diff"] == pytest.approx(0.02) and t["ci"][0] < 0.02 < t["ci"][1]
    rng = np.random.default_rng(0)  # the stated resampling, by hand
    m = d[rng.integers(0, 20, size=(10000, 20))].mean(axis=1)
    assert t["ci"] == tuple(np.quantile(m, [0.05, 0.95]))
    assert bootstrap_paired(np.full(7, 0.03), n_boot=50) == {"diff": pytest.approx(0.03), "ci": (pytest.approx(0.03),) * 2}
    wide, narrow = bootstrap_paired(d, level=0.99)["ci"], bootstrap_paired(d, level=0.5)["ci"]
    assert wide[0] < narrow[0] < narrow[1] < wide[1]
    assert bootstrap_paired(d, seed=1) != t
    c = np.random.default_rng(1).random(20)  # continuous values: no ties at the interval's ends
    assert bootstrap_paired(c) == bootstrap_paired(c, n_boot=10000) != bootstrap_paired(c, n_boot=10001)


def test_curve_rows_carry_the_fleet_time_of_each_block():
    # 2 runs, 4 steps, 1 robot; blocks of 2 steps end when their last trial ends
    outcome = np.full((2, 4, 1, 1), Outcome.SUCCESS, np.int8)
    length = np.ones(outcome.shape, np.uint16)
    end = np.array([[1.0, 2.0, 3.0, 4.0], [2.0, 4.0, 6.0, 8.0]])[..., None, None]
    rows = curve(outcome, length, 1, 1, 2, generations=False, end_s=end)
    assert [r["fleet_time_s"] for r in rows] == [3.0, 6.0]  # mean of (2, 4) and of (4, 8)
    # 3 runs, 3 blocks, 2 robots: a block ends with its slowest robot; the mean over runs, to 6 places
    o3 = np.full((3, 6, 2, 1), Outcome.SUCCESS, np.int8)
    e3 = np.arange(1, 3 * 6 * 2 + 1, dtype=float).reshape(3, 6, 2, 1) / 10 + np.array([0, 0, 0.1])[:, None, None, None]
    rows = curve(o3, np.ones(o3.shape, np.uint16), 1, 2, 2, generations=False, end_s=e3)
    blocks = e3.max(axis=2)[:, 1::2, 0].mean(axis=0)  # steps 2, 4, 6 of each run
    assert [r["fleet_time_s"] for r in rows] == [round(float(v), 6) for v in blocks]
    assert rows[0]["fleet_time_s"] == 1.633333 and isinstance(rows[0]["fleet_time_s"], float)
    assert curve(o3, np.ones(o3.shape, np.uint16), 1, 2, 7, generations=False, end_s=e3) == []  # no whole block
    assert list(rows[0])[:3] == ["trials_per_robot", "total_trials", "fleet_time_s"]
    assert "fleet_time_s" not in curve(outcome, length, 1, 1, 2, generations=False)[0]


def test_time_curve_by_hand():
    from memetic_mj.analysis.fleet import time_curve

    # 3 runs, one robot, 4 trials each; windows of 10 steps (1 s at 0.1 s)
    end = np.array([[5, 12, 18, 25], [8, 9, 15, 40], [11, 19, 30, 31]])[:, :, None, None]
    won = np.array([[1, 0, 1, 1], [0, 1, 1, 1], [1, 1, 0, 1]], bool)[:, :, None, None]
    outcome = np.where(won, Outcome.SUCCESS, Outcome.JACKKNIFE).astype(np.int8)
    rows = time_curve(outcome, end, 0.1, width_s=1.0)
    assert [r["fleet_time_s"] for r in rows] == [1.0, 2.0]  # the earliest horizon is 25 steps: 2 whole windows
    # window (0, 10]: run 0 1/1, run 1 1/2, run 2 none -> mean of 2 runs
    assert rows[0]["runs"] == 2 and rows[0]["success_rate"] == pytest.approx(0.75)
    assert rows[0]["trials_per_run"] == pytest.approx(1.0)
    half = 1.96 * np.std([1.0, 0.5], ddof=1) / np.sqrt(2)
    assert rows[0]["ci95_low"] == pytest.approx(max(0.75 - half, 0)) and rows[0]["ci95_high"] == pytest.approx(
        min(0.75 + half, 1)
    )
    # window (10, 20]: run 0 (12 fails, 18 wins) 0.5, run 1 (15) 1, run 2 (11, 19) 1
    assert rows[1]["runs"] == 3 and rows[1]["success_rate"] == pytest.approx(2.5 / 3)
    assert rows[1]["trials_per_run"] == pytest.approx(5 / 3)
    assert time_curve(outcome, end, 0.1, width_s=3.0) == []  # no whole window before the horizon


def test_claim_seven_reports_differences_and_waiting_as_found(cfg):
    w = world(cfg, dict(PAPER, **{"ga_k1_async_matched": lambda t: np.minimum(0.55 + 0.01 * t, 0.99)}))
    c7 = evaluate_claims(w)[6]
    found = {(x["at"], x["comparison"]): x for x in c7["per_trials_per_robot"]}
    x = found[("50 trials per robot", "GA k=1 async - GA k=1")]
    m = w["ga_k1_async_matched"]
    a, b = m.window(m.tpr, 50, 10), w["ga_k1"].window(w["ga_k1"].tpr, 50, 10)
    assert x["diff"] == round(float(a.mean() - b.mean()), 4) and x["diff"] > 0.05
    assert x["ci"][0] < x["diff"] < x["ci"][1] and x["p"] < 1e-4 and x["evaluated"]
    wf = c7["waiting_fraction"]["ga_k1"]
    assert wf["runs"] == RUNS and wf["ci95"] == [wf["mean"], wf["mean"]]  # every run waits alike: no spread
    assert set(c7["waiting_fraction"]) == {"ga_k1", "memetic", "ga_k1_async", "memetic_async", "ga_k1_async_matched"}
    every = world(cfg, PAPER, clocked=(*CLOCKED, "ga_k5", "ga_k10"))
    assert list(evaluate_claims(every)[6]["waiting_fraction"]) == [
        "ga_k1", "ga_k5", "ga_k10", "memetic", "ga_k1_async_matched", "ga_k1_async", "memetic_async"
    ]  # fmt: skip
    # without the asynchronous memetic run its comparisons are not evaluated (and nothing is made up)
    c7 = evaluate_claims({k: v for k, v in w.items() if k != "memetic_async"})[6]
    gone = [x for x in c7["per_trials_per_robot"] if x["comparison"] == "memetic async - memetic"]
    assert len(gone) == 3 and all(x == {"comparison": "memetic async - memetic", "at": x["at"], "evaluated": False} for x in gone)


def test_runs_needed_total_takes_the_most_per_experiment_and_lists_the_unresolvable():
    from memetic_mj.analysis.claims import runs_needed_total

    claims = [
        {"runs_needed": {"rl": 30, "ga_k1": 12}},
        {},  # resolved: needs nothing
        {"runs_needed": {"rl": 45, "memetic": None}},
        {"runs_needed": {"memetic": 80, "ga_k10": 8, "ga_k1": 40}},
    ]
    out = runs_needed_total(claims, {"rl": 10, "ga_k1": 10, "memetic": 10, "ga_k10": 20})
    assert out["per_experiment"] == {"rl": 45, "ga_k1": 40, "ga_k10": 8}  # a check no number resolves wins over any number
    assert out["unresolvable"] == ["memetic"]
    assert out["extra_runs"] == (45 - 10) + (40 - 10)
    # more runs than needed add none; a missing one counts from 0
    assert runs_needed_total(claims[:1], {"rl": 50})["extra_runs"] == 12
    order = runs_needed_total([{"runs_needed": {"a": None}}, {"runs_needed": {"a": 5}}], {})
    assert order["per_experiment"] == {} and order["unresolvable"] == ["a"]
    assert runs_needed_total([], {"rl": 10}) == {"per_experiment": {}, "extra_runs": 0, "unresolvable": []}


def test_runs_by_experiment_takes_the_most_over_unresolved_checks_only():
    from memetic_mj.analysis.claims import HOLDS, NOT_RESOLVED, _runs_by_experiment

    checks = [
        {"verdict": NOT_RESOLVED, "experiments": ["rl", "ga"], "runs_needed": 40},
        {"verdict": HOLDS, "experiments": ["rl"], "runs_needed": 900},  # resolved: needs nothing
        {"verdict": NOT_RESOLVED, "experiments": ["rl"], "runs_needed": 12},  # fewer than before: the most stays
        {"verdict": NOT_RESOLVED, "experiments": ["ga", "memetic"], "runs_needed": None},
        {"verdict": NOT_RESOLVED, "experiments": ["memetic"], "runs_needed": 30},
    ]
    assert _runs_by_experiment(checks) == {"rl": 40, "ga": None, "memetic": None}


def test_value_on_the_fleet_clock_takes_the_checks_window(cfg):
    from memetic_mj.analysis.claims import value

    e = world(cfg, PAPER)["memetic_async"]
    wide = value(e, "fleet_time_s", 1500, 600)
    assert np.array_equal(wide, e.at_time(1500, 600))
    assert not np.array_equal(wide, e.at_time(1500, 150))


def test_value_on_the_generation_axis_is_none_for_a_learner_without_generations(cfg):
    from memetic_mj.analysis.claims import value

    w = world(cfg, PAPER)
    assert value(w["rl"], "generation", 10, 10) is None
    assert value(w["ga_k1"], "generation", 10, 10) is not None


_EXP = '\n[[experiments]]\nname = "{n}"\nlearner = "rl"\nbudget = "trials"\nseed = {i}\nlabel = "{n}"\nshort = "{n}"\n'
INTERACTION_STUDY = """
[study]
name = "toy"
title = "an interaction"
[budgets.trials]
default = 100
{experiments}
[[claims]]
id = 1
figure = "none (no figure)"
claim = "A's lead over B shrinks from the first setting to the second"
[[claims.checks]]
kind = "interaction"
pairs = [["a1", "b1", "a2", "b2"]]
axis = "trials_per_robot"
at = [100]
window = 10
"""


def _interaction_world(cfg, tmp_path, leads, ramp=0.0, drop=(), noise=0.05):
    names = ("a1", "b1", "a2", "b2")
    exps = "".join(_EXP.format(n=n, i=i) for i, n in enumerate(names))
    path = tmp_path / "toy.toml"
    path.write_text(INTERACTION_STUDY.format(experiments=exps))
    study = load_study(path)
    specs = experiment_specs(study, "kinematic", RUNS, 0, cfg)
    rng = np.random.default_rng(0)
    base = {"a1": 0.5 + leads[0], "b1": 0.5, "a2": 0.4 + leads[1], "b2": 0.4}
    loaded = {}
    for n in names:
        if n in drop:
            continue
        steps = specs[n].steps
        up = ramp * np.linspace(-1, 1, steps) * (n in ("a1", "a2"))  # the As climb: a last point is above its window
        loaded[n] = Loaded(specs[n], np.clip(base[n] + up + rng.normal(0, noise, (RUNS, steps)), 0, 1))
    return study, loaded


@pytest.mark.parametrize("leads, verdict", [((0.3, 0.1), "holds"), ((0.1, 0.3), "contradicted"), ((0.2, 0.2), "not resolved")])
def test_an_interaction_check_tests_a_difference_of_differences(cfg, tmp_path, leads, verdict):
    study, loaded = _interaction_world(cfg, tmp_path, leads, noise=0.02)
    (claim,) = claims_mod.evaluate_claims(study, loaded)
    assert claim["verdict"] == verdict
    (row,) = claim["checks"]
    assert row["comparison"] == "(a1 - b1) > (a2 - b2)"
    assert row["mean_a"] == pytest.approx(leads[0], abs=0.01) and row["mean_b"] == pytest.approx(leads[1], abs=0.01)
    assert "interaction" in claim["test"]


def test_an_interaction_with_an_experiment_missing_is_not_evaluated(cfg, tmp_path):
    study, loaded = _interaction_world(cfg, tmp_path, (0.3, 0.1), drop=("b2",))
    (claim,) = claims_mod.evaluate_claims(study, loaded)
    (row,) = claim["checks"]
    where = claims_mod._where(100, study.claims[0].checks[0].at_label)
    quad = ["a1", "b1", "a2", "b2"]
    assert row == {
        "kind": "interaction",
        "comparison": "(a1 - b1) > (a2 - b2)",
        "at": where,
        "evaluated": False,
        "experiments": quad,
    }
    assert claim["verdict"] == "not evaluated"


THRESHOLD_STUDY = """
[study]
name = "toy"
title = "a threshold"
power = 0.7
[budgets.trials]
default = 100
[[experiments]]
name = "solo"
learner = "rl"
budget = "trials"
seed = 0
label = "The solo learner"
short = "solo"
[[claims]]
id = 1
figure = "none (no figure)"
claim = "solo reaches 0.6"
[[claims.checks]]
kind = "threshold"
series = "solo"
threshold = 0.6
axis = "trials_per_robot"
at = [100]
window = 10
"""


@pytest.mark.parametrize("points", ["window", "point"])
def test_a_threshold_check_through_the_study(cfg, tmp_path, points):
    """The study's threshold row: labelled by the series' short name, at the study's power
    and the points setting, naming its one experiment."""
    path = tmp_path / "toy.toml"
    path.write_text(THRESHOLD_STUDY)
    study = load_study(path)
    (spec,) = experiment_specs(study, "kinematic", RUNS, 0, cfg).values()
    rng = np.random.default_rng(4)
    success = np.clip(0.6 + np.linspace(-0.2, 0.0, spec.steps) + rng.normal(0, 0.1, (RUNS, spec.steps)), 0, 1)
    e = Loaded(spec, success)
    (claim,) = claims_mod.evaluate_claims(study, {"solo": e}, points=points)
    (row,) = claim["checks"]
    (check,) = study.claims[0].checks
    v = claims_mod.value(e, "trials_per_robot", 100, 10, points)
    want = claims_mod._threshold(e, v, check, row["at"], "solo", Context(0.7, points))
    assert row == want | {"experiments": ["solo"]}
    assert row["comparison"] == "solo success > 0.6" and row["verdict"] == "not resolved"
    assert row["runs_needed"] != claims_mod._threshold(e, v, check, row["at"], "solo", Context(0.9, points))["runs_needed"]
    other = claims_mod.value(e, "trials_per_robot", 100, 10, "point" if points == "window" else "window")
    assert row["mean"] == round(float(v.mean()), 4) != round(float(other.mean()), 4)


COMPOSED_STUDY = """
[study]
name = "toy"
title = "every kind of check"
power = 0.7
[budgets.trials]
default = 100
{experiments}
[[claims]]
id = 1
figure = "none (no figure)"
claim = "every kind of check at two positions"
[[claims.checks]]
kind = "threshold"
series = "a1"
threshold = 0.6
axis = "trials_per_robot"
at = [50, 100]
window = 10
[[claims.checks]]
kind = "interaction"
pairs = [["a1", "b1", "a2", "b2"], ["a2", "b2", "a1", "b1"]]
axis = "trials_per_robot"
at = [50, 100]
window = 10
[[claims.checks]]
kind = "equivalence"
pairs = [["a1", "a2"]]
axis = "trials_per_robot"
at = [50, 100]
window = 10
margin = 0.05
[[claims.report]]
key = "as_found"
title = "a1 against b1, as found"
pairs = [["a1", "b1"]]
axis = "trials_per_robot"
at = [50, 100]
"""


@pytest.mark.parametrize("points", ["window", "point"])
def test_evaluate_claims_gives_every_row_of_every_check_at_every_position(cfg, tmp_path, points):
    """Each check's rows are its row function's, for every position and every pair or quad, with
    the study's power and the points setting; the report rows too."""
    names = ("a1", "b1", "a2", "b2")
    path = tmp_path / "toy.toml"
    path.write_text(COMPOSED_STUDY.format(experiments="".join(_EXP.format(n=n, i=i) for i, n in enumerate(names))))
    study = load_study(path)
    specs = experiment_specs(study, "kinematic", RUNS, 0, cfg)
    rng = np.random.default_rng(5)
    base = {"a1": 0.6, "b1": 0.5, "a2": 0.61, "b2": 0.45}
    loaded = {}
    for n in names:
        ramp = 0.1 * np.linspace(-1, 1, specs[n].steps)
        loaded[n] = Loaded(specs[n], np.clip(base[n] + ramp + rng.normal(0, 0.3, (RUNS, specs[n].steps)), 0, 1))
    (claim,) = claims_mod.evaluate_claims(study, loaded, points=points)
    th, inter, eq = study.claims[0].checks
    short = {n: n for n in names}
    want = []
    for x in (50, 100):
        where = claims_mod._where(x, th.at_label)
        v = claims_mod.value(loaded["a1"], "trials_per_robot", x, 10, points)
        want.append(claims_mod._threshold(loaded["a1"], v, th, where, "a1", Context(0.7, points)) | {"experiments": ["a1"]})
    for x in (50, 100):
        where = claims_mod._where(x, inter.at_label)
        for quad in inter.pairs:
            want.append(
                claims_mod._interaction(quad, loaded, inter, x, where, short, Context(0.7, points)) | {"experiments": list(quad)}
            )
    for x in (50, 100):
        where = claims_mod._where(x, eq.at_label)
        va, vb = (claims_mod.value(loaded[n], "trials_per_robot", x, 10, points) for n in ("a1", "a2"))
        row = claims_mod._equivalence(va, vb, "|a1 - a2| < 0.05", where, 0.05, eq.alpha, Context(0.7, points))
        want.append(row | {"experiments": ["a1", "a2"]})
    assert claim["checks"] == want
    assert any(r.get("verdict") == "not resolved" and "runs_needed" in r for r in want)  # the power is used
    rp = study.claims[0].report[0]
    found = [
        claims_mod._as_found(
            claims_mod.value(loaded["a1"], "trials_per_robot", x, rp.window, points),
            claims_mod.value(loaded["b1"], "trials_per_robot", x, rp.window, points),
            "a1",
            "b1",
            claims_mod._where(x, rp.at_label),
            study.alpha,
        )
        for x in (50, 100)
    ]
    assert claim["as_found"] == found
    other = claims_mod.evaluate_claims(study, loaded, points="point" if points == "window" else "window")[0]
    assert other["as_found"] != found and other["checks"] != want


def test_an_interaction_check_takes_quads(cfg, tmp_path):
    from memetic_mj.config import ConfigError

    exps = "".join(_EXP.format(n=n, i=i) for i, n in enumerate(("a1", "b1", "a2", "b2")))
    path = tmp_path / "toy.toml"
    path.write_text(INTERACTION_STUDY.format(experiments=exps).replace('["a1", "b1", "a2", "b2"]', '["a1", "b1"]'))
    with pytest.raises(ConfigError, match=r"\[A, B, C, D\] quads"):
        load_study(path)


# -- each check's row on hand-built runs (every key, every verdict, the runs needed) -----------

ALPHA = 0.0123456789  # a test level whose rounding shows: 1 - 2 alpha = 0.9753086422


def _ga_spec(cfg, runs=8, trials=60, k=2):
    from memetic_mj.experiments.spec import ExperimentSpec

    c = dataclasses.replace(cfg, ga=dataclasses.replace(cfg.ga, population=5, fitness_trials=k))
    return ExperimentSpec("ga", "kinematic", runs, trials, 0, c).validate()


def test_last_position_on_each_axis(cfg):
    spec = _ga_spec(cfg)  # 30 generations of 2 trials per robot, 5 robots
    e = Loaded(spec, np.zeros((8, 30)))
    assert claims_mod._last(e, "trials_per_robot") == 60.0
    assert claims_mod._last(e, "total_trials") == 300.0
    assert claims_mod._last(e, "generation") == 30.0


def test_the_small_helpers_of_the_checks():
    from memetic_mj.analysis import claims as C

    assert C._var(np.array([1.0, 2.0, 3.0])) == 1.0 and C._var(np.array([1.0, 3.0])) == 2.0  # ddof 1
    assert C._var(np.array([5.0])) == 0.0 and C._var(np.array([])) == 0.0
    assert C._num(3.0) == 3 and isinstance(C._num(3.0), int) and C._num(2.5) == 2.5 and isinstance(C._num(2.5), float)
    assert C._where(500.0, "trial {}") == "trial 500" and C._where(2.5, "{} s") == "2.5 s"
    from memetic_mj.analysis.checks import sig

    assert sig(0.0123456) == 0.0123 and sig(1.23456e-7) == 1.23e-7 and sig(1.0) == 1.0


# -- the betting rows by hand: a plain loop over the runs is the reference ---------------------


def capital(z, m, level, n_plan=None, c=robust.BET_TRUNCATION):
    """The largest capital of betting against "mean <= m" on the values z (in their order), by
    hand: each bet from the runs before it (the predictable plug-in), capped at c / m."""
    n_plan = n_plan or len(z)
    k, best, mu_sum, dev = 1.0, 1.0, 0.0, 0.0
    var_prev = 0.25
    for i, x in enumerate(z, start=1):
        lam = min(np.sqrt(2 * np.log(1 / level) / (n_plan * var_prev)), c / m)
        k *= 1 + lam * (x - m)
        best = max(best, k)
        mu_sum += x
        mu = (0.5 + mu_sum) / (i + 1)
        dev += (x - mu) ** 2
        var_prev = (0.25 + dev) / (i + 1)
    return best


def test_the_capital_is_the_hand_computed_one():
    rng = np.random.default_rng(11)
    z = rng.random(30)
    for m in (0.3, 0.5, 0.8):
        e = robust.evidence(z[None], m, 0.05)
        assert e["e_above"][0] == pytest.approx(capital(z, m, 0.05), rel=1e-10)
        assert e["e_below"][0] == pytest.approx(capital(1 - z, 1 - m, 0.05), rel=1e-10)


@pytest.mark.parametrize(
    "shift, verdict",
    [(0.3, "holds"), (-0.3, "contradicted"), (0.01, "not resolved"), (0.0, "not resolved")],
)
def test_a_superiority_row_by_hand(shift, verdict):
    """ "A > B": the capital of the paired differences against "difference <= 0" reaching
    1 / alpha holds it; against ">= 0" contradicts it; p is 1 / capital."""
    rng = np.random.default_rng(2)
    b = np.clip(0.5 + rng.normal(0, 0.05, 40), 0, 1)
    a = np.clip(0.5 + shift + rng.normal(0, 0.05, 40), 0, 1)
    row = claims_mod._superiority(a, b, "A", "B", "here", ALPHA, Context(0.8))
    z = (a - b + 1) / 2
    up, down = capital(z, 0.5, ALPHA), capital(1 - z, 0.5, ALPHA)
    assert row["verdict"] == verdict and row["comparison"] == "A > B" and row["kind"] == "superiority"
    assert row["p"] == float(f"{min(1, 1 / up):.3g}") and row["p_reverse"] == float(f"{min(1, 1 / down):.3g}")
    assert (row["mean_a"], row["mean_b"], row["diff"]) == (round(a.mean(), 4), round(b.mean(), 4), round(a.mean() - b.mean(), 4))
    assert (up >= 1 / ALPHA) == (verdict == "holds") and (down >= 1 / ALPHA) == (verdict == "contradicted")
    if verdict == "not resolved":
        assert row["power"] == 0.8 and ("runs_to_confirm" in row) and ("runs_to_contradict" in row)
        # the direction decides which is given: a positive difference can only be confirmed
        assert (row["runs_to_confirm"] is not None) == (row["diff"] > 0)
        assert row["runs_to_contradict"] is None or row["diff"] < 0
        if row["runs_to_confirm"]:
            assert row["runs_to_confirm"] > 40 and row["runs_needed"] == row["runs_to_confirm"]
    else:
        assert "runs_needed" not in row


def test_a_sesoi_contradicts_an_advantage_too_small_to_matter():
    """A lead shown above 0 but also shown below the sesoi is too small to matter: contradicted;
    the same lead with no sesoi holds."""
    rng = np.random.default_rng(3)
    b = np.clip(0.5 + rng.normal(0, 0.002, 400), 0, 1)
    a = b + 0.02
    small = claims_mod._superiority(a, b, "A", "B", "here", ALPHA, Context(0.8), sesoi=0.05)
    assert small["verdict"] == "contradicted" and small["sesoi"] == 0.05 and small["p_below_sesoi"] < ALPHA
    assert claims_mod._superiority(a, b, "A", "B", "here", ALPHA, Context(0.8))["verdict"] == "holds"
    # an unresolved check with a sesoi gives the runs to decide it at a true difference of 0
    few = claims_mod._superiority(a[:10] + rng.normal(0, 0.05, 10), b[:10], "A", "B", "x", ALPHA, Context(0.8), sesoi=0.05)
    assert few["verdict"] == "not resolved" and "runs_at_sesoi" in few


@pytest.mark.parametrize(
    "shift, verdict", [(0.0, "holds"), (0.3, "contradicted"), (-0.3, "contradicted"), (0.05, "not resolved")]
)
def test_an_equivalence_row_by_hand(shift, verdict):
    rng = np.random.default_rng(1)
    b = np.clip(0.5 + rng.normal(0, 0.005, 200), 0, 1)
    a = np.clip(b + shift + rng.normal(0, 0.005, 200), 0, 1)
    row = claims_mod._equivalence(a, b, "A ~ B", "here", 0.05, ALPHA, Context(0.8))
    z = (a - b + 1) / 2
    inside = capital(z, 0.475, ALPHA) >= 1 / ALPHA and capital(1 - z, 0.475, ALPHA) >= 1 / ALPHA
    beyond = capital(z, 0.525, ALPHA) >= 1 / ALPHA or capital(1 - z, 0.525, ALPHA) >= 1 / ALPHA
    assert row["verdict"] == verdict and inside == (verdict == "holds") and beyond == (verdict == "contradicted")
    assert row["ci"][0] <= row["diff"] <= row["ci"][1] and row["ci_level"] == round(1 - 2 * ALPHA, 6) and row["margin"] == 0.05
    assert claims_mod._equivalence(None, b, "A ~ B", "here", 0.05, ALPHA, Context(0.8)) == {
        "kind": "equivalence",
        "comparison": "A ~ B",
        "at": "here",
        "evaluated": False,
    }


@pytest.mark.parametrize("level, verdict", [(0.8, "holds"), (0.2, "contradicted"), (0.52, "not resolved")])
def test_a_threshold_row_by_hand(cfg, level, verdict):
    """A threshold check's row: the mean with its betting bounds, the verdict from the capital,
    the runs to confirm or contradict when unresolved, and the curve behind it: the first window
    whose mean over runs reaches the threshold (>=) and the last window's mean."""
    spec = _ga_spec(cfg)
    rng = np.random.default_rng(3)
    steps, runs = 30, 60
    success = np.zeros((runs, steps))
    success[:, 10:20] = 0.5  # windows of 10 trials per robot: (20, 40] is exactly at 0.5
    success[:, 20:] = np.clip(level + rng.normal(0, 0.05, runs)[:, None], 0, 1)
    success[:, -1] = np.clip(success[:, -1] + 0.01, 0, 1)  # the last step differs from its window
    e = Loaded(spec, success)
    check = dataclasses.replace(
        STUDY.claims[0].checks[0], kind="threshold", axis="trials_per_robot", at=(60,), window=20, threshold=0.5,
        series="x", comparison=None, alpha=ALPHA,
    )  # fmt: skip
    v = claims_mod.value(e, "trials_per_robot", 60, 20)
    row = claims_mod._threshold(e, v, check, "at 60", "X", Context(0.8))
    assert row["verdict"] == verdict and row["comparison"] == "X success > 0.5"
    assert (capital(v, 0.5, ALPHA) >= 1 / ALPHA) == (verdict == "holds")
    assert (capital(1 - v, 0.5, ALPHA) >= 1 / ALPHA) == (verdict == "contradicted")
    assert row["mean"] == round(v.mean(), 4) and row["lower_bound"] < row["mean"] < row["upper_bound"]
    assert row["bound_level"] == round(1 - ALPHA, 6) and row["threshold"] == 0.5
    assert row["first_window_reaching_threshold"] == 40
    assert row["final_window_mean"] == round(success[:, 20:].mean(), 4)
    if verdict == "not resolved":
        assert row["runs_to_confirm"] > runs and row["runs_to_contradict"] is None
    else:
        assert "runs_needed" not in row
    row_p = claims_mod._threshold(e, v, check, "at 60", "X", Context(0.8, "point"))
    assert row_p["final_window_mean"] == round(success[:, -1].mean(), 4)


@pytest.mark.parametrize("runs", [1, 2])
def test_one_run_or_no_spread_never_decides(runs):
    """One run per experiment, or runs all of one value, give no verdict, whatever the numbers."""
    a, b = np.full(runs, 1.0), np.full(runs, 0.0)
    for row in (
        claims_mod._superiority(a, b, "A", "B", "x", ALPHA, Context(0.8)),
        claims_mod._equivalence(a, a, "A ~ A", "x", 0.05, ALPHA, Context(0.8)),
    ):
        assert row["verdict"] == "not resolved" and row["why"]
    check = dataclasses.replace(STUDY.claims[0].checks[0], threshold=0.5, alpha=ALPHA)
    e = Loaded(experiment_specs(STUDY, "kinematic", runs, 0, Config())["rl"], np.ones((runs, 1000)))
    row = claims_mod._threshold(e, np.ones(runs), check, "x", "X", Context(0.8))
    assert row["verdict"] == "not resolved" and row["why"]


def test_as_found_is_the_paired_betting_interval():
    from memetic_mj.analysis.claims import _as_found

    rng = np.random.default_rng(6)
    a, b = rng.random(30), rng.random(30)
    x = _as_found(a, b, "A", "B", "here", ALPHA)
    lo, hi = robust.betting_bounds(((a - b + 1) / 2)[None], ALPHA)
    assert x["diff"] == round(a.mean() - b.mean(), 4)
    assert x["ci"] == [round(2 * lo[0] - 1, 4), round(2 * hi[0] - 1, 4)] and x["ci"][0] < x["diff"] < x["ci"][1]
    assert x["p"] == float(f"{min(1, 1 / capital((a - b + 1) / 2, 0.5, ALPHA)):.3g}")
