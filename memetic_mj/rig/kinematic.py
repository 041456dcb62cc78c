"""Kinematic truck-trailer model: the baseline the physics is validated against, and a fast backend.

State per rig: truck rear-axle centre (x, y), truck heading theta0, trailer heading theta1. With
speed v along the truck's heading (v < 0 when backing), bicycle-equivalent steer phi, wheelbase L,
hitch offset M behind the rear axle and trailer length D (hitch to trailer axle), rolling without
side slip gives

    x' = v cos(theta0),  y' = v sin(theta0),  theta0' = omega = v tan(phi) / L,
    theta1' = (v sin(beta) - M omega cos(beta)) / D,   beta = theta0 - theta1   (hitch angle).

M = 0 is the on-axle hitch. Steer is constant over a control step, so theta0 and (x, y) are
integrated exactly (circular arcs) and theta1 with classical RK4 on ``substeps`` substeps. All
arithmetic is vectorized over rigs.
"""

from __future__ import annotations

import numpy as np

from memetic_mj.config import TaskConfig
from memetic_mj.rig.geometry import Geometry
from memetic_mj.rig.observers import Observable
from memetic_mj.rig.task import Pose, trailer_rear_xy


def kinematic_step(
    state: np.ndarray, steer_rad: np.ndarray, speed_mps: float, dt_s: float, geom: Geometry, substeps: int = 4
) -> np.ndarray:
    """Advance states (..., 4) = (x, y, theta0, theta1) by ``dt_s`` at signed speed ``speed_mps``."""
    x, y, th0, th1 = state[..., 0], state[..., 1], state[..., 2], state[..., 3]
    v = speed_mps
    omega = v * np.tan(steer_rad) / geom.wheelbase_m
    half = 0.5 * omega * dt_s
    chord = v * dt_s * np.sinc(half / np.pi)  # exact arc: chord length along the mean heading
    x_new = x + chord * np.cos(th0 + half)
    y_new = y + chord * np.sin(th0 + half)
    m_over_d = geom.hitch_offset_m / geom.trailer_length_m
    v_over_d = v / geom.trailer_length_m
    mw = m_over_d * omega

    def rate(t: float, a: np.ndarray) -> np.ndarray:
        beta = th0 + omega * t - a
        return v_over_d * np.sin(beta) - mw * np.cos(beta)

    h = dt_s / substeps
    a = th1
    for i in range(substeps):
        t = i * h
        k1 = rate(t, a)
        k2 = rate(t + 0.5 * h, a + 0.5 * h * k1)
        k3 = rate(t + 0.5 * h, a + 0.5 * h * k2)
        k4 = rate(t + h, a + h * k3)
        a = a + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.stack([x_new, y_new, th0 + omega * dt_s, a], axis=-1)


def pose_to_state(pose: Pose) -> np.ndarray:
    return np.concatenate([pose.rear_axle_xy, pose.truck_yaw[..., None], pose.trailer_yaw[..., None]], axis=-1).astype(float)


def state_to_pose(state: np.ndarray) -> Pose:
    return Pose(state[..., :2], state[..., 2], state[..., 3])


class KinematicBackend(Observable):
    """N rigs integrated with :func:`kinematic_step`, one control step per :meth:`step`."""

    name = "kinematic"

    def __init__(self, task: TaskConfig, geom: Geometry):
        self.task, self.geom = task, geom
        self.state = np.zeros((0, 4))

    def allocate(self, n: int) -> None:
        """A fleet of ``n`` rig slots (their states are undefined until reset)."""
        if len(self.state) != n:
            self.state = np.zeros((n, 4))

    def reset(self, ids: np.ndarray, pose: Pose) -> None:
        """Put rigs ``ids`` at ``pose``; every other rig is untouched."""
        self.state[ids] = pose_to_state(pose)
        self._notify("on_reset", ids)

    def observe(self, ids: np.ndarray):
        """(trailer rear xy, truck yaw, trailer yaw) of rigs ``ids``."""
        st = self.state[ids]
        pose = state_to_pose(st)
        return trailer_rear_xy(pose, self.geom), st[:, 2], st[:, 3]

    def step(self, ids: np.ndarray, steer_rad: np.ndarray) -> np.ndarray:
        """Advance rigs ``ids`` one control period; returns a diverged flag per rig (never here)."""
        t = self.task
        self.state[ids] = kinematic_step(
            self.state[ids], steer_rad, -t.speed_mps, t.control_period_s, self.geom, t.kinematic_substeps
        )
        diverged = np.zeros(len(ids), dtype=bool)
        self._notify("on_step", ids, diverged)
        return diverged
