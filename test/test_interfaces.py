"""The generated interface package bpo_interfaces, used between two processes over DDS."""

import signal
import subprocess
import sys
import textwrap

from bpo_interfaces.action import ExecuteBasePlacements, PlanBasePlacements
from bpo_interfaces.msg import BasePlacement, PlacementPlan, SurfaceDisc
from bpo_interfaces.srv import ComputeBasePlacements
import pytest
import rclpy

ERROR_CODES = ['NONE', 'INVALID_REQUEST', 'NO_CLOUD', 'INVALID_CLOUD', 'TRANSFORM_FAILED',
               'NO_FAVOURED_PLACEMENT', 'INFEASIBLE', 'BUSY', 'CANCELLED', 'INTERNAL_ERROR']


def test_service_and_action_share_request_fields_and_error_codes():
    request = ComputeBasePlacements.Request.get_fields_and_field_types()
    assert request == PlanBasePlacements.Goal.get_fields_and_field_types()
    response = ComputeBasePlacements.Response.get_fields_and_field_types()
    assert response == PlanBasePlacements.Result.get_fields_and_field_types()
    codes = [getattr(ComputeBasePlacements.Response, name) for name in ERROR_CODES]
    assert codes == [getattr(PlanBasePlacements.Result, name) for name in ERROR_CODES]
    assert len(set(codes)) == len(codes) and codes[0] == 0


def test_defaults_of_an_empty_request_mean_use_the_node_defaults():
    request = ComputeBasePlacements.Request()
    assert request.min_placements == 0 and request.max_placements == 0
    assert request.selection_policy == '' and request.target_coverage == 0.0
    assert not request.skip_fine_tuning and len(request.cloud.data) == 0


def test_messages_nest():
    plan = PlacementPlan(placements=[BasePlacement(lift_height=0.2, disc_indices=[0, 2])],
                         discs=[SurfaceDisc(radius=0.04)] * 3)
    goal = ExecuteBasePlacements.Goal(plan=plan)
    assert list(goal.plan.placements[0].disc_indices) == [0, 2]
    assert ExecuteBasePlacements.Feedback.STAGE_CLEANING == 'cleaning'


SERVER = textwrap.dedent("""
    import rclpy
    from bpo_interfaces.srv import ComputeBasePlacements

    def answer(request, response):
        response.error_code = ComputeBasePlacements.Response.INFEASIBLE
        response.error_msg = f'max_placements={request.max_placements}'
        return response

    rclpy.init()
    node = rclpy.create_node('interface_test_server')
    node.create_service(ComputeBasePlacements, 'interface_test', answer)
    print('ready', flush=True)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
""")


@pytest.mark.ros
def test_a_service_call_crosses_processes():
    server = subprocess.Popen([sys.executable, '-c', SERVER], stdout=subprocess.PIPE, text=True)
    try:
        assert server.stdout.readline().strip() == 'ready'
        context = rclpy.Context()
        rclpy.init(context=context)
        try:
            node = rclpy.create_node('interface_test_client', context=context)
            client = node.create_client(ComputeBasePlacements, 'interface_test')
            assert client.wait_for_service(timeout_sec=20.0), 'service never appeared'
            future = client.call_async(ComputeBasePlacements.Request(max_placements=3))
            executor = rclpy.executors.SingleThreadedExecutor(context=context)
            executor.add_node(node)
            executor.spin_until_future_complete(future, timeout_sec=20.0)
            assert future.done(), 'no response within 20 s'
            response = future.result()
            assert response.error_code == ComputeBasePlacements.Response.INFEASIBLE
            assert response.error_msg == 'max_placements=3'
            node.destroy_node()
        finally:
            rclpy.shutdown(context=context)
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
