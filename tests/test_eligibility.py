"""Eq. 1-3 on hand-worked cases, and the lockstep trace store against the plain recursion."""

import dataclasses

import numpy as np
from numpy.testing import assert_allclose

from memetic_mj.engine.eligibility import RENORM_STEPS, SlotTraces, TraceConfig, apply_feedback, trace_reference


def test_hand_worked_sequence():
    cfg = TraceConfig(increment=0.1, decay=0.5)
    # step 0: e3 = 0.1 ; step 1: e3 = 0.05 + 0.1 = 0.15 ; step 2: e3 = 0.075, e5 = 0.1 ;
    # step 3: e3 = 0.0375 + 0.1 = 0.1375, e5 = 0.05
    e = trace_reference([3, 3, 5, 3], 8, cfg)
    expect = np.zeros(8)
    expect[3], expect[5] = 0.1375, 0.05
    assert_allclose(e, expect)


def test_saturation_at_one():
    cfg = TraceConfig(increment=0.6, decay=1.0)
    assert_allclose(trace_reference([1, 1, 1], 2, cfg), [0.0, 1.0])


def test_on_entry_mode_only_counts_entries():
    cfg = TraceConfig(increment=0.1, decay=0.5, mode="on_entry")
    # entries at steps 0 and 2 only: e3 = 0.1 -> 0.05 -> 0.025 + 0.1 ... then a decay
    e = trace_reference([3, 3, 5, 3], 8, cfg)
    assert_allclose(e[3], 0.1 * 0.5**3 + 0.1)
    assert_allclose(e[5], 0.05)


def test_default_decay_half_life_is_72_steps():
    assert abs(TraceConfig().decay ** 72 - 0.5) < 1e-4


def _staggered(seqs, starts, cfg, n_states):
    """Run SlotTraces over sequences of different lengths, slot i starting its trial at global
    step starts[i] (others mid-trial), as the streaming engine does."""
    n = len(seqs)
    st = SlotTraces(n, n_states, cfg)
    out = np.zeros((n, n_states))
    lengths = np.array([len(s) for s in seqs])
    ends = np.asarray(starts) + lengths
    for g in range(ends.max() + 1):
        st.start(np.flatnonzero(starts == g))
        done = np.flatnonzero(ends == g)
        if done.size:
            out[done] = st.final(done, lengths[done])
        ids = np.flatnonzero((starts <= g) & (g < ends))
        if ids.size:
            t = g - starts[ids]
            st.visit(ids, t, np.array([seqs[i][k] for i, k in zip(ids, t, strict=True)]))
    return out


def test_slot_traces_match_reference_including_renormalisation(rng):
    for mode in ("every_step", "on_entry"):
        cfg = dataclasses.replace(TraceConfig(), mode=mode)
        seqs = [list(rng.integers(0, 6, size=int(k))) for k in (1, 5, 80, RENORM_STEPS + 3, 3 * RENORM_STEPS + 17)]
        seqs[2] = [2] * 80  # a long stay: saturates
        for starts in ([0, 0, 0, 0, 0], [7, 0, 300, 41, 3]):
            got = _staggered(seqs, np.array(starts), cfg, 6)
            for i, s in enumerate(seqs):
                assert_allclose(got[i], trace_reference(s, 6, cfg), rtol=1e-9, atol=1e-15)


def test_a_slot_restarting_forgets_its_last_trial():
    cfg = TraceConfig(increment=0.1, decay=0.5)
    st = SlotTraces(2, 4, cfg)
    st.start(np.array([0, 1]))
    for t in range(3):
        st.visit(np.array([0, 1]), np.array([t, t]), np.array([1, 2]))
    st.start(np.array([0]))  # slot 0 begins a new trial; slot 1 goes on
    st.visit(np.array([0, 1]), np.array([0, 3]), np.array([3, 2]))
    assert_allclose(st.final(np.array([0]), np.array([1])), [[0, 0, 0, 0.1]])
    assert_allclose(st.final(np.array([1]), np.array([4])), [trace_reference([2, 2, 2, 2], 4, cfg)])


def test_score_update_and_flip():
    scores = np.array([[0.05, 0.5, 0.95, 0.0]])
    tables = np.array([[0, 1, 1, 0]], dtype=np.int8)
    traces = np.array([[0.1, 0.2, 0.2, 0.0]])
    s, t = apply_feedback(scores, tables, traces, np.array([-1.0]))
    assert_allclose(s, [[0.05, 0.3, 0.75, 0.0]])
    assert t.tolist() == [[1, 1, 1, 0]]  # only the first score went negative: its action flips
    s, t = apply_feedback(scores, tables, traces, np.array([1.0]))
    assert_allclose(s, [[0.15, 0.7, 1.0, 0.0]])  # clipped at 1
    assert t.tolist() == tables.tolist()
    assert scores.tolist() == [[0.05, 0.5, 0.95, 0.0]]  # inputs untouched


def test_on_entry_a_slot_that_stays_does_not_hold_back_the_slots_after_it():
    """On-entry traces: slot 0 stays in one cell while slot 1 (after it in the same call) moves;
    slot 1's traces are its own sequence's, as if it were alone."""
    cfg = TraceConfig(increment=0.1, decay=0.5, mode="on_entry")
    st = SlotTraces(3, 4, cfg)
    st.start(np.array([0, 1, 2]))
    seqs = [[1, 1, 1], [2, 3, 0], [3, 3, 2]]
    for t in range(3):
        st.visit(np.array([0, 1, 2]), np.array([t] * 3), np.array([s[t] for s in seqs]))
    got = st.final(np.array([0, 1, 2]), np.array([3, 3, 3]))
    for i, s in enumerate(seqs):
        assert_allclose(got[i], trace_reference(s, 4, cfg), atol=1e-15)
    assert_allclose(got[1], [0.1, 0, 0.025, 0.05], atol=1e-15)
