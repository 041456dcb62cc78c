"""The paper's claims (Sec. 3.1.1-3.1.4, Figures 2-6; claim 7: Sec. 4, Figure 7), each decided
by a stated test over runs.

A per-run value "at x" is that run's mean success over the window of the stated width ending at
x (trials per robot, generations or total trials). alpha = 0.05 throughout. A comparison
"A beats B at x" is a one-sided bootstrap test of the difference in mean success over runs
(10,000 resamples of each group's runs, fixed seed): p = P*(mean_A - mean_B <= 0) < alpha. A claim holds only if
every one of its stated comparisons holds.

Positions outside an experiment's budget are not evaluated. The drop rule: a claim is decided
on its evaluated comparisons when they are at least :data:`MIN_EVALUATED` of its comparisons;
the others are then *dropped* and listed in the claim's ``dropped`` (and in CLAIMS.md).
With fewer evaluated, or none, the claim is "not evaluated". At the paper's budgets (RL 1000
trials, 500 trials per robot) nothing is dropped; at the physics study's (RL 1000, 400 trials
per robot, so GA k=10 reaches generation 40) only claim 3's comparisons at 500 trials per robot
and claim 7's at the last fleet time can fall outside, 2 of 8 each. A cut budget that misses a
claim's middle positions too (a 100-trial sample) leaves it not evaluated.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from memetic_mj.analysis.curves import mean_ci95
from memetic_mj.analysis.fleet import FLEET_WINDOW_S
from memetic_mj.analysis.stats import bootstrap_diff, bootstrap_lower_bound
from memetic_mj.results_io import atomic_write_bytes, write_json

ALPHA = 0.05
EQUIV_MARGIN = 0.05  # "differ only slightly": 90% CI of the difference within +-5 percentage points


def _beats(a, b, label_a, label_b, where):
    if a is None or b is None:
        return {"comparison": f"{label_a} > {label_b}", "at": where, "evaluated": False, "holds": None}
    t = bootstrap_diff(a, b)
    return {
        "comparison": f"{label_a} > {label_b}",
        "at": where,
        "evaluated": True,
        "mean_a": round(float(a.mean()), 4),
        "mean_b": round(float(b.mean()), 4),
        "p": t["p"],
        "holds": bool(t["p"] < ALPHA),
    }


def _comparisons(value, positions, pairs, where: str) -> list[dict]:
    """``_beats`` for every position and every ((A, label), (B, label)) pair, positions outermost."""
    return [_beats(value(a, x), value(b, x), la, lb, where.format(x)) for x in positions for (a, la), (b, lb) in pairs]


def _claim(cid: int, figure: str, claim: str, test: str, checks: list[dict]) -> dict:
    return {"id": cid, "figure": figure, "claim": claim, "test": test, "checks": checks}


MIN_EVALUATED = 0.75
"""The drop rule's share: a claim with at least this share of its comparisons inside the budgets
is decided on those (the rest are listed as dropped); with less it is not evaluated."""


def _verdict(checks):
    done = [c for c in checks if c["evaluated"]]
    if not done or len(done) < MIN_EVALUATED * len(checks):
        return None
    return all(c["holds"] for c in done)


def _dropped(checks) -> list[str]:
    return [f"{c['comparison']} at {c['at']}" for c in checks if not c["evaluated"]]


POINTS = ("window", "point")
PAPER_CLAIMS = (1, 2, 3, 4, 5, 6)
"""The claims of the paper's results (Sec. 3); claim 7 is its Discussion's open question (Sec. 4)."""
FLEET_TIMES_S = (750, 1500, 3000, 6000)
"""Claim 7's named fleet times (s): about 50, 100, 200 and 400 trials of a robot that never waits."""
ASYNC_TRIALS = (50, 100, 300)
"""Trials per robot at which the asynchronous variants are compared with the generational ones
as found (not part of claim 7: the paper expects no gain there)."""


def evaluate_claims(loaded, points: str = "window") -> list[dict]:
    """The seven claims from per-run curves ``loaded`` (name -> experiment). ``points`` "window":
    a per-run value at x is the mean over the stated window ending at x (10 trials per robot,
    100 total trials); "point": the single curve point at x (the trial, or the generation,
    that ends there) - the ablation study's variant (d)."""
    if points not in POINTS:
        raise ValueError(f"points must be one of {POINTS}, got {points!r}")
    rl, g1, g5, g10, me = (loaded.get(k) for k in ("rl", "ga_k1", "ga_k5", "ga_k10", "memetic"))

    def tpr(e, x, w=10):
        if points == "point" and e is not None:
            w = e.spec.trials_per_step
        return e.window(e.tpr, x, w) if e is not None else None

    def gen(e, g):
        return e.window(np.arange(1, len(e.tpr) + 1), g, 1) if e is not None else None

    def tot(e, x, w=100):
        if points == "point" and e is not None:
            w = e.spec.trials_per_step * e.spec.population
        return e.window(e.total, x, w) if e is not None else None

    claims = []
    # 1. RL passes 90% in fewer than 500 trials
    v = tpr(rl, 500)
    c = {
        "comparison": "RL success over trials 491-500 > 0.90 (one-sided 95% bootstrap lower bound)",
        "at": "trial 500",
        "evaluated": v is not None,
    }
    if v is not None:
        lb = bootstrap_lower_bound(v)
        c |= {"mean": round(float(v.mean()), 4), "lower_bound_95": round(lb, 4), "holds": bool(lb > 0.90)}
        curve = np.stack([rl.window(rl.tpr, x, 10) for x in range(10, int(rl.tpr[-1]) + 1, 10)], axis=1).mean(0)
        first = int(np.flatnonzero(curve >= 0.9)[0] + 1) * 10 if (curve >= 0.9).any() else None
        c["first_block_mean_ge_0.90"] = first
        c["final_block_mean"] = round(float(curve[-1]), 4)
    claims.append(
        _claim(
            1,
            "Fig. 2",
            "RL passes 90% success in fewer than 500 trials",
            "one-sided 95% bootstrap lower confidence bound of the mean over runs > 0.90",
            [c],
        )
    )
    # 2. GA: 10 vs 5 differ only slightly per generation; more trials per evaluation need fewer generations
    checks = []
    for g in (5, 10, 20, 40):
        a, b = gen(g10, g), gen(g5, g)
        ch = {"comparison": "|GA k=10 - GA k=5| small", "at": f"generation {g}", "evaluated": a is not None and b is not None}
        if ch["evaluated"]:
            t = bootstrap_diff(a, b)
            d, (lo, hi) = t["diff"], t["ci"]
            ch |= {
                "diff": round(d, 4),
                "ci90": [round(lo, 4), round(hi, 4)],
                "holds": bool(-EQUIV_MARGIN < lo and hi < EQUIV_MARGIN),
            }
        checks.append(ch)
    checks += _comparisons(
        gen, (5, 10, 20), [((g10, "GA k=10"), (g1, "GA k=1")), ((g5, "GA k=5"), (g1, "GA k=1"))], "generation {}"
    )
    claims.append(
        _claim(
            2,
            "Fig. 3",
            "GA: 10- and 5-trial fitness differ only slightly per generation, and more trials per "
            "evaluation need fewer generations",
            f"equivalence: 90% bootstrap CI of the k=10 - k=5 difference within +-{EQUIV_MARGIN}; "
            "k=10 and k=5 beat k=1 per generation (bootstrap, one-sided)",
            checks,
        )
    )
    per_robot = "bootstrap test of the mean difference, one-sided, window of 10 trials per robot"
    ga1, ga5, ga10, rl_, me_ = (g1, "GA k=1"), (g5, "GA k=5"), (g10, "GA k=10"), (rl, "RL"), (me, "memetic")
    claims.append(
        _claim(
            3,
            "Fig. 4",
            "GA per trials per robot: 1-trial fitness beats 5 and 10",
            per_robot,
            _comparisons(tpr, (50, 100, 250, 500), [(ga1, ga5), (ga1, ga10)], "{} trials per robot"),
        )
    )
    claims.append(
        _claim(
            4,
            "Fig. 5",
            "per total trials, RL beats GA and memetic learning",
            "bootstrap test of the mean difference, one-sided, window of 100 total trials",
            _comparisons(tot, (250, 500, 1000), [(rl_, ga1), (rl_, me_)], "{} total trials"),
        )
    )
    claims.append(
        _claim(
            5,
            "Fig. 6",
            "per trials per robot, GA and memetic learning beat RL",
            per_robot,
            _comparisons(tpr, (50, 100, 300), [(ga1, rl_), (me_, rl_)], "{} trials per robot"),
        )
    )
    claims.append(
        _claim(
            6,
            "Figs. 5-6",
            "memetic learning starts slower than the GA (about the first 30 trials per robot), then "
            "surpasses it and stays better to at least 300 trials per robot",
            per_robot + ": GA > memetic at 10 and 20; memetic > GA at 100, 200 and 300",
            _comparisons(tpr, (10, 20), [(ga1, me_)], "{} trials per robot")
            + _comparisons(tpr, (100, 200, 300), [(me_, ga1)], "{} trials per robot"),
        )
    )
    # 7. (Sec. 4) without generations, learning is faster per unit of robot time
    # the GA half on the matched pair: the async GA keeps exactly the generational GA's elite count
    ga1a, mea = (loaded.get("ga_k1_async_matched"), "GA k=1 async"), (loaded.get("memetic_async"), "memetic async")
    pairs = [(ga1a, ga1), (mea, me_)]
    top = [((loaded.get("ga_k1_async"), "GA k=1 async keep-if-top"), ga1)]

    def fleet(e, t):
        return e.at_time(t) if e is not None else None

    c7 = _claim(
        7,
        "Fig. 7",
        "with trials of unequal length, each non-generational variant learns faster per unit of robot "
        "time than its generational version",
        f"bootstrap test of the mean difference, one-sided: success of the trials that end in the {FLEET_WINDOW_S:g} s "
        "of fleet time before each named time",
        _comparisons(fleet, FLEET_TIMES_S, pairs, "fleet time {} s"),
    )
    c7["per_trials_per_robot"] = [
        _as_found(tpr(a, x), tpr(b, x), la, lb, f"{x} trials per robot")
        for x in ASYNC_TRIALS
        for (a, la), (b, lb) in pairs + top
    ]
    c7["keep_if_top_by_fleet_time"] = [  # the second wave's steady-state rule, beside the matched one
        _as_found(fleet(a, t), fleet(b, t), la, lb, f"fleet time {t} s") for t in FLEET_TIMES_S for (a, la), (b, lb) in top
    ]
    c7["waiting_fraction"] = {
        name: _waiting(e)
        for name in ("ga_k1", "ga_k5", "ga_k10", "memetic", "ga_k1_async_matched", "ga_k1_async", "memetic_async")
        if (e := loaded.get(name)) is not None and e.waiting() is not None
    }
    claims.append(c7)
    for cl in claims:
        cl["holds"] = _verdict(cl["checks"])
        if cl["holds"] is not None and (dropped := _dropped(cl["checks"])):
            cl["dropped"] = dropped
    return claims


def _as_found(a, b, label_a, label_b, where) -> dict:
    """The difference of means with its 90% bootstrap interval and the one-sided p of a > b,
    reported without a verdict."""
    c = {"comparison": f"{label_a} - {label_b}", "at": where, "evaluated": a is not None and b is not None}
    if c["evaluated"]:
        t = bootstrap_diff(a, b)
        c |= {"diff": round(t["diff"], 4), "ci90": [round(t["ci"][0], 4), round(t["ci"][1], 4)], "p": t["p"]}
    return c


def _waiting(e) -> dict:
    w = e.waiting()
    mean, lo, hi = mean_ci95(w[:, None])
    return {"mean": round(float(mean[0]), 4), "ci95": [round(float(lo[0]), 4), round(float(hi[0]), 4)], "runs": len(w)}


def _fmt(c: dict) -> str:  # pragma: no mutate block (report wording; CLAIMS.md is checked end to end)
    if not c["evaluated"]:
        return f"{c['comparison']} at {c['at']}: not evaluated (outside the budget)"
    if "p" in c:
        return (
            f"{c['comparison']} at {c['at']}: means {c['mean_a']:.3f} vs {c['mean_b']:.3f}, "
            f"p = {c['p']:.2g} -> {'yes' if c['holds'] else 'no'}"
        )
    if "ci90" in c:
        return (
            f"{c['comparison']} at {c['at']}: diff {c['diff']:+.3f}, 90% CI [{c['ci90'][0]:+.3f}, "
            f"{c['ci90'][1]:+.3f}] -> {'yes' if c['holds'] else 'no'}"
        )
    return (
        f"{c['comparison']}: mean {c['mean']:.3f}, lower bound {c['lower_bound_95']:.3f}; first 10-trial "
        f"block with mean >= 0.90 ends at trial {c['first_block_mean_ge_0.90']}; final block "
        f"{c['final_block_mean']:.3f} -> {'yes' if c['holds'] else 'no'}"
    )


# pragma: no mutate start (report layout; checked end to end by the CLI tests)
def write_claims(
    out: Path, claims: list[dict], backend: str, runs: int, specs: dict, elapsed_s: float, trained_s: dict | None = None
) -> None:
    meta = {
        n: {
            "learner": s.learner,
            "runs": s.runs,
            "trials_per_robot": s.trials,
            "seed": s.seed,
            "trials_per_evaluation": s.trials_per_step,
            "schedule": s.schedule,
        }
        for n, s in specs.items()
    }
    write_json(
        out / "claims.json",
        {
            "backend": backend,
            "runs": runs,
            "alpha": ALPHA,
            "experiments": meta,
            "elapsed_s": round(elapsed_s, 1),
            "training_elapsed_s": trained_s or {},
            "claims": claims,
        },
    )
    word = {True: "**holds**", False: "**does not hold**", None: "not evaluated"}
    lines = [
        f"# Claims of the paper, tested on the {backend} backend",
        "",
        f"Generated by `memetic-mj reproduce --backend {backend} --runs {runs}`; every number below is "
        f"computed from the runs in this folder. alpha = {ALPHA}; tests over independent runs.",
        "",
        "| # | figure | claim | verdict |",
        "|---|---|---|---|",
    ]
    lines += [f"| {c['id']} | {c['figure']} | {c['claim']} | {word[c['holds']]} |" for c in claims]
    for c in claims:
        lines += ["", f"## {c['id']}. {c['claim']} ({c['figure']}): {word[c['holds']]}", "", f"Test: {c['test']}.", ""]
        lines += [f"- {_fmt(ch)}" for ch in c["checks"]]
        if c.get("dropped"):
            n = len(c["checks"])
            lines += [
                "",
                f"Decided on {n - len(c['dropped'])} of {n} comparisons: {len(c['dropped'])} outside the budget "
                f"are dropped by the rule that a claim with at least {MIN_EVALUATED:.0%} of its comparisons "
                "evaluated is decided on those.",
            ]
        if c.get("per_trials_per_robot"):
            lines += ["", "Per trials per robot, as found (no verdict; the paper expects no gain here):", ""]
            lines += [
                f"- {x['comparison']} at {x['at']}: "
                + (
                    f"diff {x['diff']:+.3f}, 90% CI [{x['ci90'][0]:+.3f}, {x['ci90'][1]:+.3f}], one-sided p = {x['p']:.2g}"
                    if x["evaluated"]
                    else "not evaluated (outside the budget)"
                )
                for x in c["per_trials_per_robot"]
            ]
        if c.get("waiting_fraction"):
            lines += ["", "Waiting fraction (share of robot time spent waiting for other robots; mean over runs, 95% CI):", ""]
            lines += [
                f"- {n}: {100 * w['mean']:.1f}% [{100 * w['ci95'][0]:.1f}, {100 * w['ci95'][1]:.1f}]"
                for n, w in c["waiting_fraction"].items()
            ]
    lines += ["", "Experiments: " + json.dumps(meta)]
    if trained_s:
        total = sum(v for v in trained_s.values() if v)
        longest = max((v for v in trained_s.values() if v), default=0)
        lines += [
            "",
            "Training time (s) per experiment, start to end, as recorded in each config.json: "
            + json.dumps(trained_s)
            + f"; {total:.0f} s summed, the longest {longest:.0f} s (with the processes executor the "
            "experiments run at once, so their times overlap).",
        ]
    lines += [""]
    atomic_write_bytes(out / "CLAIMS.md", "\n".join(lines).encode())


# pragma: no mutate end
