"""
Conversions between ROS messages and the core's numpy data, in one place.

PointCloud2 is read here rather than with sensor_msgs_py (not on PyPI, and one tested
path is better than two): x, y, z as float32 or float64 at any offsets, any point_step
and padding, either byte order, organised or not; NaN points are dropped. A header whose
sizes disagree with the data, a field named twice, or more than :data:`MAX_CLOUD_POINTS`
points are refused before anything is allocated.
"""

from collections import Counter
import math

from bpo_interfaces.msg import BasePlacement, PlacementPlan, StageTiming, SurfaceDisc
from bpo_ros.core.errors import CloudError
from bpo_ros.core.placements import check_keep_out_sizes
from geometry_msgs.msg import Point, Point32, Polygon, Pose, PoseArray, Quaternion, Vector3
import numpy as np
from sensor_msgs.msg import PointField
from std_msgs.msg import Header

_FLOAT_TYPES = {PointField.FLOAT32: 'f4', PointField.FLOAT64: 'f8'}
_TYPE_NAMES = {PointField.INT8: 'int8', PointField.UINT8: 'uint8', PointField.INT16: 'int16',
               PointField.UINT16: 'uint16', PointField.INT32: 'int32',
               PointField.UINT32: 'uint32', PointField.FLOAT32: 'float32',
               PointField.FLOAT64: 'float64'}
#: Most points a PointCloud2 may hold (120 MB of float64 x, y, z).
MAX_CLOUD_POINTS = 5_000_000


def cloud_to_points(cloud) -> np.ndarray:
    """
    Read the x, y, z of a sensor_msgs/PointCloud2 into an (N, 3) float64 array.

    :raises CloudError: missing, repeated or non-float x/y/z fields, sizes that disagree,
        or too many points.
    """
    fields = {f.name: f for f in cloud.fields}
    found = ', '.join(f'{_plain(f.name)}:{_TYPE_NAMES.get(f.datatype, f.datatype)}'
                      for f in cloud.fields[:20]) or 'none'
    if len(cloud.fields) > 20:
        found += f', ... ({len(cloud.fields)} fields)'
    # Counted once (not names.count per field): a message of 30 000 fields took 32 s.
    counts = Counter(f.name for f in cloud.fields)
    repeated = sorted(_plain(name) for name, count in counts.items() if count > 1)
    if repeated:
        named = ', '.join(repeated[:10]) + (f', ... ({len(repeated)} names)'
                                            if len(repeated) > 10 else '')
        raise CloudError(f'PointCloud2 names field(s) {named} more than once; '
                         f'expected each field once (fields: {found})')
    for axis in 'xyz':
        field = fields.get(axis)
        if field is None or field.datatype not in _FLOAT_TYPES or field.count != 1:
            raise CloudError(f'PointCloud2 needs float32 or float64 fields x, y, z; it has '
                             f'{found}')
    width, height, step, row_step = cloud.width, cloud.height, cloud.point_step, cloud.row_step
    size = len(cloud.data)
    widest = max(fields[a].offset + int(_FLOAT_TYPES[fields[a].datatype][1]) for a in 'xyz')
    if step < widest:
        raise CloudError(f'PointCloud2 point_step {step} is shorter than its fields '
                         f'({widest} bytes)')
    if row_step < width * step:
        raise CloudError(f'PointCloud2 row_step {row_step} < width {width} x point_step {step}')
    if height * row_step > size:
        raise CloudError(f'PointCloud2 header says {height} rows x {row_step} bytes = '
                         f'{height * row_step} bytes, but data has {size}')
    if width * height > MAX_CLOUD_POINTS:
        raise CloudError(f'PointCloud2 has {width * height} points; expected at most '
                         f'{MAX_CLOUD_POINTS}: thin it before sending')
    if width * height == 0:
        return np.empty((0, 3))
    order = '>' if cloud.is_bigendian else '<'
    dtype = np.dtype({'names': ['x', 'y', 'z'],
                      'formats': [order + _FLOAT_TYPES[fields[a].datatype] for a in 'xyz'],
                      'offsets': [fields[a].offset for a in 'xyz'], 'itemsize': step})
    data = cloud.data
    if not isinstance(data, (bytes, bytearray, memoryview)):
        data = bytes(data)          # array('B') from rclpy
    buffer = np.frombuffer(data, dtype=np.uint8, count=height * row_step)
    rows = buffer.reshape(height, row_step)[:, :width * step]
    records = np.ascontiguousarray(rows).view(dtype).reshape(-1)
    # A signalling NaN (any bytes may hold one) raises the FPU's invalid flag as it widens,
    # which numpy reports as a RuntimeWarning; such points are dropped below as every NaN is.
    with np.errstate(invalid='ignore'):
        points = np.column_stack([records['x'], records['y'], records['z']]).astype(np.float64)
    finite = points[np.all(np.isfinite(points), axis=1)]
    if not len(finite):
        raise CloudError(f'PointCloud2 has no finite point (all {len(points)} are NaN or '
                         'infinite)')
    return finite


def points_to_cloud(points: np.ndarray, frame_id: str, stamp=None):
    """Pack (N, 3) points into an unorganised float32 PointCloud2."""
    from sensor_msgs.msg import PointCloud2
    points = np.asarray(points, dtype=np.float32)
    cloud = PointCloud2()
    cloud.header = Header(frame_id=frame_id)
    if stamp is not None:
        cloud.header.stamp = stamp
    cloud.height, cloud.width = 1, len(points)
    cloud.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                    for i, n in enumerate('xyz')]
    cloud.is_bigendian = False
    cloud.point_step, cloud.row_step = 12, 12 * len(points)
    cloud.is_dense = True
    cloud.data = points.tobytes()
    return cloud


def _plain(name: str) -> str:
    """Make a field name fit for a message: printable characters only, at most 32."""
    # Cut before looking at each character: a name may be megabytes long.
    name = str(name)
    text = ''.join(c if c.isprintable() else '?' for c in name[:32])
    return text + ('...' if len(name) > 32 else '')


def polygons_to_arrays(polygons) -> list[np.ndarray]:
    """
    geometry_msgs/Polygon[] -> list of (K, 2) floor polygons (z ignored).

    :raises InputError: more polygons or vertices than the core accepts (counted first).
    """
    check_keep_out_sizes(len(polygon.points) for polygon in polygons)
    return [np.array([[p.x, p.y] for p in polygon.points], dtype=float).reshape(-1, 2)
            for polygon in polygons]


def arrays_to_polygon(polygon: np.ndarray) -> Polygon:
    return Polygon(points=[Point32(x=float(x), y=float(y), z=0.0) for x, y in polygon])


def stamp_seconds(stamp) -> float:
    """builtin_interfaces/Time -> seconds."""
    return stamp.sec + 1e-9 * stamp.nanosec


def yaw_pose(x: float, y: float, yaw: float) -> Pose:
    """Make a floor pose (z = 0, rotation about z only)."""
    pose = Pose()
    pose.position = Point(x=float(x), y=float(y), z=0.0)
    pose.orientation = Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))
    return pose


def pose_yaw(pose: Pose) -> tuple[float, float, float]:
    """(x, y, yaw) of a floor pose."""
    q = pose.orientation
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    return pose.position.x, pose.position.y, yaw


def plan_to_message(plan, discs, header: Header, provenance: dict | None,
                    with_discs: bool = True) -> PlacementPlan:
    """Convert a core Plan to bpo_interfaces/PlacementPlan (front: no discs, no IK)."""
    message = PlacementPlan(header=header)
    for placement in plan.placements:
        message.placements.append(BasePlacement(
            pose=yaw_pose(*placement.pose), lift_height=float(placement.lift_m),
            disc_indices=[int(i) for i in placement.disc_indices],
            manipulability=float(placement.manipulability),
            tour_length=float(placement.tour_length_m),
            # 0 = not computed (front members): the execution then computes it itself.
            path_length=float(placement.path_length_m or 0.0),
            cleaning_time=float(placement.cleaning_time_s)))
    if with_discs:
        message.discs = [SurfaceDisc(centre=Point(x=float(c[0]), y=float(c[1]), z=float(c[2])),
                                     normal=Vector3(x=float(n[0]), y=float(n[1]), z=float(n[2])),
                                     radius=float(r), area=float(a))
                         for c, n, r, a in zip(discs.centres, discs.normals, discs.radii,
                                               discs.areas)]
    message.coverage = float(plan.coverage)
    message.verified_coverage = -1.0 if plan.verified_coverage is None else \
        float(plan.verified_coverage)
    message.robust_coverage = -1.0 if plan.robust_coverage is None else \
        float(plan.robust_coverage)
    message.time = float(plan.time_s)
    message.driving_time = float(plan.driving_time_s)
    message.manipulability = float(plan.manipulability)
    message.uncovered_disc_indices = [int(i) for i in plan.uncovered]
    message.unverified_disc_indices = [int(i) for i in plan.unverified]
    if provenance:
        message.seed = int(provenance['seed'])
        message.reachability_map_hash = provenance['reachability_map_hash']
        message.robot_hash = provenance['robot_hash']
        message.parameters_yaml = provenance['options_yaml']
    return message


def placements_to_pose_array(plan, header: Header) -> PoseArray:
    return PoseArray(header=header, poses=[yaw_pose(*p.pose) for p in plan.placements])


def timings_to_messages(timings: dict) -> list[StageTiming]:
    return [StageTiming(stage=name, duration=float(seconds)) for name, seconds in timings.items()]


# -- execution ---------------------------------------------------------------------------


def message_to_executable_plan(message: PlacementPlan):
    """
    bpo_interfaces/PlacementPlan -> core ExecutablePlan.

    The coverage-path options come from the plan's own parameters_yaml, so the execution
    sweeps the path the planner timed.

    :raises InvalidPlanError: no discs, unreadable parameters, or discs of several radii.
    """
    from bpo_ros.core.coverage_path import CoveragePathOptions
    from bpo_ros.core.errors import BpoError, InvalidPlanError
    from bpo_ros.core.execution_plan import ExecutablePlan, PlacementTask
    import yaml

    if not message.discs:
        raise InvalidPlanError('the plan has no discs (a Pareto-front member? execute the '
                               'chosen plan)')
    centres = np.array([[d.centre.x, d.centre.y, d.centre.z] for d in message.discs])
    normals = np.array([[d.normal.x, d.normal.y, d.normal.z] for d in message.discs])
    radii = np.array([d.radius for d in message.discs])
    if not np.all(np.isfinite(radii)) or np.ptp(radii) > 1e-9:
        raise InvalidPlanError(f'discs have radii from {radii.min()} to {radii.max()} m; '
                               'expected one radius')
    coverage = CoveragePathOptions()
    if message.parameters_yaml:
        try:
            parameters = yaml.safe_load(message.parameters_yaml) or {}
            section = parameters.get('coverage_path') if isinstance(parameters, dict) else None
            if section:
                coverage = CoveragePathOptions(**section)
        except (yaml.YAMLError, TypeError, BpoError) as error:
            raise InvalidPlanError(f'the plan parameters_yaml has an unusable coverage_path '
                                   f'section: {error}') from None
    placements = tuple(PlacementTask(
        pose=np.array(pose_yaw(p.pose)), lift_m=float(p.lift_height),
        disc_indices=np.array(p.disc_indices, dtype=np.int64),
        path_length_m=float(p.path_length), cleaning_time_s=float(p.cleaning_time))
        for p in message.placements)
    return ExecutablePlan(placements=placements, centres=centres, normals=normals,
                          radius_m=float(radii[0]), robot_hash=message.robot_hash,
                          coverage_path=coverage)


def trajectory_to_message(trajectory, order, names):
    """
    Core ArmTrajectory -> trajectory_msgs/JointTrajectory for ``names`` (columns ``order``).

    Header stamp 0 (start now) and exactly zero last velocities: what
    joint_trajectory_controller accepts.
    """
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    message = JointTrajectory(joint_names=list(names))
    positions = trajectory.positions[:, order]
    velocities = trajectory.velocities[:, order].copy()
    velocities[-1] = 0.0
    accelerations = trajectory.accelerations[:, order]
    for t, q, v, a in zip(trajectory.times_s, positions, velocities, accelerations):
        nanoseconds = int(round(float(t) * 1e9))
        message.points.append(JointTrajectoryPoint(
            positions=q.tolist(), velocities=v.tolist(), accelerations=a.tolist(),
            time_from_start=Duration(sec=nanoseconds // 1_000_000_000,
                                     nanosec=nanoseconds % 1_000_000_000)))
    return message


def execution_result(report, result):
    """Fill an ExecuteBasePlacements result from a core ExecutionReport."""
    from bpo_interfaces.msg import PlacementExecution

    result.placements = [PlacementExecution(
        planned_pose=yaw_pose(*p.planned_pose),
        reached_pose=yaw_pose(*p.reached_pose) if p.reached_pose is not None else Pose(),
        lift_height=float(p.lift_m),
        planned_disc_indices=[int(i) for i in p.planned_discs],
        cleaned_disc_indices=[int(i) for i in p.cleaned_discs],
        planned_path_length=float(p.planned_path_length_m),
        executed_path_length=float(p.executed_path_length_m),
        path_coverage=float(p.path_coverage),
        planned_cleaning_time=float(p.planned_cleaning_time_s),
        cleaning_time=float(p.cleaning_time_s),
        correction_moves=int(p.correction_moves)) for p in report.placements]
    result.path_coverage_per_placement = [float(p.path_coverage) for p in report.placements]
    result.path_coverage = float(report.path_coverage)
    result.cleaned_disc_indices = sorted(int(i) for i in report.cleaned)
    result.not_cleaned_disc_indices = [int(i) for i in report.not_cleaned]
    result.duration = float(report.duration_s)
    return result
