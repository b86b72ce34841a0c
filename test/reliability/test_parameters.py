"""Parameters with holes are refused with the reason; every parameter has a value."""

import math

import pytest
from rcl_interfaces.msg import ParameterType

from .conftest import ParameterClient, plan_key, value_of

pytestmark = pytest.mark.ros
INF = math.inf


@pytest.fixture(scope='module')
def parameters(client):
    return ParameterClient(client, 'planner_node')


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
def test_a_bad_parameter_is_refused_with_the_reason(client, parameters, case):
    name, value, fragments = REFUSED[case]
    before = parameters.get(name)
    result = parameters.set_value(name, value_of(value))
    assert not result.successful
    for fragment in fragments:
        assert fragment in result.reason, result.reason
    assert parameters.get(name) == before
    assert plan_key(client.latched()) == plan_key(client.baseline.plan)
    assert plan_key(client.good().plan) == plan_key(client.baseline.plan)


def test_every_parameter_has_a_value_and_an_empty_list_can_be_set_back(client, parameters):
    names = parameters.names()
    values = parameters.values(names)
    unset = [n for n, v in zip(names, values) if v.type == ParameterType.PARAMETER_NOT_SET]
    assert not unset, f'declared without a value (ros2 param dump skips them): {unset}'
    by_name = dict(zip(names, values))
    assert by_name['surface.region_of_interest'].type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert list(by_name['surface.region_of_interest'].double_array_value) == []
    # Set a list, then back to empty as the CLI sends it (an empty bool array).
    for value in ([-2, -2, 2, 2], [-0.9, -0.5, 0.0, 0.9, 0.5, 1.0], []):
        name = 'placements.region' if len(value) == 4 else 'surface.region_of_interest'
        assert parameters.set_value(name, value_of(value)).successful, value
    assert parameters.set_value('surface.region_of_interest', value_of([])).successful
    assert parameters.set_value('placements.region',
                                value_of([-1.4, -1.2, 1.4, 1.2])).successful
    assert plan_key(client.good().plan) == plan_key(client.baseline.plan)
