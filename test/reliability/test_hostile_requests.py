"""
Hostile requests and clouds, case by case, against the running planner_node.

Each case checks the error code, a message naming what was wrong and the bound, the
latched placement_plan unchanged, and a good request planned afterwards.
"""

import math
import time

from bpo_ros.nodes.conversions import arrays_to_polygon, points_to_cloud
from geometry_msgs.msg import Point32, Polygon
import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from .conftest import assert_refused_and_serving, Codes, GOOD_SEED, LATCHED, plan_key
from .conftest import table_points

pytestmark = pytest.mark.ros


def raw_cloud(data: bytes, names, datatype, offsets, step, count, bigendian=False):
    cloud = PointCloud2(header=Header(frame_id='map'), height=1, width=count,
                        point_step=step, row_step=step * count, is_bigendian=bigendian,
                        is_dense=False)
    cloud.fields = [PointField(name=n, offset=o, datatype=datatype, count=1)
                    for n, o in zip(names, offsets)]
    cloud.data = data
    return cloud


def float64_cloud(points):
    points = np.asarray(points, dtype='<f8')
    return raw_cloud(points.tobytes(), 'xyz', PointField.FLOAT64, (0, 8, 16), 24, len(points))


def float64_labelled_float32():
    cloud = float64_cloud(table_points())
    for field in cloud.fields:
        field.datatype = PointField.FLOAT32
    return cloud


def flagged_big_endian():
    cloud = points_to_cloud(table_points(), 'map')
    cloud.is_bigendian = True
    return cloud


def duplicate_field():
    # x, y, z, then a second "z" at the end: the last one used to win.
    points = np.column_stack([table_points(), np.full(6000, 9.0)]).astype('<f4')
    return raw_cloud(points.tobytes(), ['x', 'y', 'z', 'z'], PointField.FLOAT32,
                     (0, 4, 8, 12), 16, 6000)


def escaped_names():
    points = table_points().astype('<f4')
    return raw_cloud(points.tobytes(), ['\x1b[31mx', '\x1b[32my', '\x1b[0mz'],
                     PointField.FLOAT32, (0, 4, 8), 12, 6000)


def int16_cloud():
    points = (table_points() * 1000).astype('<i2')
    return raw_cloud(points.tobytes(), 'xyz', PointField.INT16, (0, 2, 4), 6, 6000)


def short_step():
    cloud = points_to_cloud(table_points(), 'map')
    cloud.point_step, cloud.row_step = 8, 8 * cloud.width
    return cloud


def too_wide_fixture():
    xs, ys = np.meshgrid(np.arange(0.0, 30.0, 0.02), np.arange(0.0, 0.2, 0.02))
    return points_to_cloud(np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.8)]),
                           'map')


def square(size, centre=(0.0, 0.0)):
    half = size / 2
    return np.array([[-half, -half], [half, -half], [half, half], [-half, half]]) + centre


def circle(radius, vertices):
    angles = np.linspace(0, 2 * math.pi, vertices, endpoint=False)
    return radius * np.column_stack([np.cos(angles), np.sin(angles)])


def huge_polygon(vertices):
    points = circle(3.0, vertices) + [0.0, -2.0]
    return [Polygon(points=[Point32(x=float(x), y=float(y)) for x, y in points])]


def cloud_case(make):
    return lambda: {'cloud': make()}


def keep_out_case(polygons):
    return lambda: {'keep_out': [arrays_to_polygon(np.asarray(p)) for p in polygons],
                    'cloud': points_to_cloud(table_points(), 'map')}


CASES = {
    # Requests.
    'min above max': (lambda: {'min_placements': 3, 'max_placements': 2},
                      Codes.INVALID_REQUEST, ['min_placements = 3 > max_placements = 2']),
    'max placements out of range': (lambda: {'max_placements': 7}, Codes.INVALID_REQUEST,
                                    ['planning.max_placements = 7', '[1, 6]']),
    'unknown policy': (lambda: {'selection_policy': 'cheapest'}, Codes.INVALID_REQUEST,
                       ["'cheapest'", 'max_coverage, min_time, knee']),
    'coverage above one': (lambda: {'target_coverage': 1.5}, Codes.INVALID_REQUEST,
                           ['planning.target_coverage = 1.5', '[0.01, 1.0]']),
    # Keep-out polygons.
    'keep-out of two vertices': (keep_out_case([[[0, 0], [1, 1]]]), Codes.INVALID_REQUEST,
                                 ['keep-out polygon 0 has shape (2, 2)', '3 or more']),
    'keep-out crossing itself': (keep_out_case([[[0, 0], [1, 1], [1, 0], [0, 1]]]),
                                 Codes.INVALID_REQUEST,
                                 ['keep-out polygon 0 crosses itself', 'simple polygon']),
    'keep-out with NaN': (keep_out_case([[[0, 0], [1, math.nan], [1, 1]]]),
                          Codes.INVALID_REQUEST, ['keep-out polygon 0 has a non-finite']),
    'keep-out of zero area': (keep_out_case([[[0, 0], [1, 1], [2, 2]]]),
                              Codes.INVALID_REQUEST, ['keep-out polygon 0 has zero area']),
    'too many keep-out polygons': (keep_out_case([square(0.05, (x, 3.0)) for x in range(65)]),
                                   Codes.INVALID_REQUEST,
                                   ['keep_out has 65 polygons', 'at most 64']),
    'too many vertices in all': (keep_out_case([circle(0.1, 256) + [x, 3.0]
                                                for x in range(5)]),
                                 Codes.INVALID_REQUEST,
                                 ['keep_out has 1280 vertices in all', 'at most 1024']),
    'a keep-out of a million vertices': (lambda: {'keep_out': huge_polygon(10 ** 6),
                                                  'cloud': points_to_cloud(table_points(),
                                                                           'map')},
                                         Codes.INVALID_REQUEST,
                                         ['keep-out polygon 0 has 1000000 vertices',
                                          'at most 256']),
    'a keep-out covering everything': (keep_out_case([circle(50.0, 256)]),
                                       Codes.NO_FAVOURED_PLACEMENT,
                                       ['no favoured base placement', '0 collision-free']),
    # Finite but wrong clouds.
    'float64 labelled FLOAT32': (cloud_case(float64_labelled_float32), Codes.INVALID_CLOUD,
                                 ['coordinates up to', 'expected metres within +-10000 m',
                                  'float64 data labelled FLOAT32']),
    'little-endian flagged big-endian': (cloud_case(flagged_big_endian), Codes.INVALID_CLOUD,
                                         ['coordinates up to', 'wrong byte order']),
    'coordinates of 1e30': (cloud_case(lambda: float64_cloud(table_points() * 1e30)),
                            Codes.INVALID_CLOUD, ['coordinates up to 7.57e+29 m',
                                                  '+-10000 m']),
    'a field named twice': (cloud_case(duplicate_field), Codes.INVALID_CLOUD,
                            ['names field(s) z more than once']),
    'terminal escapes in field names': (cloud_case(escaped_names), Codes.INVALID_CLOUD,
                                        ['needs float32 or float64 fields x, y, z',
                                         '?[31mx:float32']),
    'int16 coordinates': (cloud_case(int16_cloud), Codes.INVALID_CLOUD,
                          ['x:int16, y:int16, z:int16']),
    'point_step shorter than the fields': (cloud_case(short_step), Codes.INVALID_CLOUD,
                                           ['point_step 8 is shorter than its fields (12']),
    'all NaN': (cloud_case(lambda: points_to_cloud(np.full((500, 3), np.nan), 'map')),
                Codes.INVALID_CLOUD, ['no finite point (all 500']),
    'a fixture 30 m long': (cloud_case(too_wide_fixture), Codes.INVALID_CLOUD,
                            ['spans 30.0 x 0.2 x 0.0 m', 'at most 20 m']),
}


@pytest.mark.parametrize('name', list(CASES))
def test_a_hostile_request_is_refused_and_the_node_serves_on(client, name):
    make, code, fragments = CASES[name]
    fields = make()
    started = time.monotonic()
    answer = client.call(timeout=60, seed=GOOD_SEED, **fields)
    took = time.monotonic() - started
    assert took < 10.0, f'{name}: answered after {took:.1f} s'
    assert_refused_and_serving(client, answer, code, fragments)


def test_stray_points_20_m_away_do_not_change_the_plan(client):
    stray = np.random.default_rng(3).normal([20.0, 0.0, 0.8], 0.05, (60, 3))
    started = time.monotonic()
    answer = client.call(cloud=points_to_cloud(np.vstack([table_points(), stray]), 'map'),
                         seed=GOOD_SEED)
    assert answer.error_code == Codes.NONE, answer.error_msg
    assert time.monotonic() - started < 3 * max(t.duration for t in client.baseline.timings) + 5
    assert plan_key(answer.plan) == plan_key(client.baseline.plan)


def test_a_copy_of_the_fixture_kilometres_away_is_left_out(client):
    far = table_points((5000.0, 3000.0, 0.0))[::2]
    answer = client.call(cloud=points_to_cloud(np.vstack([table_points(), far]), 'map'),
                         seed=GOOD_SEED)
    assert answer.error_code == Codes.NONE, answer.error_msg
    assert plan_key(answer.plan) == plan_key(client.baseline.plan)
    assert all(abs(d.centre.x) < 1.0 for d in answer.plan.discs)


def test_empty_and_nan_clouds_on_target_cloud_keep_the_last_good_one(client):
    publisher = client.node.create_publisher(PointCloud2, 'target_cloud', LATCHED)
    publisher.publish(points_to_cloud(table_points(), 'map'))
    deadline = time.monotonic() + 20
    while client.call(seed=GOOD_SEED).error_code == Codes.NO_CLOUD:
        assert time.monotonic() < deadline, 'the good cloud never arrived'
        time.sleep(0.2)
    for bad in (points_to_cloud(np.full((300, 3), np.nan), 'map'),
                points_to_cloud(np.empty((0, 3)), 'map'), float64_labelled_float32()):
        publisher.publish(bad)
        time.sleep(1.0)
        answer = client.call(seed=GOOD_SEED)          # no cloud: the last good one
        assert answer.error_code == Codes.NONE, answer.error_msg
        assert plan_key(answer.plan) == plan_key(client.baseline.plan)
    client.node.destroy_publisher(publisher)
