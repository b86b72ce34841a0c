"""
execution_node's refusals and faults, and a killed node resumed, against sim_robot over ROS.

Every case is a goal sent over ROS to the running execution_node (its own process, as is
sim_robot's), with a fault switched on in the simulator where the case needs one. Each
checks its named error code, a message saying what was wrong, an end in bounded time with
the base commanded to zero, and the node executing the next good goal. The nodes and the
client are test/nodes/test_execution_node.py's fixtures; the plan is a quick one of a
small table, made in this process with the node's own map (seconds instead of a minute).
"""

import copy
from dataclasses import replace
import signal
import subprocess
import time

from bpo_interfaces.action import ExecuteBasePlacements
from bpo_ros.nodes.conversions import arrays_to_polygon, pose_yaw
import numpy as np
import pytest

from ..core.test_execution import QUICK, small_table
from ..nodes import test_execution_node as node_tests
from ..nodes.test_execution_node import commanded_to_rest, small_plan, start_execution_node

pytestmark = [pytest.mark.ros, pytest.mark.slow]
# The node tests' fixtures: sim_robot and execution_node in their own processes, a client.
robot_nodes = node_tests.robot_nodes
robot = node_tests.robot
Result = ExecuteBasePlacements.Result
Goal = ExecuteBasePlacements.Goal


@pytest.fixture(scope='module')
def table_plan():
    """Make a two-placement plan of the core tests' small table, as the planner sends it."""
    from bpo_ros.core.pipeline import plan
    from bpo_ros.core.config import reachability_map_path
    from bpo_ros.core.reachability import ArmReach, ReachabilityMap
    from bpo_ros.core.robot import load_robot
    from bpo_ros.nodes.conversions import plan_to_message
    from std_msgs.msg import Header
    from bpo_ros.core.placements import RobustOptions
    reference = load_robot()
    reachability_map = ReachabilityMap.load(reachability_map_path('', reference), reference)
    # The 4-pose robust check's plan of this table at a 0.4 m search lift: its two
    # placements stand 0.38 m apart, room for the kill mid-drive below (the 12-pose
    # default's stand 0.07 m apart; at the 0.5 m search_lift chooses, 0.06 m).
    options = replace(QUICK, robust=RobustOptions(position_error_m=0.02, yaw_error_deg=2.0,
                                                  perturbed_poses=4), search_lift_m=0.4)
    result = plan(small_table(), ArmReach(reference, reachability_map), options, seed=1)
    message = plan_to_message(result.plan, result.discs, Header(frame_id='map'),
                              result.provenance)
    assert len(message.placements) == 2
    return message


def trimmed(plan, discs=8):
    """Keep every placement with its first few discs (quick to execute, same poses)."""
    small = copy.deepcopy(plan)
    for placement in small.placements:
        placement.disc_indices = list(placement.disc_indices)[:discs]
        placement.path_length = 0.0      # recomputed by the execution for the smaller patch
    return small


def other_robot(plan):
    other = copy.deepcopy(plan)
    other.robot_hash = '0' * 64
    return other


def keep_out_second(plan):
    x, y, _ = pose_yaw(plan.placements[1].pose)
    square = np.array([[x - 0.1, y - 0.1], [x + 0.1, y - 0.1], [x + 0.1, y + 0.1],
                       [x - 0.1, y + 0.1]])
    return Goal(plan=plan, keep_out=[arrays_to_polygon(square)])


def good_goal_executes(robot, plan):
    """Check the node still serves: a goal of two discs ends NONE."""
    result, _ = robot.execute(Goal(plan=small_plan(plan, discs=2)), timeout=90)
    assert result.error_code == Result.NONE, (result.error_code, result.error_msg)


# name: (goal from the plan, sim fault switched on meanwhile, code, fragment of error_msg)
CASES = {
    'empty plan, none latched': (lambda plan: Goal(), None, Result.NO_PLAN, 'placement_plan'),
    'another robot hash': (lambda plan: Goal(plan=other_robot(plan)), None,
                           Result.ROBOT_MISMATCH, '0000000'),
    'placement in keep-out': (keep_out_second, None, Result.PLACEMENT_IN_COLLISION,
                              'keep-out polygon 0'),
    'odometry silent': (lambda plan: Goal(plan=small_plan(plan)), ('odometry_silent', True),
                        Result.ODOMETRY_TIMEOUT, 'odometry'),
    'joint_states frozen': (lambda plan: Goal(plan=small_plan(plan)),
                            ('joint_states_frozen', True), Result.JOINT_STATES_TIMEOUT,
                            'joint_states'),
    'localisation lost': (lambda plan: Goal(plan=small_plan(plan)),
                          ('localization_silent', True), Result.RELOCALIZATION_FAILED,
                          'localisation fix'),
    'arm controller stalled': (lambda plan: Goal(plan=small_plan(plan)), ('arm_stalled', True),
                               Result.ARM_FAILED, 'path tolerance'),
    'lift controller stalled': (lambda plan: Goal(plan=small_plan(plan, lift_offset=0.1)),
                                ('lift_stalled', True), Result.CONTROLLER_TIMEOUT,
                                'not at the end of the trajectory'),
}


@pytest.mark.parametrize('name', list(CASES))
def test_a_bad_goal_or_a_fault_ends_with_its_code_and_the_node_serves_on(robot, table_plan,
                                                                         name):
    make_goal, fault, code, fragment = CASES[name]
    before = robot.watch.truth[-1].copy()
    if fault is not None:
        robot.set_fault(*fault)
        # 7 s of sim time: what the fault silences is older than the node's timeouts (5 s)
        # when the goal starts, wherever the base stands (no drive needed at all).
        time.sleep(0.7)
    try:
        started = time.monotonic()
        result, seconds = robot.execute(make_goal(table_plan), timeout=60)
    finally:
        if fault is not None:
            robot.set_fault(fault[0], type(fault[1])(0))
    assert result.error_code == code, (name, result.error_code, result.error_msg)
    assert fragment in result.error_msg, (name, result.error_msg)
    assert seconds < 30, f'{name}: {seconds:.1f} s'
    if code in (Result.NO_PLAN, Result.ROBOT_MISMATCH, Result.PLACEMENT_IN_COLLISION):
        assert not result.placements           # refused before anything moved
        assert np.allclose(robot.watch.truth[-1], before, atol=1e-3)
    else:
        assert commanded_to_rest(robot, started)
    good_goal_executes(robot, table_plan)


def test_a_localisation_jump_is_refused_and_the_node_serves_on(robot, table_plan):
    feedback = []
    started = time.monotonic()
    # Half a metre away from where the cases before leave the base (at the placement): the
    # fault below must be set before the drive ends. With no drive to make, it ended a few
    # 5 ms control periods (wall time at sim time x 10) after the first driving feedback,
    # before the fault was set, and the goal succeeded (the clean-clone run at eb065ab).
    away = small_plan(table_plan)
    away.placements[0].pose.position.y -= 0.5
    handle = robot.wait(robot.action.send_goal_async(
        Goal(plan=away),
        feedback_callback=lambda f: feedback.append(f.feedback)), 20, 'goal')
    deadline = time.monotonic() + 60
    while not any(f.stage == 'driving' for f in feedback):    # anchored by a first fix
        assert time.monotonic() < deadline
        time.sleep(0.005)
    robot.set_fault('localization_jump_m', 0.6)
    try:
        result = robot.wait(handle.get_result_async(), 60, 'result').result
    finally:
        robot.set_fault('localization_jump_m', 0.0)
    assert result.error_code == Result.RELOCALIZATION_FAILED, result.error_msg
    assert 'jumped' in result.error_msg and 'at most 0.25 m' in result.error_msg
    assert time.monotonic() - started < 60
    assert commanded_to_rest(robot, started)
    good_goal_executes(robot, table_plan)


def restart_execution_node(robot_nodes, robot, extra=(), kill=False):
    """Stop (SIGINT, or kill -9) the execution node and start it again."""
    old = robot_nodes['execution']
    if kill:
        old.process.kill()
        old.process.wait()
        old.stop()                          # closes its log
    else:
        assert old.stop() == 0, old.output()
    new = start_execution_node(robot_nodes['folder'], extra)
    robot_nodes['execution'] = robot.execution = new
    if kill:
        node_tests.reconnect(robot, robot_nodes)
    # A killed server stays in the ROS graph until its lease ends, and a goal sent before
    # the client has matched the new one goes nowhere: send an empty goal (NO_PLAN at
    # once: the new node has nothing latched) until one is answered.
    deadline = time.monotonic() + 60
    while True:
        assert new.process.poll() is None and time.monotonic() < deadline, new.output()
        if 'ready' in new.output() and robot.action.wait_for_server(timeout_sec=1.0):
            future = robot.action.send_goal_async(Goal())
            answer = time.monotonic() + 3.0
            while not future.done() and time.monotonic() < answer:
                time.sleep(0.01)
            if future.done() and future.result().accepted:
                result = robot.wait(future.result().get_result_async(), 10, 'empty goal')
                assert result.result.error_code == Result.NO_PLAN
                return new
        time.sleep(0.1)


def test_a_controller_with_unknown_joints_is_refused(robot_nodes, robot, table_plan):
    folder = robot_nodes['folder']
    (folder / 'unknown_joints.yaml').write_text(
        "execution_node:\n  ros__parameters:\n    arm:\n      joints: ['elbow', "
        "'shoulder_pan_joint']\n")
    restart_execution_node(robot_nodes, robot, [folder / 'unknown_joints.yaml'])
    try:
        started = time.monotonic()
        result, seconds = robot.execute(Goal(plan=small_plan(table_plan)), timeout=30)
        assert result.error_code == Result.UNKNOWN_JOINTS, result.error_msg
        assert 'elbow' in result.error_msg and seconds < 10
        assert not result.placements
        assert commanded_to_rest(robot, started) or not [
            t for t, _ in robot.watch.twists if t >= started]
    finally:
        restart_execution_node(robot_nodes, robot)
    good_goal_executes(robot, table_plan)


def test_a_controller_nobody_runs_is_named_in_the_timeout(robot_nodes, robot, table_plan):
    # The node's QoS-event handlers are off (their per-wake-up cost): the timeout's message
    # says what their warning would have.
    folder = robot_nodes['folder']
    (folder / 'no_lift.yaml').write_text(
        'execution_node:\n  ros__parameters:\n    lift:\n      controller: no_lift\n')
    restart_execution_node(robot_nodes, robot, [folder / 'no_lift.yaml'])
    try:
        started = time.monotonic()
        result, seconds = robot.execute(Goal(plan=small_plan(table_plan, lift_offset=0.1)),
                                        timeout=60)
        assert result.error_code == Result.CONTROLLER_TIMEOUT, result.error_msg
        assert result.error_msg.endswith(
            '(/no_lift/joint_trajectory has no subscription)'), result.error_msg
        assert seconds < 30
        assert commanded_to_rest(robot, started)
    finally:
        restart_execution_node(robot_nodes, robot)
    good_goal_executes(robot, table_plan)


def test_a_killed_execution_node_stops_the_base_and_resumes(robot_nodes, robot,
                                                            table_plan):
    plan = trimmed(table_plan)
    poses = [np.array(pose_yaw(p.pose)) for p in plan.placements]
    gap = float(np.hypot(*(poses[1] - poses[0])[:2]))
    assert gap > 0.15                     # the table plan's are 0.38 m apart
    # A slow drive to placement 1 (0.38 m in 7.6 s of sim time, 0.76 s of wall time): at the
    # default 0.3 m/s the drive's last two thirds took some 0.1 s of wall time, and a busy
    # machine's poll below could miss them (the goal ended first; a clean-clone run at
    # f0cd981). The resumed run drives at the default speed.
    folder = robot_nodes['folder']
    (folder / 'slow_drive.yaml').write_text(
        'execution_node:\n  ros__parameters:\n    drive:\n      max_linear_speed_mps: 0.05\n')
    restart_execution_node(robot_nodes, robot, [folder / 'slow_drive.yaml'])
    commands_from = len(robot.watch.twists)
    feedback = []
    handle = robot.wait(robot.action.send_goal_async(
        Goal(plan=plan), feedback_callback=lambda f: feedback.append(f.feedback)), 20, 'goal')
    ended = handle.get_result_async()
    deadline = time.monotonic() + 120

    def driving_away():
        """Placement 0 finished; the base is on its way to 1, a third of the way at least."""
        twist = robot.watch.twists[-1][1].twist if robot.watch.twists else None
        return any(f.placement_index == 1 and f.stage == 'driving' for f in feedback) and \
            twist is not None and twist.linear.x != 0.0 and \
            np.hypot(*(robot.watch.truth[-1] - poses[0])[:2]) > gap / 3
    while not driving_away():
        assert not ended.done(), f'ended before placement 1: {ended.result().result.error_msg}'
        assert time.monotonic() < deadline, robot.execution.output()
        time.sleep(0.002)
    robot.execution.process.kill()
    robot.execution.process.wait()
    assert max(abs(t.twist.linear.x) for _, t in robot.watch.twists[commands_from:]) <= 0.0501
    record = robot_nodes['folder'] / 'progress' / 'execution_progress.json'
    assert record.is_file()
    # Nobody commands the base any more: sim_robot drops the last command once it is
    # older than cmd_vel_timeout_s (0.5 s sim, 0.05 s wall) and the base stands still.
    time.sleep(1.0)
    resting, commands = robot.watch.truth[-1].copy(), len(robot.watch.twists)
    time.sleep(1.0)
    assert np.allclose(robot.watch.truth[-1], resting, atol=1e-4), \
        (robot.watch.truth[-1], resting)
    assert len(robot.watch.twists) == commands          # nothing commands it any more
    restart_execution_node(robot_nodes, robot, kill=True)
    truth_from = len(robot.watch.truth)
    resumed = []
    result, _ = robot.execute(Goal(plan=plan, resume=True), timeout=120,
                              feedback=lambda f: resumed.append(f.feedback.placement_index))
    assert result.error_code == Result.NONE, result.error_msg
    assert list(result.resumed_placement_indices) == [0]
    assert len(result.placements) == 2
    # Placement 0 is not driven to again; its discs count as cleaned (by the first run).
    assert resumed and set(resumed) == {1}
    path = np.array(robot.watch.truth[truth_from:])
    assert np.min(np.hypot(*(path[:, :2] - poses[0][:2]).T)) > gap / 4
    first = set(result.placements[0].cleaned_disc_indices)
    assert first and first <= set(result.cleaned_disc_indices)
    assert 0.9 <= result.path_coverage <= 1.0
    assert not record.exists()               # a successful run clears the record
    # Resumed again, with no record left: starts anew and says so.
    result, _ = robot.execute(Goal(plan=small_plan(table_plan, discs=2), resume=True),
                              timeout=90)
    assert result.error_code == Result.NONE and 'started anew' in result.error_msg
    assert list(result.resumed_placement_indices) == []


def test_sigint_mid_cleaning_answers_rests_and_exits_within_2_s(robot_nodes, robot,
                                                                table_plan):
    feedback = []
    handle = robot.wait(robot.action.send_goal_async(
        Goal(plan=small_plan(table_plan, discs=40)),
        feedback_callback=lambda f: feedback.append(f.feedback)), 20, 'goal')
    ended = handle.get_result_async()
    deadline = time.monotonic() + 120
    while not any(f.stage == 'cleaning' and f.stage_progress > 0.2 for f in feedback):
        assert not ended.done() and time.monotonic() < deadline, robot.execution.output()
        time.sleep(0.002)
    process = robot.execution.process
    asked = time.monotonic()
    process.send_signal(signal.SIGINT)
    try:
        code = process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pytest.fail(f'execution_node still running 10 s after SIGINT:\n{robot.execution.output()}')
    exited = time.monotonic() - asked
    assert code == 0 and exited < 2.0, (code, exited, robot.execution.output())
    # The running goal was answered before the node left: aborted, saying why.
    result = robot.wait(ended, 5, 'result of the interrupted goal').result
    assert result.error_code == Result.CANCELLED, result.error_msg
    assert 'shutting down' in result.error_msg
    assert commanded_to_rest(robot, asked)
    record = robot_nodes['folder'] / 'progress' / 'execution_progress.json'
    assert record.is_file()
    restart_execution_node(robot_nodes, robot, kill=True)
    good_goal_executes(robot, table_plan)


def test_the_simulator_killed_mid_cleaning_ends_in_bounded_time(robot, table_plan):
    # Last: it kills the simulator the other cases need.
    feedback = []
    handle = robot.wait(robot.action.send_goal_async(
        Goal(plan=small_plan(table_plan, discs=40)),
        feedback_callback=lambda f: feedback.append(f.feedback)), 20, 'goal')
    deadline = time.monotonic() + 120
    while not any(f.stage == 'cleaning' for f in feedback):
        assert time.monotonic() < deadline
        time.sleep(0.01)
    robot.sim.process.kill()
    killed = time.monotonic()
    result = robot.wait(handle.get_result_async(), 20, 'result after the kill').result
    assert result.error_code == Result.JOINT_STATES_TIMEOUT, result.error_msg
    assert time.monotonic() - killed < 10
    assert 'clock' in result.error_msg
    assert commanded_to_rest(robot, killed)
