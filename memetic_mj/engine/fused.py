"""The engine's control step in one compiled pass (the fast path of :class:`~memetic_mj.engine.trials.Engine`).

Every control step the engine classifies each rig in a slot, records the trials that ended
(outcome, length, final eligibility traces, its job's count of trials left), and for the rest
decays and raises their traces, counts their visits, looks up their actions and advances their
clocks. :func:`decide_kernel` does all of that for the slots of one client, with exactly the
arithmetic of the engine's general path (:class:`~memetic_mj.engine.eligibility.SlotTraces`,
:func:`~memetic_mj.engine.visits.count_visits`, :func:`~memetic_mj.rig.task.apply_limits`), so
results are bit-identical; Python is left with the finished jobs and the slots to refill.
It serves any backend that has classified its rigs; :func:`kinematic_steps_kernel` adds
the kinematic backend's observation before it and its exact step after it, so a kinematic
control step (or several in a row, while the engine's Python has nothing to do) is one call.

The fast path applies while the engine has one client whose trials all run tables (no
per-step policy), at most one trace store, no ``on_step`` hook and no backend observers; the
engine falls back to its general path otherwise.

The slot arrays (``t``, ``active``, ``slot_*``) are indexed by slot id; ``c_*`` are the client's
buffers; ``tr`` is a trace store's arrays (scaled traces, previous state, renormalization
clock, the powers of delta and their inverses; see SlotTraces), ``inc``/``on_entry``/``traces_on``
its settings.
"""

from __future__ import annotations

from memetic_mj.engine.eligibility import RENORM_STEPS
from memetic_mj.jit import compiled
from memetic_mj.rig.kinematic import observe_state_one, step_one
from memetic_mj.rig.task import Outcome

_RUNNING = int(Outcome.RUNNING)
_CAPPED = int(Outcome.CAPPED)
_DIVERGED = int(Outcome.DIVERGED)


def replay(scaled, seq, i, n, pow_, inv, inc):  # pragma: no cover - compiled
    """Apply slot ``i``'s first ``n`` steps of buffered visits of its renormalization epoch
    (``seq[i, k * K + q]``: the meme of tiling q raised at step k of the epoch, or -1 for none;
    ``K = seq.shape[1] // RENORM_STEPS`` memes a step) to its stored traces, in order: exactly
    :meth:`SlotTraces.visit`'s raises."""
    kk = seq.shape[1] // RENORM_STEPS
    for k in range(n):
        for q in range(kk):
            s = seq[i, k * kk + q]
            if s >= 0:
                true = scaled[i, s] * pow_[k + 1]
                scaled[i, s] = min(true + inc, 1.0) * inv[k + 1]


replay = compiled(replay, inline=True)


def flush_kernel(ids, t, scaled, seq, t0, pow_, inv, inc):  # pragma: no cover - compiled
    """Apply the buffered visits of slots ``ids`` (on ``t`` steps of their trials) to their
    stored traces, for :class:`SlotTraces` to go on from (the engine leaving the fast path)."""
    for j in range(ids.shape[0]):
        i = ids[j]
        replay(scaled, seq, i, t[i] - t0[i], pow_, inv, inc)


flush_kernel = compiled(flush_kernel)


def decide_kernel(ids, out, states, slots, tr, client, outs):  # pragma: no cover - compiled
    """Slots ``ids`` whose rigs classify as ``out`` with memes ``states`` (n, K): each trial that
    has ended is recorded and its slot freed; each other one's traces are decayed and raised, its visit
    counted, its action looked up and its clock advanced. Returns (trials ended, jobs completed,
    slots still running), with those slots in ``fin_ids``/``run_ids``, the completed jobs in
    ``done_jobs`` (in slot order) and the running slots' actions in ``actions``.

    A raise is not applied to the slot's stored traces at once but buffered in ``seq`` (slot,
    step of the renormalization epoch), and applied in order when the epoch or the trial ends
    (:func:`replay`): the same operations on the same numbers, but a step writes one small
    entry rather than a random one of a large table.

    With one meme a step (K = 1) the action is the table's; with several, the sign of the sum
    of their votes ``slot_vote[i, meme]``, a tie going to the first tiling's meme's action.

    One loop with the decisions written out: a per-slot function of these many arrays, even
    inlined, costs numba about 20x as much per slot.

    The arrays come in bundles, one per concern (tuples, which numba passes as they are):
    ``slots`` (t, max_steps, diverged, active, slot_table, slot_vote, n_states): the engine's
    slot arrays; ``tr`` (scaled, seq, prev, t0, pow_, inv, inc, on_entry, traces_on): a trace
    store's; ``client`` (visits, counting, slot_run, slot_dest, slot_trace_row, slot_job,
    c_outcome, c_length, c_traces, job_remaining): where the client's results go; ``outs``
    (fin_ids, done_jobs, run_ids, actions): what the step returns."""
    t, max_steps, diverged, active, slot_table, slot_vote, n_states = slots
    scaled, seq, prev, t0, pow_, inv, inc, on_entry, traces_on = tr
    visits, counting, slot_run, slot_dest, slot_trace_row, slot_job, c_outcome, c_length, c_traces, job_remaining = client
    fin_ids, done_jobs, run_ids, actions = outs
    kk = states.shape[1]
    n_fin = 0
    n_done = 0
    n_run = 0
    for j in range(ids.shape[0]):
        i = ids[j]
        o = out[j]
        if diverged[i]:
            o = _DIVERGED
        elif o == _RUNNING and t[i] >= max_steps:
            o = _CAPPED
        if o != _RUNNING:  # the trial ended: record it and free the slot
            d = slot_dest[i]
            c_outcome[d] = o
            c_length[d] = t[i]
            if traces_on:
                replay(scaled, seq, i, t[i] - t0[i], pow_, inv, inc)
                row = slot_trace_row[i]
                f = pow_[t[i] - t0[i]]  # SlotTraces.final: delta**(t - 1 - t0)
                for c in range(n_states):
                    c_traces[row, c] = scaled[i, c] * f
            active[i] = False
            job = slot_job[i]
            job_remaining[job] -= 1
            if job_remaining[job] == 0:
                done_jobs[n_done] = job
                n_done += 1
            fin_ids[n_fin] = i
            n_fin += 1
            continue
        if traces_on:  # SlotTraces.visit, its raises buffered until the epoch ends or the trial does
            k = t[i] - t0[i]
            if k >= RENORM_STEPS:
                replay(scaled, seq, i, k, pow_, inv, inc)
                for c in range(n_states):
                    scaled[i, c] *= pow_[k + 1]
                t0[i] = t[i]
                k = 0
            for q in range(kk):
                s = states[j, q]
                entry = s
                if on_entry:
                    if s == prev[i, q]:
                        entry = -1
                    prev[i, q] = s
                seq[i, k * kk + q] = entry
        if counting:
            for q in range(kk):
                visits[slot_run[i] * n_states + states[j, q]] += 1
        t[i] += 1
        if kk == 1:
            actions[n_run] = slot_table[i, states[j, 0]]
        else:  # a vote of the active memes; a tie goes to the first tiling's meme
            v = 0.0
            for q in range(kk):
                v += slot_vote[i, states[j, q]]
            actions[n_run] = 1 if v > 0.0 else (0 if v < 0.0 else slot_table[i, states[j, 0]])
        run_ids[n_run] = i
        n_run += 1
    return n_fin, n_done, n_run


decide_kernel = compiled(decide_kernel)


def progress_kernel(active, slot_dest, t, lag, dest, lower):  # pragma: no cover - compiled
    """:meth:`~memetic_mj.engine.trials.Engine.progress` of a lone client: each running slot's
    flat buffer index and ``t + lag``, in slot order, into ``dest``/``lower``; returns how many."""
    n = 0
    for i in range(active.shape[0]):
        if active[i]:
            dest[n] = slot_dest[i]
            lower[n] = t[i] + lag
            n += 1
    return n


progress_kernel = compiled(progress_kernel)


def kinematic_steps_kernel(  # pragma: no cover - compiled
    rig, ids, out, states, slots, tr, client, outs, bufs, budget, queued, stop_on_done
):  # fmt: skip
    """Up to ``budget`` kinematic control steps, each on the slots the one before left running:
    the kinematic backend's observation of the slots (into ``out``/``states``),
    :func:`decide_kernel`, and the backend's exact step of the slots still running. It goes on
    for as long as the engine's Python would have nothing to do after a step: it stops after
    the ``budget``-th step and after any step that completed a job, left no slot running, or
    freed a slot while trials are ``queued``. Without ``stop_on_done`` (a client whose
    :meth:`~memetic_mj.engine.trials.Client.done` never queues work), a completed job does not
    stop it: the jobs completed on all its steps are gathered (in ``done_buf``, then
    ``done_jobs``), and the engine tells them at the stop. The engine then does the last step's
    Python. Returns (steps taken, slots stepped over all of them, and the last step's trials
    ended, jobs completed (on every step, without ``stop_on_done``) and slots still running, as
    :func:`decide_kernel` returns them).

    ``rig`` is the backend's :meth:`~memetic_mj.rig.kinematic.KinematicBackend.fused_state` (st,
    hitch_offset, back, slot_build, limits, enc, kconst); ``slots``, ``tr``, ``client`` and
    ``outs`` are :func:`decide_kernel`'s bundles; ``bufs`` (ids_buf, done_buf) its scratch."""
    st, hitch_offset, back, slot_build, limits, enc, kconst = rig
    ids_buf, done_buf = bufs
    run_ids, actions, done_jobs = outs[2], outs[3], outs[1]
    cur = ids
    rigs = 0
    k = 0
    n_gathered = 0
    while True:
        k += 1
        for j in range(cur.shape[0]):
            i = cur[j]
            b = slot_build[i]
            out[j] = observe_state_one(st, i, hitch_offset[b], back[b], limits, enc, states, j)
        n_fin, n_done, n_run = decide_kernel(cur, out, states, slots, tr, client, outs)
        for j in range(n_run):
            i = run_ids[j]
            step_one(st, i, kconst[slot_build[i], actions[j]])
        rigs += n_run
        if not stop_on_done:  # gather this step's completed jobs: each completes once, so at most one per slot
            for j in range(n_done):
                done_buf[n_gathered + j] = done_jobs[j]
            n_gathered += n_done
        if k >= budget or (n_done and stop_on_done) or not n_run or (n_fin and queued):
            if not stop_on_done:
                for j in range(n_gathered):
                    done_jobs[j] = done_buf[j]
                n_done = n_gathered
            return k, rigs, n_fin, n_done, n_run
        for j in range(n_run):  # the next step's slots: the ones still running, ascending
            ids_buf[j] = run_ids[j]
        cur = ids_buf[:n_run]


kinematic_steps_kernel = compiled(kinematic_steps_kernel)
