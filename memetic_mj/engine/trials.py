"""The streaming trials engine (Hougen et al., Sec. 3.1: a *trial* backs the rig from a start
state until it succeeds or fails).

A trial starts the rig at the fixed distance from the goal at sampled goal and hitch angles, and
backs it under a policy until it succeeds (trailer rear within the goal radius), fails (|hitch|
or |goal angle| past 90 deg), hits the step cap, or its simulation diverges. Every control step:
observe -> discretize -> (eligibility) -> policy -> steer -> backend step.

The engine keeps a pool of rig slots busy. Work arrives as :class:`Job` s - a batch of trials
that one client (a learner's runs, a benchmark, a batch of validation trials) has ready. When a
slot's trial ends, its outcome, length and eligibility traces are written to the client's
buffers in that control step; when the last trial of a job ends, the client is told at once and
may hand back its next jobs; the freed slot is reset (``backend.reset(ids, pose)``) with the next
queued trial of any client in the same control step, and is observed with every other rig at
the next one. Nothing waits for anything
but its own trials, so a run never waits for another run. The loop is over control steps only,
never over rigs or runs.

A trial's course depends only on its own policy, start state and trial clock, never on which
slot, pool size or neighbours it had: results do not depend on the pool size.
"""

from __future__ import annotations

import functools
from collections import deque
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from memetic_mj.config import TaskConfig
from memetic_mj.engine.eligibility import RENORM_STEPS, SlotTraces, TraceConfig
from memetic_mj.engine.fused import progress_kernel
from memetic_mj.engine.visits import count_visits
from memetic_mj.rig.geometry import Geometry
from memetic_mj.rig.task import (
    Outcome,
    Pose,
    apply_limits,
    classify,
    observe,
    observed_states,
    start_pose,
    steer_command,
)

_RUNNING = int(Outcome.RUNNING)
_NO_LIMIT = 1 << 62  # Engine._budget: no bound on the fast path's control steps


class Backend(Protocol):
    """What the engine needs of a simulator of N rigs (see :mod:`memetic_mj.rig`)."""

    name: str
    geom: Geometry

    def allocate(self, n: int) -> None: ...

    def reset(self, ids: np.ndarray, pose: Pose) -> None: ...

    def observe(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def step(self, ids: np.ndarray, steer_rad: np.ndarray) -> np.ndarray: ...


@dataclass
class Job:
    """``m`` trials one client has ready: start angles (m,) in rad and either policy ``tables``
    (m, S) of actions 0/1, or ``None`` for a client that acts per step (:meth:`Client.act`).

    Trial ``j`` writes its outcome and length to the client's ``outcome``/``length`` buffers at
    flat index ``dest + j`` and, if the client asks for traces, its final traces to row
    ``trace_row + j`` of the client's ``traces`` buffer. ``run`` is passed to :meth:`Client.act`.
    ``scores`` (m, S), for an encoding that votes (several memes a step): each meme's score,
    which weighs its vote (None: every vote weighs the same, the GA's); or ``votes`` (m, S), each
    meme's signed vote itself (+ for action 1), which then stands instead (a saved policy's).
    Each of ``dest``, ``trace_row`` and ``run`` may instead be an array (m,) of per-trial values
    (a job of trials from several runs). ``build`` is the build each trial's rig has (an index
    into the backend's ``builds``, a fleet of robots of different build; one value or (m,)).
    """

    goal: np.ndarray
    hitch: np.ndarray
    tables: np.ndarray | None
    dest: int | np.ndarray
    trace_row: int | np.ndarray = 0
    run: int | np.ndarray = 0
    build: int | np.ndarray = 0
    scores: np.ndarray | None = None
    votes: np.ndarray | None = None
    started: int = 0  # engine bookkeeping: trials handed to slots so far
    id: int = -1  # engine bookkeeping: index in the engine's job list

    @property
    def size(self) -> int:
        return len(self.goal)


class Client(Protocol):
    """One source of trials. ``outcome``/``length`` are flat int buffers the engine writes into;
    ``traces`` (rows, S) or ``None``; ``trace_config`` which traces to compute (or ``None``);
    ``visits`` (runs * S,) decision counts per (run, state) the engine adds to, or ``None``."""

    outcome: np.ndarray
    length: np.ndarray
    traces: np.ndarray | None
    trace_config: TraceConfig | None
    visits: np.ndarray | None

    def start(self) -> list[Job]: ...

    def done(self, jobs: list[Job]) -> list[Job]: ...

    def act(self, runs: np.ndarray, t: np.ndarray, states: np.ndarray) -> np.ndarray: ...

    # optional: ``poll(progress) -> list[Job]``, called right after every control step's
    # outcomes are recorded (and whenever the pool runs dry), for a client that decides on the
    # state of trials still running, such as the asynchronous schedule's; ``progress()`` gives
    # :meth:`Engine.progress` of this client; with ``poll_every`` = n (an int attribute), only
    # every n-th of those calls is made while trials run (the ones when the pool runs dry always);
    # ``done_queues = False`` (a bool attribute): ``done`` never returns jobs (such a client
    # decides in ``poll``), so the kinematic fast path may tell it of completed jobs a few
    # control steps late, at its next stop


def _part(x, j0: int, k: int) -> np.ndarray:
    """Trials j0 .. j0 + k - 1 of a per-job value: an offset (+ j) or a per-trial array."""
    return x[j0 : j0 + k] if isinstance(x, np.ndarray) else x + np.arange(j0, j0 + k)


@dataclass
class EngineStats:
    control_steps: int = 0
    rig_steps: int = 0  # sum over control steps of the rigs stepped
    trials: int = 0


class Engine:
    """Streams the trials of one or more clients through a pool of ``pool_size`` rig slots.

    ``on_step(t, slots, states, actions)``, if given, sees every decision (``t`` is the engine's
    control step; with one job started at once it is each trial's own step). ``lockstep=True``
    is the reference schedule of a batch engine: queued trials start only when every slot is
    idle, so each batch waits for its slowest rig (same results, for comparisons).
    ``beside=True`` lets a backend that can (``steps_beside``, MuJoCo) run the Python of each
    control step's finished trials (telling their clients, starting the next trials) on a
    helper thread while its physics runs; ``False`` runs them first (same results).
    """

    def __init__(
        self, backend: Backend, task: TaskConfig, pool_size: int, on_step=None, lockstep: bool = False, beside: bool = True
    ):
        if pool_size < 1:
            raise ValueError(f"pool size must be positive, got {pool_size}")
        self.backend, self.task, self.m = backend, task, pool_size
        self.on_step, self.lockstep = on_step, lockstep
        self.beside = beside and getattr(backend, "steps_beside", False)
        self.stats = EngineStats()

    def run(self, clients: list[Client], max_control_steps: int | None = None) -> EngineStats:
        """Run until every client is done (or for ``max_control_steps``, leaving trials unfinished)."""
        self._begin(clients)
        fast = self._fast_path()
        for c, client in enumerate(clients):
            self._enqueue(c, client.start())
        self._fill()
        step = 0
        running = None  # after a fast step that started no trial: the slots still running (ascending)
        while max_control_steps is None or step < max_control_steps:
            self.now = step
            ids = running if running is not None else np.flatnonzero(self.active)
            running = None
            if not ids.size:
                if self._release(force=True) or self._poll(idle=True):
                    continue  # the held jobs' clients had more work
                break
            if fast is not None and self.per_step_jobs:  # a per-step policy started: the general path from now on
                fast.leave()
                fast = None
            if fast is not None:
                step, running = self._fast_step(fast, ids, step, max_control_steps)
            else:
                step = self._general_step(ids, step)
        return self.stats

    def _begin(self, clients: list[Client]) -> None:
        """The run's state: the backend allocated, the slots, the trace stores, the clients' roles."""
        task, m, be = self.task, self.m, self.backend
        be.allocate(m)
        self.mixed = len(getattr(be, "builds", ())) > 1  # a fleet of robots of different build
        # backends may observe the task and step discrete actions in one compiled pass
        self._observe_states = getattr(be, "observe_states", None)
        self._observe = getattr(be, "observe_task", None) or (lambda ids: observe(*be.observe(ids)))
        self._step = getattr(be, "step_actions", None) or (lambda ids, a: be.step(ids, steer_command(a, task)))
        self._start_at = getattr(be, "reset_at_start", None)  # put rigs at the start pose of given angles
        self.clients = clients
        self.queue: deque[Job] = deque()
        self.jobs: list[Job | None] = []
        self.job_remaining = np.zeros(0, dtype=np.int64)
        self.job_client = np.zeros(0, dtype=np.int64)
        self.active = np.zeros(m, dtype=bool)
        self.slot_job = np.zeros(m, dtype=np.int64)
        self.slot_client = np.zeros(m, dtype=np.int64)
        self.slot_dest = np.zeros(m, dtype=np.int64)
        self.slot_trace_row = np.zeros(m, dtype=np.int64)
        self.slot_run = np.zeros(m, dtype=np.int64)
        self.slot_table = np.zeros((m, task.n_states), dtype=np.int8)
        self.k = task.memes_per_step  # memes active at each step
        # each slot's signed meme votes, where the encoding votes (several memes a step); float32:
        # the vote is their sign, and half the memory of a large encoding's rows is 5 % of its speed
        self.slot_vote = np.zeros((m, task.n_states) if self.k > 1 else (1, 1), np.float32)
        self.slot_per_step = np.zeros(m, dtype=bool)
        self.per_step_jobs = False  # has any job without tables started?
        self.t = np.zeros(m, dtype=np.int64)
        self.diverged = np.zeros(m, dtype=bool)
        self.any_diverged = False  # skip the divergence override while no rig has diverged
        self.max_t_seen = 0  # an upper bound of every slot's t: skip the cap check below max_steps
        # one trace store per distinct trace config; client_group[c] = its store, or -1
        configs = list(dict.fromkeys(c.trace_config for c in clients if c.trace_config is not None))
        self.groups = [SlotTraces(m, task.n_states, cfg, self.k) for cfg in configs]
        self.client_group = np.array([configs.index(c.trace_config) if c.trace_config is not None else -1 for c in clients])
        self.one_group = len(configs) == 1 and (self.client_group == 0).all()
        self.counting = [c for c, client in enumerate(clients) if getattr(client, "visits", None) is not None]
        self.polling = [c for c, client in enumerate(clients) if hasattr(client, "poll")]
        self._poll_every = [int(getattr(client, "poll_every", 1)) for client in clients]
        self._poll_calls = [0] * len(clients)
        # finished jobs held back to tell a client of several at once (Client.tell_batch / tell_wait)
        self.held: list[list[int]] = [[] for _ in clients]
        self.held_since = [0] * len(clients)
        self.now = 0
        self._lag = 1  # progress(): a running slot's trial takes at least t + _lag steps

    def _fast_step(self, fast, ids: np.ndarray, step: int, max_control_steps: int | None):
        """One call of the fused step (several control steps where Python has nothing to do in
        between): (the next step, the slots still running if it started no trial, else None)."""
        started = self.stats.trials
        # a kinematic fast step may go on for several control steps, up to the next on which
        # Python has work (fast's doc); each before the last had slots running
        n_run, k, rigs = fast(ids, self._budget(step, max_control_steps))
        step += k - 1
        self.stats.control_steps += k - 1
        self.stats.rig_steps += rigs
        self.max_t_seen = max(self.max_t_seen, step)
        if not n_run:
            return step, None
        self.max_t_seen = max(self.max_t_seen, step + 1)
        step += 1
        self.stats.control_steps += 1
        if self.holding:
            self._release()
        if self.stats.trials == started:  # no slot was filled: the active ones are those still running
            return step, fast.run_ids[:n_run].copy()
        return step, None

    def _general_step(self, ids: np.ndarray, step: int) -> int:
        """One control step of the running slots ``ids`` on the general path; the next step."""
        t = self.t[ids]
        out, states = self._classify(ids, t)
        fin = out != _RUNNING
        if fin.any():
            self._finish(ids[fin], out[fin], t[fin])
        if self.polling:
            self._poll()
        if fin.any():
            self._fill()  # freed slots start their next trial; it is observed next step
            keep = ~fin
            ids, states, t = ids[keep], states[keep], t[keep]
            if not ids.size:
                return step
        actions = self._act(ids, states, t)
        if self.on_step is not None:
            self.on_step(step, ids, states, actions)
        div = self._step(ids, actions)
        if div.any() or self.any_diverged:
            self.diverged[ids] = div
            self.any_diverged = bool(self.diverged.any())
        self.t[ids] = t + 1
        self.max_t_seen = max(self.max_t_seen, step + 1)  # no trial is older than the engine
        step += 1
        self.stats.control_steps += 1
        self.stats.rig_steps += len(ids)
        if self.holding:
            self._release()
        return step

    # -- the compiled fast path (memetic_mj.engine.fused) --------------------------------

    def _fast_path(self):
        """The fused control step for this run, or None where the general path is needed (several
        clients, an ``on_step`` hook, backend observers; one client has at most one trace store).
        Called once the backend is allocated."""
        be, clients = self.backend, self.clients
        if len(clients) != 1 or self.on_step is not None or getattr(be, "observers", None):
            return None
        fused = getattr(be, "fused_state", None)
        kin = fused() if fused is not None else None  # a backend whose step compiles into the pass
        m, s = self.m, self.task.n_states
        client = clients[0]
        traces, c_traces = self._trace_bundle(client)
        counting = bool(self.counting)
        visits = client.visits if counting else np.zeros(1, np.int64)
        out, states = np.empty(m, np.int8), np.empty((m, self.k), np.int64)
        fin_ids, run_ids, done_jobs = np.empty(m, np.int64), np.empty(m, np.int64), np.empty(m, np.int64)
        actions = np.empty(m, np.int8)
        max_steps = int(self.task.max_steps)

        # fused.decide_kernel's bundles: the slots, the trace store, the client's buffers, the outputs
        slots = (self.t, max_steps, self.diverged, self.active, self.slot_table, self.slot_vote, s)
        to_slots = (visits, counting, self.slot_run, self.slot_dest, self.slot_trace_row, self.slot_job)
        to_slots += (client.outcome, client.length, c_traces)
        outs = (fin_ids, done_jobs, run_ids, actions)

        def to_client():
            """The client bundle, with the job counts as they are now (_enqueue grows that array)."""
            return (*to_slots, self.job_remaining)

        after = functools.partial(self._after_fused, done_jobs)
        bundles = (out, states, slots, traces, to_client, outs)
        if kin is not None:
            step = self._kinematic_stepper(kin, client, bundles, after)
        else:
            step = self._generic_stepper(bundles, run_ids, actions, after)
        step.leave, step.run_ids = functools.partial(self._flush, traces), run_ids
        return step

    def _trace_bundle(self, client) -> tuple:
        """fused.decide_kernel's trace-store bundle (the scaled traces, each slot's buffered
        raises, ...) and the client's trace rows; stand-ins where no client keeps traces."""
        if self.groups:
            tr = self.groups[0]
            seq = np.full((self.m, RENORM_STEPS * self.k), -1, np.int16)  # each slot's raises, buffered (fused.decide_kernel)
            traces = (tr.scaled, seq, tr.prev, tr.t0, tr._pow, tr._inv, float(tr.cfg.increment), tr.cfg.mode == "on_entry", True)
            return traces, client.traces
        z = np.zeros(1)
        traces = (
            np.zeros((1, 1)),
            np.zeros((1, RENORM_STEPS), np.int16),
            np.zeros((1, 1), np.int64),
            np.zeros(1, np.int64),
            z,
            z,
            0.0,
        )
        traces += (False, False)
        return traces, np.zeros((1, 1))

    def _after_fused(self, done_jobs: np.ndarray, n_fin: int, n_done: int) -> None:
        """Python's part of a fused step: the clients of completed jobs, polling, refills."""
        if n_done:
            self._completed(np.sort(done_jobs[:n_done]))
        if self.polling:
            self._lag = 0  # the running slots' clocks already count this step
            self._poll()
            self._lag = 1
        if n_fin:
            self._fill()

    def _flush(self, traces: tuple) -> None:
        """Apply the buffered raises, so that SlotTraces holds every running slot's traces."""
        if self.groups:
            from memetic_mj.engine.fused import flush_kernel

            scaled, seq, _, t0, pow_, inv, inc = traces[:7]
            flush_kernel(np.flatnonzero(self.active), self.t, scaled, seq, t0, pow_, inv, inc)

    def _kinematic_stepper(self, kin, client, bundles: tuple, after):
        """The fused step of a backend whose step compiles into the pass (the kinematic model)."""
        from memetic_mj.engine.fused import kinematic_steps_kernel

        out, states, slots, traces, to_client, outs = bundles
        m = self.m
        bufs = (np.empty(m, np.int64), np.empty(m, np.int64))  # the next step's slots, the gathered jobs
        stop_on_done = bool(getattr(client, "done_queues", True))

        def step_kinematic(ids, budget):
            """Up to ``budget`` control steps in one compiled call (kinematic_steps_kernel): the
            steps before its last are ones after which Python would have done nothing (no job
            completed, or only jobs of a client that queues nothing on them; nothing to start
            in freed slots; no poll or release due), so only their poll counts are kept here.
            Returns (slots running after the last step, steps taken, slots stepped)."""
            k, rigs, n_fin, n_done, n_run = kinematic_steps_kernel(
                kin, ids, out, states, slots, traces, to_client(), outs, bufs, budget, bool(self.queue), stop_on_done
            )
            if k > 1:
                for c in self.polling:
                    self._poll_calls[c] += k - 1
                self.now += k - 1
            after(n_fin, n_done)
            return n_run, k, rigs

        return step_kinematic

    def _generic_stepper(self, bundles: tuple, run_ids: np.ndarray, actions: np.ndarray, after):
        """The fused decision of any other backend (MuJoCo): observe, decide in one compiled
        call, then the backend's step (with the finished trials' Python beside its physics)."""
        from memetic_mj.engine.fused import decide_kernel

        out, states, slots, traces, to_client, outs = bundles
        task = self.task
        beside = self.beside  # the finished trials' Python beside the physics of the running ones

        def step_generic(ids):
            if self._observe_states is not None:
                o, st = self._observe_states(ids)
            else:
                hitch, goal, dist = self._observe(ids)
                o, st = classify(hitch, goal, dist, task), observed_states(hitch, goal, dist, task)
            n = len(ids)
            out[:n], states[:n] = o, st.reshape(n, -1)
            n_fin, n_done, n_run = decide_kernel(ids, out, states, slots, traces, to_client(), outs)
            if not n_run:
                after(n_fin, n_done)
                return 0
            run = run_ids[:n_run].copy()
            if beside and (n_fin or n_done or self.polling):
                # after() touches no running rig: the trials that ended are told, new ones start in freed slots
                div = self.backend.step_actions(run, actions[:n_run].copy(), beside=functools.partial(after, n_fin, n_done))
            else:
                after(n_fin, n_done)
                div = self._step(run, actions[:n_run].copy())
            if div.any() or self.any_diverged:
                self.diverged[run] = div
                self.any_diverged = bool(self.diverged.any())
            return n_run

        def step_one(ids, budget):
            n_run = step_generic(ids)
            return n_run, 1, n_run

        return step_one

    def _budget(self, step: int, max_control_steps: int | None) -> int:
        """The control steps from ``step`` the fast path may take before Python must run: up to
        and including the next on which a polling client is due to decide, a held job's wait
        ends (:meth:`_release`), or ``max_control_steps`` is reached."""
        budget = _NO_LIMIT if max_control_steps is None else max_control_steps - step
        for c in self.polling:
            every = self._poll_every[c]
            budget = min(budget, every - self._poll_calls[c] % every)
        for c, held in enumerate(self.held):
            if held:
                budget = min(budget, self.held_since[c] + getattr(self.clients[c], "tell_wait", 0) - step + 1)
        return max(budget, 1)

    # -- queue and slots ------------------------------------------------------------------

    def _enqueue(self, c: int, jobs: list[Job]) -> None:
        n0, n1 = len(self.jobs), len(self.jobs) + len(jobs)
        if n1 > len(self.job_remaining):  # grow by doubling: amortized O(1) per job
            cap = max(2 * len(self.job_remaining), n1, 64)
            self.job_remaining = np.resize(self.job_remaining, cap)
            self.job_client = np.resize(self.job_client, cap)
        for k, job in enumerate(jobs):
            job.started, job.id = 0, n0 + k
            self.jobs.append(job)
            self.job_remaining[job.id] = job.size
            self.job_client[job.id] = c
            if job.size:
                self.queue.append(job)
        empty = [job.id for job in jobs if not job.size]
        if empty:
            self._completed(np.array(empty))

    def _start(self, free: np.ndarray) -> np.ndarray:
        """Put queued trials, first come first served, into slots ``free`` (ascending); returns
        the slots started."""
        at, goal, hitch, builds = 0, [], [], []
        while at < len(free) and self.queue:
            job = self.queue[0]
            j0 = job.started
            k = min(len(free) - at, job.size - j0)
            sl = free[at : at + k]
            at += k
            job.started += k
            if job.started == job.size:
                self.queue.popleft()
            self.slot_job[sl] = job.id
            self.slot_client[sl] = self.job_client[job.id]
            self.slot_dest[sl] = _part(job.dest, j0, k)
            self.slot_trace_row[sl] = _part(job.trace_row, j0, k)
            self.slot_run[sl] = job.run[j0 : j0 + k] if isinstance(job.run, np.ndarray) else job.run
            self.slot_per_step[sl] = job.tables is None
            self.per_step_jobs |= job.tables is None
            if job.tables is not None:
                self.slot_table[sl] = job.tables[j0 : j0 + k]
                if self.k > 1 and job.votes is not None:
                    self.slot_vote[sl] = job.votes[j0 : j0 + k]
                elif self.k > 1:
                    scores = None if job.scores is None else job.scores[j0 : j0 + k]
                    self.slot_vote[sl] = self.task.encoding.vote_weights(job.tables[j0 : j0 + k], scores)
            goal.append(job.goal[j0 : j0 + k])
            hitch.append(job.hitch[j0 : j0 + k])
            if self.mixed:
                builds.append(job.build[j0 : j0 + k] if isinstance(job.build, np.ndarray) else np.full(k, job.build))
        used = free[:at]
        if not at:
            return used
        goal, hitch = (goal[0], hitch[0]) if len(goal) == 1 else (np.concatenate(goal), np.concatenate(hitch))
        if self.mixed:
            self.backend.set_builds(used, np.concatenate(builds))
        if self._start_at is not None:  # the backend's compiled start: the same states as the reset below
            self._start_at(used, goal, hitch)
        else:
            geom = self.backend.geometry_of(used) if self.mixed else self.backend.geom
            self.backend.reset(used, start_pose(goal, hitch, geom, self.task))
        self.active[used] = True
        self.t[used] = 0
        if self.any_diverged:
            self.diverged[used] = False
            self.any_diverged = bool(self.diverged.any())
        for g, tr in enumerate(self.groups):
            tr.start(used[self._in_group(used, g)])
        self.stats.trials += at
        return used

    def _poll(self, idle: bool = False) -> bool:
        """Let every polling client queue what it has decided; returns whether any queued work.
        ``idle``: no slot is running, so a client that decides only every few steps must decide
        now (the progress callable's ``idle`` attribute says so)."""
        queued = False
        for c in self.polling:
            self._poll_calls[c] += 1
            if not idle and self._poll_calls[c] % self._poll_every[c]:
                continue  # trials are running: this client decides at its next pass
            progress = functools.partial(self.progress, c)
            progress.idle = idle
            jobs = self.clients[c].poll(progress)
            if jobs:
                self._enqueue(c, jobs)
                queued = True
        if queued:
            self._fill()
        return queued

    def progress(self, c: int) -> tuple[np.ndarray, np.ndarray]:
        """(dest, steps) of client ``c``'s trials now in slots: each one's flat buffer index and
        a lower bound on its final length. Called from ``poll``, right after a control step's
        outcomes, every such trial has been seen running after ``t`` steps, so it takes at
        least ``t + 1`` (on the fast path its clock already reads ``t + 1`` then); a queued trial
        (not in a slot) is not listed and may take as few as 0."""
        if len(self.clients) == 1:  # every running slot is this client's: one compiled pass
            dest, lower = np.empty(self.m, np.int64), np.empty(self.m, np.int64)
            n = progress_kernel(self.active, self.slot_dest, self.t, self._lag, dest, lower)
            return dest[:n], lower[:n]
        ids = np.flatnonzero(self.active)
        ids = ids[self.slot_client[ids] == c]
        return self.slot_dest[ids], self.t[ids] + self._lag

    def _in_group(self, ids: np.ndarray, g: int) -> np.ndarray | slice:
        """Selector of the slots ``ids`` whose client computes traces in store ``g``."""
        return slice(None) if self.one_group else self.client_group[self.slot_client[ids]] == g

    # -- one control step ---------------------------------------------------------------

    def _classify(self, ids: np.ndarray, t: np.ndarray):
        """(outcome codes, states) of slots ``ids``, ``t`` steps into their trials."""
        task = self.task
        if self._observe_states is not None:
            out, states = self._observe_states(ids)
        else:
            hitch, goal, dist = self._observe(ids)
            out, states = classify(hitch, goal, dist, task), observed_states(hitch, goal, dist, task)
        out = apply_limits(
            out,
            task,
            t=t if self.max_t_seen >= task.max_steps else None,
            diverged=self.diverged[ids] if self.any_diverged else None,
        )
        return out, states

    def _fill(self) -> None:
        """Start queued trials in every free slot (in lockstep: only once all are free)."""
        if not self.queue:
            return
        free = np.flatnonzero(~self.active)
        if self.lockstep and len(free) < self.m:
            return
        if free.size:
            self._start(free)  # fills free slots in order until they or the queue run out

    def _finish(self, ids: np.ndarray, out: np.ndarray, t: np.ndarray) -> None:
        """Record the trials of slots ``ids`` that ended after ``t`` steps with outcomes ``out``,
        free the slots, and tell clients of their finished jobs."""
        self.active[ids] = False
        cl = self.slot_client[ids]
        for c in np.unique(cl) if len(self.clients) > 1 else (0,):
            sel = cl == c if len(self.clients) > 1 else slice(None)
            client, sid = self.clients[c], ids[sel]
            dest = self.slot_dest[sid]
            client.outcome[dest] = out[sel]
            client.length[dest] = t[sel]
            g = self.client_group[c]
            if g >= 0:
                client.traces[self.slot_trace_row[sid]] = self.groups[g].final(sid, t[sel])
        sj = self.slot_job[ids]
        lo = sj.min()
        per_job = np.bincount(sj - lo)  # job ids in flight span a short range: no sort needed
        jobs = np.flatnonzero(per_job)
        self.job_remaining[jobs + lo] -= per_job[jobs]
        jobs += lo
        self._completed(jobs[self.job_remaining[jobs] == 0])

    def _completed(self, jobs: np.ndarray) -> None:
        """Tell each client of its finished ``jobs`` (ascending ids) and queue what it has next;
        a client with ``tell_batch`` > 1 is told once that many have finished, or ``tell_wait``
        control steps after the first of them (or when nothing else is left to run)."""
        if not jobs.size:
            return
        owners = self.job_client[jobs]
        for c in (owners[0],) if len(self.clients) == 1 else np.unique(owners):
            mine = jobs if len(self.clients) == 1 else jobs[owners == c]
            c = int(c)
            if getattr(self.clients[c], "tell_batch", 1) <= 1:
                self._tell(c, mine.tolist())
                continue
            if not self.held[c]:
                self.held_since[c] = self.now
            self.held[c] += mine.tolist()
            if len(self.held[c]) >= self.clients[c].tell_batch:
                self._tell(c, self._take(c))

    @property
    def holding(self) -> bool:
        return any(self.held)

    def _take(self, c: int) -> list[int]:
        jobs, self.held[c] = sorted(self.held[c]), []
        return jobs

    def _release(self, force: bool = False) -> bool:
        """Tell the clients whose held jobs have waited long enough (all, with ``force``);
        returns whether any was told."""
        told = False
        for c, held in enumerate(self.held):
            if held and (force or self.now - self.held_since[c] >= getattr(self.clients[c], "tell_wait", 0)):
                self._tell(c, self._take(c))
                told = True
        if told:
            self._fill()
        return told

    def _tell(self, c: int, jobs: list[int]) -> None:
        finished = [self.jobs[j] for j in jobs]
        for j in jobs:
            self.jobs[j] = None
        self._enqueue(c, self.clients[c].done(finished))

    def _act(self, ids: np.ndarray, states: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Actions of slots ``ids`` at their steps ``t``: table lookups, or the client's per-step policy."""
        for g, tr in enumerate(self.groups):
            sel = self._in_group(ids, g)
            tr.visit(ids[sel], t[sel], states[sel])
        s = self.task.n_states
        row = ids if states.ndim == 1 else ids[:, None]
        for c in self.counting:
            sel = slice(None) if len(self.clients) == 1 else self.slot_client[ids] == c
            count_visits(self.clients[c].visits, (self.slot_run[row[sel]] * s + states[sel]).ravel())
        if states.ndim == 1:
            actions = self.slot_table.reshape(-1)[ids * s + states]  # flat: 2x faster than [ids, states]
        else:  # a vote of the active memes; a tie goes to the first tiling's meme
            vote = np.zeros(len(ids))
            for q in range(states.shape[1]):  # in tiling order, as the fused step adds them
                vote += self.slot_vote[ids, states[:, q]]
            first = self.slot_table[ids, states[:, 0]]
            actions = np.where(vote > 0, 1, np.where(vote < 0, 0, first)).astype(np.int8)
        if self.per_step_jobs:
            per_step = self.slot_per_step[ids]
            cl = self.slot_client[ids]
            for c in np.unique(cl[per_step]):
                sel = per_step & (cl == c)
                actions[sel] = self.clients[c].act(self.slot_run[ids[sel]], t[sel], states[sel])
        return actions


@dataclass
class TrialResult:
    """Per-rig outcome of one trial each."""

    outcome: np.ndarray  # (N,) int8, an Outcome code
    length: np.ndarray  # (N,) int32, control steps taken
    traces: np.ndarray | None  # (N, S) final eligibility traces, or None if not requested

    @property
    def success(self) -> np.ndarray:
        return self.outcome == Outcome.SUCCESS


class _Batch:
    """A client with one job of N trials, for :func:`run_trials`."""

    def __init__(self, tables, goal, hitch, n_states, trace, builds=None, votes=None):
        n = len(tables)
        build = 0 if builds is None else np.asarray(builds, np.int64)
        goal, hitch = np.asarray(goal, float), np.asarray(hitch, float)
        self.job = Job(goal, hitch, np.asarray(tables, np.int8), dest=0, build=build, votes=votes)
        self.outcome = np.zeros(n, dtype=np.int8)
        self.length = np.zeros(n, dtype=np.int32)
        self.trace_config = trace
        self.traces = np.zeros((n, n_states)) if trace is not None else None

    def start(self):
        return [self.job]

    def done(self, jobs):
        return []


def run_trials(
    backend: Backend,
    tables: np.ndarray,
    start_goal: np.ndarray,
    start_hitch: np.ndarray,
    task: TaskConfig,
    trace: TraceConfig | None = None,
    on_step=None,
    pool_size: int | None = None,
    builds: np.ndarray | None = None,
    votes: np.ndarray | None = None,
) -> TrialResult:
    """Run one trial for each of N rigs with policy ``tables`` (N, S) of actions 0/1.

    ``start_goal``/``start_hitch`` (N,) are start angles (rad), usually from
    :func:`memetic_mj.rig.task.sample_start`. With ``trace``, the final saturating eligibility
    traces (Eq. 1-2) are returned. ``on_step(t, ids, state, action)``, if given, sees every
    decision; with the default pool (N slots) trial i runs in slot i from step 0. ``builds``
    (N,): each trial's build, an index into the backend's ``builds`` (a mixed fleet).
    ``votes`` (N, S): each meme's signed vote, under an encoding that votes (default: equal
    votes for each table's actions).
    """
    tables = np.asarray(tables)
    n, n_states = tables.shape
    if n_states != task.n_states:
        raise ValueError(f"tables have {n_states} states, the task has {task.n_states}")
    batch = _Batch(tables, start_goal, start_hitch, n_states, trace, builds, votes)
    Engine(backend, task, pool_size or max(n, 1), on_step=on_step).run([batch])
    return TrialResult(batch.outcome, batch.length, batch.traces)
