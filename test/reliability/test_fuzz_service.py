"""
Seeded fuzzing of the running service: random PointCloud2 headers, payloads and requests.

Hypothesis (derandomised: the same examples every run) builds requests two ways: raw
clouds whose header, fields and bytes are drawn independently (what a broken driver
sends), and clouds packed consistently from drawn points, scales, NaN holes, float types,
byte orders and layouts (what reaches the planning core). Every request must be answered,
never with INTERNAL_ERROR or terminal escapes, the node's resident memory must stay within
a bound, and afterwards the node still plans the good request.
"""

import math
import re
import time

from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.nodes.conversions import points_to_cloud
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point32, Polygon
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from .conftest import Codes, plan_key, table_points

pytestmark = pytest.mark.ros
EXAMPLES = 75
#: How much the node's peak resident memory may grow over the fuzzing [MB]; the largest
#: cloud drawn is about 100 kB, a planning of the quick problem a few hundred MB at most.
PEAK_GROWTH_MB = 600
#: Terminal escapes and control characters other than tab and newline.
CONTROL = re.compile(r'[\x00-\x08\x0b-\x1f\x7f]')
FRAMES = st.sampled_from(['map', '', 'camera_link', '/map', 'map ', '\x1b[31mmap',
                          'odom', 'x' * 300])
NAMES = st.sampled_from(['x', 'y', 'z', 'rgb', 'intensity', 'X', '', 'x\x00', '\x1b[0mz'])


def stamps():
    return st.builds(Time, sec=st.integers(-2 ** 31, 2 ** 31 - 1),
                     nanosec=st.integers(0, 2 ** 32 - 1))


@st.composite
def raw_clouds(draw):
    """Draw a header, fields and bytes independently: sizes that rarely agree."""
    fields = draw(st.lists(st.builds(PointField, name=NAMES, offset=st.integers(0, 70),
                                     datatype=st.integers(0, 12), count=st.integers(0, 4)),
                           max_size=6))
    width = draw(st.one_of(st.integers(0, 400), st.sampled_from([10 ** 6, 5_000_001,
                                                                 2 ** 32 - 1])))
    height = draw(st.one_of(st.integers(0, 3), st.sampled_from([10 ** 5, 2 ** 32 - 1])))
    step = draw(st.integers(0, 80))
    row_step = draw(st.one_of(st.just(width * step % 2 ** 32), st.integers(0, 2 ** 32 - 1)))
    data = draw(st.binary(max_size=8192))
    return PointCloud2(header=Header(frame_id=draw(FRAMES), stamp=draw(stamps())),
                       height=height, width=width, fields=fields,
                       is_bigendian=draw(st.booleans()), point_step=step, row_step=row_step,
                       data=data, is_dense=draw(st.booleans()))


@st.composite
def packed_clouds(draw):
    """Draw points and pack them consistently (any float type, byte order, padding)."""
    count = draw(st.integers(0, 3000))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    shape = draw(st.sampled_from(['plane', 'line', 'point', 'blob', 'two planes']))
    size = draw(st.sampled_from([0.0, 1e-3, 0.3, 1.0, 5.0, 25.0, 1e4, 1e30]))
    centre = draw(st.sampled_from([(0, 0, 0.75), (0, 0, 3.0), (2, 0, 0.5), (1e3, 0, 0)]))
    unit = rng.uniform(-0.5, 0.5, (count, 3))
    if shape == 'plane':
        unit[:, 2] *= 0.005
    elif shape == 'line':
        unit[:, 1:] = 0.0
    elif shape == 'point':
        unit[:] = 0.0
    elif shape == 'two planes':
        unit[:, 2] *= 0.005
        unit[::2, 0] += 40.0
    points = np.asarray(centre, dtype=float) + size * unit
    holes = draw(st.sampled_from([0.0, 0.1, 1.0]))
    points[rng.random(count) < holes] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    kind = draw(st.sampled_from([('f4', PointField.FLOAT32), ('f8', PointField.FLOAT64),
                                 ('f8', PointField.FLOAT32), ('i2', PointField.INT16)]))
    big = draw(st.booleans())
    flagged = big if draw(st.integers(0, 3)) else not big       # now and then the wrong flag
    item = int(kind[0][1])
    padding = draw(st.sampled_from([0, 4, 12]))
    order = draw(st.permutations([0, 1, 2]))
    step = 3 * item + padding
    record = np.zeros(count, dtype=np.dtype({
        'names': [f'c{i}' for i in range(3)], 'itemsize': step,
        'formats': [('>' if big else '<') + kind[0]] * 3,
        'offsets': [order[i] * item for i in range(3)]}))
    with np.errstate(invalid='ignore', over='ignore'):
        for i in range(3):
            record[f'c{i}'] = points[:, i]
    height = draw(st.sampled_from([1, 2])) if count % 2 == 0 and count else 1
    width = count // height
    fields = [PointField(name='xyz'[i], offset=order[i] * item, datatype=kind[1], count=1)
              for i in range(3)]
    return PointCloud2(header=Header(frame_id=draw(FRAMES), stamp=draw(stamps())),
                       height=height, width=width, fields=fields, is_bigendian=flagged,
                       point_step=step, row_step=step * width, data=record.tobytes(),
                       is_dense=holes == 0.0)


def polygons():
    vertex = st.builds(Point32, x=st.floats(width=32), y=st.floats(width=32),
                       z=st.floats(width=32))
    return st.lists(st.builds(Polygon, points=st.lists(vertex, max_size=6)), max_size=3)


@st.composite
def requests(draw):
    """
    Draw ('cloud', a request with a drawn cloud) or ('fields', drawn fields, the table).

    Clouds come with the node's defaults for everything else (a drawn field out of range
    would be refused before the cloud is read); fields come with a good cloud.
    """
    if draw(st.integers(0, 3)):
        return 'cloud', ComputeBasePlacements.Request(
            cloud=draw(st.one_of(raw_clouds(), packed_clouds())),
            seed=draw(st.integers(0, 2 ** 32 - 1)), omit_pareto_front=True)
    return 'fields', ComputeBasePlacements.Request(
        cloud=points_to_cloud(table_points(), 'map'),
        keep_out=draw(st.one_of(st.just([]), polygons())),
        min_placements=draw(st.integers(0, 8)), max_placements=draw(st.integers(0, 8)),
        selection_policy=draw(st.sampled_from(['', 'max_coverage', 'min_time', 'knee',
                                               'cheapest', '\x1b[2J'])),
        target_coverage=draw(st.one_of(st.just(0.0), st.floats(0.01, 1.0),
                                       st.floats(allow_nan=True, allow_infinity=True))),
        seed=draw(st.integers(0, 2 ** 32 - 1)), skip_fine_tuning=draw(st.booleans()),
        omit_pareto_front=draw(st.booleans()))


def memory_mb(pid: int) -> dict:
    """Read the resident and peak resident memory of a process from /proc [MB]."""
    fields = dict(line.split(':', 1) for line in
                  open(f'/proc/{pid}/status').read().splitlines() if ':' in line)
    return {key: int(fields[key].split()[0]) / 1024 for key in ('VmRSS', 'VmHWM')}


def test_random_requests_are_answered_without_internal_errors(planner, client):
    pid = planner.process.pid
    before = memory_mb(pid)
    seen = []

    @settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(drawn=requests())
    def one(drawn):
        kind, request = drawn
        started = time.monotonic()
        answer = client.wait(client.service.call_async(request), 300,
                             f'example {len(seen)}')
        seen.append((kind, answer.error_code, time.monotonic() - started))
        assert answer.error_code != Codes.INTERNAL_ERROR, answer.error_msg
        assert answer.error_code != Codes.NONE or answer.plan.placements, 'an empty plan'
        assert not CONTROL.search(answer.error_msg), repr(answer.error_msg)
        peak = memory_mb(pid)['VmHWM']
        assert peak - before['VmHWM'] < PEAK_GROWTH_MB, \
            f'peak RSS {peak:.0f} MB, {before["VmHWM"]:.0f} MB before the fuzzing'

    one()
    clouds = [code for kind, code, _ in seen if kind == 'cloud']
    fields = [code for kind, code, _ in seen if kind == 'fields']
    print(f'{len(seen)} examples: {len(clouds)} clouds (codes {sorted(set(clouds))}), '
          f'{len(fields)} field sets (codes {sorted(set(fields))}); slowest '
          f'{max(t for _, _, t in seen):.1f} s; RSS {before["VmRSS"]:.0f} -> '
          f'{memory_mb(pid)["VmRSS"]:.0f} MB, peak {memory_mb(pid)["VmHWM"]:.0f} MB')
    assert len(clouds) >= 50, len(clouds)
    # The examples reach past the converter and the request checks: clouds refused for
    # their layout and for their content, requests refused and planned.
    assert {Codes.INVALID_CLOUD, Codes.NONE, Codes.INVALID_REQUEST} <= set(clouds + fields)
    assert len(set(clouds)) >= 3, clouds
    assert planner.process.poll() is None
    client.baseline = client.good()
    assert plan_key(client.latched()) == plan_key(client.baseline.plan)
