"""The asynchronous schedule (Hougen et al., Sec. 4): each robot learns as its own trials end.

Every run is a fleet of P robots on one fleet clock (:mod:`memetic_mj.analysis.fleet`). A robot
starts at time 0 and runs its evaluations (k trials back to back; memetic learning: k = 1) one
after another with no waiting. When an evaluation ends at time T the learner is told at once
(``tell_robots``) and asked for that robot's next one (``ask_robots``), and may use the state
of every robot as it stands at T.

*Event order.* A run's events are handled in order of (T, robot index): simultaneous ends go
in robot-index order, and the run's random stream is drawn in that order. The trials
themselves are streamed through the engine, many at once; an event is handled only when no
other robot of its run can still end before it, i.e. when every other robot of the run has
provably reached a later (time, index): a robot in the middle of an evaluation that started at
S and whose trials have taken at least d steps so far (:meth:`Engine.progress`) cannot end
before S + d. So the order, and the results, do not depend on the pool size, chunks, executor
or threads, only on the seed.

One event per run is handled per pass, vectorized over runs; every control step gets passes
until no run has an event that may go.
"""

from __future__ import annotations

import numpy as np

from memetic_mj.engine.trials import Job
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.jit import compiled
from memetic_mj.learners.base import Ask, EventClock, Told, next_event
from memetic_mj.rig.task import Outcome
from memetic_mj.rng import RunRngs

_NEVER = np.iinfo(np.int64).max
POLL_EVERY = 32
"""Control steps between the passes that handle events while trials run, on the kinematic
backend (:meth:`AsyncClient.poll`): a freed slot there costs nothing while it waits, a pass
about as much as tens of control steps of a short run (docs: Performance). On MuJoCo, where the
physics outweighs a pass, events are handled every control step, so that no rig idles."""
_RUNNING_CODE = int(Outcome.RUNNING)
EVENTS_PER_DRAW = 32
"""Events' worth of uniforms drawn ahead per run for a compiled event handler (the draws left
over are given back to the run's stream, :meth:`AsyncClient._give_back`)."""


class AsyncClient:
    """Runs ``rngs`` (one stream per run) of ``spec``'s learner on the asynchronous schedule, as
    a client of the engine; results land in the layout of the generational driver,
    ``(runs, steps, population, k)``, where step s is each robot's own s-th evaluation."""

    def __init__(self, spec: ExperimentSpec, rngs: RunRngs, progress=None, first: int = 0):
        from memetic_mj.experiments.warm import warm_start

        self.spec, self.cfg, self.algo, self.rngs = spec, spec.config, spec.algo, rngs
        self.progress, self.first = progress, first
        r, self.steps = len(rngs), spec.steps
        self.p, self.k = spec.population, spec.trials_per_step
        self.state = self.algo.init(self.cfg, rngs, self.steps)
        warm_start(spec, self.state, first, r)
        n = r * self.steps * self.p * self.k
        self.outcome = np.full(n, int(Outcome.RUNNING), dtype=np.int8)  # RUNNING until the engine writes it
        self.length = np.zeros(n, dtype=np.uint16)
        self.trace_config = self.algo.trace_config(self.cfg)
        rows = r * self.p * self.k  # one evaluation in flight per robot
        self.traces = np.zeros((rows, self.cfg.task.n_states)) if self.trace_config is not None else None
        self.visits = np.zeros(r * self.cfg.task.n_states, dtype=np.int64)
        self.step = np.zeros((r, self.p), dtype=np.int64)  # evaluations each robot has completed
        self.began = np.zeros((r, self.p), dtype=np.int64)  # fleet step its current evaluation began
        self.done_runs = np.zeros(r, dtype=bool)
        self._n_done = 0  # runs in done_runs
        self._identical = self.cfg.task.fleet.identical  # every robot of one build (read on every pass)
        self._over = np.empty(r, np.int64)  # _finish_runs: the runs whose robots all had their last evaluation
        self._robot = np.arange(self.p)
        # the engine polls every POLL_EVERY-th control step on the kinematic backend (poll())
        self.poll_every = POLL_EVERY if spec.backend == "kinematic" else 1
        self._lasts = 0  # robots told of their last evaluation (_poll_compiled)
        fast = self.algo.compiled_events(self.cfg)
        self._handle = None if fast is None else fast[1]
        if fast is not None:  # the learner's compiled event handler, on pre-drawn uniforms
            b = fast[0] * EVENTS_PER_DRAW
            self.clock = EventClock(
                key=np.empty((r, self.p), np.int64), pending=np.empty((r, self.p), bool),
                outcome=self.outcome, length=self.length, step=self.step, began=self.began,
                steps=self.steps, k=self.k, u=np.zeros((r, b)), pos=np.zeros(r, np.int64),
                fill=np.zeros(r, np.int64), starved=np.zeros(r, bool),
                out_run=np.empty(r * self.p, np.int64), out_robot=np.empty(r * self.p, np.int64),
                out_goal=np.empty((r * self.p, self.k)), out_hitch=np.empty((r * self.p, self.k)),
                out_tables=np.empty((r * self.p, self.cfg.task.n_states), np.int8), n_out=np.zeros(1, np.int64),
                traces=self.traces if self.traces is not None else np.zeros((0, 0)),
            )  # fmt: skip

    # -- where a robot's trials live ----------------------------------------------------------

    def _dest(self, runs: np.ndarray, robots: np.ndarray, step: np.ndarray) -> np.ndarray:
        """(n, k) flat buffer indices of each robot's evaluation ``step``."""
        base = ((runs * self.steps + step) * self.p + robots) * self.k
        return base[:, None] + np.arange(self.k)

    def _jobs(self, runs: np.ndarray, robots: np.ndarray, ask) -> list[Job]:
        """One engine job holding the next evaluation of each (run, robot) pair."""
        n, k = len(runs), self.k
        dest, rows, run = np.empty(n * k, np.int64), np.empty(n * k, np.int64), np.empty(n * k, np.int64)
        _job_index_kernel(runs, robots, self.step, self.steps, self.p, k, dest, rows, run)
        tables = None if ask.tables is None else ask.tables.reshape(n * k, -1)
        scores = None
        if tables is not None and self.cfg.task.memes_per_step > 1:  # the encoding votes, weighed by the scores
            scores = self.algo.vote_scores(self.state, runs, robots)
            scores = None if scores is None else np.repeat(scores[:, 0], k, axis=0)
        build = 0
        if not self._identical:  # each trial on its robot's build
            build = np.repeat(self.spec.builds_of(self.first + runs, robots), k)
        goal, hitch = ask.goal.reshape(-1), ask.hitch.reshape(-1)
        return [Job(goal, hitch, tables, dest=dest, trace_row=rows, run=run, build=build, scores=scores)]

    # -- engine protocol ------------------------------------------------------------------------

    def start(self) -> list[Job]:
        r = len(self.rngs)
        a = self.algo.ask(self.cfg, self.state, np.arange(r), self.rngs)  # every robot's first evaluation
        runs, robots = np.repeat(np.arange(r), self.p), np.tile(self._robot, r)
        shape = (r * self.p, self.k)
        tables = None if a.tables is None else a.tables.reshape(*shape, -1)
        return self._jobs(runs, robots, Ask(a.goal.reshape(shape), a.hitch.reshape(shape), tables))

    done_queues = False  # done() never queues work: the engine may tell it of completed jobs late

    def done(self, jobs: list[Job]) -> list[Job]:
        return []  # events are decided in poll(), on the fleet clock

    def act(self, runs, t, states):
        return self.algo.act(self.cfg, self.state, runs, t, states)

    def poll(self, progress) -> list[Job]:
        """Handle every event that may go now (module doc); returns the next trials to run.
        While trials of this client are running on the kinematic backend, the engine calls this
        every :data:`POLL_EVERY` control steps only (:attr:`poll_every`): more events are then
        ready at once, so each pass of the learner handles more runs' events together. A robot
        whose evaluation has ended waits those steps before its next one enters the engine; that
        changes no result, since a trial's place on the fleet clock comes from the event, not
        from when the engine runs it."""
        r, p = self.step.shape
        if self._n_done == r:
            return []
        dest, lower = progress()  # trials in slots have taken at least `lower` steps
        if self._handle is not None:
            key, pending = self.clock.key, self.clock.pending
        else:
            key, pending = np.empty((r, p), np.int64), np.empty((r, p), bool)
        _bounds_kernel(
            self.outcome, self.length, self.step, self.steps, self.began, p, self.k,
            np.ascontiguousarray(dest, np.int64), np.ascontiguousarray(lower, np.int64), key, pending,
        )  # fmt: skip
        if self._handle is not None:
            return self._poll_compiled()
        go, robots, end = np.empty(r, np.int64), np.empty(r, np.int64), np.empty(r, np.int64)
        jobs, any_event = [], False
        while True:
            n = _select_kernel(key, pending, go, robots, end)
            if not n:
                break
            any_event = True
            g, rb, e = go[:n].copy(), robots[:n].copy(), end[:n].copy()
            more = self._event(g, rb, e)
            pending[g, rb] = False
            key[g, rb] = np.where(more, e * p + rb, _NEVER)  # its next evaluation starts now
            if more.any():
                jobs += self._next(g[more], rb[more])
        if any_event:
            self._finish_runs()
        return jobs

    def _poll_compiled(self) -> list[Job]:
        """:meth:`poll`'s events through the learner's compiled handler: it goes through each
        run's events that may go, in order, on uniforms drawn ahead from the run's own stream;
        a run whose uniforms run out gets more and the handler goes on."""
        c = self.clock
        c.n_out[0] = 0
        events = 0
        while True:
            c.starved[:] = False
            events += self._handle(self.cfg, self.state, c)
            if not c.starved.any():
                break
            starved = np.flatnonzero(c.starved)
            self._give_back(starved)
            for run in starved:
                self.rngs.generators[run].random(out=c.u[run])
            c.pos[starved], c.fill[starved] = 0, c.u.shape[1]
        if not events:
            return []
        if self.progress is not None:
            self.progress(events * self.k)
        n = int(c.n_out[0])
        self._lasts += events - n  # robots told of their last evaluation (they are not asked again)
        if self._lasts >= self.p * (self._n_done + 1):  # enough of them for one more run to be over
            self._finish_runs()
        if not n:
            return []
        runs, robots = c.out_run[:n].copy(), c.out_robot[:n].copy()
        tables = c.out_tables[:n].copy() if self.k == 1 else np.repeat(c.out_tables[:n, None], self.k, axis=1)
        return self._jobs(runs, robots, Ask(c.out_goal[:n].copy(), c.out_hitch[:n].copy(), tables))

    def _give_back(self, runs: np.ndarray) -> None:
        """Rewind each of ``runs``' streams by the uniforms drawn ahead and not used, so that
        it stands where the draws the handler used leave it."""
        c = self.clock
        for run in runs:
            left = int(c.fill[run] - c.pos[run])
            if left:
                self.rngs.generators[run].bit_generator.advance(-left)
        c.pos[runs] = c.fill[runs] = 0

    # -- events -----------------------------------------------------------------------------

    def _event(self, runs: np.ndarray, robots: np.ndarray, end: np.ndarray) -> np.ndarray:
        """Tell the learner of each robot's finished evaluation (ending at fleet step ``end``);
        returns which robots have budget left."""
        step = self.step[runs, robots]
        dest = self._dest(runs, robots, step)
        traces = None
        if self.traces is not None:
            rows = (runs * self.p + robots)[:, None] * self.k + np.arange(self.k)
            traces = self.traces[rows.ravel()].reshape(len(runs), self.k, -1)
        told = Told(self.outcome[dest], self.length[dest], traces)
        last = step == self.steps - 1
        self.algo.tell_robots(self.cfg, self.state, runs, robots, self.rngs.subset(runs), told, last)
        self.step[runs, robots] += 1
        self.began[runs, robots] = end
        if self.progress is not None:
            self.progress(len(runs) * self.k)
        return ~last

    def _next(self, runs: np.ndarray, robots: np.ndarray) -> list[Job]:
        ask = self.algo.ask_robots(self.cfg, self.state, runs, robots, self.rngs.subset(runs))
        return self._jobs(runs, robots, ask)

    def _finish_runs(self) -> None:
        n = _over_kernel(self.step, self.steps, self.done_runs, self._over)
        if n:
            over = self._over[:n].copy()
            if self._handle is not None:
                self._give_back(over)
            self.algo.finish(self.cfg, self.state, over, self.rngs.subset(over))
            self.done_runs[over] = True
            self._n_done += len(over)

    def arrays(self) -> dict[str, np.ndarray]:
        shape = (len(self.rngs), self.steps, self.p, self.k)
        out = {"outcome": self.outcome.reshape(shape), "length": self.length.reshape(shape)}
        visits = {"visits": self.visits.reshape(len(self.rngs), -1)}
        return out | self.algo.policies(self.cfg, self.state) | visits


# -- the event clock, compiled ------------------------------------------------------------------


def _bounds_kernel(outcome, length, step, steps, began, p, k, dest, lower, key, pending):  # pragma: no cover - compiled
    """Each robot's event key (time * P + robot index: its evaluation's end, or a lower bound on
    it while its trials run) and whether its evaluation has ended (``pending``), into ``key`` and
    ``pending`` (runs, P). A robot with no evaluation left has key ``_NEVER``. The trials in
    slots (flat buffer indices ``dest``) have taken at least ``lower`` steps; every other trial
    of an evaluation in flight has either ended (its length) or not started (0)."""
    r = step.shape[0]
    for run in range(r):
        for robot in range(p):
            s = step[run, robot]
            if s >= steps:
                key[run, robot] = _NEVER
                pending[run, robot] = False
                continue
            base = ((run * steps + s) * p + robot) * k
            taken = 0
            ended = True
            for j in range(k):
                if outcome[base + j] != _RUNNING_CODE:
                    taken += length[base + j]
                else:
                    ended = False
            key[run, robot] = began[run, robot] + taken  # the time, made a key below
            pending[run, robot] = ended
    per_run = steps * p * k
    for j in range(dest.shape[0]):  # trials in slots: at least `lower` steps each
        d = dest[j]
        run = d // per_run
        robot = (d % (p * k)) // k
        key[run, robot] += lower[j]
    for run in range(r):
        for robot in range(p):
            if key[run, robot] != _NEVER:
                key[run, robot] = key[run, robot] * p + robot


_bounds_kernel = compiled(_bounds_kernel)


def _select_kernel(key, pending, go, robots, end):  # pragma: no cover - compiled
    """The runs whose earliest ended evaluation (least key among ``pending``) may go: no other
    robot of the run can still end before it. Writes each such run, its robot and the event's
    time to ``go``/``robots``/``end``; returns how many."""
    r, p = key.shape
    n = 0
    for run in range(r):
        first, first_key = next_event(key, pending, run)
        if first >= 0:
            go[n], robots[n], end[n] = run, first, first_key // p
            n += 1
    return n


_select_kernel = compiled(_select_kernel)


def _over_kernel(step, steps, done_runs, over):  # pragma: no cover - compiled
    """The runs not yet done whose every robot has completed its ``steps`` evaluations, into
    ``over`` (ascending); returns how many."""
    r, p = step.shape
    n = 0
    for run in range(r):
        if done_runs[run]:
            continue
        finished = True
        for robot in range(p):
            if step[run, robot] < steps:
                finished = False
                break
        if finished:
            over[n] = run
            n += 1
    return n


_over_kernel = compiled(_over_kernel)


def _job_index_kernel(runs, robots, step, steps, p, k, dest, rows, run):  # pragma: no cover - compiled
    """For each (run, robot) pair's next evaluation, its k trials' flat buffer indices
    (``dest``: of the robot's evaluation ``step[run, robot]``), trace rows and runs, pair by
    pair (n * k entries each)."""
    for i in range(runs.shape[0]):
        r, b = runs[i], robots[i]
        base = ((r * steps + step[r, b]) * p + b) * k
        for j in range(k):
            dest[i * k + j] = base + j
            rows[i * k + j] = (r * p + b) * k + j
            run[i * k + j] = r


_job_index_kernel = compiled(_job_index_kernel)
