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


def header_only(width, height, data_bytes, row_step=None):
    """Make x, y, z float32 fields whose header sizes disagree with the data."""
    cloud = raw_cloud(bytes(data_bytes), 'xyz', PointField.FLOAT32, (0, 4, 8), 12, width)
    cloud.height, cloud.row_step = height, 12 * width if row_step is None else row_step
    return cloud


def only_x_and_y():
    points = table_points()[:, :2].astype('<f4')
    return raw_cloud(points.tobytes(), 'xy', PointField.FLOAT32, (0, 4), 8, len(points))


def half_floats():
    # float16 has no PointField datatype: a writer labels it UINT16 or an unknown code.
    points = table_points().astype('<f2')
    cloud = raw_cloud(points.tobytes(), 'xyz', PointField.UINT16, (0, 2, 4), 6, len(points))
    cloud.fields[2].datatype = 9
    return cloud


def in_frame(frame, points=None, stamp_offset_s=0.0):
    """Make the table (or ``points``) in ``frame``, stamped now + ``stamp_offset_s``."""
    cloud = points_to_cloud(table_points() if points is None else points, frame)
    if stamp_offset_s:
        stamp = time.time() + stamp_offset_s
        cloud.header.stamp.sec, cloud.header.stamp.nanosec = int(stamp), int(stamp % 1 * 1e9)
    return cloud


def identical_points():
    return points_to_cloud(np.tile([[0.1, 0.2, 0.75]], (6000, 1)), 'map')


def collinear_points():
    along = np.linspace(-0.5, 0.5, 6000)
    return points_to_cloud(np.column_stack([along, 0.3 * along, np.full(6000, 0.75)]), 'map')


def organised_with_holes():
    """Make the table as a 60 x 100 organised cloud with a tenth of the points NaN."""
    points = table_points().astype('<f4')
    points[np.random.default_rng(5).random(len(points)) < 0.1] = np.nan
    cloud = points_to_cloud(points, 'map')
    cloud.height, cloud.width, cloud.row_step, cloud.is_dense = 60, 100, 1200, False
    return cloud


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
    'negative coverage': (lambda: {'target_coverage': -0.5}, Codes.INVALID_REQUEST,
                          ['planning.target_coverage = -0.5', '[0.01, 1.0]']),
    'NaN coverage': (lambda: {'target_coverage': math.nan}, Codes.INVALID_REQUEST,
                     ['planning.target_coverage = nan', 'expected a finite number']),
    'a policy with terminal escapes': (lambda: {'selection_policy': '\x1b[2Jcheapest'},
                                       Codes.INVALID_REQUEST,
                                       ['cheapest', 'max_coverage, min_time, knee']),
    'no cloud at all': (lambda: {}, Codes.NO_CLOUD,
                        ['the request has none', 'nothing was received on target_cloud',
                         'default_cloud parameter is empty']),
    'a fixture out of reach (3 m up)': (
        cloud_case(lambda: points_to_cloud(table_points((0.0, 0.0, 2.25)), 'map')),
        Codes.NO_FAVOURED_PLACEMENT, ['no favoured base placement']),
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
    'all infinite': (cloud_case(lambda: points_to_cloud(np.full((500, 3), np.inf), 'map')),
                     Codes.INVALID_CLOUD, ['no finite point (all 500']),
    'float64 coordinates of 1e300': (cloud_case(lambda: float64_cloud(table_points() * 1e300)),
                                     Codes.INVALID_CLOUD, ['coordinates up to 7.57e+299 m',
                                                           '+-10000 m']),
    'zero points but data': (cloud_case(lambda: header_only(0, 1, b'\0' * 120)),
                             Codes.INVALID_CLOUD, ['the cloud is empty']),
    'more rows than data': (cloud_case(lambda: header_only(100, 3, b'\0' * 1200)),
                            Codes.INVALID_CLOUD, ['header says 3 rows x 1200 bytes = 3600',
                                                  'data has 1200']),
    'row_step shorter than a row': (cloud_case(lambda: header_only(100, 1, b'\0' * 1200,
                                                                   row_step=600)),
                                    Codes.INVALID_CLOUD,
                                    ['row_step 600 < width 100 x point_step 12']),
    'a million points announced, 12 bytes sent': (
        cloud_case(lambda: header_only(10 ** 6, 1, b'\0' * 12)), Codes.INVALID_CLOUD,
        ['12000000 bytes, but data has 12']),
    'no z field': (cloud_case(only_x_and_y), Codes.INVALID_CLOUD,
                   ['needs float32 or float64 fields x, y, z', 'x:float32, y:float32']),
    'float16 coordinates': (cloud_case(half_floats), Codes.INVALID_CLOUD,
                            ['x:uint16, y:uint16, z:9']),
    'identical points': (cloud_case(identical_points), Codes.INVALID_CLOUD,
                         ['all 6000 points are at (0.1, 0.2, 0.75)',
                          'expected the points of a surface']),
    'collinear points': (cloud_case(collinear_points), Codes.INVALID_CLOUD,
                         ['the surface is degenerate', 'not a line']),
    'an unknown frame': (cloud_case(lambda: in_frame('camera_link')), Codes.TRANSFORM_FAILED,
                         ["'camera_link'", "'map'"]),
    'a future stamp in another frame': (
        cloud_case(lambda: in_frame('camera_link', stamp_offset_s=3600.0)),
        Codes.INVALID_CLOUD, ["frame 'camera_link' is stamped",
                              's ahead of the node clock (', 'expected at most 1 s ahead']),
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


def largest_keep_outs(standing):
    """
    Make the largest keep-outs a request may carry, where the baseline plan's bases stand.

    64 polygons of 16 vertices (1024 in all) on an 8 x 8 grid, one centred on the first
    placement; 4 polygons of 256 vertices, the first on that placement too.
    """
    offsets = np.arange(-3, 5) * 0.1
    return {
        '64 polygons, 1024 vertices': [circle(0.04, 16) + standing + [dx, dy]
                                       for dx in offsets for dy in offsets],
        '4 polygons of 256 vertices': [circle(0.1, 256) + standing + [dx, 0.0]
                                       for dx in (0.0, 0.3, 0.6, 0.9)],
    }


@pytest.mark.parametrize('name', ['64 polygons, 1024 vertices', '4 polygons of 256 vertices'])
def test_the_largest_allowed_keep_out_plans_in_about_the_time_of_none(client, name):
    first = client.baseline.plan.placements[0].pose.position
    polygons = largest_keep_outs(np.array([first.x, first.y]))[name]
    assert sum(map(len, polygons)) <= 1024 and len(polygons) <= 64
    # Before the keep-out was bounded and vectorised, 50 triangles took 38.5 s instead of
    # 0.8 s: the bound is relative to a plan without one, measured just before.
    started = time.monotonic()
    client.good()
    without = time.monotonic() - started
    started = time.monotonic()
    answer = client.call(timeout=120, seed=GOOD_SEED, **keep_out_case(polygons)())
    took = time.monotonic() - started
    assert answer.error_code == Codes.NONE, answer.error_msg
    assert took < 3 * without + 5, (took, without)
    assert answer.plan.coverage > 0.9
    # No base centre in a keep-out polygon (a distance to each circle's centre: independent
    # of the node's footprint test); the baseline's first one was in one.
    centres = np.array([polygon.mean(axis=0) for polygon in polygons])
    radius = np.linalg.norm(polygons[0][0] - centres[0])
    for placement in answer.plan.placements:
        here = np.array([placement.pose.position.x, placement.pose.position.y])
        assert np.linalg.norm(centres - here, axis=1).min() > radius, (name, here)
    assert plan_key(client.latched()) == plan_key(answer.plan)
    assert plan_key(client.good().plan) == plan_key(client.baseline.plan)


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


def test_a_future_stamp_in_the_planning_frame_changes_nothing(client):
    # No transform is needed: the fixture does not move, so its stamp is not used.
    answer = client.call(cloud=in_frame('map', stamp_offset_s=3600.0), seed=GOOD_SEED)
    assert answer.error_code == Codes.NONE, answer.error_msg
    assert plan_key(answer.plan) == plan_key(client.baseline.plan)


def test_an_organised_cloud_with_nan_holes_is_planned(client):
    try:
        answer = client.call(cloud=organised_with_holes(), seed=GOOD_SEED)
        assert answer.error_code == Codes.NONE, answer.error_msg
        assert answer.plan.coverage > 0.9
        assert abs(len(answer.plan.discs) - len(client.baseline.plan.discs)) <= 0.1 * len(
            client.baseline.plan.discs)
    finally:
        assert plan_key(client.good().plan) == plan_key(client.baseline.plan)


def node_memory_mb(pid):
    fields = dict(line.split(':', 1) for line in
                  open(f'/proc/{pid}/status').read().splitlines() if ':' in line)
    return {key: int(fields[key].split()[0]) / 1024 for key in ('VmRSS', 'VmHWM')}


#: The 5 M-point request: at most this long [s] (measured 26 s on the loaded 2-core
#: machine) and at most this much above the node's resident memory before it [MB]
#: (measured +640 MB: the 60 MB message, float64 copies of it, the thinning).
BIG_CLOUD_S = 90.0
BIG_CLOUD_PEAK_MB = 1024.0


def test_five_million_points_are_thinned_within_bounded_time_and_memory(planner, client):
    rng = np.random.default_rng(1)
    count = 5_000_000
    points = np.column_stack([rng.uniform(-0.5, 0.5, count), rng.uniform(-0.3, 0.3, count),
                              0.75 + rng.normal(0, 0.002, count)])
    over = points_to_cloud(np.zeros((count + 1, 3)), 'map')
    answer = client.call(cloud=over, seed=GOOD_SEED, timeout=60)
    del over
    assert_refused_and_serving(client, answer, Codes.INVALID_CLOUD,
                               ['PointCloud2 has 5000001 points', 'at most 5000000'])
    cloud = points_to_cloud(points, 'map')
    del points
    before = node_memory_mb(planner.process.pid)
    started = time.monotonic()
    try:
        answer = client.call(cloud=cloud, seed=GOOD_SEED, timeout=BIG_CLOUD_S,
                             omit_pareto_front=True)
        took = time.monotonic() - started
        peak = node_memory_mb(planner.process.pid)['VmHWM']
        stages = [(t.stage, round(t.duration, 2)) for t in answer.timings]
        print(f'5 M points: {took:.1f} s, node RSS {before["VmRSS"]:.0f} MB before, peak '
              f'{peak:.0f} MB, timings {stages}')
        assert answer.error_code == Codes.NONE, answer.error_msg
        assert 0.9 < answer.plan.coverage and len(answer.plan.discs) > 100
        assert peak - before['VmRSS'] < BIG_CLOUD_PEAK_MB, (peak, before)
    finally:
        assert plan_key(client.good().plan) == plan_key(client.baseline.plan)
