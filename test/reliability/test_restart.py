"""The last good plan survives kill -9: kept atomically, republished (latched) at start."""

import signal
import time

from bpo_interfaces.msg import PlacementPlan
from bpo_ros.core.reachability_format import default_map_path
from bpo_ros.core.robot import load_robot
from bpo_ros.nodes.conversions import points_to_cloud, pose_yaw
from geometry_msgs.msg import PoseArray
import numpy as np
import pytest
from std_msgs.msg import String

from .conftest import Codes, plan_key, PlannerClient, PlannerProcess, QUICK, ROOT
from .conftest import start_planner

pytestmark = pytest.mark.ros


def killed(node):
    node.process.send_signal(signal.SIGKILL)
    node.process.wait(timeout=10)
    node.stop()


def test_a_late_subscriber_gets_the_same_plan_after_kill_9_and_restart(tmp_path):
    node = start_planner(tmp_path)
    client = PlannerClient('before_kill', node)
    try:
        first = client.good()
        refused = client.call(cloud=points_to_cloud(np.full((9, 3), np.nan), 'map'))
        assert refused.error_code == Codes.INVALID_CLOUD
    finally:
        client.close()
        killed(node)
    # Only the plan file in the data directory: no temporary file left behind.
    assert sorted(p.name for p in (tmp_path / 'data').iterdir()) == ['last_plan.npz']

    again = start_planner(tmp_path)
    late = PlannerClient('after_restart', again)
    try:
        plan = late.latched(PlacementPlan, 'placement_plan')
        assert plan is not None, again.output()
        assert plan_key(plan) == plan_key(first.plan)
        assert len(plan.discs) == len(first.plan.discs)
        poses = late.latched(PoseArray, 'base_placements')
        assert [pose_yaw(p) for p in poses.poses] == [pose_yaw(p) for p in first.placements.poses]
        summary = late.latched(String, '/planner_node/summary')
        assert summary is not None and 'coverage:' in summary.data
        assert 'last plan republished' in again.output()
    finally:
        late.close()
        assert again.stop() == 0, again.output()


def test_a_damaged_plan_file_is_ignored_and_the_node_serves(tmp_path):
    (tmp_path / 'data').mkdir()
    (tmp_path / 'data' / 'last_plan.npz').write_bytes(b'PK\x03\x04 not a plan')
    node = start_planner(tmp_path)
    client = PlannerClient('damaged_plan_file', node)
    try:
        assert client.latched(timeout=3.0) is None
        client.good()
    finally:
        client.close()
        assert node.stop() == 0, node.output()
    assert 'not republished: unreadable' in node.output()


def test_the_default_data_directory_is_under_bpo_ros_cache(tmp_path):
    cache = tmp_path / 'cache'
    default_map = default_map_path(load_robot())
    node = start_planner(tmp_path, data=False, env={'BPO_ROS_CACHE': str(cache)},
                         extra=f"    reachability_map: '{default_map}'\n")
    client = PlannerClient('default_directory', node)
    try:
        client.good()
        deadline = time.monotonic() + 5
        while not (cache / 'planner_node' / 'last_plan.npz').exists():
            assert time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        client.close()
        assert node.stop() == 0, node.output()
    written = sorted(str(p.relative_to(cache)) for p in cache.rglob('*'))
    assert written == ['planner_node', 'planner_node/last_plan.npz']
    assert not list((tmp_path / 'data').iterdir())


def test_a_data_directory_that_is_a_file_stops_the_node_at_start(tmp_path):
    plain = tmp_path / 'plain'
    plain.write_text('a file, not a directory\n')
    (tmp_path / 'quick.yaml').write_text(QUICK.format(data=plain, generations=12))
    node = PlannerProcess([ROOT / 'config' / 'planner.yaml', tmp_path / 'quick.yaml'],
                          tmp_path / 'node.log')
    try:
        node.process.wait(timeout=90)
    finally:
        code = node.stop()
    output = node.output()
    assert code == 1, output
    assert f"parameter data_directory = '{plain}': {plain} exists and is not a directory" \
        in output
    assert 'build_reachability_map' not in output and 'Traceback' not in output
    assert plain.read_text() == 'a file, not a directory\n'
