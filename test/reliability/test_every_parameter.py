"""
Every declared parameter of the three nodes, set wrong over ROS: refused with the reason.

The cases are made from the nodes' parameter tables (bpo_ros.core.config and friends),
so a parameter added later joins them: per parameter a value of another type, one below
and one above its range, NaN and an infinity for a number, a text outside its choices, a
list of the wrong length or with NaN, and any value at all for a read-only one. Each case
is a ``set_parameters`` call to the running node, as ``ros2 param set`` makes it; it must
be refused with a reason naming the parameter (or, for a value of another type, rclpy's
own refusal naming the type the descriptor declares: the node never sees that value), and
leave the value as it was. The value
the node holds, sent back, must be accepted (a refusal of everything would pass the rest).
After each table the node still does its job: planner_node plans the good request and its
latched plan is unchanged; execution_node executes a good goal; sim_robot's clock runs.
"""

import math
import time

from bpo_ros.core.config import PLANNER_PARAMETERS
from bpo_ros.core.execution_config import EXECUTION_PARAMETERS
from bpo_ros.core.simulation_config import SIM_ROBOT_PARAMETERS
import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter as RclpyParameter, parameter_value_to_python
from rosgraph_msgs.msg import Clock

from .conftest import ParameterClient, plan_key, value_of
from .test_execution_faults import good_goal_executes, table_plan  # noqa: F401 (a fixture)
from ..nodes import test_execution_node as node_tests

pytestmark = [pytest.mark.ros, pytest.mark.slow]
robot_nodes = node_tests.robot_nodes
robot = node_tests.robot
NAN, INF = math.nan, math.inf


def wrong_values(spec):
    """Yield (what, value, fragments of the reason besides the name) for one parameter."""
    default = spec.default
    if spec.read_only:
        yield 'read-only', default, ['read-only']
        return
    if isinstance(default, bool):
        yield 'text', 'yes', []
        yield 'a number', 1, []
        return
    if isinstance(default, int):
        yield 'a fraction', 1.5, []
        yield 'text', 'many', []
        if spec.low is not None:
            yield 'below the range', int(spec.low) - 1, []
            yield 'above the range', int(spec.high) + 1, []
        return
    if isinstance(default, float):
        yield 'text', 'fast', []
        yield 'NaN', NAN, []
        yield 'an infinity', INF, []
        yield 'minus infinity', -INF, []
        if spec.low is not None:
            margin = max(1e-3, 0.01 * (spec.high - spec.low))
            yield 'below the range', spec.low - margin, []
            yield 'above the range', spec.high + margin, []
        return
    if isinstance(default, str):
        yield 'a number', 5, []
        if spec.choices:
            yield 'not a choice', 'no_such_choice', ["'no_such_choice'", spec.choices[0]]
        return
    # A list of numbers (every list of text is read-only).
    yield 'text', 'many', []
    size = spec.group or max(1, len(default))
    yield 'NaN in the list', [NAN] * size, []
    yield 'an infinity in the list', [0.0] * (size - 1) + [INF], []
    if spec.group:
        yield 'a length off the group', [0.0] * (spec.group + 1), [f'multiple of {spec.group}']


def refusals_missed(client, node_name, table) -> list:
    """Send every wrong value of every parameter; return what was not refused as it must."""
    parameters = ParameterClient(client, node_name)
    missed, cases = [], 0
    for spec in table:
        held = parameters.get(spec.name)
        assert held.type != ParameterType.PARAMETER_NOT_SET, spec.name
        for what, value, fragments in wrong_values(spec):
            cases += 1
            result = parameters.set_value(spec.name, value_of(value))
            if result.successful:
                missed.append(f'{spec.name} {what} ({value!r}): accepted')
                continue
            if result.reason.startswith('Wrong parameter type'):
                # rclpy's own refusal, before the node sees the value: it names the types.
                wanted = [f"expected '{RclpyParameter.Type(held.type)}'"]
            else:
                wanted = [spec.name, *fragments]
            absent = [f for f in wanted if f not in result.reason]
            if absent:
                missed.append(f'{spec.name} {what}: reason {result.reason!r} lacks {absent}')
            if parameters.get(spec.name) != held:
                missed.append(f'{spec.name} {what}: refused, but the value changed')
        if not spec.read_only:
            cases += 1
            result = parameters.set_value(spec.name, held)
            if not result.successful:
                missed.append(f'{spec.name}: its own value {parameter_value_to_python(held)!r}'
                              f' sent back was refused: {result.reason}')
    # A read-only parameter gives one case, any other at least a wrong value and its own.
    assert cases >= sum(1 if spec.read_only else 2 for spec in table), cases
    return missed


def test_every_planner_parameter_set_wrong_is_refused(client):
    missed = refusals_missed(client, 'planner_node', PLANNER_PARAMETERS)
    assert not missed, '\n'.join(missed)
    assert plan_key(client.latched()) == plan_key(client.baseline.plan)
    assert plan_key(client.good().plan) == plan_key(client.baseline.plan)


def test_every_execution_parameter_set_wrong_is_refused(robot, table_plan):  # noqa: F811
    missed = refusals_missed(robot, 'execution_node', EXECUTION_PARAMETERS)
    assert not missed, '\n'.join(missed)
    good_goal_executes(robot, table_plan)


def test_every_sim_robot_parameter_set_wrong_is_refused(robot):
    missed = refusals_missed(robot, 'sim_robot', SIM_ROBOT_PARAMETERS)
    # Its faults are off again (a refused value must not have switched one on).
    parameters = ParameterClient(robot, 'sim_robot')
    on = [spec.name for spec in SIM_ROBOT_PARAMETERS if spec.name.startswith('fault.')
          and parameter_value_to_python(parameters.get(spec.name)) not in (False, 0.0)]
    assert not missed and not on, '\n'.join(missed + [f'{name} is on' for name in on])
    # Still simulating: its clock runs.
    stamps = []
    subscription = robot.node.create_subscription(Clock, '/clock', stamps.append, 10)
    deadline = time.monotonic() + 10.0
    while len(stamps) < 5 and time.monotonic() < deadline:
        time.sleep(0.02)
    robot.node.destroy_subscription(subscription)
    assert len(stamps) >= 5
    first, last = (s.clock.sec + 1e-9 * s.clock.nanosec for s in (stamps[0], stamps[-1]))
    assert last > first
