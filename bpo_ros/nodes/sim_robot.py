"""
sim_robot: a simulated mobile manipulator on the topics of a real one.

It speaks what a robot with ros2_control (diff_drive_controller, two
joint_trajectory_controllers, joint_state_broadcaster) and Nav2's AMCL speaks, so a client
cannot tell it from hardware (names relative to the node's namespace):

- subscribes ``diff_drive_controller/cmd_vel`` (geometry_msgs/TwistStamped): a command
  older than ``cmd_vel_timeout_s`` is dropped and the base brakes; a zero stamp means now
- publishes ``diff_drive_controller/odom`` (nav_msgs/Odometry, ``odom`` to the robot's
  base link), drifting by the configured scale errors
- subscribes ``arm_controller/joint_trajectory`` and ``lift_controller/joint_trajectory``
  (trajectory_msgs/JointTrajectory), accepted or refused (with a warning naming the
  reason) by joint_trajectory_controller's rules
- publishes ``joint_states`` (sensor_msgs/JointState): every arm and lift joint, sorted by
  name (not the robot's order: clients must map by name)
- publishes ``amcl_pose`` (geometry_msgs/PoseWithCovarianceStamped, reliable,
  transient-local): a fix ``localization.update_delay_s`` after each call of the service
  ``request_nomotion_update`` (std_srvs/Empty), and every ``localization.period_s`` while
  the base moves; truth + bias + noise
- publishes ``sim_robot/ground_truth`` (geometry_msgs/PoseStamped): the true base pose in
  the planning frame, for tests and outside observers
- publishes ``/clock`` (rosgraph_msgs/Clock) every step: simulated time runs at
  ``real_time_factor`` times wall time, from 1 s (a zero stamp means "now" to
  controllers). Other nodes run with ``use_sim_time:=true``; this one stamps everything
  with its own simulated time.

Faults are injected at run time with ``ros2 param set /sim_robot fault.<name> ...``.
The physics is :mod:`bpo_ros.core.simulation` and the parameters are declared in
:mod:`bpo_ros.core.simulation_config`; this node only steps the physics in a thread paced
by wall time and converts messages.
"""

import math
import threading
import time

from bpo_ros.cli.ros_domain import use_fastdds_profile
from bpo_ros.core.errors import ConfigurationError, RobotDescriptionError
from bpo_ros.core.robot import load_robot, robot_description_path
from bpo_ros.core.simulation import BaseLimits, DiffDriveSim, JointTrajectoryFollower
from bpo_ros.core.simulation import LocalisationModel
from bpo_ros.core.simulation_config import ARRAY_LENGTHS, parameter_file_text
from bpo_ros.core.simulation_config import SIM_ROBOT_PARAMETERS, STOWED_ARM_RAD
from bpo_ros.nodes.conversions import stamp_seconds
from bpo_ros.nodes.parameters import declare_table, refusing_on_error
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Empty
from trajectory_msgs.msg import JointTrajectory

__all__ = ['main', 'parameter_file_text', 'SIM_ROBOT_PARAMETERS', 'SimRobotNode', 'STOWED_ARM_RAD']

#: Simulated time at start [s]: not 0, which controllers read as "now".
START_TIME_S = 1.0
#: Stepping further behind wall time than this [s] is given up, not caught up in a burst.
MAX_LAG_S = 0.1
#: Wall time over which the real-time factor achieved is checked (and a shortfall logged) [s].
LAG_WINDOW_S = 10.0
#: Twist below which the base counts as at rest (no periodic localisation fixes).
AT_REST = 1e-6


STALL_FAULTS = {'arm_controller': 'fault.arm_stalled', 'lift_controller': 'fault.lift_stalled'}


def _stamp(t_s: float) -> TimeMsg:
    nanoseconds = int(round(t_s * 1e9))
    return TimeMsg(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def _set_planar_pose(pose_msg, x: float, y: float, yaw: float) -> None:
    pose_msg.position.x, pose_msg.position.y, pose_msg.position.z = x, y, 0.0
    pose_msg.orientation.x = pose_msg.orientation.y = 0.0
    pose_msg.orientation.z, pose_msg.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)


class SimRobotNode(Node):
    """The ROS face of :mod:`bpo_ros.core.simulation`."""

    def __init__(self, **kwargs):
        super().__init__('sim_robot', **kwargs)
        values = self._declare_parameters()
        self._values = values
        self._robot = load_robot(robot_description_path(values['robot_description']))
        self._lock = threading.Lock()
        self._time_s = START_TIME_S
        self._base = DiffDriveSim(values['initial_pose'], BaseLimits(
            **{name[len('base.'):]: values[name] for name in values if name.startswith('base.')}),
            values['odometry.linear_scale_error'], values['odometry.angular_scale_error'])
        self._controllers = self._make_controllers(values)
        self._localisation = LocalisationModel(
            values['localization.sigma_xy_m'], values['localization.sigma_yaw_rad'],
            values['localization.bias'], values['localization.seed'])
        self._faults = {name: values[name] for name in values if name.startswith('fault.')}
        self._apply_faults()
        self._command = None           # (v [m/s], w [rad/s], stamp [s])
        self._fix_requests = []        # simulated times at which fixes are due
        self._next_periodic_fix_s = self._time_s
        self._next_publish_s = self._time_s
        self._next_clock_s = self._time_s
        self._warned = set()
        self._joint_names = sorted(name for controller in self._controllers.values()
                                   for name in controller.joint_names)

        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self._clock_publisher = self.create_publisher(Clock, '/clock', 1)
        self._odom_publisher = self.create_publisher(Odometry, 'diff_drive_controller/odom',
                                                     10)
        self._joint_state_publisher = self.create_publisher(JointState, 'joint_states', 10)
        self._fix_publisher = self.create_publisher(PoseWithCovarianceStamped, 'amcl_pose',
                                                    latched)
        self._truth_publisher = self.create_publisher(PoseStamped, 'sim_robot/ground_truth',
                                                      10)
        self.create_subscription(TwistStamped, 'diff_drive_controller/cmd_vel',
                                 self._on_cmd_vel, 10)
        for name in self._controllers:
            self.create_subscription(
                JointTrajectory, f'{name}/joint_trajectory',
                lambda message, name=name: self._on_trajectory(name, message), 10)
        self.create_service(Empty, 'request_nomotion_update', self._on_fix_request)
        self.add_on_set_parameters_callback(
            refusing_on_error(self._on_set_parameters, self.get_logger()))

        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='sim_robot_physics',
                                        daemon=True)
        self.get_logger().info(
            f'robot {self._robot.name} at {values["initial_pose"]} in '
            f'{values["planning_frame"]}, real-time factor {values["real_time_factor"]}, '
            f'controllers {sorted(self._controllers)}')

    # -- parameters ------------------------------------------------------------------------

    def _declare_parameters(self) -> dict:
        values = declare_table(self, SIM_ROBOT_PARAMETERS)
        for name, length in ARRAY_LENGTHS.items():
            if len(values[name]) != length:
                raise ConfigurationError(f'parameter {name} = {values[name]}; expected '
                                         f'{length} numbers')
        if values['publish_period_s'] < values['step_period_s']:
            raise ConfigurationError(
                f'parameter publish_period_s = {values["publish_period_s"]} is shorter than '
                f'step_period_s = {values["step_period_s"]}')
        return values

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        # The descriptors enforce types, ranges and read-only flags; the table's check runs
        # as well, as in the other nodes, so that a switch declared without a range is
        # still checked (rclpy passes NaN and infinities of a double without one).
        proposed = {}
        try:
            for parameter in parameters:
                if parameter.name in self._faults:
                    proposed[parameter.name] = SIM_ROBOT_PARAMETERS.check(parameter.name,
                                                                          parameter.value)
        except ConfigurationError as error:
            return SetParametersResult(successful=False, reason=str(error))
        with self._lock:
            self._faults.update(proposed)
            self._apply_faults()
        changed = ', '.join(f'{p.name} = {p.value}' for p in parameters)
        self.get_logger().info(f'set {changed}')
        return SetParametersResult(successful=True)

    def _apply_faults(self) -> None:
        self._localisation.jump_m = float(self._faults['fault.localization_jump_m'])
        for name, controller in self._controllers.items():
            controller.stalled = bool(self._faults[STALL_FAULTS[name]])

    def _make_controllers(self, values: dict) -> dict:
        robot = self._robot
        arm = list(values['initial_arm_positions'])
        if len(arm) != len(robot.arm_joints):
            raise ConfigurationError(
                f'parameter initial_arm_positions has {len(arm)} values; the robot has '
                f'{len(robot.arm_joints)} arm joints {list(robot.arm_joints)}')
        controllers = {'arm_controller': JointTrajectoryFollower(
            robot.arm_joints, robot.arm_joint_limits[:, 0], robot.arm_joint_limits[:, 1],
            robot.arm_joint_velocity_limits, arm)}
        if robot.lift_joint is not None:
            lift_velocity = robot.model.velocityLimit[
                robot.model.idx_vs[robot.model.getJointId(robot.lift_joint)]]
            controllers['lift_controller'] = JointTrajectoryFollower(
                [robot.lift_joint], [robot.lift_limits_m[0]], [robot.lift_limits_m[1]],
                [lift_velocity], [values['initial_lift_m']])
        return controllers

    # -- inputs ----------------------------------------------------------------------------

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warn(text)

    def _on_cmd_vel(self, message: TwistStamped) -> None:
        v, w = message.twist.linear.x, message.twist.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self._warn_once('nan', 'cmd_vel with a non-finite value: ignored')
            return
        stamp_s = stamp_seconds(message.header.stamp)
        timeout_s = self._values['cmd_vel_timeout_s']
        with self._lock:
            now_s = self._time_s
            stale = stamp_s != 0.0 and now_s - stamp_s > timeout_s
            if not stale:
                self._command = (v, w, stamp_s if stamp_s != 0.0 else now_s)
        if stamp_s == 0.0:
            self._warn_once('zero_stamp', 'cmd_vel with a zero stamp: taken as now')
        elif stale:
            self.get_logger().warn(
                f'cmd_vel stamped {stamp_s:.3f} s is older than {timeout_s} s (now '
                f'{now_s:.3f} s): dropped', throttle_duration_sec=2.0)

    def _on_trajectory(self, controller_name: str, message: JointTrajectory) -> None:
        points = message.points
        joints = len(message.joint_names)
        with_velocities = [len(p.velocities) > 0 for p in points]
        if any(with_velocities) and not all(with_velocities):
            accepted, reason = False, 'velocities are given for some points and not others'
        elif any(len(p.positions) != joints or len(p.velocities) not in (0, joints)
                 for p in points):
            accepted, reason = False, (f'every point needs {joints} positions and 0 or '
                                       f'{joints} velocities')
        else:
            times = [p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in points]
            positions = np.array([p.positions for p in points], dtype=float).reshape(
                len(points), joints)
            velocities = np.array([p.velocities for p in points], dtype=float).reshape(
                len(points), joints) if points and all(with_velocities) else None
            stamp_s = stamp_seconds(message.header.stamp)
            with self._lock:
                accepted, reason = self._controllers[controller_name].accept(
                    message.joint_names, times, positions, velocities, now_s=self._time_s,
                    start_s=stamp_s if stamp_s > 0.0 else None)
        if accepted:
            self.get_logger().info(
                f'{controller_name}: trajectory of {len(points)} points over '
                f'{times[-1]:.2f} s accepted')
        else:
            self.get_logger().warn(f'{controller_name}: trajectory rejected: {reason}')

    def _on_fix_request(self, request, response):
        with self._lock:
            self._fix_requests.append(self._time_s + self._values['localization.update_delay_s'])
        return response

    # -- stepping --------------------------------------------------------------------------

    def start(self) -> None:
        """Start the physics thread."""
        self._thread.start()

    def stop(self) -> None:
        """Stop the physics thread and wait for it."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        step_s = self._values['step_period_s']
        rate = self._values['real_time_factor']
        wall_per_step_s = step_s / rate
        reference_wall_s, steps = time.monotonic(), 0
        window_wall_s, window_sim_s = reference_wall_s, self._time_s
        while not self._stop.is_set():
            now_wall_s = time.monotonic()
            delay_s = reference_wall_s + steps * wall_per_step_s - now_wall_s
            if delay_s > 0.0:
                if self._stop.wait(delay_s):
                    break
            elif delay_s < -MAX_LAG_S:
                reference_wall_s, steps = now_wall_s, 0
            if now_wall_s - window_wall_s >= LAG_WINDOW_S:
                achieved = (self._time_s - window_sim_s) / (now_wall_s - window_wall_s)
                if achieved < 0.9 * rate:
                    self.get_logger().warn(
                        f'the simulation ran at {achieved:.1f} x real time over the last '
                        f'{LAG_WINDOW_S:.0f} s, not at real_time_factor {rate}: the machine is '
                        'too busy or the factor too high')
                window_wall_s, window_sim_s = now_wall_s, self._time_s
            outputs = self._step(step_s)
            steps += 1
            try:
                self._publish(outputs)
            except Exception:     # rclpy raises several types once its context is gone
                if self._stop.is_set() or not rclpy.ok(context=self.context):
                    break
                raise

    def _step(self, dt_s: float) -> dict:
        """Advance the physics by one step; return what is to be published (under the lock)."""
        with self._lock:
            now_s = self._time_s + dt_s
            self._time_s = now_s
            v, w = 0.0, 0.0
            if self._command is not None and \
                    now_s - self._command[2] <= self._values['cmd_vel_timeout_s']:
                v, w = self._command[:2]
            self._base.step(v, w, dt_s)
            for controller in self._controllers.values():
                controller.step(now_s)
            outputs = {'time_s': now_s}
            if now_s >= self._next_clock_s - 1e-9:
                self._next_clock_s += self._values['clock_period_s']
                outputs['clock'] = True
            if now_s >= self._next_publish_s - 1e-9:
                self._next_publish_s += self._values['publish_period_s']
                outputs['truth'] = self._base.pose
                if not self._faults['fault.odometry_silent']:
                    outputs['odometry'] = (self._base.odometry_pose, self._base.odometry_twist)
                if not self._faults['fault.joint_states_frozen']:
                    positions, velocities = {}, {}
                    for controller in self._controllers.values():
                        positions.update(zip(controller.joint_names, controller.positions))
                        velocities.update(zip(controller.joint_names, controller.velocities))
                    outputs['joints'] = ([float(positions[n]) for n in self._joint_names],
                                         [float(velocities[n]) for n in self._joint_names])
            fix_due = any(t <= now_s + 1e-9 for t in self._fix_requests)
            self._fix_requests = [t for t in self._fix_requests if t > now_s + 1e-9]
            moving = max(abs(c) for c in self._base.twist) > AT_REST
            if moving and now_s >= self._next_periodic_fix_s - 1e-9:
                fix_due = True
            if fix_due:
                self._next_periodic_fix_s = now_s + self._values['localization.period_s']
                if not self._faults['fault.localization_silent']:
                    outputs['fix'] = self._localisation.fix(self._base.pose)
            return outputs

    def _publish(self, outputs: dict) -> None:
        stamp = _stamp(outputs['time_s'])
        if 'clock' in outputs:
            self._clock_publisher.publish(Clock(clock=stamp))
        frame = self._values['planning_frame']
        if 'truth' in outputs:
            truth = PoseStamped()
            truth.header.stamp, truth.header.frame_id = stamp, frame
            _set_planar_pose(truth.pose, *outputs['truth'])
            self._truth_publisher.publish(truth)
        if 'odometry' in outputs:
            (x, y, yaw), (v, w) = outputs['odometry']
            odometry = Odometry()
            odometry.header.stamp, odometry.header.frame_id = stamp, 'odom'
            odometry.child_frame_id = self._robot.base_link
            _set_planar_pose(odometry.pose.pose, x, y, yaw)
            odometry.twist.twist.linear.x, odometry.twist.twist.angular.z = v, w
            self._odom_publisher.publish(odometry)
        if 'joints' in outputs:
            positions, velocities = outputs['joints']
            state = JointState(name=self._joint_names, position=positions,
                               velocity=velocities)
            state.header.stamp = stamp
            self._joint_state_publisher.publish(state)
        if 'fix' in outputs:
            fix = outputs['fix']
            message = PoseWithCovarianceStamped()
            message.header.stamp, message.header.frame_id = stamp, frame
            _set_planar_pose(message.pose.pose, *fix.pose)
            message.pose.covariance = list(fix.covariance)
            self._fix_publisher.publish(message)


def main(args=None):
    use_fastdds_profile()
    rclpy.init(args=args)
    try:
        node = SimRobotNode()
    except (ConfigurationError, RobotDescriptionError) as error:
        rclpy.logging.get_logger('sim_robot').fatal(f'cannot start: {error}')
        rclpy.try_shutdown()
        raise SystemExit(1)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    node.start()
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.stop()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
