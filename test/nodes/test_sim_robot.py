"""sim_robot in its own process, driven over ROS the way an execution node drives a robot."""

import math
import threading
import time

from bpo_ros.core.robot import load_robot
from bpo_ros.core.simulation_config import parameter_file_text, SIM_ROBOT_PARAMETERS
from bpo_ros.core.simulation_config import STOWED_ARM_RAD
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pinocchio as pin
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Empty
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
import yaml

from .conftest import NodeProcess, ROOT

RATE = 5.0
BIAS = (0.03, -0.02, 0.01)
SIGMA_XY_M, SIGMA_YAW_RAD = 0.02, 0.035
#: Longer than the default 0.5 s: this client is no real-time process, and on a busy machine
#: a pause of 0.1 s wall (0.5 s simulated) between two of its commands would stop the base.
#: 5 s simulated (1 s wall), not 2: in ci45 a whole 2 s drive left the base at rest, as if
#: every command had reached the sim more than 0.4 s of wall time after its stamp.
TIMEOUT_S = 5.0
START = (1.0, -0.5, 0.3)
TEST_PARAMETERS = f"""
sim_robot:
  ros__parameters:
    real_time_factor: {RATE}
    initial_pose: [{START[0]}, {START[1]}, {START[2]}]
    cmd_vel_timeout_s: {TIMEOUT_S}
    localization:
      bias: [{BIAS[0]}, {BIAS[1]}, {BIAS[2]}]
      seed: 3
"""
#: Fixes (amcl_pose, latched) are read with a deep queue too: a fix a second of sim time
#: is one each 0.2 s of wall time at RATE x, and with a depth of 1 a client stalled that
#: long lost one (ci of 262344c: one fix received during a 2.4 s drive).
LATCHED = QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
ROBOT = load_robot()
#: Wall-time bound of every wait: generous, for a loaded 2-core machine.
DEADLINE_S = 30.0
#: The observer's queue per topic of sim_robot (8 s of wall time at RATE).
QUEUE = 2000


def planar(pose):
    """Return (x, y, yaw) of a geometry_msgs/Pose on the floor."""
    q = pose.orientation
    return pose.position.x, pose.position.y, 2.0 * math.atan2(q.z, q.w)


def seconds(stamp):
    return stamp.sec + 1e-9 * stamp.nanosec


def angle_difference(a_rad, b_rad):
    return math.atan2(math.sin(a_rad - b_rad), math.cos(a_rad - b_rad))


# -- without ROS -------------------------------------------------------------------------

def test_the_parameter_file_holds_every_default():
    tree = yaml.safe_load((ROOT / 'config' / 'sim_robot.yaml').read_text())
    flat = {}

    def walk(node, prefix=''):
        for key, value in node.items():
            if isinstance(value, dict):
                walk(value, f'{prefix}{key}.')
            else:
                flat[f'{prefix}{key}'] = value
    walk(tree['sim_robot']['ros__parameters'])
    assert flat == {spec.name: spec.default for spec in SIM_ROBOT_PARAMETERS}
    for spec in SIM_ROBOT_PARAMETERS:
        assert spec.low is None or spec.low <= spec.default <= spec.high, spec.name
        assert (not spec.read_only) == spec.name.startswith('fault.'), spec.name
    assert (ROOT / 'config' / 'sim_robot.yaml').read_text() == parameter_file_text()


def test_the_stowed_arm_is_collision_free_over_the_base():
    data = ROBOT.model.createData()
    geometry = pin.GeometryData(ROBOT.collision_model)
    low, high = ROBOT.lift_limits_m
    base_top_m = 0.37
    for lift_m in np.linspace(low, high, 6):
        q = ROBOT.configuration(np.array(STOWED_ARM_RAD), lift_m)
        assert not pin.computeCollisions(ROBOT.model, data, ROBOT.collision_model, geometry,
                                         q, False)
        for frame in ('upper_arm_link', 'forearm_link', 'wrist_1_link', 'wrist_2_link',
                      'wrist_3_link', 'flange', 'tool0'):
            x, y, z = ROBOT.frame_pose(q, frame)[:3, 3]
            assert abs(x) < 0.3 and abs(y) < 0.25 and z > base_top_m, (frame, x, y, z)


# -- over ROS ----------------------------------------------------------------------------

@pytest.fixture(scope='module')
def sim(tmp_path_factory):
    folder = tmp_path_factory.mktemp('sim_robot')
    (folder / 'test.yaml').write_text(TEST_PARAMETERS)
    node = NodeProcess('bpo_ros.nodes.sim_robot', [ROOT / 'config' / 'sim_robot.yaml',
                                                   folder / 'test.yaml'], folder / 'node.log')
    yield node
    assert node.stop() == 0, node.output()


class Observer:
    """A client of sim_robot: keeps what it publishes, commands it, waits with deadlines."""

    def __init__(self, client, sim):
        self.client, self.sim, self.node = client, sim, client.node
        self.lock = threading.Lock()
        self.clock_s = None
        self.wall_of_clock = []
        self.messages = {'odom': [], 'truth': [], 'joints': [], 'fixes': []}
        self.node.create_subscription(Clock, '/clock', self._on_clock, 10)
        # 50 Hz of sim time at RATE x is 250 messages a second per topic: a queue of 100
        # held 0.4 s of wall time, and a client stalled longer on a loaded machine lost
        # samples (in ci27, no odometry and ground truth of one step for 5.8 s of sim time).
        self.node.create_subscription(Odometry, 'diff_drive_controller/odom',
                                      lambda m: self._keep('odom', m), QUEUE)
        self.node.create_subscription(PoseStamped, 'sim_robot/ground_truth',
                                      lambda m: self._keep('truth', m), QUEUE)
        self.node.create_subscription(JointState, 'joint_states',
                                      lambda m: self._keep('joints', m), QUEUE)
        self.node.create_subscription(PoseWithCovarianceStamped, 'amcl_pose',
                                      lambda m: self._keep('fixes', m), LATCHED)
        self.cmd_vel = self.node.create_publisher(TwistStamped, 'diff_drive_controller/cmd_vel',
                                                  10)
        self.arm = self.node.create_publisher(JointTrajectory, 'arm_controller/joint_trajectory',
                                              10)
        self.lift = self.node.create_publisher(JointTrajectory,
                                               'lift_controller/joint_trajectory', 10)
        self.fix_service = self.node.create_client(Empty, 'request_nomotion_update')
        self.parameters = self.node.create_client(SetParameters, '/sim_robot/set_parameters')
        self.wait_for(lambda: self.clock_s is not None and self.messages['truth'] and
                      self.messages['joints'], 'clock, ground truth and joint states')
        assert self.fix_service.wait_for_service(timeout_sec=DEADLINE_S)
        assert self.parameters.wait_for_service(timeout_sec=DEADLINE_S)
        self.wait_for(lambda: self.cmd_vel.get_subscription_count() and
                      self.arm.get_subscription_count() and self.lift.get_subscription_count(),
                      'subscriptions to cmd_vel and the trajectories')

    def _on_clock(self, message):
        with self.lock:
            self.clock_s = seconds(message.clock)
            self.wall_of_clock.append((time.monotonic(), self.clock_s))
            del self.wall_of_clock[:-2000]

    def _keep(self, kind, message):
        with self.lock:
            self.messages[kind].append(message)
            del self.messages[kind][:-3000]

    def latest(self, kind):
        with self.lock:
            return self.messages[kind][-1] if self.messages[kind] else None

    def since(self, kind, t_s):
        """Messages of a kind stamped at or after simulated time t_s."""
        with self.lock:
            return [m for m in self.messages[kind] if seconds(m.header.stamp) >= t_s]

    def now(self):
        with self.lock:
            return self.clock_s

    def wait_for(self, condition, what, timeout_s=DEADLINE_S):
        deadline = time.monotonic() + timeout_s
        while True:
            value = condition()
            if value:
                return value
            assert time.monotonic() < deadline, \
                f'not within {timeout_s} s: {what}\n{self.sim.output()[-3000:]}'
            time.sleep(0.005)

    def wait_sim(self, duration_s):
        """Wait for simulated time to pass (a deadline in wall time)."""
        end_s = self.now() + duration_s
        self.wait_for(lambda: self.now() >= end_s, f'{duration_s} s of simulated time',
                      DEADLINE_S + duration_s / RATE)

    def drive(self, v_mps, w_radps, duration_s, stamp_offset_s=0.0, zero_stamp=False):
        """
        Publish TwistStamped at 20 Hz of simulated time, stamped with the sim's clock.

        :return: the stamp of the last command [s].
        """
        end_s = self.now() + duration_s
        while self.now() < end_s:
            command = TwistStamped()
            command.header.frame_id = ROBOT.base_link
            if not zero_stamp:
                stamp_ns = int(round((self.now() + stamp_offset_s) * 1e9))
                command.header.stamp.sec = stamp_ns // 1_000_000_000
                command.header.stamp.nanosec = stamp_ns % 1_000_000_000
            command.twist.linear.x, command.twist.angular.z = v_mps, w_radps
            self.cmd_vel.publish(command)
            next_s = self.now() + 0.05
            self.wait_for(lambda: self.now() >= next_s, 'the next command period')
        return seconds(command.header.stamp)

    def wait_at_rest(self):
        """Wait until ground truth stops changing (cmd_vel timed out and the base braked)."""
        def resting():
            truth = self.since('truth', self.now() - 0.3)
            poses = np.array([planar(m.pose) for m in truth])
            return len(poses) > 5 and np.ptp(poses, axis=0).max() < 1e-12
        self.wait_for(resting, 'the base at rest', DEADLINE_S)

    def set_parameter(self, name, value):
        if isinstance(value, bool):
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        else:
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                             double_value=float(value))
        request = SetParameters.Request(parameters=[Parameter(name=name, value=parameter_value)])
        return self.client.wait(self.parameters.call_async(request), DEADLINE_S,
                                'set_parameters').results[0]

    def wait_joints_at_rest(self):
        def resting():
            recent = self.since('joints', self.now() - 0.2)
            return len(recent) > 3 and all(not any(m.velocity) for m in recent)
        self.wait_for(resting, 'the joints at rest')

    def joint_positions(self):
        state = self.latest('joints')
        return dict(zip(state.name, state.position))


@pytest.fixture(scope='module')
def observer(sim):
    from .conftest import Client
    client = Client('sim_robot_observer')
    yield Observer(client, sim)
    client.close()


def stamped_pair(observer, t_s, until_s=math.inf):
    """Ground truth and odometry published in the same step, stamped in [t_s, until_s]."""
    def find():
        odometry = {seconds(m.header.stamp): m for m in observer.since('odom', t_s)}
        for truth in observer.since('truth', t_s):
            if seconds(truth.header.stamp) in odometry:
                return truth, odometry[seconds(truth.header.stamp)]
        return None
    truth, odometry = observer.wait_for(find, f'ground truth and odometry stamped after {t_s}')
    assert seconds(truth.header.stamp) <= until_s, \
        f'no ground truth and odometry of one step stamped in [{t_s}, {until_s}] s received'
    return truth, odometry


@pytest.mark.ros
def test_clock_runs_at_the_real_time_factor(observer):
    observer.wait_for(lambda: len(observer.wall_of_clock) > 200, 'clock messages')
    start_wall, start_s = observer.wall_of_clock[-1]
    time.sleep(2.0)              # a measurement interval, not a synchronisation
    end_wall, end_s = observer.wall_of_clock[-1]
    # Never faster; slower only as far as a loaded machine may hold it back.
    assert 0.5 * RATE <= (end_s - start_s) / (end_wall - start_wall) <= 1.05 * RATE
    odometry = observer.latest('odom')
    assert odometry.header.frame_id == 'odom' and odometry.child_frame_id == ROBOT.base_link
    assert observer.latest('truth').header.frame_id == 'map'
    # 50 Hz of simulated time.
    stamps = sorted({seconds(m.header.stamp) for m in observer.since('odom', end_s - 1.0)})
    assert np.diff(stamps) == pytest.approx(0.02, abs=1e-6)


@pytest.mark.ros
def test_twist_commands_move_ground_truth_and_odometry_as_integrated(observer):
    observer.wait_at_rest()
    truth_0, odometry_0 = stamped_pair(observer, observer.now())
    t0_s = seconds(truth_0.header.stamp)
    x0, y0, yaw0 = planar(truth_0.pose)
    ox0, oy0, oyaw0 = planar(odometry_0.pose.pose)
    # The last command holds until its stamp is TIMEOUT_S old; then the base brakes.
    brake_s = observer.drive(0.2, 0.0, 2.0) + TIMEOUT_S
    observer.wait_at_rest()
    # In the last second before: at the commanded speed exactly, along the heading;
    # odometry reads 1 % more (its linear scale error).
    truth_a, odometry_a = stamped_pair(observer, brake_s - 1.2, brake_s - 0.7)
    truth_b, odometry_b = stamped_pair(observer, brake_s - 0.2, brake_s - 0.05)
    elapsed_s = seconds(truth_b.header.stamp) - seconds(truth_a.header.stamp)
    (xa, ya, _), (xb, yb, yaw_b) = planar(truth_a.pose), planar(truth_b.pose)
    assert math.hypot(xb - xa, yb - ya) == pytest.approx(0.2 * elapsed_s, abs=1e-6), \
        observer.sim.output()[-3000:]
    assert yaw_b == pytest.approx(yaw0, abs=1e-9)
    assert math.atan2(yb - ya, xb - xa) == pytest.approx(yaw0, abs=1e-6)
    odometry_moved = math.dist(planar(odometry_b.pose.pose)[:2],
                               planar(odometry_a.pose.pose)[:2])
    assert odometry_moved == pytest.approx(1.01 * 0.2 * elapsed_s, abs=1e-6)
    assert odometry_b.twist.twist.linear.x == pytest.approx(0.202)
    # Then braking at 1 m/s^2: at rest 0.2 s later, 0.02 m further on.
    truth_c, _ = stamped_pair(observer, brake_s + 0.25)
    xc, yc, _ = planar(truth_c.pose)
    assert (xc, yc) == planar(observer.latest('truth').pose)[:2]
    braking_m = math.hypot(xc - xb, yc - yb) - 0.2 * (brake_s - seconds(truth_b.header.stamp))
    assert braking_m == pytest.approx(0.2 ** 2 / (2 * 1.0), abs=0.004)
    # Odometry starts at the origin of odom, facing along its x axis.
    ox1, oy1, _ = planar(observer.latest('odom').pose.pose)
    assert math.atan2(oy1 - oy0, ox1 - ox0) == pytest.approx(oyaw0, abs=1e-6)
    assert math.hypot(ox1 - ox0, oy1 - oy0) == pytest.approx(1.01 * math.hypot(xc - x0, yc - y0))
    # Fixes arrive while the base moves, a period apart.
    fixes = [seconds(m.header.stamp) for m in observer.since('fixes', t0_s)]
    assert len(fixes) >= 2 and np.all(np.diff(fixes) >= 1.0 - 1e-6)

    # A turn on the spot: at the commanded rate; odometry turns 2 % more (the rate is low
    # enough for the whole turn, held TIMEOUT_S after the last command, to stay below pi).
    truth_0, odometry_0 = stamped_pair(observer, observer.now())
    brake_s = observer.drive(0.0, 0.25, 1.5) + TIMEOUT_S
    observer.wait_at_rest()
    truth_a, _ = stamped_pair(observer, brake_s - 1.2, brake_s - 0.7)
    truth_b, _ = stamped_pair(observer, brake_s - 0.2, brake_s - 0.05)
    turning_s = seconds(truth_b.header.stamp) - seconds(truth_a.header.stamp)
    assert angle_difference(planar(truth_b.pose)[2], planar(truth_a.pose)[2]) == \
        pytest.approx(0.25 * turning_s, abs=1e-9)
    truth_1, odometry_1 = stamped_pair(observer, observer.now())
    turned = angle_difference(planar(truth_1.pose)[2], planar(truth_0.pose)[2])
    odometry_turned = angle_difference(planar(odometry_1.pose.pose)[2],
                                       planar(odometry_0.pose.pose)[2])
    assert turned > 1.0 and odometry_turned == pytest.approx(1.02 * turned, abs=1e-6)
    assert planar(truth_1.pose)[:2] == pytest.approx(planar(truth_0.pose)[:2], abs=1e-9)


@pytest.mark.ros
def test_stale_commands_are_dropped_and_zero_stamps_mean_now(observer):
    observer.wait_at_rest()
    before = planar(observer.latest('truth').pose)
    observer.drive(0.3, 0.3, 1.0, stamp_offset_s=-(TIMEOUT_S + 0.3))
    observer.wait_sim(0.3)
    assert planar(observer.latest('truth').pose) == pytest.approx(before, abs=1e-12)
    assert 'dropped' in observer.sim.output()
    observer.drive(-0.1, 0.0, 0.5, zero_stamp=True)
    observer.wait_at_rest()
    after = planar(observer.latest('truth').pose)
    assert math.dist(after[:2], before[:2]) > 0.05
    assert 'zero stamp' in observer.sim.output()


def arm_trajectory(names, points, stamp_s=0.0):
    """Build a JointTrajectory of (time_from_start [s], positions, velocities or None)."""
    message = JointTrajectory(joint_names=list(names))
    stamp_ns = int(round(stamp_s * 1e9))
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    for t_s, positions, velocities in points:
        point = JointTrajectoryPoint(positions=[float(p) for p in positions])
        if velocities is not None:
            point.velocities = [float(v) for v in velocities]
        point.time_from_start.sec = int(t_s)
        point.time_from_start.nanosec = int(round((t_s - int(t_s)) * 1e9))
        message.points.append(point)
    return message


@pytest.mark.ros
def test_arm_and_lift_trajectories_are_followed_and_joint_states_name_every_joint(observer):
    state = observer.latest('joints')
    every = set(ROBOT.arm_joints) | {ROBOT.lift_joint}
    assert set(state.name) == every and len(state.name) == len(every)
    assert list(state.name) != list(ROBOT.arm_joints) + [ROBOT.lift_joint]
    assert len(state.velocity) == len(state.name)
    start = observer.joint_positions()
    goal = np.array(STOWED_ARM_RAD) + [0.4, 0.3, -0.2, 0.1, -0.3, 0.5]
    middle = 0.5 * (np.array([start[j] for j in ROBOT.arm_joints]) + goal)
    order = list(reversed(ROBOT.arm_joints))         # any order, mapped by name
    index = [ROBOT.arm_joints.index(j) for j in order]
    observer.arm.publish(arm_trajectory(order, [
        (1.0, middle[index], 0.3 * np.ones(6)), (2.0, goal[index], np.zeros(6))]))
    sent_s = observer.now()
    # Positions only: linear, 0.1 m/s, the lift's velocity limit.
    lift_0 = start[ROBOT.lift_joint]
    observer.lift.publish(arm_trajectory([ROBOT.lift_joint], [(2.0, [lift_0 + 0.2], None)]))

    def arrived():
        positions = observer.joint_positions()
        return np.allclose([positions[j] for j in ROBOT.arm_joints], goal, atol=1e-6) and \
            abs(positions[ROBOT.lift_joint] - lift_0 - 0.2) < 1e-9
    observer.wait_for(arrived, 'the arm and the lift at their goals')
    # The lift on its straight line: every sample on the way points back to one start, and
    # it arrives 2 s after it.
    lift = [(seconds(m.header.stamp), dict(zip(m.name, m.position))[ROBOT.lift_joint])
            for m in observer.since('joints', sent_s)]
    starts = [t_s - (p - lift_0) / 0.1 for t_s, p in lift if 1e-9 < p - lift_0 < 0.2 - 1e-9]
    arrival = min(t_s for t_s, p in lift if abs(p - lift_0 - 0.2) < 1e-9)
    assert len(starts) > 50 and np.ptp(starts) < 1e-6
    assert 2.0 - 1e-6 <= arrival - starts[0] <= 2.0 + 0.02      # seen at the next publication
    assert 'arm_controller: trajectory of 2 points' in observer.sim.output()


@pytest.mark.ros
def test_bad_trajectories_change_nothing_and_are_reported(observer):
    observer.wait_joints_at_rest()
    before = observer.joint_positions()
    here = np.array([before[j] for j in ROBOT.arm_joints])
    moving_at_end = arm_trajectory(ROBOT.arm_joints, [(1.0, here + 0.3, 0.1 * np.ones(6))])
    unknown = arm_trajectory(list(ROBOT.arm_joints) + ['gripper_joint'],
                             [(1.0, list(here + 0.3) + [0.0], None)])
    missing = arm_trajectory(ROBOT.arm_joints[:5], [(1.0, here[:5] + 0.3, None)])
    ended = arm_trajectory(ROBOT.arm_joints, [(0.5, here + 0.3, None)],
                           stamp_s=observer.now() - 2.0)
    for message in (moving_at_end, unknown, missing, ended):
        observer.arm.publish(message)
    observer.wait_for(lambda: observer.sim.output().count('trajectory rejected') >= 4,
                      'four rejections in the log')
    observer.wait_sim(1.5)
    after = observer.joint_positions()
    assert after == before
    log = observer.sim.output()
    for reason in ('the last point has velocities', "unknown joints ['gripper_joint']",
                   "missing from the trajectory: ['wrist_3_joint']", 'before now'):
        assert reason in log


@pytest.mark.ros
def test_a_requested_fix_comes_after_the_request_with_the_configured_errors(observer):
    observer.wait_at_rest()
    errors, previous_s = [], 0.0
    for _ in range(12):
        requested_s = observer.now()
        observer.client.wait(observer.fix_service.call_async(Empty.Request()), DEADLINE_S,
                             'request_nomotion_update')
        # After the request and after the previous fix (whose stamp may be ahead of the
        # clock seen here: callbacks of different topics come in any order).
        after_s = max(requested_s, previous_s) + 1e-6
        fix = observer.wait_for(lambda: next(iter(observer.since('fixes', after_s)), None),
                                'a fix stamped after the request')
        stamp_s = previous_s = seconds(fix.header.stamp)
        assert stamp_s >= requested_s + 0.1 - 1e-6
        assert fix.header.frame_id == 'map'
        covariance = np.array(fix.pose.covariance).reshape(6, 6)
        assert np.diag(covariance)[[0, 1, 5]] == pytest.approx(
            [SIGMA_XY_M ** 2, SIGMA_XY_M ** 2, SIGMA_YAW_RAD ** 2])
        truth = observer.latest('truth')          # at rest: the same all along
        (x, y, yaw), (tx, ty, tyaw) = planar(fix.pose.pose), planar(truth.pose)
        errors.append((x - tx, y - ty, angle_difference(yaw, tyaw)))
    errors = np.array(errors) - BIAS
    # Each error is the bias plus noise: within 4 sigma; their mean within 4 sigma / sqrt(n).
    assert np.all(np.abs(errors[:, :2]) < 4 * SIGMA_XY_M)
    assert np.all(np.abs(errors[:, 2]) < 4 * SIGMA_YAW_RAD)
    sigmas = np.array([SIGMA_XY_M, SIGMA_XY_M, SIGMA_YAW_RAD])
    assert np.all(np.abs(errors.mean(axis=0)) < 4 * sigmas / math.sqrt(len(errors)))
    assert errors[:, :2].std() > 0.3 * SIGMA_XY_M        # noisy, not a constant offset


@pytest.mark.ros
def test_faults_silence_joint_states_and_stall_the_arm(observer):
    assert observer.set_parameter('fault.joint_states_frozen', True).successful
    try:
        observer.wait_sim(0.2)
        frozen_s = observer.now()
        observer.wait_sim(1.0)
        assert observer.since('joints', frozen_s) == []
    finally:
        assert observer.set_parameter('fault.joint_states_frozen', False).successful
    observer.wait_for(lambda: observer.since('joints', observer.now() - 0.1),
                      'joint states again')

    assert observer.set_parameter('fault.arm_stalled', True).successful
    try:
        observer.wait_joints_at_rest()
        before = observer.joint_positions()
        here = np.array([before[j] for j in ROBOT.arm_joints])
        observer.arm.publish(arm_trajectory(ROBOT.arm_joints, [(0.5, here - 0.2, None)]))
        observer.wait_sim(1.5)
        assert observer.joint_positions() == before
    finally:
        assert observer.set_parameter('fault.arm_stalled', False).successful
    observer.wait_for(lambda: np.allclose([observer.joint_positions()[j]
                                           for j in ROBOT.arm_joints], here - 0.2, atol=1e-6),
                      'the arm moving on once released')

    refused = observer.set_parameter('real_time_factor', 2.0)
    assert not refused.successful and 'read-only' in refused.reason


@pytest.mark.ros
def test_faults_silence_odometry_and_localisation_and_make_fixes_jump(observer):
    observer.wait_at_rest()
    assert observer.set_parameter('fault.odometry_silent', True).successful
    assert observer.set_parameter('fault.localization_silent', True).successful
    try:
        observer.wait_sim(0.2)
        silent_s = observer.now()
        observer.client.wait(observer.fix_service.call_async(Empty.Request()), DEADLINE_S,
                             'request_nomotion_update')
        observer.wait_sim(1.0)
        assert observer.since('odom', silent_s) == []
        assert observer.since('fixes', silent_s) == []
        assert observer.since('truth', silent_s)           # the rest goes on
    finally:
        assert observer.set_parameter('fault.odometry_silent', False).successful
        assert observer.set_parameter('fault.localization_silent', False).successful
    observer.wait_for(lambda: observer.since('odom', observer.now() - 0.1), 'odometry again')

    assert observer.set_parameter('fault.localization_jump_m', 0.5).successful
    try:
        requested_s = observer.now()
        observer.client.wait(observer.fix_service.call_async(Empty.Request()), DEADLINE_S,
                             'request_nomotion_update')
        fix = observer.wait_for(
            lambda: next(iter(observer.since('fixes', requested_s + 1e-6)), None),
            'a fix after the jump')
    finally:
        assert observer.set_parameter('fault.localization_jump_m', 0.0).successful
    x, y, _ = planar(fix.pose.pose)
    tx, ty, _ = planar(observer.latest('truth').pose)
    assert x - tx == pytest.approx(0.5 + BIAS[0], abs=4 * SIGMA_XY_M)
    assert y - ty == pytest.approx(BIAS[1], abs=4 * SIGMA_XY_M)
