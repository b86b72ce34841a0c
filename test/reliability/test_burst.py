"""Bursts of callers: every request is answered, a plan or BUSY at once, one plan at a time."""

import time

from bpo_interfaces.action import PlanBasePlacements
from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.nodes.conversions import points_to_cloud
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionClient

from .conftest import Codes, GOOD_SEED, plan_key, table_points

pytestmark = pytest.mark.ros
CALLERS = 20


def set_generations(client, generations):
    service = client.node.create_client(SetParameters, '/planner_node/set_parameters')
    assert service.wait_for_service(timeout_sec=10)
    value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=generations)
    request = SetParameters.Request(parameters=[Parameter(name='optimization.generations',
                                                          value=value)])
    assert client.wait(service.call_async(request), 10, 'set_parameters').results[0].successful


@pytest.fixture
def callers(client):
    """CALLERS service clients of their own (one DDS endpoint each), discovered."""
    made = [client.node.create_client(ComputeBasePlacements, 'compute_base_placements')
            for _ in range(CALLERS)]
    assert all(c.wait_for_service(timeout_sec=20) for c in made)
    set_generations(client, 150)          # a planning of several seconds
    yield made
    set_generations(client, 12)
    for c in made:
        client.node.destroy_client(c)


def burst(callers, request):
    """Send one request per caller at once; (future, sent, answered) per caller."""
    calls = []
    for caller in callers:
        call = {'sent': time.monotonic()}
        call['future'] = caller.call_async(request)
        call['future'].add_done_callback(lambda _, call=call: call.update(
            answered=time.monotonic()))
        calls.append(call)
    return calls


def test_a_burst_gets_one_plan_and_busy_for_the_rest_at_once(client, callers):
    calls = burst(callers, ComputeBasePlacements.Request(
        cloud=points_to_cloud(table_points(), 'map'), seed=GOOD_SEED))
    answers = [client.wait(c['future'], 90, f'caller {i}') for i, c in enumerate(calls)]
    codes = [a.error_code for a in answers]
    assert codes.count(Codes.NONE) == 1, codes
    assert codes.count(Codes.BUSY) == CALLERS - 1, codes
    planned = calls[codes.index(Codes.NONE)]
    busy = [c['answered'] - c['sent'] for c, code in zip(calls, codes) if code == Codes.BUSY]
    assert max(busy) < 1.5, f'BUSY took up to {max(busy):.2f} s'
    assert all(c['answered'] < planned['answered'] for c, code in zip(calls, codes)
               if code == Codes.BUSY), 'a BUSY answer waited for the planning'
    assert 'another planning is running' in answers[codes.index(Codes.BUSY)].error_msg
    client.baseline = client.good()        # the latched plan of the suite, as before
    assert plan_key(client.latched()) == plan_key(client.baseline.plan)


def test_callers_during_a_goal_are_answered_busy_and_the_goal_still_cancels(client, callers):
    action = ActionClient(client.node, PlanBasePlacements, 'plan_base_placements')
    assert action.wait_for_server(timeout_sec=20)
    feedback = []
    handle = client.wait(action.send_goal_async(
        PlanBasePlacements.Goal(cloud=points_to_cloud(table_points(), 'map'), seed=9),
        feedback_callback=lambda f: feedback.append(f.feedback)), 20, 'goal')
    assert handle.accepted
    deadline = time.monotonic() + 30
    while not any(f.stage == 'optimization' for f in feedback):
        assert time.monotonic() < deadline, 'no optimization feedback'
        time.sleep(0.01)
    calls = burst(callers, ComputeBasePlacements.Request(seed=1))
    goals = [action.send_goal_async(PlanBasePlacements.Goal(seed=2)) for _ in range(5)]
    answers = [client.wait(c['future'], 10, f'caller {i}') for i, c in enumerate(calls)]
    assert [a.error_code for a in answers] == [Codes.BUSY] * CALLERS
    assert max(c['answered'] - c['sent'] for c in calls) < 1.5
    for goal in goals:
        other = client.wait(goal, 10, 'second goal')
        result = client.wait(other.get_result_async(), 10, 'second goal result').result
        assert result.error_code == Codes.BUSY
    assert feedback[-1].stage == 'optimization', 'the planning was disturbed'
    asked = time.monotonic()
    client.wait(handle.cancel_goal_async(), 10, 'cancel')
    result = client.wait(handle.get_result_async(), 10, 'cancelled result').result
    assert result.error_code == Codes.CANCELLED
    assert time.monotonic() - asked < 1.0
    assert plan_key(client.latched()) == plan_key(client.baseline.plan)
    action.destroy()
