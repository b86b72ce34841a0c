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
from bpo_ros.nodes.conversions import arrays_to_polygon, pose_yaw
from geometry_msgs.msg import PoseStamped, TwistStamped
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionClient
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
"""
SIM_TIME = """
/**:
  ros__parameters:
    use_sim_time: true
execution_node:
  ros__parameters:
    # 0.2 s of wall time at real_time_factor 10: a loaded machine may keep a process
    # waiting that long (the defaults, 0.5 s, are for a real robot).
    joint_states_timeout_s: 2.0
    odometry_timeout_s: 2.0
    start_latency_s: 2.0
"""


@pytest.fixture(scope='module')
def robot_nodes(tmp_path_factory):
    folder = tmp_path_factory.mktemp('execution')
    (folder / 'sim.yaml').write_text(SIM)
    (folder / 'sim_time.yaml').write_text(SIM_TIME)
    sim = NodeProcess('bpo_ros.nodes.sim_robot', [CONFIG / 'sim_robot.yaml', folder / 'sim.yaml'],
                      folder / 'sim.log')
    execution = NodeProcess('bpo_ros.nodes.execution', [CONFIG / 'execution.yaml',
                                                        folder / 'sim_time.yaml'],
                            folder / 'execution.log')
    yield {'sim': sim, 'execution': execution, 'folder': folder}
    code = execution.stop()
    sim.stop()
    assert code == 0, execution.output()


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
    from .conftest import Client
    client = Client('execution_test_client')
    client.action = ActionClient(client.node, ExecuteBasePlacements, 'execute_base_placements')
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
    yield client
    client.close()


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
    first.lift_height = min(0.5, max(0.0, first.lift_height + lift_offset))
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


def test_an_empty_goal_with_nothing_latched_is_refused(robot):
    result, seconds = robot.execute(ExecuteBasePlacements.Goal(), timeout=10)
    assert result.error_code == Result.NO_PLAN and 'placement_plan' in result.error_msg
    assert seconds < 5


def test_a_plan_for_another_robot_is_refused_before_moving(robot, washbasin_plan):
    before = robot.watch.truth[-1].copy()
    other = copy.deepcopy(washbasin_plan)
    other.robot_hash = '0' * 64
    result, _ = robot.execute(ExecuteBasePlacements.Goal(plan=other), timeout=10)
    assert result.error_code == Result.ROBOT_MISMATCH and '0000' in result.error_msg
    assert not result.placements
    assert np.allclose(robot.watch.truth[-1], before, atol=1e-3)


def test_a_placement_in_a_keep_out_area_is_refused(robot, washbasin_plan):
    x, y, _ = pose_yaw(washbasin_plan.placements[1].pose)
    square = np.array([[x - 0.1, y - 0.1], [x + 0.1, y - 0.1], [x + 0.1, y + 0.1],
                       [x - 0.1, y + 0.1]])
    result, _ = robot.execute(ExecuteBasePlacements.Goal(
        plan=washbasin_plan, keep_out=[arrays_to_polygon(square)]), timeout=10)
    assert result.error_code == Result.PLACEMENT_IN_COLLISION
    assert 'placement 1' in result.error_msg and 'keep-out polygon 0' in result.error_msg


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
        # Never much slower than the planner's sweep: the execution also tries the planned
        # pose's IK seeds. (It can be faster: a few centimetres off, the IK may find a
        # faster branch of the arm than the planner did.)
        assert placement.cleaning_time <= 1.1 * placement.planned_cleaning_time + 1.0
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


@pytest.mark.parametrize('fault, code, lift_offset', [
    ('odometry_silent', Result.ODOMETRY_TIMEOUT, 0.0),
    ('joint_states_frozen', Result.JOINT_STATES_TIMEOUT, 0.0),
    ('localization_silent', Result.RELOCALIZATION_FAILED, 0.0),
    ('arm_stalled', Result.ARM_FAILED, 0.0),
    ('lift_stalled', Result.CONTROLLER_TIMEOUT, 0.1),
])
def test_a_fault_ends_the_execution_with_its_code(robot, washbasin_plan, fault, code,
                                                  lift_offset):
    plan = small_plan(washbasin_plan, lift_offset=lift_offset)
    lift = plan.placements[0].lift_height
    robot.set_fault(fault, True)
    try:
        started = time.monotonic()
        result, seconds = robot.execute(ExecuteBasePlacements.Goal(plan=plan), timeout=60)
    finally:
        robot.set_fault(fault, False)
    assert result.error_code == code, (result.error_code, result.error_msg)
    assert result.error_msg
    assert seconds < 30, f'{fault}: {seconds:.1f} s'
    assert commanded_to_rest(robot, started)
    del lift


def test_a_localisation_jump_is_refused(robot, washbasin_plan):
    feedback = []
    handle = robot.wait(robot.action.send_goal_async(
        ExecuteBasePlacements.Goal(plan=small_plan(washbasin_plan)),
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
    assert 'jumped' in result.error_msg


def test_the_simulator_killed_mid_cleaning_ends_in_bounded_time(robot, washbasin_plan):
    feedback = []
    handle = robot.wait(robot.action.send_goal_async(
        ExecuteBasePlacements.Goal(plan=small_plan(washbasin_plan, discs=60)),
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
