"""planner_node in its own process, used over ROS as a task manager and a developer would."""

import time

from bpo_interfaces.action import PlanBasePlacements
from bpo_interfaces.msg import PlacementPlan
from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.nodes.conversions import arrays_to_polygon, points_to_cloud, pose_yaw
from geometry_msgs.msg import PoseArray
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import String

from .conftest import Codes, LATCHED, NodeProcess, QUICK, ROOT, table_points

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def planner(tmp_path_factory):
    folder = tmp_path_factory.mktemp('planner')
    # The plan is kept in a data directory of the test's own, not in ~/.cache.
    (folder / 'quick.yaml').write_text(QUICK.format(data=folder, generations=12))
    node = NodeProcess('bpo_ros.nodes.planner', [ROOT / 'config' / 'planner.yaml',
                                                 folder / 'quick.yaml'], folder / 'node.log')
    yield node
    assert node.stop() == 0, node.output()


@pytest.fixture
def client(planner, client_factory):
    client = client_factory('planner_test_client')
    client.service = client.node.create_client(ComputeBasePlacements, 'compute_base_placements')
    assert client.service.wait_for_service(timeout_sec=60), planner.output()

    def call(**fields):
        return client.wait(client.service.call_async(ComputeBasePlacements.Request(**fields)),
                           60, 'compute_base_placements')
    client.call = call
    return client


def latched_message(client, kind, topic, timeout=10.0):
    received = []
    client.node.create_subscription(kind, topic, received.append, LATCHED)
    deadline = time.monotonic() + timeout
    while not received and time.monotonic() < deadline:
        time.sleep(0.02)
    return received[-1] if received else None


def test_errors_before_any_cloud(client):
    answer = client.call()
    assert answer.error_code == Codes.NO_CLOUD and 'no cloud' in answer.error_msg
    answer = client.call(min_placements=3, max_placements=2)
    assert answer.error_code == Codes.INVALID_REQUEST
    assert 'min_placements = 3 > max_placements = 2' in answer.error_msg
    answer = client.call(selection_policy='cheapest')
    assert answer.error_code == Codes.INVALID_REQUEST and 'cheapest' in answer.error_msg


def test_bad_clouds_are_refused_with_a_reason(client):
    cloud = points_to_cloud(table_points(), 'map')
    cloud.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                    for i, n in enumerate('abc')]
    answer = client.call(cloud=cloud)
    assert answer.error_code == Codes.INVALID_CLOUD and 'a:float32' in answer.error_msg
    cloud = points_to_cloud(table_points(), 'map')
    cloud.width += 10
    cloud.row_step = cloud.width * cloud.point_step
    answer = client.call(cloud=cloud)
    assert answer.error_code == Codes.INVALID_CLOUD and 'but data has' in answer.error_msg
    answer = client.call(cloud=points_to_cloud(table_points(), 'odom'))
    assert answer.error_code == Codes.TRANSFORM_FAILED and "'odom'" in answer.error_msg
    answer = client.call(cloud=points_to_cloud(np.full((500, 3), np.nan), 'map'))
    assert answer.error_code == Codes.INVALID_CLOUD


def test_a_published_cloud_is_planned_and_latched(client, client_factory):
    publisher = client.node.create_publisher(PointCloud2, 'target_cloud', LATCHED)
    publisher.publish(points_to_cloud(table_points(), 'map'))
    deadline = time.monotonic() + 20
    while True:
        answer = client.call(seed=4)
        if answer.error_code != Codes.NO_CLOUD or time.monotonic() > deadline:
            break
        time.sleep(0.2)        # the cloud may still be on its way
    assert answer.error_code == Codes.NONE, answer.error_msg
    plan = answer.plan
    assert plan.header.frame_id == 'map' and 0.9 < plan.coverage <= 1.0
    assert 0.0 <= plan.verified_coverage <= plan.coverage + 1e-9
    assert len(answer.placements.poses) == len(plan.placements) >= 1
    assert plan.seed == 4 and len(plan.reachability_map_hash) == 64
    assert 'min_placements: 1' in plan.parameters_yaml
    assert {t.stage for t in answer.timings} >= {'surface_discs', 'optimization', 'total'}
    assert answer.pareto_front and all(p.verified_coverage == -1.0 and not p.discs
                                       for p in answer.pareto_front)
    assert 0.0 <= plan.robust_coverage <= plan.coverage + 1e-9 or plan.robust_coverage == -1.0
    brief = client.call(seed=4, omit_pareto_front=True)
    assert brief.error_code == Codes.NONE and not brief.pareto_front
    assert [pose_yaw(p) for p in brief.placements.poses] == \
        [pose_yaw(p) for p in answer.placements.poses]
    assigned = [i for p in plan.placements for i in p.disc_indices]
    assert len(assigned) == len(set(assigned))

    late = client_factory('late_subscriber')
    poses = latched_message(late, PoseArray, 'base_placements')
    assert poses is not None, 'no transient-local PoseArray'
    assert [pose_yaw(p) for p in poses.poses] == [pose_yaw(p) for p in answer.placements.poses]
    summary = latched_message(late, String, '/planner_node/summary')
    assert summary is not None and 'coverage:' in summary.data
    latched = latched_message(late, PlacementPlan, 'placement_plan')
    assert latched.coverage == plan.coverage


def test_failures_leave_the_last_plan_and_the_node_serving(client, client_factory):
    first = client.call(seed=4)
    assert first.error_code == Codes.NONE
    far = table_points() + [30.0, 30.0, 5.0]
    answer = client.call(cloud=points_to_cloud(far, 'map'))
    assert answer.error_code == Codes.NO_FAVOURED_PLACEMENT
    assert 'no favoured base placement' in answer.error_msg
    keep_out_all = [arrays_to_polygon(np.array([[-5, -5], [5, -5], [5, 5], [-5, 5]]))]
    answer = client.call(keep_out=keep_out_all)
    assert answer.error_code == Codes.NO_FAVOURED_PLACEMENT
    late = client_factory('after_failures')
    latched = latched_message(late, PoseArray, 'base_placements')
    assert [pose_yaw(p) for p in latched.poses] == [pose_yaw(p) for p in first.placements.poses]
    again = client.call(seed=4)
    assert again.error_code == Codes.NONE
    assert [pose_yaw(p) for p in again.placements.poses] == \
        [pose_yaw(p) for p in first.placements.poses]


def set_parameter(client, name, value):
    service = client.node.create_client(SetParameters, '/planner_node/set_parameters')
    assert service.wait_for_service(timeout_sec=10)
    if isinstance(value, float):
        parameter_value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    elif isinstance(value, list):
        parameter_value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                         double_array_value=value)
    else:
        parameter_value = ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                         integer_value=value)
    request = SetParameters.Request(parameters=[Parameter(name=name, value=parameter_value)])
    return client.wait(service.call_async(request), 10, 'set_parameters').results[0]


def test_parameters_are_checked_and_apply_to_the_next_request(client):
    refused = set_parameter(client, 'surface.disc_radius_m', 0.0)
    assert not refused.successful and refused.reason
    refused = set_parameter(client, 'planning.min_placements', 5)
    assert not refused.successful and 'max_placements' in refused.reason
    # One candidate spot (four yaws) in front of the table: fewer than five favoured
    # placements.
    assert set_parameter(client, 'placements.region', [0.0, -0.75, 0.01, -0.74]).successful
    answer = client.call(min_placements=5, max_placements=5)
    assert answer.error_code == Codes.INFEASIBLE, answer.error_msg
    assert 'min_placements = 5' in answer.error_msg
    assert set_parameter(client, 'placements.region', [-1.4, -1.2, 1.4, 1.2]).successful
    assert client.call(seed=4).error_code == Codes.NONE


def test_action_feedback_busy_and_cancel(client):
    action = client.action_client(PlanBasePlacements, 'plan_base_placements')
    assert action.wait_for_server(timeout_sec=20)
    feedback = []
    handle = client.wait(action.send_goal_async(PlanBasePlacements.Goal(seed=4),
                                                feedback_callback=lambda f:
                                                feedback.append(f.feedback)), 20, 'goal')
    assert handle.accepted
    deadline = time.monotonic() + 30
    while not feedback and time.monotonic() < deadline:
        time.sleep(0.01)
    busy = client.call(seed=1)
    result = client.wait(handle.get_result_async(), 60, 'action result').result
    assert result.error_code == Codes.NONE, result.error_msg
    assert busy.error_code == Codes.BUSY
    stages = [f.stage for f in feedback]
    assert 'optimization' in stages and 'fine_tuning' in stages
    generations = [f.generation for f in feedback if f.stage == 'optimization']
    assert max(generations) == 12 and all(f.generations == 12 for f in feedback
                                          if f.stage == 'optimization' and f.placements)
    assert {f.placements for f in feedback if f.stage == 'optimization'} == {0, 1, 2}
    assert max(f.best_coverage for f in feedback) > 0.5

    late = client.call(seed=4)
    before = [pose_yaw(p) for p in late.placements.poses]
    seen = []
    handle = client.wait(action.send_goal_async(
        PlanBasePlacements.Goal(seed=9), feedback_callback=lambda f: seen.append(f.feedback)),
        20, 'second goal')
    deadline = time.monotonic() + 30
    while not any(f.stage == 'optimization' for f in seen) and time.monotonic() < deadline:
        time.sleep(0.005)
    asked = time.monotonic()
    client.wait(handle.cancel_goal_async(), 10, 'cancel')
    result = client.wait(handle.get_result_async(), 30, 'cancelled result').result
    latency = time.monotonic() - asked
    assert result.error_code == Codes.CANCELLED
    assert latency < 1.0, f'cancel took {latency:.2f} s'
    assert not result.plan.placements
    poses = client.call(seed=4)
    assert [pose_yaw(p) for p in poses.placements.poses] == before
