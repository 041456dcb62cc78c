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

from memetic_mj.analysis import robust

HOLDS, CONTRADICTED, NOT_RESOLVED, NOT_EVALUATED = "holds", "contradicted", "not resolved", "not evaluated"


def value(e, axis, x: float, window: float, points: str = "window"):
    """Per-run values of experiment ``e`` at ``x`` on ``axis`` (None where not evaluable; see
    :meth:`memetic_mj.analysis.axis.Axis.values`)."""
    from memetic_mj.analysis.axis import axis as named

    return None if e is None else named(axis).values(e, x, window, points)


def level(alpha: float) -> float:
    """The level each one-sided test runs at for the study's ``alpha`` in a fixed-size study
    (the tests keep their size at alpha itself; a sequential design's look runs at its share)."""
    return alpha


def sig(p: float) -> float:
    """A p value to 3 significant digits (reports byte-identical whatever the platform's libm)."""
    return float(f"{float(p):.3g}")


def r4(v) -> float:
    return round(float(v), 4)


def var(v: np.ndarray) -> float:
    return float(np.var(v, ddof=1)) if len(v) > 1 else 0.0


def pct(x: float) -> str:
    return f"{100 * x:.4g}%"


def number(x: float):
    return int(x) if float(x).is_integer() else float(x)


def _none(n):
    return "-" if n is None else str(n)


def unresolved_tail(c: dict) -> str:
    if c.get("why"):
        return f" ({c['why']})"
    confirm, contradict = _none(c.get("runs_to_confirm")), _none(c.get("runs_to_contradict"))
    text = f" (runs per experiment to confirm {confirm}, to contradict {contradict}"
    if "runs_at_sesoi" in c:
        text += f"; to decide at a true difference of 0 against the sesoi {_none(c['runs_at_sesoi'])}"
    return text + f", each at {100 * c['power']:.0f}% power)"


def _needed_of(c: dict) -> dict:
    """The row's ``runs_needed``: the fewest runs that decide it either way at the observed
    effect (None: neither would within the cap)."""
    finite = [n for n in (c.get("runs_to_confirm"), c.get("runs_to_contradict")) if n is not None]
    return {"runs_needed": min(finite) if finite else None}


def parse_pairs(r, names: dict, size: int = 2) -> tuple[tuple[str, ...], ...]:
    """A table's ``pairs`` list: [A, B] pairs of experiment names (``size`` 4: [A, B, C, D]
    quads), every name one of ``names``, no experiment against itself (``r``: the table's reader)."""
    pairs = []
    form = "[A, B] pairs" if size == 2 else "[A, B, C, D] quads (A - B against C - D)"
    for p in r.list("pairs"):
        if not (isinstance(p, list) and len(p) == size and all(isinstance(n, str) for n in p)):
            r.fail(f"{r.where}.pairs must be a list of {form} of experiment names, got {p!r}")
        for n in p:
            if n not in names:
                r.fail(f"{r.where}.pairs names '{n}', which is not an experiment of the study (known: {', '.join(names)})")
        for a, b in zip(p[::2], p[1::2], strict=True):
            if a == b:
                r.fail(f"{r.where}.pairs compares '{a}' with itself")
        pairs.append(tuple(p))
    return tuple(pairs)


class CheckKind:
    """One kind of check. ``keys``: the TOML keys of its own beside the common ones."""

    name: ClassVar[str]
    keys: ClassVar[tuple[str, ...]] = ()
    numbers: ClassVar[tuple[str, ...]] = ()  # the numbers an evaluated row of it always carries
    arity: ClassVar[int] = 2  # experiments per entry of ``pairs`` (0: a ``series``)
    takes_sesoi: ClassVar[bool] = False  # whether a smallest effect of interest applies

    def parse(self, r, where: str, names: dict) -> dict[str, Any]:
        """The kind's own fields of a check table (``r``: the table's reader)."""
        if r.has("series") or r.has("threshold"):
            r.fail(f"{where}: a {self.name} check takes 'pairs', not a series or a threshold")
        pairs = parse_pairs(r, names, self.arity)
        if r.has("margin") and "margin" not in self.keys:
            r.fail(f"{where}: a {self.name} check takes no margin")
        return {"pairs": pairs}

    def rows(self, check, loaded: dict, x: float, where: str, short: dict, ctx: Context) -> list[dict]:
        """The check's rows at position ``x``, one per pair (``where``: the position's words)."""
        raise NotImplementedError

    def cell(self, row: dict) -> str:
        """A row's numbers in a table cell (``compare``)."""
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
        text += unresolved_tail(row) if row["verdict"] == NOT_RESOLVED else ""
        if "look" in row:  # a sequential design's row: where it was decided, and its path
            path = " -> ".join(f"{s['verdict']} ({s['runs']} runs)" for s in row.get("path", []))
            text += f" [look {row['look']}, {row.get('runs')} runs; path: {path}]"
        return text

    @staticmethod
    def window_words(check) -> str:
        return f"window {check.window:g} ({check.axis.replace('_', ' ')})"


class Context:
    """How a claims evaluation tests: the level of a check (its alpha, or a sequential look's
    share of it), the power of its runs-needed figures, the run count its bets are tuned for
    (a sequential design's last look; None: the runs there are) and the points (``window`` or
    ``point``)."""

    def __init__(self, power: float, points: str = "window", n_plan: int | None = None, share=None):
        self.power, self.points, self.n_plan, self.share = power, points, n_plan, share

    def level(self, check) -> float:
        return self.share(check) if self.share is not None else level(check.alpha)


def _too_few(groups) -> str | None:
    """Why no test can decide these groups of runs (None: one can)."""
    if min(len(g) for g in groups) < 2:
        return "fewer than 2 runs in a group: no test can decide it"
    if all(np.ptp(g) == 0 for g in groups):
        return "no spread: every run has the same value, and a zero-variance sample decides nothing"
    return None


def _shows(side: str, m: float, lv: float):
    def f(zs: np.ndarray, n: int) -> np.ndarray:
        e = robust.evidence(zs, m, lv, n)
        return e["e_above" if side == "above" else "e_below"] >= 1 / lv

    return f


def superiority_row(a, b, la: str, lb: str, where: str, lv: float, ctx: Context, sesoi: float = 0.0, span: float = 1.0) -> dict:
    """ "A > B" at one position, by the betting test of the runs' paired differences: holds if the
    difference is shown above 0, contradicted if it is shown below the sesoi (below 0 without
    one), else not resolved with the runs to confirm and to contradict (and, with a sesoi, to
    decide at a true difference of 0). ``span``: the differences' half range (2 for the
    difference of two differences)."""
    c = {"kind": "superiority", "comparison": f"{la} > {lb}", "at": where, "evaluated": a is not None and b is not None}
    if not c["evaluated"]:
        return c
    n = min(len(a), len(b))
    d = float(a[:n].mean() - b[:n].mean())
    c |= {"mean_a": r4(a.mean()), "mean_b": r4(b.mean()), "diff": r4(d), "runs": n, "test_level": sig(lv)}
    if sesoi:
        c["sesoi"] = sesoi
    why = _too_few((a, b))
    if why:
        return c | {"verdict": NOT_RESOLVED, "why": why}
    z = (a[:n] - b[:n] + span) / (2 * span)
    r = robust.superiority_decisions(a[None, :n], b[None, :n], lv, sesoi, ctx.n_plan, span)
    c |= {"p": sig(r["p"][0]), "p_reverse": sig(r["p_reverse"][0])}
    if sesoi:
        c["p_below_sesoi"] = sig(r["p_below_sesoi"][0])
    c["verdict"] = CONTRADICTED if r["contradicted"][0] else HOLDS if r["holds"][0] else NOT_RESOLVED
    if c["verdict"] == NOT_RESOLVED:
        top = (1 + sesoi / span) / 2
        c |= {
            "runs_to_confirm": robust.runs_to(_shows("above", 0.5, lv), z, ctx.power) if z.mean() > 0.5 else None,
            "runs_to_contradict": robust.runs_to(_shows("below", top, lv), z, ctx.power) if z.mean() < top else None,
            "power": ctx.power,
        }
        if sesoi:
            null = np.clip(z - (z.mean() - 0.5), 0.0, 1.0)
            c["runs_at_sesoi"] = robust.runs_to(_shows("below", top, lv), null, ctx.power)
        c |= _needed_of(c)
    return c


def _means_line(c: dict) -> str:
    text = f"{c['comparison']} at {c['at']}: means {c['mean_a']:.3f} vs {c['mean_b']:.3f} (diff {c['diff']:+.3f})"
    if "p" in c:
        text += f", p = {c['p']:.2g} (reverse {c['p_reverse']:.2g}"
        text += f"; below the sesoi {c['sesoi']:g}: {c['p_below_sesoi']:.2g})" if "p_below_sesoi" in c else ")"
    return text


class Superiority(CheckKind):
    name = "superiority"
    takes_sesoi = True
    numbers = ("mean_a", "mean_b", "diff")

    def rows(self, check, loaded, x, where, short, ctx):
        out = []
        for a, b in check.pairs:
            va = value(loaded.get(a), check.axis, x, check.window, ctx.points)
            vb = value(loaded.get(b), check.axis, x, check.window, ctx.points)
            row = superiority_row(va, vb, short[a], short[b], where, ctx.level(check), ctx, check.sesoi)
            out.append(row | {"experiments": [a, b]})
        return out

    def describe(self, check):
        sesoi = f", contradicted below a sesoi of {check.sesoi:g}" if check.sesoi else ""
        return f"superiority, one-sided at {level(check.alpha):g}{sesoi}, {self.window_words(check)}"

    def format(self, row):
        return _means_line(row)

    def cell(self, c):
        p = f", p = {c['p']:.2g}" if "p" in c else ""
        return f"{c['mean_a']:.3f} vs {c['mean_b']:.3f}{p}: {c['verdict']}"


def equivalence_row(a, b, text: str, where: str, margin: float, lv: float, ctx: Context) -> dict:
    """|A - B| < margin by two one-sided betting tests of the paired differences: holds if both
    sides are shown inside, contradicted if the difference is shown beyond either side."""
    c = {"kind": "equivalence", "comparison": text, "at": where, "evaluated": a is not None and b is not None}
    if not c["evaluated"]:
        return c
    n = min(len(a), len(b))
    d = float(a[:n].mean() - b[:n].mean())
    c |= {"diff": r4(d), "margin": margin, "runs": n, "test_level": sig(lv)}
    why = _too_few((a, b))
    if why:
        return c | {"ci": [r4(d), r4(d)], "ci_level": round(1 - 2 * lv, 6), "verdict": NOT_RESOLVED, "why": why}
    z = (a[:n] - b[:n] + 1) / 2
    lo, hi = robust.betting_bounds(z[None], lv, ctx.n_plan)
    r = robust.equivalence_decisions(a[None, :n], b[None, :n], lv, margin, ctx.n_plan)
    c |= {"ci": [r4(2 * lo[0] - 1), r4(2 * hi[0] - 1)], "ci_level": round(1 - 2 * lv, 6)}
    c |= {"p_above_lower": sig(r["p_above_lower"][0]), "p_below_upper": sig(r["p_below_upper"][0])}
    c["verdict"] = HOLDS if r["holds"][0] else CONTRADICTED if r["contradicted"][0] else NOT_RESOLVED
    if c["verdict"] == NOT_RESOLVED:
        inside, up = _shows("above", (1 - margin) / 2, lv), _shows("below", (1 + margin) / 2, lv)

        def both(zs, k):
            return inside(zs, k) & up(zs, k)

        beyond = _shows("above", (1 + margin) / 2, lv) if d > 0 else _shows("below", (1 - margin) / 2, lv)
        c |= {
            "runs_to_confirm": robust.runs_to(both, z, ctx.power) if abs(d) < margin else None,
            "runs_to_contradict": robust.runs_to(beyond, z, ctx.power) if abs(d) > margin else None,
            "power": ctx.power,
        }
        c |= _needed_of(c)
    return c


class Equivalence(CheckKind):
    name = "equivalence"
    keys = ("margin",)
    numbers = ("diff", "ci")

    def parse(self, r, where, names):
        return super().parse(r, where, names) | {"margin": r.open_num("margin", ..., 0, 1)}

    def rows(self, check, loaded, x, where, short, ctx):
        out = []
        for a, b in check.pairs:
            va = value(loaded.get(a), check.axis, x, check.window, ctx.points)
            vb = value(loaded.get(b), check.axis, x, check.window, ctx.points)
            text = check.comparison or f"|{short[a]} - {short[b]}| < {check.margin:g}"
            out.append(equivalence_row(va, vb, text, where, check.margin, ctx.level(check), ctx) | {"experiments": [a, b]})
        return out

    def describe(self, check):
        inside = f"the {pct(1 - 2 * level(check.alpha))} interval of the difference within +-{check.margin:g}"
        return f"equivalence: {inside}, {self.window_words(check)}"

    def format(self, c):
        return (
            f"{c['comparison']} at {c['at']}: diff {c['diff']:+.3f}, {pct(c['ci_level'])} CI [{c['ci'][0]:+.3f}, "
            f"{c['ci'][1]:+.3f}] against +-{c['margin']:g}"
        )

    def cell(self, c):
        return f"{c['diff']:+.3f} [{c['ci'][0]:+.3f}, {c['ci'][1]:+.3f}]: {c['verdict']}"


def interaction_row(names, loaded, check, x, where: str, short: dict, ctx: Context) -> dict:
    """A - B > C - D: the superiority test of the per-run differences A_i - B_i against C_i - D_i
    (on a span of 2), runs paired by index."""
    v = [value(loaded.get(n), check.axis, x, check.window, ctx.points) for n in names]
    a, b, c, d = (short[n] for n in names)
    text = check.comparison or f"({a} - {b}) > ({c} - {d})"
    if any(x_ is None for x_ in v):
        return {"kind": "interaction", "comparison": text, "at": where, "evaluated": False}
    n1, n2 = min(len(v[0]), len(v[1])), min(len(v[2]), len(v[3]))
    row = superiority_row(v[0][:n1] - v[1][:n1], v[2][:n2] - v[3][:n2], "", "", where, ctx.level(check), ctx, check.sesoi, 2.0)
    return row | {"kind": "interaction", "comparison": text, "means": [r4(x_.mean()) for x_ in v]}


class Interaction(CheckKind):
    name = "interaction"
    arity = 4
    takes_sesoi = True
    numbers = ("mean_a", "mean_b", "diff")

    def rows(self, check, loaded, x, where, short, ctx):
        return [
            interaction_row(names, loaded, check, x, where, short, ctx) | {"experiments": list(names)} for names in check.pairs
        ]

    def describe(self, check):
        at = f"one-sided at {level(check.alpha):g}" + (f", contradicted below a sesoi of {check.sesoi:g}" if check.sesoi else "")
        return f"interaction (A - B > C - D, runs paired by index), {at}, {self.window_words(check)}"

    def format(self, row):
        return _means_line(row)

    def cell(self, c):
        return Superiority().cell(c)


def threshold_row(e, v, check, where: str, label: str, ctx: Context) -> dict:
    """ "mean > t" by the betting test of the runs' values: holds if the mean is shown above t,
    contradicted if shown below it; with its one-sided bounds, the first window (of the check's
    width) whose mean over runs reaches the threshold, and the last window's mean."""
    from memetic_mj.analysis.axis import axis as named

    text = check.comparison or f"{label} success > {check.threshold:g}"
    c = {"kind": "threshold", "comparison": text, "at": where, "evaluated": v is not None}
    if v is None:
        return c
    lv = ctx.level(check)
    c |= {"mean": r4(v.mean()), "runs": len(v), "test_level": sig(lv)}
    why = _too_few((v,))
    if why:
        c |= {"lower_bound": r4(v.mean()), "upper_bound": r4(v.mean()), "verdict": NOT_RESOLVED, "why": why}
    else:
        lo, hi = robust.betting_bounds(v[None], lv, ctx.n_plan)
        r = robust.threshold_decisions(v[None], check.threshold, lv, ctx.n_plan)
        ev = robust.evidence(v[None], check.threshold, lv, ctx.n_plan)
        c |= {"lower_bound": r4(lo[0]), "upper_bound": r4(hi[0])}
        c |= {"p": sig(min(1.0, 1 / ev["e_above"][0])), "p_reverse": sig(min(1.0, 1 / ev["e_below"][0]))}
        c["verdict"] = HOLDS if r["holds"][0] else CONTRADICTED if r["contradicted"][0] else NOT_RESOLVED
    c |= {"bound_level": round(1 - lv, 6), "threshold": check.threshold}
    if c["verdict"] == NOT_RESOLVED and not why:
        t = check.threshold
        c |= {
            "runs_to_confirm": robust.runs_to(_shows("above", t, lv), v, ctx.power) if v.mean() > t else None,
            "runs_to_contradict": robust.runs_to(_shows("below", t, lv), v, ctx.power) if v.mean() < t else None,
            "power": ctx.power,
        }
        c |= _needed_of(c)
    w = check.window
    ends = np.arange(w, named(check.axis).last(e) + 1e-9, w)
    curve = [value(e, check.axis, x, w, ctx.points) for x in ends]
    # windows every run reaches (a sequential design's later parts may be trained shorter)
    means = np.array([v_.mean() for v_ in curve if v_ is not None and np.isfinite(v_).all()])
    if means.size:
        reach = np.flatnonzero(means >= check.threshold)
        c["first_window_reaching_threshold"] = number(ends[reach[0]]) if reach.size else None
        c["final_window_mean"] = r4(means[-1])
    return c


class Threshold(CheckKind):
    name = "threshold"
    keys = ("series", "threshold")
    arity = 0
    numbers = ("mean", "lower_bound", "upper_bound")

    def parse(self, r, where, names):
        if r.has("pairs") or r.has("margin"):
            r.fail(f"{where}: a threshold check takes 'series' and 'threshold', not pairs or a margin")
        s = r.str("series")
        if s not in names:
            r.fail(f"{where}.series names '{s}', which is not an experiment of the study (known: {', '.join(names)})")
        return {"series": s, "threshold": r.num("threshold", lo=0, hi=1)}

    def rows(self, check, loaded, x, where, short, ctx):
        e = loaded.get(check.series)
        v = value(e, check.axis, x, check.window, ctx.points)
        return [threshold_row(e, v, check, where, short[check.series], ctx) | {"experiments": [check.series]}]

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

    def cell(self, c):
        return f"mean {c['mean']:.3f}, bounds [{c['lower_bound']:.3f}, {c['upper_bound']:.3f}]: {c['verdict']}"


KINDS: dict[str, CheckKind] = {k.name: k for k in (Threshold(), Superiority(), Equivalence(), Interaction())}
"""Every check kind by name, in the order the study format lists them."""
