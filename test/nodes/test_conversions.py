"""PointCloud2 layouts and plan messages, without a running node."""

import copy
import math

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


def test_signalling_nans_are_dropped_without_a_warning():
    # Bit patterns of signalling NaNs (quiet bit clear), as a cloud's raw bytes may hold:
    # widening them raises the FPU's invalid flag, a RuntimeWarning from numpy.
    import warnings
    cloud = points_to_cloud(POINTS, 'map')
    words = np.frombuffer(bytes(cloud.data), dtype='<u4').copy()
    words[[1, 7, 30]] = [0x7F800001, 0xFF800123, 0x7FA00000]
    cloud.data = words.tobytes()
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        points = cloud_to_points(cloud)
    assert len(points) == 57
    assert np.allclose(points, np.delete(POINTS, [0, 2, 10], axis=0), atol=1e-6)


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


def made_up_plan():
    """Make a two-placement core Plan and its discs, every field a distinct value."""
    from bpo_ros.core.pipeline import Plan, PlannedPlacement
    from bpo_ros.core.surface import SurfaceDiscs
    rng = np.random.default_rng(3)
    normals = rng.normal(size=(5, 3))
    discs = SurfaceDiscs(centres=rng.uniform(-1, 1, (5, 3)),
                         normals=normals / np.linalg.norm(normals, axis=1, keepdims=True),
                         radii=np.full(5, 0.04), areas=np.array([1e-3, 2e-3, 3e-3, 4e-3, 5e-3]))
    placements = [
        PlannedPlacement(pose=np.array([0.5, -1.25, 2.75]), lift_m=0.3,
                         disc_indices=np.array([3, 0, 1]), manipulability=0.07,
                         tour_length_m=0.9, cleaning_time_s=41.5, path_length_m=1.75),
        PlannedPlacement(pose=np.array([-0.75, 0.125, -1.5]), lift_m=0.45,
                         disc_indices=np.array([2]), manipulability=0.05,
                         tour_length_m=0.0, cleaning_time_s=6.25, path_length_m=None)]
    plan = Plan(placements=placements, coverage=0.8, verified_coverage=0.7, time_s=120.5,
                driving_time_s=12.25, manipulability=0.06, uncovered=np.array([4]),
                unverified=np.array([1]), robust_coverage=0.65)
    provenance = {'seed': 7, 'reachability_map_hash': 'a' * 64, 'robot_hash': 'b' * 64,
                  'options_yaml': 'coverage_path:\n  pass_overlap: 0.25\n'}
    return plan, discs, provenance


def test_a_plan_message_carries_every_field():
    from std_msgs.msg import Header
    from bpo_ros.nodes.conversions import placements_to_pose_array, plan_to_message
    plan, discs, provenance = made_up_plan()
    message = plan_to_message(plan, discs, Header(frame_id='map'), provenance)
    assert message.header.frame_id == 'map'
    first, second = message.placements
    assert pose_yaw(first.pose) == pytest.approx((0.5, -1.25, 2.75), abs=1e-12)
    assert pose_yaw(second.pose) == pytest.approx((-0.75, 0.125, -1.5), abs=1e-12)
    assert (first.lift_height, second.lift_height) == (0.3, 0.45)
    assert list(first.disc_indices) == [3, 0, 1] and list(second.disc_indices) == [2]
    assert (first.manipulability, first.tour_length, first.path_length,
            first.cleaning_time) == (0.07, 0.9, 1.75, 41.5)
    assert (second.path_length, second.cleaning_time) == (0.0, 6.25)   # None: not computed
    assert len(message.discs) == 5
    for disc, centre, normal, area in zip(message.discs, discs.centres, discs.normals,
                                          discs.areas):
        assert [disc.centre.x, disc.centre.y, disc.centre.z] == centre.tolist()
        assert [disc.normal.x, disc.normal.y, disc.normal.z] == normal.tolist()
        assert (disc.radius, disc.area) == (0.04, area)
    assert (message.coverage, message.verified_coverage, message.robust_coverage) == \
        (0.8, 0.7, 0.65)
    assert (message.time, message.driving_time, message.manipulability) == \
        (120.5, 12.25, 0.06)
    assert list(message.uncovered_disc_indices) == [4]
    assert list(message.unverified_disc_indices) == [1]
    assert (message.seed, message.reachability_map_hash, message.robot_hash,
            message.parameters_yaml) == (7, 'a' * 64, 'b' * 64, provenance['options_yaml'])
    # A front member: no discs, coverages not computed (-1), no provenance.
    plan.verified_coverage = plan.robust_coverage = None
    bare = plan_to_message(plan, discs, Header(), None, with_discs=False)
    assert not bare.discs and (bare.verified_coverage, bare.robust_coverage) == (-1.0, -1.0)
    assert (bare.seed, bare.robot_hash, bare.parameters_yaml) == (0, '', '')
    poses = placements_to_pose_array(plan, Header(frame_id='odom'))
    assert poses.header.frame_id == 'odom'
    assert [pose_yaw(p) for p in poses.poses] == [pose_yaw(first.pose), pose_yaw(second.pose)]


def test_a_plan_message_reads_back_as_the_executable_plan():
    from std_msgs.msg import Header
    from bpo_ros.core.errors import InvalidPlanError
    from bpo_ros.nodes.conversions import message_to_executable_plan, plan_to_message
    plan, discs, provenance = made_up_plan()
    message = plan_to_message(plan, discs, Header(frame_id='map'), provenance)
    executable = message_to_executable_plan(message)
    assert np.array_equal(executable.centres, discs.centres)
    assert np.array_equal(executable.normals, discs.normals)
    assert executable.radius_m == 0.04 and executable.robot_hash == 'b' * 64
    # The planner's coverage-path options, from its parameters_yaml.
    assert executable.coverage_path.pass_overlap == 0.25
    first, second = executable.placements
    assert first.pose == pytest.approx([0.5, -1.25, 2.75], abs=1e-12)
    assert second.pose == pytest.approx([-0.75, 0.125, -1.5], abs=1e-12)
    assert (first.lift_m, second.lift_m) == (0.3, 0.45)
    assert first.disc_indices.tolist() == [3, 0, 1] and first.disc_indices.dtype == np.int64
    assert (first.path_length_m, first.cleaning_time_s) == (1.75, 41.5)
    assert (second.path_length_m, second.cleaning_time_s) == (0.0, 6.25)
    message.parameters_yaml = ''
    from bpo_ros.core.coverage_path import CoveragePathOptions
    assert message_to_executable_plan(message).coverage_path == CoveragePathOptions()
    for yaml_text, expected in (('coverage_path: {pass_overlap: fast}', 'coverage_path'),
                                ('coverage_path: {no_such_option: 1}', 'coverage_path'),
                                ('[unclosed', 'coverage_path')):
        message.parameters_yaml = yaml_text
        with pytest.raises(InvalidPlanError, match=expected):
            message_to_executable_plan(message)
    message.parameters_yaml = '[1, 2]'         # not a mapping: the defaults
    assert message_to_executable_plan(message).coverage_path == CoveragePathOptions()
    one_disc = copy.deepcopy(message)
    one_disc.discs = one_disc.discs[:1]
    assert message_to_executable_plan(one_disc).radius_m == 0.04
    message.parameters_yaml = ''
    message.discs[2].radius = 0.05
    with pytest.raises(InvalidPlanError, match='radii from 0.04 to 0.05 m; expected one'):
        message_to_executable_plan(message)
    message.discs = []
    with pytest.raises(InvalidPlanError, match=r'^the plan has no discs \(a Pareto-front '
                                               r'member\? execute the chosen plan\)$'):
        message_to_executable_plan(message)


def test_a_trajectory_message_has_the_named_columns_and_exact_times():
    from bpo_ros.core.trajectory_types import ArmTrajectory
    from bpo_ros.nodes.conversions import trajectory_to_message
    # 1.025 s is 1024999999.9999999 ns in doubles: rounded, not truncated.
    times = np.array([0.0, 0.3, 1.0, 1.025, 2.75])
    positions = np.arange(15.0).reshape(5, 3)
    trajectory = ArmTrajectory(
        joint_names=('a', 'b', 'c'), times_s=times, positions=positions,
        velocities=positions + 100.0, accelerations=positions + 200.0,
        contact_length_m=np.zeros(5), waypoint_indices=np.zeros(0, np.int64),
        waypoint_times_s=np.zeros(0), cleaning_start_s=0.0, cleaning_end_s=0.0)
    message = trajectory_to_message(trajectory, [2, 0], ['c', 'a'])
    assert message.joint_names == ['c', 'a']
    assert [list(p.positions) for p in message.points] == positions[:, [2, 0]].tolist()
    assert [list(p.velocities) for p in message.points] == \
        (positions[:4, [2, 0]] + 100.0).tolist() + [[0.0, 0.0]]
    assert [list(p.accelerations) for p in message.points] == \
        (positions[:, [2, 0]] + 200.0).tolist()
    assert [(p.time_from_start.sec, p.time_from_start.nanosec) for p in message.points] == \
        [(0, 0), (0, 300_000_000), (1, 0), (1, 25_000_000), (2, 750_000_000)]
    assert message.header.stamp.sec == 0 and message.header.stamp.nanosec == 0
    assert trajectory.velocities[-1].tolist() == [112.0, 113.0, 114.0]    # left as it was


def test_an_execution_result_carries_every_placement_and_disc():
    from bpo_interfaces.action import ExecuteBasePlacements
    from bpo_ros.core.execution_plan import ExecutionReport, PlacementReport
    from bpo_ros.nodes.conversions import execution_result
    reached = PlacementReport(
        planned_pose=np.array([0.5, -1.0, 1.25]), lift_m=0.3, planned_discs=np.array([0, 2]),
        reached_pose=np.array([0.51, -0.99, 1.2]), cleaned_discs=np.array([0, 2]),
        planned_path_length_m=2.0, executed_path_length_m=1.5, planned_cleaning_time_s=30.0,
        cleaning_time_s=28.5, correction_time_s=4.0, correction_moves=2)
    never = PlacementReport(planned_pose=np.array([-0.5, 0.25, -2.0]), lift_m=0.4,
                            planned_discs=np.array([1, 3]), planned_path_length_m=1.0)
    report = ExecutionReport(placements=[reached, never], cleaned={2, 0, 5},
                             planned={0, 1, 2, 3}, started_s=10.0, finished_s=72.5)
    result = execution_result(report, ExecuteBasePlacements.Result())
    first, second = result.placements
    assert pose_yaw(first.planned_pose) == pytest.approx((0.5, -1.0, 1.25), abs=1e-12)
    assert pose_yaw(first.reached_pose) == pytest.approx((0.51, -0.99, 1.2), abs=1e-12)
    assert (first.lift_height, list(first.planned_disc_indices),
            list(first.cleaned_disc_indices)) == (0.3, [0, 2], [0, 2])
    assert (first.planned_path_length, first.executed_path_length, first.path_coverage,
            first.planned_cleaning_time, first.cleaning_time, first.correction_moves) == \
        (2.0, 1.5, 0.75, 30.0, 28.5, 2)
    # Never reached: an identity pose, nothing cleaned, none of its path.
    assert (second.reached_pose.orientation.w, second.reached_pose.position.x) == (1.0, 0.0)
    assert list(second.cleaned_disc_indices) == [] and second.path_coverage == 0.0
    assert list(result.path_coverage_per_placement) == [0.75, 0.0]
    assert result.path_coverage == pytest.approx(1.5 / 3.0)
    assert list(result.cleaned_disc_indices) == [0, 2, 5]
    assert list(result.not_cleaned_disc_indices) == [1, 3]
    assert result.duration == 62.5


def test_cloud_refusals_name_the_fields_and_sizes_exactly():
    def cloud_of(fields, width=1, height=1, step=12, data=None):
        cloud = PointCloud2()
        cloud.fields = [PointField(name=n, offset=o, datatype=t, count=1) for n, o, t in fields]
        cloud.width, cloud.height, cloud.point_step, cloud.row_step = width, height, step, \
            step * width
        cloud.data = bytes(step * width * height) if data is None else data
        return cloud
    f32, i16 = PointField.FLOAT32, PointField.INT16
    with pytest.raises(CloudError, match=r'^PointCloud2 needs float32 or float64 fields x, y, '
                                         r'z; it has x:float32, y:int16, z:99$'):
        cloud_to_points(cloud_of([('x', 0, f32), ('y', 4, i16), ('z', 8, 99)]))
    with pytest.raises(CloudError, match=r'it has none$'):
        cloud_to_points(cloud_of([]))
    many = [(f'f{i}', 0, f32) for i in range(25)]
    listed = ', '.join(f'f{i}:float32' for i in range(20))
    with pytest.raises(CloudError, match=rf'it has {listed}, \.\.\. \(25 fields\)$'):
        cloud_to_points(cloud_of(many))
    with pytest.raises(CloudError, match=r'f19:float32, \.\.\. \(21 fields\)$'):
        cloud_to_points(cloud_of(many[:21]))
    # Names cut at 32 characters (33 and more: '...'), unprintable ones as '?'.
    for name, shown in (('n' * 32, 'n' * 32), ('n' * 33, 'n' * 32 + r'\.\.\.'),
                        ('a\x1b[31mb', r'a\?\[31mb')):
        with pytest.raises(CloudError, match=rf'it has {shown}:float32, y:float32$'):
            cloud_to_points(cloud_of([(name, 0, f32), ('y', 4, f32)]))
    twenty = [(f'f{i}', 0, f32) for i in range(20)]
    with pytest.raises(CloudError, match=rf'it has {listed}$'):
        cloud_to_points(cloud_of(twenty))
    xyz = [('x', 0, f32), ('y', 4, f32), ('z', 8, f32)]
    for count, suffix in ((10, ''), (11, r', \.\.\. \(11 names\)')):
        names = sorted(f'd{i:02d}' for i in range(count))
        with pytest.raises(CloudError, match=rf'^PointCloud2 names field\(s\) '
                                             rf'{", ".join(names[:10])}{suffix} more than once'):
            cloud_to_points(cloud_of(xyz + [(n, 0, f32) for n in names] * 2))
    with pytest.raises(CloudError, match=r'^PointCloud2 header says 2 rows x 12 bytes = 24 '
                                         r'bytes, but data has 20$'):
        cloud_to_points(cloud_of(xyz, height=2, data=bytes(20)))
    from bpo_ros.nodes.conversions import MAX_CLOUD_POINTS
    with pytest.raises(CloudError, match=rf'^PointCloud2 has {MAX_CLOUD_POINTS + 1} points; '
                                         rf'expected at most {MAX_CLOUD_POINTS}: thin it '
                                         r'before sending$'):
        cloud_to_points(cloud_of(xyz, width=MAX_CLOUD_POINTS + 1))
    assert cloud_to_points(cloud_of(xyz, width=MAX_CLOUD_POINTS)).shape == (MAX_CLOUD_POINTS, 3)
    nan = np.full((4, 3), np.nan, dtype=np.float32)
    with pytest.raises(CloudError, match=r'^PointCloud2 has no finite point \(all 4 are NaN or '
                                         r'infinite\)$'):
        cloud_to_points(cloud_of(xyz, width=4, data=nan.tobytes()))


def test_a_packed_cloud_says_what_it_is():
    from builtin_interfaces.msg import Time
    cloud = points_to_cloud(POINTS, 'map', Time(sec=4, nanosec=5))
    assert (cloud.header.frame_id, cloud.header.stamp.sec, cloud.header.stamp.nanosec) == \
        ('map', 4, 5)
    assert cloud.is_bigendian is False and cloud.is_dense is True
    assert (cloud.height, cloud.width, cloud.point_step, cloud.row_step) == (1, 60, 12, 720)
    unstamped = points_to_cloud(POINTS, 'odom')
    assert (unstamped.header.frame_id, unstamped.header.stamp.sec) == ('odom', 0)


def test_floor_poses_are_level_and_yaw_reads_any_rotation():
    pose = yaw_pose(1.5, -2.0, 0.7)
    assert (pose.position.x, pose.position.y, pose.position.z) == (1.5, -2.0, 0.0)
    assert (pose.orientation.x, pose.orientation.y) == (0.0, 0.0)
    # A tilted orientation: yaw is the heading of its x axis on the floor (matrix oracle).
    import pinocchio as pin
    from geometry_msgs.msg import Pose
    rotation = pin.rpy.rpyToMatrix(0.3, -0.2, 2.1)
    q = pin.Quaternion(rotation)
    tilted = Pose()
    tilted.orientation.x, tilted.orientation.y, tilted.orientation.z, tilted.orientation.w = \
        q.x, q.y, q.z, q.w
    assert pose_yaw(tilted)[2] == pytest.approx(math.atan2(rotation[1, 0], rotation[0, 0]),
                                                abs=1e-12)


def test_polygons_stamps_and_timings_convert():
    from builtin_interfaces.msg import Time
    from bpo_ros.core.errors import InputError
    from bpo_ros.nodes.conversions import (arrays_to_polygon, polygons_to_arrays,
                                           stamp_seconds, timings_to_messages)
    square = np.array([[0.0, 0.0], [1.5, 0.0], [1.5, -2.0]])
    polygon = arrays_to_polygon(square)
    assert [(p.x, p.y, p.z) for p in polygon.points] == [(0.0, 0.0, 0.0), (1.5, 0.0, 0.0),
                                                         (1.5, -2.0, 0.0)]
    polygon.points[0].z = 3.0                       # z is the floor's: ignored
    back = polygons_to_arrays([polygon, arrays_to_polygon(np.zeros((0, 2)))])
    assert back[0].tolist() == square.tolist() and back[0].dtype == float
    assert back[1].shape == (0, 2)
    from bpo_ros.core.floor_polygons import MAX_KEEP_OUT_VERTICES
    huge = arrays_to_polygon(np.zeros((MAX_KEEP_OUT_VERTICES + 1, 2)))
    with pytest.raises(InputError, match='vertices'):
        polygons_to_arrays([huge])
    assert stamp_seconds(Time(sec=12, nanosec=250_000_000)) == 12.25
    timings = timings_to_messages({'surface_discs': 0.5, 'optimization': 2})
    assert [(t.stage, t.duration) for t in timings] == [('surface_discs', 0.5),
                                                        ('optimization', 2.0)]
