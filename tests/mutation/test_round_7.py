"""Round 7: tests against what the mutation run resumed in the fifth wave's fifth session had
ahead of it, the kinematic model's exact step (see test_round_1.py's doc: a file here is added,
then never edited).

The committed kinematic results rest on the hitch-flow matrix and the per-action constants to
their last bits (the default actions' (k dt)^2 is 7e-5: the series branch), and tests that
compare the exact step with RK4 at 1e-9 cannot see a wrong series coefficient (about 1e-11 per
step). These pin the matrix to the matrix exponential it is, on every branch, to 1e-14."""

import dataclasses
import math
import warnings
from decimal import Decimal, localcontext

import numpy as np
import pytest

from memetic_mj.rig.kinematic import KinematicBackend, action_constants, hitch_flow_matrix, kinematic_step
from memetic_mj.rig.task import Pose, observe, steer_command


def _expm(omega, v, dt, geom):
    """exp(dt [[B/2, C], [-A, -B/2]]) (the module doc's flow), by its Taylor series in 60-digit
    decimals: A = (a - c) / 2, B = b, C = (a + c) / 2 with a = omega, b = -v / D, c = M omega / D."""
    with localcontext() as ctx:
        ctx.prec = 60
        d, m = Decimal(geom.trailer_length_m), Decimal(geom.hitch_offset_m)
        a, b = Decimal(float(omega)), -Decimal(float(v)) / d
        c = m * a / d
        h = Decimal(float(dt))
        mat = [[h * b / 2, h * (a + c) / 2], [-h * (a - c) / 2, -h * b / 2]]
        total = [[Decimal(1), Decimal(0)], [Decimal(0), Decimal(1)]]
        term = [row[:] for row in total]
        for n in range(1, 80):
            term = [[(term[i][0] * mat[0][j] + term[i][1] * mat[1][j]) / n for j in range(2)] for i in range(2)]
            total = [[total[i][j] + term[i][j] for j in range(2)] for i in range(2)]
        return np.array([[float(x) for x in row] for row in total])


def _close(got, want, rtol=1e-14):
    return got.shape == want.shape and bool(np.all(np.abs(got - want) <= rtol * np.abs(want) + 1e-17))


def _branches(geom):
    """(omega, v, dt, geom) whose z = (b^2 + c^2 - a^2) dt^2 / 4 is 0 exactly, +-9e-5 (the series)
    and +-0.3 (cosh and cos)."""
    d = geom.trailer_length_m
    out = [(1.0, -d, 0.1, dataclasses.replace(geom, hitch_offset_m=0.0))]  # a = b = 1, c = 0
    for omega, v in ((0.05, -0.5), (2.0, 0.3)):  # b^2 + c^2 - a^2 > 0, then < 0
        a, b, c = omega, -v / d, geom.hitch_offset_m * omega / d
        k2 = 0.25 * (b * b + c * c - a * a)
        out += [(omega, v, math.sqrt(z / abs(k2)), geom) for z in (9e-5, 0.3)]
    return out


def test_the_hitch_flow_is_the_matrix_exponential_on_every_branch(geom):
    """hitch_flow_matrix is exp(dt N) to 1e-14 where (k dt)^2 is 0, in the series' range or
    beyond it on either side, for a scalar yaw rate and for a (2, 2) array of them, without a
    warning (no 0 / 0 at k = 0)."""
    cases = _branches(geom)
    for omega, v, dt, g in cases:
        want = _expm(omega, v, dt, g)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            one = hitch_flow_matrix(omega, v, dt, g)
            grid = hitch_flow_matrix(np.full((2, 2), omega), v, dt, g)
        assert _close(one, want), (omega, v, dt)
        assert grid.shape == (2, 2, 2, 2) and all(_close(grid[i, j], want) for i in range(2) for j in range(2))
    assert len(cases) == 5


def test_integer_yaw_rates_are_yaw_rates(geom):
    """Yaw rates given as integers (0 and 1 rad/s) flow as the same floats do."""
    want = hitch_flow_matrix(np.array([0.0, 1.0]), -0.5, 0.1, geom)
    assert np.array_equal(hitch_flow_matrix([0, 1], -0.5, 0.1, geom), want)


@pytest.mark.parametrize("change", [{}, {"wheelbase_m": 2.5, "hitch_offset_m": 0.4, "trailer_length_m": 1.1}])
def test_each_actions_constants_are_its_arc_and_its_hitch_flow(cfg, geom, change):
    """action_constants: one row per action (left, right): the heading change dtheta0, the arc's
    displacement (R sin dtheta0, R (1 - cos dtheta0)) in the truck's frame with R = v / omega, cos
    and sin of dtheta0, and exp(dt N) row by row, at the task's speed (backing) and period."""
    g = dataclasses.replace(geom, **change)
    task = dataclasses.replace(cfg.task, speed_mps=0.7, control_period_s=0.05)
    k = action_constants(task, g)
    assert k.shape == (2, 9)
    v, dt = -task.speed_mps, task.control_period_s
    for action, row in enumerate(k):
        steer = float(steer_command(np.array(action), task))
        omega = v * math.tan(steer) / g.wheelbase_m
        dth, radius = omega * dt, v / omega
        arc = [dth, radius * math.sin(dth), radius * 2 * math.sin(dth / 2) ** 2, math.cos(dth), math.sin(dth)]
        assert _close(row[:5], np.array(arc), 1e-13), action
        assert _close(row[5:], _expm(omega, v, dt, g).ravel()), action
    assert k[0, 0] == -k[1, 0] != 0  # left and right turn the truck opposite ways


def test_one_compiled_step_from_any_state_is_the_exact_step(cfg, geom):
    """One compiled control step of rigs at arbitrary states (hitch angles past +-pi, headings of
    any sign) equals kinematic_step's exact step to 1e-13, and so does the observation after it."""
    task, rng = cfg.task, np.random.default_rng(11)
    n = 64
    st0 = np.column_stack([rng.normal(0, 3, n), rng.normal(0, 3, n), rng.uniform(-7, 7, n), rng.uniform(-7, 7, n)])
    actions = rng.integers(0, 2, n).astype(np.int8)
    be = KinematicBackend(task, geom)
    be.allocate(n + 3)
    ids = np.arange(3, n + 3)[rng.permutation(n)]  # slots out of order, three never used
    be.reset(ids, Pose(st0[:, :2], st0[:, 2], st0[:, 3]))
    be.step_actions(ids, actions)
    want = kinematic_step(st0, steer_command(actions, task), -task.speed_mps, task.control_period_s, geom)
    assert np.abs(be.state[ids] - want).max() <= 1e-13
    h, g, d = be.observe_task(ids)
    h2, g2, d2 = observe(*be.observe(ids))
    assert np.abs(np.column_stack([h - h2, g - g2, d - d2])).max() <= 1e-13


def test_the_compiled_hitch_observation_is_the_tasks_wrap_bit_for_bit(cfg, geom):
    """The compiled observation's hitch angle is task.hitch_angle's wrap to [-pi, pi) exactly,
    also where theta0 - theta1 is pi itself (it wraps to -pi), 2 pi, or beyond +-2 pi."""
    task, rng = cfg.task, np.random.default_rng(12)
    th0 = np.concatenate([[math.pi, 2 * math.pi, -math.pi, 0.0, 7.5, -9.0], rng.uniform(-8, 8, 58)])
    th1 = np.concatenate([[0.0, 0.0, 0.0, -math.pi, 0.0, 0.0], rng.uniform(-8, 8, 58)])
    n = len(th0)
    be = KinematicBackend(task, geom)
    be.allocate(n)
    ids = np.arange(n)
    be.reset(ids, Pose(rng.normal(size=(n, 2)), th0, th1))
    hitch, _, _ = be.observe_task(ids)
    want, _, _ = observe(*be.observe(ids))
    assert np.array_equal(hitch, want)
    assert hitch[0] == -math.pi and np.all((hitch >= -math.pi) & (hitch < math.pi))


def test_the_decide_step_returns_and_lists_the_trials_that_ended():
    """engine.fused.decide_kernel's contract, on six slots in one call: the trials that ended (a
    success, one at its step cap, one diverged, a jackknife) are counted and listed in slot order,
    recorded at their destinations with their lengths and freed; their jobs' counts go down, the
    completed job is listed; the two running slots get their tables' actions and a step more."""
    from memetic_mj.engine.fused import decide_kernel
    from memetic_mj.rig.task import Outcome

    R, S, J = int(Outcome.RUNNING), int(Outcome.SUCCESS), int(Outcome.JACKKNIFE)
    m, n_states, max_steps = 6, 4, 50
    ids = np.array([0, 1, 2, 3, 4, 5], np.int64)
    out = np.array([R, S, R, R, R, J], np.int8)
    states = np.array([[2], [0], [1], [3], [1], [0]], np.int64)  # one meme a step
    t = np.array([7, 9, max_steps, 3, 11, 4], np.int64)
    diverged = np.array([False, False, False, True, False, False])
    active = np.ones(m, bool)
    slot_table = np.array([[0, 1, 1, 0]] * 3 + [[1, 0, 0, 1]] * 3, np.int8)
    slot_dest = np.array([10, 11, 12, 13, 14, 15], np.int64)
    slot_job = np.array([0, 0, 1, 1, 2, 2], np.int64)
    job_remaining = np.array([3, 2, 2], np.int64)
    c_outcome, c_length = np.zeros(16, np.int8), np.zeros(16, np.int32)
    fin_ids, done_jobs, run_ids = np.full(m, -9, np.int64), np.full(m, -9, np.int64), np.full(m, -9, np.int64)
    actions = np.full(m, -9, np.int8)
    z = np.zeros(1)
    traces = (np.zeros((1, 1)), np.zeros((1, 256), np.int16), np.zeros((1, 1), np.int64), np.zeros(1, np.int64), z, z, 0.0)
    traces += (False, False)
    slots = (t, max_steps, diverged, active, slot_table, np.zeros((1, 1), np.float32), n_states)
    client = (np.zeros(1, np.int64), False, np.zeros(m, np.int64), slot_dest, np.zeros(m, np.int64), slot_job)
    client += (c_outcome, c_length, np.zeros((1, 1)), job_remaining)
    n_fin, n_done, n_run = decide_kernel(ids, out, states, slots, traces, client, (fin_ids, done_jobs, run_ids, actions))
    assert (n_fin, n_done, n_run) == (4, 1, 2)
    assert fin_ids[:4].tolist() == [1, 2, 3, 5] and done_jobs[:1].tolist() == [1]
    assert c_outcome[[11, 12, 13, 15]].tolist() == [S, int(Outcome.CAPPED), int(Outcome.DIVERGED), J]
    assert c_length[[11, 12, 13, 15]].tolist() == [9, max_steps, 3, 4] and not c_outcome[[10, 14]].any()
    assert active.tolist() == [True, False, False, False, True, False] and job_remaining.tolist() == [2, 0, 1]
    assert run_ids[:2].tolist() == [0, 4] and actions[:2].tolist() == [1, 0] and t[[0, 4]].tolist() == [8, 12]


@pytest.mark.parametrize("integrator", ["exact", "rk4"])
def test_only_the_compiled_exact_step_offers_its_arrays_to_the_fused_pass(cfg, geom, integrator):
    """fused_state: the exact backend's slot state (the very array its state reads) and its
    constants, for engine.fused; None on the RK4 integrator, whose step is not compiled."""
    task = dataclasses.replace(cfg.task, kinematic_integrator=integrator)
    be = KinematicBackend(task, geom)
    be.allocate(5)
    fused = be.fused_state()
    if integrator == "rk4":
        assert fused is None
        return
    st, *_, k = fused
    assert np.shares_memory(st, be.state) and st.shape == (5, 8)
    assert np.array_equal(k[0], action_constants(task, geom))


def test_random_tables_are_int8_zeros_and_ones():
    """Policy tables are int8 (the engine's table dtype), each entry 0 or 1 with probability 1/2."""
    from memetic_mj.rig.task import random_tables

    tables = random_tables(np.random.default_rng(3), (40, 625))
    assert tables.dtype == np.int8 and set(np.unique(tables).tolist()) == {0, 1}
    assert abs(tables.mean() - 0.5) < 0.01


def test_the_backend_moves_and_observes_the_geometry_it_is_given(cfg, geom):
    """A backend built with a geometry other than its task's model's (a longer wheelbase and
    trailer, another hitch offset) steps, observes and starts trials with that geometry's
    numbers, not the model file's."""
    from memetic_mj.rig.task import start_pose, trailer_rear_xy

    task, rng = cfg.task, np.random.default_rng(13)
    g = dataclasses.replace(geom, wheelbase_m=1.7, hitch_offset_m=0.35, trailer_length_m=2.1, rear_overhang_m=0.4)
    n = 20
    goal, hitch = rng.uniform(-0.3, 0.3, n), rng.uniform(-0.8, 0.8, n)
    be = KinematicBackend(task, g)
    be.allocate(n)
    ids = np.arange(n)
    be.reset_at_start(ids, goal, hitch)
    pose = start_pose(goal, hitch, g, task)
    want = np.column_stack([pose.rear_axle_xy, pose.truck_yaw, pose.trailer_yaw])
    assert np.array_equal(be.state, want)
    actions = rng.integers(0, 2, n).astype(np.int8)
    be.step_actions(ids, actions)
    want = kinematic_step(want, steer_command(actions, task), -task.speed_mps, task.control_period_s, g)
    assert np.abs(be.state - want).max() <= 1e-13
    _, _, dist = be.observe_task(ids)
    rear = trailer_rear_xy(Pose(want[:, :2], want[:, 2], want[:, 3]), g)
    assert np.abs(dist - np.hypot(rear[:, 0], rear[:, 1])).max() <= 1e-13


def test_the_compiled_outcomes_use_the_hitch_limit_for_the_hitch_and_the_goal_limit_for_the_goal(cfg, geom):
    """With a hitch limit (40 deg) other than the goal limit (70 deg), a hitch of 55 deg is a
    jackknife and a goal angle of 55 deg is not yet missed, on the compiled observation as in
    task.classify; and the other way round with the limits swapped."""
    from memetic_mj.rig.task import Outcome, classify, start_pose

    a = math.radians(55.0)
    cases = (
        (40.0, 70.0, [a, 0.0, 0.1], [0.0, a, 0.1], Outcome.JACKKNIFE),
        (70.0, 40.0, [0.0, a, 0.1], [a, 0.0, 0.1], Outcome.MISSED_GOAL),
    )
    for max_hitch, max_goal, hitch, goal, want in cases:
        limits = {"max_hitch_angle_deg": max_hitch, "max_goal_angle_deg": max_goal}
        task = dataclasses.replace(cfg.task, start_goal_angle_deg=10.0, start_hitch_angle_deg=10.0, **limits).validate()
        be = KinematicBackend(task, geom)
        be.allocate(3)
        ids = np.arange(3)
        be.reset(ids, start_pose(np.array(goal), np.array(hitch), geom, task))
        out, _ = be.observe_states(ids)
        assert np.array_equal(out, classify(*be.observe_task(ids), task))
        assert out[0] == want and out[1] == Outcome.RUNNING and out[2] == Outcome.RUNNING


def test_the_compiled_start_takes_single_precision_angles_as_the_reset_does(cfg, geom):
    """Start angles given as float32 are read as the float64 numbers they are, as start_pose
    reads them: the compiled start's states equal reset(start_pose(...)) bit for bit."""
    from memetic_mj.rig.task import sample_start, start_pose

    task, rng = cfg.task, np.random.default_rng(14)
    g, h = (x.astype(np.float32) for x in sample_start(rng, (50,), task))
    a, b = KinematicBackend(task, geom), KinematicBackend(task, geom)
    for be in (a, b):
        be.allocate(50)
    ids = np.arange(50)
    a.reset(ids, start_pose(g, h, geom, task))
    b.reset_at_start(ids, g, h)
    assert np.array_equal(a._st.view(np.int64), b._st.view(np.int64))


def test_the_compiled_start_tells_its_observers_which_rigs_it_reset(cfg, geom):
    """reset_at_start notifies on_reset with the backend and the rigs started, as reset does."""
    from memetic_mj.rig.observers import BackendObserver

    class Seen(BackendObserver):
        def __init__(self):
            self.resets = []

        def on_reset(self, backend, ids):
            self.resets.append((backend, np.array(ids)))

    be = KinematicBackend(cfg.task, geom)
    seen = be.add_observer(Seen())
    be.allocate(6)
    be.reset_at_start(np.array([4, 1, 2]), np.zeros(3), np.full(3, 0.2))
    assert len(seen.resets) == 1 and seen.resets[0][0] is be
    assert seen.resets[0][1].tolist() == [4, 1, 2]


def test_a_backend_of_one_slot_holds_any_build_of_a_mixed_fleet(cfg, geom):
    """One slot of a mixed fleet: the slot takes the build it is given and moves with that
    build's geometry."""
    from memetic_mj.config import Fleet

    fleet = Fleet(wheelbase_spread=0.3, hitch_offset_spread=0.3, trailer_length_spread=0.3, seed=1).validate()
    task = dataclasses.replace(cfg.task, fleet=fleet)
    be = KinematicBackend(task, geom)
    be.allocate(1)
    ids = np.array([0])
    be.set_builds(ids, np.array([2]))
    st0 = np.array([[0.5, -0.2, 0.3, 0.1]])
    be.reset(ids, Pose(st0[:, :2], st0[:, 2], st0[:, 3]))
    be.step_actions(ids, np.array([1], np.int8))
    want = kinematic_step(st0, steer_command(np.array([1]), task), -task.speed_mps, task.control_period_s, be.builds[2])
    assert be.builds[2] != be.builds[0] and np.abs(be.state - want).max() <= 1e-13


def test_a_pose_becomes_a_state_row_for_any_batch_shape():
    """pose_to_state: (x, y, theta0, theta1) along the last axis, for one unbatched pose and for
    a (2, 3) batch of poses alike, as floats."""
    from memetic_mj.rig.kinematic import pose_to_state

    one = pose_to_state(Pose(np.array([1, 2]), np.array(0.5), np.array(-0.25)))
    assert one.dtype == np.float64 and one.tolist() == [1.0, 2.0, 0.5, -0.25]
    rng = np.random.default_rng(15)
    xy, th0, th1 = rng.normal(size=(2, 3, 2)), rng.normal(size=(2, 3)), rng.normal(size=(2, 3))
    batch = pose_to_state(Pose(xy, th0, th1))
    assert batch.shape == (2, 3, 4) and np.array_equal(batch, np.concatenate([xy, th0[..., None], th1[..., None]], -1))
