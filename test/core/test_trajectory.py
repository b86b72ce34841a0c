"""Arm trajectories over a table patch, checked with forward kinematics and the limits."""

import math

from bpo_ros.core.arm_reach import ArmReach
from bpo_ros.core.coverage_path import cleaning_time_s, CoveragePath, plan_coverage_path
from bpo_ros.core.errors import InputError
from bpo_ros.core.reachability import world_T_base
from bpo_ros.core.trajectory import build_arm_trajectory, joint_move, PathSolution
from bpo_ros.core.trajectory import solve_path_ik, TrajectoryOptions
import numpy as np
import pytest

RADIUS_M = 0.04
#: In front of the robot: base_footprint at (-0.7, 0.08), facing +x, lift at 0.1 m,
#: reaches every waypoint of the 0.24 m x 0.17 m patch below.
POSE = np.array([-0.7, 0.08, 0.0])
LIFT_M = 0.1
OPTIONS = TrajectoryOptions(velocity_scale=0.8)
#: The stowed arm: upright, elbow bent.
STOWED = np.array([0.0, -1.57, 1.2, -1.2, -1.57, 0.0])


def table_patch():
    pitch = RADIUS_M * math.sqrt(2.0)
    xs, ys = np.meshgrid(np.arange(0.0, 0.25, pitch), np.arange(0.0, 0.17, pitch))
    centres = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.75)])
    return centres, np.tile([0.0, 0.0, 1.0], (len(centres), 1))


def seeds_from_map(robot, reachability_map, path, centres, normals):
    """Seed each waypoint with the map's configuration of its disc (NaN: the map has none)."""
    answer = ArmReach(robot, reachability_map).query(POSE[None], centres[path.discs],
                                                     normals[path.discs], LIFT_M)
    seeds = np.full((len(path), len(robot.arm_joints)), np.nan)
    found = answer.reachable[0]
    seeds[found] = reachability_map.joint_configurations(answer.config_index[0, found],
                                                         answer.first_joint_rad[0, found])
    return seeds


def tool_in_world(robot, q, pose=POSE, lift_m=LIFT_M):
    """Tool points (N, 3) of arm configurations, by pinocchio FK, in the planning frame."""
    world = world_T_base(pose)[0]
    return np.array([(world @ robot.frame_pose(robot.configuration(row, lift_m),
                                               robot.tool_link))[:3, 3] for row in q])


@pytest.fixture(scope='module')
def table(reference_robot, coarse_map):
    centres, normals = table_patch()
    path = plan_coverage_path(centres, normals, RADIUS_M, np.arange(len(centres)))
    seeds = seeds_from_map(reference_robot, coarse_map, path, centres, normals)
    solution = solve_path_ik(reference_robot, POSE, LIFT_M, path, seeds, OPTIONS)
    trajectory = build_arm_trajectory(reference_robot, POSE, LIFT_M, path, solution, STOWED,
                                      OPTIONS)
    return path, seeds, solution, trajectory


def test_every_waypoint_is_solved_without_jumps(table, reference_robot):
    path, _, solution, _ = table
    assert path.strip_count >= 2
    assert solution.reachable.all()
    targets = tool_in_world(reference_robot, solution.q)
    assert np.all(np.linalg.norm(targets - path.positions, axis=1) <= 0.005)
    same_strip = np.diff(path.strips) == 0
    steps = np.max(np.abs(np.diff(solution.q, axis=0)), axis=1)[same_strip]
    assert np.all(steps <= OPTIONS.max_joint_step_rad)


def test_no_kept_strip_jumps(table, reference_robot):
    # With a tight jump bound some waypoints must go; what is kept never jumps.
    path, seeds, _, _ = table
    tight = TrajectoryOptions(max_joint_step_rad=0.06)
    solution = solve_path_ik(reference_robot, POSE, LIFT_M, path, seeds, tight)
    assert 0 < solution.reachable.sum() < len(path)
    kept = path.subset(solution.reachable)
    q = solution.q[solution.reachable]
    for strip in kept.strip_slices():
        steps = np.abs(np.diff(q[strip], axis=0))
        assert np.all(steps <= tight.max_joint_step_rad)


def test_trajectory_reproduces_the_waypoints(table, reference_robot):
    path, _, solution, trajectory = table
    assert list(trajectory.waypoint_indices) == list(range(len(path)))
    assert np.all(np.diff(trajectory.waypoint_times_s) > 0)
    reached = tool_in_world(reference_robot, trajectory.position_at(trajectory.waypoint_times_s))
    assert np.all(np.linalg.norm(reached - path.positions, axis=1) <= 0.005)
    assert trajectory.cleaning_start_s == trajectory.waypoint_times_s[0]
    assert trajectory.cleaning_end_s == trajectory.waypoint_times_s[-1]
    # It starts where the arm is and ends lifted off the last waypoint, along its normal.
    assert np.allclose(trajectory.positions[0], STOWED)
    end = tool_in_world(reference_robot, trajectory.positions[-1:])[0] - path.positions[-1]
    assert np.isclose(end @ path.normals[-1], path.options.transfer_clearance_m, atol=0.005)


def test_trajectory_keeps_the_joint_limits(table, reference_robot):
    trajectory = table[3]
    low, high = reference_robot.arm_joint_limits.T
    velocity = reference_robot.arm_joint_velocity_limits * OPTIONS.velocity_scale
    assert np.all((trajectory.positions >= low - 1e-9) & (trajectory.positions <= high + 1e-9))
    assert np.all(np.abs(trajectory.velocities) <= velocity * (1 + 1e-6) + 1e-9)
    assert np.all(np.abs(trajectory.accelerations) <=
                  OPTIONS.max_joint_acceleration_radps2 * (1 + 1e-6) + 1e-9)
    # Continuity: no step between samples the velocity limit could not make.
    gaps = np.diff(trajectory.times_s)
    steps = np.abs(np.diff(trajectory.positions, axis=0))
    assert np.all(steps <= velocity * gaps[:, None] * (1 + 1e-3) + 1e-9)
    assert np.all(gaps <= OPTIONS.sample_period_s * 1.1 + 1e-9)
    # The velocities are those of the positions (central differences, mid-segment).
    middle = (gaps[:-1] < 0.06) & (gaps[1:] < 0.06)
    central = (trajectory.positions[2:] - trajectory.positions[:-2]) / \
        (gaps[:-1] + gaps[1:])[:, None]
    assert np.allclose(central[middle], trajectory.velocities[1:-1][middle], atol=0.05)


def test_trajectory_is_at_rest_at_both_ends_and_well_timed(table):
    trajectory = table[3]
    assert trajectory.times_s[0] == 0.0 and np.all(np.diff(trajectory.times_s) > 0)
    assert np.all(trajectory.velocities[0] == 0.0) and np.all(trajectory.velocities[-1] == 0.0)
    assert trajectory.duration_s == trajectory.times_s[-1]
    # Every segment is rest to rest: the tool touches down and lifts off at rest.
    for instant in (trajectory.cleaning_start_s, trajectory.cleaning_end_s):
        assert np.all(trajectory.velocities[trajectory.times_s == instant] == 0.0)
    assert trajectory.joint_names == ('shoulder_pan_joint', 'shoulder_lift_joint',
                                      'elbow_joint', 'wrist_1_joint', 'wrist_2_joint',
                                      'wrist_3_joint')


def test_tool_keeps_its_speed_in_contact(table, reference_robot):
    path, _, _, trajectory = table
    tool = tool_in_world(reference_robot, trajectory.positions)
    speed = np.linalg.norm(np.diff(tool, axis=0), axis=1) / np.diff(trajectory.times_s)
    sweeping = np.diff(trajectory.contact_length_m) > 0
    assert sweeping.sum() > 20
    assert np.all(speed[sweeping] <= OPTIONS.cartesian_speed_mps * 1.05)
    # ... and the contact length it reports is the path's, swept monotonically.
    assert np.all(np.diff(trajectory.contact_length_m) >= 0)
    assert np.isclose(trajectory.contact_length_m[-1], path.contact_length_m)
    assert trajectory.contact_length_m[0] == 0.0
    # The path's time model predicts the sweep (first to last contact) within 10 % (where
    # the joints' limits do not bind: here 3 %; 12-19 % with the arm stretched, 5 cm
    # farther away).
    planned = cleaning_time_s(path, OPTIONS.cartesian_speed_mps, path.options)
    swept = trajectory.cleaning_end_s - trajectory.cleaning_start_s
    assert abs(swept - planned) <= 0.1 * planned


def test_an_unreachable_waypoint_is_dropped_and_splits_its_strip(table, reference_robot):
    path, seeds, _, _ = table
    middle = path.strip_slices()[1]
    far = (middle.start + middle.stop) // 2
    positions = path.positions.copy()
    positions[far] += [2.0, 0.0, 0.0]
    moved = CoveragePath(positions, path.normals, path.strips, path.discs, path.options)
    solution = solve_path_ik(reference_robot, POSE, LIFT_M, moved, seeds, OPTIONS)
    assert not solution.reachable[far] and np.all(np.isnan(solution.q[far]))
    assert solution.reachable[far - 1] and solution.reachable[far + 1]
    trajectory = build_arm_trajectory(reference_robot, POSE, LIFT_M, moved, solution, STOWED,
                                      OPTIONS)
    assert far not in trajectory.waypoint_indices
    kept = moved.subset(solution.reachable)
    assert kept.strip_count == path.strip_count + 1
    assert np.isclose(trajectory.contact_length_m[-1], kept.contact_length_m)
    # Between its neighbours the tool leaves the surface: lifted over the dropped waypoint.
    before, after = (trajectory.waypoint_times_s[np.searchsorted(trajectory.waypoint_indices,
                                                                 w)] for w in (far - 1, far + 1))
    between = (trajectory.times_s > before) & (trajectory.times_s < after)
    heights = tool_in_world(reference_robot, trajectory.positions[between])[:, 2] - 0.75
    assert heights.max() >= 0.8 * path.options.transfer_clearance_m


def test_nothing_reachable_is_refused(table, reference_robot):
    path = table[0]
    nothing = PathSolution(np.full((len(path), 6), np.nan), np.zeros(len(path), dtype=bool))
    with pytest.raises(InputError, match='no waypoint'):
        build_arm_trajectory(reference_robot, POSE, LIFT_M, path, nothing, STOWED, OPTIONS)
    with pytest.raises(InputError, match='seeds has shape'):
        solve_path_ik(reference_robot, POSE, LIFT_M, path, np.zeros((2, 6)), OPTIONS)


def test_joint_move_is_a_synchronised_trapezoid():
    names = ('a', 'b')
    start, goal = np.array([0.0, 1.0]), np.array([1.0, 1.5])
    move = joint_move(names, start, goal, np.array([1.0, 1.0]), np.array([2.0, 2.0]), 0.05)
    # Joint a leads: 1 rad at 1 rad/s and 2 rad/s^2 takes 1 / 1 + 1 / 2 = 1.5 s; b follows.
    assert np.isclose(move.duration_s, 1.5)
    assert np.allclose(move.positions[-1], goal) and np.allclose(move.positions[0], start)
    assert np.all(move.velocities[0] == 0.0) and np.all(move.velocities[-1] == 0.0)
    assert np.all(np.abs(move.velocities) <= [1.0 + 1e-9, 0.5 + 1e-9])
    assert np.all(np.abs(move.accelerations) <= [2.0 + 1e-9, 1.0 + 1e-9])
    assert np.all(np.diff(move.times_s) > 0) and np.all(np.diff(move.times_s) <= 0.0551)
    assert np.all(move.contact_length_m == 0.0) and len(move.waypoint_indices) == 0
    # Halfway in time, halfway there (symmetric profile).
    assert np.allclose(move.position_at(0.75), start + 0.5 * (goal - start))
    # Short: a triangle, 2 sqrt(0.1 / 2).
    short = joint_move(('a',), [0.0], [0.1], [1.0], [2.0], 0.05)
    assert np.isclose(short.duration_s, 2.0 * math.sqrt(0.05))
    with pytest.raises(InputError, match='velocity_limits'):
        joint_move(names, start, goal, [1.0], [2.0, 2.0], 0.05)


def test_a_long_trajectory_is_split_where_the_arm_rests(table):
    from bpo_ros.core.trajectory import split_at_rest
    trajectory = table[3]
    longest = trajectory.duration_s / 4
    pieces = split_at_rest(trajectory, longest)
    assert len(pieces) >= 3
    # Glued back together, the pieces are the trajectory: samples, waypoints, cleaning.
    offsets = np.cumsum([0.0] + [p.duration_s for p in pieces[:-1]])
    times = np.concatenate([pieces[0].times_s[:1]] + [p.times_s[1:] + o
                                                      for p, o in zip(pieces, offsets)])
    assert np.allclose(times, trajectory.times_s)
    positions = np.vstack([pieces[0].positions[:1]] + [p.positions[1:] for p in pieces])
    assert np.array_equal(positions, trajectory.positions)
    waypoints = np.concatenate([p.waypoint_times_s + o for p, o in zip(pieces, offsets)])
    assert np.allclose(waypoints, trajectory.waypoint_times_s)
    assert np.array_equal(np.concatenate([p.waypoint_indices for p in pieces]),
                          trajectory.waypoint_indices)
    for piece in pieces:
        assert piece.times_s[0] == 0.0
        assert np.all(piece.velocities[0] == 0.0) and np.all(piece.velocities[-1] == 0.0)
    swept = sum(p.cleaning_end_s - p.cleaning_start_s for p in pieces)
    assert swept <= trajectory.cleaning_end_s - trajectory.cleaning_start_s + 1e-9
    # Pieces are as long as rests allow: no two neighbours would fit in one.
    for a, b in zip(pieces, pieces[1:]):
        assert a.duration_s + b.duration_s > longest
    assert split_at_rest(trajectory, 2 * trajectory.duration_s) == [trajectory]


class CancelAt:
    """A cancel flag that turns true at its n-th look (None: never); it counts the looks."""

    def __init__(self, n=None):
        self.n, self.looks = n, 0

    def __call__(self):
        self.looks += 1
        return self.n is not None and self.looks >= self.n


def one_long_strip(robot, reachability_map):
    """Return a 0.24 m pass of 41 waypoints (one strip) across the table patch, its seeds."""
    xs = np.linspace(0.0, 0.24, 41)
    positions = np.column_stack([xs, np.full(len(xs), 0.08), np.full(len(xs), 0.75)])
    normals = np.tile([0.0, 0.0, 1.0], (len(xs), 1))
    path = CoveragePath(positions, normals, np.zeros(len(xs), np.int64),
                        np.arange(len(xs)))
    return path, seeds_from_map(robot, reachability_map, path, positions, normals)


def test_a_cancel_is_answered_within_a_block_of_waypoints(reference_robot, coarse_map):
    from bpo_ros.core.errors import PlanningCancelled
    from bpo_ros.core.trajectory_ik import CANCEL_BLOCK_WAYPOINTS
    path, seeds = one_long_strip(reference_robot, coarse_map)
    plain = solve_path_ik(reference_robot, POSE, LIFT_M, path, seeds, OPTIONS)
    assert plain.reachable.sum() >= 0.9 * len(path)
    never = CancelAt()
    looked = solve_path_ik(reference_robot, POSE, LIFT_M, path, seeds, OPTIONS,
                           cancelled=never)
    # The looks change nothing, and come every block of waypoints, not once per strip
    # (nor at every waypoint: 7 for these 41, in two runs).
    assert np.array_equal(looked.q, plain.q, equal_nan=True)
    assert len(path) // CANCEL_BLOCK_WAYPOINTS <= never.looks <= \
        2 * (len(path) // CANCEL_BLOCK_WAYPOINTS + 1)
    for n in (2, never.looks):
        flag = CancelAt(n)
        with pytest.raises(PlanningCancelled, match="sweep's IK"):
            solve_path_ik(reference_robot, POSE, LIFT_M, path, seeds, OPTIONS, cancelled=flag)
        assert flag.looks == n          # nothing more is solved once the flag is up
    # The timing looks before each strip.
    with pytest.raises(PlanningCancelled, match="sweep's timing"):
        build_arm_trajectory(reference_robot, POSE, LIFT_M, path, plain, STOWED, OPTIONS,
                             cancelled=CancelAt(1))


def test_plan_sweep_hands_the_cancel_to_the_ik_and_the_timing(reference_robot, coarse_reach):
    from bpo_ros.core.coverage_path import CoveragePathOptions
    from bpo_ros.core.errors import PlanningCancelled
    from bpo_ros.core.trajectory import plan_sweep
    centres, normals = table_patch()
    discs = np.arange(len(centres))
    arguments = (coarse_reach, centres, normals, RADIUS_M, POSE, LIFT_M,
                 discs, CoveragePathOptions(), OPTIONS)
    never = CancelAt()
    sweep = plan_sweep(*arguments, start_q=STOWED, cancelled=never)
    assert sweep is not None and sweep.solution.reachable.all()
    assert never.looks > sweep.path.strip_count
    for n in (1, never.looks):
        flag = CancelAt(n)
        with pytest.raises(PlanningCancelled):
            plan_sweep(*arguments, start_q=STOWED, cancelled=flag)
        assert flag.looks == n


def test_each_seed_pose_is_looked_at_and_its_path_solved_there_with_the_cancel(
        reference_robot, coarse_reach, monkeypatch):
    from bpo_ros.core import trajectory
    from bpo_ros.core.coverage_path import CoveragePathOptions
    looks, solved_at = [], []
    check, solve = trajectory.check_cancelled, trajectory.solve_path_ik

    def looking(cancelled, where):
        looks.append((cancelled, where))
        check(cancelled, where)

    def solving(*args, **named):
        solved = solve(*args, **named)
        solved_at.append((np.array(args[1]), args[6] if len(args) > 6 else
                          named.get('cancelled'), solved.reachable, np.array(args[4])))
        return solved
    monkeypatch.setattr(trajectory, 'check_cancelled', looking)
    monkeypatch.setattr(trajectory, 'solve_path_ik', solving)
    centres, normals = table_patch()
    # The last seed pose reaches only part of the path: the seeds taken from it are its
    # solutions where it has them, the map's elsewhere.
    others = (POSE + [0.01, 0.0, 0.0], POSE + [0.0, -0.01, 0.02], POSE + [-0.2, 0.0, 0.0])
    never = CancelAt()
    sweep = trajectory.plan_sweep(coarse_reach, centres, normals, RADIUS_M, POSE, LIFT_M,
                                  np.arange(len(centres)), CoveragePathOptions(), OPTIONS,
                                  start_q=STOWED, seed_poses=others, cancelled=never)
    assert sweep is not None and sweep.solution.reachable.all()
    # One look before each seed pose's map query, all at the caller's flag, each saying
    # which step it stops.
    assert [where for _, where in looks if 'IK' in where] == ["the sweep's IK"] * 3
    assert looks[0][1] == 'the coverage path' and all(flag is never for flag, _ in looks)
    assert {where for _, where in looks} == {'the coverage path', "the sweep's IK",
                                             "the sweep's timing"}
    # The path solved at each seed pose (between the sweeps solved at the pose itself),
    # handed the caller's flag as every solve is.
    elsewhere = [(pose, reached) for pose, _, reached, _ in solved_at
                 if not np.array_equal(pose, POSE)]
    assert np.array_equal([pose for pose, _ in elsewhere], others)
    far = elsewhere[-1][1]
    assert 0 < far.sum() < len(far)
    assert all(flag is never for _, flag, _, _ in solved_at)
    # The last sweep's seeds: the far pose's solutions, and where it has none the seeds it
    # was solved from (the sweep before's).
    there, last = solved_at[-3][3], solved_at[-1][3]
    assert np.array_equal(last[~far], there[~far]) and np.isfinite(there[~far]).any()


def odd_strips(path):
    """Return the path with strips of one and of two waypoints cut out of its second."""
    middle = path.strip_slices()[1]
    k = middle.start + 2
    strips = path.strips.copy()
    strips[k] += 1
    strips[k + 1:k + 3] += 2
    strips[k + 3:] += 3
    return CoveragePath(path.positions, path.normals, strips, path.discs, path.options)


@pytest.mark.parametrize('clearance_m', [0.05, 0.0])
def test_strips_of_one_and_two_waypoints_are_swept_and_timed(table, reference_robot,
                                                             clearance_m):
    from dataclasses import replace
    path, _, solution, _ = table
    cut = odd_strips(replace(path, options=replace(path.options,
                                                   transfer_clearance_m=clearance_m)))
    assert [s.stop - s.start for s in cut.strip_slices()][1:4] == [2, 1, 2]
    trajectory = build_arm_trajectory(reference_robot, POSE, LIFT_M, cut, solution, STOWED,
                                      OPTIONS)
    # Every waypoint is passed, in order, where the path puts it, at the instant given.
    assert trajectory.waypoint_indices.tolist() == list(range(len(cut)))
    assert np.all(np.diff(trajectory.waypoint_times_s) > 0)
    reached = tool_in_world(reference_robot, trajectory.position_at(trajectory.waypoint_times_s))
    assert np.all(np.linalg.norm(reached - cut.positions, axis=1) <= 0.005)
    # In contact only along the strips: the swept length is the path's.
    assert np.isclose(trajectory.contact_length_m[-1], cut.contact_length_m)
    assert cut.contact_length_m < path.contact_length_m
    # From where the arm is, without a step the joints' speed could not make.
    assert np.array_equal(trajectory.positions[0], STOWED)
    velocity = reference_robot.arm_joint_velocity_limits * OPTIONS.velocity_scale
    steps = np.abs(np.diff(trajectory.positions, axis=0))
    assert np.all(steps <= velocity * np.diff(trajectory.times_s)[:, None] * (1 + 1e-3) + 1e-9)
    if clearance_m == 0.0:      # no descent, no retract: the tool moves on the surface
        end = tool_in_world(reference_robot, trajectory.positions[-1:])[0]
        assert np.linalg.norm(end - cut.positions[-1]) <= 0.005


def test_the_joints_keep_to_their_scaled_speed_limits(table, reference_robot):
    path, _, solution, _ = table
    slow = TrajectoryOptions(velocity_scale=0.1)
    trajectory = build_arm_trajectory(reference_robot, POSE, LIFT_M, path, solution, STOWED,
                                      slow)
    limit = reference_robot.arm_joint_velocity_limits * 0.1
    fastest = np.max(np.abs(trajectory.velocities) / limit)
    assert 0.9 <= fastest <= 1.0 + 1e-6        # the approach runs at the scaled limit


def test_a_sweep_already_over_its_only_waypoint_holds_there(table, reference_robot):
    from dataclasses import replace
    path, _, solution, _ = table
    one = CoveragePath(path.positions[:1], path.normals[:1], np.zeros(1, np.int64),
                       path.discs[:1], replace(path.options, transfer_clearance_m=0.0))
    q = solution.q[:1]
    trajectory = build_arm_trajectory(reference_robot, POSE, LIFT_M, one,
                                      PathSolution(q, np.ones(1, bool)), q[0], OPTIONS)
    assert trajectory.times_s.tolist() == [0.0, OPTIONS.sample_period_s]
    assert np.array_equal(trajectory.positions, np.stack([q[0], q[0]]))
    assert trajectory.waypoint_indices.tolist() == [0]
    assert trajectory.waypoint_times_s.tolist() == [0.0]


def test_bad_trajectory_input_is_named(table, reference_robot):
    path, _, solution, trajectory = table
    count = len(path)
    nothing = PathSolution(np.full((count, 6), np.nan), np.zeros(count, dtype=bool))
    for pose, shown in (((-0.70049, 0.08, 0.0), [-0.7, 0.08, 0.0]), ((1, 2, 0), [1.0, 2.0, 0.0])):
        with pytest.raises(InputError) as raised:
            build_arm_trajectory(reference_robot, pose, LIFT_M, path, nothing, STOWED, OPTIONS)
        assert str(raised.value) == (f'no waypoint of the {count}-waypoint path is reachable '
                                     f'from base pose {shown} at lift {LIFT_M} m')
    for start_q in (np.r_[STOWED[:5], np.nan], STOWED[:5]):
        with pytest.raises(InputError) as raised:
            build_arm_trajectory(reference_robot, POSE, LIFT_M, path, solution, start_q, OPTIONS)
        assert str(raised.value) == (f'start_q = {start_q.tolist()}; expected 6 finite joint '
                                     'values')
    narrow = PathSolution(solution.q[:, :5], solution.reachable)
    with pytest.raises(InputError) as raised:
        build_arm_trajectory(reference_robot, POSE, LIFT_M, path, narrow, STOWED, OPTIONS)
    assert str(raised.value) == (f'solution for ({count},) waypoints, joints ({count}, 5); the '
                                 f'path has {count} waypoints')
    # A start as one row of a matrix is the same start.
    again = build_arm_trajectory(reference_robot, POSE, LIFT_M, path, solution, STOWED[None],
                                 OPTIONS)
    assert np.array_equal(again.positions, trajectory.positions)


def test_plan_sweep_uses_its_path_options_and_starts_where_told(reference_robot, coarse_reach):
    from bpo_ros.core.coverage_path import CoveragePathOptions
    from bpo_ros.core.trajectory import plan_sweep
    centres, normals = table_patch()
    discs = np.arange(len(centres))
    narrow = CoveragePathOptions(tool_width_m=0.05, waypoint_spacing_m=0.03)
    arguments = (coarse_reach, centres, normals, RADIUS_M, POSE, LIFT_M, discs, narrow,
                 OPTIONS)
    told = plan_sweep(*arguments, start_q=STOWED)
    expected = plan_coverage_path(centres, normals, RADIUS_M, discs, narrow)
    # The path over the discs the map reaches: the narrow tool's waypoints.
    assert told.path.options == narrow and 0 < len(told.path) <= len(expected)
    assert all(np.any(np.all(expected.positions == row, axis=1)) for row in told.path.positions)
    assert np.array_equal(told.trajectory.positions[0], STOWED)
    # Without a start: from the first reachable waypoint's solution, with no approach.
    over = plan_sweep(*arguments)
    first = over.solution.q[np.flatnonzero(over.solution.reachable)[0]]
    assert np.array_equal(over.trajectory.positions[0], first)
    assert over.trajectory.duration_s < told.trajectory.duration_s


def test_plan_sweep_keeps_the_sweep_of_most_discs_then_the_fastest_the_first_of_equals(
        reference_robot, coarse_reach, monkeypatch):
    from dataclasses import replace
    from bpo_ros.core import trajectory
    from bpo_ros.core.coverage_path import CoveragePathOptions
    centres, normals = table_patch()
    solve, build = trajectory.solve_path_ik, trajectory.build_arm_trajectory
    calls, built = [], []

    def solving(*args, **named):
        # The IK as it is, but the loop's first solve (at the pose itself, not a seed pose)
        # reaches nothing and its third misses the last discs (as other seeds might): a
        # sweep of fewer discs, and a quicker one.
        solution = solve(*args, **named)
        if calls and args[1] is not calls[0]:
            return solution
        calls.append(args[1])
        path = args[3]
        if len(calls) == 1:
            return PathSolution(np.full_like(solution.q, np.nan),
                                np.zeros(len(path), dtype=bool))
        if len(calls) == 3:
            last = np.isin(path.discs, np.unique(path.discs)[-3:])
            return PathSolution(np.where(last[:, None], np.nan, solution.q),
                                solution.reachable & ~last)
        return solution

    def building(*args, **named):
        # Sweeps of all the discs timed by hand: two equal ones, and a quicker-looking one
        # that cleans longer (it starts sooner).
        made = build(*args, **named)
        if len(built) in times_by_hand:
            start, end = times_by_hand[len(built)]
            made = replace(made, cleaning_start_s=start, cleaning_end_s=end)
        built.append((args[4], made))
        return made
    times_by_hand = {0: (10.0, 20.0), 2: (10.0, 20.0), 3: (0.0, 12.0)}
    monkeypatch.setattr(trajectory, 'solve_path_ik', solving)
    monkeypatch.setattr(trajectory, 'build_arm_trajectory', building)
    # Seed poses at the pose itself: the same seeds again, so equal sweeps too.
    sweep = trajectory.plan_sweep(coarse_reach, centres, normals, RADIUS_M, POSE, LIFT_M,
                                  np.arange(len(centres)), CoveragePathOptions(), OPTIONS,
                                  start_q=STOWED, seed_poses=(POSE.copy(), POSE.copy()))
    discs = [len(np.unique(sweep.path.discs[solution.reachable])) for solution, _ in built]
    times = [made.cleaning_end_s - made.cleaning_start_s for _, made in built]
    assert len(built) == 4 and discs[1] < discs[0] == discs[2] == discs[3]
    assert discs[0] == len(np.unique(sweep.path.discs))
    best = min(range(len(built)), key=lambda k: (-discs[k], times[k], k))
    assert best == 0 and sweep.trajectory is built[0][1] and sweep.solution is built[0][0]
