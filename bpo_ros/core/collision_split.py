"""
The robot's collision pairs split between the map's build and its queries.

The map is symmetric about the first arm joint's axis and is built at the lift's lower
limit, so the build can only check the pairs that neither joint 1 nor the lift changes:
arm link against arm link, and arm link against lift-carried geometry that is round about
joint 1's axis (a column, a sphere on the axis). Every other pair with an arm link (the
base, carried parts off the axis) is left to queries, which know joint 1 and the lift.
"""

from dataclasses import dataclass
import threading

from bpo_ros.core.robot import Robot
import numpy as np
import pinocchio as pin


def _round_about_axis(geometry: pin.GeometryObject, mount_T_geometry: np.ndarray) -> bool:
    """Tell whether turning the geometry about the mount's z axis leaves it unchanged."""
    shape = type(geometry.geometry).__name__
    centre = mount_T_geometry[:3, 3]
    on_axis = np.hypot(centre[0], centre[1]) < 1e-9
    if shape == 'Sphere':
        return on_axis
    if shape in ('Cylinder', 'Capsule', 'Cone'):
        return on_axis and abs(abs(mount_T_geometry[2, 2]) - 1.0) < 1e-9
    return False


def lowest_point(geometry, mount_T_geometry: np.ndarray) -> np.ndarray:
    """Lowest z of a collision primitive for a batch of poses (N, 4, 4) -> (N,) [m]."""
    shape = type(geometry).__name__
    rows = mount_T_geometry[:, 2, :3]   # z component of each local axis
    centre = mount_T_geometry[:, 2, 3]
    if shape == 'Sphere':
        return centre - geometry.radius
    if shape in ('Cylinder', 'Cone'):
        axial = np.abs(rows[:, 2])
        return centre - geometry.halfLength * axial - \
            geometry.radius * np.sqrt(np.clip(1.0 - axial ** 2, 0.0, None))
    if shape == 'Capsule':
        return centre - geometry.halfLength * np.abs(rows[:, 2]) - geometry.radius
    if shape == 'Box':
        return centre - np.abs(rows) @ np.asarray(geometry.halfSide)
    geometry.computeLocalAABB()
    return centre - float(geometry.aabb_radius)


def _highest_point(geometry, mount_T_geometry: np.ndarray) -> np.ndarray:
    mirrored = mount_T_geometry.copy()
    mirrored[:, 2, :] *= -1.0
    return -lowest_point(geometry, mirrored)


@dataclass
class CollisionSplit:
    """Which robot collision pairs the build checks, and which are left to queries."""

    #: Arm vs. arm and arm vs. lift-carried geometry round about joint 1's axis.
    build_model: pin.GeometryModel
    #: Arm vs. everything else (the base, non-round carried parts).
    query_model: pin.GeometryModel
    #: (geometry index, arm joint index) of each arm geometry.
    arm_geometries: list[tuple[int, int]]
    #: Highest point in the mount frame of the query-time geometries that stay on the base
    #: (with the lift at its lower limit) and of those the lift carries [m]; -inf: none.
    stationary_top_m: float
    carried_top_m: float


def split_collisions(robot: Robot) -> CollisionSplit:
    """Split ``robot``'s collision pairs with an arm link into build-time and query-time."""
    model = robot.model
    arm_ids = [model.getJointId(j) for j in robot.arm_joints]
    mount = model.frames[model.getFrameId(robot.arm_mount_link)]
    data = model.createData()
    pin.framesForwardKinematics(
        model, data, robot.configuration(np.zeros(len(arm_ids)), robot.lift_limits_m[0]))
    mount_T_base = data.oMf[model.getFrameId(robot.arm_mount_link)].inverse()

    objects = robot.collision_model.geometryObjects
    kinds, arm_geometries = {}, []
    tops = {'stationary': -np.inf, 'carried': -np.inf}
    for index, geometry in enumerate(objects):
        if geometry.parentJoint in arm_ids:
            kinds[index] = 'arm'
            arm_geometries.append((index, arm_ids.index(geometry.parentJoint)))
            continue
        mount_T_geometry = (mount_T_base * data.oMi[geometry.parentJoint] *
                            geometry.placement).homogeneous
        if geometry.parentJoint == mount.parentJoint and \
                _round_about_axis(geometry, mount_T_geometry):
            kinds[index] = 'round'
            continue
        kinds[index] = 'other'
        group = 'carried' if geometry.parentJoint == mount.parentJoint else 'stationary'
        tops[group] = max(tops[group],
                          float(_highest_point(geometry.geometry, mount_T_geometry[None])[0]))
    build_model = robot.collision_model.copy()
    query_model = robot.collision_model.copy()
    build_model.removeAllCollisionPairs()
    query_model.removeAllCollisionPairs()
    for pair in robot.collision_model.collisionPairs:
        first, second = kinds[pair.first], kinds[pair.second]
        if 'arm' not in (first, second):
            continue
        target = build_model if 'other' not in (first, second) else query_model
        target.addCollisionPair(pin.CollisionPair(pair.first, pair.second))
    return CollisionSplit(build_model, query_model, arm_geometries, tops['stationary'],
                          tops['carried'])


def geometry_data(geometry_model: pin.GeometryModel, margin_m: float) -> pin.GeometryData:
    """Return fresh collision scratch data of ``geometry_model``, pairs closer than margin hit."""
    data = pin.GeometryData(geometry_model)
    for request in data.collisionRequests:
        request.security_margin = margin_m
    return data


class QueryCollisions:
    """
    The query-time collision pairs of a robot (:func:`split_collisions`), for any thread.

    The pairs are shared; pinocchio's ``Data`` and coal's ``GeometryData`` are scratch
    that every check writes, so each thread gets its own.
    """

    def __init__(self, robot: Robot, margin_m: float):
        """Split ``robot``'s pairs; those closer than ``margin_m`` [m] count as colliding."""
        self.description_hash = robot.description_hash
        self.model = split_collisions(robot).query_model
        self.margin_m = float(margin_m)
        self._robot_model = robot.model
        self._scratch = threading.local()

    def scratch(self) -> tuple[pin.Data, pin.GeometryData]:
        """Return this thread's scratch data (made on its first call)."""
        scratch = self._scratch
        if not hasattr(scratch, 'data'):
            scratch.data = self._robot_model.createData()
            scratch.geometry_data = geometry_data(self.model, self.margin_m)
        return scratch.data, scratch.geometry_data

    def free(self, robot: Robot, arm_q: np.ndarray, lifts_m: np.ndarray) -> np.ndarray:
        """Tell which arm configurations (P, n) at lift heights (P,) [m] touch no pair."""
        free = np.ones(len(arm_q), dtype=bool)
        if not len(self.model.collisionPairs):
            return free
        data, scratch = self.scratch()
        for i in range(len(arm_q)):
            q = robot.configuration(arm_q[i], float(lifts_m[i]))
            free[i] = not pin.computeCollisions(robot.model, data, self.model, scratch, q, True)
        return free
