"""The trailer-backing task's shared definitions (Hougen et al., Sec. 3 and 3.1).

One definition, every driver: the kinematic backend, the batched MuJoCo backend and the
dm-control task all call these functions for observation, discretization, start states and
termination. All functions are vectorized over leading array dimensions; angles in radians.

Conventions (see README, "What the paper leaves open"):

* hitch angle = truck heading - trailer heading, wrapped to (-pi, pi];
* goal angle = signed angle from the trailer's rearward spine to the ray from the trailer's
  rear to the goal; the goal sits at the world origin;
* state index = hitch_bin * n_bins + goal_bin, with n_bins equal bins over (-90, 90) deg;
* action 0 = steer left (+steer_deg, counter-clockwise), 1 = steer right (-steer_deg).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from memetic_mj.config import TaskConfig
from memetic_mj.jit import compiled
from memetic_mj.rig.geometry import Geometry
from memetic_mj.rng import Rng, uniform

GOAL_XY = np.zeros(2)
LEFT, RIGHT = 0, 1


class Outcome(IntEnum):
    """How a trial ended. Only SUCCESS counts as a success; CAPPED and DIVERGED are failures
    reported separately."""

    RUNNING = 0
    SUCCESS = 1
    JACKKNIFE = 2
    MISSED_GOAL = 3
    CAPPED = 4
    DIVERGED = 5


_SUCCESS, _JACKKNIFE, _MISSED_GOAL = int(Outcome.SUCCESS), int(Outcome.JACKKNIFE), int(Outcome.MISSED_GOAL)
_RUNNING, _CAPPED, _DIVERGED = int(Outcome.RUNNING), int(Outcome.CAPPED), int(Outcome.DIVERGED)


@dataclass
class Pose:
    """Planar pose of N rigs: truck rear-axle centre, truck and trailer headings (rad)."""

    rear_axle_xy: np.ndarray  # (..., 2)
    truck_yaw: np.ndarray  # (...)
    trailer_yaw: np.ndarray  # (...)


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def hitch_angle(truck_yaw: np.ndarray, trailer_yaw: np.ndarray) -> np.ndarray:
    """Truck heading minus trailer heading (rad)."""
    return wrap_angle(np.asarray(truck_yaw) - np.asarray(trailer_yaw))


def goal_angle(rear_xy: np.ndarray, trailer_yaw: np.ndarray, goal_xy: np.ndarray = GOAL_XY) -> np.ndarray:
    """Signed angle from the trailer's rearward spine to the ray from its rear to the goal."""
    d = np.asarray(goal_xy) - np.asarray(rear_xy)
    ray = np.arctan2(d[..., 1], d[..., 0])
    return wrap_angle(ray - np.asarray(trailer_yaw) - np.pi)


def goal_distance(rear_xy: np.ndarray, goal_xy: np.ndarray = GOAL_XY) -> np.ndarray:
    d = np.asarray(goal_xy) - np.asarray(rear_xy)
    return np.hypot(d[..., 0], d[..., 1])


def trailer_rear_xy(pose: Pose, geom: Geometry) -> np.ndarray:
    """Trailer rear point from a planar pose (the kinematic model's definition of the sites)."""
    c0, s0 = np.cos(pose.truck_yaw), np.sin(pose.truck_yaw)
    c1, s1 = np.cos(pose.trailer_yaw), np.sin(pose.trailer_yaw)
    back = geom.trailer_length_m + geom.rear_overhang_m
    x = pose.rear_axle_xy[..., 0] - geom.hitch_offset_m * c0 - back * c1
    y = pose.rear_axle_xy[..., 1] - geom.hitch_offset_m * s0 - back * s1
    return np.stack([x, y], axis=-1)


def observe(rear_xy: np.ndarray, truck_yaw: np.ndarray, trailer_yaw: np.ndarray):
    """(hitch angle, goal angle, distance of trailer rear to goal) for each rig."""
    return hitch_angle(truck_yaw, trailer_yaw), goal_angle(rear_xy, trailer_yaw), goal_distance(rear_xy)


def bin_edges_rad(n_bins: int) -> np.ndarray:
    """The n_bins + 1 edges of the equal bins over [-90, 90] deg."""
    return np.linspace(-np.pi / 2, np.pi / 2, n_bins + 1)


def _bin(a, n_bins):  # pragma: no cover - compiled
    b = np.floor((a + math.pi / 2) * (n_bins / math.pi))
    return 0 if not b >= 0 else (n_bins - 1 if b > n_bins - 1 else int(b))  # NaN -> 0


_bin = compiled(_bin)


def _bin_kernel(hitch, goal, n_bins, hitch_bin, goal_bin):  # pragma: no cover - compiled
    for i in range(hitch.shape[0]):
        hitch_bin[i] = _bin(hitch[i], n_bins)
        goal_bin[i] = _bin(goal[i], n_bins)


_bin_kernel = compiled(_bin_kernel)


def _flat(*arrays):
    arrays = np.broadcast_arrays(*(np.asarray(a, float) for a in arrays))
    return arrays[0].shape, [np.ascontiguousarray(a).ravel() for a in arrays]


def angle_bin(angle: np.ndarray, n_bins: int) -> np.ndarray:
    """Bin of each angle: equal bins over (-90, 90) deg, lower edge inclusive, clipped at the ends."""
    shape, (a,) = _flat(angle)
    out = np.empty(a.shape, dtype=np.int64)
    _bin_kernel(a, a, int(n_bins), out, out)
    return out.reshape(shape)


def state_index(hitch: np.ndarray, goal: np.ndarray, n_bins: int) -> np.ndarray:
    """Discrete state: hitch_bin * n_bins + goal_bin (64 states for the paper's 8 bins)."""
    shape, (h, g) = _flat(hitch, goal)
    hb, gb = np.empty(h.shape, dtype=np.int64), np.empty(h.shape, dtype=np.int64)
    _bin_kernel(h, g, int(n_bins), hb, gb)
    return (hb * n_bins + gb).reshape(shape)


def encode_one(h, g, d, enc, states, j):  # pragma: no cover - compiled
    """Write the memes active at observation (hitch ``h``, goal ``g``, distance ``d``) into row
    ``j`` of ``states`` (one per tiling): :meth:`memetic_mj.encoding.Encoding.active`, compiled.
    ``enc`` is :func:`encoding_args`: (n_bins, uniform, edges, n_edges, stride, base, origin,
    scale); an axis with ``scale > 0`` is regular (:class:`memetic_mj.encoding.Regular`).

    One loop written out: a helper per axis, even compiled, costs numba a reference count of
    every array it is passed, about 10x the arithmetic."""
    n_bins, uniform, edges, n_edges, stride, base, origin, scale = enc
    if uniform:  # the paper's grid, exactly as before encodings
        states[j, 0] = _bin(h, n_bins) * n_bins + _bin(g, n_bins)
        return
    for t in range(base.shape[0]):
        m = base[t]
        for a in range(3):
            ne = n_edges[t, a]
            if ne == 0:  # the axis is not cut
                continue
            v = h if a == 0 else (g if a == 1 else d)
            if scale[t, a] > 0.0:  # equal cells: floor((v - origin) * scale), clipped (NaN: 0)
                x = math.floor((v - origin[t, a]) * scale[t, a]) if v == v else 0.0
                lo = 0 if not x >= 0 else (ne if x > ne else int(x))
            else:
                lo, hi = 0, ne  # the number of edges at or below v (NaN compares false: none)
                while lo < hi:
                    mid = (lo + hi) // 2
                    if edges[t, a, mid] <= v:
                        lo = mid + 1
                    else:
                        hi = mid
            m += lo * stride[t, a]
        states[j, t] = m


encode_one = compiled(encode_one, inline=True)


def _encode_kernel(hitch, goal, dist, enc, states):  # pragma: no cover - compiled
    for j in range(hitch.shape[0]):
        encode_one(hitch[j], goal[j], dist[j], enc, states, j)


_encode_kernel = compiled(_encode_kernel)


def encoding_args(task: TaskConfig) -> tuple:
    """The task's encoding as the compiled kernels take it (:func:`encode_one`'s ``enc``)."""
    tl = task.encoding.tilings(task)
    uniform, edges, n_edges, stride, base, origin, scale = tl.args()
    return (int(task.n_bins), bool(uniform), edges, n_edges, stride, base, origin, scale)


def encode(hitch, goal, dist, task: TaskConfig) -> np.ndarray:
    """(n, k) memes active at each observation under the task's encoding (compiled); the
    paper's grid gives :func:`state_index` as its one column."""
    shape, (h, g, d) = _flat(hitch, goal, dist)
    states = np.empty((h.shape[0], task.memes_per_step), np.int64)
    _encode_kernel(h, g, d, encoding_args(task), states)
    return states


def observed_states(hitch, goal, dist, task: TaskConfig) -> np.ndarray:
    """The engine's states: (n,) for an encoding of one tiling, (n, k) for several."""
    if task.encoding.default:
        return state_index(hitch, goal, task.n_bins)
    st = encode(hitch, goal, dist, task)
    return st[:, 0] if st.shape[1] == 1 else st


def steer_command(actions: np.ndarray, task: TaskConfig) -> np.ndarray:
    """Bicycle-equivalent steering angle (rad) of discrete actions (0 = left, 1 = right)."""
    return np.where(np.asarray(actions) == LEFT, task.steer_rad, -task.steer_rad)


def random_tables(rng: Rng, shape: tuple[int, ...]) -> np.ndarray:
    """Policy tables with each action drawn left/right with probability 1/2 (int8 0/1)."""
    return (uniform(rng, shape) < 0.5).astype(np.int8)


def sample_start(rng: Rng, shape: tuple[int, ...], task: TaskConfig) -> tuple[np.ndarray, np.ndarray]:
    """Start (goal angle, hitch angle) in rad: U(-15, 15) deg and U(-45, 45) deg by default.

    ``rng`` is a Generator, or per-run :class:`~memetic_mj.rng.RunRngs` with shape[0] runs.
    """
    u = uniform(rng, (*shape, 2))
    g = np.radians(task.start_goal_angle_deg) * (2 * u[..., 0] - 1)
    h = np.radians(task.start_hitch_angle_deg) * (2 * u[..., 1] - 1)
    return g, h


def start_pose(goal: np.ndarray, hitch: np.ndarray, geom: Geometry, task: TaskConfig) -> Pose:
    """Place rigs so their trailer rear is ``start_distance_m`` from the goal at the given angles.

    The trailer points along +x (so the rig backs towards -x); the goal is at the origin.
    """
    goal, hitch = np.asarray(goal, float), np.asarray(hitch, float)
    d = task.start_distance_m
    rear = np.stack([d * np.cos(goal), d * np.sin(goal)], axis=-1)
    trailer_yaw = np.zeros_like(goal)
    truck_yaw = hitch + trailer_yaw
    hx = rear[..., 0] + geom.trailer_length_m + geom.rear_overhang_m
    hy = rear[..., 1]
    axle = np.stack([hx + geom.hitch_offset_m * np.cos(truck_yaw), hy + geom.hitch_offset_m * np.sin(truck_yaw)], axis=-1)
    return Pose(axle, truck_yaw, trailer_yaw)


def classify_one(hitch, goal, dist, max_hitch, max_goal, radius):  # pragma: no cover - compiled
    """The outcome code of one rig (:func:`classify`), for compiled code."""
    if dist <= radius:
        return _SUCCESS
    if abs(hitch) > max_hitch:
        return _JACKKNIFE
    if abs(goal) > max_goal:
        return _MISSED_GOAL
    return _RUNNING


classify_one = compiled(classify_one, inline=True)


def _classify_kernel(hitch, goal, dist, max_hitch, max_goal, radius, out):  # pragma: no cover - compiled
    for i in range(dist.shape[0]):
        out[i] = classify_one(hitch[i], goal[i], dist[i], max_hitch, max_goal, radius)


_classify_kernel = compiled(_classify_kernel)


def classify(hitch: np.ndarray, goal: np.ndarray, dist: np.ndarray, task: TaskConfig) -> np.ndarray:
    """Outcome code of each rig's current state; success takes precedence over failure, a
    jackknife over a missed goal."""
    shape, (h, g, d) = _flat(hitch, goal, dist)
    out = np.empty(d.shape, dtype=np.int8)
    max_h, max_g = math.radians(task.max_hitch_angle_deg), math.radians(task.max_goal_angle_deg)
    _classify_kernel(h, g, d, max_h, max_g, float(task.goal_radius_m), out)
    return out.reshape(shape)


def trial_outcome(hitch, goal, dist, task: TaskConfig, t=None, diverged=None) -> np.ndarray:
    """Outcome of each rig's trial as it stands: :func:`classify`, then a diverged simulation is
    a DIVERGED failure whatever it looks like, and a trial still running after ``t`` >=
    ``task.max_steps`` control steps is CAPPED. ``t``/``diverged`` may be left out when no rig
    can be capped or diverged yet."""
    return apply_limits(classify(hitch, goal, dist, task), task, t, diverged)


def apply_limits(out: np.ndarray, task: TaskConfig, t=None, diverged=None) -> np.ndarray:
    """The second half of :func:`trial_outcome`, on :func:`classify` codes ``out`` (in place)."""
    if diverged is not None:
        out[diverged] = _DIVERGED
    if t is not None:
        out[(np.asarray(t) >= task.max_steps) & (out == _RUNNING)] = _CAPPED
    return out


def classify_args(task: TaskConfig) -> tuple[float, float, float, int]:
    """The task's limits as the compiled observation (:func:`classify_one`) takes them."""
    return (
        math.radians(task.max_hitch_angle_deg),
        math.radians(task.max_goal_angle_deg),
        float(task.goal_radius_m),
        int(task.n_bins),
    )
