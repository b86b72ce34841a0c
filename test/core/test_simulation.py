"""The simulated robot's physics against closed forms: arcs, rotations, drift, splines, rules."""

import math

from bpo_ros.core.errors import ConfigurationError
from bpo_ros.core.simulation import BaseLimits, DiffDriveSim, FLOAT_EPSILON
from bpo_ros.core.simulation import JointTrajectoryFollower, LocalisationModel
import numpy as np
import pytest

#: Limits so high that every command is reached within one step.
INSTANT = BaseLimits(max_linear_speed_mps=100.0, max_angular_speed_radps=100.0,
                     max_linear_acceleration_mps2=1e3, max_angular_acceleration_radps2=1e3)


def run(sim, v_mps, w_radps, duration_s, dt_s):
    for _ in range(int(round(duration_s / dt_s))):
        sim.step(v_mps, w_radps, dt_s)


def angle_difference(a_rad, b_rad):
    return math.atan2(math.sin(a_rad - b_rad), math.cos(a_rad - b_rad))


# -- base ------------------------------------------------------------------------------

@pytest.mark.parametrize('dt_s', [0.01, 0.05, 0.2])
@pytest.mark.parametrize('w', [0.5, -1.3, 0.002])      # the last one nearly straight
def test_a_constant_twist_follows_its_circle_exactly(dt_s, w):
    x0, y0, yaw0 = 1.0, -2.0, 0.7
    v, t = 0.4, 4.0
    sim = DiffDriveSim((x0, y0, yaw0), INSTANT)
    run(sim, v, w, t, dt_s)
    radius = v / w
    centre = (x0 - radius * math.sin(yaw0), y0 + radius * math.cos(yaw0))
    expected = (centre[0] + radius * math.sin(yaw0 + w * t),
                centre[1] - radius * math.cos(yaw0 + w * t))
    x, y, yaw = sim.pose
    assert math.hypot(x - expected[0], y - expected[1]) < 1e-9
    assert abs(angle_difference(yaw, yaw0 + w * t)) < 1e-9
    assert sim.twist == (v, w)


def test_straight_lines_and_pure_rotations():
    sim = DiffDriveSim((0.5, 0.5, -math.pi / 3), INSTANT)
    run(sim, -0.25, 0.0, 2.0, 0.02)     # backwards
    x, y, yaw = sim.pose
    assert math.hypot(x - (0.5 - 0.5 * math.cos(-math.pi / 3)),
                      y - (0.5 - 0.5 * math.sin(-math.pi / 3))) < 1e-12
    run(sim, 0.0, 1.2, 5.0, 0.02)
    assert sim.pose[:2] == (x, y)
    assert abs(angle_difference(sim.pose[2], -math.pi / 3 + 6.0)) < 1e-9
    assert -math.pi <= sim.pose[2] < math.pi
    assert DiffDriveSim((0.0, 0.0, 7.0)).pose[2] == pytest.approx(7.0 - 2 * math.pi)


def test_speed_and_acceleration_limits():
    limits = BaseLimits()
    sim = DiffDriveSim(limits=limits)
    dt_s = 0.01
    speeds, rates = [], []
    for _ in range(200):
        sim.step(3.0, -5.0, dt_s)
        speeds.append(sim.twist[0])
        rates.append(sim.twist[1])
    expected_v = np.minimum(np.arange(1, 201) * limits.max_linear_acceleration_mps2 * dt_s,
                            limits.max_linear_speed_mps)
    expected_w = -np.minimum(np.arange(1, 201) * limits.max_angular_acceleration_radps2 * dt_s,
                             limits.max_angular_speed_radps)
    assert np.allclose(speeds, expected_v, atol=1e-12)
    assert np.allclose(rates, expected_w, atol=1e-12)
    # Then a stop command: braking at the acceleration limit.
    sim.step(0.0, 0.0, 0.1)
    assert sim.twist == pytest.approx((0.5 - 0.1, -1.5 + 0.3))


def test_odometry_drifts_by_its_scale_errors_and_starts_at_zero():
    sim = DiffDriveSim((3.0, 1.0, math.pi / 2), INSTANT, linear_scale_error=0.01,
                       angular_scale_error=0.02)
    assert sim.odometry_pose == (0.0, 0.0, 0.0)
    run(sim, 0.5, 0.0, 4.0, 0.02)       # 2 m straight ahead (+y in the planning frame)
    assert sim.pose[:2] == pytest.approx((3.0, 3.0), abs=1e-12)
    assert sim.odometry_pose == pytest.approx((2.02, 0.0, 0.0), abs=1e-12)
    assert sim.odometry_twist == pytest.approx((0.505, 0.0))
    run(sim, 0.0, 1.0, 1.5, 0.01)       # 1.5 rad on the spot
    assert abs(angle_difference(sim.pose[2], math.pi / 2 + 1.5)) < 1e-9
    assert sim.odometry_pose[2] == pytest.approx(1.5 * 1.02, abs=1e-9)
    assert sim.odometry_twist == pytest.approx((0.0, 1.02))
    # Without scale errors odometry is the truth, moved to start at the origin.
    exact = DiffDriveSim((3.0, 1.0, math.pi / 2), INSTANT)
    run(exact, 0.3, 0.4, 5.0, 0.05)
    x, y, yaw = exact.odometry_pose
    truth = exact.pose
    assert (truth[0] - 3.0, truth[1] - 1.0) == pytest.approx((-y, x), abs=1e-12)
    assert angle_difference(truth[2], yaw + math.pi / 2) == pytest.approx(0.0, abs=1e-12)


def test_bad_base_settings_are_refused():
    from bpo_ros.core.errors import InputError
    with pytest.raises(ConfigurationError, match='max_linear_speed_mps'):
        BaseLimits(max_linear_speed_mps=0.0)
    for name in ('linear_scale_error', 'angular_scale_error'):
        for value in (-0.5, 0.5):
            assert getattr(DiffDriveSim(**{name: value}), name) == value
        for value in (-0.5 - 1e-9, 0.5 + 1e-9, 2.0):
            with pytest.raises(ConfigurationError) as refused:
                DiffDriveSim(**{name: value})
            assert str(refused.value) == f'{name} = {value!r}; expected a number in [-0.5, 0.5]'
    with pytest.raises(InputError) as refused:
        DiffDriveSim(initial_pose=(0.0, float('nan'), 0.0))
    assert str(refused.value) == 'initial_pose = (0.0, nan, 0.0); expected finite numbers'
    assert DiffDriveSim(initial_pose=(1.0, 2.0, 7.0)).pose == pytest.approx(
        (1.0, 2.0, 7.0 - 2 * math.pi))


# -- joint trajectories ----------------------------------------------------------------

JOINTS = ('a', 'b', 'c')


def follower(**kwargs):
    settings = {'lower_limits': [-3.0, -3.0, 0.0], 'upper_limits': [3.0, 3.0, 0.5],
                'velocity_limits': [10.0, 10.0, 10.0], 'initial_positions': [0.0, 0.0, 0.0]}
    settings.update(kwargs)
    return JointTrajectoryFollower(JOINTS, **settings)


def test_cubic_hermite_passes_the_knots_with_their_velocities():
    arm = follower()
    times = [1.0, 2.0, 3.5]
    positions = [[0.5, -1.0, 0.1], [1.0, 0.0, 0.3], [0.2, 0.5, 0.2]]
    velocities = [[0.5, 1.0, 0.1], [-0.4, 0.8, 0.0], [0.0, 0.0, 0.0]]
    assert arm.accept(JOINTS, times, positions, velocities, now_s=10.0) == (True, '')
    knots_t = [10.0] + [10.0 + t for t in times]
    knots_p = [[0.0, 0.0, 0.0]] + positions
    knots_v = [[0.0, 0.0, 0.0]] + velocities
    for t, p, v in zip(knots_t, knots_p, knots_v):
        assert arm.sample(t) == pytest.approx(p, abs=1e-12)
        slope = (arm.sample(t + 1e-6) - arm.sample(t - 1e-6)) / 2e-6
        if t not in (knots_t[0], knots_t[-1]):          # the ends hold outside
            assert slope == pytest.approx(v, abs=1e-5)
    # At mid-segment a cubic Hermite is (p0 + p1) / 2 + h (v0 - v1) / 8.
    for i in range(3):
        h = knots_t[i + 1] - knots_t[i]
        mid = 0.5 * (np.array(knots_p[i]) + knots_p[i + 1]) + \
            h * (np.array(knots_v[i]) - knots_v[i + 1]) / 8.0
        assert arm.sample(knots_t[i] + h / 2) == pytest.approx(mid, abs=1e-12)


def test_positions_only_are_interpolated_linearly_and_followed():
    arm = follower()
    assert arm.accept(JOINTS, [2.0], [[1.0, -1.0, 0.4]], None, now_s=1.0)[0]
    assert arm.sample(1.5) == pytest.approx([0.25, -0.25, 0.1])
    assert arm.active
    for k in range(1, 301):
        arm.step(1.0 + 0.01 * k)
    assert arm.positions == pytest.approx([1.0, -1.0, 0.4])
    assert not arm.active and np.all(arm.velocities == 0.0)


def test_joints_are_mapped_by_name():
    arm = follower()
    assert arm.accept(['c', 'a', 'b'], [1.0], [[0.3, 1.0, 2.0]], [[0, 0, 0]], now_s=0.0)[0]
    for k in range(1, 201):
        arm.step(0.01 * k)
    assert arm.positions == pytest.approx([1.0, 2.0, 0.3])


@pytest.mark.parametrize('names, times, positions, velocities, reason', [
    ([], [1.0], [[]], None, 'empty trajectory: it has no joint names or no points'),
    (JOINTS, [], np.zeros((0, 3)), None, 'empty trajectory: it has no joint names or no points'),
    (['a', 'b', 'c', 'd'], [1.0], [[0, 0, 0, 0]], None,
     "unknown joints ['d']; this controller has ['a', 'b', 'c']"),
    (['a', 'b'], [1.0], [[0, 0]], None, "joints missing from the trajectory: ['c']"),
    (['a', 'a', 'b'], [1.0], [[0, 0, 0]], None, "joint names repeat: ['a', 'a', 'b']"),
    (JOINTS, [1.0, 1.0], [[0, 0, 0], [1, 1, 0]], None,
     'time_from_start of points 0 and 1 is not strictly increasing (1.0 s, 1.0 s)'),
    (JOINTS, [1.0, 2.0, 1.5], [[0, 0, 0]] * 3, None,
     'time_from_start of points 1 and 2 is not strictly increasing (2.0 s, 1.5 s)'),
    (JOINTS, [1.0, 2.0, 2.0], [[0, 0, 0]] * 3, None,
     'time_from_start of points 1 and 2 is not strictly increasing (2.0 s, 2.0 s)'),
    (JOINTS, [-1.0, 1.0], [[0, 0, 0]] * 2, None,
     'time_from_start of the first point is -1.0 s; expected >= 0'),
    (JOINTS, [1.0], [[0, 0, 0]], [[0, 1e-6, 0]],
     'the last point has velocities [0.0, 1e-06, 0.0]; expected zero (the trajectory must '
     'end at rest)'),
    (JOINTS, [1.0], [[0, 0]], None, '1 points of 3 joints expected; positions have shape (1, 2)'),
    (JOINTS, [1.0, 2.0], [[0, 0, 0]] * 2, [[0, 0, 0]],
     '2 points of 3 joints expected; positions have shape (2, 3), velocities (1, 3)'),
    (JOINTS, [1.0], [[0, float('nan'), 0]], None, 'a time, position or velocity is not finite'),
    (JOINTS, [1.0], [[0, 0, 0]], [[0, float('inf'), 0]],
     'a time, position or velocity is not finite'),
    (JOINTS, [float('nan')], [[0, 0, 0]], None, 'a time, position or velocity is not finite'),
    (JOINTS, [1.0], [['x', 0, 0]], None, 'positions or velocities are not numbers'),
    (JOINTS, [1.0], [[0, 0, 0]], [[None, {}, 0]], 'positions or velocities are not numbers'),
])
def test_each_rule_refuses_and_leaves_the_running_trajectory(
        names, times, positions, velocities, reason):
    arm, twin = follower(), follower()
    for controller in (arm, twin):
        assert controller.accept(JOINTS, [1.0], [[1.0, 1.0, 0.2]], None, now_s=0.0)[0]
        controller.step(0.0)
        controller.step(0.5)
    accepted, why = arm.accept(names, times, positions, velocities, now_s=0.5)
    assert not accepted and why == reason
    for k in range(1, 100):
        arm.step(0.5 + 0.01 * k)
        twin.step(0.5 + 0.01 * k)
        assert np.array_equal(arm.positions, twin.positions)
    assert arm.positions == pytest.approx([1.0, 1.0, 0.2])


def test_last_velocity_at_float_epsilon_is_accepted_and_past_ends_are_refused():
    arm = follower()
    assert arm.accept(JOINTS, [1.0], [[0, 0, 0]], [[FLOAT_EPSILON, 0, 0]], now_s=0.0)[0]
    accepted, why = arm.accept(JOINTS, [1.0, 2.0], [[0, 0, 0]] * 2, None, now_s=10.0,
                               start_s=7.5)
    assert not accepted and why == 'the trajectory ended at 9.500 s, before now (10.000 s)'
    accepted, why = arm.accept(JOINTS, [0.5, 1.0, 2.0], [[0, 0, 0]] * 3, None, now_s=10.0,
                               start_s=7.5)
    assert not accepted and why == 'the trajectory ended at 9.500 s, before now (10.000 s)'
    # Ending exactly now: taken, straight to its last point.
    assert arm.accept(JOINTS, [1.0, 2.0, 2.5], [[0.1, 0, 0], [0.3, 0.2, 0.2], [0.2, 0.1, 0.1]],
                      None, now_s=10.0, start_s=7.5)[0]
    assert arm.sample(10.0) == pytest.approx([0.2, 0.1, 0.1])
    assert arm.sample(11.0) == pytest.approx([0.2, 0.1, 0.1])
    # Started in the past, ending in the future: from where the joints are to the next
    # point still ahead.
    assert arm.accept(JOINTS, [1.0, 4.0], [[3, 3, 0.5], [0.6, 0.6, 0.3]], None, now_s=10.0,
                      start_s=8.0)[0]
    assert arm.sample(11.0) == pytest.approx([0.3, 0.3, 0.15])


def test_a_future_start_holds_until_then():
    arm = follower()
    assert arm.accept(JOINTS, [1.0], [[1.0, 1.0, 0.1]], None, now_s=0.0, start_s=2.0)[0]
    for k in range(1, 201):
        arm.step(0.01 * k)
    assert np.all(arm.positions == 0.0)
    for k in range(201, 400):
        arm.step(0.01 * k)
    assert arm.positions == pytest.approx([1.0, 1.0, 0.1])


def test_a_new_trajectory_replaces_the_running_one_from_the_current_state():
    arm = follower()
    assert arm.accept(JOINTS, [2.0], [[2.0, -2.0, 0.4]], [[0, 0, 0]], now_s=0.0)[0]
    for k in range(1, 101):
        arm.step(0.01 * k)
    here, moving = arm.positions, arm.velocities
    assert 0.5 < here[0] < 1.5 and moving[0] > 0.5
    assert arm.accept(JOINTS, [1.0], [[0.0, 0.0, 0.0]], [[0, 0, 0]], now_s=1.0)[0]
    assert arm.sample(1.0) == pytest.approx(here)
    # The new spline leaves with the current velocity: no kink.
    slope = (arm.sample(1.0 + 1e-6) - here) / 1e-6
    assert slope == pytest.approx(moving, rel=0.02)
    for k in range(101, 301):
        arm.step(0.01 * k)
    assert arm.positions == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)


def test_velocity_and_position_limits_hold():
    arm = follower(velocity_limits=[1.0, 0.2, 0.1])
    assert arm.accept(JOINTS, [0.1], [[2.0, -2.0, 0.9]], None, now_s=0.0)[0]   # c above 0.5
    dt_s = 0.02
    history = [arm.positions]
    for k in range(1, 600):
        arm.step(dt_s * k)
        history.append(arm.positions)
        assert np.all(np.abs(arm.velocities) <= [1.0 + 1e-9, 0.2 + 1e-9, 0.1 + 1e-9])
    history = np.array(history)
    assert history[50] == pytest.approx([1.0, -0.2, 0.1])       # at the speed limits after 1 s
    assert arm.positions == pytest.approx([2.0, -2.0, 0.5])       # c clamped at its limit
    assert np.all(history[:, 2] <= 0.5)
    assert not arm.active           # as close to the last point as the limits allow: over


def test_stalled_joints_accept_but_do_not_move():
    arm = follower()
    arm.stalled = True
    assert arm.accept(JOINTS, [0.5], [[1.0, 1.0, 0.2]], None, now_s=0.0)[0]
    for k in range(1, 101):
        arm.step(0.01 * k)
    assert np.all(arm.positions == 0.0) and np.all(arm.velocities == 0.0) and arm.active
    arm.stalled = False
    for k in range(101, 201):
        arm.step(0.01 * k)
    assert arm.positions == pytest.approx([1.0, 1.0, 0.2]) and not arm.active


def test_bad_follower_settings_are_refused():
    def refusal(make):
        with pytest.raises(ConfigurationError) as refused:
            make()
        return str(refused.value)
    assert refusal(lambda: JointTrajectoryFollower(['a', 'a'], [0, 0], [1, 1], [1, 1])) == \
        "joint_names = ['a', 'a']; expected distinct names"
    assert refusal(lambda: JointTrajectoryFollower([], [], [], [])) == \
        'joint_names = []; expected distinct names'
    assert refusal(lambda: follower(initial_positions=[0.0, 0.0, 1.0])) == \
        "initial_positions [0.0, 0.0, 1.0] of ('a', 'b', 'c'): outside the limits at ['c']"
    assert refusal(lambda: follower(initial_positions=[-3.5, 0.0, -0.1])) == \
        "initial_positions [-3.5, 0.0, -0.1] of ('a', 'b', 'c'): outside the limits at " \
        "['a', 'c']"
    assert refusal(lambda: follower(velocity_limits=[1.0, 0.0, 1.0])) == \
        "limits of ('a', 'b', 'c'): lower [-3.0, -3.0, 0.0], upper [3.0, 3.0, 0.5], velocity " \
        '[1.0, 0.0, 1.0]; expected lower <= upper and velocity > 0'
    assert 'expected lower <= upper' in refusal(lambda: follower(lower_limits=[-3.0, 3.5, 0.0]))
    for name in ('lower_limits', 'upper_limits', 'velocity_limits', 'initial_positions'):
        assert refusal(lambda: follower(**{name: [0.0, 1.0]})) == \
            f'{name} = [0.0, 1.0]; expected 3 finite numbers'
        assert refusal(lambda: follower(**{name: [0.0, float('nan'), 0.1]})) == \
            f'{name} = [0.0, nan, 0.1]; expected 3 finite numbers'
    # Equal limits (a locked joint) and positions on them are taken; by default the joints
    # start mid-range.
    locked = follower(lower_limits=[-3.0, 1.0, 0.0], upper_limits=[3.0, 1.0, 0.5],
                      initial_positions=[3.0, 1.0, 0.0])
    assert locked.positions.tolist() == [3.0, 1.0, 0.0] and not locked.active
    assert follower(initial_positions=None).positions.tolist() == [0.0, 0.0, 0.25]
    assert not follower().stalled


# -- localisation ----------------------------------------------------------------------

def test_fixes_are_truth_plus_bias_plus_the_claimed_noise():
    model = LocalisationModel(sigma_xy_m=0.02, sigma_yaw_rad=0.035, bias=(0.03, -0.01, 0.02),
                              seed=4)
    truth = (1.0, 2.0, 3.1)
    fixes = [model.fix(truth) for _ in range(4000)]
    poses = np.array([f.pose for f in fixes])
    errors = poses - truth
    errors[:, 2] = [angle_difference(yaw, truth[2]) for yaw in poses[:, 2]]
    n = len(fixes)
    assert errors.mean(axis=0) == pytest.approx([0.03, -0.01, 0.02],
                                                abs=4 * 0.035 / math.sqrt(n))
    assert errors.std(axis=0) == pytest.approx([0.02, 0.02, 0.035], rel=0.06)
    covariance = np.array(fixes[0].covariance).reshape(6, 6)
    assert covariance[0, 0] == covariance[1, 1] == pytest.approx(0.02 ** 2)
    assert covariance[5, 5] == pytest.approx(0.035 ** 2)
    assert np.count_nonzero(covariance) == 3
    # The same seed, the same fixes.
    again = LocalisationModel(sigma_xy_m=0.02, sigma_yaw_rad=0.035, bias=(0.03, -0.01, 0.02),
                              seed=4)
    assert again.fix(truth) == fixes[0]


def test_a_jump_moves_the_fixes_but_not_the_claimed_covariance():
    model = LocalisationModel(sigma_xy_m=0.0, sigma_yaw_rad=0.0, bias=(0.01, 0.02, -0.1))
    assert model.fix((1.0, 1.0, 0.0)).pose == pytest.approx((1.01, 1.02, -0.1))
    model.jump_m = 0.5
    fix = model.fix((1.0, 1.0, 0.0))
    assert fix.pose == pytest.approx((1.51, 1.02, -0.1))
    assert not any(fix.covariance)
    with pytest.raises(ConfigurationError, match='bias'):
        LocalisationModel(bias=(0.0, 0.0))
    for bias in (('a', 0.0, 0.0), None, (0.0, float('nan'), 0.0)):
        with pytest.raises(ConfigurationError) as refused:
            LocalisationModel(bias=bias)
        assert str(refused.value) == f'bias = {bias!r}; expected [dx m, dy m, dyaw rad]'
    for name, high in (('sigma_xy_m', 10.0), ('sigma_yaw_rad', math.pi)):
        assert getattr(LocalisationModel(**{name: high}), name) == high
        for value in (-1e-9, high * (1 + 1e-9)):
            with pytest.raises(ConfigurationError) as refused:
                LocalisationModel(**{name: value})
            assert str(refused.value) == f'{name} = {value!r}; expected a number in [0.0, {high}]'


# -- the rules, read exactly -----------------------------------------------------------------

def test_base_limits_are_taken_on_their_range_and_refused_off_it():
    for name in ('max_linear_speed_mps', 'max_angular_speed_radps',
                 'max_linear_acceleration_mps2', 'max_angular_acceleration_radps2'):
        for value in (1e-6, 1e3):
            assert getattr(BaseLimits(**{name: value}), name) == value
        for value in (0.0, 1e3 * (1 + 1e-9), float('nan'), True):
            with pytest.raises(ConfigurationError) as refused:
                BaseLimits(**{name: value})
            assert str(refused.value) == \
                f'base limits: {name} = {value!r}; expected a number in [1e-06, 1000.0]'


def test_a_base_refuses_a_non_finite_command_or_step_and_takes_a_zero_step():
    from bpo_ros.core.errors import InputError
    sim = DiffDriveSim((1.0, 2.0, 0.5), INSTANT)
    for v, w in ((float('nan'), 0.0), (0.0, float('inf')), (float('-inf'), float('nan'))):
        with pytest.raises(InputError) as refused:
            sim.step(v, w, 0.1)
        assert str(refused.value) == f'command ({v!r}, {w!r}); expected finite'
    for dt_s in (float('nan'), float('inf'), -0.01):
        with pytest.raises(InputError) as refused:
            sim.step(0.1, 0.0, dt_s)
        assert str(refused.value) == f'dt_s = {dt_s!r}; expected a finite number >= 0 [s]'
    sim.step(0.3, 0.2, 0.0)
    assert sim.pose == pytest.approx((1.0, 2.0, 0.5), abs=0.0)
    with pytest.raises(InputError) as refused:
        LocalisationModel().fix((1.0, 2.0))
    assert str(refused.value) == 'true_pose = (1.0, 2.0); expected (x [m], y [m], yaw [rad])'


def test_knots_are_interpolated_between_them_from_where_the_joints_are():
    from scipy.interpolate import CubicHermiteSpline
    # Positions only: straight lines from the joints' present positions (not zero).
    arm = follower(initial_positions=[0.5, -0.4, 0.1])
    assert arm.accept(JOINTS, [2.0, 2.5], [[1.5, 0.6, 0.3], [0.5, 0.6, 0.5]], None,
                      now_s=1.0)[0]
    for t, share in ((1.5, 0.25), (2.0, 0.5), (2.75, 0.875)):
        expected = np.array([0.5, -0.4, 0.1]) + share * np.array([1.0, 1.0, 0.2])
        assert arm.sample(t) == pytest.approx(expected, abs=1e-12), t
    assert arm.sample(3.25) == pytest.approx([1.0, 0.6, 0.4], abs=1e-12)
    # With velocities: the cubic Hermite spline through the knots (scipy's), inside the
    # segments too, over segments of 2 s and 0.5 s with velocities at both ends of the first.
    arm = follower(initial_positions=[0.2, -0.1, 0.05])
    times = [0.5, 2.5, 3.0]
    positions = [[0.5, -1.0, 0.1], [1.0, 0.0, 0.3], [0.2, 0.5, 0.2]]
    velocities = [[0.5, 1.0, 0.1], [-0.4, 0.8, 0.05], [0.0, 0.0, 0.0]]   # at rest at the end
    assert arm.accept(JOINTS, times, positions, velocities, now_s=4.0) == (True, '')
    spline = CubicHermiteSpline([4.0] + [4.0 + t for t in times],
                                [[0.2, -0.1, 0.05]] + positions, [[0.0] * 3] + velocities)
    for t in np.linspace(4.0, 7.0, 61):
        assert arm.sample(t) == pytest.approx(spline(t), abs=1e-12), t


def test_a_point_below_a_lower_limit_is_followed_to_the_limit():
    arm = follower(initial_positions=[0.0, 0.0, 0.2])
    assert arm.accept(JOINTS, [0.5], [[-1.0, 0.5, -0.3]], None, now_s=0.0)[0]   # c below 0
    for k in range(1, 201):
        arm.step(0.01 * k)
        assert arm.positions[2] >= 0.0
    assert arm.positions == pytest.approx([-1.0, 0.5, 0.0]) and not arm.active


def test_a_trajectory_from_time_zero_keeps_its_velocities_and_a_later_start_holds_at_rest():
    from scipy.interpolate import CubicHermiteSpline
    arm = follower(initial_positions=[0.2, 0.0, 0.1])
    # Starting later, with a first point at time 0 (allowed: >= 0): that point is the
    # start, and its velocities count.
    times, positions = [0.0, 1.0, 3.0], [[0.2, 0.0, 0.1], [1.0, 1.0, 0.3], [0.5, 2.0, 0.2]]
    velocities = [[0.4, -0.3, 0.1], [0.2, 0.9, 0.0], [0.0, 0.0, 0.0]]
    assert arm.accept(JOINTS, times, positions, velocities, now_s=2.0, start_s=2.5) == \
        (True, '')
    spline = CubicHermiteSpline([2.5 + t for t in times], positions, velocities)
    for t in np.linspace(2.5, 5.5, 31):
        assert arm.sample(t) == pytest.approx(spline(t), abs=1e-12), t
    # Moving, it takes a trajectory that starts later: it holds still until then, leaving
    # from rest (zero velocity at the start), not with the velocity it had.
    for k in range(1, 151):
        arm.step(2.0 + 0.01 * k)
    assert np.any(np.abs(arm.velocities) > 0.1)
    here = arm.positions
    assert arm.accept(JOINTS, [1.0], [[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]], now_s=3.5,
                      start_s=4.0)[0]
    assert arm.sample(3.8) == pytest.approx(here) and arm.sample(4.0) == pytest.approx(here)
    slope = (arm.sample(4.0 + 1e-6) - arm.sample(4.0)) / 1e-6
    assert np.all(np.abs(slope) < 1e-4), slope


def test_a_three_point_trajectory_is_followed_to_its_end_and_a_repeated_step_changes_nothing():
    arm = follower()
    points = [[0.5, 0.2, 0.1], [1.0, 0.5, 0.2], [0.8, 0.3, 0.4]]
    assert arm.accept(JOINTS, [0.5, 1.0, 1.5], points, None, now_s=0.0)[0]
    for k in range(1, 200):
        arm.step(0.01 * k)
        velocities = arm.velocities
        arm.step(0.01 * k)                      # the same instant again: nothing moves
        assert np.array_equal(arm.velocities, velocities)
        assert np.all(np.isfinite(arm.velocities))
        if 0.01 * k < 1.5:
            assert arm.active
    assert arm.positions == pytest.approx([0.8, 0.3, 0.4]) and not arm.active
    # Without a time given, now is 0.
    arm = follower()
    assert arm.accept(JOINTS, [2.0], [[1.0, 1.0, 0.2]])[0]
    assert arm.sample(1.0) == pytest.approx([0.5, 0.5, 0.1])


def test_a_hold_at_the_end_is_followed_until_its_last_time():
    arm = follower()
    points = [[0.5, 0.2, 0.1], [1.0, 0.5, 0.2], [1.0, 0.5, 0.2]]
    assert arm.accept(JOINTS, [0.5, 1.0, 2.0], points, None, now_s=0.0)[0]
    for k in range(1, 200):
        arm.step(0.01 * k)
        assert arm.active, 0.01 * k          # at its last point from 1 s, holding until 2 s
    arm.step(2.0)
    assert not arm.active


def test_a_point_exactly_now_is_left_from_where_the_joints_are():
    arm = follower(initial_positions=[0.3, 0.3, 0.3])
    # Started 2 s ago: its first point is due now, but the joints are elsewhere.
    assert arm.accept(JOINTS, [2.0, 4.0], [[1.0, 1.0, 0.1], [2.0, 2.0, 0.2]], None,
                      now_s=10.0, start_s=8.0)[0]
    assert arm.sample(10.0) == pytest.approx([0.3, 0.3, 0.3])
    assert arm.sample(11.0) == pytest.approx([1.15, 1.15, 0.25])


def test_the_localisation_defaults_are_amcl_like_and_seeded():
    model = LocalisationModel()
    assert (model.sigma_xy_m, model.sigma_yaw_rad, model.bias) == (0.02, 0.035, (0.0, 0.0, 0.0))
    assert model.fix((1.0, 2.0, 0.5)) == LocalisationModel(seed=0).fix((1.0, 2.0, 0.5))
