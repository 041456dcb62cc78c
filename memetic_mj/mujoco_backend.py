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

import numpy as np

from memetic_mj.config import TaskConfig
from memetic_mj.geometry import Geometry
from memetic_mj.physics import model_layout_geometry, wheel_commands, write_start, yaw_from_xmat
from memetic_mj.task import Pose


class MujocoBackend:
    name = "mujoco"

    def __init__(self, task: TaskConfig, geom: Geometry | None = None, threads: int | None = None):
        self.task = task
        self.model, self.layout, model_geom = model_layout_geometry(task)
        self.geom = geom or model_geom
        self.threads = threads or os.cpu_count() or 1
        self.batch = None
        self.n = 0

    def _ensure(self, n: int) -> None:
        if self.batch is not None and self.n == n:
            return
        from mujoco import batch

        self.batch = batch.Batch(self.model, nsim=n, nthread=min(self.threads, n))
        self.n = n
        b = self.batch
        self._qpos, self._qvel, self._ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self._site_xpos, self._xmat = b.bind("site_xpos"), b.bind("xmat")

    def reset(self, pose: Pose) -> None:
        n = len(np.atleast_1d(pose.truck_yaw))
        self._ensure(n)
        self.batch.reset()
        write_start(self._qpos, self._qvel, pose, self.layout, self.geom, self.task)
        self._ctrl[:] = wheel_commands(np.zeros(n), self.geom, self.task)
        self._settle()

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Put the batch (resized to len(qpos)) into given full states, e.g. sampled ones."""
        self._ensure(len(qpos))
        self.batch.reset()
        self._qpos[:], self._qvel[:] = qpos, qvel
        self._settle()

    def _settle(self) -> None:
        """Bring positions and velocities up to date after a state write, and take the warning
        counters' baseline that divergence is measured against."""
        import mujoco

        self.batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        self._warn0 = np.asarray(self.batch.warning)[:, :, 1].sum(axis=1).copy()

    def rear_axle_xy(self, ids: np.ndarray) -> np.ndarray:
        return self._site_xpos[ids, self.layout.rear_axle_site, :2]

    def observe(self, ids: np.ndarray):
        """(trailer rear xy, truck yaw, trailer yaw) of rigs ``ids``, from sites and bodies."""
        lay = self.layout
        rear = self._site_xpos[ids, lay.trailer_rear_site, :2]
        return rear, yaw_from_xmat(self._xmat[ids, lay.truck_body]), yaw_from_xmat(self._xmat[ids, lay.trailer_body])

    def step(self, ids: np.ndarray, steer_rad: np.ndarray) -> np.ndarray:
        """Advance rigs ``ids`` one control period; returns a diverged flag per rig."""
        ids = np.asarray(ids, dtype=np.int64)
        self._ctrl[ids] = wheel_commands(steer_rad, self.geom, self.task)
        return self._diverged(ids, self._advance(ids))

    def _advance(self, ids: np.ndarray) -> np.ndarray:
        """Run the physics substeps of one control period; flags simulations that raised an error."""
        import mujoco
        from mujoco import batch

        failed = np.zeros(len(ids), dtype=bool)
        try:
            self.batch.step(ids=ids, nstep=self.layout.nsub, stage=mujoco.mjtStage.mjSTAGE_VEL)
        except batch.SimulationError as exc:
            failed |= np.isin(ids, np.asarray(exc.ids))
        return failed

    def _diverged(self, ids: np.ndarray, failed: np.ndarray) -> np.ndarray:
        """Warning counters risen (MuJoCo would silently reset), non-finite, or tipped over / flying."""
        warn = np.asarray(self.batch.warning)[ids, :, 1].sum(axis=1)
        failed = failed | (warn > self._warn0[ids])
        q = self._qpos[ids]
        failed |= ~np.isfinite(q).all(axis=1)
        failed |= np.abs(q[:, self.layout.root_qpos + 2] - self.layout.settled_z) > 0.5
        return failed

    def qpos(self) -> np.ndarray:
        return np.array(self._qpos)
