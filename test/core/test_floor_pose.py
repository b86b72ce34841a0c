"""
Floor poses and a base's motion, against homogeneous matrices, atan2 and a fine integration.

Oracles share no code with the module: poses compose as 3 x 3 planar transforms, angles
wrap as atan2(sin, cos) does, an arc is the unicycle integrated in 20 000 small steps.
"""

import math
from types import SimpleNamespace

from bpo_ros.core.errors import InputError
from bpo_ros.core.floor_pose import arc, checked_floor_pose, compose_floor_poses
from bpo_ros.core.floor_pose import invert_floor_pose, limited, limited_twist, wrap_angle
import numpy as np
import pytest


def matrix(pose):
    x, y, yaw = pose
    return np.array([[math.cos(yaw), -math.sin(yaw), x], [math.sin(yaw), math.cos(yaw), y],
                     [0.0, 0.0, 1.0]])


def pose_of(transform):
    return np.array([transform[0, 2], transform[1, 2],
                     math.atan2(transform[1, 0], transform[0, 0])])


def same_angle(a, b, tolerance=1e-12):
    return abs(math.remainder(a - b, 2 * math.pi)) <= tolerance


def test_angles_wrap_into_minus_pi_to_pi():
    rng = np.random.default_rng(3)
    for angle in np.concatenate([rng.uniform(-50, 50, 500), np.arange(-8, 9) * math.pi / 2]):
        wrapped = wrap_angle(float(angle))
        assert -math.pi <= wrapped < math.pi
        assert same_angle(wrapped, angle, 1e-12 * max(1.0, abs(angle)))
        assert wrapped == pytest.approx(math.atan2(math.sin(angle), math.cos(angle)),
                                        abs=1e-9) or \
            abs(wrapped + math.pi) < 1e-9                  # pi itself wraps to -pi
    assert wrap_angle(math.pi) == -math.pi and wrap_angle(-math.pi) == -math.pi
    assert wrap_angle(0.0) == 0.0 and wrap_angle(0.5) == 0.5 and wrap_angle(-0.5) == -0.5
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2, abs=1e-15)


def integrated(pose, v, w, dt, steps=20000):
    x, y, yaw = pose
    h = dt / steps
    for _ in range(steps):             # midpoint rule: second order in h
        mid = yaw + 0.5 * w * h
        x, y, yaw = x + v * h * math.cos(mid), y + v * h * math.sin(mid), yaw + w * h
    return x, y, yaw


@pytest.mark.parametrize('v, w, dt', [(0.3, 0.0, 0.5), (0.3, 0.8, 0.5), (-0.2, 0.5, 1.0),
                                      (0.25, -1.2, 2.0), (0.0, 0.8, 0.7), (0.1, 3.0, 2.5),
                                      (0.2, 1e-13, 1.0), (0.3, 0.8, 0.0)])
def test_an_arc_is_the_unicycle_integrated(v, w, dt):
    start = (0.4, -1.1, 2.9)
    x, y, yaw = arc(start, v, w, dt)
    ox, oy, oyaw = integrated(start, v, w, dt)
    assert math.hypot(x - ox, y - oy) < 1e-9
    assert same_angle(yaw, oyaw, 1e-9) and -math.pi <= yaw < math.pi
    # On a circle of radius v / w about the centre left of the start heading.
    if abs(w) > 1e-6:
        radius = v / w
        cx, cy = start[0] - radius * math.sin(start[2]), start[1] + radius * math.cos(start[2])
        assert math.hypot(x - cx, y - cy) == pytest.approx(abs(radius), abs=1e-12)


def test_commands_are_limited_in_size_and_in_change():
    assert limited(0.5, 0.0, 0.1, 1.0) == 0.1                # by the change
    assert limited(-0.5, 0.0, 0.1, 1.0) == -0.1
    assert limited(0.05, 0.0, 0.1, 1.0) == 0.05              # within both
    assert limited(2.0, 0.95, 0.1, 1.0) == 1.0               # by the size
    assert limited(-2.0, -0.95, 0.1, 1.0) == -1.0
    assert limited(0.0, 0.95, 0.1, 1.0) == pytest.approx(0.85)
    assert limited(0.3, 0.3, 0.0, 1.0) == 0.3
    # A previous command beyond the size (the limit lowered): it comes down by the change.
    assert limited(2.0, 1.5, 0.1, 1.0) == 1.4
    limits = SimpleNamespace(max_linear_speed_mps=0.3, max_angular_speed_radps=0.8,
                             max_linear_acceleration_mps2=0.4,
                             max_angular_acceleration_radps2=1.5)
    assert limited_twist((1.0, -2.0), (0.0, 0.0), limits, 0.1) == pytest.approx((0.04, -0.15))
    assert limited_twist((1.0, -2.0), (0.29, -0.79), limits, 0.1) == pytest.approx((0.3, -0.8))
    assert limited_twist((0.1, 0.2), (0.1, 0.2), limits, 0.0) == (0.1, 0.2)
    assert limited_twist((0.0, 0.0), (0.3, 0.8), limits, 0.5) == pytest.approx((0.1, 0.05))


def test_poses_compose_and_invert_as_planar_transforms():
    rng = np.random.default_rng(11)
    for _ in range(200):
        a = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-4, 4)])
        b = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-4, 4)])
        composed = compose_floor_poses(a, b)
        expected = pose_of(matrix(a) @ matrix(b))
        assert np.allclose(composed[:2], expected[:2], atol=1e-12)
        assert same_angle(composed[2], expected[2], 1e-12)
        assert -math.pi <= composed[2] < math.pi
        inverse = invert_floor_pose(a)
        expected = pose_of(np.linalg.inv(matrix(a)))
        assert np.allclose(inverse[:2], expected[:2], atol=1e-12)
        assert same_angle(inverse[2], expected[2], 1e-12)
        assert np.allclose(compose_floor_poses(a, inverse)[:2], 0.0, atol=1e-12)
        assert same_angle(compose_floor_poses(inverse, a)[2], 0.0)
    # By hand: a quarter turn left then 1 m ahead is 1 m to the left.
    assert np.allclose(compose_floor_poses((1.0, 2.0, math.pi / 2), (1.0, 0.0, 0.0)),
                       (1.0, 3.0, math.pi / 2))
    assert np.allclose(invert_floor_pose((1.0, 0.0, math.pi / 2)), (0.0, 1.0, -math.pi / 2))


def test_a_pose_is_three_finite_numbers():
    assert checked_floor_pose([1, 2.5, np.float32(0.5)], 'goal') == (1.0, 2.5, 0.5)
    assert all(type(v) is float for v in checked_floor_pose(np.array([1, 2, 3]), 'goal'))
    for value in ((1.0, 2.0), (1.0, 2.0, 3.0, 4.0), None, 'abc', (1.0, 'x', 0.0)):
        with pytest.raises(InputError) as refused:
            checked_floor_pose(value, 'the goal')
        assert str(refused.value) == (f'the goal = {value!r}; expected (x [m], y [m], '
                                      'yaw [rad])')
    for value in ((1.0, float('nan'), 0.0), (float('inf'), 0.0, 0.0), (0.0, 0.0, -math.inf)):
        with pytest.raises(InputError) as refused:
            checked_floor_pose(value, 'pose')
        assert str(refused.value) == f'pose = {value!r}; expected finite numbers'
