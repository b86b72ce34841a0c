"""
The cleaning-time model and the coverage path's lengths, against oracles sharing no code.

- A move from rest to rest: simulated in small time steps (accelerate, cruise, brake), not
  the closed-form trapezoid.
- A path: walked waypoint by waypoint in plain Python.
"""

import math

from bpo_ros.core.cleaning_time import cleaning_time_s, motion_time_s
from bpo_ros.core.coverage_path_types import CoveragePath, CoveragePathOptions
from bpo_ros.core.errors import ConfigurationError, InputError
import numpy as np
import pytest


def simulated_motion_time(length, speed, acceleration, step=1e-4):
    """
    Time of the fastest rest-to-rest move of ``length`` under the speed and acceleration.

    A move from rest to rest is symmetric in time: both halves are simulated at once, in
    small steps from each end at full acceleration (up to the speed), until they meet;
    the last step is cut where they do.
    """
    if length <= 0:
        return 0.0
    covered = velocity = time = 0.0                 # by each half
    while True:
        new_velocity = min(velocity + acceleration * step, speed)
        advance = 0.5 * (velocity + new_velocity) * step
        if 2.0 * (covered + advance) >= length:
            # Within this step: the part of it that closes the gap, at its mean speed.
            return 2.0 * (time + step * (0.5 * length - covered) / advance)
        covered, velocity, time = covered + advance, new_velocity, time + step


@pytest.mark.parametrize('length, speed, acceleration', [
    (1.0, 0.2, 0.5),      # a trapezoid: 0.08 m to reach the speed
    (0.05, 0.2, 0.5),     # a triangle: the speed is never reached
    (0.08, 0.2, 0.5),     # exactly the ramps' length
    (0.3, 0.1, 2.0),
    (0.002, 0.5, 0.1),
])
def test_a_move_takes_the_simulated_time(length, speed, acceleration):
    simulated = simulated_motion_time(length, speed, acceleration)
    assert float(motion_time_s(length, speed, acceleration)) == \
        pytest.approx(simulated, rel=1e-4, abs=1e-5)


def test_moves_by_hand_and_over_arrays():
    # Trapezoid: 1 m at 0.2 m/s, 0.5 m/s^2: 0.4 s up, 0.4 s down (0.08 m), 0.92 m cruising.
    assert float(motion_time_s(1.0, 0.2, 0.5)) == pytest.approx(0.8 + 0.92 / 0.2)
    # Triangle: 0.02 m: up half way in sqrt(0.02 / 0.5) s, then down as long.
    assert float(motion_time_s(0.02, 0.2, 0.5)) == pytest.approx(2 * math.sqrt(0.02 / 0.5))
    lengths = np.array([0.0, 0.02, 0.08, 1.0, -0.5])
    times = motion_time_s(lengths, 0.2, 0.5)
    assert times.shape == (5,)
    assert times.tolist() == pytest.approx([0.0, 2 * math.sqrt(0.04), 0.8, 5.4, 0.0])
    # Continuous where the triangle becomes a trapezoid.
    ramp = 0.2 ** 2 / 0.5
    assert float(motion_time_s(ramp * (1 - 1e-9), 0.2, 0.5)) == \
        pytest.approx(float(motion_time_s(ramp * (1 + 1e-9), 0.2, 0.5)), rel=1e-6)


def straight_strips(strips, spacing=0.02, gap=0.1, height=0.8, tilt=0.0):
    """
    Make a path of parallel strips along x, ``strips`` waypoints each, normals tilted.

    The tilt about y alternates in sign from strip to strip (a folded surface): the lifted
    ends of two strips are then farther apart or nearer than the ends themselves.
    """
    positions, normals, strip_ids, discs = [], [], [], []
    for strip, count in enumerate(strips):
        turn = tilt if strip % 2 == 0 else -tilt
        for k in range(count):
            positions.append([k * spacing, strip * gap, height])
            normals.append([math.sin(turn), 0.0, math.cos(turn)])
            strip_ids.append(strip)
            discs.append(3 * strip + k % 3)
    return CoveragePath(np.array(positions, dtype=float), np.array(normals),
                        np.array(strip_ids), np.array(discs))


def walked_time(path, speed, options):
    """Walk the time model waypoint by waypoint: strips, then lift, move, put down."""
    total, previous_end = 0.0, None
    position = [tuple(p) for p in path.positions]
    lifted = [tuple(p + options.transfer_clearance_m * n)
              for p, n in zip(path.positions, path.normals)]
    for strip in range(path.strip_count):
        members = [k for k in range(len(path)) if path.strips[k] == strip]
        length = sum(math.dist(position[a], position[b]) for a, b in zip(members, members[1:]))
        total += simulated_motion_time(length, speed, options.acceleration_mps2)
        if previous_end is not None:
            total += simulated_motion_time(math.dist(lifted[previous_end], lifted[members[0]]),
                                           speed, options.acceleration_mps2)
            total += 2 * simulated_motion_time(options.transfer_clearance_m, speed,
                                               options.acceleration_mps2)
        previous_end = members[-1]
    return total


@pytest.mark.parametrize('strips, tilt', [([5], 0.0), ([5, 8], 0.0), ([12, 3, 7], 0.4),
                                          ([1, 1], 0.0), ([2, 30, 2, 9], -0.7)])
@pytest.mark.parametrize('speed', [0.05, 0.15])
def test_cleaning_time_is_the_walked_time(strips, tilt, speed):
    options = CoveragePathOptions(transfer_clearance_m=0.04, acceleration_mps2=0.3)
    path = straight_strips(strips, tilt=tilt)
    path = CoveragePath(path.positions, path.normals, path.strips, path.discs, options)
    assert cleaning_time_s(path, speed, options) == \
        pytest.approx(walked_time(path, speed, options), rel=1e-4)


def test_cleaning_time_of_no_path_and_bad_speeds():
    assert cleaning_time_s(CoveragePath.empty(), 0.1) == 0.0
    options = CoveragePathOptions(waypoint_spacing_m=0.01)
    empty = CoveragePath.empty(options)
    assert empty.options is options and CoveragePath.empty().options == CoveragePathOptions()
    assert (empty.positions.shape, empty.normals.shape, empty.strips.shape,
            empty.discs.shape) == ((0, 3), (0, 3), (0,), (0,))
    assert empty.strips.dtype == empty.discs.dtype == np.int64
    assert len(empty) == 0 and empty.strip_count == 0 and empty.contact_length_m == 0.0
    path = straight_strips([4])
    for speed in (0.0, -1.0, math.nan, 101.0):
        with pytest.raises(ConfigurationError, match=r'^speed_mps = .*; expected a number in '
                                                     r'\[1e-06, 100\.0\]$'):
            cleaning_time_s(path, speed)


def test_path_lengths_are_the_walked_ones():
    path = straight_strips([4, 1, 6], spacing=0.03)
    assert path.strip_count == 3 and len(path) == 11
    assert path.strip_starts.tolist() == [True, False, False, False, True, True] + [False] * 5
    assert path.strip_slices() == [slice(0, 4), slice(4, 5), slice(5, 11)]
    assert path.segment_lengths.tolist() == pytest.approx([0, .03, .03, .03, 0, 0] + [.03] * 5)
    assert path.strip_lengths_m.tolist() == pytest.approx([0.09, 0.0, 0.15])
    assert path.contact_length_m == pytest.approx(0.24)
    # Each segment counts for the disc of the waypoint it ends at.
    per_disc = {}
    for k in range(len(path)):
        per_disc[int(path.discs[k])] = per_disc.get(int(path.discs[k]), 0.0) + \
            float(path.segment_lengths[k])
    asked = [7, 0, 99, 3, 8, 1, 2, 6]
    assert path.contact_length_per_disc(asked).tolist() == \
        pytest.approx([per_disc.get(d, 0.0) for d in asked])
    assert path.contact_length_per_disc(asked).sum() == pytest.approx(path.contact_length_m)
    assert path.contact_length_per_disc([]).shape == (0,)
    # Any shape of ids is read flat: one id, or a row of them.
    assert path.contact_length_per_disc(7).tolist() == pytest.approx([per_disc[7]])
    assert path.contact_length_per_disc([asked]).tolist() == \
        path.contact_length_per_disc(asked).tolist()


def test_a_subset_splits_its_strips_where_waypoints_are_gone():
    options = CoveragePathOptions(tool_width_m=0.1, transfer_clearance_m=0.03)
    path = straight_strips([6, 4], tilt=0.3)
    path = CoveragePath(path.positions, path.normals, path.strips, path.discs, options)
    mask = np.array([1, 1, 0, 1, 1, 1, 1, 1, 0, 1], dtype=bool)
    kept = path.subset(mask)
    assert kept.strips.tolist() == [0, 0, 1, 1, 1, 2, 2, 3]
    assert kept.strips.dtype == np.int64
    assert kept.strip_lengths_m.tolist() == pytest.approx([0.02, 0.04, 0.02, 0.0])
    assert np.array_equal(kept.positions, path.positions[mask])
    assert np.array_equal(kept.normals, path.normals[mask])
    assert np.array_equal(kept.discs, path.discs[mask])
    assert kept.options is options
    # The last kept waypoint of strip 0 and the first of strip 1 touch, yet are two strips.
    whole = path.subset(np.ones(10, dtype=bool))
    assert whole.strips.tolist() == path.strips.tolist()
    assert path.subset(np.zeros(10, dtype=bool)).strip_count == 0
    with pytest.raises(InputError, match=r'subset mask has shape \(9,\); expected \(10,\)'):
        path.subset(np.ones(9, dtype=bool))
