"""
The reliability suite's fixtures: a planner_node in its own process, fed a small table.

Every case of the suite is sent over ROS to the running node and checks the error code,
a message naming what was wrong (and the bound), that the latched ``placement_plan`` did
not change, and that the node still plans a good request.
"""

import os
import time

from bpo_interfaces.msg import PlacementPlan
from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.nodes.conversions import points_to_cloud, pose_yaw
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters

from ..nodes.conftest import Client, Codes, LATCHED, NodeProcess, QUICK, ROOT
from ..nodes.conftest import table_points


class PlannerProcess(NodeProcess):
    """
    planner_node in its own process, with extra environment variables if asked.

    ``$BPO_ROS_TEST_PLANNER_MODULE`` names another module to run instead (one that breaks
    a guard on purpose, to see the suite fail without touching the tree).
    """

    def __init__(self, params_files, log, env=None):
        super().__init__(os.environ.get('BPO_ROS_TEST_PLANNER_MODULE', 'bpo_ros.nodes.planner'),
                         params_files, log, env=env)


GOOD_SEED = 4


def start_planner(folder, generations=12, extra='', env=None, data=True):
    """Start planner_node with the quick settings; its data directory is folder/data."""
    (folder / 'data').mkdir(exist_ok=True)
    (folder / 'quick.yaml').write_text(
        QUICK.format(data=folder / 'data' if data else '', generations=generations) + extra)
    return PlannerProcess([ROOT / 'config' / 'planner.yaml', folder / 'quick.yaml'],
                          folder / f'node-{time.monotonic_ns()}.log', env=env)


class PlannerClient(Client):
    """A client of planner_node: the service, and late subscribers to its latched plan."""

    def __init__(self, name, node_process):
        super().__init__(name)
        self.service = self.node.create_client(ComputeBasePlacements,
                                               'compute_base_placements')
        assert self.service.wait_for_service(timeout_sec=60), node_process.output()

    def call(self, timeout=60.0, **fields):
        return self.wait(self.service.call_async(ComputeBasePlacements.Request(**fields)),
                         timeout, 'compute_base_placements')

    def good(self, **fields):
        """Plan the table with the fixed seed; the answer must be a plan."""
        # 3 minutes: the quick plan took 34 s with the shared 2-core machine at load 45.
        answer = self.call(timeout=180.0, cloud=points_to_cloud(table_points(), 'map'),
                           seed=GOOD_SEED, **fields)
        assert answer.error_code == Codes.NONE, answer.error_msg
        return answer

    def latched(self, kind=PlacementPlan, topic='placement_plan', qos=LATCHED, timeout=10.0):
        """Subscribe afresh (a late subscriber) and return the latched message, or None."""
        received = []
        subscription = self.node.create_subscription(kind, topic, received.append, qos)
        deadline = time.monotonic() + timeout
        while not received and time.monotonic() < deadline:
            time.sleep(0.02)
        self.node.destroy_subscription(subscription)
        return received[-1] if received else None


def plan_key(plan):
    """Make what identifies a plan comparable: poses, lifts, discs, coverage, seed."""
    return ([tuple(round(v, 9) for v in pose_yaw(p.pose)) for p in plan.placements],
            [round(p.lift_height, 9) for p in plan.placements],
            [list(p.disc_indices) for p in plan.placements], round(plan.coverage, 9),
            plan.seed, plan.reachability_map_hash)


@pytest.fixture(scope='module')
def planner(tmp_path_factory):
    node = start_planner(tmp_path_factory.mktemp('planner'))
    yield node
    assert node.stop() == 0, node.output()


@pytest.fixture(scope='module')
def client(planner):
    client = PlannerClient('reliability_client', planner)
    client.baseline = client.good()
    yield client
    client.close()


def assert_refused_and_serving(client, answer, code, fragments):
    """Check the case's answer, that the latched plan is the baseline, and a good plan."""
    try:
        assert answer.error_code == code, (answer.error_code, answer.error_msg)
        for fragment in fragments:
            assert fragment in answer.error_msg, answer.error_msg
        assert '\x1b' not in answer.error_msg and 'Traceback' not in answer.error_msg
        assert not answer.plan.placements and not answer.placements.poses
        latched = client.latched()
        assert latched is not None and plan_key(latched) == plan_key(client.baseline.plan)
    finally:
        # The node still plans; and the latched plan is the baseline again for the next case.
        assert plan_key(client.good().plan) == plan_key(client.baseline.plan)


def value_of(python_value) -> ParameterValue:
    """Make the ParameterValue ``ros2 param set`` sends for ``python_value`` (as its YAML)."""
    if isinstance(python_value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=python_value)
    if isinstance(python_value, str):
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=python_value)
    if isinstance(python_value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=python_value)
    if isinstance(python_value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=python_value)
    if python_value == []:        # `ros2 param set ... "[]"`: an empty bool array
        return ParameterValue(type=ParameterType.PARAMETER_BOOL_ARRAY, bool_array_value=[])
    if all(isinstance(v, str) for v in python_value):
        return ParameterValue(type=ParameterType.PARAMETER_STRING_ARRAY,
                              string_array_value=list(python_value))
    if all(isinstance(v, int) for v in python_value):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER_ARRAY,
                              integer_array_value=list(python_value))
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                          double_array_value=[float(v) for v in python_value])


class ParameterClient:
    """list, get and set the parameters of one node over ROS, as ``ros2 param`` does."""

    def __init__(self, client, node_name):
        self.client = client
        self.lister, self.getter, self.setter = (
            client.node.create_client(kind, f'/{node_name}/{service}') for kind, service in
            ((ListParameters, 'list_parameters'), (GetParameters, 'get_parameters'),
             (SetParameters, 'set_parameters')))
        for made in (self.lister, self.getter, self.setter):
            assert made.wait_for_service(timeout_sec=30)

    def names(self) -> list:
        return self.client.wait(self.lister.call_async(ListParameters.Request()), 10,
                                'list_parameters').result.names

    def values(self, names) -> list:
        return self.client.wait(self.getter.call_async(GetParameters.Request(names=names)),
                                10, 'get_parameters').values

    def get(self, name) -> ParameterValue:
        return self.values([name])[0]

    def set_value(self, name, value: ParameterValue):
        request = SetParameters.Request(parameters=[Parameter(name=name, value=value)])
        return self.client.wait(self.setter.call_async(request), 10,
                                'set_parameters').results[0]
