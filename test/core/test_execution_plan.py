"""
The executable plan's checks before anything moves, and the reports' sums, on made-up plans.

Each refusal is checked for its error type and for a message naming the value; the
keep-out check against footprints placed by hand (a 0.6 m x 0.5 m rectangle turned by
the placement's yaw, corners worked out on paper).
"""

from dataclasses import replace
import math
from types import SimpleNamespace

from bpo_ros.core.coverage_path import CoveragePathOptions
from bpo_ros.core.errors import InvalidPlanError, PlacementCollisionError, RobotMismatchError
from bpo_ros.core.errors import UnknownJointsError
from bpo_ros.core.execution_plan import executable_plan, ExecutablePlan, ExecutionReport
from bpo_ros.core.execution_plan import PlacementReport, PlacementTask, validate_plan
import numpy as np
import pytest


@pytest.fixture
def plan(reference_robot) -> ExecutablePlan:
    """Placement 0 at (0, -1) facing +x, placement 1 at (1, -1) facing +y; four discs."""
    centres = np.array([[0.0, 0.0, 0.8], [0.1, 0.0, 0.8], [1.0, 0.0, 0.8], [1.1, 0.0, 0.8]])
    return ExecutablePlan(
        placements=(PlacementTask(pose=np.array([0.0, -1.0, 0.0]), lift_m=0.2,
                                  disc_indices=np.array([0, 1])),
                    PlacementTask(pose=np.array([1.0, -1.0, math.pi / 2]), lift_m=0.5,
                                  disc_indices=np.array([3, 2]))),
        centres=centres, normals=np.tile([0.0, 0.0, 1.0], (4, 1)), radius_m=0.02,
        robot_hash=reference_robot.description_hash)


def with_task(plan, index, **changes):
    tasks = list(plan.placements)
    tasks[index] = replace(tasks[index], **changes)
    return replace(plan, placements=tuple(tasks))


def test_the_reference_robot_is_what_the_hand_geometry_assumes(reference_robot):
    assert sorted(map(tuple, reference_robot.footprint.tolist())) == sorted(
        [(0.3, -0.25), (0.3, 0.25), (-0.3, 0.25), (-0.3, -0.25)])
    assert tuple(reference_robot.lift_limits_m) == (0.0, 0.5)


def test_a_good_plan_passes(plan, reference_robot):
    validate_plan(plan, reference_robot)
    # An empty placement (its discs re-partitioned away) and lifts at the travel's ends.
    validate_plan(with_task(with_task(plan, 0, disc_indices=np.zeros(0, np.int64), lift_m=0.0),
                            1, lift_m=0.5 + 5e-10), reference_robot)
    validate_plan(with_task(plan, 1, path_length_m=1.25, cleaning_time_s=30.0), reference_robot)
    # The lift's range is taken with 1e-9 m to spare at either end, and no more.
    validate_plan(with_task(with_task(plan, 0, lift_m=0.0 - 1e-9), 1, lift_m=0.5 + 1e-9),
                  reference_robot)
    with pytest.raises(InvalidPlanError, match='lift'):
        validate_plan(with_task(plan, 0, lift_m=-2e-9), reference_robot)


def test_another_robots_plan_is_refused_naming_both_hashes(plan, reference_robot):
    robot = reference_robot
    with pytest.raises(RobotMismatchError) as refused:
        validate_plan(replace(plan, robot_hash='0f' * 32), robot)
    assert f"'{'0f' * 32}'" in str(refused.value)
    assert robot.description_hash in str(refused.value)
    assert str(robot.description_path) in str(refused.value)
    with pytest.raises(RobotMismatchError, match=r"hash '\(none\)'"):
        validate_plan(replace(plan, robot_hash=''), robot)


BAD_PLANS = [
    ('no placements', lambda p: replace(p, placements=()),
     'the plan has no placements'),
    ('no discs', lambda p: replace(p, centres=np.zeros((0, 3)), normals=np.zeros((0, 3))),
     'the plan has no discs'),
    ('normals of other discs', lambda p: replace(p, normals=p.normals[:3]),
     'the plan has disc centres of shape (4, 3) and normals of shape (3, 3); '
     'expected (4, 3) each'),
    ('flat normals', lambda p: replace(p, normals=p.normals[:, :2]),
     'the plan has disc centres of shape (4, 3) and normals of shape (4, 2); '
     'expected (4, 3) each'),
    ('flat centres', lambda p: replace(p, centres=p.centres[:, :2]),
     'the plan has disc centres of shape (4, 2) and normals of shape (4, 3); '
     'expected (4, 3) each'),
    ('a NaN centre', lambda p: replace(p, centres=np.where(
        np.arange(12).reshape(4, 3) == 7, np.nan, p.centres)),
     'a disc of the plan has a centre or a normal that is not finite'),
    ('an infinite normal', lambda p: replace(p, normals=np.where(
        np.arange(12).reshape(4, 3) == 2, np.inf, p.normals)),
     'a disc of the plan has a centre or a normal that is not finite'),
    ('a zero normal', lambda p: replace(p, normals=np.where(
        np.arange(4)[:, None] == 1, 0.0, p.normals)),
     'a disc of the plan has a zero normal'),
    ('a zero radius', lambda p: replace(p, radius_m=0.0),
     'disc radius 0.0; expected > 0'),
    ('a negative radius', lambda p: replace(p, radius_m=-0.02),
     'disc radius -0.02; expected > 0'),
    ('a NaN radius', lambda p: replace(p, radius_m=float('nan')),
     'disc radius nan; expected > 0'),
    ('an infinite radius', lambda p: replace(p, radius_m=float('inf')),
     'disc radius inf; expected > 0'),
    ('a short pose', lambda p: with_task(p, 1, pose=np.array([1.0, -1.0])),
     'placement 1 pose array([ 1., -1.]) is not finite x, y, yaw'),
    ('a NaN yaw', lambda p: with_task(p, 0, pose=np.array([0.0, -1.0, np.nan])),
     'placement 0 pose array([ 0., -1., nan]) is not finite x, y, yaw'),
    ('a lift above', lambda p: with_task(p, 1, lift_m=0.5 + 1e-6),
     'placement 1 lift 0.500001 m is outside the lift range [0.0, 0.5] m'),
    ('a lift below', lambda p: with_task(p, 0, lift_m=-1e-6),
     'placement 0 lift -1e-06 m is outside the lift range [0.0, 0.5] m'),
    ('a NaN lift', lambda p: with_task(p, 0, lift_m=float('nan')),
     'placement 0 lift nan m is outside the lift range [0.0, 0.5] m'),
    ('a NaN path length', lambda p: with_task(p, 1, path_length_m=float('nan')),
     'placement 1 path_length_m = nan; expected a finite number >= 0 (0: not given)'),
    ('a negative path length', lambda p: with_task(p, 0, path_length_m=-0.5),
     'placement 0 path_length_m = -0.5; expected a finite number >= 0 (0: not given)'),
    ('an infinite cleaning time', lambda p: with_task(p, 0, cleaning_time_s=float('inf')),
     'placement 0 cleaning_time_s = inf; expected a finite number >= 0 (0: not given)'),
    ('a negative cleaning time', lambda p: with_task(p, 1, cleaning_time_s=-1.0),
     'placement 1 cleaning_time_s = -1.0; expected a finite number >= 0 (0: not given)'),
    ('a disc past the end', lambda p: with_task(p, 1, disc_indices=np.array([2, 4, 9, 3])),
     'placement 1 names discs [4, 9] of 4'),
    ('a negative disc', lambda p: with_task(p, 0, disc_indices=np.array([-1, 0])),
     'placement 0 names discs [-1] of 4'),
    ('many bad discs', lambda p: with_task(p, 0, disc_indices=np.arange(4, 12)),
     'placement 0 names discs [4, 5, 6, 7, 8] of 4'),
    ('seven discs twice', lambda p: replace(p, centres=np.zeros((9, 3)), normals=np.tile(
        [0.0, 0.0, 1.0], (9, 1)), placements=(replace(p.placements[0], disc_indices=np.arange(
            8)), replace(p.placements[1], disc_indices=np.arange(7, 0, -1)))),
     'discs [1, 2, 3, 4, 5] are assigned to two placements'),
    ('a disc twice', lambda p: with_task(p, 1, disc_indices=np.array([1, 2, 3, 0])),
     'discs [0, 1] are assigned to two placements'),
]


@pytest.mark.parametrize('make, message', [case[1:] for case in BAD_PLANS],
                         ids=[case[0] for case in BAD_PLANS])
def test_an_unusable_plan_is_refused_naming_what_is_wrong(plan, reference_robot, make, message):
    with pytest.raises(InvalidPlanError) as refused:
        validate_plan(make(plan), reference_robot)
    assert type(refused.value) is InvalidPlanError
    assert str(refused.value) == message


def square(x, y, half_x, half_y):
    return np.array([[x - half_x, y - half_y], [x + half_x, y - half_y],
                     [x + half_x, y + half_y], [x - half_x, y + half_y]])


def test_keep_out_polygons_are_checked_against_the_turned_footprints(plan, reference_robot):
    robot = reference_robot
    # Placement 1 faces +y: its footprint spans x 0.75..1.25, y -1.3..-0.7 (unturned it
    # would span x 0.7..1.3, y -1.25..-0.75).
    beside_turned = square(1.275, -1.0, 0.015, 0.05)     # x 1.26..1.29: clear of it
    above_unturned = square(0.95, -0.7, 0.05, 0.02)      # y -0.72..-0.68: inside it
    validate_plan(plan, robot, keep_out=[beside_turned])
    with pytest.raises(PlacementCollisionError) as refused:
        validate_plan(plan, robot, keep_out=[beside_turned, above_unturned])
    assert str(refused.value) == ('placement 1 at [ 1.    -1.     1.571] puts the footprint '
                                  'into keep-out polygon 1')
    # Placement 0 faces +x: x -0.3..0.3, y -1.25..-0.75; the first overlapping placement
    # and polygon are named.
    with pytest.raises(PlacementCollisionError, match='placement 0 .* polygon 0'):
        validate_plan(plan, robot,
                      keep_out=[square(0.29, -1.0, 0.02, 0.02), above_unturned])
    validate_plan(plan, robot, keep_out=[square(0.32, -1.0, 0.015, 0.02)])
    # A keep-out that is no polygon: the plan cannot be checked, so it is refused.
    with pytest.raises(InvalidPlanError,
                       match=r'keep-out polygon 0 has shape \(2, 2\)') as refused:
        validate_plan(plan, robot, keep_out=[np.array([[0.0, 0.0], [1.0, 1.0]])])
    assert type(refused.value) is InvalidPlanError


def test_controllers_may_only_name_the_robots_joints(plan, reference_robot):
    robot = reference_robot
    arm = SimpleNamespace(joint_names=list(robot.arm_joints))
    lift = SimpleNamespace(joint_names=[robot.lift_joint])
    validate_plan(plan, robot, controllers=[arm, lift])
    with pytest.raises(UnknownJointsError) as refused:
        validate_plan(plan, robot, controllers=[
            arm, SimpleNamespace(joint_names=[robot.lift_joint, 'gripper', 'elbow'])])
    message = str(refused.value)
    assert message.startswith("controller joints ['gripper', 'elbow'] are not joints of robot "
                              f'{robot.name} (')
    assert str(sorted(set(robot.arm_joints) | {robot.lift_joint})) in message


def test_a_placement_reports_the_share_of_its_path_executed():
    def report(planned, executed):
        return PlacementReport(planned_pose=np.zeros(3), lift_m=0.0,
                               planned_discs=np.zeros(0, np.int64),
                               planned_path_length_m=planned, executed_path_length_m=executed)
    assert report(0.0, 0.0).path_coverage == 1.0         # nothing to sweep: all of it done
    assert report(0.0, 0.3).path_coverage == 1.0
    assert report(2.0, 0.5).path_coverage == 0.25
    assert report(2.0, 2.5).path_coverage == 1.0         # corrections swept more
    assert report(2.0, 0.0).path_coverage == 0.0
    # The execution's: executed lengths capped per placement, then summed over planned.
    execution = ExecutionReport(placements=[report(2.0, 2.5), report(1.0, 0.25),
                                            report(0.0, 0.4)])
    assert execution.path_coverage == pytest.approx(2.25 / 3.0, abs=1e-15)
    assert ExecutionReport().path_coverage == 1.0
    assert ExecutionReport(placements=[report(0.0, 1.0)]).path_coverage == 1.0
    done = ExecutionReport(planned={5, 1, 3, 2}, cleaned={3, 9}, started_s=10.5,
                           finished_s=12.0)
    assert done.not_cleaned == [1, 2, 5] and done.duration_s == 1.5


def test_a_planning_result_becomes_an_executable_plan():
    placements = [SimpleNamespace(pose=[0.1, -0.8, 1.5], lift_m=0.25,
                                  disc_indices=np.array([2, 0], np.int32),
                                  path_length_m=1.5, cleaning_time_s=20.0),
                  SimpleNamespace(pose=(1, -1, 2), lift_m=0, disc_indices=[1],
                                  path_length_m=0.0, cleaning_time_s=7.0),
                  # A plan of an older core: no path length (its time is recomputed).
                  SimpleNamespace(pose=(0, 0, 0), lift_m=0.5, disc_indices=[],
                                  cleaning_time_s=3.0)]
    discs = SimpleNamespace(centres=np.zeros((3, 3)), normals=np.tile([0, 0, 1.0], (3, 1)),
                            radii=np.full(3, 0.015))
    result = SimpleNamespace(plan=SimpleNamespace(placements=placements), discs=discs)
    made = executable_plan(result, 'hash')
    assert made.robot_hash == 'hash' and made.radius_m == 0.015
    assert made.coverage_path == CoveragePathOptions()
    first, second, third = made.placements
    assert made.centres is discs.centres and made.normals is discs.normals
    assert first.pose.tolist() == [0.1, -0.8, 1.5] and first.lift_m == 0.25
    assert first.disc_indices.dtype == np.int64 and first.disc_indices.tolist() == [2, 0]
    assert first.path_length_m == 1.5 and first.cleaning_time_s == 20.0
    # A placement without a planned path length has its time recomputed (0 = not given).
    assert second.path_length_m == 0.0 and second.cleaning_time_s == 0.0
    assert type(second.lift_m) is float
    assert second.pose.dtype == float and second.pose.tolist() == [1.0, -1.0, 2.0]
    assert third.path_length_m == 0.0 and third.cleaning_time_s == 0.0
    assert third.disc_indices.dtype == np.int64 and third.disc_indices.size == 0
    # One disc: the plan's radius is that of its first.
    single = SimpleNamespace(centres=np.zeros((1, 3)), normals=np.array([[0, 0, 1.0]]),
                             radii=np.array([0.03]))
    assert executable_plan(SimpleNamespace(plan=result.plan, discs=single),
                           'hash').radius_m == 0.03
    # The plan's poses are its own: changing the result's afterwards changes nothing.
    pose = np.array([1.0, 2.0, 3.0])
    placements[0].pose = pose
    copied = executable_plan(result, 'hash').placements[0].pose
    pose[0] = 9.0
    assert copied[0] == 1.0
    options = SimpleNamespace(coverage_path=CoveragePathOptions(pass_overlap=0.25))
    assert executable_plan(result, 'hash', options).coverage_path.pass_overlap == 0.25
