"""Parameters with holes are refused with the reason; every parameter has a value."""

import math

import pytest
from rcl_interfaces.msg import Parameter, ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters

from .conftest import plan_key, value_of

pytestmark = pytest.mark.ros
INF = math.inf


def service(client, kind, name):
    made = client.node.create_client(kind, f'/planner_node/{name}')
    assert made.wait_for_service(timeout_sec=10)
    return made


def set_parameter(client, name, python_value):
    request = SetParameters.Request(parameters=[Parameter(name=name,
                                                          value=value_of(python_value))])
    return client.wait(service(client, SetParameters, 'set_parameters').call_async(request),
                       10, 'set_parameters').results[0]


def get_parameters(client, names):
    request = GetParameters.Request(names=names)
    return client.wait(service(client, GetParameters, 'get_parameters').call_async(request),
                       10, 'get_parameters').values


REFUSED = {
    'region of interest with infinities': (
        'surface.region_of_interest', [-INF, -1.0, 0.0, INF, 1.0, 2.0],
        ['surface.region_of_interest box', 'not finite', '10000 m']),
    'exclusion box with NaN': ('surface.exclusion_boxes', [0.0, 0.0, 0.0, math.nan, 1.0, 1.0],
                               ['exclusion_boxes box']),
    'normal hint with an infinity': ('surface.normal_hint', [0.0, INF, 1.0], ['normal_hint']),
    'empty planning frame': ('planning_frame', '', ["planning_frame = ''",
                                                    'expected a frame id']),
    'planning frame with a leading slash': ('planning_frame', '/map', ["'/map'",
                                                                       'no leading /']),
    'a huge candidate region': ('placements.region', [-1e4, -1e4, 1e4, 1e4],
                                ['placements.region', 'candidate placements',
                                 'expected at most 200000']),
    'an infinite candidate region': ('placements.region', [-INF, -INF, INF, INF],
                                     ['placements.region', 'expected at most 200000']),
    'a region of three numbers': ('placements.region', [0.0, 0.0, 1.0],
                                  ['placements.region has 3 numbers', 'multiple of 4']),
    'a text for a list': ('surface.normal_hint', 'up', ["'up'", 'expected a list of numbers']),
    'a zero disc radius': ('surface.disc_radius_m', 0.0, ['surface.disc_radius_m out of range',
                                                          'Min: 0.005']),
    'min above max placements': ('planning.min_placements', 5, ['max_placements']),
    'an unknown policy': ('planning.selection_policy', 'cheapest', ["'cheapest'"]),
    'one outlier neighbour (every point dropped)': (
        'surface.outlier_neighbours', 1, ['surface.outlier_neighbours = 1',
                                          'open3d counts a point as its own neighbour']),
}


@pytest.mark.parametrize('case', list(REFUSED))
def test_a_bad_parameter_is_refused_with_the_reason(client, case):
    name, value, fragments = REFUSED[case]
    before = get_parameters(client, [name])[0]
    result = set_parameter(client, name, value)
    assert not result.successful
    for fragment in fragments:
        assert fragment in result.reason, result.reason
    assert get_parameters(client, [name])[0] == before
    assert plan_key(client.latched()) == plan_key(client.baseline.plan)
    assert plan_key(client.good().plan) == plan_key(client.baseline.plan)


def test_every_parameter_has_a_value_and_an_empty_list_can_be_set_back(client):
    request = ListParameters.Request()
    names = client.wait(service(client, ListParameters, 'list_parameters').call_async(request),
                        10, 'list_parameters').result.names
    values = get_parameters(client, names)
    unset = [n for n, v in zip(names, values) if v.type == ParameterType.PARAMETER_NOT_SET]
    assert not unset, f'declared without a value (ros2 param dump skips them): {unset}'
    by_name = dict(zip(names, values))
    assert by_name['surface.region_of_interest'].type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert list(by_name['surface.region_of_interest'].double_array_value) == []
    # Set a list, then back to empty as the CLI sends it (an empty bool array).
    for value in ([-2, -2, 2, 2], [-0.9, -0.5, 0.0, 0.9, 0.5, 1.0], []):
        name = 'placements.region' if len(value) == 4 else 'surface.region_of_interest'
        assert set_parameter(client, name, value).successful, value
    assert set_parameter(client, 'surface.region_of_interest', []).successful
    assert set_parameter(client, 'placements.region', [-1.4, -1.2, 1.4, 1.2]).successful
    assert plan_key(client.good().plan) == plan_key(client.baseline.plan)
