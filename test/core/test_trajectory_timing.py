"""
Rest-to-rest joint moves and their sampling, against closed forms and finite differences.

Oracles share no code with the module: the time-optimal straight-line move's duration is
worked out here from the binding joint limits, velocities and accelerations are checked
against finite differences of the positions, samples against the rule stated for them.
"""

import math

from bpo_ros.core.errors import ConfigurationError, InputError
from bpo_ros.core.trajectory_timing import _sample_times, joint_move, line_knots
from bpo_ros.core.trajectory_timing import sample_segments, Segment, trapezoid
import numpy as np
import pytest
from scipy.interpolate import CubicSpline


def optimal_line_time_s(delta, velocity, acceleration):
    """Fastest rest-to-rest time along a straight joint line within box limits."""
    moving = np.abs(delta) > 0
    # Path parameter s in [0, 1]: joint j moves delta_j ds, so ds/dt <= v_j / |delta_j|.
    speed = min(v / abs(d) for d, v in zip(delta[moving], velocity[moving]))
    push = min(a / abs(d) for d, a in zip(delta[moving], acceleration[moving]))
    if speed * speed / push >= 1.0:          # never reaches the top speed: a triangle
        return 2.0 * math.sqrt(1.0 / push)
    return 1.0 / speed + speed / push


CASES = [
    (np.array([0.0, 1.0]), np.array([1.0, 1.5]), np.array([1.0, 1.0]), np.array([2.0, 2.0])),
    (np.array([0.5, -1.0, 2.0]), np.array([-1.5, 0.2, 2.0]), np.array([0.8, 2.0, 1.0]),
     np.array([0.5, 4.0, 1.0])),
    # Speed bound by one joint, acceleration by the other.
    (np.array([0.0, 0.0]), np.array([2.0, 1.0]), np.array([0.5, 2.0]), np.array([10.0, 0.5])),
    (np.array([0.0]), np.array([0.02]), np.array([1.0]), np.array([2.0])),       # triangle
    (np.array([1.0, 2.0]), np.array([1.0, 2.0 - 1e-6]), np.array([1.0, 1.0]),
     np.array([1.0, 1.0])),
]


@pytest.mark.parametrize('start, goal, velocity, acceleration', CASES)
def test_a_joint_move_is_the_fastest_within_the_limits(start, goal, velocity, acceleration):
    names = tuple(f'j{k}' for k in range(len(start)))
    move = joint_move(names, start, goal, velocity, acceleration, 0.001)
    expected = optimal_line_time_s(goal - start, velocity, acceleration)
    assert move.duration_s == pytest.approx(expected, rel=1e-9)
    assert move.times_s[0] == 0.0 and np.all(np.diff(move.times_s) > 0)
    assert np.all(np.diff(move.times_s) <= 0.001 + 1e-12)
    assert np.array_equal(move.positions[0], start)
    assert np.allclose(move.positions[-1], goal, atol=1e-12, rtol=0)
    assert np.all(move.velocities[[0, -1]] == 0) and np.all(move.accelerations[[0, -1]] == 0)
    assert np.all(np.abs(move.velocities) <= velocity * (1 + 1e-9))
    assert np.all(np.abs(move.accelerations) <= acceleration * (1 + 1e-9))
    # On the straight line, every sample.
    share = (move.positions - start) @ (goal - start) / np.dot(goal - start, goal - start)
    assert np.allclose(move.positions, start + share[:, None] * (goal - start), atol=1e-12)
    assert np.all(np.diff(share) >= -1e-12)
    # The velocities and accelerations are those of the positions.
    t, q, qd = move.times_s, move.positions, move.velocities
    central = (q[2:] - q[:-2]) / (t[2:] - t[:-2])[:, None]
    assert np.allclose(central, qd[1:-1], atol=2e-3 * np.max(velocity))
    moved = np.sum(0.5 * (qd[1:] + qd[:-1]) * np.diff(t)[:, None], axis=0)
    assert np.allclose(moved, goal - start, atol=1e-5)
    qdd = move.accelerations
    change = (qd[2:] - qd[:-2]) / (t[2:] - t[:-2])[:, None]
    # Away from the profile's switches (a sample or two), the velocities change as the
    # accelerations say, speeding up and slowing down.
    agree = np.all(np.abs(change - qdd[1:-1]) <= 1e-6 + 1e-9 * np.abs(qdd[1:-1]), axis=1)
    assert agree.mean() > 0.95 or len(t) < 20
    assert move.joint_names == names
    assert move.waypoint_indices.dtype == np.int64 and len(move.waypoint_indices) == 0
    assert move.cleaning_start_s == 0.0 and move.cleaning_end_s == 0.0
    # Time-optimal: some joint at its acceleration limit while speeding up.
    assert np.max(np.abs(move.accelerations[1]) / acceleration) == pytest.approx(1.0)
    # Symmetric: halfway in time, halfway there.
    assert np.allclose(move.position_at(0.5 * move.duration_s), 0.5 * (start + goal),
                       atol=1e-9)


def test_a_move_to_where_the_joints_are_holds_them():
    move = joint_move(('a', 'b'), [0.3, -0.2], [0.3, -0.2], [1.0, 1.0], [1.0, 1.0], 0.05)
    assert move.times_s.tolist() == [0.0, 0.05]
    assert np.all(move.positions == [0.3, -0.2]) and np.all(move.velocities == 0)
    assert move.positions.shape == move.velocities.shape == move.accelerations.shape == (2, 2)
    assert move.contact_length_m.shape == (2,) and np.all(move.contact_length_m == 0)
    # Column vectors are taken as the joints' values too.
    column = joint_move(('a', 'b'), [[0.0], [1.0]], np.array([[1.0], [1.5]]), [[1.0], [1.0]],
                        np.array([[2.0], [2.0]]), 0.05)
    assert column.duration_s == pytest.approx(1.5) and column.positions.shape[1] == 2
    assert trapezoid(np.array([1.0]), np.array([1.0]), np.ones(1), np.ones(1)) is None


def test_a_joint_move_refuses_bad_input_naming_it():
    names = ('a', 'b')
    for start, goal, velocity, acceleration, words in (
            ([0.0], [1.0, 1.0], [1.0, 1.0], [1.0, 1.0],
             'start = [0.0]; expected 2 finite values for [' + repr('a') + ', ' + repr('b')),
            ([0.0, 0.0], [1.0, np.nan], [1.0, 1.0], [1.0, 1.0], 'goal = [1.0, nan]'),
            ([0.0, 0.0], [1.0, 1.0], [1.0, np.inf], [1.0, 1.0], 'velocity_limits = [1.0, inf]'),
            ([0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [1.0], 'acceleration_limits = [1.0]'),
            ([0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [1.0, 1.0], 'limits must be > 0: velocity '
             '[1.0, 0.0], acceleration [1.0, 1.0]'),
            ([0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [-1.0, 1.0], 'limits must be > 0'),
            ([0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [1.0, 0.0], 'limits must be > 0: velocity '
             '[1.0, 1.0], acceleration [1.0, 0.0]')):
        with pytest.raises(InputError) as refused:
            joint_move(names, start, goal, velocity, acceleration, 0.05)
        assert words in str(refused.value)
    for period in (0.0, 1e-4, 11.0, float('nan')):
        with pytest.raises(ConfigurationError) as refused:
            joint_move(names, [0, 0], [1, 1], [1, 1], [1, 1], period)
        assert str(refused.value) == f'sample_period_s = {period!r}; expected a number in ' \
            '[0.001, 10.0]'


def test_samples_are_every_period_plus_the_ends_and_marks_exactly():
    times = _sample_times(1.0, np.array([0.305, 0.5]), 0.1)
    # Regular 0.1 .. 0.9, less 0.3 (closer than a tenth of a period to 0.305) and 0.5 (a
    # mark, exactly).
    assert np.allclose(times, [0.0, 0.1, 0.2, 0.305, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    assert {0.0, 0.305, 0.5, 1.0} <= set(times.tolist())
    # A regular sample a tenth of a period or more from every exact one stays.
    kept = _sample_times(1.0, np.array([0.32]), 0.1)
    assert np.any(np.isclose(kept, 0.3)) and 0.32 in kept.tolist() and len(kept) == 12
    # The end is an exact sample too: 0.9 stays 0.05 before an end at 0.95, goes 0.005
    # before one at 0.905; none is past the end.
    assert np.allclose(_sample_times(0.95, np.zeros(0), 0.1)[-2:], [0.9, 0.95])
    assert np.allclose(_sample_times(0.905, np.zeros(0), 0.1)[-2:], [0.8, 0.905])
    assert _sample_times(0.05, np.zeros(0), 0.1).tolist() == [0.0, 0.05]


def test_knots_are_evenly_spaced_and_at_most_a_step_apart():
    start, goal = np.array([0.0, 1.0]), np.array([0.35, 0.9])
    knots = line_knots(start, goal, 0.1)
    assert len(knots) == 5                      # ceil(0.35 / 0.1) = 4 pieces
    assert np.array_equal(knots[0], start) and np.allclose(knots[-1], goal)
    steps = np.diff(knots, axis=0)
    assert np.allclose(steps, steps[0]) and np.max(np.abs(steps)) <= 0.1
    assert len(line_knots(start, start + [0.1, 0.0], 0.1)) == 2
    assert len(line_knots(start, start, 0.1)) == 2


def test_segments_are_glued_at_rest_and_the_marks_timed():
    a = trapezoid(np.array([0.0]), np.array([1.0]), np.ones(1), np.ones(1))
    b = trapezoid(np.array([1.0]), np.array([0.5]), np.ones(1), np.ones(1))
    marks = [(-1, 0.0, 0), (0, 0.5, 1), (1, 0.123, 2), (1, b.duration_s, 3)]
    joined = sample_segments(('j',), [a, b], marks, np.array([7, 8, 9, 6]), np.zeros(1), 0.1)
    assert joined.joint_names == ('j',)
    # Each segment's own marks: 0.123 s into the second, not into the first.
    assert a.duration_s + 0.123 in joined.times_s.tolist()
    assert 0.123 not in joined.times_s.tolist()
    assert np.all(np.diff(joined.times_s) <= 0.1 + 1e-12)
    assert joined.duration_s == pytest.approx(a.duration_s + b.duration_s)
    assert np.all(np.diff(joined.times_s) > 0)              # the junction once
    junction = int(np.argmin(np.abs(joined.times_s - a.duration_s)))
    assert joined.times_s[junction] == pytest.approx(a.duration_s, abs=1e-12)
    assert joined.positions[junction] == pytest.approx([1.0])
    assert joined.velocities[junction] == pytest.approx([0.0], abs=1e-12)
    assert joined.waypoint_indices.tolist() == [7, 8, 9, 6]
    assert joined.waypoint_times_s == pytest.approx(
        [0.0, 0.5, a.duration_s + 0.123, a.duration_s + b.duration_s])
    assert joined.cleaning_start_s == 0.0
    assert joined.cleaning_end_s == pytest.approx(a.duration_s + b.duration_s)
    assert 0.5 in joined.times_s.tolist()
    assert np.allclose(joined.positions[-1], [0.5]) and np.all(joined.contact_length_m == 0)


def test_sampled_segments_rest_at_their_ends_and_carry_their_contact_length():
    # Two made-up segments that do not come to rest by themselves (velocity 1 throughout):
    # the samples at each end are at rest all the same; the second cleans (contact), from
    # 0.5 m swept before it, growing with its path parameter.
    def moving(t):
        t = np.asarray(t, dtype=float)
        return (t[:, None] * np.ones(2), np.ones((len(t), 2)), np.full((len(t), 2), 0.5),
                t / 0.4)
    first = Segment(moving, 0.4, np.zeros(0), 0.0, False)
    cleaning = Segment(moving, 0.4, np.zeros(0), 0.5, True)
    joined = sample_segments(('a', 'b'), [first, cleaning], [], np.zeros(0, np.int64),
                             np.zeros(2), 0.1)
    ends = np.isclose(joined.times_s, 0.4) | np.isclose(joined.times_s, 0.8) | \
        (joined.times_s == 0.0)
    assert ends.sum() == 3
    assert np.all(joined.velocities[ends] == 0) and np.all(joined.accelerations[ends] == 0)
    assert np.all(joined.velocities[~ends] == 1.0) and np.all(joined.accelerations[~ends] == 0.5)
    inside_first = joined.times_s <= 0.4 + 1e-12
    assert np.all(joined.contact_length_m[inside_first] == 0.0)
    local = joined.times_s[~inside_first] - 0.4
    assert np.allclose(joined.contact_length_m[~inside_first], 0.5 + local / 0.4)


@pytest.mark.parametrize('shape', ['smooth', 'random walk'])
def test_a_timed_spline_keeps_every_limit_between_its_grid_points(shape):
    """Sampled 400 times per grid interval, joints and tool within their limits (1e-6)."""
    from bpo_ros.core.trajectory_timing import toppra_segment
    rng = np.random.default_rng(8 if shape == 'smooth' else 9)
    for _ in range(40):
        count = int(rng.choice([4, 6, 12, 30]))
        ss = np.concatenate([[0.0], np.cumsum(rng.uniform(0.02, 0.1, count - 1))])
        if shape == 'smooth':
            knots = rng.uniform(0.2, 1.0, 6) * np.sin(rng.uniform(1, 6, 6) * ss[:, None] +
                                                      rng.uniform(0, 6, 6))
        else:
            knots = np.cumsum(rng.normal(scale=0.15, size=(count, 6)), axis=0)
        tool = np.concatenate([[0.0], np.cumsum(rng.uniform(0.005, 0.08, count - 1))])
        velocity, acceleration = rng.uniform(0.5, 2.5, 6), rng.uniform(1.0, 8.0, 6)
        tool_speed, tool_acceleration = rng.uniform(0.05, 0.3), rng.uniform(0.2, 1.0)
        segment = toppra_segment(knots, ss, tool, velocity, acceleration, tool_speed,
                                 tool_acceleration)
        t = np.linspace(0.0, segment.duration_s, 400 * 2 * (count - 1) + 1)
        _, qd, qdd, s = segment.evaluate(t)
        assert np.all(np.abs(qd) <= velocity * (1 + 1e-6))
        assert np.all(np.abs(qdd) <= acceleration * (1 + 1e-6))
        # The tool's coordinate (its path length, splined as the joints are): its rate by
        # differences of the samples, within the differences' error.
        length = CubicSpline(ss, tool)(s)
        assert np.max(np.abs(np.diff(length) / np.diff(t))) <= tool_speed * (1 + 1e-4)
