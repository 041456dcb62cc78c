"""Headless video: a tiny render, overlay, replay fidelity, and bad input."""

import os
import subprocess
import sys

import imageio.v3 as iio
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from memetic_mj.config import ConfigError
from memetic_mj.engine.trials import run_trials
from memetic_mj.rig.mujoco_backend import MujocoBackend
from memetic_mj.rig.task import sample_start
from memetic_mj.tools.render import frame_plan, load_policy, parse_size, render_video, simulate


@pytest.fixture(scope="module")
def short_episode(cfg):
    table = np.zeros(64, dtype=np.int8)  # always left: jackknifes within a few seconds
    return table, simulate(cfg.task, table, 1, np.random.default_rng(0))


def test_recorded_trajectory_is_the_engine_trajectory(cfg, short_episode):
    table, eps = short_episode
    rng = np.random.default_rng(0)
    g, h = sample_start(rng, (1,), cfg.task)
    mj = MujocoBackend(cfg.task, threads=1)
    boundary = []
    res = run_trials(mj, table[None], g, h, cfg.task, on_step=lambda t, ids, s, a: boundary.append(mj.qpos()[0]))
    boundary.append(mj.qpos()[0])
    nsub = mj.layout.nsub
    assert len(eps[0].qpos) == res.length[0] * nsub + 1 and eps[0].outcome == res.outcome[0]
    assert_array_equal(eps[0].qpos[::nsub], np.array(boundary))


def test_tiny_render_is_a_valid_mp4_with_overlay_and_replayed_states(tmp_path, cfg, short_episode):
    _, eps = short_episode
    out = tmp_path / "tiny.mp4"
    seen = []
    n = render_video(
        eps,
        cfg.task,
        out,
        64,
        48,
        "both",
        4,
        "test",
        progress=False,
        frame_hook=lambda raw, img, q_sim, q_replay: seen.append((raw, img, q_sim, q_replay)),
    )
    frames = np.stack(list(iio.imiter(out)))
    assert n == len(frames) == len(seen) == len(frame_plan(eps, 4, MujocoBackend(cfg.task, threads=1).model.opt.timestep))
    assert frames.shape[1:] == (48, 128, 3)
    raw, img, q_sim, q_replay = seen[0]
    assert np.abs(raw[4:20, 4:40].astype(int) - img[4:20, 4:40].astype(int)).sum() > 0  # text overlay drawn
    for _, _, qs, qr in seen:
        assert_array_equal(qs, qr)  # the renderer shows exactly the simulated state
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left


def test_failed_render_leaves_no_partial_file(tmp_path, cfg, short_episode):
    _, eps = short_episode
    out = tmp_path / "broken.mp4"

    def boom(*a):
        raise RuntimeError("stop")

    with pytest.raises(RuntimeError):
        render_video(eps, cfg.task, out, 64, 48, "follow", 4, progress=False, frame_hook=boom)
    assert list(tmp_path.iterdir()) == []


def test_bad_render_input(tmp_path, cfg):
    for bad in ("641x480", "640x", "0x16"):
        with pytest.raises(ConfigError):
            parse_size(bad)
    assert parse_size("640x480") == (640, 480)
    rng = np.random.default_rng(0)
    from memetic_mj.cli import main

    exp = tmp_path / "exp"
    assert main(["train", "rl", "--runs", "2", "--trials", "2", "--out", str(exp), "--no-progress"]) == 0
    with pytest.raises(ConfigError, match="out of range"):
        load_policy(str(exp), 5, None, rng)
    np.savez(exp / "policies.npz", tables=np.zeros((2, 10), dtype=np.int8))
    with pytest.raises(ConfigError, match="'tables' must have 3 dimensions"):
        load_policy(str(exp), 0, None, rng)
    with pytest.raises(ConfigError, match="train output folder"):
        load_policy(str(tmp_path / "nothing"), 0, None, rng)
    eps = simulate(cfg.task, np.zeros(64, dtype=np.int8), 1, rng)
    with pytest.raises(ConfigError, match="not writable|does not exist"):
        render_video(eps, cfg.task, tmp_path / "no" / "dir" / "x.mp4", 64, 48, "follow", 4, progress=False)


def test_render_cli_and_missing_gl(tmp_path):
    out = tmp_path / "v.mp4"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "memetic_mj.cli",
            "render",
            "--policy",
            "right",
            "--episodes",
            "1",
            "--size",
            "64x48",
            "--fps",
            "2",
            "--out",
            str(out),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0 and out.stat().st_size > 0 and "frames/s" in r.stdout
    env = dict(os.environ, MUJOCO_GL="not-a-gl")
    r = subprocess.run(
        [sys.executable, "-m", "memetic_mj.cli", "render", "--policy", "right", "--out", str(tmp_path / "w.mp4")],
        capture_output=True,
        text=True,
        env=env,
    )
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "MUJOCO_GL" in r.stderr
    assert not (tmp_path / "w.mp4").exists()
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "memetic_mj.cli",
            "render",
            "--policy",
            "right",
            "--size",
            "100x100",
            "--out",
            str(tmp_path / "w.mp4"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "multiples of 16" in r.stderr


def test_pick_keeps_the_first_trials_with_that_outcome(cfg, short_episode):
    """--pick failure keeps the first failures of the seed's start states in the order drawn;
    --pick success of a policy that never succeeds is one clear error naming the count."""
    from memetic_mj.rig.task import Outcome
    from memetic_mj.tools.render import simulate_picked

    table, _ = short_episode
    eps, drawn = simulate_picked(cfg.task, table, 2, np.random.default_rng(5), "failure", max_starts=8)
    plain = simulate(cfg.task, table, 8, np.random.default_rng(5))
    assert drawn == 8 and len(eps) == 2 and all(e.outcome != Outcome.SUCCESS for e in eps)
    for e, p in zip(eps, plain[:2], strict=True):
        assert_array_equal(e.qpos, p.qpos)
    with pytest.raises(ConfigError, match=r"--pick success: only 0 of 8 start states end in success"):
        simulate_picked(cfg.task, table, 1, np.random.default_rng(5), "success", max_starts=8)
    same, n = simulate_picked(cfg.task, table, 1, np.random.default_rng(0), "any")
    assert n == 1
    assert_array_equal(same[0].qpos, short_episode[1][0].qpos)


def test_a_mixed_fleets_robot_is_shown_on_its_own_build(tmp_path, cfg, monkeypatch):
    """--robot I shows robot I's table on robot I's build: the rendered rig is that build's
    model (its trailer axle where the build puts it), the run's best needs --robot, and a robot
    out of range is one clear error."""
    import dataclasses

    from memetic_mj.experiments.experiment import train
    from memetic_mj.experiments.spec import ExperimentSpec
    from memetic_mj.learners import with_fleet

    c = with_fleet(cfg, {"trailer_length_m": [1.5, 0.9]})
    c = dataclasses.replace(c, memetic=dataclasses.replace(c.memetic, population=4))
    exp = tmp_path / "mem"
    train(ExperimentSpec("memetic", "kinematic", 1, 2, 0, c).validate(), exp)
    rng = np.random.default_rng(0)
    table, _, task, label, build = load_policy(str(exp), 0, None, rng, robot=3)
    assert build == 1 and "robot 3" in label and "trailer 0.90 m" in label
    assert not task.fleet.identical
    with pytest.raises(ConfigError, match="--robot I"):
        load_policy(str(exp), 0, None, rng)
    with pytest.raises(ConfigError, match="--robot 4 is out of range"):
        load_policy(str(exp), 0, None, rng, robot=4)
    eps = simulate(task, table, 1, np.random.default_rng(0), build=build)
    import memetic_mj.tools.render as render_mod
    from memetic_mj.rig.geometry import geometry_from_model

    shown = []

    class Spy(render_mod.FrameMaker):
        def __init__(self, model, *a, **k):
            shown.append(geometry_from_model(model))
            super().__init__(model, *a, **k)

    monkeypatch.setattr(render_mod, "FrameMaker", Spy)
    render_video(eps[:1], task, tmp_path / "r.mp4", 64, 48, "top_down", 2, label, progress=False, build=build)
    assert shown[0].trailer_length_m == pytest.approx(0.9)
