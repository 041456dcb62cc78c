"""The check kinds of a study's claims, one class each: how a kind reads its TOML table, how it
is decided from the runs at one position, how it describes its test and how a report line of
it reads.

Adding a check kind is one class here, registered in :data:`KINDS` (and its tests): the study
loader (:mod:`memetic_mj.analysis.study`), the claims loop and both renderings of its rows
(``claims.json``, ``CLAIMS.md``: :mod:`memetic_mj.analysis.claims`) dispatch on it. The verdict
rules of each kind are in the doc of :mod:`memetic_mj.analysis.claims`.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from memetic_mj.analysis.stats import LEVEL_FACTOR, RUNS_LIMIT, runs_needed, welch_test

HOLDS, CONTRADICTED, NOT_RESOLVED, NOT_EVALUATED = "holds", "contradicted", "not resolved", "not evaluated"


def value(e, axis, x: float, window: float, points: str = "window"):
    """Per-run values of experiment ``e`` at ``x`` on ``axis`` (None where not evaluable; see
    :meth:`memetic_mj.analysis.axis.Axis.values`)."""
    from memetic_mj.analysis.axis import axis as named

    return None if e is None else named(axis).values(e, x, window, points)


def level(alpha: float) -> float:
    """The level each one-sided test runs at for the study's ``alpha`` (the calibration of
    :data:`~memetic_mj.analysis.stats.LEVEL_FACTOR`)."""
    return LEVEL_FACTOR * alpha


def r4(v) -> float:
    return round(float(v), 4)


def var(v: np.ndarray) -> float:
    return float(np.var(v, ddof=1)) if len(v) > 1 else 0.0


def pct(x: float) -> str:
    return f"{100 * x:.4g}%"


def number(x: float):
    return int(x) if float(x).is_integer() else float(x)


def needed(gap: float, variances: tuple[float, ...], alpha: float, power: float) -> dict:
    n = runs_needed(gap, variances, alpha, power)
    if n is None:
        return {
            "runs_needed": None,
            "runs_needed_why": f"no number of runs up to {RUNS_LIMIT:,} would: the difference is (within a hair of) "
            "zero or the margin",
        }
    return {"runs_needed": n}


def unresolved_tail(c: dict) -> str:
    n = c.get("runs_needed")
    return f" ({n} runs per experiment would resolve it)" if n else f" ({c.get('runs_needed_why')})"


class CheckKind:
    """One kind of check. ``keys``: the TOML keys of its own beside the common ones."""

    name: ClassVar[str]
    keys: ClassVar[tuple[str, ...]] = ()
    arity: ClassVar[int] = 2  # experiments per entry of ``pairs`` (0: a ``series``)
    takes_sesoi: ClassVar[bool] = False  # whether a smallest effect of interest applies

    def parse(self, r, where: str, names: dict) -> dict[str, Any]:
        """The kind's own fields of a check table (``r``: the table's reader)."""
        from memetic_mj.analysis.study import _pairs

        if r.has("series") or r.has("threshold"):
            r.fail(f"{where}: a {self.name} check takes 'pairs', not a series or a threshold")
        pairs = _pairs(r, names, self.arity)
        if r.has("margin") and "margin" not in self.keys:
            r.fail(f"{where}: a {self.name} check takes no margin")
        return {"pairs": pairs}

    def rows(self, check, loaded: dict, x: float, where: str, short: dict, power: float, points: str) -> list[dict]:
        """The check's rows at position ``x``, one per pair (``where``: the position's words)."""
        raise NotImplementedError

    def describe(self, check) -> str:
        raise NotImplementedError

    def format(self, row: dict) -> str:
        """The report line of one evaluated row (without its verdict)."""
        raise NotImplementedError

    def line(self, row: dict) -> str:
        """The report line of a row."""
        if not row["evaluated"]:
            return f"{row['comparison']} at {row['at']}: not evaluated (outside the budget)"
        text = self.format(row) + f" -> {row['verdict']}"
        return text + (unresolved_tail(row) if row["verdict"] == NOT_RESOLVED else "")

    @staticmethod
    def window_words(check) -> str:
        return f"window {check.window:g} ({check.axis.replace('_', ' ')})"


def superiority_row(a, b, la: str, lb: str, where: str, alpha: float, power: float) -> dict:
    """ "A > B" at one position: holds if the test of A > B rejects, contradicted if B > A does."""
    c = {"comparison": f"{la} > {lb}", "at": where, "evaluated": a is not None and b is not None}
    if not c["evaluated"]:
        return c
    t = welch_test(a, b)
    c |= {"mean_a": r4(a.mean()), "mean_b": r4(b.mean()), "p": t["p"], "p_reverse": t["p_reverse"]}
    c["verdict"] = HOLDS if t["p"] < alpha else CONTRADICTED if t["p_reverse"] < alpha else NOT_RESOLVED
    if c["verdict"] == NOT_RESOLVED:
        c |= needed(t["diff"], (var(a), var(b)), alpha, power)
    return c


def _means_line(c: dict) -> str:
    return (
        f"{c['comparison']} at {c['at']}: means {c['mean_a']:.3f} vs {c['mean_b']:.3f}, p = {c['p']:.2g}"
        f" (reverse {c['p_reverse']:.2g})"
    )


class Superiority(CheckKind):
    name = "superiority"
    takes_sesoi = True

    def rows(self, check, loaded, x, where, short, power, points):
        out = []
        for a, b in check.pairs:
            va = value(loaded.get(a), check.axis, x, check.window, points)
            vb = value(loaded.get(b), check.axis, x, check.window, points)
            out.append(superiority_row(va, vb, short[a], short[b], where, level(check.alpha), power) | {"experiments": [a, b]})
        return out

    def describe(self, check):
        return f"superiority, one-sided at {level(check.alpha):g} (alpha {check.alpha:g}), {self.window_words(check)}"

    def format(self, row):
        return _means_line(row)


def equivalence_row(a, b, text: str, where: str, margin: float, alpha: float, power: float) -> dict:
    """|A - B| < margin: holds if the (1 - 2 alpha) interval lies inside, contradicted if wholly
    outside."""
    c = {"comparison": text, "at": where, "evaluated": a is not None and b is not None}
    if not c["evaluated"]:
        return c
    t = welch_test(a, b, level=1 - 2 * alpha)
    d, (lo, hi) = t["diff"], t["ci"]
    c |= {"diff": r4(d), "ci": [r4(lo), r4(hi)], "ci_level": round(1 - 2 * alpha, 6), "margin": margin}
    c["verdict"] = HOLDS if -margin < lo and hi < margin else CONTRADICTED if lo >= margin or hi <= -margin else NOT_RESOLVED
    if c["verdict"] == NOT_RESOLVED:
        c |= needed(margin - abs(d), (var(a), var(b)), alpha, power)
    return c


class Equivalence(CheckKind):
    name = "equivalence"
    keys = ("margin",)

    def parse(self, r, where, names):
        return super().parse(r, where, names) | {"margin": r.open_num("margin", ..., 0, 1)}

    def rows(self, check, loaded, x, where, short, power, points):
        out = []
        for a, b in check.pairs:
            va = value(loaded.get(a), check.axis, x, check.window, points)
            vb = value(loaded.get(b), check.axis, x, check.window, points)
            text = check.comparison or f"|{short[a]} - {short[b]}| < {check.margin:g}"
            out.append(equivalence_row(va, vb, text, where, check.margin, level(check.alpha), power) | {"experiments": [a, b]})
        return out

    def describe(self, check):
        inside = f"the {pct(1 - 2 * level(check.alpha))} interval of the difference within +-{check.margin:g}"
        return f"equivalence: {inside}, {self.window_words(check)}"

    def format(self, c):
        return (
            f"{c['comparison']} at {c['at']}: diff {c['diff']:+.3f}, {pct(c['ci_level'])} CI [{c['ci'][0]:+.3f}, "
            f"{c['ci'][1]:+.3f}] against +-{c['margin']:g}"
        )


def interaction_row(names, loaded, check, x, where: str, short: dict, power: float, points: str) -> dict:
    """A - B > C - D: the superiority test of the per-run differences, runs paired by index."""
    v = [value(loaded.get(n), check.axis, x, check.window, points) for n in names]
    a, b, c, d = (short[n] for n in names)
    text = check.comparison or f"({a} - {b}) > ({c} - {d})"
    if any(x_ is None for x_ in v):
        return {"comparison": text, "at": where, "evaluated": False}
    n1, n2 = min(len(v[0]), len(v[1])), min(len(v[2]), len(v[3]))
    row = superiority_row(v[0][:n1] - v[1][:n1], v[2][:n2] - v[3][:n2], "", "", where, level(check.alpha), power)
    return row | {"comparison": text, "means": [r4(x_.mean()) for x_ in v]}


class Interaction(CheckKind):
    name = "interaction"
    arity = 4
    takes_sesoi = True

    def rows(self, check, loaded, x, where, short, power, points):
        return [
            interaction_row(names, loaded, check, x, where, short, power, points) | {"experiments": list(names)}
            for names in check.pairs
        ]

    def describe(self, check):
        at = f"one-sided at {level(check.alpha):g} (alpha {check.alpha:g})"
        return f"interaction (A - B > C - D, runs paired by index), {at}, {self.window_words(check)}"

    def format(self, row):
        return _means_line(row)


def threshold_row(e, v, check, where: str, label: str, power: float, points: str) -> dict:
    """ "mean > t": holds if the one-sided lower bound is above t, contradicted if the upper bound
    is at or below it; with the first window (of the check's width) whose mean over runs reaches
    the threshold, and the last window's mean."""
    from memetic_mj.analysis.axis import axis as named

    text = check.comparison or f"{label} success > {check.threshold:g}"
    c = {"comparison": text, "at": where, "evaluated": v is not None}
    if v is None:
        return c
    alpha = level(check.alpha)
    t = welch_test(v, None, level=1 - 2 * alpha)
    lo, hi = t["ci"]
    c |= {
        "mean": r4(v.mean()),
        "lower_bound": r4(lo),
        "upper_bound": r4(hi),
        "bound_level": round(1 - alpha, 6),
        "threshold": check.threshold,
    }
    c["verdict"] = HOLDS if lo > check.threshold else CONTRADICTED if hi <= check.threshold else NOT_RESOLVED
    if c["verdict"] == NOT_RESOLVED:
        c |= needed(v.mean() - check.threshold, (var(v),), alpha, power)
    w = check.window
    ends = np.arange(w, named(check.axis).last(e) + 1e-9, w)
    curve = [value(e, check.axis, x, w, points) for x in ends]
    means = np.array([v_.mean() for v_ in curve if v_ is not None])
    if means.size:
        reach = np.flatnonzero(means >= check.threshold)
        c["first_window_reaching_threshold"] = number(ends[reach[0]]) if reach.size else None
        c["final_window_mean"] = r4(means[-1])
    return c


class Threshold(CheckKind):
    name = "threshold"
    keys = ("series", "threshold")
    arity = 0

    def parse(self, r, where, names):
        if r.has("pairs") or r.has("margin"):
            r.fail(f"{where}: a threshold check takes 'series' and 'threshold', not pairs or a margin")
        s = r.str("series")
        if s not in names:
            r.fail(f"{where}.series names '{s}', which is not an experiment of the study (known: {', '.join(names)})")
        return {"series": s, "threshold": r.num("threshold", lo=0, hi=1)}

    def rows(self, check, loaded, x, where, short, power, points):
        e = loaded.get(check.series)
        v = value(e, check.axis, x, check.window, points)
        return [threshold_row(e, v, check, where, short[check.series], power, points) | {"experiments": [check.series]}]

    def describe(self, check):
        a = level(check.alpha)
        return f"threshold: the one-sided {pct(1 - a)} bound of the mean against {check.threshold:g}, {self.window_words(check)}"

    def format(self, c):
        first = c.get("first_window_reaching_threshold")
        return (
            f"{c['comparison']} at {c['at']}: mean {c['mean']:.3f}, {pct(c['bound_level'])} bounds [{c['lower_bound']:.3f}, "
            f"{c['upper_bound']:.3f}]; the first window with mean >= {c['threshold']:g} ends at {first}; the last "
            f"window's mean {c.get('final_window_mean', float('nan')):.3f}"
        )


KINDS: dict[str, CheckKind] = {k.name: k for k in (Threshold(), Superiority(), Equivalence(), Interaction())}
"""Every check kind by name, in the order the study format lists them."""
