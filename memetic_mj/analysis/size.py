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
