"""Shared task definitions: angles, discretization, start states, termination, config."""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from memetic_mj.config import ConfigError, TaskConfig
from memetic_mj.learners import config_from_dict, load_config
from memetic_mj.rig.geometry import geometry_from_model, load_model
from memetic_mj.rig.task import (
    Outcome,
    angle_bin,
    bin_edges_rad,
    classify,
    goal_angle,
    hitch_angle,
    observe,
    sample_start,
    start_pose,
    state_index,
    steer_command,
    trailer_rear_xy,
)
from memetic_mj.rng import RunRngs

D = np.radians


def test_bin_edges_are_eight_equal_bins_over_plus_minus_90():
    edges = np.degrees(bin_edges_rad(8))
    assert_allclose(edges, [-90, -67.5, -45, -22.5, 0, 22.5, 45, 67.5, 90])
    eps = 1e-9
    angles = D(np.array([-90, -67.5 - 1e-7, -67.5 + eps, -0.0001, 0.0, 22.5 + eps, 67.5 + eps, 89.999, 90]))
    assert angle_bin(angles, 8).tolist() == [0, 0, 1, 3, 4, 5, 7, 7, 7]


def test_state_index_layout():
    assert state_index(D(-80.0), D(-80.0), 8) == 0
    assert state_index(D(-80.0), D(80.0), 8) == 7
    assert state_index(D(80.0), D(-80.0), 8) == 56
    assert state_index(D(10.0), D(-10.0), 8) == 4 * 8 + 3
    idx = state_index(D(np.linspace(-89, 89, 40))[:, None], D(np.linspace(-89, 89, 40))[None, :], 8)
    assert set(np.unique(idx)) == set(range(64))


def test_angle_conventions():
    # truck heading 30 deg left of the trailer -> hitch +30 deg
    assert_allclose(hitch_angle(D(40.0), D(10.0)), D(30.0))
    assert_allclose(hitch_angle(D(170.0), D(-170.0)), D(-20.0))
    # trailer pointing +x, rear at (5, 0): the goal at the origin is dead astern
    assert_allclose(goal_angle(np.array([5.0, 0.0]), 0.0), 0.0, atol=1e-12)
    # the ray to the goal is counter-clockwise of the rearward spine -> positive goal angle
    g = goal_angle(np.array([5.0, 5.0]), 0.0)
    assert_allclose(g, D(45.0))
    assert steer_command(np.array([0, 1]), TaskConfig()).tolist() == [D(30.0), -D(30.0)]


def test_start_pose_puts_rear_at_distance_and_angles(geom):
    task = TaskConfig()
    g = D(np.array([-15.0, 0.0, 7.0, 15.0]))
    h = D(np.array([45.0, -45.0, 0.0, 12.0]))
    pose = start_pose(g, h, geom, task)
    hitch, goal, dist = observe(trailer_rear_xy(pose, geom), pose.truck_yaw, pose.trailer_yaw)
    assert_allclose(dist, task.start_distance_m)
    assert_allclose(goal, g, atol=1e-12)
    assert_allclose(hitch, h, atol=1e-12)
    assert (classify(hitch, goal, dist, task) == Outcome.RUNNING).all()


def test_start_state_distribution():
    task = TaskConfig()
    g, h = sample_start(np.random.default_rng(0), (20000,), task)
    assert np.abs(g).max() <= D(15.0) and np.abs(h).max() <= D(45.0)
    for x, half in ((g, D(15.0)), (h, D(45.0))):
        counts = np.histogram(x, bins=10, range=(-half, half))[0]
        chi2 = ((counts - 2000) ** 2 / 2000).sum()
        assert chi2 < 27.9  # chi-square, 9 dof, p = 0.001
        assert abs(x.mean()) < 4 * half / math.sqrt(3 * 20000)


def test_per_run_streams_do_not_depend_on_batching():
    task = TaskConfig()
    all_runs = sample_start(RunRngs.from_seed(7, 4), (4, 3), task)
    part = sample_start(RunRngs.from_seed(7, 4, subset=[2, 3]), (2, 3), task)
    assert_allclose(all_runs[0][2:], part[0])
    assert_allclose(all_runs[1][2:], part[1])


def test_classify_precedence():
    task = TaskConfig()
    hitch = D(np.array([0.0, 91.0, 0.0, 91.0, -89.0]))
    goal = D(np.array([0.0, 0.0, -91.0, 95.0, 89.0]))
    dist = np.array([5.0, 5.0, 5.0, 0.5, 5.0])
    assert classify(hitch, goal, dist, task).tolist() == [
        Outcome.RUNNING,
        Outcome.JACKKNIFE,
        Outcome.MISSED_GOAL,
        Outcome.SUCCESS,
        Outcome.RUNNING,
    ]


def test_geometry_read_from_model_sites(geom):
    assert geom.wheelbase_m > 0 and geom.trailer_length_m > 0
    assert geom.hitch_offset_m >= 0 and geom.rear_overhang_m >= 0


def test_config_rejects_bad_values(tmp_path):
    with pytest.raises(ConfigError, match="unknown key 'task.speed'"):
        config_from_dict({"task": {"speed": 1.0}})
    with pytest.raises(ConfigError, match="unknown section"):
        config_from_dict({"tasks": {}})
    with pytest.raises(ConfigError, match="speed_mps"):
        config_from_dict({"task": {"speed_mps": -1.0}})
    with pytest.raises(ConfigError, match="inside the goal"):
        config_from_dict({"task": {"start_distance_m": 0.5}})
    with pytest.raises(ConfigError, match=r"start_hitch_angle_deg must be in \[0, 90\), got 95.0"):
        config_from_dict({"task": {"start_hitch_angle_deg": 95.0}})
    with pytest.raises(ConfigError, match="must be int"):
        config_from_dict({"task": {"n_bins": 8.5}})
    with pytest.raises(ConfigError, match="rl.decay"):
        config_from_dict({"rl": {"decay": 1.5}})
    bad = tmp_path / "bad.toml"
    bad.write_text("[task\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    good = tmp_path / "good.toml"
    good.write_text("[task]\ngoal_radius_m = 2\n[rl]\nmode = 'on_entry'\n")
    cfg = load_config(good)
    assert cfg.task.goal_radius_m == 2.0 and cfg.rl.mode == "on_entry"
    assert dataclasses.is_dataclass(cfg) and cfg.task.n_states == 64


def test_model_without_required_sites_is_rejected(tmp_path):
    xml = tmp_path / "m.xml"
    xml.write_text('<mujoco><worldbody><body name="truck"><freejoint/><geom size="0.1"/></body></worldbody></mujoco>')
    with pytest.raises(ConfigError, match="lacks required site"):
        geometry_from_model(load_model(xml), xml)
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody>")
    with pytest.raises(ConfigError, match="does not compile"):
        load_model(broken)
    with pytest.raises(ConfigError, match="not found"):
        load_model(tmp_path / "none.xml")


BOUNDS = [  # (section, key, accepted, rejected, message)
    ("task", "speed_mps", [10.0, 0.01], [0.0, 10.5], "task.speed_mps must be in (0, 10], got {}"),
    ("task", "control_period_s", [2.0], [0.0, 2.5], "task.control_period_s must be in (0, 2], got {}"),
    ("task", "goal_radius_m", [7.5], [0.0, 1000.5], "task.goal_radius_m must be in (0, 1000], got {}"),
    ("task", "max_hitch_angle_deg", [90.0, 50.0], [0.0, 90.5], "task.max_hitch_angle_deg must be in (0, 90], got {}"),
    ("task", "max_goal_angle_deg", [90.0, 20.0], [0.0, 91.0], "task.max_goal_angle_deg must be in (0, 90], got {}"),
    ("task", "start_goal_angle_deg", [0.0, 89.0], [-1.0, 90.0], "task.start_goal_angle_deg must be in [0, 90), got {}"),
    ("task", "n_bins", [2, 64], [1, 65], "task.n_bins must be in [2, 64], got {}"),
    ("task", "steer_deg", [59.0], [0.0, 60.0], "task.steer_deg must be in (0, 60), got {}"),
    ("task", "max_steps", [1, 60000], [0, 60001], "task.max_steps must be in [1, 60000], got {}"),
    ("task", "kinematic_substeps", [1, 100], [0, 101], "task.kinematic_substeps must be in [1, 100], got {}"),
    ("task", "kinematic_integrator", ["exact", "rk4"], ["euler"], "task.kinematic_integrator must be 'exact' or 'rk4', got {}"),
    ("rl", "increment", [1.0], [0.0, 1.5], "rl.increment must be in (0, 1], got {}"),
    ("rl", "decay", [1.0], [0.0, 1.01], "rl.decay must be in (0, 1], got {}"),
    ("ga", "population", [2, 100000], [1, 100001], "ga.population must be in [2, 100000], got {}"),
    ("ga", "fitness_trials", [1], [0], "ga.fitness_trials must be in [1, 100000], got {}"),
    ("ga", "fitness_bonus", [1e6], [0.0, 2e6], "ga.fitness_bonus must be in (0, 1e+06], got {}"),
    ("ga", "elite_fraction", [0.0, 0.9], [1.0, -0.1], "ga.elite_fraction must be in [0, 1), got {}"),
    ("ga", "mutation_rate", [0.0, 1.0], [-0.1, 1.1], "ga.mutation_rate must be in [0, 1], got {}"),
    ("memetic", "population", [2], [1], "memetic.population must be in [2, 100000], got {}"),
    ("memetic", "allele_bonus", [1e6], [0.0], "memetic.allele_bonus must be in (0, 1e+06], got {}"),
    ("sarsa", "alpha", [1.0], [0.0], "sarsa.alpha must be in (0, 1], got {}"),
    ("sarsa", "lam", [0.0, 1.0], [1.5], "sarsa.lam must be in [0, 1], got {}"),
    ("sarsa", "gamma", [1.0], [0.0], "sarsa.gamma must be in (0, 1], got {}"),
]


@pytest.mark.parametrize("section,key,ok,bad,message", BOUNDS)
def test_every_bound_and_its_message(section, key, ok, bad, message):
    for v in ok:
        config_from_dict({section: {key: v}})
    for v in bad:
        with pytest.raises(ConfigError) as e:
            config_from_dict({section: {key: v}})
        assert str(e.value) == message.format(repr(v))


def test_choices_and_types_are_named():
    for section, key, bad, msg in (
        ("rl", "mode", "often", "rl.mode must be 'every_step' or 'on_entry', got 'often'"),
        ("memetic", "imitated_score", "copy", "memetic.imitated_score must be 'keep', 'donor' or 'reset', got 'copy'"),
        ("task", "kinematic_integrator", "euler", "task.kinematic_integrator must be 'exact' or 'rk4', got 'euler'"),
    ):
        with pytest.raises(ConfigError) as e:
            config_from_dict({section: {key: bad}})
        assert str(e.value) == msg
    with pytest.raises(ConfigError, match=r"'memetic.imitate_before_flip' must be bool"):
        config_from_dict({"memetic": {"imitate_before_flip": "yes"}})
    assert config_from_dict({"memetic": {"imitate_before_flip": True}}).memetic.imitate_before_flip is True
    with pytest.raises(ConfigError, match=r"'ga.population' must be int, got str 'x'"):
        config_from_dict({"ga": {"population": "x"}})
    with pytest.raises(ConfigError, match="task.speed_mps must be a number, got 'fast'"):
        TaskConfig(speed_mps="fast").validate()


def test_trial_outcome_applies_divergence_then_the_step_cap(cfg):
    """trial_outcome = classify, then a diverged rig is DIVERGED whatever it looks like, then a
    trial still running at t >= max_steps is CAPPED (a success at the cap stays a success)."""
    from memetic_mj.rig.task import apply_limits, trial_outcome

    task = cfg.task
    cap = task.max_steps
    hitch = np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0])
    goal = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2.0])
    dist = np.array([5.0, 0.5, 5.0, 5.0, 5.0, 5.0])  # running, success, jackknife, running, running, missed
    t = np.array([cap, cap, cap, cap - 1, cap + 3, 3])
    div = np.array([False, False, False, True, False, False])
    got = trial_outcome(hitch, goal, dist, task, t=t, diverged=div)
    R, S, J, C, D = (int(o) for o in (Outcome.RUNNING, Outcome.SUCCESS, Outcome.JACKKNIFE, Outcome.CAPPED, Outcome.DIVERGED))
    M = int(Outcome.MISSED_GOAL)
    assert got.tolist() == [C, S, J, D, C, M]
    assert trial_outcome(hitch, goal, dist, task).tolist() == [R, S, J, R, R, M]
    assert trial_outcome(hitch, goal, dist, task, t=t - cap).tolist() == [R, S, J, R, R, M]
    out = np.array([R, S, R], dtype=np.int8)
    assert apply_limits(out, task, t=np.array([cap, cap, 0]), diverged=np.array([False, False, True])).tolist() == [C, S, D]


def test_compiled_task_functions_keep_shape_and_integer_codes(cfg):
    """angle_bin / state_index / classify take any shape (and Python scalars) and return integer
    arrays of that shape, bit-identical to the NumPy formulas on bin edges."""
    rng = np.random.default_rng(0)
    h = rng.uniform(-2, 2, size=(7, 5))
    g = rng.uniform(-2, 2, size=(7, 5))
    d = rng.uniform(0, 3, size=(7, 5))
    h[0, :] = np.linspace(-np.pi / 2, np.pi / 2, 9)[:5]
    for got in (angle_bin(h, 8), state_index(h, g, 8), classify(h, g, d, cfg.task)):
        assert got.shape == (7, 5) and got.dtype.kind == "i"
    ref_bins = np.clip(np.floor((h + np.pi / 2) * (8 / np.pi)).astype(np.int64), 0, 7)
    np.testing.assert_array_equal(angle_bin(h, 8), ref_bins)
    np.testing.assert_array_equal(state_index(h, g, 8), ref_bins * 8 + angle_bin(g, 8))
    assert state_index(0.1, -0.1, 8).shape == () and int(state_index(0.1, -0.1, 8)) == 4 * 8 + 3
    assert angle_bin(np.array([0, 1]), 8).tolist() == [4, 6]  # integer angles (rad) too
    assert angle_bin(np.nan, 8) == 0
