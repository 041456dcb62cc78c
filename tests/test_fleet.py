"""Robots of different build ([fleet]): the config, each rig's own geometry on the kinematic
backend, its exact step against a per-body RK4 of the full equations, and the trials of each
robot on its own build."""

import dataclasses
import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from memetic_mj.config import BUILD_PARAMS, ConfigError, Fleet
from memetic_mj.learners import config_from_dict, with_fleet
from memetic_mj.rig import make_backend
from memetic_mj.rig.geometry import build_geometries, fleet_builds
from memetic_mj.rig.task import start_pose, trailer_rear_xy
from tests.conftest import train


def test_a_spread_fleet_is_drawn_from_its_own_seed_around_the_model(cfg, geom):
    f = Fleet(size=200, trailer_length_spread=0.3, hitch_offset_spread=0.5, seed=3).validate()
    b = f.builds((geom.wheelbase_m, geom.hitch_offset_m, geom.trailer_length_m))
    assert b.shape == (200, 3)
    assert (b[:, 0] == geom.wheelbase_m).all()  # no spread: the model's
    rel = b[:, 2] / geom.trailer_length_m - 1
    assert rel.min() >= -0.3 and rel.max() <= 0.3 and rel.max() - rel.min() > 0.5  # uniform over +-30 %
    assert abs(b[:, 1] / geom.hitch_offset_m - 1).max() <= 0.5
    again = Fleet(size=200, trailer_length_spread=0.3, hitch_offset_spread=0.5, seed=3).builds((1.0, 0.1, 1.5))
    assert_allclose(again, b)
    other = Fleet(size=200, trailer_length_spread=0.3, seed=4).builds((1.0, 0.1, 1.5))
    assert not np.allclose(other[:, 2], b[:, 2])
    # a parameter's spread does not depend on whether another is spread
    alone = Fleet(size=200, trailer_length_spread=0.3, seed=3).builds((1.0, 0.1, 1.5))
    assert_allclose(alone[:, 2], b[:, 2])


def test_lists_give_each_robot_its_build_and_set_the_size():
    c = config_from_dict({"fleet": {"trailer_length_m": [1.0, 1.5, 2.0], "wheelbase_m": [0.8, 1.0, 1.2]}})
    assert c.task.fleet.size == 3 and not c.task.fleet.identical
    b = fleet_builds(c.task)
    assert_allclose(b[:, 2], [1.0, 1.5, 2.0])
    assert_allclose(b[:, 0], [0.8, 1.0, 1.2])
    assert_allclose(b[:, 1], 0.1)  # the model's hitch offset
    geoms = build_geometries(c.task)
    assert [g.trailer_length_m for g in geoms] == [1.0, 1.5, 2.0]
    assert all(g.rear_overhang_m == geoms[0].rear_overhang_m for g in geoms)


@pytest.mark.parametrize(
    "table, words",
    [
        ({"trailer_length_m": [1.0, 2.0], "size": 3}, "2 values for a fleet of 3"),
        ({"trailer_length_m": [1.0], "trailer_length_spread": 0.2}, "both set"),
        ({"trailer_length_m": [1.0, 0.0]}, "trailer_length_m[1]"),
        ({"trailer_length_m": "long"}, "list of numbers"),
        ({"trailer_length_m": [1.0, True]}, "list of numbers"),
        ({"wheelbase_spread": 1.5}, "wheelbase_spread"),
        ({"size": 0}, "fleet.size"),
        ({"seed": 1.5}, "fleet.seed"),
        ({"width_m": 1}, "unknown fleet setting 'fleet.width_m'"),
    ],
)
def test_bad_fleets_are_one_clear_error(table, words):
    with pytest.raises(ConfigError, match=words.replace("[", r"\[").replace("]", r"\]")):
        config_from_dict({"fleet": table})


def test_the_identical_fleet_leaves_the_config_as_it_was(cfg):
    assert cfg.task.fleet.identical
    assert "fleet" not in cfg.to_dict()
    c = with_fleet(cfg, {"trailer_length_spread": 0.3, "seed": 2})
    assert c.to_dict()["fleet"] == {"trailer_length_spread": 0.3, "seed": 2}


def _body_rk4(s, steer, v, dt, wheelbase, offset, length, n=2000):
    """The full kinematic equations of one rig (x, y, theta0, theta1), integrated by classical
    RK4 on n substeps: the reference for the compiled per-build exact step."""

    def f(z):
        x, y, th0, th1 = z
        w = v * np.tan(steer) / wheelbase
        b = th0 - th1
        return np.array([v * np.cos(th0), v * np.sin(th0), w, (v * np.sin(b) - offset * w * np.cos(b)) / length])

    h = dt / n
    z = np.array(s, float)
    for _ in range(n):
        k1 = f(z)
        k2 = f(z + 0.5 * h * k1)
        k3 = f(z + 0.5 * h * k2)
        k4 = f(z + h * k3)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return z


def test_each_rig_steps_exactly_with_its_own_build(cfg, rng):
    c = with_fleet(
        cfg,
        {"trailer_length_m": [0.9, 1.5, 2.4, 1.2], "hitch_offset_m": [0.0, 0.1, 0.35, -0.1], "wheelbase_m": [0.7, 1.0, 1.3, 1.1]},
    )
    be = make_backend("kinematic", c.task)
    builds = build_geometries(c.task)
    n = 8
    be.allocate(n)
    ids = np.arange(n)
    which = np.array([3, 0, 2, 1, 1, 2, 0, 3])
    be.set_builds(ids, which)
    g, h = rng.uniform(-0.25, 0.25, n), rng.uniform(-0.7, 0.7, n)
    from memetic_mj.rig.geometry import stack_geometries

    be.reset(ids, start_pose(g, h, stack_geometries(builds, which), c.task))
    ref = be.state.copy()
    actions = rng.integers(0, 2, (10, n))
    steer = np.radians(c.task.steer_deg) * np.where(actions == 0, 1.0, -1.0)
    for t in range(10):
        be.step_actions(ids, actions[t].astype(np.int64))
        for i in range(n):
            gi = builds[which[i]]
            ref[i] = _body_rk4(
                ref[i],
                steer[t, i],
                -c.task.speed_mps,
                c.task.control_period_s,
                gi.wheelbase_m,
                gi.hitch_offset_m,
                gi.trailer_length_m,
            )
        assert np.abs(be.state[:, 3] - ref[:, 3]).max() <= 1e-9  # the trailer heading, rad
        assert np.abs(be.state[:, 2] - ref[:, 2]).max() <= 1e-9
        assert np.abs(be.state[:, :2] - ref[:, :2]).max() <= 1e-9
    # each rig's trailer rear is read with its own build: the task's observation of its state
    rear, _, _ = be.observe(ids)
    for i in range(n):
        from memetic_mj.rig.task import Pose

        st = be.state[i]
        want = trailer_rear_xy(Pose(st[None, :2], st[None, 2], st[None, 3]), builds[which[i]])
        assert_allclose(rear[i], want[0], atol=1e-12)
    hitch, goal, dist = be.observe_task(ids)
    from memetic_mj.rig.task import observe

    want = observe(*be.observe(ids))
    assert_allclose(np.column_stack([hitch, goal, dist]), np.column_stack(want), atol=1e-12)
    # the NumPy step at any steer uses each rig's build too
    be2 = make_backend("kinematic", dataclasses.replace(c.task, kinematic_integrator="rk4", kinematic_substeps=400))
    be2.allocate(n)
    be2.set_builds(ids, which)
    be2.reset(ids, start_pose(g, h, stack_geometries(builds, which), c.task))
    be3 = make_backend("kinematic", c.task)
    be3.allocate(n)
    be3.set_builds(ids, which)
    be3.reset(ids, start_pose(g, h, stack_geometries(builds, which), c.task))
    be2.step(ids, steer[0])
    be3.step_actions(ids, actions[0].astype(np.int64))
    assert np.abs(be2.state - be3.state).max() < 1e-9


def test_a_run_drives_its_robots_build_and_identical_builds_change_nothing(cfg):
    """RL's run r drives build r % size: a fleet whose builds are the model's gives every run's
    results bit for bit; changing build 3 changes only runs 3 and 7."""
    base = train("rl", cfg, 5, 8, 60)
    same = with_fleet(cfg, {"trailer_length_m": [1.5] * 4})
    got = train("rl", same, 5, 8, 60)
    for k in ("outcome", "length", "tables"):
        assert np.array_equal(got[k], base[k])
    changed = with_fleet(cfg, {"trailer_length_m": [1.5, 1.5, 1.5, 0.8]})
    got = train("rl", changed, 5, 8, 60)
    differ = [r for r in range(8) if not np.array_equal(got["length"][r], base["length"][r])]
    assert differ == [3, 7]


@pytest.mark.parametrize("schedule", ["generational", "async"])
def test_population_robots_drive_their_own_builds(cfg, schedule):
    """A population learner's individual i drives build i % size: a fleet of two builds, the
    model's and a very short trailer (which jackknifes sooner), shows in the individuals'
    first-generation trial lengths, robot by robot."""
    c = dataclasses.replace(cfg, memetic=dataclasses.replace(cfg.memetic, population=10, schedule=schedule))
    short = with_fleet(c, {"trailer_length_m": [1.5, 0.5]})
    base, got = train("memetic", c, 2, 2, 3), train("memetic", short, 2, 2, 3)
    first = (slice(None), 0, slice(None), 0)
    same = np.all(base["length"][first] == got["length"][first], axis=0)
    assert same[0::2].all()  # even robots: the model's build, same starts, same tables
    assert not same[1::2].all()


def test_config_json_records_the_fleet_and_each_robots_build(cfg, tmp_path):
    from memetic_mj.experiments.spec import ExperimentSpec

    c = with_fleet(cfg, {"trailer_length_spread": 0.3, "size": 5, "seed": 9})
    meta = ExperimentSpec("ga", "kinematic", 2, 10, 0, c).validate().meta()
    assert meta["config"]["fleet"] == {"size": 5, "trailer_length_spread": 0.3, "seed": 9}
    assert list(meta["builds"]) == list(BUILD_PARAMS)
    assert_allclose(meta["builds"]["trailer_length_m"], fleet_builds(c.task)[:, 2])
    json.dumps(meta)
    plain = ExperimentSpec("ga", "kinematic", 2, 10, 0, cfg).validate().meta()
    assert "fleet" not in plain["config"] and "builds" not in plain and "comms" not in plain["config"]


def test_mujoco_builds_are_read_back_from_each_compiled_model(cfg):
    from memetic_mj.rig.geometry import geometry_from_model
    from memetic_mj.rig.physics import build_models

    c = with_fleet(cfg, {"trailer_length_m": [1.5, 0.9, 2.2], "hitch_offset_m": [0.1, 0.25, 0.0], "wheelbase_m": [1.0, 1.3, 0.8]})
    base = build_geometries(cfg.task)[0]
    models = build_models(c.task, base)
    for m, want in zip(models, build_geometries(c.task), strict=True):
        got = geometry_from_model(m, "build")
        for f in dataclasses.fields(got):
            assert getattr(got, f.name) == pytest.approx(getattr(want, f.name), abs=1e-12), f.name
        assert m.geom_size[m.geom("goal").id, 0] == c.task.goal_radius_m


def test_each_mujoco_slot_runs_its_builds_model(cfg, rng):
    """Slots of a mixed fleet hold rigs of their own build: after a reset at the start pose,
    each simulation's trailer rear and trailer axle are where its build puts them."""
    from memetic_mj.rig.geometry import stack_geometries

    c = with_fleet(cfg, {"trailer_length_m": [1.5, 0.9, 2.2]})
    be = make_backend("mujoco", c.task, threads=1)
    n = 6
    be.allocate(n)
    ids = np.arange(n)
    which = np.array([2, 0, 1, 1, 2, 0])
    be.set_builds(ids, which)
    g, h = rng.uniform(-0.2, 0.2, n), rng.uniform(-0.5, 0.5, n)
    pose = start_pose(g, h, stack_geometries(be.builds, which), c.task)
    be.reset(ids, pose)
    rear, _, trailer_yaw = be.observe(ids)
    assert_allclose(rear, np.column_stack([c.task.start_distance_m * np.cos(g), c.task.start_distance_m * np.sin(g)]), atol=2e-3)
    axle = be._site_xpos[ids, be.batch.models[0].site("trailer_axle").id, :2]
    hitch = be._site_xpos[ids, be.batch.models[0].site("trailer_hitch").id, :2]
    assert_allclose(np.linalg.norm(hitch - axle, axis=1), np.array([1.5, 0.9, 2.2])[which], atol=1e-6)
    # a slot that takes another build runs on that build's model from its next reset
    be.set_builds(ids[:1], np.array([1]))
    be.reset(ids[:1], start_pose(g[:1], h[:1], stack_geometries(be.builds, np.array([1])), c.task))
    axle = be._site_xpos[0, be.batch.models[0].site("trailer_axle").id, :2]
    hitch = be._site_xpos[0, be.batch.models[0].site("trailer_hitch").id, :2]
    assert np.linalg.norm(hitch - axle) == pytest.approx(0.9, abs=1e-6)


def test_mujoco_fleets_of_the_models_build_change_nothing_and_others_change_their_runs(cfg):
    base = train("rl", cfg, 5, 4, 6, backend="mujoco")
    same = train("rl", with_fleet(cfg, {"trailer_length_m": [1.5, 1.5]}), 5, 4, 6, backend="mujoco")
    assert np.array_equal(base["length"], same["length"]) and np.array_equal(base["outcome"], same["outcome"])
    other = train("rl", with_fleet(cfg, {"trailer_length_m": [1.5, 0.9]}), 5, 4, 6, backend="mujoco")
    assert [np.array_equal(base["length"][r], other["length"][r]) for r in range(4)] == [True, False, True, False]
