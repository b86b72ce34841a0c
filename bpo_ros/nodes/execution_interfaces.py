"""
The execution's robot interfaces (:mod:`bpo_ros.core.robot_interfaces`) over ROS topics.

A clock (the node's, sim time with ``use_sim_time``), the base (TwistStamped commands,
Odometry), the localiser (AMCL's pose and its no-motion update service), the arm and lift
controllers (JointTrajectory) and joint_states: each keeps the latest message of its
subscription for the execution thread to read.
"""

import math
import threading
import time

from bpo_ros.core.errors import ExecutionCancelled, JointStatesTimeout
from bpo_ros.core.robot_interfaces import BaseDriver, Clock, ClockStalled, JointController
from bpo_ros.core.robot_interfaces import JointStateSample, JointStateSource, Localiser
from bpo_ros.core.robot_interfaces import PoseFix, PoseSample
from bpo_ros.nodes.conversions import pose_yaw, stamp_seconds, trajectory_to_message
from geometry_msgs.msg import PoseWithCovarianceStamped, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, qos_check_compatible, QoSCompatibility, QoSProfile
from rclpy.qos import ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Empty
from trajectory_msgs.msg import JointTrajectory

#: Latched topics (the plan, AMCL's pose, the summary): a late subscriber gets the last one.
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)


#: The QoS of the inputs and commands that are not latched.
STREAM = QoSProfile(depth=10)


def other_end(node: Node, topic: str, subscribes: bool) -> str:
    """
    Say what is at the other end of one of ``node``'s topics, where that explains silence.

    The execution node has rclpy's QoS-event handlers off (see
    :meth:`~bpo_ros.nodes.execution.ExecutionNode.create_subscription`), so a timeout's
    message says what their log warnings would have: nobody at the other end, or nobody
    whose QoS matches ours. Empty when a matching peer is there (it fell silent).

    Both ends' QoS are the ones discovery reports: a profile as the code writes it leaves
    deadline and liveliness lease at 0 ("not set"), which the check reads as incompatible
    with every discovered peer's (infinite, "set").

    :param topic: the resolved topic name (the subscription's or publisher's own).
    :param subscribes: whether ``node`` subscribes (else it publishes) to ``topic``.
    """
    publishers = node.get_publishers_info_by_topic(topic)
    subscriptions = node.get_subscriptions_info_by_topic(topic)
    mine, peers, peer = (subscriptions, publishers, 'publisher') if subscribes \
        else (publishers, subscriptions, 'subscription')
    me = (node.get_name(), node.get_namespace())
    ours = [p.qos_profile for p in mine if (p.node_name, p.node_namespace) == me]
    peers = [p for p in peers if (p.node_name, p.node_namespace) != me]
    if not peers:
        return f'{topic} has no {peer}'
    if not ours:
        return ''               # not (yet) in the graph ourselves: nothing to compare
    verdicts = [qos_check_compatible(p.qos_profile, ours[0]) if subscribes
                else qos_check_compatible(ours[0], p.qos_profile) for p in peers]
    if all(kind == QoSCompatibility.ERROR for kind, _ in verdicts):
        reasons = sorted({reason.removeprefix('ERROR: ').rstrip(';') for _, reason in verdicts})
        return (f'{topic} has {len(peers)} {peer}{"s" * (len(peers) > 1)} and none whose QoS '
                f'matches this node\'s ({"; ".join(reasons)})')
    return ''


#: Longest wait for the first /clock message [s of wall time] when the stall timeout is
#: shorter: a node started a moment before may not have matched the clock's publisher yet
#: (over 2 s after a restart in the full test suite, the simulator running throughout).
FIRST_CLOCK_TIMEOUT_S = 10.0


class RosClock(Clock):
    """The node's clock (sim time with use_sim_time); a clock that stops is a fault."""

    def __init__(self, node: Node, stall_timeout_s: float):
        self._node = node
        self._stall_timeout_s = stall_timeout_s

    def now(self) -> float:
        return self._node.get_clock().now().nanoseconds * 1e-9

    def wait_running(self) -> None:
        """
        Wait for a clock that still reads 0 (sim time before the first /clock message).

        Timeouts measured from 0 would all expire at once when the first /clock arrives.

        :raises JointStatesTimeout: no clock within the stall timeout, or within
            :data:`FIRST_CLOCK_TIMEOUT_S` if that is longer (wall time).
        """
        since, timeout_s = time.monotonic(), max(self._stall_timeout_s, FIRST_CLOCK_TIMEOUT_S)
        while self.now() <= 0.0:
            if time.monotonic() - since > timeout_s:
                raise JointStatesTimeout(
                    f'the clock has not started within {timeout_s} s of wall time '
                    '(use_sim_time is on and no /clock arrived: is the simulator running?)')
            time.sleep(0.005)

    def sleep_until(self, time_s: float) -> None:
        last, since = self.now(), time.monotonic()
        while True:
            now = self.now()
            if now >= time_s:
                return
            if not rclpy.ok(context=self._node.context):
                raise ExecutionCancelled('the node is shutting down')
            if now > last:
                last, since = now, time.monotonic()
            elif time.monotonic() - since > self._stall_timeout_s:
                raise ClockStalled(f'the clock has not advanced for {self._stall_timeout_s} s '
                                   'of wall time (is the robot or simulator running?)')
            time.sleep(0.0005)


class Latest:
    """The latest value of a subscription, thread-safe."""

    def __init__(self):
        self._lock = threading.Lock()
        self._value = None

    def put(self, value):
        with self._lock:
            self._value = value

    def get(self):
        with self._lock:
            return self._value


class RosBase(BaseDriver):
    def __init__(self, node: Node, cmd_topic: str, odom_topic: str, group):
        self._node = node
        self._publisher = node.create_publisher(TwistStamped, cmd_topic, STREAM)
        self._odometry = Latest()
        self.odometry_topic = node.create_subscription(
            Odometry, odom_topic, self._on_odometry, STREAM, callback_group=group).topic_name

    def _on_odometry(self, message: Odometry):
        self._odometry.put(PoseSample(stamp_seconds(message.header.stamp),
                                      np.array(pose_yaw(message.pose.pose))))

    def command(self, linear_mps: float, angular_radps: float) -> None:
        message = TwistStamped()
        message.header.stamp = self._node.get_clock().now().to_msg()
        message.header.frame_id = 'base_footprint'
        message.twist.linear.x = float(linear_mps)
        message.twist.angular.z = float(angular_radps)
        self._publisher.publish(message)

    def odometry(self) -> PoseSample | None:
        return self._odometry.get()


class RosLocaliser(Localiser):
    def __init__(self, node: Node, pose_topic: str, service: str, group):
        self._node = node
        self._fix = Latest()
        self.fix_topic = node.create_subscription(
            PoseWithCovarianceStamped, pose_topic, self._on_fix, LATCHED,
            callback_group=group).topic_name
        self._client = node.create_client(Empty, service, callback_group=group) \
            if service else None

    def _on_fix(self, message: PoseWithCovarianceStamped):
        covariance = np.asarray(message.pose.covariance, float)
        self._fix.put(PoseFix(stamp_seconds(message.header.stamp),
                              np.array(pose_yaw(message.pose.pose)),
                              std_xy_m=math.sqrt(max(covariance[0], covariance[7], 0.0)),
                              std_yaw_rad=math.sqrt(max(covariance[35], 0.0))))

    def request_update(self) -> None:
        if self._client is None:
            return
        if not self._client.service_is_ready():
            self._node.get_logger().warn(
                f'{self._client.srv_name} is not available; waiting for the next fix')
            return
        self._client.call_async(Empty.Request())    # AMCL answers at once; the fix follows

    def latest(self) -> PoseFix | None:
        return self._fix.get()


class RosJointController(JointController):
    def __init__(self, node: Node, controller: str, joint_names):
        self.joint_names = tuple(joint_names)
        self._publisher = node.create_publisher(JointTrajectory,
                                                f'{controller}/joint_trajectory', STREAM)
        self.topic = self._publisher.topic_name

    def send(self, trajectory) -> None:
        names = list(self.joint_names)
        order = [trajectory.joint_names.index(n) for n in names]
        self._publisher.publish(trajectory_to_message(trajectory, order, names))


class RosJointStates(JointStateSource):
    def __init__(self, node: Node, topic: str, group):
        self._latest = Latest()
        self.topic = node.create_subscription(JointState, topic, self._on_joint_states, STREAM,
                                              callback_group=group).topic_name

    def _on_joint_states(self, message: JointState):
        self._latest.put(JointStateSample(stamp_seconds(message.header.stamp),
                                          dict(zip(message.name, message.position))))

    def latest(self) -> JointStateSample | None:
        return self._latest.get()
