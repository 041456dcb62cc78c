"""dm-control environment for trailer backing (one rig), for users' own learners.

    from memetic_mj.rig import dmc
    env = dmc.load(seed=0)                      # discrete actions: 0 = left, 1 = right
    ts = env.reset()
    while not ts.last():
        ts = env.step(policy(ts.observation["hitch_angle"], ts.observation["goal_angle"]))

Observations are the paper's two angles (rad): ``hitch_angle`` and ``goal_angle``. The reward is
the binary success signal: 1 on the step that reaches the goal, else 0. A success or failure
ends the episode with discount 0; the step cap ends it by time limit (discount 1). With
``discrete=False`` the action is the bicycle-equivalent steering angle in rad, within
+-``steer_deg``.

The task uses exactly the functions the batched engine uses (:mod:`memetic_mj.rig.task` for
observation, discretization, start states and termination; :mod:`memetic_mj.rig.physics` for placing
the rig and commanding its wheels), so both drive the same rig the same way.
"""

from __future__ import annotations

import collections
import copy
from collections.abc import Iterable

import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper as dm_wrapper
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from memetic_mj.config import TaskConfig
from memetic_mj.rig.physics import model_layout_geometry, wheel_commands, write_start, yaw_from_xmat
from memetic_mj.rig.task import (
    Outcome,
    classify,
    encode,
    goal_angle,
    goal_distance,
    hitch_angle,
    sample_start,
    start_pose,
    state_index,
    steer_command,
)


class Physics(dm_mujoco.Physics):
    """Named, read-only accessors of the rig; no index arithmetic in the task."""

    def step(self, nstep: int = 1) -> None:
        """``nstep`` plain ``mj_step`` calls, then the position and velocity stages at the new state.

        This is what the batched backend's ``Batch.step(stage=mjSTAGE_VEL)`` computes. dm_control's
        legacy stepping would instead run the first substep after a reset on actuator
        transmissions computed with actuation disabled, a different trajectory.
        """
        import mujoco

        with self.check_invalid_state():
            mujoco.mj_step(self.model.ptr, self.data.ptr, nstep)
            mujoco.mj_step1(self.model.ptr, self.data.ptr)

    def truck_yaw(self) -> float:
        return float(yaw_from_xmat(self.named.data.xmat["truck"]))

    def trailer_yaw(self) -> float:
        return float(yaw_from_xmat(self.named.data.xmat["trailer"]))

    def trailer_rear(self) -> np.ndarray:
        return self.named.data.site_xpos["trailer_rear"][:2].copy()

    def hitch_angle(self) -> float:
        return float(hitch_angle(self.truck_yaw(), self.trailer_yaw()))

    def goal_angle(self) -> float:
        return float(goal_angle(self.trailer_rear(), self.trailer_yaw()))

    def trailer_rear_to_goal(self) -> float:
        """Distance from the trailer's rear to the goal (m)."""
        return float(goal_distance(self.trailer_rear()))


class TrailerBacking(base.Task):
    """Back the trailer's rear into the goal, seeing only the hitch and goal angles."""

    def __init__(
        self,
        task: TaskConfig,
        discrete: bool = True,
        seed: int | np.random.Generator | None = None,
        starts: Iterable[tuple[float, float]] | None = None,
    ):
        self.config = task
        self.discrete = discrete
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self._starts = iter(starts) if starts is not None else None
        self._model, self.layout, self.geom = model_layout_geometry(task)
        self.outcome = Outcome.RUNNING
        super().__init__(random=int(self.rng.integers(2**31)))

    def initialize_episode(self, physics: Physics) -> None:
        if self._starts is not None:
            goal, hitch = (np.array([v]) for v in next(self._starts))
        else:
            goal, hitch = sample_start(self.rng, (1,), self.config)
        pose = start_pose(goal, hitch, self.geom, self.config)
        write_start(physics.data.qpos[None], physics.data.qvel[None], pose, self.layout, self.geom, self.config)
        physics.data.ctrl[list(self.layout.ctrl)] = wheel_commands(np.zeros(1), self.geom, self.config)[0]
        self.outcome = Outcome.RUNNING

    def action_spec(self, physics: Physics):
        if self.discrete:
            return specs.DiscreteArray(num_values=2, dtype=np.int64, name="steer_left0_right1")
        s = self.config.steer_rad
        return specs.BoundedArray((), np.float64, -s, s, name="steer_rad")

    def check_action(self, action) -> np.ndarray:
        """``action`` as a 1-element array, if it lies in :meth:`action_spec`'s space; a
        ValueError naming the action and the space otherwise (never an ``assert``)."""
        a = np.asarray(action)
        if self.discrete:
            ok = a.shape in ((), (1,)) and a.dtype.kind in "iu" and int(a.reshape(-1)[0]) in (0, 1)
            if not ok:
                raise ValueError(f"action {action!r} is outside the action space: one integer, 0 (steer left) or 1 (right)")
            return a.reshape(1).astype(np.int64)
        s = self.config.steer_rad
        ok = a.shape in ((), (1,)) and a.dtype.kind in "iuf" and np.isfinite(a).all() and abs(float(a.reshape(-1)[0])) <= s
        if not ok:
            raise ValueError(
                f"action {action!r} is outside the action space: one finite steering angle in [-{s:.6g}, {s:.6g}] rad"
            )
        return a.reshape(1).astype(float)

    def before_step(self, action, physics: Physics) -> None:
        a = self.check_action(action)
        steer = steer_command(a, self.config) if self.discrete else a
        physics.data.ctrl[list(self.layout.ctrl)] = wheel_commands(steer, self.geom, self.config)[0]

    def get_observation(self, physics: Physics):
        return collections.OrderedDict(hitch_angle=np.float64(physics.hitch_angle()), goal_angle=np.float64(physics.goal_angle()))

    def state_index(self, observation) -> int:
        """The 64-state cell of an observation (the policy tables' index), on the paper's grid;
        an encoding that also cuts the distance to the goal, or votes, needs more than the two
        angles the task observes (:func:`memetic_mj.rig.task.encode` takes all three)."""
        h, g, task = observation["hitch_angle"], observation["goal_angle"], self.config
        if task.encoding.default:
            return int(state_index(h, g, task.n_bins))
        tl = task.encoding.tilings(task)
        if tl.k > 1 or tl.n_edges[:, 2].any():
            raise ValueError(
                f"state_index is one meme of the two observed angles; this task's encoding {task.encoding.label()} "
                "has several a step or cuts the distance to the goal: call memetic_mj.rig.task.encode(hitch, goal, "
                "distance, task) for its memes"
            )
        return int(encode(h, g, 0.0, task)[0, 0])

    def _classify(self, physics: Physics) -> Outcome:
        out = classify(
            np.array([physics.hitch_angle()]),
            np.array([physics.goal_angle()]),
            np.array([physics.trailer_rear_to_goal()]),
            self.config,
        )
        return Outcome(int(out[0]))

    def get_reward(self, physics: Physics) -> float:
        return 1.0 if self._classify(physics) == Outcome.SUCCESS else 0.0

    def get_termination(self, physics: Physics):
        self.outcome = self._classify(physics)
        return None if self.outcome == Outcome.RUNNING else 0.0


class Environment(control.Environment):
    """dm-control's environment, stricter where the task's specs say so: an action outside
    :meth:`action_spec` is a ValueError before anything moves. As the dm_env contract says (and
    dm-control's environment does), ``step()`` on a fresh environment, or after the episode's
    last time step, ignores its action and starts a new episode, returning its FIRST time step."""

    def step(self, action):
        if self._reset_next_step:
            return self.reset()  # the dm_env contract: the action is ignored
        self._task.check_action(action)
        return super().step(action)


def load(
    task: TaskConfig | None = None,
    discrete: bool = True,
    seed: int | np.random.Generator | None = None,
    starts: Iterable[tuple[float, float]] | None = None,
    regime=None,
) -> control.Environment:
    """A ``control.Environment`` for the task (defaults: :class:`TaskConfig`), in ``regime`` (a
    :class:`~memetic_mj.config.Regime`, a dict of settings or ``"K=V,..."`` text; it joins the
    task's own)."""
    task = (task or TaskConfig()).validate().in_regime(regime)
    model, layout, _ = model_layout_geometry(task)
    physics = Physics.from_model(dm_wrapper.MjModel(copy.copy(model)))
    return Environment(
        physics,
        TrailerBacking(task, discrete=discrete, seed=seed, starts=starts),
        time_limit=task.max_steps * task.control_period_s,
        control_timestep=task.control_period_s,
    )
