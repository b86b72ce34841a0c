"""The robot's collision pairs split between the map's build and its queries."""

import math
import threading

from bpo_ros.core import collision_split
from bpo_ros.core.collision_split import geometry_data, lowest_point, QueryCollisions
from bpo_ros.core.collision_split import split_collisions
from bpo_ros.core.robot import load_robot
import coal
import numpy as np
import pinocchio as pin
import pytest

from .conftest import edited_robot_files


def random_poses(count: int, seed: int) -> np.ndarray:
    """(count, 4, 4) rigid poses: random rotations (pinocchio's exponential), offsets."""
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (count, 1, 1))
    for pose in poses:
        pose[:3, :3] = pin.exp3(rng.normal(size=3) * 1.5)
        pose[:3, 3] = rng.uniform(-1.0, 1.0, 3)
    return poses


def surface_points(shape: str, size: dict) -> np.ndarray:
    """Points of a primitive's surface in its own frame (a dense sample, shared with none)."""
    turn = np.linspace(0.0, 2.0 * math.pi, 721)
    ring = np.column_stack([np.cos(turn), np.sin(turn), np.zeros_like(turn)])
    if shape == 'Sphere':
        u, v = np.meshgrid(np.linspace(0, math.pi, 361), turn)
        return size['radius'] * np.column_stack([
            (np.sin(u) * np.cos(v)).ravel(), (np.sin(u) * np.sin(v)).ravel(), np.cos(u).ravel()])
    if shape in ('Cylinder', 'Cone'):
        top = size['radius'] * ring * (0.0 if shape == 'Cone' else 1.0) + \
            [0.0, 0.0, size['half_length']]
        return np.vstack([size['radius'] * ring - [0.0, 0.0, size['half_length']], top])
    if shape == 'Capsule':
        sphere = surface_points('Sphere', size)
        return np.vstack([sphere + [0.0, 0.0, size['half_length']],
                          sphere - [0.0, 0.0, size['half_length']]])
    if shape == 'Box':
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
        return corners * size['half_sides']
    raise ValueError(shape)


def primitive(shape: str, size: dict):
    """Return the coal geometry of ``size`` (coal's cones: apex at +half length)."""
    if shape == 'Sphere':
        return coal.Sphere(size['radius'])
    if shape == 'Cylinder':
        return coal.Cylinder(size['radius'], 2.0 * size['half_length'])
    if shape == 'Cone':
        return coal.Cone(size['radius'], 2.0 * size['half_length'])
    if shape == 'Capsule':
        return coal.Capsule(size['radius'], 2.0 * size['half_length'])
    return coal.Box(*(2.0 * np.asarray(size['half_sides'])))


SHAPES = [('Sphere', {'radius': 0.07}),
          ('Cylinder', {'radius': 0.08, 'half_length': 0.29}),
          ('Capsule', {'radius': 0.05, 'half_length': 0.12}),
          ('Box', {'half_sides': (0.3, 0.25, 0.2)})]


@pytest.mark.parametrize('shape, size', SHAPES)
def test_lowest_and_highest_points_are_those_of_the_surface(shape, size):
    # The primitive's surface sampled and placed at each pose: its lowest and highest z
    # (the sample's rims and poles are exact for a box, a sphere's poles and a cylinder's
    # rims to the sample's spacing).
    poses = random_poses(40, 1)
    points = surface_points(shape, size)
    placed = np.einsum('pij,kj->pki', poses[:, :3, :3], points) + poses[:, None, :3, 3]
    geometry = primitive(shape, size)
    low = lowest_point(geometry, poses)
    high = collision_split._highest_point(geometry, poses)
    assert low.shape == high.shape == (40,)
    assert np.allclose(low, placed[:, :, 2].min(axis=1), atol=2e-5)
    assert np.allclose(high, placed[:, :, 2].max(axis=1), atol=2e-5)
    # The mirror's copy: the poses themselves untouched.
    assert np.array_equal(poses, random_poses(40, 1))


def test_a_cone_and_another_shape_get_bounds_below_their_surface():
    # A cone's lowest point is bounded by its cylinder's (the same radius and length); a
    # shape without a formula by its centre less its bounding radius.
    poses = random_poses(40, 2)
    size = {'radius': 0.06, 'half_length': 0.1}
    cone = lowest_point(coal.Cone(0.06, 0.2), poses)
    assert np.array_equal(cone, lowest_point(coal.Cylinder(0.06, 0.2), poses))
    placed = np.einsum('pij,kj->pki', poses[:, :3, :3], surface_points('Cone', size)) + \
        poses[:, None, :3, 3]
    assert np.all(cone <= placed[:, :, 2].min(axis=1) + 1e-9)
    assert np.any(cone < placed[:, :, 2].min(axis=1) - 1e-3)    # a bound, not the point
    ellipsoid = coal.Ellipsoid(0.1, 0.2, 0.3)
    ellipsoid.computeLocalAABB()
    got = lowest_point(ellipsoid, poses)
    assert np.allclose(got, poses[:, 2, 3] - ellipsoid.aabb_radius)
    assert ellipsoid.aabb_radius >= 0.3 - 1e-9


def test_an_axis_rounded_past_one_keeps_the_lowest_point_finite():
    # A rotation's z-z entry rounded to just above 1 (an upright solid composed of
    # rotations): no square root of a negative.
    pose = np.eye(4)[None].copy()
    pose[0, 2, 2] = np.nextafter(1.0, 2.0)
    for geometry in (coal.Cylinder(0.05, 0.2), coal.Cone(0.05, 0.2)):
        assert lowest_point(geometry, pose) == pytest.approx([-0.1], abs=1e-12)


def geometry_object(shape: str, size: dict, placement: np.ndarray) -> pin.GeometryObject:
    return pin.GeometryObject('g', 0, pin.SE3(placement[:3, :3], placement[:3, 3]),
                              primitive(shape, size))


def test_only_a_sphere_or_an_upright_solid_of_revolution_on_the_axis_is_round():
    upright, flipped, tilted = np.eye(4), np.eye(4), np.eye(4)
    flipped[:3, :3] = pin.rpy.rpyToMatrix(math.pi, 0.0, 0.0)
    tilted[:3, :3] = pin.rpy.rpyToMatrix(0.01, 0.0, 0.0)
    off, edge = np.eye(4), np.eye(4)
    off[:3, 3] = [1e-6, 0.0, 0.3]
    edge[:3, 3] = [1e-9, 0.0, 0.3]      # the axis's tolerance, not within it
    high = np.eye(4)
    high[:3, 3] = [0.0, 0.0, 0.7]
    turned = high.copy()
    turned[:3, :3] = pin.rpy.rpyToMatrix(0.0, 0.0, 1.1)
    size = {'radius': 0.05, 'half_length': 0.1, 'half_sides': (0.05, 0.05, 0.05)}
    cases = {('Sphere', 'upright'): True, ('Sphere', 'tilted'): True,
             ('Sphere', 'off'): False, ('Sphere', 'edge'): False}
    for shape in ('Cylinder', 'Capsule', 'Cone'):
        cases.update({(shape, 'upright'): True, (shape, 'flipped'): True,
                      (shape, 'high'): True, (shape, 'turned'): True,
                      (shape, 'tilted'): False, (shape, 'off'): False})
    cases[('Box', 'upright')] = False
    placements = {'upright': upright, 'flipped': flipped, 'tilted': tilted, 'off': off,
                  'edge': edge, 'high': high, 'turned': turned}
    for (shape, where), round_ in cases.items():
        geometry = geometry_object(shape, size, placements[where])
        assert bool(collision_split._round_about_axis(geometry, placements[where])) is \
            round_, (shape, where)


def by_hand(robot):
    """Each collision pair's kind by the robot's own names: what the split must give."""
    arm = {robot.model.getJointId(name) for name in robot.arm_joints}
    objects = robot.collision_model.geometryObjects
    build, query = set(), set()
    for pair in robot.collision_model.collisionPairs:
        a, b = objects[pair.first], objects[pair.second]
        if a.parentJoint not in arm and b.parentJoint not in arm:
            continue
        other = a if a.parentJoint not in arm else b
        is_round = other.parentJoint in arm or other.name == 'lift_link_0'
        (build if is_round else query).add((pair.first, pair.second))
    return build, query


def pairs(model: pin.GeometryModel) -> set:
    return {(pair.first, pair.second) for pair in model.collisionPairs}


def mount_frame_points(robot, name: str) -> np.ndarray:
    """Return a named collision box's corners in the mount frame, the lift down."""
    model, data = robot.model, robot.model.createData()
    q = robot.configuration(np.zeros(len(robot.arm_joints)), robot.lift_limits_m[0])
    pin.framesForwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, robot.collision_model,
                                 pin.GeometryData(robot.collision_model), q)
    index = robot.collision_model.getGeometryId(name)
    geometry = robot.collision_model.geometryObjects[index]
    world_T_geometry = data.oMi[geometry.parentJoint] * geometry.placement
    mount = data.oMf[model.getFrameId(robot.arm_mount_link)]
    local = mount.inverse() * world_T_geometry
    corners = surface_points('Box', {'half_sides': geometry.geometry.halfSide})
    return corners @ local.rotation.T + local.translation


def test_the_reference_robots_pairs_split_by_what_joint_1_and_the_lift_change(
        reference_robot):
    split = split_collisions(reference_robot)
    build, query = by_hand(reference_robot)
    assert pairs(split.build_model) == build and pairs(split.query_model) == query
    assert len(build) > 10 and len(query) >= 5
    # Every pair with an arm link is in exactly one of the two; the others in neither.
    arm = {reference_robot.model.getJointId(name) for name in reference_robot.arm_joints}
    objects = reference_robot.collision_model.geometryObjects
    assert build.isdisjoint(query)
    assert build | query == {(p.first, p.second)
                             for p in reference_robot.collision_model.collisionPairs
                             if objects[p.first].parentJoint in arm or
                             objects[p.second].parentJoint in arm}
    assert split.arm_geometries == [
        (index, sorted(arm).index(g.parentJoint)) for index, g in enumerate(objects)
        if g.parentJoint in arm]
    # The base box stays on the floor: its top in the mount frame (lift down); nothing
    # off the axis rides on the lift.
    assert split.stationary_top_m == pytest.approx(
        mount_frame_points(reference_robot, 'base_link_0')[:, 2].max(), abs=1e-9)
    assert split.carried_top_m == -np.inf
    # The models share the robot's geometry, not its pairs.
    assert split.build_model.ngeoms == split.query_model.ngeoms == len(objects)
    assert len(reference_robot.collision_model.collisionPairs) > len(build) + len(query) - 1


#: The lift's column, and after it a box riding on the lift beside the column (not round
#: about joint 1's axis).
_COLUMN = '<cylinder radius="0.08" length="0.58"/></geometry>\n    </collision>\n'
CARRIED_BOX = (_COLUMN, _COLUMN + '    <collision>\n      <origin xyz="0.1 0.15 -0.05" '
               'rpy="0 0 0"/>\n      <geometry><box size="0.1 0.1 0.06"/></geometry>\n    '
               '</collision>\n')


def test_a_part_the_lift_carries_off_the_axis_goes_to_the_queries(tmp_path):
    robot = load_robot(edited_robot_files(tmp_path, urdf_edits=[CARRIED_BOX]))
    split = split_collisions(robot)
    objects = robot.collision_model.geometryObjects
    box = robot.collision_model.getGeometryId('lift_link_1')
    assert type(objects[box].geometry).__name__ == 'Box'
    with_box = {p for p in pairs(robot.collision_model) if box in p}
    assert with_box and with_box <= pairs(split.query_model)
    assert not any(box in p for p in pairs(split.build_model))
    # Its top in the mount frame: 8 cm below the mount, 3 cm above the box's centre.
    top = mount_frame_points(robot, 'lift_link_1')[:, 2].max()
    assert split.carried_top_m == pytest.approx(top, abs=1e-9)
    assert split.carried_top_m == pytest.approx(-0.05 - 0.08 + 0.03, abs=1e-9)
    reference = split_collisions(load_robot())
    assert split.stationary_top_m == pytest.approx(reference.stationary_top_m, abs=1e-12)


#: A camera on a pan joint of its own, on the lift: not neighbouring the base's joint, so
#: the robot has a collision pair without an arm link (base box - camera), in neither.
CAMERA = ('  <link name="arm_mount"/>\n',
          '  <link name="camera">\n    <collision>\n      <origin xyz="0.12 0 0" '
          'rpy="0 0 0"/>\n      <geometry><box size="0.04 0.06 0.04"/></geometry>\n    '
          '</collision>\n  </link>\n  <joint name="camera_joint" type="revolute">\n    '
          '<parent link="lift_link"/>\n    <child link="camera"/>\n    <origin '
          'xyz="0 0 -0.3" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n    <limit lower="-1" '
          'upper="1" velocity="1" effort="10"/>\n  </joint>\n\n  <link name="arm_mount"/>\n')


def test_pairs_without_an_arm_link_are_in_neither_and_the_rest_split(tmp_path):
    robot = load_robot(edited_robot_files(tmp_path, urdf_edits=[CAMERA]))
    split = split_collisions(robot)
    camera = robot.collision_model.getGeometryId('camera_0')
    everything = pairs(robot.collision_model)
    build, query = by_hand(robot)
    arm_free = everything - build - query
    # A pair of two non-arm links comes before arm pairs in the robot's list.
    assert arm_free == {(robot.collision_model.getGeometryId('base_link_0'), camera)} or \
        arm_free == {(camera, robot.collision_model.getGeometryId('base_link_0'))}
    assert min(arm_free) < max(build | query)
    assert pairs(split.build_model) == build and pairs(split.query_model) == query
    assert {p for p in query if camera in p}
    # The camera pans off the axis on its own joint: a stationary part (its top counts).
    assert split.stationary_top_m == pytest.approx(max(
        mount_frame_points(robot, 'base_link_0')[:, 2].max(),
        mount_frame_points(robot, 'camera_0')[:, 2].max()), abs=1e-9)


def test_the_tops_are_taken_with_the_lift_at_its_lower_limit(tmp_path):
    # The lift's travel from 0.1 m: the mount rides 0.1 m higher at the build's lift, so
    # the base's top sits 0.1 m lower in its frame; the carried box's top does not move.
    robot = load_robot(edited_robot_files(tmp_path, urdf_edits=[
        CARRIED_BOX, ('lower="0.0" upper="0.5"', 'lower="0.1" upper="0.5"')]))
    assert robot.lift_limits_m[0] == 0.1
    split = split_collisions(robot)
    reference = split_collisions(load_robot())
    assert split.stationary_top_m == pytest.approx(reference.stationary_top_m - 0.1, abs=1e-9)
    assert split.stationary_top_m == pytest.approx(
        mount_frame_points(robot, 'base_link_0')[:, 2].max(), abs=1e-9)
    assert split.carried_top_m == pytest.approx(-0.05 - 0.08 + 0.03, abs=1e-9)


@pytest.mark.parametrize('margin_m', [0.0, 0.015])
def test_geometry_data_counts_pairs_within_the_margin(reference_robot, margin_m):
    split = split_collisions(reference_robot)
    data = geometry_data(split.query_model, margin_m)
    assert len(data.collisionRequests) == len(split.query_model.collisionPairs)
    assert all(r.security_margin == margin_m for r in data.collisionRequests)


def arm_base_free(robot, arm_q, lift, margin_m):
    """Tell, by coal's distance of each arm geometry to the base box, if q is free."""
    model, data = robot.model, robot.model.createData()
    geometries = robot.collision_model
    geometry_scratch = pin.GeometryData(geometries)
    q = robot.configuration(arm_q, lift)
    pin.updateGeometryPlacements(model, data, geometries, geometry_scratch, q)
    base = geometries.getGeometryId('base_link_0')
    arm = {model.getJointId(name) for name in robot.arm_joints}
    disabled = {(p.first, p.second) for p in geometries.collisionPairs}
    for index, g in enumerate(geometries.geometryObjects):
        if g.parentJoint not in arm or (min(base, index), max(base, index)) not in disabled:
            continue
        request, result = coal.DistanceRequest(), coal.DistanceResult()
        distance = coal.distance(geometries.geometryObjects[base].geometry,
                                 geometry_scratch.oMg[base],
                                 g.geometry, geometry_scratch.oMg[index], request, result)
        if distance <= margin_m:
            return False
    return True


@pytest.mark.parametrize('margin_m', [0.0, 0.03])
def test_query_collisions_are_the_arms_distances_to_the_base(reference_robot, margin_m):
    # Arm configurations reaching down past the base at both ends of the lift: free is
    # coal's distance of each arm geometry to the base box above the margin.
    rng = np.random.default_rng(11)
    arm_q = rng.uniform(-math.pi, math.pi, (150, 6))
    arm_q[:, 1] = rng.uniform(0.2, math.pi, 150)
    lifts = rng.choice([0.0, 0.5], 150)
    collisions = QueryCollisions(reference_robot, margin_m)
    assert collisions.description_hash == reference_robot.description_hash
    got = collisions.free(reference_robot, arm_q, lifts)
    expected = [arm_base_free(reference_robot, q, lift, margin_m)
                for q, lift in zip(arm_q, lifts)]
    assert got.dtype == bool and got.tolist() == expected
    assert 10 < got.sum() < 140
    # The lift matters: the same arm configurations at the other end answer otherwise.
    other = collisions.free(reference_robot, arm_q, 0.5 - lifts)
    assert not np.array_equal(other, got)
    assert collisions.free(reference_robot, arm_q[:0], lifts[:0]).shape == (0,)


def test_query_collisions_margin_turns_near_misses_into_collisions(reference_robot):
    rng = np.random.default_rng(12)
    arm_q = rng.uniform(-math.pi, math.pi, (150, 6))
    arm_q[:, 1] = rng.uniform(0.2, math.pi, 150)
    lifts = np.zeros(150)
    tight = QueryCollisions(reference_robot, 0.0).free(reference_robot, arm_q, lifts)
    loose = QueryCollisions(reference_robot, 0.05).free(reference_robot, arm_q, lifts)
    assert not np.any(loose & ~tight) and np.any(tight & ~loose)


def test_without_query_pairs_every_configuration_is_free(reference_robot, monkeypatch):
    collisions = QueryCollisions(reference_robot, 0.0)
    collisions.model.removeAllCollisionPairs()
    down = np.tile([0.0, -2.5, 0.0, 0.0, 0.0, 0.0], (3, 1))
    assert collisions.free(reference_robot, down, np.zeros(3)).tolist() == [True] * 3
    assert not hasattr(collisions._scratch, 'data')     # nothing made for no pair


def test_each_thread_gets_scratch_of_its_own(reference_robot):
    collisions = QueryCollisions(reference_robot, 0.02)
    mine = collisions.scratch()
    assert collisions.scratch()[0] is mine[0] and collisions.scratch()[1] is mine[1]
    assert all(r.security_margin == 0.02 for r in mine[1].collisionRequests)
    theirs = []
    thread = threading.Thread(target=lambda: theirs.append(collisions.scratch()))
    thread.start()
    thread.join()
    assert theirs[0][0] is not mine[0] and theirs[0][1] is not mine[1]
