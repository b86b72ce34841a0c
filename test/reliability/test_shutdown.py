"""SIGINT or SIGTERM during a long planning: cancelled, every caller answered, out in 2 s."""

import signal
import time

from bpo_interfaces.action import PlanBasePlacements
from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.nodes.conversions import points_to_cloud
import pytest

from .conftest import Codes, PlannerClient, start_planner, table_points

pytestmark = pytest.mark.ros


def planning_started_by_service(client):
    future = client.service.call_async(ComputeBasePlacements.Request(
        cloud=points_to_cloud(table_points(), 'map'), seed=1))
    deadline = time.monotonic() + 30
    while client.call(seed=2).error_code != Codes.BUSY:     # BUSY: the planning runs
        assert time.monotonic() < deadline and not future.done(), 'the planning never ran'
        time.sleep(0.05)
    return future


def planning_started_by_goal(client):
    action = client.action_client(PlanBasePlacements, 'plan_base_placements')
    assert action.wait_for_server(timeout_sec=20)
    feedback = []
    handle = client.wait(action.send_goal_async(
        PlanBasePlacements.Goal(cloud=points_to_cloud(table_points(), 'map'), seed=1),
        feedback_callback=lambda f: feedback.append(f.feedback)), 20, 'goal')
    deadline = time.monotonic() + 30
    while not any(f.stage == 'optimization' for f in feedback):
        assert time.monotonic() < deadline, 'no optimization feedback'
        time.sleep(0.01)
    return handle.get_result_async()


@pytest.mark.parametrize('number', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('via', ['service', 'action'])
def test_a_signal_cancels_the_planning_answers_and_exits(tmp_path, number, via):
    node = start_planner(tmp_path, generations=5000)       # minutes of NSGA-II
    client = PlannerClient('shutdown_client', node)
    try:
        pending = planning_started_by_service(client) if via == 'service' else \
            planning_started_by_goal(client)
        sent = time.monotonic()
        node.process.send_signal(number)
        answer = client.wait(pending, 3, f'the pending {via} request')
        answered = time.monotonic() - sent
        code = node.process.wait(timeout=10)
        exited = time.monotonic() - sent
    finally:
        client.close()
        node.stop()
    output = node.output()
    if via == 'action':
        assert answer.status in (4, 5, 6), answer.status     # SUCCEEDED 4, CANCELED 5, ABORTED 6
        assert answer.status != 4
        answer = answer.result
    assert answer.error_code == Codes.CANCELLED, answer.error_msg
    assert 'shutting down' in answer.error_msg
    assert answered < 2.0, f'answered {answered:.2f} s after the signal'
    assert exited < 2.0, f'exited {exited:.2f} s after the signal'
    assert code == 0, output
    assert 'Traceback' not in output and 'KeyboardInterrupt' not in output, output
