"""The path IK's parts: one placement's IK, whole turns of the joints, hovering, bad input."""

import math

from bpo_ros.core.errors import InputError, PlanningCancelled
from bpo_ros.core.robot import load_robot
from bpo_ros.core.trajectory_ik import hover, PlacementIk, solve_path_ik
from bpo_ros.core.trajectory_types import TrajectoryOptions
import numpy as np
import pytest

from .conftest import edited_robot_files

TURN = 2.0 * math.pi
POSE = np.array([-0.7, 0.08, 0.0])
LIFT_M = 0.1
#: A disc 0.7 m ahead of the base, on a table 0.75 m up, and an arm configuration near it.
TARGET_WORLD, NORMAL = np.array([0.0, 0.08, 0.75]), np.array([0.0, 0.0, 1.0])
SEED = np.array([0.0, -1.2, 1.6, -2.0, -1.57, 0.0])


def test_a_placement_is_a_finite_floor_pose(reference_robot):
    flat = PlacementIk(reference_robot, POSE, LIFT_M, TrajectoryOptions())
    row = PlacementIk(reference_robot, POSE[None], LIFT_M, TrajectoryOptions())
    assert np.array_equal(flat.base_T_world, row.base_T_world)
    for pose in ((0.0, math.nan, 0.0), (1.0, 2.0), (math.inf, 0.0, 0.0)):
        with pytest.raises(InputError) as raised:
            PlacementIk(reference_robot, pose, LIFT_M, TrajectoryOptions())
        assert str(raised.value) == f'base_pose = {pose!r}; expected finite (x, y, yaw)'


def test_joints_with_a_turn_of_travel_or_more_wrap(reference_robot, tmp_path):
    # The reference arm: five joints of two turns, the elbow of exactly one.
    assert PlacementIk(reference_robot, POSE, LIFT_M, TrajectoryOptions()).wraps.tolist() == \
        [True] * 6
    # An elbow of 5.8 rad (less than a turn) stops at its limits.
    narrow = load_robot(edited_robot_files(tmp_path, urdf_edits=[(
        'lower="-3.141592653589793" upper="3.141592653589793"', 'lower="-2.9" upper="2.9"')]))
    assert PlacementIk(narrow, POSE, LIFT_M, TrajectoryOptions()).wraps.tolist() == \
        [True, True, False, True, True, True]


@pytest.fixture
def ik(reference_robot):
    """Return the reference arm's placement IK: limits +-2 turns (the elbow +-1/2 turn)."""
    return PlacementIk(reference_robot, POSE, LIFT_M, TrajectoryOptions())


def test_nearest_turn_moves_wrapping_joints_by_whole_turns_within_their_limits(ik):
    q = np.array([-2.0, 6.0, 0.5, -6.0, -0.2, 0.2])
    reference = np.array([2.0, 0.0, TURN, 0.0, -6.5, 6.5])
    # Joints 0, 1 and 3 a turn towards their reference; the elbow a turn up would pass its
    # limit pi; joints 4 and 5 a turn towards theirs would leave [-2 pi, 2 pi] (-6.48 and
    # 6.48): the three stay.
    expected = [-2.0 + TURN, 6.0 - TURN, 0.5, -6.0 + TURN, -0.2, 0.2]
    assert np.allclose(ik.nearest_turn(q, reference), expected, rtol=0, atol=1e-12)
    # Onto the limits exactly, and two turns at once: taken.
    at_limits = ik.nearest_turn(np.array([0.0, 0.0, 0.0, -TURN, 0.0, 0.0]),
                                np.array([TURN, -TURN, 0.0, TURN, 0.0, 0.0]))
    assert at_limits.tolist() == [TURN, -TURN, 0.0, TURN, 0.0, 0.0]
    # A joint that does not wrap keeps its value.
    ik.wraps = np.array([False, True, True, True, True, True])
    assert ik.nearest_turn(q, reference)[0] == -2.0


def test_nearest_turn_is_numpys_passes_bit_for_bit_half_turns_to_even(ik):
    rng = np.random.default_rng(5)
    q = rng.uniform(-2.5 * TURN, 2.5 * TURN, (400, 6))
    reference = rng.uniform(-2.5 * TURN, 2.5 * TURN, (400, 6))
    # Exactly 0.5, 1.5 and 2.5 turns away: numpy rounds half to even (0, 2, 2 turns).
    q[:3], reference[:3] = 0.0, np.array([0.5, 1.5, 2.5])[:, None] * TURN
    # A turn down lands 1e-6 below the lower limits (outside) or 1e-10 below (inside), a
    # turn up as far above the upper ones.
    q[3:5], reference[3:5] = ik.low + TURN - np.array([1e-6, 1e-10])[:, None], ik.low
    q[5:7], reference[5:7] = ik.high - TURN + np.array([1e-6, 1e-10])[:, None], ik.high
    for row_q, row_reference in zip(q, reference):
        turns = np.round((row_reference - row_q) / TURN)
        shifted = row_q + TURN * turns
        inside = (shifted >= ik.low - 1e-9) & (shifted <= ik.high + 1e-9)
        expected = np.where(ik.wraps & inside, shifted, row_q)
        assert np.array_equal(ik.nearest_turn(row_q, row_reference), expected)
    # Half a turn away rounds to no turn (to even), not to one (half up).
    assert np.all(ik.nearest_turn(q[0], reference[0]) == 0.0)


def test_a_strip_turns_as_one_from_its_first_waypoint(ik):
    strip = np.array([[6.0, -0.2, 0.3, 0.0, -2.0, -5.0],
                      [6.1, -0.1, 0.3, 0.1, -1.0, -5.0],
                      [6.2, 0.0, 0.3, 0.2, -2.0, 0.5]])
    reference = np.array([0.0, TURN, 0.0, -TURN, 2.0, 1.0])
    # Each joint by the turns that bring its first row nearest the reference (joint 4's
    # second row alone would not turn), if every row stays within the limits: joint 1's
    # last row lands on 2 pi, joint 3's first on -2 pi (taken), joint 5's last on 6.78
    # (the joint stays, every row of it); the elbow needs no turn.
    expected = strip.copy()
    expected[:, [1, 4]] += TURN
    expected[:, [0, 3]] -= TURN
    assert np.allclose(ik.strip_turns(strip, reference), expected, rtol=0, atol=1e-12)
    # Landing 0.2 below the lower limit: no turn.
    low = np.array([[-0.2] * 6, [-0.1] * 6, [0.0] * 6])
    assert np.array_equal(ik.strip_turns(low, np.full(6, -6.5))[:, 0], low[:, 0])
    # Two turns at once, from the lower limit onto the upper.
    assert np.array_equal(ik.strip_turns(np.full((2, 6), -TURN), np.full(6, TURN))[:, 0],
                          [TURN, TURN])
    ik.wraps = np.array([True, True, True, False, True, True])
    assert np.array_equal(ik.strip_turns(strip, reference)[:, 3], strip[:, 3])


def _contact(ik, reference_robot):
    """Return the arm on the disc: a solved contact configuration."""
    target, direction = ik.to_base(TARGET_WORLD[None], NORMAL[None])
    q = ik.solve(target[0], direction[0], SEED)
    assert q is not None
    return q


def tool_at(robot, q, lift_m=LIFT_M):
    from bpo_ros.core.reachability import world_T_base
    world = world_T_base(POSE)[0]
    pose = world @ robot.frame_pose(robot.configuration(q, lift_m), robot.tool_link)
    return pose[:3, 3], pose[:3, :3] @ np.asarray(robot.approach_axis, float)


def test_hover_climbs_the_normal_step_by_step_and_stops_where_ik_does(ik, reference_robot):
    q = _contact(ik, reference_robot)
    assert hover(ik, TARGET_WORLD, NORMAL, q, 0.0, 0.01, 0.5) == []
    one = hover(ik, TARGET_WORLD, NORMAL, q, 0.01, 0.01, 0.5)
    assert len(one) == 1
    assert np.linalg.norm(tool_at(reference_robot, one[0])[0] - TARGET_WORLD - 0.01 * NORMAL) \
        <= 0.005
    up = hover(ik, TARGET_WORLD, NORMAL, q, 0.05, 0.01, 0.5)
    assert len(up) == 5
    for k, configuration in enumerate(up, start=1):
        position, _ = tool_at(reference_robot, configuration)
        assert np.linalg.norm(position - (TARGET_WORLD + 0.01 * k * NORMAL)) <= 0.005
    # Two metres up is out of reach: the climb stops where IK fails, with what it had.
    far = hover(ik, TARGET_WORLD, NORMAL, q, 2.0, 0.1, 0.5)
    assert isinstance(far, list) and 0 < len(far) < 20


def test_the_ik_keeps_to_the_approach_cone_it_is_given(reference_robot):
    # From a seed whose wrist leans the tool off the normal, the solver stops a degree
    # inside the cone: 19 degrees off at 20, 2 at 3.
    tilted = SEED + [0.0, 0.0, 0.0, 0.5, 0.5, 0.0]
    for cone, leaning in ((3.0, 2.0), (20.0, 19.0)):
        ik = PlacementIk(reference_robot, POSE, LIFT_M, TrajectoryOptions(approach_cone_deg=cone))
        target, direction = ik.to_base(TARGET_WORLD[None], NORMAL[None])
        _, approach = tool_at(reference_robot, ik.solve(target[0], direction[0], tilted))
        angle = math.degrees(math.acos(np.clip(approach @ -NORMAL, -1.0, 1.0)))
        assert angle == pytest.approx(leaning, abs=0.2), cone


def test_seeds_of_the_wrong_shape_and_a_cancel_are_named(reference_robot):
    from bpo_ros.core.coverage_path import CoveragePath
    path = CoveragePath(TARGET_WORLD[None], NORMAL[None], np.zeros(1, np.int64),
                        np.zeros(1, np.int64))
    with pytest.raises(InputError) as raised:
        solve_path_ik(reference_robot, POSE, LIFT_M, path, np.zeros((2, 6)))
    assert str(raised.value) == ('seeds has shape (2, 6); expected (1, 6): one arm '
                                 'configuration per waypoint')
    with pytest.raises(PlanningCancelled) as raised:
        solve_path_ik(reference_robot, POSE, LIFT_M, path, SEED[None], cancelled=lambda: True)
    assert str(raised.value) == "cancelled during the sweep's IK"


def test_the_path_keeps_the_branch_reaching_most_then_jumping_least_the_first_of_equals(
        reference_robot, monkeypatch):
    from bpo_ros.core import trajectory_ik
    from bpo_ros.core.coverage_path import CoveragePath
    positions = TARGET_WORLD + np.outer(np.arange(4) * 0.02, [1.0, 0.0, 0.0])
    path = CoveragePath(positions, np.tile(NORMAL, (4, 1)), np.zeros(4, np.int64),
                        np.arange(4))

    def solved(value, missing):
        q = np.full((4, 6), float(value))
        q[len(q) - missing:] = np.nan
        return q
    # Whole-path solutions from four branches, as _PathSolver would give them: three of
    # four waypoints jumping 0.9 rad, the same jumping 0.5 twice (equal), two of four.
    scripted = [(solved(1, 1), np.array([0.9])), (solved(2, 1), np.array([0.2, 0.3])),
                (solved(3, 1), np.array([0.5])), (solved(4, 2), np.array([]))]
    monkeypatch.setattr(trajectory_ik._PathSolver, 'branches', lambda self: [None, 1, 2, 3])
    asked = []
    monkeypatch.setattr(trajectory_ik._PathSolver, 'solve_all', lambda self, branch: (
        asked.append(branch) or scripted[0 if branch is None else branch]))
    solution = solve_path_ik(reference_robot, POSE, LIFT_M, path, np.tile(SEED, (4, 1)))
    assert np.array_equal(solution.q, scripted[1][0], equal_nan=True)
    assert solution.reachable.tolist() == [True, True, True, False]
    # A branch reaching every waypoint without a change of branch ends the search.
    scripted[1] = (solved(5, 0), np.array([1.0]))
    asked.clear()
    solution = solve_path_ik(reference_robot, POSE, LIFT_M, path, np.tile(SEED, (4, 1)))
    assert np.array_equal(solution.q, scripted[1][0]) and asked == [None, 1]


def test_a_waypoint_the_previous_solution_cannot_continue_is_solved_from_its_own_seed(
        reference_robot, monkeypatch):
    from bpo_ros.core.coverage_path import CoveragePath
    positions = TARGET_WORLD + np.outer(np.arange(4) * 0.01, [1.0, 0.0, 0.0])
    path = CoveragePath(positions, np.tile(NORMAL, (4, 1)), np.zeros(4, np.int64),
                        np.arange(4))
    solve = PlacementIk.solve
    # The IK converges from the waypoints' own seed only, never from a solution.
    monkeypatch.setattr(PlacementIk, 'solve', lambda self, target, direction, seed: (
        solve(self, target, direction, seed) if np.array_equal(seed, SEED) else None))
    solution = solve_path_ik(reference_robot, POSE, LIFT_M, path, np.tile(SEED, (4, 1)))
    assert solution.reachable.tolist() == [True] * 4
