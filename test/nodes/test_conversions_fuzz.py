"""
Random PointCloud2 headers and payloads at the converter (hypothesis, derandomised).

Every message either reads back as the finite points a plain struct decoder finds in it,
or is refused with a CloudError that says why; nothing else escapes, and the converter
never allocates more than a small multiple of the payload it was given.
"""

import math
import struct
import time
import tracemalloc

from bpo_ros.core.errors import CloudError
from bpo_ros.nodes.conversions import cloud_to_points, MAX_CLOUD_POINTS
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2, PointField

UINT32 = 2 ** 32 - 1
SIZES = {PointField.INT8: 1, PointField.UINT8: 1, PointField.INT16: 2, PointField.UINT16: 2,
         PointField.INT32: 4, PointField.UINT32: 4, PointField.FLOAT32: 4,
         PointField.FLOAT64: 8}
STRUCT = {PointField.FLOAT32: 'f', PointField.FLOAT64: 'd'}
#: Values worth packing: ordinary metres, NaN, infinities, huge and tiny finite numbers.
SPECIAL = [0.0, -0.0, 1.5, -2.25, math.nan, math.inf, -math.inf, 1e30, -1e300, 3.4e38,
           1e-40, 5e-324]

FIELD_NAMES = st.sampled_from(['intensity'] * 4 + ['rgb'] * 4 + ['X', 'x ', '', 'z\x1b[2J',
                                                                 'x', 'y', 'z'])


@st.composite
def fields(draw):
    """x, y, z (usually float, sometimes not), extras, now and then a name twice."""
    chosen = []
    offset = 0
    for name in ['x', 'y', 'z']:
        if draw(st.integers(0, 39)) == 0:
            continue                              # a missing axis
        datatype = draw(st.sampled_from([PointField.FLOAT32] * 24 + [PointField.FLOAT64] * 16
                                        + [PointField.INT32, PointField.UINT8, 0, 9, 200]))
        count = draw(st.sampled_from([1] * 40 + [0, 2]))
        if draw(st.integers(0, 19)) == 0:
            offset = draw(st.sampled_from([0, 1, 3, 7, 1000, UINT32 - 8]))   # odd or huge
        chosen.append(PointField(name=name, offset=offset, datatype=datatype, count=count))
        offset += SIZES.get(datatype, 4)
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 2, 3]))):
        datatype = draw(st.sampled_from(list(SIZES)))
        chosen.append(PointField(name=draw(FIELD_NAMES), offset=offset, datatype=datatype,
                                 count=1))
        offset += SIZES[datatype]
    return draw(st.permutations(chosen))


@st.composite
def clouds(draw):
    cloud = PointCloud2()
    cloud.fields = draw(fields())
    widest = max([f.offset + SIZES.get(f.datatype, 4) for f in cloud.fields] or [0])
    honest = draw(st.integers(0, 5)) > 0         # sizes that agree, most of the time
    cloud.height = draw(st.sampled_from([1] * 6 + [0, 2, 3, 7]))
    cloud.width = draw(st.integers(0, 12))
    cloud.point_step = widest + draw(st.sampled_from([0, 0, 0, 1, 4, 13]))
    cloud.row_step = cloud.width * cloud.point_step + draw(st.sampled_from([0, 0, 0, 3]))
    cloud.is_bigendian = draw(st.booleans())
    cloud.is_dense = draw(st.booleans())
    if not honest:
        for name in draw(st.sets(st.sampled_from(['width', 'height', 'point_step',
                                                  'row_step']), min_size=1)):
            setattr(cloud, name, draw(st.sampled_from(
                [0, 1, 3, 11, 10 ** 5, 10 ** 9, UINT32, MAX_CLOUD_POINTS + 1])))
    size = cloud.height * cloud.row_step
    if size > 100_000:
        size = draw(st.integers(0, 4096))         # a header that promises more than it has
    else:
        size += draw(st.sampled_from([0] * 12 + [-1, 1, 64]))
    size = max(size, 0)
    payload = bytearray(draw(st.binary(min_size=min(size, 64), max_size=min(size, 64))))
    payload = (payload * (size // max(len(payload), 1) + 1))[:size] if payload else \
        bytearray(size)
    # Real numbers at x, y, z of some points (random bytes alone are rarely finite floats).
    order = '>' if cloud.is_bigendian else '<'
    by_name = {f.name: f for f in cloud.fields}
    if cloud.point_step:
        for index in range(min(size // cloud.point_step, 40)):
            for axis in 'xyz':
                field = by_name.get(axis)
                if field is None or field.datatype not in STRUCT:
                    continue
                at = index * cloud.point_step + field.offset
                if at + SIZES[field.datatype] <= size:
                    value = draw(st.sampled_from(SPECIAL) | st.floats(-50, 50))
                    code = STRUCT[field.datatype]
                    if code == 'f' and not abs(value) <= 3.4e38:
                        value = math.copysign(math.inf, value) if value == value else value
                    struct.pack_into(order + code, payload, at, value)
    cloud.data = bytes(payload)
    return cloud


def expected_points(cloud):
    """
    Apply the spec as plain loops: None if the cloud must be refused, else its finite points.

    Refused: a field name twice, x/y/z missing or not one float each, a point_step shorter
    than x/y/z, a row_step shorter than a row, data shorter than the header says, more than
    MAX_CLOUD_POINTS points.
    """
    names = [f.name for f in cloud.fields]
    if len(set(names)) != len(names):
        return None
    axes = {f.name: f for f in cloud.fields if f.name in ('x', 'y', 'z')}
    if set(axes) != {'x', 'y', 'z'} or any(f.datatype not in STRUCT or f.count != 1
                                           for f in axes.values()):
        return None
    if any(f.offset + SIZES[f.datatype] > cloud.point_step for f in axes.values()):
        return None
    if cloud.row_step < cloud.width * cloud.point_step or \
            cloud.height * cloud.row_step > len(cloud.data) or \
            cloud.width * cloud.height > MAX_CLOUD_POINTS:
        return None
    order = '>' if cloud.is_bigendian else '<'
    points = []
    for row in range(cloud.height):
        for column in range(cloud.width):
            base = row * cloud.row_step + column * cloud.point_step
            point = [struct.unpack_from(order + STRUCT[axes[a].datatype], cloud.data,
                                        base + axes[a].offset)[0] for a in 'xyz']
            if all(math.isfinite(v) for v in point):
                points.append(point)
    return np.array(points, dtype=np.float64).reshape(-1, 3)


def check(cloud):
    """Run the converter under tracemalloc; compare with the spec."""
    expected = expected_points(cloud)
    tracemalloc.start()
    try:
        points = cloud_to_points(cloud)
    except CloudError as error:
        points, message = None, str(error)
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    # Each point read costs its 24 bytes of output and a few copies: bounded by the
    # payload, whatever the header claims.
    assert peak <= 32 * len(cloud.data) + 2_000_000, f'{peak} bytes for {len(cloud.data)}'
    if points is None:
        assert message.startswith('PointCloud2') and len(message) < 2000
        assert '\x1b' not in message
        assert expected is None or (len(expected) == 0 and cloud.width * cloud.height > 0)
        return 'refused'
    assert expected is not None, 'accepted a cloud the spec refuses'
    assert points.dtype == np.float64 and points.ndim == 2 and points.shape[1] == 3
    assert np.all(np.isfinite(points))
    assert len(points) <= min(cloud.width * cloud.height, MAX_CLOUD_POINTS)
    assert np.array_equal(points, expected)
    return 'read'


OUTCOMES = []


@settings(max_examples=600, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(clouds())
def test_random_clouds_read_back_or_are_refused_with_a_cloud_error(cloud):
    OUTCOMES.append(check(cloud))


def test_the_fuzzing_reached_both_outcomes():
    """Both branches were exercised (run after the fuzz test above, in file order)."""
    if not OUTCOMES:
        pytest.skip('run with the fuzz test')
    assert OUTCOMES.count('read') >= 100 and OUTCOMES.count('refused') >= 100, \
        {o: OUTCOMES.count(o) for o in set(OUTCOMES)}


@pytest.mark.parametrize('width, height', [(10 ** 9, 1), (1, 10 ** 9), (UINT32, UINT32),
                                           (MAX_CLOUD_POINTS + 1, 1)])
def test_a_huge_header_with_a_short_payload_is_refused_fast_without_allocating(width, height):
    cloud = PointCloud2()
    cloud.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                    for i, n in enumerate('xyz')]
    cloud.width, cloud.height, cloud.point_step = width, height, 12
    cloud.row_step = min(12 * width, UINT32)
    cloud.data = bytes(1200)
    started = time.process_time()
    tracemalloc.start()
    with pytest.raises(CloudError, match='but data has 1200|row_step'):
        cloud_to_points(cloud)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 100_000 and time.process_time() - started < 0.5


def test_many_fields_and_long_names_are_refused_in_linear_time():
    """30 000 fields took 32 s (a names.count per field); megabyte names are cut first."""
    cloud = PointCloud2()
    cloud.fields = [PointField(name=f'f{i}', offset=0, datatype=PointField.FLOAT32, count=1)
                    for i in range(30_000)]
    cloud.fields += [PointField(name='x', offset=0, datatype=7, count=1)] * 2
    started = time.process_time()
    with pytest.raises(CloudError, match=r'names field\(s\) x more than once.*30002 fields'):
        cloud_to_points(cloud)
    assert time.process_time() - started < 1.0
    cloud.fields = [PointField(name='y' * 2_000_000 + str(i), offset=0, datatype=7, count=1)
                    for i in range(3)] * 2
    started = time.process_time()
    with pytest.raises(CloudError) as refused:
        cloud_to_points(cloud)
    assert time.process_time() - started < 0.5 and len(str(refused.value)) < 2000
