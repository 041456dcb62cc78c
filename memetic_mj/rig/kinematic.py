"""Kinematic truck-trailer model: the baseline the physics is validated against, and a fast backend.

State per rig: truck rear-axle centre (x, y), truck heading theta0, trailer heading theta1. With
speed v along the truck's heading (v < 0 when backing), bicycle-equivalent steer phi, wheelbase L,
hitch offset M behind the rear axle and trailer length D (hitch to trailer axle), rolling without
side slip gives

    x' = v cos(theta0),  y' = v sin(theta0),  theta0' = omega = v tan(phi) / L,
    theta1' = (v sin(beta) - M omega cos(beta)) / D,   beta = theta0 - theta1   (hitch angle).

M = 0 is the on-axle hitch. Steer is constant over a control step, so the truck drives a circular
arc (exact), and the hitch angle obeys the autonomous equation

    beta' = a + b sin(beta) + c cos(beta),   a = omega, b = -v / D, c = M omega / D.

With u = tan(beta / 2) this is the constant-coefficient Riccati equation
u' = A u^2 + B u + C (A = (a - c) / 2, B = b, C = (a + c) / 2), whose flow is linear in
projective coordinates: (sin(beta/2), cos(beta/2)) evolves by the 2x2 matrix
exp(t [[B/2, C], [-A, -B/2]]) = cosh(k t) I + sinh(k t) / k [[B/2, C], [-A, -B/2]],
k^2 = (b^2 + c^2 - a^2) / 4 (cos / sin where k^2 < 0, a series near 0). So the step is *exact*
(:func:`kinematic_step`, integrator "exact"), with no branch at beta = pi and none where omega
-> 0. The classical RK4 on ``substeps`` substeps of the first wave stays as integrator "rk4".

:class:`KinematicBackend` runs the exact step in compiled kernels (numba) over rig slots. The
two actions steer at fixed angles, so each action's arc and hitch-flow matrix are constants
computed once; a step is then a handful of multiply-adds, one atan2 and one sqrt per rig, and
the observation one atan2 and one sqrt more (see README, "Performance").
"""

from __future__ import annotations

import math

import numpy as np

from memetic_mj.config import TaskConfig
from memetic_mj.jit import compiled
from memetic_mj.rig.geometry import Geometry, build_geometries, stack_geometries
from memetic_mj.rig.observers import Observable
from memetic_mj.rig.task import (
    Pose,
    classify,
    classify_args,
    classify_one,
    encode_one,
    encoding_args,
    observe,
    observed_states,
    steer_command,
    trailer_rear_xy,
)

INTEGRATORS = ("exact", "rk4")
_SERIES = 1e-4  # |k^2 t^2| below which cosh / sinh use their Taylor series (error < 1e-18)


def hitch_flow_matrix(omega, v: float, dt: float, geom: Geometry) -> np.ndarray:
    """The (..., 2, 2) matrix that maps (sin(beta/2), cos(beta/2)) at t to a vector along
    (sin(beta/2), cos(beta/2)) at t + dt, for yaw rates ``omega`` (rad/s) at speed ``v``."""
    omega = np.asarray(omega, float)
    d, m = geom.trailer_length_m, geom.hitch_offset_m
    a, b, c = omega, np.full_like(omega, -v / d), m * omega / d
    big_a, big_b, big_c = 0.5 * (a - c), b, 0.5 * (a + c)
    z = 0.25 * (b * b + c * c - a * a) * dt * dt  # (k dt)^2
    small = np.abs(z) < _SERIES
    zs = np.where(small, 1.0, np.abs(z))
    r = np.sqrt(zs)
    ch = np.where(small, 1 + z / 2 + z * z / 24, np.where(z > 0, np.cosh(r), np.cos(r)))
    sh = dt * np.where(small, 1 + z / 6 + z * z / 120, np.where(z > 0, np.sinh(r), np.sin(r)) / r)
    return np.stack([np.stack([ch + sh * big_b / 2, sh * big_c], -1), np.stack([-sh * big_a, ch - sh * big_b / 2], -1)], -2)


def _exact_hitch(beta, omega, v, dt, geom):
    e = hitch_flow_matrix(omega, v, dt, geom)
    p0, q0 = np.sin(beta / 2), np.cos(beta / 2)
    p = e[..., 0, 0] * p0 + e[..., 0, 1] * q0
    q = e[..., 1, 0] * p0 + e[..., 1, 1] * q0
    return beta + 2 * np.arctan2(q0 * p - p0 * q, q0 * q + p0 * p)


def kinematic_step(
    state: np.ndarray,
    steer_rad: np.ndarray,
    speed_mps: float,
    dt_s: float,
    geom: Geometry,
    substeps: int = 4,
    integrator: str = "exact",
) -> np.ndarray:
    """Advance states (..., 4) = (x, y, theta0, theta1) by ``dt_s`` at signed speed ``speed_mps``.

    ``integrator`` "exact" solves the hitch angle in closed form; "rk4" integrates theta1 with
    classical RK4 on ``substeps`` substeps (the first wave's model). The arc is exact in both."""
    x, y, th0, th1 = state[..., 0], state[..., 1], state[..., 2], state[..., 3]
    v = speed_mps
    omega = v * np.tan(steer_rad) / geom.wheelbase_m
    half = 0.5 * omega * dt_s
    chord = v * dt_s * np.sinc(half / np.pi)  # exact arc: chord length along the mean heading
    x_new = x + chord * np.cos(th0 + half)
    y_new = y + chord * np.sin(th0 + half)
    th0_new = th0 + omega * dt_s
    if integrator == "exact":
        th1_new = th0_new - _exact_hitch(th0 - th1, omega, v, dt_s, geom)
    elif integrator == "rk4":
        th1_new = _rk4_trailer(th0, th1, omega, v, dt_s, geom, substeps)
    else:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    return np.stack([x_new, y_new, th0_new, th1_new], axis=-1)


def _rk4_trailer(th0, th1, omega, v, dt_s, geom, substeps):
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
    return a


def pose_to_state(pose: Pose) -> np.ndarray:
    return np.concatenate([pose.rear_axle_xy, pose.truck_yaw[..., None], pose.trailer_yaw[..., None]], axis=-1).astype(float)


def state_to_pose(state: np.ndarray) -> Pose:
    return Pose(state[..., :2], state[..., 2], state[..., 3])


# -- compiled kernels of the exact step -------------------------------------------------------
# Slot state, one row per rig: x, y, theta0, theta1, cos(theta0), sin(theta0), sin(beta/2),
# cos(beta/2) (the last two normalized). Per-action constants, one row per action: dtheta0,
# the arc's displacement (X, Y) in the truck's frame at the step's start, cos and sin of
# dtheta0, and the hitch-flow matrix (4 entries).

_X, _Y, _TH0, _TH1, _C0, _S0, _P, _Q = range(8)
_NCOLS = 8


def step_one(st, i, kb):  # pragma: no cover - compiled; tested through the backend
    """Advance rig ``i`` (a row of the slot state ``st``) one control step with its action's
    constants ``kb`` (a row of :func:`action_constants`)."""
    c0, s0 = st[i, _C0], st[i, _S0]
    st[i, _X] += c0 * kb[1] - s0 * kb[2]
    st[i, _Y] += s0 * kb[1] + c0 * kb[2]
    st[i, _C0] = c0 * kb[3] - s0 * kb[4]
    st[i, _S0] = s0 * kb[3] + c0 * kb[4]
    p0, q0 = st[i, _P], st[i, _Q]
    p = kb[5] * p0 + kb[6] * q0
    q = kb[7] * p0 + kb[8] * q0
    r = 1.0 / math.sqrt(p * p + q * q)
    p *= r
    q *= r
    beta = st[i, _TH0] - st[i, _TH1] + 2.0 * math.atan2(q0 * p - p0 * q, q0 * q + p0 * p)
    st[i, _TH0] += kb[0]
    st[i, _TH1] = st[i, _TH0] - beta
    st[i, _P], st[i, _Q] = p, q


step_one = compiled(step_one, inline=True)


def _step_kernel(st, ids, actions, k, build):  # pragma: no cover - compiled; tested through the backend
    for j in range(ids.shape[0]):
        i = ids[j]
        step_one(st, i, k[build[i], actions[j]])  # this rig's build's constants for its action


_step_kernel = compiled(_step_kernel)


def observe_one(st, i, m, d):  # pragma: no cover - compiled
    """(hitch angle, goal angle, goal distance) of rig ``i`` of the slot state ``st``, whose build
    has hitch offset ``m`` and trailer back ``d`` (length + rear overhang)."""
    two_pi = 2.0 * math.pi
    c0, s0, p, q = st[i, _C0], st[i, _S0], st[i, _P], st[i, _Q]
    cb, sb = q * q - p * p, 2.0 * p * q  # cos, sin of the hitch angle
    c1, s1 = c0 * cb + s0 * sb, s0 * cb - c0 * sb  # trailer heading
    dx = -(st[i, _X] - m * c0 - d * c1)  # trailer rear -> goal (the origin)
    dy = -(st[i, _Y] - m * s0 - d * s1)
    y = st[i, _TH0] - st[i, _TH1] + math.pi
    # task.wrap_angle exactly: y % 2pi is y itself on [0, 2pi), so skip the fmod there
    hitch = (y if 0.0 <= y < two_pi else y % two_pi) - math.pi
    goal = math.atan2(s1 * dx - c1 * dy, -c1 * dx - s1 * dy)  # from the rearward spine
    return hitch, goal, math.sqrt(dx * dx + dy * dy)


observe_one = compiled(observe_one, inline=True)


def _observe_kernel(st, ids, hitch_offset, back, build, hitch, goal, dist):  # pragma: no cover - compiled
    for j in range(ids.shape[0]):
        i = ids[j]
        hitch[j], goal[j], dist[j] = observe_one(st, i, hitch_offset[build[i]], back[build[i]])  # this rig's build


_observe_kernel = compiled(_observe_kernel)


def observe_state_one(st, i, m, d, limits, enc, states, j):  # pragma: no cover - compiled
    """The outcome code of rig ``i`` (:func:`observe_one`, classified); its active memes go to
    row ``j`` of ``states`` (:func:`memetic_mj.rig.task.encode_one`)."""
    h, g, dist = observe_one(st, i, m, d)
    encode_one(h, g, dist, enc, states, j)
    return classify_one(h, g, dist, limits[0], limits[1], limits[2])


observe_state_one = compiled(observe_state_one, inline=True)


def _observe_states_kernel(st, ids, hitch_offset, back, build, limits, enc, out, states):  # pragma: no cover
    for j in range(ids.shape[0]):
        i = ids[j]
        out[j] = observe_state_one(st, i, hitch_offset[build[i]], back[build[i]], limits, enc, states, j)


_observe_states_kernel = compiled(_observe_states_kernel)


def _start_kernel(st, ids, goal, hitch, build, trailer, overhang, hitch_offset, d):  # pragma: no cover - compiled
    """Rigs ``ids`` at their trials' start (:func:`memetic_mj.rig.task.start_pose`, then the slot
    state of :meth:`KinematicBackend.reset`), from the goal and hitch angles, with the same
    operations in the same order: each rig's build's constants."""
    for j in range(ids.shape[0]):
        i = ids[j]
        b = build[i]
        g = goal[j]
        rear_x, rear_y = d * math.cos(g), d * math.sin(g)
        th1 = 0.0
        th0 = hitch[j] + th1
        hx = rear_x + trailer[b] + overhang[b]
        st[i, _X] = hx + hitch_offset[b] * math.cos(th0)
        st[i, _Y] = rear_y + hitch_offset[b] * math.sin(th0)
        st[i, _TH0], st[i, _TH1] = th0, th1
        st[i, _C0], st[i, _S0] = math.cos(th0), math.sin(th0)
        half_beta = 0.5 * (th0 - th1)
        st[i, _P], st[i, _Q] = math.sin(half_beta), math.cos(half_beta)


_start_kernel = compiled(_start_kernel)


def action_constants(task: TaskConfig, geom: Geometry, n_actions: int = 2) -> np.ndarray:
    """(n_actions, 9) per-action constants of the compiled exact step (see the kernels)."""
    v, dt = -task.speed_mps, task.control_period_s
    steer = steer_command(np.arange(n_actions), task)
    omega = v * np.tan(steer) / geom.wheelbase_m
    dth = omega * dt
    half = 0.5 * dth
    chord = v * dt * np.sinc(half / np.pi)
    e = hitch_flow_matrix(omega, v, dt, geom).reshape(n_actions, 4)
    return np.column_stack([dth, chord * np.cos(half), chord * np.sin(half), np.cos(dth), np.sin(dth), e])


class KinematicBackend(Observable):
    """N rigs of the kinematic model, one control step per :meth:`step`.

    Integrator "exact" (the default) runs the compiled exact step; "rk4" the first wave's
    NumPy RK4 (``task.kinematic_substeps`` substeps), kept for comparisons.

    A fleet of robots of different build (``task.fleet``) gives each slot the build of the
    trial it runs (:meth:`set_builds`, before its reset): the kernels read each rig's
    constants through its build index (0 for every slot of a fleet of identical robots)."""

    name = "kinematic"

    def __init__(self, task: TaskConfig, geom: Geometry):
        self.task, self.geom = task, geom
        self.builds = build_geometries(task, geom)
        self.exact = task.kinematic_integrator == "exact"
        self._st = np.zeros((0, _NCOLS))
        self._slot_build = np.zeros(0, dtype=np.int64)
        self._k = np.stack([action_constants(task, g) for g in self.builds])  # (builds, actions, 9)
        self._hitch = np.array([g.hitch_offset_m for g in self.builds])
        self._back = np.array([g.trailer_length_m + g.rear_overhang_m for g in self.builds])
        *limits, self._nb = classify_args(task)
        self._limits = np.array(limits)
        self._enc = encoding_args(task)
        # per build, for reset_at_start: start_pose adds these two one after the other
        self._trailer = np.array([g.trailer_length_m for g in self.builds])
        self._overhang = np.array([g.rear_overhang_m for g in self.builds])

    def set_builds(self, ids: np.ndarray, builds: np.ndarray) -> None:
        """Slots ``ids`` hold rigs of builds ``builds`` (indices into :attr:`builds`) from now on."""
        self._slot_build[ids] = builds

    def geometry_of(self, ids: np.ndarray) -> Geometry:
        """The geometry of rigs ``ids`` (the model's, or per-rig arrays for a mixed fleet)."""
        return self.geom if len(self.builds) == 1 else stack_geometries(self.builds, self._slot_build[ids])

    @property
    def state(self) -> np.ndarray:
        """(N, 4) states (x, y, theta0, theta1), read-only (rigs move by :meth:`reset`/:meth:`step`)."""
        v = self._st[:, :4]
        v.flags.writeable = False
        return v

    def allocate(self, n: int) -> None:
        """A fleet of ``n`` rig slots (their states are undefined until reset)."""
        if len(self._st) != n:
            self._st = np.zeros((n, _NCOLS))
            self._slot_build = np.zeros(n, dtype=np.int64)

    def reset(self, ids: np.ndarray, pose: Pose) -> None:
        """Put rigs ``ids`` at ``pose``; every other rig is untouched."""
        self._set(ids, pose_to_state(pose))
        self._notify("on_reset", ids)

    def reset_at_start(self, ids: np.ndarray, goal: np.ndarray, hitch: np.ndarray) -> None:
        """:meth:`reset` of rigs ``ids`` to ``start_pose(goal, hitch, ...)`` (each rig's build's
        geometry), in one compiled pass (the engine's start of trials): the same states, bit for
        bit, without the Pose in between."""
        ids = np.ascontiguousarray(ids, np.int64)
        goal, hitch = np.ascontiguousarray(goal, float), np.ascontiguousarray(hitch, float)
        d = float(self.task.start_distance_m)
        _start_kernel(self._st, ids, goal, hitch, self._slot_build, self._trailer, self._overhang, self._hitch, d)
        self._notify("on_reset", ids)

    def _set(self, ids, s4: np.ndarray) -> None:
        half_beta = 0.5 * (s4[:, 2] - s4[:, 3])
        self._st[ids] = np.column_stack([s4, np.cos(s4[:, 2]), np.sin(s4[:, 2]), np.sin(half_beta), np.cos(half_beta)])

    def observe(self, ids: np.ndarray):
        """(trailer rear xy, truck yaw, trailer yaw) of rigs ``ids``."""
        st = self._st[ids, :4]
        pose = state_to_pose(st)
        return trailer_rear_xy(pose, self.geometry_of(ids)), st[:, 2], st[:, 3]

    def observe_task(self, ids: np.ndarray):
        """(hitch angle, goal angle, goal distance) of rigs ``ids``: :func:`memetic_mj.rig.task.observe`
        of :meth:`observe`, computed in one compiled pass (equal to rounding)."""
        if not self.exact:
            return observe(*self.observe(ids))
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        n = len(ids)
        hitch, goal, dist = np.empty(n), np.empty(n), np.empty(n)
        _observe_kernel(self._st, ids, self._hitch, self._back, self._slot_build, hitch, goal, dist)
        return hitch, goal, dist

    def observe_states(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(outcome codes, discrete states) of rigs ``ids``: :func:`memetic_mj.rig.task.classify` and
        :func:`memetic_mj.rig.task.state_index` of :meth:`observe_task`, in one compiled pass."""
        if not self.exact:
            h, g, d = self.observe_task(ids)
            return classify(h, g, d, self.task), observed_states(h, g, d, self.task)
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        out, states = np.empty(len(ids), dtype=np.int8), np.empty((len(ids), self.task.memes_per_step), dtype=np.int64)
        _observe_states_kernel(self._st, ids, self._hitch, self._back, self._slot_build, self._limits, self._enc, out, states)
        return out, states[:, 0] if states.shape[1] == 1 else states

    def fused_state(self) -> tuple | None:
        """The arrays :func:`memetic_mj.engine.fused.kinematic_steps_kernel` reads and advances (the
        slots' states, the builds' constants, the task's limits), or None where the step is not
        the compiled exact one. Valid until the next :meth:`allocate`."""
        if not self.exact:
            return None
        return (self._st, self._hitch, self._back, self._slot_build, self._limits, self._enc, self._k)

    def step_actions(self, ids: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Advance rigs ``ids`` one control period under discrete ``actions`` (0 left, 1 right)."""
        if not self.exact:
            return self.step(ids, steer_command(actions, self.task))
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        _step_kernel(self._st, ids, actions, self._k, self._slot_build)
        diverged = np.zeros(len(ids), dtype=bool)
        self._notify("on_step", ids, diverged)
        return diverged

    def step(self, ids: np.ndarray, steer_rad: np.ndarray) -> np.ndarray:
        """Advance rigs ``ids`` one control period at any steer; returns a diverged flag per rig (never here)."""
        t = self.task
        new = kinematic_step(
            self._st[ids, :4],
            steer_rad,
            -t.speed_mps,
            t.control_period_s,
            self.geometry_of(ids),
            t.kinematic_substeps,
            t.kinematic_integrator,
        )
        self._set(ids, new)
        diverged = np.zeros(len(ids), dtype=bool)
        self._notify("on_step", ids, diverged)
        return diverged
