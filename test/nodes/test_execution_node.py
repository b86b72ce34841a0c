"""
execution_node against sim_robot (and planner_node), each in its own process, over ROS.

The test acts as a task manager: it asks planner_node for a plan of the bundled washbasin
and sends it to execution_node, which drives sim_robot. Faults are switched on in the
simulator through its parameters, as `ros2 param set /sim_robot fault.<name> true` would.
"""

import copy
import time

from bpo_interfaces.action import ExecuteBasePlacements
from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.nodes.conversions import pose_yaw
from geometry_msgs.msg import PoseStamped, TwistStamped
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState

from .conftest import NodeProcess, ROOT

pytestmark = [pytest.mark.ros, pytest.mark.slow]
Result = ExecuteBasePlacements.Result
CONFIG = ROOT / 'config'

SIM = """
sim_robot:
  ros__parameters:
    real_time_factor: 10.0
    initial_pose: [0.0, -1.3, 1.5708]
    # 0.2 s of wall time (see SIM_TIME below): a loaded machine delays a command that long.
    cmd_vel_timeout_s: 2.0
"""
SIM_TIME = """
/**:
  ros__parameters:
    use_sim_time: true
execution_node:
  ros__parameters:
    # 0.5 s of wall time at real_time_factor 10: a loaded machine may keep a process
    # waiting that long (0.59 s seen at a load average of 40 on 2 cores; the defaults,
    # 0.5 s, are for a real robot).
    joint_states_timeout_s: 5.0
    odometry_timeout_s: 5.0
    start_latency_s: 2.0
"""


@pytest.fixture(scope='module')
def robot_nodes(tmp_path_factory):
    folder = tmp_path_factory.mktemp('execution')
    (folder / 'sim.yaml').write_text(SIM)
    (folder / 'sim_time.yaml').write_text(SIM_TIME)
    # A progress record of its own: nothing of another run (or of the user's) is resumed.
    (folder / 'progress.yaml').write_text(
        f"execution_node:\n  ros__parameters:\n    data_directory: '{folder / 'progress'}'\n")
    sim = NodeProcess('bpo_ros.nodes.sim_robot', [CONFIG / 'sim_robot.yaml', folder / 'sim.yaml'],
                      folder / 'sim.log')
    nodes = {'sim': sim, 'execution': start_execution_node(folder), 'folder': folder}
    yield nodes
    # A test may have restarted the execution node: stop the one running now.
    code = nodes['execution'].stop()
    sim.stop()
    assert code == 0, nodes['execution'].output()


def start_execution_node(folder, extra=()):
    """Start execution_node on sim time with the folder's data directory (+ extra files)."""
    return NodeProcess('bpo_ros.nodes.execution', [CONFIG / 'execution.yaml',
                                                   folder / 'sim_time.yaml',
                                                   folder / 'progress.yaml', *extra],
                       folder / f'execution-{time.monotonic_ns()}.log')


@pytest.fixture(scope='module')
def planner(robot_nodes):
    folder = robot_nodes['folder']
    # A data directory of its own: no plan of another run is republished at start.
    (folder / 'planner.yaml').write_text(
        f"planner_node:\n  ros__parameters:\n    data_directory: '{folder / 'planner'}'\n")
    node = NodeProcess('bpo_ros.nodes.planner', [CONFIG / 'planner.yaml',
                                                 CONFIG / 'washbasin.yaml',
                                                 folder / 'sim_time.yaml',
                                                 folder / 'planner.yaml'], folder / 'planner.log')
    yield node
    node.stop()


class Watch:
    """The test's eyes on the robot: commands, true pose, joint states."""

    def __init__(self, node):
        self.twists, self.truth, self.joints = [], [], []
        node.create_subscription(TwistStamped, 'diff_drive_controller/cmd_vel',
                                 lambda m: self.twists.append((time.monotonic(), m)), 100)
        node.create_subscription(PoseStamped, 'sim_robot/ground_truth',
                                 lambda m: self.truth.append(np.array(pose_yaw(m.pose))), 10)
        node.create_subscription(JointState, 'joint_states',
                                 lambda m: self.joints.append((time.monotonic(), m)), 100)


@pytest.fixture(scope='module')
def robot(robot_nodes):
    client = robot_client(robot_nodes)
    yield client
    client.close()


def reconnect(client, robot_nodes):
    """
    Give the test's client a DDS participant of its own anew (the same object, fresh inside).

    After a node is killed -9 and started again, a participant that outlived it may keep
    writing into the shared-memory port of the dead one (Fast DDS 2.14: eProsima/Fast-DDS
    #5469, #5053): the restarted node then never got this client's goals (test_execution_
    faults, 1 run in 7: no answer within 60 s, and none in the cases after it).
    """
    client.close()
    client.__dict__.update(robot_client(robot_nodes).__dict__)


def robot_client(robot_nodes):
    """Make the client of the tests: action client, watch, execute and set_fault."""
    from .conftest import Client
    client = Client('execution_test_client')
    client.action = client.action_client(ExecuteBasePlacements, 'execute_base_placements')
    assert client.action.wait_for_server(timeout_sec=60), robot_nodes['execution'].output()
    client.watch = Watch(client.node)
    client.sim = robot_nodes['sim']
    client.execution = robot_nodes['execution']
    deadline = time.monotonic() + 30
    while not client.watch.truth:
        assert time.monotonic() < deadline, robot_nodes['sim'].output()
        time.sleep(0.05)

    def execute(goal, timeout=120.0, feedback=None):
        handle = client.wait(client.action.send_goal_async(goal, feedback_callback=feedback),
                             20, 'execute goal')
        assert handle.accepted
        started = time.monotonic()
        result = client.wait(handle.get_result_async(), timeout, 'execution result').result
        return result, time.monotonic() - started
    client.execute = execute

    def set_fault(name, value):
        service = client.node.create_client(SetParameters, '/sim_robot/set_parameters')
        assert service.wait_for_service(timeout_sec=10)
        if isinstance(value, bool):
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        else:
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                             double_value=float(value))
        request = SetParameters.Request(parameters=[Parameter(name=f'fault.{name}',
                                                              value=parameter_value)])
        answer = client.wait(service.call_async(request), 10, 'set_parameters').results[0]
        assert answer.successful, answer.reason
    client.set_fault = set_fault
    return client


@pytest.fixture(scope='module')
def washbasin_plan(planner, robot):
    service = robot.node.create_client(ComputeBasePlacements, 'compute_base_placements')
    assert service.wait_for_service(timeout_sec=60), planner.output()
    answer = robot.wait(service.call_async(ComputeBasePlacements.Request(seed=0)), 120,
                        'compute_base_placements')
    assert answer.error_code == 0, answer.error_msg
    assert len(answer.plan.placements) >= 2
    return answer.plan


def small_plan(plan, discs=12, lift_offset=0.0):
    """Keep the first placement of a plan with a few of its discs: quick to execute."""
    small = copy.deepcopy(plan)
    first = small.placements[0]
    first.disc_indices = list(first.disc_indices)[:discs]
    first.path_length = 0.0           # recomputed by the execution for the smaller patch
    # Offset up, or down from the top of the travel: the lift must move by the offset (the
    # lift-stall case stalls nothing when the clipped height is where the lift stands).
    target = first.lift_height + lift_offset
    first.lift_height = min(0.5, max(0.0, target if target <= 0.5
                                     else first.lift_height - lift_offset))
    small.placements = [first]
    return small


def commanded_to_rest(robot, after: float) -> bool:
    """Tell whether the last twist commanded after ``after`` (monotonic time) is zero."""
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        late = [m for t, m in robot.watch.twists if t >= after]
        if late:
            break
        time.sleep(0.02)
    last = ([m for t, m in robot.watch.twists if t >= after] or
            [m for _, m in robot.watch.twists[-1:]])
    return bool(last) and last[-1].twist.linear.x == 0.0 and last[-1].twist.angular.z == 0.0


def test_a_two_placement_plan_executes(robot, washbasin_plan):
    feedback = []
    result, _ = robot.execute(ExecuteBasePlacements.Goal(plan=washbasin_plan), timeout=240,
                              feedback=lambda f: feedback.append(f.feedback))
    assert result.error_code == Result.NONE, result.error_msg
    count = len(washbasin_plan.placements)
    assert len(result.placements) == count == len(result.path_coverage_per_placement)
    # Per placement, before re-partition: localisation noise (sigma 2 cm) can cost one
    # placement of the now 4-placement washbasin plan 11 % (seen once in four runs).
    assert all(0.85 <= c <= 1.0 for c in result.path_coverage_per_placement), \
        result.path_coverage_per_placement
    assert result.path_coverage >= 0.95, result.path_coverage
    covered = set(range(len(washbasin_plan.discs))) - \
        set(washbasin_plan.uncovered_disc_indices)
    cleaned = set(result.cleaned_disc_indices)
    assert cleaned | set(result.not_cleaned_disc_indices) == covered
    assert len(cleaned) >= 0.97 * len(covered)
    for placement in result.placements:
        reached = np.array(pose_yaw(placement.reached_pose))
        planned = np.array(pose_yaw(placement.planned_pose))
        assert np.hypot(*(reached - planned)[:2]) < 0.1
        assert placement.cleaning_time > 0 and placement.executed_path_length > 0
        # Never much slower than the planner's sweep: the execution also solves from the
        # planned pose's IK (test/core/test_replanned_sweep.py). Some reached poses make a
        # disc dear, and the sweep keeps it: 1 in 48 draws at sigma 2 cm / 2 deg took a
        # placement 1.25 x its planned time (bench/replanned_sweep.py --rng 3; ci33 saw
        # 50.5 s against 40.5 s). (It can be faster: a few centimetres off, the IK may find
        # a faster branch of the arm than the planner did.)
        assert placement.cleaning_time <= 1.35 * placement.planned_cleaning_time + 1.0
    # In all, within 10 %.
    assert sum(p.cleaning_time for p in result.placements) <= \
        1.1 * sum(p.planned_cleaning_time for p in result.placements) + 1.0
    stages = [f.stage for f in feedback]
    for stage in ('driving', 'relocalizing', 'replanning', 'cleaning'):
        assert stage in stages
    assert {f.placement_index for f in feedback} == set(range(count))
    assert max(f.path_coverage for f in feedback) > 0.9
    # The robot stands at the last placement (ground truth), within localisation error.
    last = np.array(pose_yaw(result.placements[-1].reached_pose))
    assert np.hypot(*(robot.watch.truth[-1] - last)[:2]) < 0.1
    assert commanded_to_rest(robot, 0.0)


def test_cancel_mid_cleaning_stops_base_and_arm(robot, washbasin_plan):
    feedback = []
    handle = robot.wait(robot.action.send_goal_async(
        ExecuteBasePlacements.Goal(plan=small_plan(washbasin_plan, discs=60)),
        feedback_callback=lambda f: feedback.append(f.feedback)), 20, 'goal')
    deadline = time.monotonic() + 120
    while not any(f.stage == 'cleaning' and f.stage_progress > 0.2 for f in feedback):
        assert time.monotonic() < deadline, robot.execution.output()
        time.sleep(0.002)
    asked = time.monotonic()
    robot.wait(handle.cancel_goal_async(), 5, 'cancel')
    result = robot.wait(handle.get_result_async(), 10, 'cancelled result').result
    answered = time.monotonic() - asked
    assert result.error_code == Result.CANCELLED
    assert answered < 1.0, f'the cancelled result took {answered:.2f} s'
    assert result.placements and 0 < result.path_coverage < 1
    # Every joint at rest within 0.2 s of the cancel, and stays at rest.
    time.sleep(0.5)
    moving = [t for t, m in robot.watch.joints if t > asked and
              max(abs(v) for v in m.velocity) > 0.01]
    assert not moving or max(moving) - asked < 0.2, f'joints moved {max(moving) - asked:.2f} s'
    assert commanded_to_rest(robot, asked)
