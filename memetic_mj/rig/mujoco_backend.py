"""Batched MuJoCo backend: N rigs stepped together with ``mujoco.batch.Batch``.

Closed loop, one control step at a time: the engine computes actions in NumPy from the angles
read here, :meth:`MujocoBackend.step` writes the wheel commands of the active rigs and calls
``Batch.step(ids=active, nstep=substeps)`` on C threads with the GIL released.

A simulation that MuJoCo flags (its warning counters rise: MuJoCo would silently reset it), that
raises a simulation error, or whose state leaves the plausible range (non-finite, tipped over) is
reported as diverged: the engine ends its trial as a flagged failure.
"""

from __future__ import annotations

import os
import time

import numpy as np

from memetic_mj.config import TaskConfig
from memetic_mj.rig.geometry import Geometry, geometry_from_model, stack_geometries
from memetic_mj.rig.observers import Observable
from memetic_mj.rig.physics import build_models, model_layout_geometry, wheel_commands, write_start, yaw_from_xmat
from memetic_mj.rig.task import Pose


class MujocoBackend(Observable):
    """N rigs of the MuJoCo model. A fleet of robots of different build (``task.fleet``) has one
    compiled model per build (:func:`memetic_mj.rig.regime.compile_builds`, its geometry read
    back from its sites); each slot runs on the model of the build of the trial it holds
    (``Batch.set_models``, set before its reset, :meth:`set_builds`)."""

    name = "mujoco"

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
        self._models_stale = False

    def set_builds(self, ids: np.ndarray, builds: np.ndarray) -> None:
        """Slots ``ids`` run rigs of builds ``builds`` (indices into :attr:`builds`) from their
        next reset on."""
        ids = np.asarray(ids, dtype=np.int64)
        if not np.array_equal(self._slot_build[ids], builds):
            self._slot_build[ids] = builds
            self._models_stale = True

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
        self._warn0 = np.zeros(n)
        self._slot_build = np.zeros(n, dtype=np.int64)
        self._models_stale = len(self.builds) > 1

    def reset(self, ids: np.ndarray, pose: Pose) -> None:
        """Put simulations ``ids`` at ``pose`` (the Batch's per-simulation reset, then the start
        state); every other simulation is untouched."""
        ids = np.asarray(ids, dtype=np.int64)
        if self._models_stale:  # a mixed fleet's slots changed builds: each runs on its build's model
            self.batch.set_models([self.build_models[b] for b in self._slot_build])
            self._models_stale = False
        self._reset(ids)
        geom = self.geometry_of(ids)
        qpos, qvel = np.array(self._qpos[ids]), np.array(self._qvel[ids])
        write_start(qpos, qvel, pose, self.layout, geom, self.task)
        self._qpos[ids], self._qvel[ids] = qpos, qvel
        self._ctrl[ids] = wheel_commands(np.zeros(len(ids)), geom, self.task)
        self._settle(ids)
        self._notify("on_reset", ids)

    def set_state(self, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Put simulations ``ids`` into given full states, e.g. sampled ones."""
        ids = np.asarray(ids, dtype=np.int64)
        self._reset(ids)
        self._qpos[ids], self._qvel[ids] = qpos, qvel
        self._settle(ids)

    def _reset(self, ids: np.ndarray) -> None:
        """The Batch's reset of simulations ``ids`` to the model's defaults, without its forward
        pass: their state is written next and :meth:`_settle` brings it up to date. (A forward
        pass at the defaults would cost about 60 us per rig and change nothing that the next
        step reads; the solver's warm start is reset either way.)"""
        import mujoco

        self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)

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

    def step(self, ids: np.ndarray, steer_rad: np.ndarray) -> np.ndarray:
        """Advance rigs ``ids`` (ascending) one control period; returns a diverged flag per rig."""
        ids = np.asarray(ids, dtype=np.int64)
        self._ctrl[ids] = wheel_commands(steer_rad, self.geometry_of(ids), self.task)
        diverged = self._diverged(ids, self._advance(ids))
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
        warn = np.asarray(self.batch.warning)[ids, :, 1].sum(axis=1)
        failed = failed | (warn > self._warn0[ids])
        q = self._qpos[ids]
        failed |= ~np.isfinite(q).all(axis=1)
        failed |= np.abs(q[:, self.layout.root_qpos + 2] - self.layout.settled_z) > 0.5
        return failed

    def qpos(self, ids: np.ndarray | None = None) -> np.ndarray:
        """Copies of the simulations' qpos (all, or rigs ``ids``)."""
        return np.array(self._qpos if ids is None else self._qpos[ids])

    def qvel(self, ids: np.ndarray | None = None) -> np.ndarray:
        return np.array(self._qvel if ids is None else self._qvel[ids])
