"""The kinematic model against hand-derived answers."""

import dataclasses
import math

import numpy as np
from numpy.testing import assert_allclose

from memetic_mj.rig.kinematic import kinematic_step
from memetic_mj.rig.task import Pose, trailer_rear_xy


def roll(state, steer, v, t_total, geom, dt=0.1, substeps=4):
    st = np.array(state, float)
    for _ in range(int(round(t_total / dt))):
        st = kinematic_step(st, np.asarray(steer), v, dt, geom, substeps)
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
    coarse = roll(start, 0.0, -0.5, 3.0, geom, substeps=1)
    fine = roll(start, 0.0, -0.5, 3.0, geom, substeps=64)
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
