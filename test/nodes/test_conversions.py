"""PointCloud2 layouts and plan messages, without a running node."""

from bpo_ros.core.errors import CloudError
from bpo_ros.nodes.conversions import cloud_to_points, points_to_cloud, pose_yaw, yaw_pose
import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2, PointField


def packed_cloud(points, kind='f4', order='<', padding=0, organised=None, extra_field=True):
    """Pack points with x, y, z of one float kind, optional padding and an intensity."""
    formats = [order + kind] * 3 + ([order + 'u2'] if extra_field else [])
    names = ['x', 'y', 'z'] + (['intensity'] if extra_field else [])
    size = np.dtype(kind).itemsize
    offsets = [0, size, 2 * size] + ([3 * size] if extra_field else [])
    step = offsets[-1] + (2 if extra_field else size) + padding
    dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets, 'itemsize': step})
    records = np.zeros(len(points), dtype=dtype)
    for i, axis in enumerate('xyz'):
        records[axis] = points[:, i]
    datatype = PointField.FLOAT32 if kind == 'f4' else PointField.FLOAT64
    cloud = PointCloud2()
    cloud.fields = [PointField(name=n, offset=o, datatype=datatype, count=1)
                    for n, o in zip('xyz', offsets)]
    if extra_field:
        cloud.fields.append(PointField(name='intensity', offset=offsets[3],
                                       datatype=PointField.UINT16, count=1))
    cloud.height, cloud.width = organised or (1, len(points))
    cloud.point_step, cloud.row_step = step, step * cloud.width
    cloud.is_bigendian = order == '>'
    cloud.data = records.tobytes()
    return cloud


POINTS = np.random.default_rng(0).uniform(-1, 1, (60, 3))


@pytest.mark.parametrize('kind, order, padding, organised', [
    ('f4', '<', 0, None), ('f8', '<', 0, None), ('f4', '>', 0, None), ('f8', '>', 5, None),
    ('f4', '<', 3, (6, 10)),
])
def test_layouts_read_back(kind, order, padding, organised):
    cloud = packed_cloud(POINTS, kind, order, padding, organised)
    tolerance = 1e-6 if kind == 'f4' else 0.0
    assert np.allclose(cloud_to_points(cloud), POINTS, atol=tolerance)


def test_nan_points_are_dropped():
    points = POINTS.copy()
    points[::4, 1] = np.nan
    assert len(cloud_to_points(points_to_cloud(points, 'map'))) == 60 - 15


def test_fields_that_are_not_float_xyz_are_named():
    cloud = packed_cloud(POINTS)
    cloud.fields[2].datatype = PointField.INT32
    with pytest.raises(CloudError, match='z:int32'):
        cloud_to_points(cloud)


def test_sizes_that_disagree_are_refused_before_reading():
    cloud = packed_cloud(POINTS)
    cloud.height = 1000000
    with pytest.raises(CloudError, match='but data has'):
        cloud_to_points(cloud)
    cloud = packed_cloud(POINTS)
    cloud.point_step = 8
    with pytest.raises(CloudError, match='point_step 8 is shorter'):
        cloud_to_points(cloud)


def test_yaw_pose_round_trip():
    for yaw in (-3.0, -1.0, 0.0, 0.5, 3.1):
        assert np.allclose(pose_yaw(yaw_pose(1.0, -2.0, yaw)), (1.0, -2.0, yaw))
