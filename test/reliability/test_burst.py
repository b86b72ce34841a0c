"""Bursts of callers: every request is answered, a plan or BUSY at once, one plan at a time."""

import multiprocessing
import threading
import time

from bpo_interfaces.action import PlanBasePlacements
from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.nodes.conversions import points_to_cloud
from bpo_ros.testing.ros_client import CALLER_QOS, SpinningClient
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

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


def handshake(made, tries=5):
    """
    Have every caller's request answered once (a refusal: min above max), resending.

    wait_for_service tells that the caller sees the server, not that the server sees the
    caller's reply reader: an answer sent before that goes nowhere (a caller of a burst
    sent right after its creation waited 10 s in vain, one in 20, in the full suite).
    """
    request = ComputeBasePlacements.Request(min_placements=3, max_placements=2)
    waiting = list(made)
    for _ in range(tries):
        futures = [(c, c.call_async(request)) for c in waiting]
        deadline = time.monotonic() + 5.0
        while not all(f.done() for _, f in futures) and time.monotonic() < deadline:
            time.sleep(0.01)
        for _, future in futures:
            if future.done():
                # Refused, or BUSY while another caller's refusal held the node.
                assert future.result().error_code in (Codes.INVALID_REQUEST, Codes.BUSY)
        waiting = [c for c, f in futures if not f.done()]
        if not waiting:
            return
    pytest.fail(f'{len(waiting)} of {len(made)} callers never got an answer')


@pytest.fixture
def callers(client):
    """CALLERS service clients of their own (one DDS endpoint each), discovered both ways."""
    made = [client.node.create_client(ComputeBasePlacements, 'compute_base_placements',
                                      qos_profile=CALLER_QOS) for _ in range(CALLERS)]
    assert all(c.wait_for_service(timeout_sec=20) for c in made)
    handshake(made)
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


def answered(client, calls, timeout):
    """
    Wait for every call of a burst, and for its answer's time to be filed; the answers.

    rclpy runs a done callback as a task of the spinning executor, after the future is
    done: a future can be done while its call has no answer time yet (ci32, at d3264f8).
    """
    answers = [client.wait(c['future'], timeout, f'caller {i}') for i, c in enumerate(calls)]
    deadline = time.monotonic() + 5.0
    while not all('answered' in c for c in calls):
        assert time.monotonic() < deadline, 'a done callback never ran'
        time.sleep(0.01)
    return answers


def test_a_burst_gets_one_plan_and_busy_for_the_rest_at_once(client, callers):
    calls = burst(callers, ComputeBasePlacements.Request(
        cloud=points_to_cloud(table_points(), 'map'), seed=GOOD_SEED))
    answers = answered(client, calls, 90)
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
    # The latched plan as this case finds it (not the one the case before left, should
    # that case have failed before setting it).
    latched_before = plan_key(client.latched())
    action = client.action_client(PlanBasePlacements, 'plan_base_placements')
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
    answers = answered(client, calls, 10)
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
    assert plan_key(client.latched()) == latched_before
    action.destroy()


# -- the action client's requests under a burst (bpo_ros.testing.ros_client) ------------

#: Goals sent at once by each of the sending threads; odd seeds wait to be cancelled.
SENDERS, GOALS_EACH = 6, 12
#: Pause between sending a request and filing its sequence number [s]: the window in
#: which rclpy 7.1 drops the answer if the spinning thread takes it (widened here from
#: the few microseconds a GIL switch gives, so that an unguarded client loses answers in
#: every run; the server answers within a millisecond on loopback).
FILING_PAUSE_S = 0.01


def answer_goals(stop):
    """
    Serve plan_base_placements_echo: accept every goal; succeed at once, or on a cancel.

    Runs in a process of its own (a DDS participant of its own, as a node would be).
    """
    import rclpy
    from rclpy.action import ActionServer, CancelResponse, GoalResponse
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import MultiThreadedExecutor
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('echo_action_server', context=context)
    Result = PlanBasePlacements.Result

    def execute(goal_handle):
        if goal_handle.request.seed % 2 == 0:
            goal_handle.succeed()
            return Result(error_code=Result.NONE, error_msg=f'seed {goal_handle.request.seed}')
        deadline = time.monotonic() + 30.0
        while not goal_handle.is_cancel_requested and time.monotonic() < deadline:
            time.sleep(0.002)
        goal_handle.canceled()
        return Result(error_code=Result.CANCELLED, error_msg=f'seed {goal_handle.request.seed}')

    ActionServer(node, PlanBasePlacements, 'plan_base_placements_echo', execute,
                 goal_callback=lambda goal: GoalResponse.ACCEPT,
                 cancel_callback=lambda handle: CancelResponse.ACCEPT,
                 callback_group=ReentrantCallbackGroup())
    executor = MultiThreadedExecutor(num_threads=8, context=context)
    executor.add_node(node)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.05)
    node.destroy_node()
    rclpy.shutdown(context=context)


class SlowFiling:
    """An action client's handle that pauses after each send, before rclpy files it."""

    def __init__(self, handle):
        self._handle = handle

    def __getattr__(self, name):
        attribute = getattr(self._handle, name)
        if not name.startswith('send_'):
            return attribute

        def send_then_pause(*arguments):
            sequence_number = attribute(*arguments)
            time.sleep(FILING_PAUSE_S)
            return sequence_number
        return send_then_pause

    def __enter__(self):
        return self._handle.__enter__()

    def __exit__(self, *exception):
        return self._handle.__exit__(*exception)


@pytest.fixture
def echo_server():
    spawn = multiprocessing.get_context('spawn')      # no rclpy state forked over
    stop = spawn.Event()
    server = spawn.Process(target=answer_goals, args=(stop,), daemon=True)
    server.start()
    yield server
    stop.set()
    server.join(timeout=10)
    if server.is_alive():
        server.kill()


def test_concurrent_goals_cancels_and_results_all_get_answers(echo_server):
    client = SpinningClient('burst_of_goals')
    try:
        action = client.action_client(PlanBasePlacements, 'plan_base_placements_echo')
        assert action.wait_for_server(timeout_sec=60), 'the echo server did not come up'
        action._client_handle = SlowFiling(action._client_handle)
        outcomes, failures = [], []

        def send(sender):
            try:
                for k in range(GOALS_EACH):
                    seed = sender * GOALS_EACH + k
                    handle = client.wait(action.send_goal_async(
                        PlanBasePlacements.Goal(seed=seed)), 20, f'goal {seed}')
                    assert handle.accepted, seed
                    result = handle.get_result_async()
                    if seed % 2:
                        cancel = client.wait(handle.cancel_goal_async(), 20, f'cancel {seed}')
                        assert len(cancel.goals_canceling) == 1, seed
                    outcomes.append((seed, client.wait(result, 20, f'result {seed}').result))
            except Exception as error:          # reported by the test's thread
                failures.append(error)
        senders = [threading.Thread(target=send, args=(i,)) for i in range(SENDERS)]
        for thread in senders:
            thread.start()
        for thread in senders:
            thread.join(timeout=120)
        assert not failures, failures
        assert sorted(seed for seed, _ in outcomes) == list(range(SENDERS * GOALS_EACH))
        for seed, result in outcomes:
            assert result.error_code == (Codes.CANCELLED if seed % 2 else Codes.NONE), seed
            assert result.error_msg == f'seed {seed}'
        action.destroy()
    finally:
        client.close()
