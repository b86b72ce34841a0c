"""
execution_node without QoS-event handlers, and what its timeouts say instead.

The node made in this process (its entities); then two real nodes, one playing
execution_node's side, one the robot's: the ROS graph as discovery reports it, compared
with the QoS compatibility rules.
"""

import time

from bpo_ros.nodes.execution_interfaces import LATCHED, other_end, STREAM
from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory

pytestmark = pytest.mark.ros

BEST_EFFORT = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)


def test_no_entity_of_the_node_has_qos_event_handlers():
    from bpo_ros.nodes.execution import ExecutionNode
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = ExecutionNode(context=context,
                             parameter_overrides=[Parameter('use_sim_time', value=True)])
        topics = {s.topic_name for s in node.subscriptions}
        # rclpy's own entities too: the time source's /clock, /parameter_events.
        assert {'/clock', '/joint_states', '/diff_drive_controller/odom'} <= topics
        assert '/parameter_events' in {p.topic_name for p in node.publishers}
        # Each handler is a waitable the executor puts into every wait set: only the
        # action server remains.
        assert [type(w).__name__ for w in node.waitables] == ['ActionServer']
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


@pytest.fixture
def ends(client_factory):
    return client_factory('other_end_ours'), client_factory('other_end_robot')


def seen(node, topic: str, count: int, publishers: bool):
    """Wait until discovery shows ``count`` peers of ``node`` on ``topic``."""
    info = node.get_publishers_info_by_topic if publishers \
        else node.get_subscriptions_info_by_topic
    deadline = time.monotonic() + 10
    while len([i for i in info(topic) if i.node_name != node.get_name()]) != count:
        assert time.monotonic() < deadline, f'{topic}: {info(topic)}'
        time.sleep(0.05)


def make(client, *entities):
    """Create (subscribes, type, topic, qos) subscriptions and publishers on the client."""
    with client.holding_spin():
        for subscribes, kind, topic, qos in entities:
            if subscribes:
                client.node.create_subscription(kind, topic, lambda m: None, qos)
            else:
                client.node.create_publisher(kind, topic, qos)


def test_a_topic_nobody_publishes_or_subscribes_is_named(ends):
    ours, _ = ends
    make(ours, (True, Odometry, '/other_end_a/odom', STREAM),
         (False, JointTrajectory, '/other_end_a/trajectory', STREAM))
    assert other_end(ours.node, '/other_end_a/odom', True) == \
        '/other_end_a/odom has no publisher'
    assert other_end(ours.node, '/other_end_a/trajectory', False) == \
        '/other_end_a/trajectory has no subscription'


def test_peers_whose_qos_cannot_match_are_named_with_why(ends):
    ours, robot = ends
    make(ours, (True, Odometry, '/other_end_b/odom', STREAM),
         (False, JointTrajectory, '/other_end_b/trajectory', STREAM))
    make(robot, (False, Odometry, '/other_end_b/odom', BEST_EFFORT),
         (True, JointTrajectory, '/other_end_b/trajectory', LATCHED))
    seen(ours.node, '/other_end_b/odom', 1, publishers=True)
    seen(ours.node, '/other_end_b/trajectory', 1, publishers=False)
    assert other_end(ours.node, '/other_end_b/odom', True) == (
        "/other_end_b/odom has 1 publisher and none whose QoS matches this node's "
        '(Best effort publisher and reliable subscription)')
    assert other_end(ours.node, '/other_end_b/trajectory', False) == (
        "/other_end_b/trajectory has 1 subscription and none whose QoS matches this node's "
        '(Volatile publisher and transient local subscription)')
    # One matching peer among them: the topic is served, the silence is the peer's.
    make(robot, (False, Odometry, '/other_end_b/odom', STREAM))
    seen(ours.node, '/other_end_b/odom', 2, publishers=True)
    assert other_end(ours.node, '/other_end_b/odom', True) == ''


def test_matching_peers_and_our_own_endpoints(ends):
    ours, robot = ends
    # Our own publisher on the topic is not its other end.
    make(ours, (True, Odometry, '/other_end_c/odom', BEST_EFFORT),
         (False, Odometry, '/other_end_c/odom', STREAM))
    assert other_end(ours.node, '/other_end_c/odom', True) == \
        '/other_end_c/odom has no publisher'
    make(robot, (False, Odometry, '/other_end_c/odom', STREAM),
         (False, Odometry, '/other_end_c/odom',
          QoSProfile(depth=1, durability=DurabilityPolicy.VOLATILE,
                     reliability=ReliabilityPolicy.BEST_EFFORT)))
    seen(ours.node, '/other_end_c/odom', 2, publishers=True)
    # A best-effort subscription matches reliable and best-effort publishers alike.
    assert other_end(ours.node, '/other_end_c/odom', True) == ''
