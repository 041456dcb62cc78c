"""A study's claims decided from its runs: one loop over every check of every claim.

A per-run value "at x" is that run's mean success over the window (x - window, x] of the check's
axis (trials per robot, generations or total trials), or, on the fleet clock, the success of the
trials that end in that window of simulated seconds. Each check is a *betting* test over
independent runs (:mod:`memetic_mj.analysis.robust`), valid for any distribution of the
per-run values on [0, 1] (skewed, tied, with outlier runs), one-sided at the study's alpha (at a
sequential design's look, at that look's share of it). Two groups are compared through their
runs' differences paired by index (the runs of different experiments are independent):

- superiority "A > B": **holds** if the difference is shown above 0; **contradicted** if it is
  shown below the check's smallest effect of interest ``sesoi`` (below 0 without one: the
  advantage, if any, is too small to matter); otherwise **not resolved**;
- equivalence within +-margin: holds if the difference is shown inside both sides of the margin
  (two one-sided tests: the (1 - 2 alpha) interval inside it); contradicted if it is shown
  beyond one side; otherwise not resolved;
- threshold "mean > t": holds if the mean is shown above t, contradicted if shown below it;
- interaction "A - B > C - D" (a difference of differences): the superiority test of the per-run
  differences A_i - B_i against C_i - D_i.

A check with fewer than 2 runs in a group, or whose runs all have the same value (no spread: a
point interval), is not resolved, never decided. A claim holds if every check holds, is
contradicted if any check is contradicted, and is otherwise not resolved. Positions outside an
experiment's budget (or an experiment not in the run) are not evaluated. The drop rule: a claim
is decided on its evaluated checks when they are at least the study's ``min_evaluated`` share
of its checks; the others are then *dropped* and listed in the claim's ``dropped``; with fewer
evaluated it is **not evaluated**.

Every unresolved check reports, with the study's ``power``, the runs per experiment with which a
study drawing runs like the observed ones (resampled: the data's own shape) would confirm it
(``runs_to_confirm``, where the observed difference is in the claim's direction), contradict it
(``runs_to_contradict``, where it lies below the sesoi or beyond the margin), and with a sesoi
the runs that would decide it at a true difference of 0 (``runs_at_sesoi``); ``runs_needed`` is
the fewer of the first two, and each claim and the report total them per experiment.
"""

from __future__ import annotations

import json
from pathlib import Path

from memetic_mj.analysis import robust
from memetic_mj.analysis.checks import (
    CONTRADICTED,
    HOLDS,
    KINDS,
    NOT_EVALUATED,
    NOT_RESOLVED,
    Context,
    equivalence_row,
    interaction_row,
    level,
    number,
    pct,
    r4,
    sig,
    superiority_row,
    threshold_row,
    value,
    var,
)
from memetic_mj.analysis.curves import mean_ci95
from memetic_mj.report import Doc, Report

VERDICTS = (HOLDS, CONTRADICTED, NOT_RESOLVED, NOT_EVALUATED)
POINTS = ("window", "point")
TEST = (
    "betting tests over runs, valid for any distribution on [0, 1] (two groups: their runs' differences paired by "
    "index; Waudby-Smith & Ramdas 2024)"
)

# the check kinds' helpers and rows under their former names here (tests, mutation rounds)
_r, _var, _pct, _num = r4, var, pct, number
_superiority, _equivalence, _threshold, _interaction = superiority_row, equivalence_row, threshold_row, interaction_row


def _where(x: float, label: str) -> str:
    return label.format(int(x) if float(x).is_integer() else x)


def _last(e, axis) -> float:
    from memetic_mj.analysis.axis import axis as named

    return named(axis).last(e)


def _as_found(a, b, la: str, lb: str, where: str, alpha: float) -> dict:
    """The difference of means (runs paired by index) with its (1 - 2 alpha) betting interval
    and the one-sided p of a > b, reported without a verdict."""
    c = {"comparison": f"{la} - {lb}", "at": where, "evaluated": a is not None and b is not None}
    if c["evaluated"]:
        n = min(len(a), len(b))
        z = robust.paired(a[:n], b[:n])
        lo, hi = robust.betting_bounds(z, alpha) if n > 1 else (z[:, 0], z[:, 0])
        p = robust.evidence(z, 0.5, alpha)["e_above"][0] if n > 1 else 1.0
        c |= {"diff": _r(a[:n].mean() - b[:n].mean()), "ci": [_r(2 * lo[0] - 1), _r(2 * hi[0] - 1)], "p": sig(min(1.0, 1 / p))}
    return c


def _waiting(e) -> dict:
    w = e.waiting()
    mean, lo, hi = mean_ci95(w[:, None])
    return {"mean": _r(mean[0]), "ci95": [_r(lo[0]), _r(hi[0])], "runs": len(w)}


def _pct(x: float) -> str:
    return f"{100 * x:.4g}%"


def _describe(check) -> str:
    return check.checker.describe(check)


def claim_verdict(checks: list[dict], min_evaluated: float) -> str:
    """The claim's word from its checks' (module doc)."""
    done = [c for c in checks if c["evaluated"]]
    if not done or len(done) < min_evaluated * len(checks):
        return NOT_EVALUATED
    words = {c["verdict"] for c in done}
    return CONTRADICTED if CONTRADICTED in words else HOLDS if words == {HOLDS} else NOT_RESOLVED


def _runs_by_experiment(checks: list[dict]) -> dict:
    """Per experiment, the most runs any of its unresolved checks needs (None if one of them
    cannot be resolved by any number)."""
    out: dict[str, int | None] = {}
    for c in checks:
        if c.get("verdict") != NOT_RESOLVED:
            continue
        if c.get("why"):  # too few runs or no spread: no estimate either way
            continue
        for name in c["experiments"]:
            n = c.get("runs_needed")
            prev = out.get(name, 0)
            out[name] = None if n is None or prev is None else max(prev, n)
    return out


def evaluate_claims(study, loaded: dict, points: str = "window", n_plan: int | None = None, share=None) -> list[dict]:
    """Every claim of ``study`` decided from ``loaded`` (experiment name -> :class:`Loaded`;
    experiments not in it are not evaluated). ``n_plan`` and ``share`` (a check -> its level): a
    sequential look's (:class:`~memetic_mj.analysis.checks.Context`)."""
    if points not in POINTS:
        raise ValueError(f"points must be one of {POINTS}, got {points!r}")
    ctx = Context(study.power, points, n_plan, share)
    short = {n: e.short for n, e in study.experiments.items()}
    claims = []
    for claim in study.claims:
        checks = []
        for ch in claim.checks:
            for x in ch.at:
                checks += ch.checker.rows(ch, loaded, x, _where(x, ch.at_label), short, ctx)
        out = {
            "id": claim.id,
            "figure": claim.figure,
            "claim": claim.claim,
            "test": f"{TEST}; " + "; ".join(dict.fromkeys(_describe(ch) for ch in claim.checks)),
            "checks": checks,
        }
        out["verdict"] = claim_verdict(checks, study.min_evaluated)
        if out["verdict"] != NOT_EVALUATED and (
            dropped := [f"{c['comparison']} at {c['at']}" for c in checks if not c["evaluated"]]
        ):
            out["dropped"] = dropped
        if out["verdict"] == NOT_RESOLVED:
            out["runs_needed"] = _runs_by_experiment(checks)
        for rp in claim.report:
            out[rp.key] = [
                _as_found(
                    value(loaded.get(a), rp.axis, x, rp.window, points),
                    value(loaded.get(b), rp.axis, x, rp.window, points),
                    short[a],
                    short[b],
                    _where(x, rp.at_label),
                    level(study.alpha),
                )
                for x in rp.at
                for a, b in rp.pairs
            ]
        if claim.waiting:
            out["waiting_fraction"] = {
                n: _waiting(e) for n in claim.waiting if (e := loaded.get(n)) is not None and e.waiting() is not None
            }
        claims.append(out)
    return claims


def runs_needed_total(claims: list[dict], runs: dict[str, int]) -> dict:
    """Per experiment, the runs the unresolved checks of every claim need (the most over the
    claims), and the extra runs that adds up to beyond ``runs`` (each experiment's runs now);
    experiments with a check no number of runs would resolve are listed apart."""
    need: dict[str, int | None] = {}
    for c in claims:
        for name, n in c.get("runs_needed", {}).items():
            prev = need.get(name, 0)
            need[name] = None if n is None or prev is None else max(prev, n)
    finite = {n: v for n, v in need.items() if v is not None}
    return {
        "per_experiment": finite,
        "extra_runs": sum(max(v - runs.get(n, 0), 0) for n, v in finite.items()),
        "unresolvable": sorted(n for n, v in need.items() if v is None),
    }


# pragma: no mutate start (report layout; checked end to end by the CLI tests)
WORD_MD = {HOLDS: "**holds**", CONTRADICTED: "**contradicted**", NOT_RESOLVED: "not resolved", NOT_EVALUATED: "not evaluated"}


def _fmt(c: dict, kind: str | None = None) -> str:
    """A row's report line, by its check's kind (without one: the kind its numbers show)."""
    kind = c.get("kind") or kind
    if kind is None:  # a row written before rows named their kind
        kind = "superiority" if "mean_a" in c else "equivalence" if "ci" in c else "threshold"
    return KINDS[kind].line(c)


def _sequential_lines(seq: dict) -> list[str]:
    """The report's summary of a sequential design's run, a paragraph each: its looks and each
    one's level, where it stopped and why, and the compute per experiment and look against the cap."""
    why = {
        "decided": "every check was decided",
        "last look": "it reached its last look",
        "cap": "the next look's projected compute would have passed the cap",
        "paused": "it was paused (the same command goes on from here)",
        "running": "it is still running",
    }
    levels = ", ".join(f"{n} runs at {lv:.3g}" for n, lv in zip(seq["looks"], seq["levels"], strict=True))
    nxt = seq.get("not_started")
    cost = (
        f" (look {nxt['look']}, for {', '.join(nxt['experiments'])}, was projected at {nxt['projected_core_s']:.0f} "
        f"core-seconds from the rates measured so far, with {nxt['cap_left_core_s']:.0f} left of the cap)"
        if nxt
        else ""
    )
    return [
        f"Looks (runs per experiment) and each look's share of alpha ({seq['spending']} spending): {levels}. "
        f"It stopped after look {seq['look']}: {why.get(seq['status'], seq['status'])}{cost}. A check decided at a look "
        "stays decided; each row above gives the look that decided it (or the last it was tested at) and its path.",
        f"Compute: {seq['core_s']:.0f} core-seconds ({seq['core_s'] / 3600:.2f} core-hours) of the cap's "
        f"{seq['cap_core_hours']:g}; per experiment and look: {json.dumps(seq['core_s_by_experiment'])}.",
        f"The figures show the first look's {seq['looks'][0]} runs per experiment, each trained to its full budget; "
        "a later look's runs are trained only as far as its open checks need, so they count in the checks above, "
        "not in the figures' curves. paths.png draws each check across the looks.",
    ]


def _shown(out: Path) -> str:
    """``out`` as a report names it: relative to the working folder where it lies inside it."""
    try:
        return str(Path(out).resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(out)


def _kinds(claim) -> list[str]:
    """The kind of each of a claim's rows, in the order :func:`evaluate_claims` writes them."""
    return [ch.kind for ch in claim.checks for _ in ch.at for _ in (ch.pairs or (None,))]


def _claim_section(doc: Doc, c: dict, study, test_level: float, power: float) -> None:
    """One claim's section of CLAIMS.md: its verdict, its test, each check's line, what was dropped,
    the runs that would resolve it, its as-found reports and its waiting fractions."""
    doc.heading(f"{c['id']}. {c['claim']} ({c['figure']}): {WORD_MD[c['verdict']]}").para(f"Test: {c['test']}.")
    spec = next((cl for cl in study.claims if cl.id == c["id"]), None) if study else None
    kinds = _kinds(spec) if spec is not None else [None] * len(c["checks"])
    doc.bullets(_fmt(ch, kind) for ch, kind in zip(c["checks"], kinds, strict=True))
    if c.get("dropped"):
        n = len(c["checks"])
        share = study.min_evaluated if study else 0.75
        doc.para(
            f"Decided on {n - len(c['dropped'])} of {n} comparisons: {len(c['dropped'])} outside the budget "
            f"are dropped by the rule that a claim with at least {share:.0%} of its comparisons "
            "evaluated is decided on those."
        )
    if c.get("runs_needed"):
        doc.para(
            f"Runs per experiment that would resolve every unresolved check ({_pct(power)} power): "
            + json.dumps(c["runs_needed"])
        )
    for rp in spec.report if spec is not None else ():
        doc.para(f"{rp.title}:")
        doc.bullets(
            f"{x['comparison']} at {x['at']}: "
            + (
                f"diff {x['diff']:+.3f}, {_pct(1 - 2 * test_level)} CI [{x['ci'][0]:+.3f}, {x['ci'][1]:+.3f}], "
                f"one-sided p = {x['p']:.2g}"
                if x["evaluated"]
                else "not evaluated (outside the budget)"
            )
            for x in c[rp.key]
        )
    if c.get("waiting_fraction"):
        doc.para("Waiting fraction (share of robot time spent waiting for other robots; mean over runs, 95% CI):")
        doc.bullets(
            f"{n}: {100 * w['mean']:.1f}% [{100 * w['ci95'][0]:.1f}, {100 * w['ci95'][1]:.1f}]"
            for n, w in c["waiting_fraction"].items()
        )


def _tail(doc: Doc, total: dict, power: float, sequential: dict | None, meta: dict, trained_s: dict | None) -> None:
    """The end of CLAIMS.md: the runs that would resolve the unresolved checks, a sequential
    design's summary, the experiments and their training times."""
    if total["per_experiment"] or total["unresolvable"]:
        doc.heading("Runs that would resolve the unresolved checks")
        doc.para(
            f"Per experiment ({_pct(power)} power, resampling the observed runs): {json.dumps(total['per_experiment'])}; "
            f"{total['extra_runs']} runs beyond those done. `memetic-mj plan --claims` turns this into core-hours.",
            f"No number of runs would resolve some check of: {', '.join(total['unresolvable'])}."
            if total["unresolvable"]
            else "",
        )
    if sequential:
        doc.heading("The sequential design")
        for line in _sequential_lines(sequential):
            doc.para(line)
    doc.para("Experiments: " + json.dumps(meta))
    if trained_s and not sequential:
        tot = sum(v for v in trained_s.values() if v)
        longest = max((v for v in trained_s.values() if v), default=0)
        doc.para(
            "Training time (s) per experiment, start to end, as recorded in each config.json: "
            + json.dumps(trained_s)
            + f"; {tot:.0f} s summed, the longest {longest:.0f} s (with the processes executor the "
            "experiments run at once, so their times overlap)."
        )


def _header(study, backend: str, cmd: str, alpha: float, out: Path, provenance: dict | None) -> Doc:
    """The head of CLAIMS.md: what made it, the tests and verdicts, the study file and what git
    shows of its pre-registration, and the provenance."""
    doc = Doc(f"Claims of the study '{study.name if study else 'paper'}', tested on the {backend} backend")
    doc.para(
        f"Generated by `{cmd}`; every number below is computed from the runs in this folder. Tests over "
        f"independent runs, each one-sided at alpha = {alpha}: {TEST}. Verdicts: holds, contradicted (the "
        "difference shown below the check's smallest effect of interest, or beyond its margin, or the mean below its "
        "threshold), not resolved (with the runs to confirm and to contradict), not evaluated."
    )
    if study:
        from memetic_mj.analysis.preregistration import history, sentence
        from memetic_mj.analysis.study import PAPER

        file = PAPER if study.path == "memetic_mj/studies/paper.toml" else Path(study.path)
        git = sentence(history(file, out), study.path, _shown(out))
        doc.para(f"Study file `{study.path}`, SHA-256 `{study.sha256}`. Pre-registration, as {git}")
    if provenance:
        doc.para("Provenance: " + ", ".join(f"{k} {json.dumps(v)}" for k, v in provenance.items()) + ".")
    return doc


def write_claims(
    out: Path,
    claims: list[dict],
    backend: str,
    runs: int,
    specs: dict,
    elapsed_s: float,
    trained_s: dict | None = None,
    study=None,
    provenance: dict | None = None,
    command: str | None = None,
    sequential: dict | None = None,
) -> None:
    """``claims.json`` and ``CLAIMS.md`` of a study's claims (two renderings of the same rows);
    ``sequential``: a sequential design's record (its looks, levels, status and compute), kept
    in claims.json and summarised in the report."""
    meta = {
        n: {
            "learner": s.learner,
            "runs": s.runs,
            "trials_per_robot": s.trials,
            "seed": s.seed,
            "trials_per_evaluation": s.trials_per_step,
            "schedule": s.schedule,
        }
        # what sets an experiment apart in a study that mixes them (absent where it does not)
        | ({"backend": s.backend} if s.backend != backend else {})
        | ({"regime": s.config.task.regime.label()} if not s.config.task.regime.nominal else {})
        | ({"encoding": s.config.task.encoding.label()} if not s.config.task.encoding.default else {})
        | ({"init_from": str(s.init_from)} if s.init_from is not None else {})
        for n, s in specs.items()
    }
    total = runs_needed_total(claims, {n: s.runs for n, s in specs.items()})
    power = study.power if study else 0.8
    report = {
        "backend": backend,
        "runs": runs,
        "alpha": study.alpha if study else 0.05,
        "test_level": level(study.alpha if study else 0.05),
        "study": study.provenance() if study else None,
        "provenance": provenance or {},
        "experiments": meta,
        "elapsed_s": round(elapsed_s, 1),
        "training_elapsed_s": trained_s or {},
        "claims": claims,
        "runs_needed": total,
    } | ({"sequential": sequential} if sequential else {})
    cmd = command or f"memetic-mj reproduce --backend {backend} --runs {runs}"
    doc = _header(study, backend, cmd, report["alpha"], out, provenance)
    doc.table(["#", "figure", "claim", "verdict"], [[c["id"], c["figure"], c["claim"], WORD_MD[c["verdict"]]] for c in claims])
    for c in claims:
        _claim_section(doc, c, study, report["test_level"], power)
    _tail(doc, total, power, sequential, meta, trained_s)
    Report(data=report, json="claims.json", doc=doc, md="CLAIMS.md").write(out)


# pragma: no mutate end
