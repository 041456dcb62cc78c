"""The MuJoCo rig: against the kinematic model (in the spirit of dm_control's lqr_test), the
dm-control task against the batched backend, dm_control-style invariants, divergence."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from memetic_mj.config import ConfigError
from memetic_mj.engine.trials import run_trials
from memetic_mj.learners.base import random_tables
from memetic_mj.rig import dmc
from memetic_mj.rig.kinematic import kinematic_step
from memetic_mj.rig.mujoco_backend import MujocoBackend
from memetic_mj.rig.physics import RigLayout, prepare_model, wheel_commands
from memetic_mj.rig.task import Outcome, Pose, observe, sample_start, start_pose, trailer_rear_xy


@pytest.fixture(scope="module")
def mj(cfg):
    return MujocoBackend(cfg.task, threads=2)


def test_geometry_comes_from_the_model(mj, geom):
    assert mj.geom == geom
    assert (geom.wheelbase_m, geom.hitch_offset_m, geom.trailer_length_m) == pytest.approx((1.0, 0.1, 1.5))


def test_start_state_is_placed_as_configured(mj, cfg):
    g = np.radians([-15.0, 0.0, 10.0])
    h = np.radians([40.0, -45.0, 0.0])
    mj.allocate(3)
    mj.reset(np.arange(3), start_pose(g, h, mj.geom, cfg.task))
    hitch, goal, dist = observe(*mj.observe(np.arange(3)))
    assert_allclose(hitch, h, atol=1e-9)
    assert_allclose(goal, g, atol=1e-9)
    assert_allclose(dist, cfg.task.start_distance_m, atol=1e-9)
    # settled on the ground: the root does not sink or bounce over the first control step
    z0 = mj.qpos()[:, 2].copy()
    mj.step(np.arange(3), np.zeros(3))
    assert_allclose(mj.qpos()[:, 2], z0, atol=2e-4)


@pytest.mark.parametrize("steer_deg", [30.0, -30.0, 0.0])
def test_mujoco_follows_kinematic_model_on_short_horizons(mj, cfg, steer_deg):
    """Constant steering for 1 s from several start states, MuJoCo vs the kinematic ODE."""
    task, geom = cfg.task, mj.geom
    g = np.radians([-10.0, 0.0, 5.0, 12.0])
    h = np.radians([-30.0, 0.0, 20.0, 40.0])
    pose = start_pose(g, h, geom, task)
    mj.allocate(4)
    mj.reset(np.arange(4), pose)
    kin = np.concatenate([pose.rear_axle_xy, pose.truck_yaw[:, None], pose.trailer_yaw[:, None]], axis=1)
    ids = np.arange(4)
    steer = np.full(4, math.radians(steer_deg))
    for _ in range(10):
        mj.step(ids, steer)
        kin = kinematic_step(kin, steer, -task.speed_mps, task.control_period_s, geom)
    rear_m, y0, y1 = mj.observe(ids)
    hm, gm, _ = observe(rear_m, y0, y1)
    rear_k = trailer_rear_xy(Pose(kin[:, :2], kin[:, 2], kin[:, 3]), geom)
    hk, gk, _ = observe(rear_k, kin[:, 2], kin[:, 3])
    assert_allclose(np.degrees(hm), np.degrees(hk), atol=2.0)
    assert_allclose(np.degrees(gm), np.degrees(gk), atol=2.0)
    assert_allclose(rear_m, rear_k, atol=0.03)  # 3 cm over a 0.5 m path


def test_ackermann_commands():
    from memetic_mj.config import TaskConfig
    from memetic_mj.rig.geometry import Geometry

    geom = Geometry(1.0, 0.0, 1.5, 0.0, 0.6, 0.1)
    cmd = wheel_commands(np.radians([30.0, -30.0, 0.0]), geom, TaskConfig())
    r = 1.0 / math.tan(math.radians(30))
    assert_allclose(cmd[0, :2], [math.atan(1 / (r - 0.3)), math.atan(1 / (r + 0.3))])
    assert_allclose(cmd[1, :2], -cmd[0, :2][::-1])
    assert_allclose(cmd[2], [0.0, 0.0, -5.0, -5.0])
    assert_allclose(cmd[0, 2:] / -5.0, [(r - 0.3) / r, (r + 0.3) / r])  # inner wheel slower


def test_dm_control_env_matches_batched_backend(mj, cfg):
    """One definition, two drivers: same start and table -> the same trajectory, bit for bit."""
    table = random_tables(np.random.default_rng(9), (1, 64))[0]
    starts = [(0.1, 0.3), (-0.2, -0.5)]
    env = dmc.load(cfg.task, starts=starts)
    for goal0, hitch0 in starts:
        ts = env.reset()
        traj_env = [(ts.observation["hitch_angle"], ts.observation["goal_angle"])]
        while not ts.last():
            ts = env.step(table[env.task.state_index(ts.observation)])
            traj_env.append((ts.observation["hitch_angle"], ts.observation["goal_angle"]))
        seen = []
        res = run_trials(
            mj,
            table[None],
            np.array([goal0]),
            np.array([hitch0]),
            cfg.task,
            on_step=lambda t, ids, s, a, seen=seen: seen.append(observe(*mj.observe(ids))[:2]),
        )
        hit, gol, _ = observe(*mj.observe(np.array([0])))
        traj_batch = [(float(a[0]), float(b[0])) for a, b in seen] + [(float(hit[0]), float(gol[0]))]
        assert len(traj_env) == res.length[0] + 1
        assert_array_equal(np.array(traj_env), np.array(traj_batch))
        assert env.task.outcome == res.outcome[0]


def test_dm_control_invariants(cfg):
    env = dmc.load(cfg.task, seed=3)
    spec = env.observation_spec()
    assert list(spec) == ["hitch_angle", "goal_angle"]
    rewards, obs_log = [], []
    ts = env.reset()
    steps = 0
    while not ts.last() and steps < 400:
        for k, v in ts.observation.items():
            assert np.isfinite(v) and np.shape(v) == spec[k].shape
        obs_log.append(tuple(ts.observation.values()))
        ts = env.step(steps % 2)
        rewards.append(ts.reward)
        steps += 1
    assert set(rewards) <= {0.0, 1.0}
    assert ts.last() and ts.discount == 0.0  # ended by success or failure, not the cap
    assert env.action_spec().num_values == 2
    # same seed -> identical trajectory
    env2 = dmc.load(cfg.task, seed=3)
    ts2 = env2.reset()
    log2 = []
    for k in range(len(obs_log)):
        log2.append(tuple(ts2.observation.values()))
        ts2 = env2.step(k % 2)
    assert log2 == obs_log
    # continuous steering
    envc = dmc.load(cfg.task, discrete=False, seed=1)
    assert envc.action_spec().maximum == pytest.approx(math.radians(30))
    ts = envc.reset()
    ts = envc.step(np.float64(0.2))
    assert np.isfinite(ts.observation["hitch_angle"])
    p = env.physics
    assert p.trailer_rear_to_goal() > 0 and abs(p.hitch_angle()) < math.pi


def test_every_model_element_is_named(cfg):
    model = prepare_model(cfg.task)
    kinds = {
        mujoco.mjtObj.mjOBJ_BODY: model.nbody,
        mujoco.mjtObj.mjOBJ_JOINT: model.njnt,
        mujoco.mjtObj.mjOBJ_GEOM: model.ngeom,
        mujoco.mjtObj.mjOBJ_SITE: model.nsite,
        mujoco.mjtObj.mjOBJ_ACTUATOR: model.nu,
        mujoco.mjtObj.mjOBJ_CAMERA: model.ncam,
        mujoco.mjtObj.mjOBJ_LIGHT: model.nlight,
    }
    for obj, count in kinds.items():
        start = 1 if obj == mujoco.mjtObj.mjOBJ_BODY else 0  # the world body
        for i in range(start, count):
            assert mujoco.mj_id2name(model, obj, i), f"unnamed {obj.name} {i}"
    assert model.ncam >= 2


def test_only_tires_touch_the_ground(mj, cfg):
    model = mj.model
    data = mujoco.MjData(model)
    tires = {i for i in range(model.ngeom) if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i).endswith("_tire")}
    floor = model.geom("floor").id
    layout = mj.layout
    pose = start_pose(np.array([0.1]), np.array([1.2]), mj.geom, cfg.task)  # a sharp start hitch
    from memetic_mj.rig.physics import write_start

    write_start(data.qpos[None], data.qvel[None], pose, layout, mj.geom, cfg.task)
    half = int(round(2.0 / model.opt.timestep))  # 2 s steering left, 2 s right (the hitch reaches ~130 deg)
    for k in range(2 * half):
        data.ctrl[list(layout.ctrl)] = wheel_commands(np.array([0.5 if k < half else -0.5]), mj.geom, cfg.task)[0]
        mujoco.mj_step(model, data)
        for c in data.contact[: data.ncon]:
            assert {c.geom1, c.geom2} - tires == {floor}, "a non-tire geom is in contact"
    assert data.ncon == 6


def test_divergence_is_a_flagged_failure_and_others_unaffected(cfg):
    task = cfg.task
    rng = np.random.default_rng(4)
    tables = random_tables(rng, (3, 64))
    g, h = sample_start(rng, (3,), task)
    clean = run_trials(MujocoBackend(task, threads=1), tables, g, h, task, cfg.rl)
    mj = MujocoBackend(task, threads=1)

    def sabotage(t, ids, states, actions):
        if t == 3:
            mj._qvel[1] = 1e12  # blow sim 1 up at its next step

    res = run_trials(mj, tables, g, h, task, cfg.rl, on_step=sabotage)
    assert res.outcome[1] == Outcome.DIVERGED and res.length[1] == 4
    keep = [0, 2]
    assert_array_equal(res.outcome[keep], clean.outcome[keep])
    assert_array_equal(res.length[keep], clean.length[keep])
    assert_allclose(res.traces[keep], clean.traces[keep])


def test_thread_count_does_not_change_results(cfg):
    task = cfg.task
    rng = np.random.default_rng(8)
    tables = random_tables(rng, (6, 64))
    g, h = sample_start(rng, (6,), task)
    a = run_trials(MujocoBackend(task, threads=1), tables, g, h, task)
    b = run_trials(MujocoBackend(task, threads=2), tables, g, h, task)
    assert_array_equal(a.outcome, b.outcome)
    assert_array_equal(a.length, b.length)


def test_a_reset_without_its_forward_pass_changes_nothing_the_physics_reads(cfg, monkeypatch):
    """The backend resets slots by writing their default state rows, without the Batch's reset
    and its forward pass (the state is written and settled next): a stream of trials, many
    resets of used slots among them, ends in the same states, bit for bit, as with the Batch's
    full reset."""
    from memetic_mj.engine.random_client import RandomTableStream
    from memetic_mj.engine.trials import Engine

    def run():
        mj = MujocoBackend(cfg.task, threads=2)
        stats = Engine(mj, cfg.task, 12).run([RandomTableStream(cfg, 12, np.random.default_rng(3))], max_control_steps=300)
        return mj.qpos(), mj.qvel(), np.asarray(mj.batch.warning).copy(), stats.trials

    qpos, qvel, warn, trials = run()
    assert trials > 24  # every slot was reset after a used trial, most more than once
    monkeypatch.setattr(MujocoBackend, "_reset", lambda self, ids: self.batch.reset(ids))  # defaults, then mj_forward
    q2, v2, w2, t2 = run()
    assert t2 == trials
    assert_array_equal(q2, qpos)
    assert_array_equal(v2, qvel)
    assert_array_equal(w2, warn)


def test_control_period_must_fit_the_timestep(cfg):
    task = dataclasses.replace(cfg.task, control_period_s=0.0123)
    with pytest.raises(ConfigError, match="whole multiple"):
        RigLayout.from_model(prepare_model(task), task)
