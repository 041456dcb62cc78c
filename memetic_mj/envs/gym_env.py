"""Gymnasium environments of the trailer-backing task (the optional ``[gym]`` extra).

* :class:`TruckTrailerEnv` - one rig; ``Discrete(2)`` actions (0 = steer left, 1 = right, the
  paper's two commands); observation ``Box`` of (hitch angle, goal angle) in rad, or the 64-state
  index (``Discrete(64)``) with ``discrete_obs=True``. Reward +1 on success and -1 on failure,
  at the end; 0 otherwise. ``terminated`` on success or failure (jackknife, missed goal, a
  diverged simulation), ``truncated`` at ``task.max_steps`` control steps (reward 0).
  ``info["outcome"]`` names how the trial stands. ``render_mode="rgb_array"`` renders the
  MuJoCo rig offscreen, as ``memetic-mj render`` does (a kinematic rig is drawn at its pose).
* :class:`TruckTrailerVectorEnv` - N rigs on one batched backend (not N copies), for
  ``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``. Its autoreset
  mode is ``NEXT_STEP`` (``metadata["autoreset_mode"]``): the step after an episode ends resets
  that sub-environment and returns its first observation, with reward 0 and no termination.
  Sub-environment i seeded with ``seed`` behaves exactly as a single environment seeded with
  ``seed + i``.

Both use the task's shared definitions (:mod:`memetic_mj.rig.task`), like the trials engine
and the dm-control environment.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from memetic_mj.config import ConfigError, TaskConfig
from memetic_mj.learners import load_config
from memetic_mj.rig import make_backend
from memetic_mj.rig.task import Outcome, Pose, observe, observed_states, sample_start, start_pose, steer_command, trial_outcome

OUTCOME_NAMES = {int(o): o.name.lower() for o in Outcome}
_FAILED = (Outcome.JACKKNIFE, Outcome.MISSED_GOAL, Outcome.DIVERGED)


def _render_settings(render_mode, width, height, task: TaskConfig) -> tuple[int, int]:
    """Checked render settings: a known mode, and a frame size of positive integers that fits
    the model's offscreen buffer (a ValueError naming the bad value otherwise)."""
    modes = TruckTrailerEnv.metadata["render_modes"]
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"render_mode must be None or one of {modes}, got {render_mode!r}")
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name} must be a positive integer (pixels), got {v!r}")
    if render_mode is not None:
        from memetic_mj.rig.frames import check_frame_size
        from memetic_mj.rig.physics import model_layout_geometry

        try:
            check_frame_size(model_layout_geometry(task)[0], int(width), int(height))
        except ConfigError as exc:
            raise ValueError(str(exc).replace("--size ", "render size ")) from None
    return int(width), int(height)


def _task(config, regime=None) -> TaskConfig:
    """The task of ``config`` (None, a TaskConfig or a TOML file) in ``regime`` (None, a Regime, a
    dict of settings or ``"K=V,..."`` text), which joins the config's own."""
    if config is None:
        task = TaskConfig().validate()
    elif isinstance(config, TaskConfig):
        task = config.validate()
    else:
        task = load_config(config).task
    return task.in_regime(regime)


class _Rigs:
    """N rigs of one backend with the bookkeeping both environments share."""

    def __init__(self, n: int, backend: str, task: TaskConfig, discrete_obs: bool, threads: int | None, record: bool):
        self.n, self.task, self.discrete_obs, self.record = n, task, discrete_obs, record
        self.backend = make_backend(backend, task, threads=threads)
        self.backend.allocate(n)
        self.t = np.zeros(n, dtype=np.int64)
        self.paths: list[list[np.ndarray]] = [[] for _ in range(n)]

    def observation_space(self):
        if self.discrete_obs and self.task.memes_per_step > 1:  # an encoding of k tilings: its k active memes
            return spaces.MultiDiscrete(np.full(self.task.memes_per_step, self.task.n_states))
        if self.discrete_obs:
            return spaces.Discrete(self.task.n_states)
        return spaces.Box(-np.pi, np.pi, shape=(2,), dtype=np.float64)

    def reset(self, ids: np.ndarray, rngs: list[np.random.Generator]):
        goal, hitch = np.zeros(len(ids)), np.zeros(len(ids))
        for k, g in enumerate(rngs):  # each sub-environment draws from its own generator
            gg, hh = sample_start(g, (1,), self.task)
            goal[k], hitch[k] = gg[0], hh[0]
        self.backend.reset(ids, start_pose(goal, hitch, self.backend.geom, self.task))
        self.t[ids] = 0
        for i in ids:
            self.paths[i] = []
        return self.observe(ids)[0]

    def observe(self, ids: np.ndarray):
        rear, y0, y1 = self.backend.observe(ids)
        if self.record:  # the trailer-rear path, drawn by render()
            for i, p in zip(ids, np.asarray(rear), strict=True):
                self.paths[i].append(np.array(p))
        hitch, goal, dist = observe(rear, y0, y1)
        if self.discrete_obs:
            obs = observed_states(hitch, goal, dist, self.task)
        else:
            obs = np.stack([hitch, goal], axis=-1).astype(np.float64)
        return obs, hitch, goal, dist

    def step(self, ids: np.ndarray, actions: np.ndarray):
        diverged = self.backend.step(ids, steer_command(np.asarray(actions), self.task))
        self.t[ids] += 1
        obs, hitch, goal, dist = self.observe(ids)
        out = trial_outcome(hitch, goal, dist, self.task, t=self.t[ids], diverged=diverged)
        reward = np.where(out == Outcome.SUCCESS, 1.0, np.where(np.isin(out, _FAILED), -1.0, 0.0))
        terminated = (out != Outcome.RUNNING) & (out != Outcome.CAPPED)
        truncated = out == Outcome.CAPPED
        return obs, reward, terminated, truncated, out

    def frame(self, i: int, renderer) -> np.ndarray:
        """An offscreen frame of rig ``i`` (MuJoCo: its state; kinematic: drawn at its pose)."""
        be = self.backend
        if hasattr(be, "qpos"):
            qpos = be.qpos(np.array([i]))[0]
        else:
            from memetic_mj.rig.physics import model_layout_geometry, write_start

            model, layout, _ = model_layout_geometry(self.task)
            st = be.state[i : i + 1]
            qpos, qvel = model.qpos0.copy()[None], np.zeros((1, model.nv))
            write_start(qpos, qvel, Pose(st[:, :2], st[:, 2], st[:, 3]), layout, be.geom, self.task)
            qpos = qpos[0]
        return renderer.frame(qpos, np.array(self.paths[i]))


class _Renders:
    """rgb_array rendering through one offscreen renderer, made on first use."""

    _renderer = None

    def _frames(self, ids) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from memetic_mj.rig.frames import FrameMaker
            from memetic_mj.rig.physics import model_layout_geometry

            self._renderer = FrameMaker(model_layout_geometry(self.task)[0], *self.size, "follow")
        return np.stack([self.rigs.frame(i, self._renderer) for i in ids])

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class TruckTrailerEnv(_Renders, gym.Env):
    """One rig backing its trailer to the goal (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        backend: str = "kinematic",
        config=None,
        discrete_obs: bool = False,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 352,
        regime=None,
    ):
        self.task = _task(config, regime)
        size = _render_settings(render_mode, width, height, self.task)
        self.rigs = _Rigs(1, backend, self.task, discrete_obs, threads=1, record=render_mode is not None)
        self.observation_space = self.rigs.observation_space()
        self.action_space = spaces.Discrete(2)
        self.render_mode, self.size = render_mode, size
        self._running = False  # between a reset and the end of its episode
        self.metadata = dict(self.metadata, render_fps=int(round(1 / self.task.control_period_s)))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs = self.rigs.reset(np.array([0]), [self.np_random])
        self._running = True
        return obs[0], {"outcome": "running"}

    def step(self, action):
        if not self._running:
            raise RuntimeError(
                "the episode has ended (terminated or truncated): call reset() before step()"
                if self.rigs.t[0] > 0
                else "call reset() before step()"
            )
        if isinstance(action, (bool, np.bool_)) or not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is outside the action space Discrete(2) (0 = steer left, 1 = right)")
        obs, reward, term, trunc, out = self.rigs.step(np.array([0]), np.array([int(action)]))
        self._running = not (bool(term[0]) or bool(trunc[0]))
        return obs[0], float(reward[0]), bool(term[0]), bool(trunc[0]), {"outcome": OUTCOME_NAMES[int(out[0])]}

    def render(self):
        frames = self._frames([0])
        return None if frames is None else frames[0]

    def close(self):
        self._close_renderer()


class TruckTrailerVectorEnv(_Renders, VectorEnv):
    """N rigs on one batched backend, autoreset NEXT_STEP (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        backend: str = "kinematic",
        config=None,
        discrete_obs: bool = False,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 352,
        threads: int | None = None,
        regime=None,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        from memetic_mj.resources import MUJOCO_RIG_BYTES, check_fits

        per_env = (MUJOCO_RIG_BYTES if backend == "mujoco" else 0) + 4096
        check_fits(num_envs * per_env, f"num_envs={num_envs}", "use fewer environments")
        self.num_envs, self.task = num_envs, _task(config, regime)
        size = _render_settings(render_mode, width, height, self.task)
        self.rigs = _Rigs(num_envs, backend, self.task, discrete_obs, threads, record=render_mode is not None)
        self.single_observation_space = self.rigs.observation_space()
        self.single_action_space = spaces.Discrete(2)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode, self.size = render_mode, size
        self._rngs = [seeding.np_random()[0] for _ in range(num_envs)]
        self._ended = np.zeros(num_envs, dtype=bool)
        self._obs = None

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"expected {self.num_envs} seeds, got {len(seeds)}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        ids = np.arange(self.num_envs)
        self._obs = self.rigs.reset(ids, self._rngs)
        self._ended[:] = False
        return self._obs.copy(), {"outcome": np.array(["running"] * self.num_envs)}

    def step(self, actions):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) or actions.dtype.kind not in "iu" or not np.isin(actions, (0, 1)).all():
            raise ValueError(
                f"actions {actions!r} are outside the action space {self.action_space} ({self.num_envs} integers, "
                "each 0 = steer left or 1 = right)"
            )
        n = self.num_envs
        reward, term, trunc = np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        outcome = np.array(["running"] * n, dtype=object)
        again = np.flatnonzero(self._ended)  # NEXT_STEP: ended last step, start over now
        go = np.flatnonzero(~self._ended)
        if go.size:
            obs, r, te, tr, out = self.rigs.step(go, actions[go])
            self._obs[go], reward[go], term[go], trunc[go] = obs, r, te, tr
            outcome[go] = [OUTCOME_NAMES[int(o)] for o in out]
        if again.size:
            self._obs[again] = self.rigs.reset(again, [self._rngs[i] for i in again])
        self._ended = term | trunc
        return self._obs.copy(), reward, term, trunc, {"outcome": outcome.astype(str)}

    def render(self):
        return self._frames(range(self.num_envs))

    def close_extras(self, **kwargs):
        self._close_renderer()
