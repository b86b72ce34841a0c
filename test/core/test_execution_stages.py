"""
The execution's stages one at a time, on test_execution's perfect robot in virtual time.

test_execution runs whole plans through them; here each stage's own promises: the
odometry's age, a stopped clock, a cancel, joint states and fixes, what holding sends, when
the lift and the arm move, a drive's progress and timeout, feedback, the options' checks.
"""

from dataclasses import replace

from bpo_ros.core.base_control import DriveOptions
from bpo_ros.core.errors import ArmFailed, ConfigurationError, ControllerTimeout, DriveFailed
from bpo_ros.core.errors import ExecutionCancelled, JointStatesTimeout
from bpo_ros.core.errors import OdometryTimeout, RelocalizationFailed, UnknownJointsError
from bpo_ros.core.execution_stages import ExecutionOptions, hold_trajectory, PlacementStages
from bpo_ros.core.execution_stages import STAGE_CLEANING, STAGE_CORRECTING, STAGE_DRIVING
from bpo_ros.core.execution_stages import STAGE_LIFTING, STAGE_RELOCALIZING
from bpo_ros.core.floor_pose import invert_floor_pose
from bpo_ros.core.robot_interfaces import PoseFix, PoseSample
import numpy as np
import pytest

from .test_execution import FakeBase, FakeLocaliser, interfaces, LateController, OPTIONS
from .test_execution import World


class LateOdometry(FakeBase):
    """Odometry stamped ``age_s`` before now."""

    def __init__(self, world, age_s):
        super().__init__(world)
        self.age_s = age_s

    def odometry(self):
        sample = super().odometry()
        return PoseSample(self.world.time_s - self.age_s, sample.pose)


def stages(robot, world, feedback=None, cancelled=None, options=OPTIONS, **changes):
    """Make the stages over the world's interfaces, ``changes`` replacing some of them."""
    return PlacementStages(robot, replace(interfaces(world, robot), **changes), options,
                           feedback=feedback, cancelled=cancelled)


def anchored(robot, world, **changes):
    """Stages whose odometry is anchored where the base starts (as after a fix there)."""
    placed = stages(robot, world, **changes)
    placed._odom_T_world = invert_floor_pose(world.start)   # odometry's origin: the start
    return placed


def test_odometry_as_old_as_the_timeout_is_read_and_older_is_a_fault(reference_robot):
    world = World(reference_robot, (1.0, 2.0, 0.5))
    # 0.5 s old, the timeout: read (the base stands where it started).
    base = LateOdometry(world, 0.5)
    assert anchored(reference_robot, world, base=base).base_estimate() == \
        pytest.approx([1.0, 2.0, 0.5], abs=1e-12)
    base.age_s = 0.75
    with pytest.raises(OdometryTimeout) as raised:
        anchored(reference_robot, world, base=base).base_estimate()
    assert str(raised.value) == 'no odometry within 0.5 s (the last is 0.75 s old)'
    assert world.commands[-1] == (world.time_s, 0.0, 0.0)


def test_no_odometry_at_all_is_a_fault_that_stops_the_base(reference_robot):
    world = World(reference_robot, (0.0, 0.0, 0.0))
    world.faults.add('odometry')
    world.command = (0.3, 0.1, world.time_s)
    with pytest.raises(OdometryTimeout) as raised:
        anchored(reference_robot, world).base_estimate()
    assert str(raised.value) == 'no odometry within 0.5 s (none received)'
    assert world.commands == [(world.time_s, 0.0, 0.0)]


def test_a_hold_is_a_tenth_of_a_second_at_rest_where_the_joints_are():
    q = np.array([0.1, -0.2, 0.3])
    held = hold_trajectory(['a', 'b', 'c'], [0.1, -0.2, 0.3])
    assert held.joint_names == ('a', 'b', 'c')
    assert held.times_s.tolist() == [0.0, 0.1] and held.duration_s == 0.1
    assert held.positions.tolist() == [q.tolist(), q.tolist()]
    assert held.positions.dtype == np.float64
    for zeros in (held.velocities, held.accelerations):
        assert zeros.shape == (2, 3) and not zeros.any()
    assert held.contact_length_m.tolist() == [0.0, 0.0]
    assert held.waypoint_indices.shape == (0,) and held.waypoint_indices.dtype == np.int64
    assert held.waypoint_times_s.shape == (0,)
    assert held.cleaning_start_s == 0.0 and held.cleaning_end_s == 0.0
    assert held.position_at(np.array([0.05, 1.0])).tolist() == [q.tolist(), q.tolist()]
    assert hold_trajectory(['a'], [1]).positions.dtype == np.float64   # integers given


def test_holding_stops_the_base_and_holds_every_controller_whose_joints_are_known(
        reference_robot):
    robot = reference_robot
    world = World(robot, (0.0, 0.0, 0.0))
    world.joints[robot.lift_joint] = 0.3
    stages(robot, world).hold()
    assert world.commands[-1][1:] == (0.0, 0.0)
    arm, lift = world.sent['arm'][-1], world.sent['lift'][-1]
    assert arm.positions[0].tolist() == [world.joints[n] for n in robot.arm_joints]
    assert lift.positions.tolist() == [[0.3], [0.3]]
    # An arm controller with a joint the states do not have is skipped, the lift still
    # held; and a robot without a lift controller holds its arm.
    world.sent = {'arm': [], 'lift': []}
    io = interfaces(world, robot, arm_joints=['elbow', *robot.arm_joints[1:]])
    PlacementStages(robot, io, OPTIONS).hold()
    assert world.sent['arm'] == [] and len(world.sent['lift']) == 1
    stages(robot, world, lift=None).hold()
    assert len(world.sent['arm']) == 1 and len(world.sent['lift']) == 1


def lift_at(robot, lift_m: float, feedback_field: int):
    """Return a world with the lift at ``lift_m``, its stages, and one field of each feedback."""
    world = World(robot, (0.0, 0.0, 0.0))
    world.joints[robot.lift_joint] = lift_m
    seen = []
    return world, stages(robot, world,
                         feedback=lambda *args: seen.append(args[feedback_field])), seen


def test_the_lift_moves_only_beyond_its_goal_tolerance_and_reports_lifting(reference_robot):
    robot = reference_robot
    world, lifting, seen = lift_at(robot, 0.2, 1)
    lifting.move_lift(0.2)
    world.joints[robot.lift_joint] = OPTIONS.lift_goal_tolerance_m
    lifting.move_lift(0.0)                       # exactly the tolerance away
    assert world.sent['lift'] == [] and seen == [STAGE_LIFTING, STAGE_LIFTING]
    world.joints[robot.lift_joint] = 0.2
    seen.clear()
    lifting.move_lift(0.3)
    assert len(world.sent['lift']) == 1
    assert world.joints[robot.lift_joint] == pytest.approx(0.3, abs=OPTIONS.lift_goal_tolerance_m)
    assert len(seen) > 2 and set(seen) == {STAGE_LIFTING}
    # Without a lift controller nothing is sent and no stage is entered.
    seen.clear()
    stages(robot, world, feedback=lambda *args: seen.append(args[1]), lift=None).move_lift(0.1)
    assert seen == [] and len(world.sent['lift']) == 1


@pytest.mark.parametrize('value', [0, 0.0, -1, float('inf'), float('nan'), '1', None])
def test_each_time_and_limit_option_must_be_a_number_above_0(value):
    for name in ('control_period_s', 'odometry_timeout_s', 'lift_speed_mps'):
        with pytest.raises(ConfigurationError) as raised:
            ExecutionOptions(**{name: value})
        assert str(raised.value) == f'execution option {name} = {value!r}; expected a ' \
            'number > 0'
    assert ExecutionOptions(control_period_s=1e-9).control_period_s == 1e-9


@pytest.mark.parametrize('stage, fault', [
    (STAGE_DRIVING, OdometryTimeout), (STAGE_CORRECTING, OdometryTimeout),
    (STAGE_RELOCALIZING, RelocalizationFailed), (STAGE_LIFTING, JointStatesTimeout),
    (STAGE_CLEANING, JointStatesTimeout), ('', JointStatesTimeout)])
def test_a_stopped_clock_is_the_fault_of_the_input_the_stage_waits_on(reference_robot, stage,
                                                                      fault):
    world = World(reference_robot, (0.0, 0.0, 0.0))
    world.faults.add('clock')
    waiting = stages(reference_robot, world)
    waiting.stage = stage
    with pytest.raises(fault) as raised:
        waiting.tick(world.time_s + 0.05)
    assert type(raised.value) is fault
    assert str(raised.value) == ('the clock has not advanced for 2 s of wall time while '
                                 f'{stage or "starting"}')


def test_a_cancel_names_the_stage_it_stopped(reference_robot):
    world = World(reference_robot, (0.0, 0.0, 0.0))
    asked = stages(reference_robot, world, cancelled=lambda: True)
    assert asked.cancel_requested() is True
    with pytest.raises(ExecutionCancelled, match='^cancelled while starting$'):
        asked.tick(world.time_s + 1.0)
    asked.notify(STAGE_CLEANING)
    with pytest.raises(ExecutionCancelled, match='^cancelled while cleaning$'):
        asked.check_cancel()
    assert world.time_s == 1.0                       # nothing waited
    assert stages(reference_robot, world).cancel_requested() is False


def test_joint_positions_are_read_by_name_fresh_or_named_as_missing_or_old(reference_robot):
    robot = reference_robot
    world = World(robot, (0.0, 0.0, 0.0))
    world.joints[robot.lift_joint] = 0.25
    reading = stages(robot, world)
    names = [robot.arm_joints[2], robot.lift_joint, robot.arm_joints[0]]
    assert reading.joint_positions(names).tolist() == [world.joints[n] for n in names]
    with pytest.raises(UnknownJointsError) as raised:
        reading.joint_positions(['nope', robot.lift_joint])
    assert str(raised.value) == (f"joint_states has no joints ['nope']; it has "
                                 f'{sorted(world.joints)}')
    # Frozen states: waited for up to the timeout (in control periods), then named with
    # their age.
    world.faults.add('joint_states')
    frozen_at = world.time_s
    reading.joint_positions(names)                  # fresh still: frozen just now
    world.advance(frozen_at + 0.3)
    asked = world.time_s
    with pytest.raises(JointStatesTimeout) as raised:
        reading.joint_positions(names, timeout_s=0.2)
    assert 0.2 <= world.time_s - asked <= 0.2 + 0.05 + 1e-9
    assert str(raised.value) == \
        f'no joint_states within 0.2 s (the last is {world.time_s - frozen_at:.2f} s old)'


class NoJointStates:
    def latest(self):
        return None


def test_no_joint_states_at_all_are_named_without_an_age(reference_robot):
    world = World(reference_robot, (0.0, 0.0, 0.0))
    with pytest.raises(JointStatesTimeout, match=r'^no joint_states within 0\.5 s$'):
        stages(reference_robot, world, joint_states=NoJointStates()).joint_positions(['x'])


def test_a_fix_must_be_newer_than_the_request_and_certain_enough(reference_robot):
    world = World(reference_robot, (1.0, 0.5, 0.2))
    world.fix_std = 0.05                             # exactly the bound: taken
    fixing = stages(reference_robot, world)
    assert fixing.relocalise() == pytest.approx([1.0, 0.5, 0.2], abs=1e-12)
    assert fixing.estimate == pytest.approx([1.0, 0.5, 0.2], abs=1e-12)
    assert len(world.fixes) == OPTIONS.localization_fixes
    world.fix_std = 0.06
    with pytest.raises(RelocalizationFailed) as raised:
        fixing.relocalise()
    assert str(raised.value) == ('the newest fix has std 0.060 m / 0.060 rad; expected <= '
                                 '0.05 m / 0.1 rad')
    world.faults.add('localization')                 # no fix comes: the old ones are older
    started = world.time_s
    with pytest.raises(RelocalizationFailed) as raised:
        fixing.relocalise()
    assert str(raised.value) == 'no localisation fix newer than the request within 5.0 s'
    assert 5.0 <= world.time_s - started <= 5.0 + 0.05 + 1e-9


def test_without_a_localiser_odometry_s_origin_is_the_planning_frame_s(reference_robot):
    world = World(reference_robot, (1.0, 0.5, 0.2))
    world.pose += [0.1, 0.0, 0.0]
    pose = stages(reference_robot, world, localiser=None).relocalise()
    assert pose == pytest.approx(world.odometry_pose, abs=1e-12)


def test_a_drive_reports_its_progress_within_its_own_limits(reference_robot):
    world = World(reference_robot, (1.0, 0.5, 0.0))
    seen = []
    options = replace(OPTIONS, drive=DriveOptions(max_linear_speed_mps=0.1,
                                                  max_angular_speed_radps=0.3))
    driving = anchored(reference_robot, world, feedback=lambda *args: seen.append(args[1:]),
                       options=options)
    goal = np.array([1.3, 0.5, 0.0])
    driving.drive(goal)
    assert seen[0][:2] == (STAGE_DRIVING, 0.0)
    assert {stage for stage, *_ in seen} == {STAGE_DRIVING}
    # The share of the 0.3 m done, from the estimate each feedback carries.
    for _, progress, _, pose in seen[1:]:
        assert progress == pytest.approx(1.0 - np.hypot(*(goal[:2] - pose[:2])) / 0.3,
                                         abs=1e-9)
    assert seen[-1][1] > 0.95
    assert max(abs(v) for _, v, _ in world.commands) == pytest.approx(0.1)
    assert world.pose[:2] == pytest.approx([1.3, 0.5], abs=0.011)
    assert world.commands[-1][1:] == (0.0, 0.0)


def test_a_drive_past_its_timeout_fails_naming_where_the_base_stands(reference_robot):
    world = World(reference_robot, (1.0, 0.5, 0.0))
    options = replace(OPTIONS, drive_timeout_s=1.0,
                      drive=DriveOptions(max_linear_speed_mps=0.1))
    driving = anchored(reference_robot, world, options=options)
    started = world.time_s
    goal = np.array([1.3, 0.5, 0.0])
    with pytest.raises(DriveFailed) as raised:
        driving.drive(goal)
    assert 1.0 < world.time_s - started <= 1.0 + options.control_period_s + 1e-9
    assert str(raised.value) == (f'placement 0 not reached within 1.0 s (at '
                                 f'{np.round(driving.estimate, 3)}, goal {np.round(goal, 3)})')
    assert 1.05 < driving.estimate[0] < 1.15              # about 1 s at 0.1 m/s
    assert world.commands[-1][1:] == (0.0, 0.0)


def test_a_stalled_lift_times_out_a_tenth_of_its_duration_after_the_margin(reference_robot):
    robot = reference_robot
    world = World(robot, (0.0, 0.0, 0.0))
    world.joints[robot.lift_joint] = 0.1
    world.faults.add('lift_stalled')
    lifting = stages(robot, world)
    sent_at = world.time_s                       # the joint states are fresh: no wait
    with pytest.raises(ControllerTimeout) as raised:
        lifting.move_lift(0.4)
    sent, held = world.sent['lift']              # the move, then the hold where it stands
    assert held.positions.tolist() == [[0.1], [0.1]]
    bound = sent.duration_s + OPTIONS.goal_time_margin_s + 0.1 * sent.duration_s
    assert bound < world.time_s - sent_at <= bound + OPTIONS.control_period_s + 1e-9
    assert f'not at the end of the trajectory {bound:.1f} s after its start' in str(raised.value)
    assert 'error 0.300' in str(raised.value) and 'while lifting' in str(raised.value)


def test_feedback_carries_the_placement_stage_progress_coverage_and_a_copy_of_the_pose(
        reference_robot):
    world = World(reference_robot, (0.0, 0.0, 0.0))
    seen = []
    reporting = stages(reference_robot, world, feedback=lambda *args: seen.append(args))
    assert (reporting.index, reporting.stage, reporting.estimate) == (0, '', None)
    reporting.notify(STAGE_CLEANING, 1)
    assert seen[-1] == (0, STAGE_CLEANING, 1.0, 0.0, None)     # no coverage given: 0
    assert type(seen[-1][2]) is float
    reporting = PlacementStages(reference_robot, interfaces(world, reference_robot), OPTIONS,
                                feedback=lambda *args: seen.append(args),
                                path_coverage=lambda: 0.25)
    reporting.index, reporting.estimate = 2, np.array([1.0, 2.0, 0.5])
    reporting.notify(STAGE_DRIVING, 0.5)
    index, stage, progress, coverage, pose = seen[-1]
    assert (index, stage, progress, coverage, pose.tolist()) == \
        (2, STAGE_DRIVING, 0.5, 0.25, [1.0, 2.0, 0.5])
    pose[0] = 9.0
    assert reporting.estimate[0] == 1.0
    assert reporting.stage == STAGE_DRIVING


def test_the_arm_is_stowed_at_half_its_speed_limits_unless_it_is_there(reference_robot):
    robot = reference_robot
    world = World(robot, (0.0, 0.0, 0.0))
    stow = np.array(OPTIONS.stow_arm_positions)
    stowing = stages(robot, world)
    # Exactly the goal tolerance away (the stow's pan is 0: exact): not moved.
    assert stow[0] == 0.0
    world.joints[robot.arm_joints[0]] = OPTIONS.arm_goal_tolerance_rad
    stowing.stow()
    assert world.sent['arm'] == []
    # At half the URDF's limits times the velocity scale (a half here).
    seen = []
    slower = replace(OPTIONS, trajectory=replace(OPTIONS.trajectory, velocity_scale=0.5))
    stowing = stages(robot, world, options=slower, feedback=lambda *args: seen.append(args[1]))
    world.joints[robot.arm_joints[0]] = stow[0] + 2.0
    stowing.stow()
    (sent,) = world.sent['arm']
    assert set(seen) == {STAGE_DRIVING}                        # part of the drive's stage
    limits = 0.25 * robot.arm_joint_velocity_limits
    peak = np.max(np.abs(sent.velocities), axis=0)
    assert np.all(peak <= limits + 1e-9)
    assert peak[0] == pytest.approx(limits[0], rel=1e-6)       # 2 rad: it cruises
    assert [world.joints[n] for n in robot.arm_joints] == pytest.approx(stow, abs=0.02)
    # No stow configuration: the arm stays.
    world.sent['arm'].clear()
    world.joints[robot.arm_joints[0]] = stow[0] + 1.0
    stages(robot, world, options=replace(OPTIONS, stow_arm_positions=())).stow()
    assert world.sent['arm'] == []


def test_a_turn_on_the_spot_reports_no_progress_of_its_drive(reference_robot):
    world = World(reference_robot, (1.0, 0.5, 0.0))
    seen = []
    turning = anchored(reference_robot, world, feedback=lambda *args: seen.append(args[2]))
    turning.drive(np.array([1.0, 0.5, 0.5]))
    assert len(seen) > 2 and set(seen) == {0.0}
    assert world.pose[2] == pytest.approx(0.5, abs=OPTIONS.drive.yaw_tolerance_rad)


class YawUncertain(FakeLocaliser):
    """Fixes of the world's, with their yaw's std exactly the bound."""

    def latest(self):
        fix = super().latest()
        return None if fix is None else PoseFix(fix.stamp_s, fix.pose, fix.std_xy_m,
                                                OPTIONS.localization_max_std_yaw_rad)


def test_a_fix_at_the_yaw_bound_is_taken(reference_robot):
    world = World(reference_robot, (1.0, 0.5, 0.2))
    fixing = stages(reference_robot, world, localiser=YawUncertain(world))
    assert fixing.relocalise() == pytest.approx([1.0, 0.5, 0.2], abs=1e-12)


def test_a_fix_far_from_where_odometry_puts_the_base_is_named_with_both(reference_robot):
    # Digits past the millimetre: the message rounds both poses to it.
    world = World(reference_robot, (1.23456, 0.54321, 0.2))
    fixing = stages(reference_robot, world)
    fixing.relocalise()                              # anchors odometry to the first fixes
    world.bias = np.array([0.3, 0.0, 0.0])
    world.bias_from_fix = len(world.fixes)           # the next fixes are 0.3 m off
    with pytest.raises(RelocalizationFailed) as raised:
        fixing.relocalise()
    assert str(raised.value) == (
        'the localisation jumped 0.30 m from where odometry puts the base (at most 0.25 m): '
        f'fix {np.round(world.pose + [0.3, 0.0, 0.0], 3)}, odometry {np.round(world.pose, 3)}')


def test_a_follow_reports_its_share_of_the_whole_trajectory(reference_robot):
    robot = reference_robot
    world, lifting, seen = lift_at(robot, 0.1, 2)
    lifting.move_lift(0.4)
    assert seen[0] == 0.0 and seen[1] < 0.1 and seen[-1] == 1.0
    assert all(0.0 <= a <= b <= 1.0 for a, b in zip(seen[1:], seen[2:]))
    # A piece of a longer trajectory: its share of the whole, from the offset on.
    seen.clear()
    move = world.sent['lift'][-1]
    world.joints[robot.lift_joint] = 0.1
    held = replace(move, positions=np.full_like(move.positions, 0.1))   # as long, at rest
    lifting.follow(lifting.io.lift, held, 0.0, 0.005, STAGE_LIFTING,
                   total_s=(move.duration_s, 2 * move.duration_s))
    assert seen[0] == pytest.approx(0.5, abs=0.05) and seen[-1] == 1.0


def test_joint_states_that_stop_during_a_follow_end_it_naming_the_stage(reference_robot):
    robot = reference_robot
    world = World(robot, (0.0, 0.0, 0.0))
    world.joints[robot.lift_joint] = 0.1
    lifting = stages(robot, world)
    original = lifting.notify

    def notify(stage, progress=0.0):
        if progress > 0.2:
            world.faults.add('joint_states')
        original(stage, progress)
    lifting.notify = notify
    with pytest.raises(JointStatesTimeout, match=r'^no joint_states for 0\.5 s while lifting$'):
        lifting.move_lift(0.4)


def test_an_arm_off_its_path_is_named_by_its_joints(reference_robot):
    robot = reference_robot
    world = World(robot, (0.0, 0.0, 0.0))
    world.faults.add('arm_stalled')
    world.joints[robot.arm_joints[0]] = 2.0
    with pytest.raises(ArmFailed) as raised:
        stages(robot, world).stow()
    assert str(raised.value).startswith(', '.join(robot.arm_joints) + ' ')
    # The failing sample's age since the send (the stow was sent at the world's start, 1 s).
    assert str(raised.value).endswith(
        f'in joint states stamped {world.time_s - 1.0:.3f} s after the send)'), raised.value


def test_a_short_follow_reports_progress_from_zero_and_a_piece_of_no_length_as_done(
        reference_robot):
    robot = reference_robot
    world = World(robot, (0.0, 0.0, 0.0))
    seen = []
    holding = stages(robot, world, feedback=lambda *args: seen.append(args[2]))
    names = holding.io.arm.joint_names
    hold = hold_trajectory(names, holding.joint_positions(names))          # 0.1 s long
    assert holding.follow(holding.io.arm, hold, 0.3, 0.02, STAGE_CLEANING) == 0.1
    assert seen[0] == 0.0 and seen[-1] == 1.0 and len(seen) >= 3
    # A piece whose whole has no length is done from its start.
    seen.clear()
    holding.follow(holding.io.arm, hold, 0.3, 0.02, STAGE_CLEANING, total_s=(0.0, 0.0))
    assert seen and all(progress == 1.0 for progress in seen)


def test_a_follow_ends_at_its_last_sample(reference_robot):
    # Two samples far apart: the end is the last one, not the one before it.
    robot = reference_robot
    world = World(robot, (0.0, 0.0, 0.0))
    placed = stages(robot, world)
    names = placed.io.arm.joint_names
    start = placed.joint_positions(names)
    end = start + 0.2
    move = replace(hold_trajectory(names, start), times_s=np.array([0.0, 0.5]),
                   positions=np.stack([start, end]))
    assert placed.follow(placed.io.arm, move, 0.3, 0.02, STAGE_CLEANING) == 0.5
    assert [world.joints[n] for n in names] == pytest.approx(end, abs=1e-12)


def test_a_controller_that_starts_late_is_followed_where_the_joints_are(reference_robot):
    # The instant matched is looked for before the sample's time since the send (within
    # the start latency): a lift started 0.2 s late is followed 0.2 s behind, from the
    # first sample on, within the window's resolution (start_latency_s / 20).
    robot = reference_robot
    world = World(robot, (0.0, 0.0, 0.0))
    world.joints[robot.lift_joint] = 0.1
    lifting = stages(robot, world)
    lifting.move_lift(0.4)
    move = world.sent['lift'][-1]
    assert move.duration_s > 1.2
    world.joints[robot.lift_joint] = 0.1
    late = LateController(world, 'lift', [robot.lift_joint], starts_late_s=0.2)
    lifting = stages(robot, world, lift=late)
    sent_at, followed = world.time_s, []
    assert lifting.follow(late, move, 0.05, 0.005, STAGE_LIFTING,
                          progress=lambda s: followed.append((world.time_s - sent_at, s))) \
        == move.duration_s
    resolution = OPTIONS.start_latency_s / 20
    for since_sent, at in followed:
        expected = min(max(since_sent - 0.2, 0.0), move.duration_s)
        assert at == pytest.approx(expected, abs=0.6 * resolution), (since_sent, at)
    assert len(followed) > move.duration_s / OPTIONS.control_period_s
