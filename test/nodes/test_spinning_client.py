"""
The test client's spinning thread outlives entities destroyed by other threads.

rclpy 7.1's executor builds each wait set from the node's entities and calls
``add_to_wait_set`` on every waitable even where entering it raised InvalidHandle: a
subscription (its QoS-event handlers are waitables) destroyed by the test's thread while
the spinning thread builds a wait set ended that thread, and every later request waited
out its deadline (CI of stop 27: three reliability cases, "no answer within 60 s").
"""

import time

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import String
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture
def pair(client_factory):
    return client_factory('spinning_server'), client_factory('spinning_client')


def test_late_subscribers_destroyed_while_spinning_leave_the_thread_spinning(pair):
    server, client = pair
    latched = server.node.create_publisher(String, 'spinning_latched', LATCHED)
    latched.publish(String(data='plan'))
    # Messages at a high rate: the client's thread builds wait sets all the time.
    busy = server.node.create_publisher(String, 'spinning_busy', 10)
    server.node.create_timer(0.001, lambda: busy.publish(String(data='x')))
    # Many entities: each wait set takes longer to build, the window of the race is wider.
    for _ in range(40):
        client.node.create_subscription(String, 'spinning_busy', lambda _: None, 10)
    server.node.create_service(Trigger, 'spinning_trigger',
                               lambda _, answer: setattr(answer, 'success', True) or answer)
    trigger = client.node.create_client(Trigger, 'spinning_trigger')
    assert trigger.wait_for_service(timeout_sec=10)
    for round_ in range(300):
        received = []
        late = client.node.create_subscription(String, 'spinning_latched', received.append,
                                               LATCHED)
        publisher = client.node.create_publisher(String, 'spinning_other', 10)
        time.sleep(0.0005 * (round_ % 4))
        client.node.destroy_subscription(late)
        client.node.destroy_publisher(publisher)
        assert client.spin_error is None, (round_, client.spin_error)
    answer = client.wait(trigger.call_async(Trigger.Request()), 10, 'spinning_trigger')
    assert answer.success


def test_a_client_that_stopped_spinning_says_so_at_once(pair):
    _, client = pair
    trigger = client.node.create_client(Trigger, 'spinning_nobody')
    client._stopping.set()
    client._thread.join(timeout=5)
    started = time.monotonic()
    with pytest.raises(RuntimeError, match='spinning_nobody: the client stopped spinning'):
        client.wait(trigger.call_async(Trigger.Request()), 30, 'spinning_nobody')
    assert time.monotonic() - started < 1
