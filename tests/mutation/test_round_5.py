"""Round 5: tests against survivors of the mutation run resumed in the fifth wave's fourth session
(see test_round_1.py's doc: a file here is added, then never edited).

Checks on their boundary: runs that all sit exactly on a threshold or on an equivalence margin
(every value exactly representable, no variance, so the interval is the point itself). The claim
is false there ("mean > t" with mean t; |A - B| < margin with |A - B| the margin), and the whole
interval says so: the verdict is "contradicted", on both sides of an equivalence margin."""

import dataclasses

import numpy as np
import pytest

from memetic_mj.analysis import claims as claims_mod
from memetic_mj.learners import Config


@pytest.mark.parametrize("t", [0.5, 0.75])
def test_runs_exactly_at_a_threshold_contradict_mean_above_it(t):
    from test_claims import PAPER, STUDY, world

    e = world(Config().validate(), dict(PAPER, rl=lambda x: np.full(x.shape, t)))["rl"]
    check = dataclasses.replace(STUDY.claims[0].checks[0], threshold=t)
    v = claims_mod.value(e, check.axis, 500, check.window)
    assert v.min() == v.max() == t
    c = claims_mod._threshold(e, v, check, "trial 500", "RL", STUDY.power, "window")
    assert (c["lower_bound"], c["upper_bound"]) == (t, t)
    assert c["verdict"] == claims_mod.CONTRADICTED
    assert c["first_window_reaching_threshold"] == check.window  # reaching is >=: every window reaches it
    above = claims_mod._threshold(e, v, dataclasses.replace(check, threshold=t - 0.125), "trial 500", "RL", STUDY.power, "window")
    assert above["verdict"] == claims_mod.HOLDS


@pytest.mark.parametrize(("a", "b"), [(0.75, 0.5), (0.25, 0.5)], ids=["at +margin", "at -margin"])
def test_a_difference_exactly_on_the_equivalence_margin_contradicts_equivalence(a, b):
    c = claims_mod._equivalence(np.full(10, a), np.full(10, b), "A - B", "here", 0.25, 0.05, 0.8)
    assert c["ci"] == [a - b, a - b]
    assert c["verdict"] == claims_mod.CONTRADICTED
    inside = claims_mod._equivalence(np.full(10, a), np.full(10, b), "A - B", "here", 0.375, 0.05, 0.8)
    assert inside["verdict"] == claims_mod.HOLDS
