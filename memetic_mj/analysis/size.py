"""The size of the claims' tests: how often each rejects a true null hypothesis, by simulation.

A test of "A > B" at alpha = 0.05 should reject at most 5 % of the time when A and B have the
same mean; an equivalence test within +-m should show equivalence at most 5 % of the time when
the true difference is exactly m; a threshold test should clear its threshold at most 5 % of the
time when the true mean sits on it. Each null data set is drawn from per-run values shaped like
the studies' own (:data:`GROUPS`), at the run counts the studies use (10 on MuJoCo, 100 on the
kinematic model), and tested with the very functions the claims use
(:func:`~memetic_mj.analysis.stats.welch_arrays`, :func:`~memetic_mj.analysis.stats.t_bound_arrays`).
Both directions of every test are counted: "holds" (the claimed direction rejects) and
"contradicted" (the reverse direction rejects); each must stay within the size.

``python benchmarks/size.py`` writes the README's table (20,000 data sets per row); a test
pins it on a smaller simulation.
"""

from __future__ import annotations

import numpy as np

from memetic_mj.analysis.stats import LEVEL_FACTOR, t_bound_arrays, welch_arrays

CONCENTRATION = 50.0
"""The Beta mixing of a population's per-run success: fitted to the kinematic study (GA k=1 at
100 trials per robot: per-run sd 0.048 around 0.896 over 100 runs, 0.014 of it binomial, gives a
concentration of about 45); its skewness at p = 0.9 (-0.6 to -0.8) is that of the study's
population windows (-0.3 to -1.2)."""

GROUPS = {
    "window10": "one robot's 10-trial window (RL, SARSA): Binomial(10, p) / 10",
    "pop500": "a population's window of 10 trials per robot x 50 robots: Binomial(500, q) / 500, q ~ Beta(mean p, 50)",
    "gen50": "one generation of 50 robots: Binomial(50, q) / 50, q ~ Beta(mean p, 50)",
}


def draw(rng: np.random.Generator, group: str, p: float, shape: tuple[int, ...]) -> np.ndarray:
    """Per-run values of one of :data:`GROUPS` with mean ``p``."""
    if group == "window10":
        return rng.binomial(10, p, shape) / 10
    m = {"pop500": 500, "gen50": 50}[group]
    q = rng.beta(p * CONCENTRATION, (1 - p) * CONCENTRATION, shape)
    return rng.binomial(m, q) / m


# (kind, groups, mean(s)): superiority draws both groups at mean p; equivalence draws a at p +
# margin and b at p; threshold draws one group at the threshold
SCENARIOS = (
    ("superiority", ("window10", "window10"), 0.5),
    ("superiority", ("window10", "window10"), 0.9),
    ("superiority", ("pop500", "pop500"), 0.5),
    ("superiority", ("pop500", "pop500"), 0.9),
    ("superiority", ("pop500", "window10"), 0.5),
    ("superiority", ("pop500", "window10"), 0.9),
    ("equivalence", ("gen50", "gen50"), 0.85),
    ("equivalence", ("pop500", "pop500"), 0.9),
    ("equivalence", ("pop500", "window10"), 0.85),
    ("threshold", ("window10",), 0.9),
    ("threshold", ("window10",), 0.5),
    ("threshold", ("pop500",), 0.9),
)


def simulate(
    rng: np.random.Generator,
    datasets: int,
    runs=(10, 100),
    alpha: float = 0.05,
    margin: float = 0.05,
    level_factor: float = LEVEL_FACTOR,
) -> list[dict]:
    """One row per scenario x run count: the share of null data sets on which the test holds
    (``holds``) and on which it is contradicted (``contradicted``), each an estimate of a size
    that should be <= alpha. The tests run as the claims run them, at ``level_factor`` x alpha."""
    nominal, alpha = alpha, level_factor * alpha
    rows = []
    for n in runs:
        for kind, groups, p in SCENARIOS:
            if kind == "threshold":
                lo, hi = t_bound_arrays(draw(rng, groups[0], p, (datasets, n)), 1 - alpha)
                holds, contra = lo > p, hi < p
            else:
                pa = p + margin if kind == "equivalence" else p
                a, b = draw(rng, groups[0], pa, (datasets, n)), draw(rng, groups[1], p, (datasets, n))
                t = welch_arrays(a, b, 1 - 2 * alpha)
                if kind == "superiority":
                    holds, contra = t["p"] < alpha, t["p_reverse"] < alpha
                else:  # the true difference is on the margin: neither side may be shown
                    holds = (t["lo"] > -margin) & (t["hi"] < margin)
                    contra = (t["lo"] >= margin) | (t["hi"] <= -margin)
            rows.append(
                {
                    "kind": kind,
                    "groups": " vs ".join(groups),
                    "mean": p,
                    "runs": n,
                    "datasets": datasets,
                    "alpha": nominal,
                    "test_level": alpha,
                    "holds": float(np.mean(holds)),
                    "contradicted": float(np.mean(contra)),
                }
            )
    return rows


# -- the fourth wave: a family of null shapes, the robust tests, and sequential designs ---------
#
# Each shape draws per-run values with a given overall mean. The family holds the smooth shapes
# above and the ones the studies' data really have: outlier mixtures (a share of runs far below
# the rest: a run that did not learn), RL-like 10-trial windows with some non-learning runs, and
# samples with many ties and zero variance (10-trial windows near 1).

OUTLIER_AT = 0.6
"""Where an outlier mixture's low runs sit (a population window's mean success)."""
NON_LEARNING_AT = 0.3
"""An RL-like window's non-learning runs' success rate."""

SHAPES = {
    "window10": "one robot's 10-trial window: Binomial(10, p) / 10 (near p = 1: many ties, often zero variance)",
    "pop500": "a population's window: Binomial(500, q) / 500, q ~ Beta(mean p, 50)",
    "gen50": "one generation of 50 robots: Binomial(50, q) / 50, q ~ Beta(mean p, 50)",
    "outlier10": f"pop500, 10 % of runs at q ~ Beta(mean {OUTLIER_AT}, 50), the rest higher (overall mean p)",
    "outlier20": f"pop500, 20 % of runs at q ~ Beta(mean {OUTLIER_AT}, 50), the rest higher (overall mean p)",
    "rl15": f"10-trial windows, 15 % of runs not learning (success {NON_LEARNING_AT}), the rest higher (overall mean p)",
}


def draw_shape(rng: np.random.Generator, shape: str, p: float, size: tuple[int, ...]) -> np.ndarray:
    """Per-run values of one of :data:`SHAPES` with overall mean ``p``."""
    if shape in GROUPS:
        return draw(rng, shape, p, size)
    if shape in ("outlier10", "outlier20"):
        w = 0.1 if shape == "outlier10" else 0.2
        hi = (p - w * OUTLIER_AT) / (1 - w)
        if not 0 < hi < 1:
            raise ValueError(f"{shape} cannot have mean {p}")
        low = rng.random(size) < w
        return np.where(low, draw(rng, "pop500", OUTLIER_AT, size), draw(rng, "pop500", hi, size))
    if shape == "rl15":
        hi = (p - 0.15 * NON_LEARNING_AT) / 0.85
        if not 0 < hi < 1:
            raise ValueError(f"{shape} cannot have mean {p}")
        q = np.where(rng.random(size) < 0.15, NON_LEARNING_AT, hi)
        return rng.binomial(10, q) / 10
    raise ValueError(f"unknown shape {shape!r}")


# (kind, shapes, mean, effect): superiority draws a at mean + effect and b at mean (effect 0:
# the null of no difference; effect = sesoi: the null of the sesoi contradiction); equivalence
# draws a at mean + margin (the null on the margin; effect 0 in a power row: no difference);
# threshold draws one group at mean against the threshold mean - effect (effect 0: the null on
# the threshold). Power rows draw the alternative the check is for.
FAMILY = (
    *(("superiority", (s, s), p, 0.0) for s, p in (("window10", 0.5), ("window10", 0.9), ("window10", 0.97))),
    *(("superiority", (s, s), 0.9, 0.0) for s in ("pop500", "gen50", "outlier10", "outlier20")),
    ("superiority", ("pop500", "pop500"), 0.5, 0.0),
    ("superiority", ("rl15", "rl15"), 0.85, 0.0),
    ("superiority", ("outlier10", "pop500"), 0.9, 0.0),
    ("superiority", ("pop500", "window10"), 0.9, 0.0),
    ("superiority", ("rl15", "pop500"), 0.85, 0.0),
    *(("sesoi", (s, s), 0.88, 0.02) for s in ("pop500", "outlier10", "window10")),
    *(("equivalence", (s, s), 0.85, 0.05) for s in ("gen50", "pop500", "outlier10", "outlier20")),
    ("equivalence", ("pop500", "window10"), 0.85, 0.05),
    *(("threshold", (s,), 0.9, 0.0) for s in ("window10", "pop500", "outlier10", "outlier20")),
    ("threshold", ("rl15",), 0.85, 0.0),
    ("threshold", ("window10",), 0.5, 0.0),
)
POWER = (
    ("superiority", ("pop500", "pop500"), 0.5, 0.4),
    ("superiority", ("pop500", "pop500"), 0.85, 0.05),
    ("superiority", ("outlier10", "outlier10"), 0.85, 0.05),
    ("superiority", ("window10", "window10"), 0.7, 0.2),
    ("sesoi", ("pop500", "pop500"), 0.9, 0.0),
    ("equivalence", ("pop500", "pop500"), 0.85, 0.0),
    ("threshold", ("pop500",), 0.97, 0.07),
    ("threshold", ("outlier10",), 0.95, 0.05),
)
SESOI, MARGIN = 0.02, 0.05


METHODS = {
    "betting": "the claims' tests: betting on the paired differences for two groups, on the values for one "
    "(valid for any distribution on [0, 1], at every look)",
    "permutation": "the studentized permutation test of the Welch statistic for two groups (shifted for a sesoi "
    "or a margin); betting for one",
    "hall": "the third wave's skewness-corrected t tests (Welch's, Student's; Hall's correction) at 0.9 alpha",
}


def decide(method: str, kind: str, a, b, level: float, rng: np.random.Generator, n_plan=None, n_perm=999) -> tuple:
    """(holds, contradicted) per data set for one check kind under ``method`` (:data:`METHODS`)."""
    from memetic_mj.analysis import robust

    sesoi = SESOI if kind == "sesoi" else 0.0
    if method in ("betting", "permutation"):
        if kind == "threshold":
            r = robust.threshold_decisions(a, b, level, n_plan)
        elif method == "betting":
            r = (
                robust.equivalence_decisions(a, b, level, MARGIN, n_plan)
                if kind == "equivalence"
                else robust.superiority_decisions(a, b, level, sesoi, n_plan)
            )
        elif kind == "equivalence":
            r = robust.permutation_equivalence(a, b, rng, level, MARGIN, n_perm)
        else:
            r = robust.permutation_superiority(a, b, rng, level, sesoi, n_perm)
        return r["holds"], r["contradicted"]
    alpha = LEVEL_FACTOR * level
    if kind == "threshold":
        lo, hi = t_bound_arrays(a, 1 - alpha)
        return lo > b, hi <= b
    t = welch_arrays(a, b, 1 - 2 * alpha)
    if kind == "equivalence":
        return (t["lo"] > -MARGIN) & (t["hi"] < MARGIN), (t["lo"] >= MARGIN) | (t["hi"] <= -MARGIN)
    if kind == "sesoi":  # the interval wholly below +sesoi
        return t["lo"] > 0, t["hi"] < SESOI
    return t["p"] < alpha, t["p_reverse"] < alpha


def _draw_pair(rng, kind, shapes, p, effect, size):
    if kind == "threshold":  # runs at mean p against the threshold p - effect
        return draw_shape(rng, shapes[0], p, size), p - effect
    pa = p + (MARGIN if kind == "equivalence" and effect else effect)
    return draw_shape(rng, shapes[0], pa, size), draw_shape(rng, shapes[1], p, size)


def simulate_family(
    rng: np.random.Generator,
    datasets: int,
    looks: tuple[int, ...] = (10,),
    rule: str | None = None,
    alpha: float = 0.05,
    methods=tuple(METHODS),
    scenarios=FAMILY,
    chunk: int = 500,
) -> list[dict]:
    """One row per scenario x method: the share of data sets on which the check holds and on
    which it is contradicted, over every look of ``looks`` (one look: a fixed-size study; several:
    a sequential design under the error-spending ``rule``, each look at its share of alpha,
    a decided check staying decided; the threshold's betting test is valid at every look at
    alpha itself). Under a null row each rate estimates an error that should be <= alpha."""
    from memetic_mj.analysis.robust import look_levels

    levels = look_levels(looks, alpha, rule) if len(looks) > 1 else (alpha,)
    rows = []
    for kind, shapes, p, effect in scenarios:
        for method in methods:
            holds = contra = 0
            for start in range(0, datasets, chunk):
                m = min(chunk, datasets - start)
                a, b = _draw_pair(rng, kind, shapes, p, effect, (m, looks[-1]))
                done_h, done_c = np.zeros(m, bool), np.zeros(m, bool)
                for n, lv in zip(looks, levels, strict=True):
                    open_ = ~(done_h | done_c)
                    if not open_.any():
                        break
                    bb = b if kind == "threshold" else b[open_, :n]
                    level = lv
                    h, c = decide(method, kind, a[open_, :n], bb, level, rng, n_plan=looks[-1])
                    idx = np.flatnonzero(open_)
                    done_h[idx[h]] = True
                    done_c[idx[c & ~h]] = True
                holds += int(done_h.sum())
                contra += int(done_c.sum())
            rows.append(
                {
                    "kind": kind,
                    "shapes": " vs ".join(shapes),
                    "mean": p,
                    "effect": effect,
                    "method": method,
                    "looks": list(looks),
                    "rule": rule,
                    "datasets": datasets,
                    "holds": holds / datasets,
                    "contradicted": contra / datasets,
                }
            )
    return rows
