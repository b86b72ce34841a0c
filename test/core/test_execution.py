"""
The execution sequence against in-process fakes of the robot's interfaces, in virtual time.

The fakes are a perfect robot (a unicycle base, joints that are wherever their trajectory
says) with switchable faults; what the tests check is the sequence: what is commanded,
what is refused, and which fault ends it how.
"""

import errno
import math
import re
import time

from bpo_ros.core.base_control import DriveOptions
from bpo_ros.core.errors import ArmFailed, ControllerTimeout, ExecutionCancelled
from bpo_ros.core.errors import InvalidPlanError, JointStatesTimeout, OdometryTimeout
from bpo_ros.core.errors import PlacementCollisionError, RelocalizationFailed
from bpo_ros.core.errors import RobotMismatchError, UnknownJointsError
from bpo_ros.core.execution import Execution, ExecutionOptions
from bpo_ros.core.execution_config import REFERENCE_STOW
from bpo_ros.core.execution_plan import executable_plan, validate_plan
from bpo_ros.core.execution_progress import ProgressStore
from bpo_ros.core.local_base_search import reachable_discs, repartition
from bpo_ros.core.optimization import NsgaOptions
from bpo_ros.core.pipeline import plan, PlannerOptions
from bpo_ros.core.placements import PlacementOptions
from bpo_ros.core.robot_interfaces import BaseDriver, Clock, ClockStalled, JointController
from bpo_ros.core.robot_interfaces import JointStateSample, JointStateSource, Localiser
from bpo_ros.core.robot_interfaces import PoseFix, PoseSample, RobotInterfaces
import numpy as np
import pinocchio as pin
import pytest


def small_table():
    rng = np.random.default_rng(0)
    xs, ys = np.meshgrid(np.arange(-0.5, 0.5, 0.01), np.arange(-0.3, 0.3, 0.01))
    return np.column_stack([xs.ravel(), ys.ravel(), 0.75 + rng.normal(0, 0.002, xs.size)])


QUICK = PlannerOptions(optimization=NsgaOptions(population_size=16, generations=10),
                       placements=PlacementOptions(step_x_m=0.1, step_y_m=0.1,
                                                   region=((-1.4, -1.2), (1.4, -0.5))),
                       min_placements=2, max_placements=2)


@pytest.fixture(scope='module')
def table_plan(reference_robot, coarse_reach):
    result = plan(small_table(), coarse_reach, QUICK, seed=1)
    return executable_plan(result, reference_robot.description_hash, QUICK)


class World:
    """Virtual time and a perfect robot; faults switch parts of it off."""

    def __init__(self, robot, pose, step_s=0.01):
        self.robot = robot
        self.time_s = 1.0
        self.step_s = step_s
        self.pose = np.array(pose, float)
        self.start = self.pose.copy()
        self.command = (0.0, 0.0, 0.0)
        self.commands = []
        self.joints = dict(zip(robot.arm_joints, REFERENCE_STOW))
        self.joints[robot.lift_joint] = 0.0
        self.running = {}
        self.sent = {'arm': [], 'lift': []}
        self.faults = set()
        self.bias = np.zeros(3)
        #: The bias applies from this fix on (0: from the first, which anchors odometry).
        self.bias_from_fix = 0
        self.fix_std = 0.01
        self.fix_due = None
        self.fixes = []
        self.jump = 0.0
        #: (time, true base pose, joints) every 5th step: what the robot really did.
        self.history = []

    def advance(self, until_s):
        while self.time_s < until_s - 1e-12:
            self.time_s += self.step_s
            linear, angular, stamp = self.command
            if self.time_s - stamp > 0.5:            # diff_drive_controller's timeout
                linear = angular = 0.0
            yaw = self.pose[2]
            self.pose += self.step_s * np.array([linear * math.cos(yaw), linear * math.sin(yaw),
                                                 angular])
            for key, (trajectory, started) in self.running.items():
                if f'{key}_stalled' in self.faults:
                    continue
                at = min(self.time_s - started, trajectory.duration_s)
                self.joints.update(zip(trajectory.joint_names, trajectory.position_at(at)))
            if round(self.time_s / self.step_s) % 5 == 0:
                self.history.append((self.time_s, self.pose.copy(), dict(self.joints)))
            if self.fix_due is not None and self.time_s >= self.fix_due:
                sign = (-1) ** len(self.fixes)
                bias = self.bias if len(self.fixes) >= self.bias_from_fix else 0.0
                self.fixes.append(PoseFix(self.time_s, self.pose + bias +
                                          [sign * self.jump, 0.0, 0.0], self.fix_std,
                                          self.fix_std))
                self.fix_due = None

    @property
    def odometry_pose(self):
        """Return the pose in the odom frame (its origin: the start pose)."""
        c, s = math.cos(self.start[2]), math.sin(self.start[2])
        d = self.pose[:2] - self.start[:2]
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1],
                         self.pose[2] - self.start[2]])


class FakeClock(Clock):
    def __init__(self, world):
        self.world = world

    def now(self):
        return self.world.time_s

    def sleep_until(self, time_s):
        if 'clock' in self.world.faults:
            raise ClockStalled('the clock has not advanced for 2 s of wall time')
        self.world.advance(time_s)


class FakeBase(BaseDriver):
    def __init__(self, world):
        self.world = world

    def command(self, linear_mps, angular_radps):
        self.world.command = (linear_mps, angular_radps, self.world.time_s)
        self.world.commands.append((self.world.time_s, linear_mps, angular_radps))

    def odometry(self):
        if 'odometry' in self.world.faults:
            return None
        return PoseSample(self.world.time_s, self.world.odometry_pose)


class FakeLocaliser(Localiser):
    def __init__(self, world):
        self.world = world

    def request_update(self):
        if 'localization' not in self.world.faults:
            self.world.fix_due = self.world.time_s + 0.1

    def latest(self):
        return self.world.fixes[-1] if self.world.fixes else None


class FakeController(JointController):
    def __init__(self, world, key, names):
        self.world, self.key, self.joint_names = world, key, tuple(names)

    def send(self, trajectory):
        self.world.sent[self.key].append(trajectory)
        self.world.running[self.key] = (trajectory, self.world.time_s)


class FakeJointStates(JointStateSource):
    def __init__(self, world):
        self.world = world
        self.frozen = None

    def latest(self):
        if 'joint_states' in self.world.faults:
            if self.frozen is None:
                self.frozen = JointStateSample(self.world.time_s, dict(self.world.joints))
            return self.frozen
        return JointStateSample(self.world.time_s, dict(self.world.joints))


def interfaces(world, robot, arm_joints=None):
    return RobotInterfaces(
        clock=FakeClock(world), base=FakeBase(world),
        arm=FakeController(world, 'arm', arm_joints or robot.arm_joints),
        lift=FakeController(world, 'lift', [robot.lift_joint]),
        joint_states=FakeJointStates(world), localiser=FakeLocaliser(world))


OPTIONS = ExecutionOptions(stow_arm_positions=tuple(REFERENCE_STOW))


def start_pose(table_plan):
    first = table_plan.placements[0].pose
    return first + [-0.3 * math.cos(first[2]), -0.3 * math.sin(first[2]), 0.4]


def run(table_plan, robot, coarse_map, world, options=OPTIONS, cancel_after=None, **kwargs):
    calls = {'n': 0}

    def cancelled():
        calls['n'] += 1
        return cancel_after is not None and calls['n'] > cancel_after
    execution = Execution(robot, coarse_map, table_plan, interfaces(world, robot), options,
                          cancelled=cancelled, **kwargs)
    return execution, execution.run


def test_the_stow_configuration_is_collision_free_and_over_the_base(reference_robot):
    robot = reference_robot
    q = robot.configuration(np.array(REFERENCE_STOW), 0.0)
    data = robot.model.createData()
    geometry = pin.GeometryData(robot.collision_model)
    assert not pin.computeCollisions(robot.model, data, robot.collision_model, geometry, q,
                                     True)
    tool = robot.frame_pose(q, robot.tool_link)[:3, 3]
    assert np.all(np.abs(tool[:2]) <= np.abs(robot.footprint).max(axis=0))


def test_a_plan_executes_and_every_covered_disc_is_cleaned(table_plan, reference_robot,
                                                           coarse_map):
    world = World(reference_robot, start_pose(table_plan))
    feedback, lengths = [], []

    def on_feedback(*args):
        # With the path length the report has for the placement at that moment.
        placements = execution.report.placements
        feedback.append(args)
        lengths.append(placements[-1].executed_path_length_m if placements else 0.0)
    execution, execute = run(table_plan, reference_robot, coarse_map, world,
                             feedback=on_feedback)
    report = execute()
    planned = set(report.planned)
    assert planned and report.cleaned == planned, sorted(planned - report.cleaned)
    assert len(report.placements) == len(table_plan.placements) == 2
    intact = []
    for placement, task in zip(report.placements, table_plan.placements):
        # Perfect localisation: the base parks where it was told, within the tolerance.
        assert np.hypot(*(placement.reached_pose - task.pose)[:2]) <= 0.011
        assert placement.path_coverage > 0.97
        # The planner timed the sweep as the execution sweeps it. Where the coarse map
        # loses a disc at the reached pose (1 cm from the planned one) the sweep is cut
        # differently. Where it loses none the times still differ by the arm branch the
        # IK follows from the reached pose: on this plan's first placement plan_sweep
        # takes 155-205 s at poses 1 cm around the planned one (180 s), so the bound is
        # 35 % (it was 10 % before the robust objective moved the placements; a known
        # weakness, in the closing note of issue 9).
        if placement.correction_moves == 0 and \
                set(placement.planned_discs) <= set(placement.cleaned_discs):
            intact.append(placement)
            assert abs(placement.cleaning_time_s - placement.planned_cleaning_time_s) <= \
                0.35 * placement.planned_cleaning_time_s
    assert intact
    # A placement sweeps its own discs and those an earlier one lost, nothing else.
    lost = set()
    for placement in report.placements:
        assert set(placement.cleaned_discs.tolist()) <= \
            set(placement.planned_discs.tolist()) | lost
        lost |= set(placement.planned_discs.tolist()) - set(placement.cleaned_discs.tolist())
    assert report.path_coverage > 0.97 and report.duration_s > 0
    # Every base command within the drive limits; the last one zero.
    commands = np.array([(v, w) for _, v, w in world.commands])
    assert np.all(np.abs(commands[:, 0]) <= DriveOptions().max_linear_speed_mps + 1e-9)
    assert np.all(np.abs(commands[:, 1]) <= DriveOptions().max_angular_speed_radps + 1e-9)
    assert tuple(commands[-1]) == (0.0, 0.0)
    # Lift first, then the arm; every trajectory ends at rest.
    assert world.sent['lift'] and world.sent['arm']
    for trajectory in world.sent['arm'] + world.sent['lift']:
        assert np.all(trajectory.velocities[-1] == 0.0)
    stages = [args[1] for args in feedback]
    assert stages[0] == 'relocalizing'            # the first fix anchors the odometry
    after = stages[stages.index('driving'):]
    assert after.index('relocalizing') < after.index('replanning') < \
        after.index('lifting') < after.index('cleaning')
    assert {args[0] for args in feedback} == {0, 1}
    # Feedback's coverage is the report's; a placement's stage progress never goes back
    # while it cleans (pieces of its sweep are shares of the whole), and the report's path
    # length grows while a piece is swept, not only at its end.
    assert feedback[-1][3] == pytest.approx(report.path_coverage, abs=1e-12)
    for index in (0, 1):
        cleaning = [(args[2], length) for args, length in zip(feedback, lengths)
                    if args[0] == index and args[1] == 'cleaning']
        progress = [p for p, _ in cleaning]
        assert progress == sorted(progress) and progress[-1] == pytest.approx(1.0, abs=0.05)
        assert len({length for _, length in cleaning}) > len(world.sent['arm'])


def test_lost_discs_move_to_a_later_placement(table_plan, reference_robot, coarse_reach):
    second = table_plan.placements[1]
    reachable, _ = reachable_discs(coarse_reach, table_plan, second.pose,
                                   second.lift_m, np.arange(len(table_plan.centres)))
    lost = np.array(table_plan.placements[0].disc_indices)
    carried = {0: np.zeros(0, np.int64), 1: np.zeros(0, np.int64)}
    rest = repartition(coarse_reach, table_plan, 0, lost, carried)
    assert set(carried[1]) == set(lost[reachable[lost]])
    assert set(rest) == set(lost[~reachable[lost]])


def test_a_localisation_bias_is_recovered_by_the_later_placement_and_the_correction(
        table_plan, reference_robot, coarse_map):
    from dataclasses import replace
    cleaned = {}
    for rounds in (0, 2):
        # Fixes 6 cm off from the first placement on (the start's three anchor odometry):
        # the base stands 6 cm from where the plan put it (not driven again: a redrive
        # distance beyond it), as a plan robust to the usual 2 cm may not cover.
        world = _biased_world(reference_robot, table_plan)
        stages = []
        _, execute = run(table_plan, reference_robot, coarse_map, world,
                         replace(OPTIONS, correction_rounds=rounds, redrive_distance_m=0.5),
                         feedback=lambda *args: stages.append(args[1]))
        report = execute()
        cleaned[rounds] = len(report.cleaned)
        moves = sum(p.correction_moves for p in report.placements)
        assert moves == 0 if rounds == 0 else moves >= 1
        # A correction is fed back as such, and its sweeps count as correction time.
        assert ('correcting' in stages) == (rounds > 0)
        assert set(stages) <= {'driving', 'relocalizing', 'replanning', 'lifting', 'cleaning',
                               'correcting'}
        for placement in report.placements:
            assert (placement.correction_time_s > 0) == (placement.correction_moves > 0)
    # Without the local search a few discs are given up; with it, none.
    assert cleaned[0] < cleaned[2] == len(report.planned)


def test_cancel_stops_the_base_and_holds_the_arm(table_plan, reference_robot, coarse_map):
    world = World(reference_robot, start_pose(table_plan))
    _, execute = run(table_plan, reference_robot, coarse_map, world, cancel_after=30)
    with pytest.raises(ExecutionCancelled):
        execute()
    assert world.commands[-1][1:] == (0.0, 0.0)
    hold = world.sent['arm'][-1]
    here = np.array([world.joints[n] for n in hold.joint_names])
    assert np.allclose(hold.positions, here) and np.all(hold.velocities == 0.0)


def test_a_cancel_mid_cleaning_reports_only_what_the_tool_swept(table_plan, reference_robot,
                                                                coarse_map):
    from bpo_ros.core.reachability import world_T_base
    robot = reference_robot
    world = World(robot, start_pose(table_plan))
    state = {'cleaning': 0}

    def feedback(index, stage, progress, coverage, pose):
        if stage == 'cleaning' and progress >= 0.5:
            state['cleaning'] += 1
    execution = Execution(robot, coarse_map, table_plan, interfaces(world, robot), OPTIONS,
                          feedback=feedback, cancelled=lambda: state['cleaning'] > 0)
    with pytest.raises(ExecutionCancelled):
        execution.run()
    first = execution.report.placements[0]
    planned = set(first.planned_discs.tolist())
    cleaned = set(first.cleaned_discs.tolist())
    assert cleaned and cleaned < planned
    assert 0.2 < first.path_coverage < 0.9
    # Oracle: the tool positions the fake robot really had (its joints, forward kinematics
    # at its true pose) pass within a disc radius of every disc reported clean.
    tool = []
    for _, pose, joints in world.history:
        q = robot.configuration(np.array([joints[n] for n in robot.arm_joints]),
                                joints[robot.lift_joint])
        world_T = world_T_base(pose[None])[0]
        tip = robot.frame_pose(q, robot.tool_link)[:3, 3]
        tool.append(world_T[:3, :3] @ tip + world_T[:3, 3])
    tool = np.array(tool)
    for disc in cleaned:
        gap = np.min(np.linalg.norm(tool - table_plan.centres[disc], axis=1))
        assert gap <= table_plan.radius_m, (disc, gap)


def test_a_cancel_while_replanning_stops_the_ik(table_plan, reference_robot, coarse_map):
    robot = reference_robot
    stamps = {}

    def feedback(index, stage, progress, coverage, pose):
        if stage == 'replanning':
            stamps.setdefault('replanning', time.perf_counter())
        elif 'replanning' in stamps:
            stamps.setdefault('next', time.perf_counter())
    # Uncancelled, the first replanning takes this long (stopped as soon as it ends).
    execution = Execution(robot, coarse_map, table_plan,
                          interfaces(World(robot, start_pose(table_plan)), robot), OPTIONS,
                          feedback=feedback, cancelled=lambda: 'next' in stamps)
    with pytest.raises(ExecutionCancelled):
        execution.run()
    replanning_s = stamps['next'] - stamps['replanning']
    # Else the comparison below says nothing: answering after the IK would take
    # replanning_s, the bound is 0.02 + 0.3 x that (at 0.1 s: 0.05 s, half of it).
    assert replanning_s > 0.1, replanning_s
    # Cancelled 20 ms into the replanning: answered from inside the IK, not after it.
    stamps.clear()
    execution = Execution(robot, coarse_map, table_plan,
                          interfaces(World(robot, start_pose(table_plan)), robot), OPTIONS,
                          feedback=feedback,
                          cancelled=lambda: 'replanning' in stamps and
                          time.perf_counter() > stamps['replanning'] + 0.02)
    with pytest.raises(ExecutionCancelled, match='replanning'):
        execution.run()
    answered_s = time.perf_counter() - stamps['replanning']
    assert 'next' not in stamps
    assert answered_s < 0.02 + 0.3 * replanning_s, (answered_s, replanning_s)


@pytest.mark.parametrize('fault, error', [
    ('odometry', OdometryTimeout), ('joint_states', JointStatesTimeout),
    ('localization', RelocalizationFailed), ('arm_stalled', ArmFailed),
    ('lift_stalled', ControllerTimeout), ('clock', JointStatesTimeout),
])
def test_each_fault_ends_with_its_error_and_the_base_at_rest(table_plan, reference_robot,
                                                             coarse_map, fault, error):
    world = World(reference_robot, start_pose(table_plan))
    options = OPTIONS
    if fault in ('odometry', 'localization'):
        world.faults.add(fault)
    execution, execute = run(table_plan, reference_robot, coarse_map, world, options)
    if fault not in ('odometry', 'localization'):
        # Strike once the base stands at the first placement, lifting or cleaning.
        original = execution.stages.notify

        def notify(stage, progress=0.0):
            if stage in ('lifting', 'cleaning') or (fault == 'clock' and stage == 'cleaning'):
                world.faults.add(fault)
            original(stage, progress)
        execution.stages.notify = notify
    started = world.time_s
    with pytest.raises(error):
        execute()
    assert world.time_s - started < 120
    assert world.commands and world.commands[-1][1:] == (0.0, 0.0)


def test_an_arm_off_its_trajectory_is_named_with_its_joint_and_sample(
        table_plan, reference_robot, coarse_map):
    world = World(reference_robot, start_pose(table_plan))
    execution, execute = run(table_plan, reference_robot, coarse_map, world, OPTIONS)
    original = execution.stages.notify

    def notify(stage, progress=0.0):
        if stage == 'cleaning':
            world.faults.add('arm_stalled')
        original(stage, progress)
    execution.stages.notify = notify
    with pytest.raises(ArmFailed) as failed:
        execute()
    found = re.search(r'; (\w+) at (-?\d+\.\d+) against (-?\d+\.\d+), in joint states '
                      r'stamped (-?\d+\.\d+) s after the send\)$', str(failed.value))
    assert found, str(failed.value)
    joint, actual, expected, since = found.groups()
    assert joint in reference_robot.arm_joints
    assert abs(float(actual) - float(expected)) > OPTIONS.arm_path_tolerance_rad
    assert float(since) >= 0.0


class LateController(FakeController):
    """
    A controller that starts late, or a send that returns late.

    The controller starts a trajectory ``starts_late_s`` after it was sent; the send returns
    ``returns_late_s`` after that (a sender descheduled meanwhile).
    """

    def __init__(self, world, key, names, starts_late_s=0.0, returns_late_s=0.0):
        super().__init__(world, key, names)
        self.starts_late_s, self.returns_late_s = starts_late_s, returns_late_s

    def send(self, trajectory):
        super().send(trajectory)
        self.world.running[self.key] = (trajectory, self.world.time_s + self.starts_late_s)
        self.world.advance(self.world.time_s + self.returns_late_s)


def test_a_send_that_returns_late_leaves_the_arm_on_its_path(table_plan, reference_robot,
                                                             coarse_map):
    # A sender descheduled while the controller starts: the arm moves before send()
    # returns (0.59 s of wall time seen on a loaded machine; tenths of sim seconds at a
    # real-time factor of 10).
    robot = reference_robot
    world = World(robot, start_pose(table_plan))
    world.joints.update(zip(robot.arm_joints, np.array(REFERENCE_STOW) + 1.0))
    io = interfaces(world, robot)
    late = LateController(world, 'arm', robot.arm_joints, returns_late_s=0.6)
    io = RobotInterfaces(io.clock, io.base, late, io.lift, io.joint_states, io.localiser)
    execution = Execution(robot, coarse_map, table_plan, io, OPTIONS)
    execution.stages.stow()
    trajectory = world.sent['arm'][-1]
    assert trajectory.duration_s > 1.0               # it moved while the sender was away
    assert np.allclose([world.joints[n] for n in robot.arm_joints], REFERENCE_STOW,
                       atol=OPTIONS.arm_goal_tolerance_rad)


def test_an_uncertain_or_jumping_fix_is_refused(table_plan, reference_robot, coarse_map):
    world = World(reference_robot, start_pose(table_plan))
    world.fix_std = 0.2
    _, execute = run(table_plan, reference_robot, coarse_map, world)
    with pytest.raises(RelocalizationFailed, match='std'):
        execute()
    world = World(reference_robot, start_pose(table_plan))
    world.jump = 0.3                                  # fixes alternate 0.6 m apart
    _, execute = run(table_plan, reference_robot, coarse_map, world)
    with pytest.raises(RelocalizationFailed, match='jumped'):
        execute()


def test_unusable_plans_are_refused_before_anything_moves(table_plan, reference_robot,
                                                          coarse_map):
    from dataclasses import replace
    robot = reference_robot
    with pytest.raises(RobotMismatchError, match='0000'):
        validate_plan(replace(table_plan, robot_hash='0' * 64), robot)
    x, y, _ = table_plan.placements[0].pose
    square = np.array([[x - 0.1, y - 0.1], [x + 0.1, y - 0.1], [x + 0.1, y + 0.1],
                       [x - 0.1, y + 0.1]])
    with pytest.raises(PlacementCollisionError, match='placement 0'):
        validate_plan(table_plan, robot, keep_out=[square])
    far = square + [10.0, 10.0]
    validate_plan(table_plan, robot, keep_out=[far])
    world = World(robot, (0.0, 0.0, 0.0))
    with pytest.raises(UnknownJointsError, match='elbow'):
        validate_plan(table_plan, robot, controllers=[
            FakeController(world, 'arm', ['elbow', 'shoulder_pan_joint'])])
    bad = replace(table_plan, placements=(replace(table_plan.placements[0],
                                                  disc_indices=np.array([0, 10 ** 6])),))
    with pytest.raises(InvalidPlanError, match='1000000'):
        validate_plan(bad, robot)
    # The same checks when the execution runs (its keep-out, its controllers' joints).
    with pytest.raises(PlacementCollisionError, match='placement 0'):
        Execution(robot, coarse_map, table_plan, interfaces(world, robot), OPTIONS,
                  keep_out=[square]).run()
    with pytest.raises(UnknownJointsError, match='elbow'):
        Execution(robot, coarse_map, table_plan,
                  interfaces(world, robot, arm_joints=['elbow', 'shoulder_pan_joint']),
                  OPTIONS).run()
    assert not world.commands and not world.sent['arm'] and not world.sent['lift']
    twice = replace(table_plan, placements=(table_plan.placements[0],
                                            table_plan.placements[0]))
    with pytest.raises(InvalidPlanError, match='two placements'):
        validate_plan(twice, robot)
    high = replace(table_plan, placements=(replace(table_plan.placements[0], lift_m=3.0),))
    with pytest.raises(InvalidPlanError, match='lift'):
        validate_plan(high, robot)


def test_execution_yaml_holds_every_default(reference_robot):
    from pathlib import Path
    from bpo_ros.core.errors import ConfigurationError
    from bpo_ros.core.execution_config import EXECUTION_PARAMETERS, execution_options
    from bpo_ros.core.execution_config import parameter_file_text
    path = Path(__file__).resolve().parents[2] / 'config' / 'execution.yaml'
    assert path.read_text() == parameter_file_text()
    values = EXECUTION_PARAMETERS.load_file(path)
    assert set(values) == {p.name for p in EXECUTION_PARAMETERS}
    options = execution_options(values, reference_robot)
    assert options.trajectory.cartesian_speed_mps == reference_robot.arm_cartesian_speed_mps
    assert options.stow_arm_positions == tuple(REFERENCE_STOW)
    with pytest.raises(ConfigurationError, match='drive.max_linear_speed_mps'):
        execution_options({'drive.max_linear_speed_mps': 0.0}, reference_robot)
    with pytest.raises(ConfigurationError, match='stow_positions has 2 values'):
        execution_options({'arm.stow_positions': [0.0, 1.0]}, reference_robot)


def tool_positions(robot, history):
    """Return the fake robot's true tool points: forward kinematics at its true poses."""
    from bpo_ros.core.reachability import world_T_base
    tool = []
    for _, pose, joints in history:
        q = robot.configuration(np.array([joints[n] for n in robot.arm_joints]),
                                joints[robot.lift_joint])
        world_T = world_T_base(pose[None])[0]
        tip = robot.frame_pose(q, robot.tool_link)[:3, 3]
        tool.append(world_T[:3, :3] @ tip + world_T[:3, 3])
    return np.array(tool)


def test_a_run_stopped_at_placement_1_resumes_without_placement_0(table_plan, reference_robot,
                                                                  coarse_map, tmp_path):
    from bpo_ros.core.execution_progress import ProgressStore, RECORD_FILE
    robot = reference_robot
    store = ProgressStore(tmp_path / 'progress')
    world = World(robot, start_pose(table_plan))
    state = {'stop': False}

    def feedback(index, stage, progress, coverage, pose):
        state['stop'] |= index == 1 and stage == 'cleaning' and progress >= 0.7
    first = Execution(robot, coarse_map, table_plan, interfaces(world, robot), OPTIONS,
                      feedback=feedback, cancelled=lambda: state['stop'], progress=store)
    with pytest.raises(ExecutionCancelled):
        first.run()
    # What the first run did, as the record keeps it: placement 0 finished, part of 1.
    assert (tmp_path / 'progress' / RECORD_FILE).is_file()
    assert sorted(p.name for p in (tmp_path / 'progress').iterdir()) == [RECORD_FILE]
    done_before = set(first.report.cleaned)
    zero = set(first.report.placements[0].cleaned_discs.tolist())
    partial = set(first.report.placements[1].cleaned_discs.tolist())
    assert zero and partial and zero | partial == done_before
    # An execution not asked to resume starts anew: cancelled at once, its own record
    # (nothing finished) replaces the first run's.
    from bpo_ros.core.execution_progress import plan_key
    kept = store.path.read_bytes()
    fresh = Execution(robot, coarse_map, table_plan, interfaces(World(robot, world.pose), robot),
                      OPTIONS, cancelled=lambda: True, progress=store)
    with pytest.raises(ExecutionCancelled):
        fresh.run()
    assert fresh.report.resumed == [] and not fresh.report.cleaned
    assert store.load(table_plan, plan_key(table_plan))[0].finished == []
    store.path.write_bytes(kept)
    # The robot stands where the first run stopped, near placement 1.
    again = World(robot, world.pose)
    again.joints = dict(world.joints)
    indices, logged = [], []
    second = Execution(robot, coarse_map, table_plan, interfaces(again, robot), OPTIONS,
                       feedback=lambda index, *rest: indices.append(index), progress=store,
                       resume=True, log=logged.append)
    report = second.run()
    assert report.resumed == [0] and report.resume_note == ''
    assert logged[0] == (f'resume: placements [0] finished and {len(done_before)} discs '
                         f'cleaned by the recorded run ({store.path}): continuing')
    assert 0 not in indices and set(indices) == {1}
    # Placement 0 is not driven to again (true base poses of the resumed run).
    poses = np.array([pose for _, pose, _ in again.history])
    gap = np.hypot(*(table_plan.placements[0].pose[:2] - table_plan.placements[1].pose[:2]))
    assert gap > 0.2
    assert np.min(np.hypot(*(poses[:, :2] - table_plan.placements[0].pose[:2]).T)) > gap / 2
    # Its discs are not cleaned again. Oracle: the resumed run's true tool path never
    # touches a disc the first run cleaned that lies away from the discs left to clean
    # (touches: within 1 cm of its plane and its radius of its centre; the tool passes
    # over cleaned discs on its way down to the next strip, a few centimetres up).
    left = np.array(sorted(report.planned - done_before))
    tool = tool_positions(robot, again.history)
    centres, radius = table_plan.centres, table_plan.radius_m
    clear_of_left = [d for d in done_before
                     if np.min(np.linalg.norm(centres[left] - centres[d], axis=1)) > 2 * radius]
    assert clear_of_left
    normals = table_plan.normals
    for disc in clear_of_left:
        offset = tool - centres[disc]
        height = offset @ normals[disc]
        across = np.linalg.norm(offset - np.outer(height, normals[disc]), axis=1)
        assert not np.any((np.abs(height) < 0.01) & (across < radius)), disc
    # The result covers both runs: every disc cleaned, placement 0 as recorded, and the
    # record gone after the success.
    assert report.cleaned == report.planned
    assert len(report.placements) == 2
    assert set(report.placements[0].cleaned_discs.tolist()) == zero
    assert partial <= set(report.placements[1].cleaned_discs.tolist())
    assert report.path_coverage > 0.9
    assert not store.path.exists()


def test_a_resume_without_a_record_of_this_plan_starts_anew(table_plan, reference_robot,
                                                            coarse_map, tmp_path):
    from dataclasses import replace
    from bpo_ros.core.execution_progress import plan_key, ProgressRecord, ProgressStore
    robot = reference_robot
    store = ProgressStore(tmp_path)
    other = replace(table_plan, placements=table_plan.placements[::-1])
    assert plan_key(other) != plan_key(table_plan)
    store.save(ProgressRecord(plan_key=plan_key(other), finished=[0]))
    world = World(robot, start_pose(table_plan))
    execution = Execution(robot, coarse_map, table_plan, interfaces(world, robot), OPTIONS,
                          progress=store, resume=True, cancelled=lambda: world.time_s > 8.0)
    with pytest.raises(ExecutionCancelled):
        execution.run()
    assert execution.report.resumed == []
    assert 'another plan' in execution.report.resume_note
    assert 'started anew' in execution.report.resume_note
    # The record now is this plan's (nothing finished yet), replacing the other's, and
    # keeps the report of the placement the run had started.
    record, note = store.load(table_plan, plan_key(table_plan))
    assert record is not None and record.finished == [], note
    assert len(record.placements) == len(execution.report.placements) == 1
    assert set(record.placements[0].planned_discs.tolist()) == \
        set(execution.report.placements[0].planned_discs.tolist())


def test_a_damaged_or_foreign_record_is_not_trusted(table_plan, tmp_path):
    import json
    from bpo_ros.core.execution_progress import plan_key, ProgressRecord, ProgressStore
    from bpo_ros.core.execution_progress import record_to_json
    from bpo_ros.core.execution_plan import PlacementReport
    key = plan_key(table_plan)
    store = ProgressStore(tmp_path / 'data')
    assert store.load(table_plan, key)[0] is None
    task = table_plan.placements[0]
    done = PlacementReport(planned_pose=task.pose, lift_m=task.lift_m,
                           planned_discs=np.asarray(task.disc_indices),
                           cleaned_discs=np.asarray(task.disc_indices[:3]))
    store.save(ProgressRecord(plan_key=key, finished=[0], placements=[done]))
    record, _ = store.load(table_plan, key)
    assert record.finished == [0] and record.cleaned == set(task.disc_indices[:3].tolist())
    good = json.loads(store.path.read_text())
    first = good['placements'][0]
    for damage in ('{"format": 1, "plan_key": "' + key + '", "placem',
                   json.dumps(dict(good, finished=[5])),
                   json.dumps(dict(good, placements=[dict(first, cleaned_discs=[10 ** 6])])),
                   json.dumps(dict(good, placements=[dict(first, planned_pose=[9, 9, 0])]))):
        store.path.write_text(damage)
        record, note = store.load(table_plan, key)
        assert record is None and 'unusable' in note, damage
    # A symlink in the data directory is not followed.
    outside = tmp_path / 'outside.json'
    outside.write_text(json.dumps(record_to_json(ProgressRecord(plan_key=key))))
    store.path.unlink()
    store.path.symlink_to(outside)
    record, note = store.load(table_plan, key)
    assert record is None and 'not a regular file' in note


def test_a_save_is_visible_at_once_and_made_durable_behind_it(table_plan, tmp_path,
                                                              monkeypatch):
    # The cancel's answer waits for the save: a disk that takes 0.4 s per fsync must
    # not delay it, and the fsyncs (record, then directory) must still follow.
    import os
    import time
    from bpo_ros.core import execution_progress
    from bpo_ros.core.execution_progress import plan_key, ProgressRecord, ProgressStore
    synced = []
    real_fsync = os.fsync

    def slow_fsync(descriptor):
        # os.fsync is patched for the whole process: an earlier test's store may still
        # be making its last save durable (seen under load), so only this test's count.
        path = os.readlink(f'/proc/self/fd/{descriptor}')
        if path.startswith(str(tmp_path)):
            time.sleep(0.4)
            synced.append(path)
        real_fsync(descriptor)

    monkeypatch.setattr(execution_progress.os, 'fsync', slow_fsync)
    from bpo_ros.core.execution_plan import PlacementReport
    key = plan_key(table_plan)
    store = ProgressStore(tmp_path / 'data')
    task = table_plan.placements[0]
    done = PlacementReport(planned_pose=task.pose, lift_m=task.lift_m,
                           planned_discs=np.asarray(task.disc_indices),
                           cleaned_discs=np.asarray(task.disc_indices))
    started = time.monotonic()
    store.save(ProgressRecord(plan_key=key, finished=[0], placements=[done]))
    assert time.monotonic() - started < 0.2
    # Another process (a restarted node) reads it at once: the rename is done.
    record, note = ProgressStore(tmp_path / 'data').load(table_plan, key)
    assert record is not None and record.finished == [0], note
    assert store.wait_durable(5.0)
    assert synced[-2:] == [str(store.path), str(store.directory)]
    store.clear()
    assert not store.path.exists()
    assert store.wait_durable(5.0) and synced[-1] == str(store.directory)


def test_a_failed_fsync_is_told_and_the_fsync_thread_ends_when_idle(table_plan, tmp_path,
                                                                    monkeypatch):
    import errno
    import os
    from bpo_ros.core import execution_progress
    from bpo_ros.core.execution_progress import plan_key, ProgressRecord, ProgressStore

    def failing_fsync(descriptor):
        raise OSError(errno.EIO, 'input/output error')

    real_fsync = os.fsync
    monkeypatch.setattr(execution_progress._Durability, 'IDLE_S', 0.2)
    store = ProgressStore(tmp_path / 'data')
    monkeypatch.setattr(execution_progress.os, 'fsync', failing_fsync)
    store.save(ProgressRecord(plan_key=plan_key(table_plan)))
    assert not store.wait_durable(5.0)
    assert store.durability_error is not None and store.durability_error.errno == errno.EIO
    # The record itself stands (renamed into place), and a later good fsync clears the error.
    assert store.path.exists()
    monkeypatch.setattr(execution_progress.os, 'fsync', real_fsync)
    store.save(ProgressRecord(plan_key=plan_key(table_plan)))
    assert store.wait_durable(5.0) and store.durability_error is None
    thread = store._durability._thread
    assert thread is not None
    thread.join(timeout=5.0)
    assert not thread.is_alive() and store._durability._thread is None
    store.clear()                       # a change after the idle end starts a thread again
    assert store.wait_durable(5.0)


@pytest.mark.parametrize('bias', [(0.045, 0.03, 0.0), (0.0, 0.0, 0.1)])
def test_a_placement_reached_too_far_off_is_driven_to_again(table_plan, reference_robot,
                                                            coarse_map, bias):
    # Fixes off from the first placement on, by 5.4 cm (neither axis over the 5 cm redrive
    # distance alone) or by 0.1 rad (over the 0.087 rad redrive yaw): the first drive ends
    # where the fix is that far off the plan, the second where the fix is on it.
    logged = []
    _, execute = run(table_plan, reference_robot, coarse_map,
                     _biased_world(reference_robot, table_plan, bias), log=logged.append)
    report = execute()
    first = table_plan.placements[0].pose
    again = [line for line in logged if line.endswith('driving again')]
    assert len(again) == 1, logged
    # The drive ends within its tolerances (1 cm, 0.01 rad) of where it was sent.
    found = re.fullmatch(r'placement 0: reached \[(.+)\], (\d+\.\d{3}) m off: driving again',
                         again[0])
    assert found, again
    reached = np.array(found.group(1).split(), float)
    assert reached == pytest.approx(first + bias, abs=0.012)
    assert np.all(np.abs(reached * 1000 - np.round(reached * 1000)) < 1e-6)   # mm
    # How far off: the distance of the pose reached (as logged, to the mm) from the plan.
    assert float(found.group(2)) == pytest.approx(np.hypot(*(reached - first)[:2]),
                                                  abs=0.0015)
    # Driven again: the fix on the plan within the drive's tolerances.
    reached = report.placements[0].reached_pose
    assert np.hypot(*(reached - first)[:2]) <= 0.011 and abs(reached[2] - first[2]) <= 0.02


class _Sweep:
    """A sweep as _SweptSoFar reads it: waypoints' discs, lengths and times."""

    def __init__(self, discs, segments, times, cleaning_s):
        from types import SimpleNamespace
        self.path = SimpleNamespace(discs=np.array(discs), segment_lengths=np.array(segments))
        self.trajectory = SimpleNamespace(
            waypoint_indices=np.arange(len(discs)), waypoint_times_s=np.array(times),
            cleaning_start_s=cleaning_s[0], cleaning_end_s=cleaning_s[1])


def test_what_a_sweep_has_swept_is_counted_from_its_waypoints_times():
    from bpo_ros.core.execution import _SweptSoFar
    from bpo_ros.core.execution_plan import PlacementReport
    # Waypoints of discs 4, 4, 7, 9 (9: carried from another placement) at 1, 2, 3, 4 s;
    # the tool in contact from 0.5 s to 4.5 s; 0.25 s and 0.5 m of earlier sweeps.
    placement = PlacementReport(planned_pose=np.zeros(3), lift_m=0.3,
                                planned_discs=np.array([4, 7]), cleaning_time_s=0.25,
                                executed_path_length_m=0.5)
    swept = _SweptSoFar(placement, _Sweep([4, 4, 7, 9], [0.1, 0.2, 0.4, 0.8],
                                          [1.0, 2.0, 3.0, 4.0], (0.5, 4.5)), False)
    assert swept.cleaned().tolist() == []                 # nothing followed yet
    swept.update(0.4)                                     # before the contact
    assert (placement.cleaning_time_s, placement.executed_path_length_m) == (0.25, 0.5)
    swept.update(2.0)                                     # exactly at disc 4's last waypoint
    assert swept.cleaned().tolist() == [4]
    assert placement.cleaning_time_s == pytest.approx(0.25 + 1.5, abs=1e-12)
    assert placement.executed_path_length_m == pytest.approx(0.5 + 0.3, abs=1e-12)
    swept.update(1.0)                                     # never backwards
    assert swept.cleaned().tolist() == [4]
    swept.update(5.0)                                     # past the end: 4 s of contact
    assert swept.cleaned().tolist() == [4, 7, 9]
    assert placement.cleaning_time_s == pytest.approx(0.25 + 4.0, abs=1e-12)
    # The carried disc's waypoint is not the placement's own path.
    assert placement.executed_path_length_m == pytest.approx(0.5 + 0.7, abs=1e-12)
    # A correction's sweep counts as correction time, not cleaning time.
    correcting = _SweptSoFar(placement, _Sweep([7], [0.2], [1.0], (0.0, 1.0)), True)
    correcting.update(1.0)
    assert placement.correction_time_s == pytest.approx(1.0, abs=1e-12)
    assert placement.cleaning_time_s == pytest.approx(4.25, abs=1e-12)


def test_a_plan_without_path_figures_gets_them_from_its_coverage_paths(
        table_plan, reference_robot, coarse_map):
    # The planner's path length and cleaning time left out (0): the execution works them
    # out from the placement's coverage path, with the plan's own options, and the time
    # model (the planner's own time comes from the IK trajectories: within 10 % of it); a
    # placement without discs has none; figures given are kept, however small.
    from dataclasses import replace
    from bpo_ros.core.coverage_path import cleaning_time_s, plan_coverage_path
    task = table_plan.placements[0]
    path = plan_coverage_path(table_plan.centres, table_plan.normals, table_plan.radius_m,
                              task.disc_indices, table_plan.coverage_path)
    assert path.contact_length_m == pytest.approx(task.path_length_m, rel=1e-9)
    assert abs(cleaning_time_s(path, reference_robot.arm_cartesian_speed_mps,
                               table_plan.coverage_path) - task.cleaning_time_s) <= \
        0.1 * task.cleaning_time_s
    # Options other than the defaults: a narrower tool (a longer path) and a gentler
    # acceleration (slower strips).
    table_plan = replace(table_plan, coverage_path=replace(
        table_plan.coverage_path, tool_width_m=0.05, acceleration_mps2=0.2))
    tasks = [replace(task, path_length_m=0.0, cleaning_time_s=0.0),
             replace(table_plan.placements[1], disc_indices=np.zeros(0, np.int64),
                     path_length_m=0.0, cleaning_time_s=0.0)]
    world = World(reference_robot, start_pose(table_plan))
    _, execute = run(replace(table_plan, placements=tuple(tasks)), reference_robot,
                     coarse_map, world)
    first, second = execute().placements
    path = plan_coverage_path(table_plan.centres, table_plan.normals, table_plan.radius_m,
                              task.disc_indices, table_plan.coverage_path)
    model = cleaning_time_s(path, reference_robot.arm_cartesian_speed_mps,
                            table_plan.coverage_path)
    assert path.contact_length_m > 1.2 * task.path_length_m
    assert model > cleaning_time_s(path, reference_robot.arm_cartesian_speed_mps) + 1.0
    assert first.planned_path_length_m == pytest.approx(path.contact_length_m, rel=1e-12)
    assert first.planned_cleaning_time_s == pytest.approx(model, rel=1e-12)
    assert (second.planned_path_length_m, second.planned_cleaning_time_s) == (0.0, 0.0)
    given = replace(table_plan, placements=(replace(task, path_length_m=0.5,
                                                    cleaning_time_s=7.0),))
    world = World(reference_robot, start_pose(table_plan))
    _, execute = run(given, reference_robot, coarse_map, world)
    only, = execute().placements
    assert (only.planned_path_length_m, only.planned_cleaning_time_s) == (0.5, 7.0)


class _FailingStore(ProgressStore):
    """A progress store whose saves fail, succeed but are not made durable, or can't clear."""

    def __init__(self, directory, fails):
        super().__init__(directory)
        self.fails, self.saves = fails, 0

    def save(self, record):
        self.saves += 1
        if self.fails == 'save':
            raise OSError(errno.ENOSPC, 'no space left on device')
        super().save(record)

    @property
    def durability_error(self):
        return OSError(errno.EIO, 'input/output error') if self.fails == 'fsync' else \
            super().durability_error

    def clear(self):
        if self.fails == 'clear':
            raise OSError(errno.EACCES, 'permission denied')
        super().clear()


def _first_discs(plan, count):
    """Return the plan with each placement's first ``count`` discs only (shorter runs)."""
    from dataclasses import replace
    return replace(plan, placements=tuple(replace(task, disc_indices=task.disc_indices[:count])
                                          for task in plan.placements))


@pytest.mark.parametrize('fails', ['save', 'fsync'])
def test_a_progress_record_that_cannot_be_kept_is_told_once_and_the_run_goes_on(
        table_plan, reference_robot, coarse_map, tmp_path, fails):
    world = World(reference_robot, start_pose(table_plan))
    store = _FailingStore(tmp_path / 'data', fails)
    logged = []
    _, execute = run(_first_discs(table_plan, 6), reference_robot, coarse_map, world,
                     log=logged.append, progress=store)
    report = execute()
    assert report.cleaned == report.planned and store.saves >= 3
    told = [line for line in logged if line.startswith('progress ')]
    if fails == 'save':
        assert told == [f'progress not recorded in {store.directory}: [Errno 28] no space '
                        'left on device']
    else:
        assert told == [f'progress recorded in {store.directory} but not made durable (a '
                        'power loss may lose it): [Errno 5] input/output error']


def test_a_progress_record_that_cannot_be_removed_is_told_and_the_run_succeeds(
        table_plan, reference_robot, coarse_map, tmp_path):
    # A run that is not resumed removes any record first, and a run that succeeds removes
    # its own: each failed removal is told, with the record's path and the error.
    store = _FailingStore(tmp_path / 'data', 'clear')
    logged = []
    _, execute = run(_first_discs(table_plan, 4), reference_robot, coarse_map,
                     World(reference_robot, start_pose(table_plan)), log=logged.append,
                     progress=store)
    report = execute()
    assert report.cleaned == report.planned
    told = [line for line in logged if line.startswith('progress ')]
    assert told == [f'progress record {store.path} not removed: [Errno 13] permission denied'] * 2


def _far_discs_first(plan, placement, count):
    """Return the plan with discs 5 m off the fixture (0 .. count - 1), ``placement``'s only."""
    from dataclasses import replace
    centres = np.vstack([np.column_stack([0.05 * np.arange(count), np.full(count, 5.0),
                                          np.full(count, 0.75)]), plan.centres])
    normals = np.vstack([np.tile([0.0, 0.0, 1.0], (count, 1)), plan.normals])
    tasks = [replace(task, disc_indices=np.asarray(task.disc_indices, np.int64) + count)
             for task in plan.placements]
    tasks[placement] = replace(tasks[placement], disc_indices=np.arange(count),
                               path_length_m=0.0, cleaning_time_s=0.0)
    return replace(plan, centres=centres, normals=normals, placements=tuple(tasks))


def test_a_placement_that_reaches_none_of_its_discs_gives_them_up_by_name(
        table_plan, reference_robot, coarse_map):
    # Placement 1's only discs (12) are out of every reach: no sweep there, no later
    # placement takes them, no correction reaches them; they are given up, the first ten
    # by index, nothing is swept there, and the rest of the plan is cleaned.
    plan_ = _far_discs_first(table_plan, 1, 12)
    world = World(reference_robot, start_pose(table_plan))
    logged, stages = [], []
    _, execute = run(plan_, reference_robot, coarse_map, world, log=logged.append,
                     feedback=lambda *args: stages.append(args[:2]))
    report = execute()
    assert report.cleaned == report.planned - set(range(12))
    assert [line for line in logged if 'given up' in line] == \
        [f'placement 1: 12 discs given up: {list(range(10))}']
    second = report.placements[1]
    assert len(second.cleaned_discs) == 0 and second.correction_moves == 0
    assert second.executed_path_length_m == 0.0 and second.cleaning_time_s == 0.0
    assert (1, 'cleaning') not in stages and (1, 'lifting') not in stages


def test_the_replanning_seeds_its_ik_from_the_planned_pose_too(table_plan, reference_robot,
                                                               coarse_map, monkeypatch):
    # The base parks within a centimetre of the plan, not on it: each placement's sweep is
    # replanned at the pose reached with the planned pose's map configurations as seeds
    # too (a few centimetres move the map's seeds onto a slower branch of the arm).
    import bpo_ros.core.execution as execution_module
    calls = []
    real = execution_module.plan_sweep

    def recorded(*args, **kwargs):
        calls.append((np.array(args[4]), kwargs['seed_poses']))
        return real(*args, **kwargs)
    monkeypatch.setattr(execution_module, 'plan_sweep', recorded)
    _, execute = run(table_plan, reference_robot, coarse_map,
                     World(reference_robot, start_pose(table_plan)))
    report = execute()
    assert len(calls) == len(report.placements) == 2
    for (pose, seeds), task in zip(calls, table_plan.placements):
        assert not np.allclose(pose, task.pose) and np.hypot(*(pose - task.pose)[:2]) <= 0.011
        assert len(seeds) == 1 and np.array_equal(seeds[0], task.pose)


def _biased_world(robot, plan, bias=(0.0, 0.06, 0.0)):
    """Return a world whose fixes are off by ``bias`` from the first placement on."""
    world = World(robot, start_pose(plan))
    world.bias = np.array(bias)
    world.bias_from_fix = OPTIONS.localization_fixes
    return world


def _recorded_corrections(monkeypatch):
    """Record each local base search: its pose, the discs it looks for, what it chose."""
    import bpo_ros.core.execution as execution_module
    calls = []
    real = execution_module.best_correction

    def recorded(arm_reach, plan, pose, lift_m, remaining, *args):
        target = real(arm_reach, plan, pose, lift_m, remaining, *args)
        calls.append((pose.copy(), remaining.copy(), target))
        return target
    monkeypatch.setattr(execution_module, 'best_correction', recorded)
    return calls


def test_a_correction_that_cleans_what_was_left_ends_the_search(table_plan, reference_robot,
                                                                coarse_map, monkeypatch):
    # Under the 6 cm bias placement 0 leaves one disc no later placement reaches: one
    # correction move reaches and cleans it, and the search ends there (rounds to spare).
    from dataclasses import replace
    calls = _recorded_corrections(monkeypatch)
    _, execute = run(table_plan, reference_robot, coarse_map,
                     _biased_world(reference_robot, table_plan),
                     replace(OPTIONS, correction_rounds=3, redrive_distance_m=0.5))
    report = execute()
    assert len(calls) == 1
    pose, remaining, target = calls[0]
    assert target is not None and len(remaining) >= 1
    assert set(remaining.tolist()) <= report.cleaned == report.planned
    assert [p.correction_moves for p in report.placements] == [1, 0]
    # The disc left was placement 0's own, and placement 0's correction cleaned it.
    first = report.placements[0]
    assert set(remaining.tolist()) <= set(first.planned_discs.tolist()) & \
        set(first.cleaned_discs.tolist())


class _CorrectionsCleanNothing(Execution):
    """An execution whose correction sweeps clean nothing (the arm's tool lifted, say)."""

    def _clean(self, placement, pose, lift_m, discs, correction=False):
        return np.zeros(0, np.int64) if correction else \
            super()._clean(placement, pose, lift_m, discs, correction)


def test_corrections_that_clean_nothing_are_tried_each_round_and_each_counted(
        table_plan, reference_robot, coarse_map, monkeypatch):
    from dataclasses import replace
    calls = _recorded_corrections(monkeypatch)
    world = _biased_world(reference_robot, table_plan)
    execution = _CorrectionsCleanNothing(
        reference_robot, coarse_map, table_plan, interfaces(world, reference_robot),
        replace(OPTIONS, correction_rounds=3, redrive_distance_m=0.5))
    report = execution.run()
    # Placement 0's leftover disc is looked for three times, from where each move ended.
    assert len(calls) == 3 and all(target is not None for _, _, target in calls)
    assert all(np.array_equal(calls[0][1], remaining) for _, remaining, _ in calls)
    for (_, _, target), (pose, _, _) in zip(calls, calls[1:]):
        assert np.hypot(*(pose - target)[:2]) <= 0.011
    assert [p.correction_moves for p in report.placements] == [3, 0]
    assert report.cleaned == report.planned - set(calls[0][1].tolist())


def test_a_correction_keeps_the_footprint_out_of_the_keep_out_polygons(
        table_plan, reference_robot, coarse_map, monkeypatch):
    # The correction of the test above moves the base 3 cm back from the fixture, its
    # footprint's front edge past the planned placement's. A keep-out strip between the
    # two edges (left of placement 1's footprint, clear of every planned one) sends it
    # elsewhere, clear of the strip.
    from dataclasses import replace
    from bpo_ros.core.floor_polygons import polygons_overlap, transform_polygon
    options = replace(OPTIONS, correction_rounds=1, redrive_distance_m=0.5)

    def outline(pose):
        return transform_polygon(reference_robot.footprint, np.asarray(pose, float)[None])

    def correction_target(keep_out):
        calls = _recorded_corrections(monkeypatch)
        _, execute = run(table_plan, reference_robot, coarse_map,
                         _biased_world(reference_robot, table_plan), options,
                         keep_out=keep_out)
        execute()
        assert len(calls) == 1 and calls[0][2] is not None
        return calls[0][2]
    target = correction_target(())
    planned_front = outline(table_plan.placements[0].pose)[0, :, 1].max()
    target_front = outline(target)[0, :, 1].max()
    assert target_front - planned_front > 0.02
    low, high = planned_front + 0.005, target_front - 0.003
    left = outline(target)[0, :, 0].min() + 0.005
    right = outline(table_plan.placements[1].pose)[0, :, 0].min() - 0.005
    assert right - left > 0.02
    strip = np.array([[left, low], [right, low], [right, high], [left, high]])
    assert polygons_overlap(outline(target), strip).all()
    for task in table_plan.placements:
        assert not polygons_overlap(outline(task.pose), strip).any()
    avoided = correction_target([strip])
    assert not np.allclose(avoided, target)
    assert not polygons_overlap(outline(avoided), strip).any()


def test_a_resume_asked_of_an_execution_without_a_record_says_why_it_starts_anew(
        table_plan, reference_robot, coarse_map):
    logged = []
    world = World(reference_robot, start_pose(table_plan))
    execution = Execution(reference_robot, coarse_map, table_plan,
                          interfaces(world, reference_robot), OPTIONS, resume=True,
                          log=logged.append, cancelled=lambda: world.time_s > 3.0)
    with pytest.raises(ExecutionCancelled):
        execution.run()
    note = 'nothing to resume (the node keeps no progress record): started anew'
    assert execution.report.resume_note == note and execution.report.resumed == []
    assert logged[0] == f'resume: {note}'


def test_a_resume_of_a_run_that_finished_every_placement_only_stows(
        table_plan, reference_robot, coarse_map, tmp_path):
    # Killed after its last placement, before the stow: the resumed run drives nowhere,
    # cleans nothing, and its feedback names placement 0 (a placement number, never none).
    from bpo_ros.core.execution_plan import PlacementReport
    from bpo_ros.core.execution_progress import plan_key, ProgressRecord
    store = ProgressStore(tmp_path)
    done = [PlacementReport(planned_pose=task.pose.copy(), lift_m=task.lift_m,
                            planned_discs=np.asarray(task.disc_indices, np.int64),
                            reached_pose=task.pose.copy(),
                            cleaned_discs=np.asarray(task.disc_indices, np.int64))
            for task in table_plan.placements]
    store.save(ProgressRecord(plan_key=plan_key(table_plan), finished=[0, 1], placements=done))
    world = World(reference_robot, start_pose(table_plan))
    feedback = []
    execution = Execution(reference_robot, coarse_map, table_plan,
                          interfaces(world, reference_robot), OPTIONS, progress=store,
                          resume=True, feedback=lambda *args: feedback.append(args))
    report = execution.run()
    assert report.resumed == [0, 1] and report.cleaned == report.planned
    assert feedback and {args[0] for args in feedback} == {0}
    assert all(v == 0.0 and w == 0.0 for _, v, w in world.commands)
    assert not world.sent['lift'] and not store.path.exists()
