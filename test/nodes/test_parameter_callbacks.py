"""A node's parameter check that fails unexpectedly still answers: the change is refused."""

from bpo_ros.nodes.parameters import refusing_on_error
import pytest
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.parameter import Parameter

pytestmark = pytest.mark.ros


class Log:
    """What the wrapper logs (rclpy's logger writes to the console only)."""

    def __init__(self):
        self.errors = []

    def error(self, text):
        self.errors.append(text)


def failing_check(parameters):
    raise KeyError('a bug in the check')


def test_an_exception_in_the_check_refuses_the_change_and_names_the_parameter():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('parameter_callback_test', context=context)
        node.declare_parameter('speed', 1.0)
        log = Log()
        node.add_on_set_parameters_callback(refusing_on_error(failing_check, log))
        # The path the set_parameters service takes: without the wrapper, the KeyError
        # leaves this call (and the service's caller waits for an answer forever).
        result, = node.set_parameters([Parameter('speed', Parameter.Type.DOUBLE, 2.0)])
        assert not result.successful
        assert result.reason == ('internal error checking speed (KeyError); nothing was '
                                 'changed, the node log has the details')
        assert node.get_parameter('speed').value == 1.0
        assert len(log.errors) == 1 and "KeyError: 'a bug in the check'" in log.errors[0]
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_a_check_that_returns_is_answered_unchanged():
    refused = Parameter('speed', Parameter.Type.DOUBLE, 2.0)

    def check(parameters):
        return SetParametersResult(successful=False, reason='too fast')

    result = refusing_on_error(check, Log())([refused])
    assert (result.successful, result.reason) == (False, 'too fast')
