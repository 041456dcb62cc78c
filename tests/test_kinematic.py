"""The kinematic model against hand-derived answers."""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from memetic_mj.rig.kinematic import KinematicBackend, kinematic_step
from memetic_mj.rig.task import Pose, classify, observe, state_index, steer_command, trailer_rear_xy


def roll(state, steer, v, t_total, geom, dt=0.1, substeps=4, integrator="exact"):
    st = np.array(state, float)
    for _ in range(int(round(t_total / dt))):
        st = kinematic_step(st, np.asarray(steer), v, dt, geom, substeps, integrator)
    return st


def test_straight_backing_keeps_headings_and_moves_back(geom):
    st = roll([[2.0, 1.0, 0.3, 0.3]], 0.0, -0.5, 4.0, geom)
    assert_allclose(st[0, :2], [2.0 - 2.0 * math.cos(0.3), 1.0 - 2.0 * math.sin(0.3)], atol=1e-12)
    assert_allclose(st[0, 2:], [0.3, 0.3], atol=1e-12)


def test_truck_turning_radius_is_wheelbase_over_tan_steer(geom):
    steer = math.radians(30)
    radius = geom.wheelbase_m / math.tan(steer)
    pts = [np.zeros(4)]
    st = np.zeros((1, 4))
    for _ in range(200):
        st = kinematic_step(st, np.array(steer), 0.5, 0.05, geom)
        pts.append(st[0])
    pts = np.array(pts)
    centre = np.array([0.0, radius])  # turning left from the origin heading +x
    assert_allclose(np.hypot(*(pts[:, :2] - centre).T), radius, rtol=1e-10)
    assert_allclose(pts[-1, 2], 200 * 0.05 * 0.5 * math.tan(steer) / geom.wheelbase_m, rtol=1e-12)


def _equilibrium_hitch(geom, steer):
    a = geom.hitch_offset_m * math.tan(steer) / geom.wheelbase_m
    c = geom.trailer_length_m * math.tan(steer) / geom.wheelbase_m
    return math.atan(a) + math.asin(c / math.sqrt(1 + a * a))


def test_forward_hitch_angle_converges_to_equilibrium(geom):
    steer = math.radians(20)
    st = roll([[0.0, 0.0, 0.0, 0.0]], steer, 0.5, 60.0, geom)
    beta = st[0, 2] - st[0, 3]
    assert_allclose(beta, _equilibrium_hitch(geom, steer), atol=1e-6)
    on_axle_expected = math.asin(geom.trailer_length_m * math.tan(steer) / geom.wheelbase_m)
    if geom.hitch_offset_m == 0:
        assert_allclose(beta, on_axle_expected, atol=1e-6)


def test_off_axle_hitch_equilibrium(geom):
    off = dataclasses.replace(geom, hitch_offset_m=0.3)
    steer = math.radians(25)
    st = roll([[0.0, 0.0, 0.0, 0.0]], steer, 0.5, 80.0, off)
    assert_allclose(st[0, 2] - st[0, 3], _equilibrium_hitch(off, steer), atol=1e-6)
    assert abs(_equilibrium_hitch(off, steer) - _equilibrium_hitch(geom, steer)) > 0.05


def test_backing_is_unstable_and_rk4_converges(geom):
    start = [[0.0, 0.0, 0.05, 0.0]]
    coarse = roll(start, 0.0, -0.5, 3.0, geom, substeps=1, integrator="rk4")
    fine = roll(start, 0.0, -0.5, 3.0, geom, substeps=64, integrator="rk4")
    assert_allclose(coarse, fine, atol=1e-6)
    # Backing straight, a small hitch angle grows (the open-loop instability of the task).
    assert abs(fine[0, 2] - fine[0, 3]) > 0.05


def test_vectorized_equals_one_by_one(geom, rng):
    states = rng.normal(size=(7, 4))
    steers = rng.choice([-0.5, 0.5], size=7)
    batch = kinematic_step(states, steers, -0.5, 0.1, geom)
    single = np.stack([kinematic_step(states[i], steers[i], -0.5, 0.1, geom) for i in range(7)])
    assert_allclose(batch, single, atol=1e-15)


def test_trailer_rear_point(geom):
    pose = Pose(np.array([[1.0, 2.0]]), np.array([0.4]), np.array([math.pi / 2]))
    back = geom.trailer_length_m + geom.rear_overhang_m
    expect = [1.0 - geom.hitch_offset_m * math.cos(0.4), 2.0 - geom.hitch_offset_m * math.sin(0.4) - back]
    assert_allclose(trailer_rear_xy(pose, geom)[0], expect, atol=1e-12)


def _random_rollout(geom, rng, v, n=40, steps=100):
    """Random states (hitch angles up to +-6 rad, past pi) and per-step steers: full lock, tiny
    (the series branch) and zero."""
    st0 = np.column_stack([rng.normal(size=n), rng.normal(size=n), rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)])
    steer = rng.choice([-0.5236, 0.5236, 0.2, -1e-9, 0.0], size=(steps, n))
    return st0, steer


@pytest.mark.parametrize("v", [-0.5, 0.7])
@pytest.mark.parametrize("offset", [None, 0.0, 0.3])
def test_exact_step_matches_a_fine_step_reference(geom, rng, v, offset):
    """The closed-form step equals RK4 on 400 substeps per control step (global error ~1e-14)
    to 1e-9 rad over 100 control steps; RK4 on the old 4 substeps is ~1e-10 away."""
    g = geom if offset is None else dataclasses.replace(geom, hitch_offset_m=offset)
    st0, steer = _random_rollout(g, rng, v)
    exact, fine = st0.copy(), st0.copy()
    for k in range(len(steer)):
        exact = kinematic_step(exact, steer[k], v, 0.1, g)
        fine = kinematic_step(fine, steer[k], v, 0.1, g, substeps=400, integrator="rk4")
    assert np.abs(exact - fine).max() <= 1e-9


def test_exact_on_axle_straight_backing_is_the_closed_form(geom):
    """M = 0, omega = 0: beta' = (|v| / D) sin(beta), so tan(beta/2) grows as exp(|v| t / D)."""
    g = dataclasses.replace(geom, hitch_offset_m=0.0)
    beta0, v, t = 0.2, -0.5, 3.0
    st = roll([[0.0, 0.0, beta0, 0.0]], 0.0, v, t, g)
    beta = st[0, 2] - st[0, 3]
    assert_allclose(math.tan(beta / 2), math.tan(beta0 / 2) * math.exp(-v * t / g.trailer_length_m), rtol=1e-12)


def test_compiled_backend_equals_the_exact_step_and_the_task_observation(cfg, geom, rng):
    """The backend's compiled step and observation agree with :func:`kinematic_step` and
    :func:`memetic_mj.rig.task.observe` / ``classify`` / ``state_index`` (to rounding), also
    across a mid-run reset of some rigs."""
    task = cfg.task
    st0, _ = _random_rollout(geom, rng, -0.5, n=60)
    actions = rng.integers(0, 2, size=(100, 60)).astype(np.int8)
    be = KinematicBackend(task, geom)
    be.allocate(60)
    ids = np.arange(60)
    be.reset(ids, Pose(st0[:, :2], st0[:, 2], st0[:, 3]))
    ref = st0.copy()
    for k in range(100):
        if k == 50:  # restart a third of the rigs
            sub = ids[::3]
            be.reset(sub, Pose(st0[sub, :2], st0[sub, 2], st0[sub, 3]))
            ref[sub] = st0[sub]
        be.step_actions(ids, actions[k])
        ref = kinematic_step(ref, steer_command(actions[k], task), -task.speed_mps, task.control_period_s, geom)
    assert np.abs(be.state - ref).max() <= 1e-11
    h, g, d = be.observe_task(ids)
    h2, g2, d2 = observe(*be.observe(ids))
    assert_allclose(np.column_stack([h, g, d]), np.column_stack([h2, g2, d2]), atol=1e-12)
    out, states = be.observe_states(ids)
    np.testing.assert_array_equal(out, classify(h2, g2, d2, task))
    np.testing.assert_array_equal(states, state_index(h2, g2, task.n_bins))
    assert len(set(out.tolist())) > 1 and len(set(states.tolist())) > 5  # the comparison is not vacuous
    with pytest.raises(ValueError):
        be.state[0, 0] = 1.0  # the state moves only by reset and step


def test_backend_integrators_agree_and_rk4_is_kept(cfg, geom, rng):
    """Integrator "rk4" (the first wave's) stays available and is ~1e-10 from "exact"."""
    from memetic_mj.config import TaskConfig

    st0, _ = _random_rollout(geom, rng, -0.5, n=30)
    actions = rng.integers(0, 2, size=(60, 30))
    states = []
    for integ in ("exact", "rk4"):
        task = dataclasses.replace(cfg.task, kinematic_integrator=integ)
        be = KinematicBackend(task, geom)
        be.allocate(30)
        be.reset(np.arange(30), Pose(st0[:, :2], st0[:, 2], st0[:, 3]))
        for a in actions:
            be.step_actions(np.arange(30), a)
        states.append(be.state.copy())
    gap = np.abs(states[0] - states[1]).max()
    assert 0 < gap < 1e-8
    assert TaskConfig().kinematic_integrator == "exact"


def test_the_truck_turns_at_tan_steer_over_its_own_wheelbase(geom):
    """On a rig whose wheelbase is not 1 m (the committed rig's is), the truck's yaw rate is
    v tan(steer) / wheelbase: a formula that multiplies by the wheelbase would pass on 1 m."""
    long = dataclasses.replace(geom, wheelbase_m=2.5)
    st = np.zeros((1, 4))
    new = kinematic_step(st, np.array([0.3]), -0.5, 0.1, long)
    assert new[0, 2] == pytest.approx(-0.5 * math.tan(0.3) / 2.5 * 0.1, rel=1e-12)


def test_rk4_backend_is_the_rk4_step_and_tells_its_observers(cfg, geom, rng):
    """The "rk4" backend path is kinematic_step(..., task.kinematic_substeps, "rk4") exactly
    (default 4 substeps), not the exact step, and notifies on_reset and on_step with the rigs."""

    class Log:
        def __init__(self):
            self.events = []

        def on_reset(self, be, ids):
            self.events.append(("reset", tuple(ids)))

        def on_step(self, be, ids, diverged):
            self.events.append(("step", tuple(ids), tuple(diverged)))

    st0, _ = _random_rollout(geom, rng, -0.5, n=8)
    task = dataclasses.replace(cfg.task, kinematic_integrator="rk4", kinematic_substeps=3)
    be = KinematicBackend(task, geom)
    log = be.add_observer(Log())
    be.allocate(8)
    ids = np.arange(8)
    be.reset(ids, Pose(st0[:, :2], st0[:, 2], st0[:, 3]))
    actions = rng.integers(0, 2, size=8)
    assert not be.step_actions(ids[2:], actions[2:]).any()
    steer = steer_command(actions[2:], task)
    ref = kinematic_step(st0[2:], steer, -task.speed_mps, task.control_period_s, geom, 3, "rk4")
    assert np.array_equal(be.state[2:], ref) and np.array_equal(be.state[:2], st0[:2])
    exact = kinematic_step(st0[2:], steer, -task.speed_mps, task.control_period_s, geom)
    four = kinematic_step(st0[2:], steer, -task.speed_mps, task.control_period_s, geom, integrator="rk4")
    assert np.abs(ref - exact).max() > 1e-12 and np.abs(four - ref).max() > 1e-14  # 3 substeps, not 4, not exact
    assert np.array_equal(four, kinematic_step(st0[2:], steer, -task.speed_mps, task.control_period_s, geom, 4, "rk4"))
    assert log.events == [("reset", tuple(range(8))), ("step", tuple(range(2, 8)), (False,) * 6)]
    rear, y0, y1 = be.observe(ids)
    assert rear.shape == (8, 2) and np.array_equal(rear, trailer_rear_xy(Pose(be.state[:, :2], y0, y1), geom))
    assert np.array_equal(np.column_stack(be.observe_task(ids)), np.column_stack(observe(rear, y0, y1)))
    out, states = be.observe_states(ids)
    h, g, d = observe(rear, y0, y1)
    assert np.array_equal(out, classify(h, g, d, task)) and np.array_equal(states, state_index(h, g, task.n_bins))
    with pytest.raises(ValueError, match="integrator must be one of"):
        kinematic_step(st0, np.zeros(8), -0.5, 0.1, geom, integrator="euler")


def test_state_to_pose_splits_position_and_headings():
    from memetic_mj.rig.kinematic import pose_to_state, state_to_pose

    st = np.array([[1.0, 2.0, 0.3, -0.4], [5.0, 6.0, 1.0, 2.0]])
    pose = state_to_pose(st)
    assert pose.rear_axle_xy.shape == (2, 2) and np.array_equal(pose.rear_axle_xy, st[:, :2])
    assert np.array_equal(pose_to_state(pose), st)
