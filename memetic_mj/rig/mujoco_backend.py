"""Batched MuJoCo backend: N rigs stepped together with ``mujoco.batch.Batch``.

Closed loop, one control step at a time: the engine classifies the rigs from the angles read
here (:meth:`MujocoBackend.observe_states`, one compiled pass over the bound sites and bodies),
and :meth:`MujocoBackend.step` writes the wheel commands of the active rigs and calls
``Batch.step(ids=active, nstep=substeps)`` on C threads with the GIL released.

:meth:`MujocoBackend.step` can run the engine's Python for the trials that ended (its learners,
its queue, the next trials' start) on a helper thread while it is in that call; a reset asked for
meanwhile is worked out there on a second Batch (one thread: the new rigs' state rows and first
frames) and copied in after the physics (the Batch serializes its calls). The physics is the
same: the rigs stepped and the rigs reset are different simulations.

A simulation that MuJoCo flags (its warning counters rise: MuJoCo would silently reset it), that
raises a simulation error, or whose state leaves the plausible range (non-finite, tipped over) is
reported as diverged: the engine ends its trial as a flagged failure.
"""

from __future__ import annotations

import concurrent.futures
import functools
import math
import os
import time

import numpy as np

from memetic_mj.config import TaskConfig
from memetic_mj.jit import compiled
from memetic_mj.rig.geometry import Geometry, geometry_from_model, stack_geometries
from memetic_mj.rig.observers import Observable
from memetic_mj.rig.physics import build_models, model_layout_geometry, wheel_commands, write_start, yaw_from_xmat
from memetic_mj.rig.task import GOAL_XY, Pose, classify_args, classify_one, encode_one, encoding_args, steer_command


def observe_site_one(site_xpos, xmat, i, rear_site, truck, trailer, gx, gy):  # pragma: no cover - compiled
    """(hitch angle, goal angle, goal distance) of simulation ``i``: :func:`memetic_mj.rig.task.observe`
    of :meth:`MujocoBackend.observe`, with the same operations in the same order (bit for bit)."""
    two_pi = 2.0 * math.pi
    yaw0 = math.atan2(xmat[i, truck, 3], xmat[i, truck, 0])  # physics.yaw_from_xmat
    yaw1 = math.atan2(xmat[i, trailer, 3], xmat[i, trailer, 0])
    dx = gx - site_xpos[i, rear_site, 0]
    dy = gy - site_xpos[i, rear_site, 1]
    hitch = (yaw0 - yaw1 + math.pi) % two_pi - math.pi  # task.wrap_angle
    goal = (math.atan2(dy, dx) - yaw1 - math.pi + math.pi) % two_pi - math.pi
    return hitch, goal, math.hypot(dx, dy)


observe_site_one = compiled(observe_site_one, inline=True)


def _observe_sites_kernel(site_xpos, xmat, ids, rear_site, truck, trailer, gx, gy, hitch, goal, dist):  # pragma: no cover
    for j in range(ids.shape[0]):
        hitch[j], goal[j], dist[j] = observe_site_one(site_xpos, xmat, ids[j], rear_site, truck, trailer, gx, gy)


_observe_sites_kernel = compiled(_observe_sites_kernel)


def _observe_site_states_kernel(  # pragma: no cover - compiled
    site_xpos, xmat, ids, rear_site, truck, trailer, gx, gy, limits, enc, out, states
):
    for j in range(ids.shape[0]):
        h, g, d = observe_site_one(site_xpos, xmat, ids[j], rear_site, truck, trailer, gx, gy)
        out[j] = classify_one(h, g, d, limits[0], limits[1], limits[2])
        encode_one(h, g, d, enc, states, j)


_observe_site_states_kernel = compiled(_observe_site_states_kernel)


def _diverged_kernel(warning, warn0, qpos, ids, z_adr, settled_z, failed):  # pragma: no cover - compiled
    """Flag in ``failed`` (per id, already set for raised errors) each simulation whose warning
    counters rose above its baseline, whose qpos is not finite, or whose root left its height."""
    for j in range(ids.shape[0]):
        i = ids[j]
        if failed[j]:
            continue
        risen = 0
        for w in range(warning.shape[1]):
            risen += warning[i, w, 1]
        if risen > warn0[i]:
            failed[j] = True
            continue
        for k in range(qpos.shape[1]):
            if not math.isfinite(qpos[i, k]):
                failed[j] = True
                break
        if not failed[j] and abs(qpos[i, z_adr] - settled_z) > 0.5:
            failed[j] = True


_diverged_kernel = compiled(_diverged_kernel)


@functools.cache
def _helper(pid: int) -> concurrent.futures.ThreadPoolExecutor:
    """The thread that runs :meth:`MujocoBackend.step`'s ``beside`` in process ``pid``: one per
    process (a forked process, whose pid differs, starts its own)."""
    return concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="memetic-mj-beside")


def default_state(model) -> np.ndarray:
    """A simulation's state row (mjSTATE_INTEGRATION, as ``Batch.state`` holds it) at the model's
    defaults: what ``mj_resetData`` leaves."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    row = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, row, spec)
    return row


class MujocoBackend(Observable):
    """N rigs of the MuJoCo model. A fleet of robots of different build (``task.fleet``) has one
    compiled model per build (:func:`memetic_mj.rig.regime.compile_builds`, its geometry read
    back from its sites); each slot runs on the model of the build of the trial it holds
    (``Batch.set_models``, set before its reset, :meth:`set_builds`)."""

    name = "mujoco"
    steps_beside = True  # step(_actions)(beside=...): Python on a helper thread while Batch.step runs

    def __init__(self, task: TaskConfig, geom: Geometry | None = None, threads: int | None = None):
        self.task = task
        self.model, self.layout, model_geom = model_layout_geometry(task)
        self.geom = geom or model_geom
        self.threads = threads or os.cpu_count() or 1
        self.batch = None
        self.n = 0
        self.physics_s = 0.0  # wall time spent inside Batch.step (the machine's physics cost)
        self.builds, self.build_models = [self.geom], [self.model]
        if not task.fleet.identical:
            self.build_models = build_models(task, model_geom)
            self.builds = [geometry_from_model(m, task.model_file) for m in self.build_models]
        self._slot_build = np.zeros(0, dtype=np.int64)
        self._models_stale = self._starts_stale = False
        *limits, self._nb = classify_args(task)
        self._limits = np.array(limits)
        self._enc = encoding_args(task)
        lay = self.layout  # what the compiled observation reads: the sites, the bodies, the goal
        self._sites = (lay.trailer_rear_site, lay.truck_body, lay.trailer_body, float(GOAL_XY[0]), float(GOAL_XY[1]))
        self._deferring = False  # a step's physics runs: resets wait in _pending until it is done
        self._pending: list[tuple[np.ndarray, ...]] = []  # (ids, state rows, sites, body frames) of each reset
        self._qpos0 = np.stack([m.qpos0 for m in self.build_models])  # each build's defaults, as reset writes them
        self._default_state = np.stack([default_state(m) for m in self.build_models])  # each build's state row
        steer = steer_command(np.arange(2), task)  # each build's wheel commands of the two actions
        self._action_ctrl = np.stack([wheel_commands(steer, g, task) for g in self.builds])

    def set_builds(self, ids: np.ndarray, builds: np.ndarray) -> None:
        """Slots ``ids`` run rigs of builds ``builds`` (indices into :attr:`builds`) from their
        next reset on."""
        ids = np.asarray(ids, dtype=np.int64)
        if not np.array_equal(self._slot_build[ids], builds):
            self._slot_build[ids] = builds
            self._models_stale = self._starts_stale = True

    def geometry_of(self, ids: np.ndarray) -> Geometry:
        """The geometry of rigs ``ids`` (the model's, or per-rig arrays for a mixed fleet)."""
        return self.geom if len(self.builds) == 1 else stack_geometries(self.builds, self._slot_build[ids])

    def allocate(self, n: int) -> None:
        """A fleet of ``n`` simulations (a new ``Batch`` if the size changes)."""
        if self.batch is not None and self.n == n:
            return
        from mujoco import batch

        self.batch = batch.Batch(self.model, nsim=n, nthread=min(self.threads, n))
        self.n = n
        b = self.batch
        self._qpos, self._qvel, self._ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self._site_xpos, self._xmat = b.bind("site_xpos"), b.bind("xmat")
        self._state = b.state  # the simulations' state rows (live)
        # a reset rig's first frames (sites, bodies) are written into these outputs of the Batch
        # (its next call refreshes them): writable views of the two bound above
        self._site_xpos_out, self._xmat_out = self._site_xpos.view(), self._xmat.view()
        self._site_xpos_out.flags.writeable = self._xmat_out.flags.writeable = True
        # a second Batch, on one thread, computes reset rigs' first frames (_start_frames): a
        # step's resets are worked out beside its physics, so the Batch stepping the running rigs
        # is not called again for them (the same numbers: a Batch is bit-identical to one MjData
        # per simulation at any thread count)
        self._starts = batch.Batch(self.model, nsim=n, nthread=1)
        s = self._starts
        self._s_state, self._s_qpos, self._s_qvel, self._s_ctrl = s.state, s.bind("qpos"), s.bind("qvel"), s.bind("ctrl")
        self._s_site_xpos, self._s_xmat = s.bind("site_xpos"), s.bind("xmat")
        self._warn0 = np.zeros(n)
        self._slot_build = np.zeros(n, dtype=np.int64)
        self._models_stale = self._starts_stale = len(self.builds) > 1

    def reset(self, ids: np.ndarray, pose: Pose) -> None:
        """Put simulations ``ids`` at ``pose`` (their models' defaults, then the start state);
        every other simulation is untouched. Asked for by a :meth:`step`'s ``beside``, it is
        worked out there, beside the physics, and written when that step's physics is done."""
        ids = np.array(ids, dtype=np.int64)
        geom = self.geometry_of(ids)
        # the reset's defaults (qpos0 of each rig's model, zero velocities), then the start state
        qpos, qvel = self._qpos0[self._slot_build[ids]], np.zeros((len(ids), self.model.nv))
        write_start(qpos, qvel, pose, self.layout, geom, self.task)
        ctrl = wheel_commands(np.zeros(len(ids)), geom, self.task)
        start = self._start_frames(ids, qpos, qvel, ctrl)
        if self._deferring:
            self._pending.append((ids, *start))
            return
        self._write_start(ids, *start)

    def _start_frames(self, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray):
        """(state rows, site positions, body frames) of simulations ``ids`` reset and put at the
        start state, settled: each row its build's default row (what ``mj_resetData`` leaves:
        positions, velocities, the solver's warm start, the rest of mjSTATE_INTEGRATION) with the
        start state and controls written over it, and the frames the forward pass to the
        velocity stage gives, all computed on the second Batch (any thread; one at a time)."""
        import mujoco

        if self._starts_stale:
            self._starts.set_models([self.build_models[b] for b in self._slot_build])
            self._starts_stale = False
        self._s_state[ids] = self._default_state[self._slot_build[ids]]
        self._s_qpos[ids], self._s_qvel[ids], self._s_ctrl[ids] = qpos, qvel, ctrl
        self._starts.forward(ids, stage=mujoco.mjtStage.mjSTAGE_VEL)
        return self._s_state[ids], self._s_site_xpos[ids], self._s_xmat[ids]

    def _write_start(self, ids: np.ndarray, state: np.ndarray, site_xpos: np.ndarray, xmat: np.ndarray) -> None:
        """Simulations ``ids`` at the start states and frames of :meth:`_start_frames`: what the
        Batch's reset, the state writes and its forward pass leave, written without a call into
        it. The warning counters' baseline is taken as it stands: a warning of that forward pass
        would be raised again by the next step's, so the divergence check decides the same."""
        if self._models_stale:  # a mixed fleet's slots changed builds: each runs on its build's model
            self.batch.set_models([self.build_models[b] for b in self._slot_build])
            self._models_stale = False
        self._state[ids] = state
        self._site_xpos_out[ids], self._xmat_out[ids] = site_xpos, xmat
        self._warn0[ids] = np.asarray(self.batch.warning)[ids, :, 1].sum(axis=1)
        self._notify("on_reset", ids)

    def set_state(self, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Put simulations ``ids`` into given full states, e.g. sampled ones."""
        ids = np.asarray(ids, dtype=np.int64)
        self._reset(ids)
        self._qpos[ids], self._qvel[ids] = qpos, qvel
        self._settle(ids)

    def _reset(self, ids: np.ndarray) -> None:
        """Simulations ``ids`` at their models' defaults, as the Batch's reset without its forward
        pass puts them: each one's state row (positions, velocities, the solver's warm start and
        the rest of mjSTATE_INTEGRATION) becomes its build's default row, in one write and without
        a call into the Batch. Their state is written next and :meth:`_settle` brings it up to
        date. (A forward pass at the defaults would change nothing that the next step reads.)"""
        self._state[ids] = self._default_state[self._slot_build[ids]]

    def _settle(self, ids: np.ndarray) -> None:
        """Bring positions and velocities up to date after a state write, and take the warning
        counters' baseline that divergence is measured against."""
        import mujoco

        self.batch.forward(ids, stage=mujoco.mjtStage.mjSTAGE_VEL)
        self._warn0[ids] = np.asarray(self.batch.warning)[ids, :, 1].sum(axis=1)

    def rear_axle_xy(self, ids: np.ndarray) -> np.ndarray:
        return self._site_xpos[ids, self.layout.rear_axle_site, :2]

    def trailer_rear_xy(self, ids: np.ndarray) -> np.ndarray:
        return np.array(self._site_xpos[ids, self.layout.trailer_rear_site, :2])

    def observe(self, ids: np.ndarray):
        """(trailer rear xy, truck yaw, trailer yaw) of rigs ``ids``, from sites and bodies."""
        lay = self.layout
        rear = self._site_xpos[ids, lay.trailer_rear_site, :2]
        return rear, yaw_from_xmat(self._xmat[ids, lay.truck_body]), yaw_from_xmat(self._xmat[ids, lay.trailer_body])

    def observe_task(self, ids: np.ndarray):
        """(hitch angle, goal angle, goal distance) of rigs ``ids``: :func:`memetic_mj.rig.task.observe`
        of :meth:`observe`, bit for bit, in one compiled pass."""
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        n = len(ids)
        hitch, goal, dist = np.empty(n), np.empty(n), np.empty(n)
        _observe_sites_kernel(self._site_xpos, self._xmat, ids, *self._sites, hitch, goal, dist)
        return hitch, goal, dist

    def observe_states(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(outcome codes, discrete states) of rigs ``ids``: :func:`memetic_mj.rig.task.classify` and
        :func:`memetic_mj.rig.task.state_index` of :meth:`observe_task`, in one compiled pass."""
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        out, states = np.empty(len(ids), dtype=np.int8), np.empty((len(ids), self.task.memes_per_step), dtype=np.int64)
        _observe_site_states_kernel(self._site_xpos, self._xmat, ids, *self._sites, self._limits, self._enc, out, states)
        return out, states[:, 0] if states.shape[1] == 1 else states

    def step(self, ids: np.ndarray, steer_rad: np.ndarray, beside=None) -> np.ndarray:
        """Advance rigs ``ids`` (ascending) one control period; returns a diverged flag per rig.

        ``beside``, a callable, runs on a helper thread while this thread is in the physics
        (``Batch.step`` lets go of the GIL), and the step returns once both are done. It must not
        touch rigs ``ids``; a :meth:`reset` it asks for is done after the physics (the Batch
        serializes its calls). With an observer watching the steps, it runs first instead."""
        ids = np.asarray(ids, dtype=np.int64)
        return self._step(ids, wheel_commands(steer_rad, self.geometry_of(ids), self.task), beside)

    def step_actions(self, ids: np.ndarray, actions: np.ndarray, beside=None) -> np.ndarray:
        """:meth:`step` of rigs ``ids`` under discrete ``actions`` (0 left, 1 right): the same
        wheel commands, looked up from each build's two (no trigonometry per step)."""
        ids = np.asarray(ids, dtype=np.int64)
        return self._step(ids, self._action_ctrl[self._slot_build[ids], actions], beside)

    def _step(self, ids: np.ndarray, ctrl: np.ndarray, beside) -> np.ndarray:
        self._ctrl[ids] = ctrl
        if beside is None or getattr(self, "observers", None):
            if beside is not None:
                beside()
            failed = self._advance(ids)
        else:
            self._deferring = True
            job = _helper(os.getpid()).submit(beside)
            try:
                failed = self._advance(ids)
            finally:
                try:
                    job.result()  # its exception, if it raised one
                finally:
                    self._deferring = False
                    pending, self._pending = self._pending, []
                    for start in pending:
                        self._write_start(*start)
        diverged = self._diverged(ids, failed)
        self._notify("on_step", ids, diverged)
        return diverged

    def _advance(self, ids: np.ndarray) -> np.ndarray:
        """Run the physics substeps of one control period (one ``Batch.step`` call, or one per
        substep when an observer watches substeps); flags simulations that raised an error."""
        import mujoco
        from mujoco import batch

        failed = np.zeros(len(ids), dtype=bool)
        per_substep = any(o.substeps for o in getattr(self, "observers", ()))
        for _ in range(self.layout.nsub if per_substep else 1):
            go = ids[~failed]
            t0 = time.perf_counter()
            try:
                self.batch.step(ids=go, nstep=1 if per_substep else self.layout.nsub, stage=mujoco.mjtStage.mjSTAGE_VEL)
            except batch.SimulationError as exc:
                failed |= np.isin(ids, np.asarray(exc.ids))
            self.physics_s += time.perf_counter() - t0
            if per_substep:
                self._notify("on_substep", ids[~failed])
        return failed

    def _diverged(self, ids: np.ndarray, failed: np.ndarray) -> np.ndarray:
        """Warning counters risen (MuJoCo would silently reset), non-finite, or tipped over / flying."""
        failed = np.array(failed, dtype=bool)
        lay = self.layout
        _diverged_kernel(np.asarray(self.batch.warning), self._warn0, self._qpos, ids, lay.root_qpos + 2, lay.settled_z, failed)
        return failed

    def qpos(self, ids: np.ndarray | None = None) -> np.ndarray:
        """Copies of the simulations' qpos (all, or rigs ``ids``)."""
        return np.array(self._qpos if ids is None else self._qpos[ids])

    def qvel(self, ids: np.ndarray | None = None) -> np.ndarray:
        return np.array(self._qvel if ids is None else self._qvel[ids])
