"""The reachability map: closed-form and brute-force oracles, the file, bad input."""

from dataclasses import replace
import json
import math
import re
import threading

from bpo_ros.core.arm_reach import ArmReach, world_T_base
from bpo_ros.core.collision_split import split_collisions
from bpo_ros.core.environment import Occupancy
from bpo_ros.core.errors import ConfigurationError, InputError, ReachabilityMapError
from bpo_ros.core.kinematics import arm_chain, forward_kinematics
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.reachability_format import direction_bin, direction_bin_geometry, MapOptions
from bpo_ros.core.robot import load_robot
import coal
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial import cKDTree

from ..conftest import DATA


@pytest.fixture(scope='module')
def planar_robot():
    return load_robot(DATA / 'planar_robot.yaml')


@pytest.fixture(scope='module')
def planar_map(planar_robot):
    return ReachabilityMap.build(planar_robot, MapOptions(
        resolution_m=0.01, samples_per_joint=180, approach_cone_deg=90.0,
        direction_bins_per_face=8, configurations_per_bin=4))


@pytest.fixture(scope='module')
def small_map(reference_robot):
    return ReachabilityMap.build(reference_robot, MapOptions(
        samples_per_joint=10, configurations_per_bin=32, resolution_m=0.05))


def test_direction_bins_round_trip():
    for per_face in (1, 4, 12):
        centres, radii = direction_bin_geometry(per_face)
        assert len(centres) == 6 * per_face ** 2
        assert np.array_equal(direction_bin(centres, per_face), np.arange(len(centres)))
        directions = np.random.default_rng(per_face).normal(size=(5000, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        bins = direction_bin(directions, per_face)
        angle = np.arccos(np.clip(np.einsum('ij,ij->i', directions, centres[bins]), -1, 1))
        assert np.all(angle <= radii[bins] + 1e-9)


def planar_expected(points_in_mount, directions):
    """Answer in closed form for the planar test arm: links 0.3, 0.2 m; shoulder 0.1 m up."""
    l1, l2 = 0.3, 0.2
    rho = np.hypot(points_in_mount[:, 0], points_in_mount[:, 1])
    height = points_in_mount[:, 2] - 0.1
    distance = np.hypot(rho, height)
    reachable_position = (distance >= l1 - l2) & (distance <= l1 + l2)
    best = np.full(len(rho), -np.inf)
    azimuth = np.arctan2(points_in_mount[:, 1], points_in_mount[:, 0])
    along = np.stack([np.cos(azimuth), np.sin(azimuth)], axis=1)
    cos_elbow = np.clip((distance ** 2 + l1 ** 2 - l2 ** 2) / (2 * l1 * distance), -1, 1)
    for sign in (1.0, -1.0):    # elbow up and elbow down
        angle = np.arctan2(height, rho) + sign * np.arccos(cos_elbow)
        elbow = np.stack([l1 * np.cos(angle), l1 * np.sin(angle)], axis=1)
        link = (np.stack([rho, height], axis=1) - elbow) / l2
        tool_direction = np.concatenate([link[:, :1] * along, link[:, 1:]], axis=1)
        best = np.maximum(best, np.einsum('ij,ij->i', tool_direction, directions))
    return reachable_position, distance, best


def test_planar_arm_matches_its_closed_form(planar_robot, planar_map):
    rng = np.random.default_rng(0)
    count = 4000
    mount = planar_robot.base_T_mount(0.0)
    points = rng.uniform([-0.6, -0.6, -0.5], [0.6, 0.6, 0.7], (count, 3))
    directions = rng.normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    position_ok, distance, best_cosine = planar_expected(points, directions)
    expected = position_ok & (best_cosine >= 0.0)
    # Leave out what sampling cannot decide: near the workspace's edges or the cone's.
    clear = (np.abs(distance - 0.5) > 0.03) & (np.abs(distance - 0.1) > 0.03) & \
        (np.abs(best_cosine) > 0.2)
    world = points + mount[:3, 3]
    result = ArmReach(planar_robot, planar_map).query(np.zeros((1, 3)), world, -directions)
    got = result.reachable[0]
    assert expected[clear].sum() > 300 and (~expected[clear]).sum() > 300
    agreement = np.mean(got[clear] == expected[clear])
    assert agreement >= 0.98, f'agreement with the closed form {agreement:.3f}'
    # A cell holds reachable and unreachable points near the workspace's edge; beyond a
    # cell's diagonal the map never claims a point.
    far = (distance > 0.5 + 0.015) | (distance < 0.1 - 0.015)
    assert not np.any(got & far), "claims a point out of the arm's reach"
    # The claimed configurations are inside the cone.
    assert np.all(result.approach_angle_deg[0][got] <= 90.0 + 1e-3)


def brute_force(reachability_map, robot, base, lift, centres, normals, cone_deg):
    """Scan every stored configuration: same cell, inside the cone, best manipulability."""
    arrays = reachability_map.arrays
    count = len(arrays['config_azimuth'])
    q = reachability_map.joint_configurations(np.arange(count), np.zeros(count))
    tool = forward_kinematics(arm_chain(robot), q).tool_positions
    resolution = reachability_map.resolution_m
    config_cell = np.stack([np.floor(np.hypot(tool[:, 0], tool[:, 1]) / resolution),
                            np.floor(tool[:, 2] / resolution)], axis=1)
    world_T_mount = np.eye(4)
    world_T_mount[:2, :2] = [[math.cos(base[2]), -math.sin(base[2])],
                             [math.sin(base[2]), math.cos(base[2])]]
    world_T_mount[:2, 3] = base[:2]
    world_T_mount = world_T_mount @ robot.base_T_mount(lift)
    reachable = np.zeros(len(centres), dtype=bool)
    best = np.zeros(len(centres))
    for j in range(len(centres)):
        point = world_T_mount[:3, :3].T @ (centres[j] - world_T_mount[:3, 3])
        inward = -world_T_mount[:3, :3].T @ normals[j]
        azimuth = math.atan2(point[1], point[0])
        cell = [math.floor(math.hypot(point[0], point[1]) / resolution),
                math.floor(point[2] / resolution)]
        for c in np.flatnonzero(np.all(config_cell == cell, axis=1)):
            turn = azimuth - float(arrays['config_azimuth'][c])
            rotation = np.array([[math.cos(turn), -math.sin(turn), 0],
                                 [math.sin(turn), math.cos(turn), 0], [0, 0, 1]])
            approach = rotation @ _approach_at_zero(robot, q[c])
            if approach @ inward >= math.cos(math.radians(cone_deg)) - 1e-4:
                reachable[j] = True
                best[j] = max(best[j], float(arrays['config_manipulability'][c]))
    return reachable, best


def _approach_at_zero(robot, q):
    return forward_kinematics(arm_chain(robot), q[None]).approach[0]


def test_query_agrees_with_a_brute_force_scan(reference_robot, small_map):
    rng = np.random.default_rng(1)
    base, lift = np.array([0.3, -0.2, 0.7]), 0.3
    mount = np.array([0.3, -0.2, 0.0]) + [0.15 * math.cos(0.7), 0.15 * math.sin(0.7), 0.83]
    # Discs above the mount: the base below cannot be hit, so only the lookup is tested.
    centres = mount + rng.uniform([-0.8, -0.8, 0.15], [0.8, 0.8, 0.8], (150, 3))
    normals = rng.normal(size=(150, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    result = ArmReach(reference_robot, small_map).query(base[None], centres, normals, lift)
    expected, best = brute_force(small_map, reference_robot, base, lift, centres, normals, 20.0)
    assert expected.sum() > 20
    assert np.array_equal(result.reachable[0], expected)
    manip = result.manipulability[0]
    assert np.all(manip <= best + 1e-5)
    assert np.mean(np.isclose(manip[expected], best[expected], rtol=1e-5)) >= 0.9
    angle = result.approach_angle_deg[0][expected]
    assert np.all(angle <= 20.0 + 1e-3)


def test_joint_configurations_of_a_query_reach_the_disc_cell(reference_robot, small_map):
    rng = np.random.default_rng(2)
    base, lift = np.array([0.0, 0.0, 0.0]), 0.1
    centres = rng.uniform([-0.5, -0.9, 0.7], [1.0, 0.9, 1.3], (150, 3))
    normals = rng.normal(size=(150, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    result = ArmReach(reference_robot, small_map).query(base[None], centres, normals, lift)
    assert result.reachable.sum() > 10
    for j in np.flatnonzero(result.reachable[0]):
        q = result.joint_configuration(0, j)
        tool = reference_robot.frame_pose(reference_robot.configuration(q, lift), 'tool0')
        mount_point = np.linalg.inv(reference_robot.base_T_mount(lift)) @ \
            np.r_[tool[:3, 3], 1.0]
        disc = np.linalg.inv(reference_robot.base_T_mount(lift)) @ np.r_[centres[j], 1.0]
        cell = small_map.resolution_m
        assert math.floor(math.hypot(*mount_point[:2]) / cell) == \
            math.floor(math.hypot(*disc[:2]) / cell)
        assert math.floor(mount_point[2] / cell) == math.floor(disc[2] / cell)
        assert math.degrees(math.acos(np.clip(-tool[:3, 2] @ normals[j], -1, 1))) <= 20.001
    with pytest.raises(InputError, match='not reachable'):
        result.joint_configuration(0, int(np.flatnonzero(~result.reachable[0])[0]))


def test_a_first_joint_held_off_zero_turns_to_each_disc(tmp_path):
    # Joint 1 limited to [0.5, 5.5] rad: the build holds it at 0.5, not 0, and every
    # query recovers joint 1 as held + azimuth turn. Oracle: pinocchio's tool pose of each
    # answered configuration (shares nothing with the map's key and turn).
    from .conftest import edited_robot_files
    # The shoulder pan joint's limits (its child link makes the text unique).
    pan = '<child link="shoulder_link"/>\n    <origin xyz="0 0 0" rpy="0 0 0"/>\n    ' \
        '<axis xyz="0 0 1"/>\n    <limit '
    robot = load_robot(edited_robot_files(tmp_path, urdf_edits=[
        (pan + 'lower="-6.283185307179586" upper="6.283185307179586"',
         pan + 'lower="0.5" upper="5.5"')]))
    built = ReachabilityMap.build(robot, MapOptions(samples_per_joint=10, resolution_m=0.05,
                                                    configurations_per_bin=32))
    assert built.first_joint_held_rad == 0.5
    rng = np.random.default_rng(4)
    base, lift = np.array([0.2, -0.1, 0.4]), 0.2
    centres = rng.uniform([-0.6, -1.0, 0.9], [1.1, 0.8, 1.4], (200, 3))
    normals = rng.normal(size=(200, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    result = ArmReach(robot, built).query(base[None], centres, normals, lift)
    assert result.reachable.sum() > 20
    world_T_robot = world_T_base(base[None])[0]
    world_T_mount = world_T_robot @ robot.base_T_mount(lift)
    cell = built.resolution_m
    for j in np.flatnonzero(result.reachable[0]):
        q = result.joint_configuration(0, j)
        assert 0.5 - 1e-9 <= q[0] <= 5.5 + 1e-9
        tool = world_T_robot @ robot.frame_pose(robot.configuration(q, lift), 'tool0')
        tool_in_mount = np.linalg.solve(world_T_mount, np.r_[tool[:3, 3], 1.0])
        disc_in_mount = np.linalg.solve(world_T_mount, np.r_[centres[j], 1.0])
        assert math.floor(math.hypot(*tool_in_mount[:2]) / cell + 1e-9) == \
            math.floor(math.hypot(*disc_in_mount[:2]) / cell + 1e-9)
        assert math.floor(tool_in_mount[2] / cell + 1e-9) == \
            math.floor(disc_in_mount[2] / cell + 1e-9)
        # Turned to the disc's azimuth exactly (the map's symmetry), to rounding.
        gap = math.atan2(tool_in_mount[1], tool_in_mount[0]) - \
            math.atan2(disc_in_mount[1], disc_in_mount[0])
        assert abs(math.remainder(gap, 2 * math.pi)) < 1e-6
        assert math.degrees(math.acos(np.clip(-tool[:3, 2] @ normals[j], -1, 1))) <= 20.001


def test_self_colliding_configurations_are_removed(reference_robot):
    built = ReachabilityMap.build(reference_robot, MapOptions(samples_per_joint=4,
                                                              collision_margin_m=0.0))
    grid = built.metadata['joint_grid']
    # One turn centred in each range, half a step in from the ends: no sample on a limit.
    assert np.allclose(grid[1], [-0.75 * math.pi, -0.25 * math.pi, 0.25 * math.pi,
                                 0.75 * math.pi])
    data = reference_robot.model.createData()
    split = split_collisions(reference_robot)
    geometry_data = pin.GeometryData(split.build_model)
    colliding = 0
    for index in np.ndindex(4, 4, 4, 4):
        q = np.array([0.0] + [grid[k][i] for k, i in enumerate(index)] + [0.0])
        colliding += pin.computeCollisions(reference_robot.model, data, split.build_model,
                                           geometry_data, reference_robot.configuration(q), True)
    assert colliding > 0
    assert built.metadata['collision_free_configurations'] == 4 ** 4 - colliding


def test_every_answered_configuration_is_free_of_the_whole_robot(reference_robot, small_map):
    # Oracle: pinocchio's check of every self-collision pair of the robot (the base, the
    # lift and the arm), which shares nothing with the query's split of the pairs between
    # the map's build and its queries. Discs low around the mount, where the arm reaches
    # down past the base.
    centres, normals = _low_discs(300, 21)
    reach = ArmReach(reference_robot, small_map)
    data = reference_robot.model.createData()
    geometry_data = pin.GeometryData(reference_robot.collision_model)
    answered = 0
    for lift in (0.0, 0.3):
        result = reach.query(np.zeros((1, 3)), centres, normals, lift)
        for disc in np.flatnonzero(result.reachable[0]):
            q = reference_robot.configuration(result.joint_configuration(0, disc), lift)
            assert not pin.computeCollisions(reference_robot.model, data,
                                             reference_robot.collision_model, geometry_data,
                                             q, True), (lift, disc)
            answered += 1
    assert answered > 40


def test_joint_1_is_turned_within_its_limits(reference_robot, small_map):
    # The reference arm's joint 1 turns all the way round: narrowed here to 1 rad, so the
    # azimuth of some discs leaves no configuration within it.
    centres, normals = _low_discs(300, 22)
    metadata = dict(small_map.metadata)
    limits = [list(limit) for limit in metadata['joint_limits']]
    limits[0][:2] = [-0.5, 0.5]
    narrowed = ReachabilityMap(dict(small_map.arrays), dict(metadata, joint_limits=limits))
    bases = np.array([[0.0, 0.0, 0.0], [0.1, 0.2, 2.0]])
    full = ArmReach(reference_robot, small_map).query(bases, centres, normals, 0.2)
    part = ArmReach(reference_robot, narrowed).query(bases, centres, normals, 0.2)
    assert part.reachable.sum() > 10 and part.reachable.sum() < 0.6 * full.reachable.sum()
    assert not np.any(part.reachable & ~full.reachable)
    turned = part.first_joint_rad[part.reachable]
    assert turned.min() >= -0.5 - 1e-9 and turned.max() <= 0.5 + 1e-9


def test_save_and_load_round_trip(tmp_path, reference_robot, small_map):
    path = small_map.save(tmp_path / 'map.npz')
    loaded = ReachabilityMap.load(path, reference_robot)
    assert loaded.metadata == json.loads(json.dumps(small_map.metadata))
    for name, array in small_map.arrays.items():
        assert np.array_equal(loaded.arrays[name], array)
        assert loaded.arrays[name].dtype == array.dtype
    assert list(tmp_path.iterdir()) == [path]          # no temporary file left behind


def test_a_map_of_another_robot_is_refused(tmp_path, reference_robot, planar_robot, planar_map):
    path = planar_map.save(tmp_path / 'planar.npz')
    with pytest.raises(ReachabilityMapError) as error:
        ReachabilityMap.load(path, reference_robot)
    message = str(error.value)
    assert planar_robot.description_hash in message
    assert reference_robot.description_hash in message
    assert 'build_reachability_map' in message
    with pytest.raises(ReachabilityMapError, match='built for robot hash'):
        ArmReach(reference_robot, planar_map)


def test_another_format_version_is_refused(tmp_path, small_map):
    metadata = dict(small_map.metadata, format_version=999)
    path = tmp_path / 'future.npz'
    np.savez(path, metadata=np.frombuffer(json.dumps(metadata).encode(), np.uint8),
             **small_map.arrays)
    with pytest.raises(ReachabilityMapError, match='format version 999'):
        ReachabilityMap.load(path)


def _write(path, arrays, metadata):
    np.savez(path, metadata=np.frombuffer(json.dumps(metadata).encode(), np.uint8), **arrays)
    return path


def _low_discs(count, seed):
    """Discs around and below the arm mount: queries meet the base and the environment."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform([-0.3, -0.9, 0.2], [1.1, 0.9, 1.2], (count, 3))
    normals = [0.0, 0.0, 1.0] + rng.normal(scale=0.6, size=(count, 3))
    return centres, normals / np.linalg.norm(normals, axis=1, keepdims=True)


def test_a_missing_metadata_key_is_a_map_error_not_a_key_error(
        tmp_path, reference_robot, small_map):
    centres, normals = _low_discs(60, 12)
    bases = np.array([[0.0, 0.0, 0.0], [0.2, -0.1, 1.0]])
    wall = Occupancy(np.random.default_rng(3).uniform([0.3, -0.3, 0.5], [0.5, 0.3, 1.5],
                                                      (400, 3)))
    reach = ArmReach(reference_robot, small_map)
    expected = reach.query(bases, centres, normals, 0.2, wall).reachable
    metadata = small_map.metadata
    held = {k: v for k, v in metadata['held_joints'].items()
            if k != metadata['arm_joints'][0]}
    variants = {f'no {key}': {k: v for k, v in metadata.items() if k != key}
                for key in metadata}
    variants.update({f'no options.{key}': dict(metadata, options={
        k: v for k, v in metadata['options'].items() if k != key})
        for key in metadata['options']})
    variants['held_joints without joint 1'] = dict(metadata, held_joints=held)
    variants['joint_limits of one joint'] = dict(metadata, joint_limits=[[-3.0, 3.0]])
    variants['a list, not a mapping'] = [metadata]
    refused = 0
    for index, (name, damaged) in enumerate(variants.items()):
        path = _write(tmp_path / f'{index}.npz', dict(small_map.arrays), damaged)
        try:
            loaded = ReachabilityMap.load(path, reference_robot)
        except ReachabilityMapError as error:
            refused += 1
            assert 'build_reachability_map' in str(error), name
            continue
        # What loads answers as the intact map does (the key was one the map does not read).
        got = ArmReach(reference_robot, loaded).query(bases, centres, normals, 0.2, wall).reachable
        assert np.array_equal(got, expected), name
    assert refused >= 20
    # Wrapping arrays and metadata directly: the same typed error.
    with pytest.raises(ReachabilityMapError, match='radial_cells'):
        ReachabilityMap(dict(small_map.arrays), variants['no radial_cells'])
    with pytest.raises(ReachabilityMapError, match='robot_hash'):
        ArmReach(reference_robot, ReachabilityMap(dict(small_map.arrays),
                                                  variants['no robot_hash']))


def test_the_map_keeps_nothing_of_the_robots_that_ask_it(reference_robot, small_map):
    # The robot's caches (chain, collision pairs, scratch) are the ArmReach's: a map shared
    # by queries of several ArmReach objects is never written.
    fresh = ReachabilityMap(dict(small_map.arrays), small_map.metadata)
    before = {name: id(value) for name, value in vars(fresh).items()}
    centres, normals = _low_discs(80, 31)
    bases = np.array([[0.0, 0.0, 0.0], [0.1, -0.1, 2.0]])
    answers = [ArmReach(reference_robot, fresh).query(bases, centres, normals, 0.2).reachable
               for _ in range(2)]
    assert answers[0].any() and np.array_equal(answers[0], answers[1])
    assert {name: id(value) for name, value in vars(fresh).items()} == before


def test_concurrent_queries_from_two_threads_answer_as_sequential_ones(reference_robot,
                                                                       small_map):
    wall = Occupancy(np.random.default_rng(6).uniform([0.3, -0.3, 0.5], [0.5, 0.3, 1.5],
                                                      (400, 3)))
    inputs = []
    for seed in range(2):
        centres, normals = _low_discs(200, 20 + seed)
        bases = np.random.default_rng(seed).uniform([-0.2, -0.2, -3.0], [0.2, 0.2, 3.0],
                                                    (8, 3))
        inputs.append((bases, centres, normals, 0.1 + 0.2 * seed))
    # One query object for both threads, as the planner node's workers share one.
    reach = ArmReach(reference_robot, ReachabilityMap(dict(small_map.arrays), small_map.metadata))

    def ask(bases, centres, normals, lift):
        result = reach.query(bases, centres, normals, lift, wall)
        return result.reachable, result.config_index, result.first_joint_rad

    sequential = [ask(*one) for one in inputs]
    # The base is in reach of these discs: the per-thread collision data is exercised.
    assert all(answer[0].sum() > 40 for answer in sequential)
    for _ in range(3):
        answers, start = [None, None], threading.Barrier(2)

        def run(i):
            start.wait()
            answers[i] = [ask(*inputs[i]) for _ in range(3)]

        threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        for i in range(2):
            for answer in answers[i]:
                for got, want in zip(answer, sequential[i]):
                    assert np.array_equal(got, want)
    # CPython runs pinocchio's collision calls under the GIL, so a shared scratch would
    # rarely show above; each thread must have its own (the node runs queries unlocked).
    scratch = []
    worker = threading.Thread(target=lambda: scratch.append(
        (reach.collisions, reach.collisions.scratch())))
    worker.start()
    worker.join()
    collisions = reach.collisions
    assert collisions is scratch[0][0]                  # the collision pairs are shared
    mine = collisions.scratch()
    assert mine[0] is not scratch[0][1][0] and mine[1] is not scratch[0][1][1]
    assert collisions.scratch()[1] is mine[1]


@pytest.mark.parametrize('value', ['-1', 'the grid size'])
def test_a_joint_grid_index_outside_its_grid_is_refused(tmp_path, small_map, value):
    # As a map built elsewhere (or altered, its hash made anew) may hold them: signed
    # indices, one of them -1 (which would read the grid from its end) or one past it.
    from bpo_ros.core.reachability_format import content_hash, write_map_file
    arrays = dict(small_map.arrays)
    index = arrays['config_grid_index'].astype(np.int16)
    size = len(small_map.metadata['joint_grid'][1])
    index[5, 1] = -1 if value == '-1' else size
    arrays['config_grid_index'] = index

    def written(name):
        return write_map_file(tmp_path / name, arrays, dict(
            small_map.metadata, content_hash=content_hash(arrays, small_map.metadata)))
    low, high = index.min(axis=0).tolist(), index.max(axis=0).tolist()
    with pytest.raises(ReachabilityMapError, match=re.escape(
            f'array config_grid_index reaches {low} .. {high}; the joint grids hold ')):
        ReachabilityMap.load(written('outside.npz'))
    # The same signed indices within their grids load.
    index[5, 1] = size - 1
    ReachabilityMap.load(written('inside.npz'))


@pytest.mark.parametrize('damage', ['truncate', 'garbage', 'missing'])
def test_damaged_files_give_a_clear_error(tmp_path, small_map, damage):
    path = small_map.save(tmp_path / 'map.npz')
    if damage == 'truncate':
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
        match = 'truncated or corrupt'
    elif damage == 'garbage':
        path.write_bytes(b'not a map' * 100)
        match = 'truncated or corrupt'
    else:
        path.unlink()
        match = 'does not exist'
    with pytest.raises(ReachabilityMapError, match=match):
        ReachabilityMap.load(path)


def test_occupied_voxels_keep_the_arm_out(reference_robot, small_map):
    rng = np.random.default_rng(4)
    centres = rng.uniform([-0.2, -0.8, 0.7], [1.0, 0.8, 1.3], (200, 3))
    normals = rng.normal(size=(200, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    bases = np.array([[0.0, 0.0, 0.0], [0.1, 0.1, 0.3]])
    free = ArmReach(reference_robot, small_map).query(bases, centres, normals, 0.2)
    # A column of points standing up beside the robot, through the arm's working space.
    wall = np.stack(np.meshgrid(np.linspace(0.3, 0.5, 11), np.linspace(-0.3, 0.3, 31),
                                np.linspace(0.5, 1.6, 56)), axis=-1).reshape(-1, 3)
    occupancy = Occupancy(wall, resolution_m=0.02)
    blocked = ArmReach(reference_robot, small_map).query(bases, centres, normals, 0.2,
                                                         occupancy=occupancy)
    assert blocked.reachable.sum() < free.reachable.sum()
    chain = arm_chain(reference_robot)
    for i, j in zip(*np.nonzero(blocked.reachable)):
        q = blocked.joint_configuration(i, j)
        skeleton = forward_kinematics(chain, q[None]).skeleton[0]
        world_T_mount = np.eye(4)
        c, s = math.cos(bases[i, 2]), math.sin(bases[i, 2])
        world_T_mount[:2, :2] = [[c, -s], [s, c]]
        world_T_mount[:2, 3] = bases[i, :2]
        world_T_mount = world_T_mount @ reference_robot.base_T_mount(0.2)
        points = skeleton @ world_T_mount[:3, :3].T + world_T_mount[:3, 3]
        for k in np.flatnonzero(chain.segment_radii > 0):
            along = np.linspace(0, 1, 40)[:, None]
            segment = points[k] + along * (points[k + 1] - points[k])
            gap = np.min(np.linalg.norm(segment[:, None] - wall[None], axis=-1))
            assert gap > chain.segment_radii[k]


@pytest.mark.parametrize('bases, centres, normals, message', [
    ([[0, 0, np.nan]], [[1, 0, 1]], [[0, 0, 1]], 'base_poses has a non-finite value'),
    ([[0, 0, 0]], [[1, 0, np.inf]], [[0, 0, 1]], 'disc_centres has a non-finite value'),
    ([[0, 0, 0]], [[1, 0, 1]], [[0, 0, 0]], 'disc_normals row 0 has zero length'),
    ([[0, 0]], [[1, 0, 1]], [[0, 0, 1]], 'base_poses has shape'),
    ([[0, 0, 0]], [[1, 0, 1]], [[0, 0, 1], [0, 0, 1]], 'disc_normals has shape'),
])
def test_bad_query_input_is_named(reference_robot, small_map, bases, centres, normals, message):
    with pytest.raises(InputError, match=message):
        ArmReach(reference_robot, small_map).query(bases, centres, normals)


def test_bad_lift_and_cone_are_named(reference_robot, small_map):
    one = ([[0, 0, 0]], [[1, 0, 1]], [[0, 0, 1]])
    reach = ArmReach(reference_robot, small_map)
    for lift in (0.9, -0.01, 0.5 + 1e-6, [0.2, 0.6], float('nan')):
        with pytest.raises(InputError, match=r'^lift_heights_m .* outside the lift range '
                                             r'\[0\.0, 0\.5\] m$'):
            reach.query([[0, 0, 0], [0.1, 0, 0]], *one[1:], lift_heights_m=lift)
    for lift in (0.0, 0.5, 0.5 + 1e-10, [0.0, 0.5]):      # the ends (to rounding) are in
        reach.query([[0, 0, 0], [0.1, 0, 0]], *one[1:], lift_heights_m=lift)
    for cone in (30, 20.001, 0.0, -5.0):
        with pytest.raises(InputError, match=rf'^approach_cone_deg = {cone}; expected in '
                                             r'\(0, 20\.0\] \(the cone the map was built '
                                             r'for\)$'):
            reach.query(*one, approach_cone_deg=cone)
    reach.query(*one, approach_cone_deg=20.0 + 1e-10)
    with pytest.raises(InputError, match=r'^asked has shape \(1, 2\) and dtype bool; '
                                         r'expected bool \(1, 1\) \(base poses x discs\)$'):
        reach.query(*one, asked=np.ones((1, 2), dtype=bool))
    with pytest.raises(InputError, match=r'^asked has shape \(1, 1\) and dtype int64; '):
        reach.query(*one, asked=np.ones((1, 1), dtype=np.int64))


def test_a_narrower_cone_keeps_the_pairs_within_it(reference_robot, small_map):
    # Within 10 deg: exactly the 20 deg answers whose approach angle is within 10 deg,
    # or a later candidate of the pair that is (the ranking walks on).
    centres, normals = _low_discs(300, 23)
    reach = ArmReach(reference_robot, small_map)
    wide = reach.query(np.zeros((1, 3)), centres, normals, 0.2)
    narrow = reach.query(np.zeros((1, 3)), centres, normals, 0.2, approach_cone_deg=10.0)
    assert 10 < narrow.reachable.sum() < wide.reachable.sum()
    assert not np.any(narrow.reachable & ~wide.reachable)
    assert np.all(narrow.approach_angle_deg[narrow.reachable] <= 10.0 + 1e-6)
    within = wide.reachable & (wide.approach_angle_deg <= 10.0)
    assert np.all(narrow.reachable[within])
    assert np.array_equal(narrow.config_index[within], wide.config_index[within])


@pytest.mark.parametrize('options, message', [
    ({'resolution_m': 0.0}, 'resolution_m = 0.0'),
    ({'resolution_m': -0.03}, 'resolution_m = -0.03'),
    ({'samples_per_joint': 1}, 'samples_per_joint = 1'),
    ({'samples_per_joint': 2.5}, 'samples_per_joint = 2.5'),
    ({'approach_cone_deg': float('nan')}, 'approach_cone_deg = nan'),
])
def test_bad_build_options_are_named(options, message):
    with pytest.raises(ConfigurationError, match=message):
        MapOptions(**options)


def test_unknown_option_is_named():
    with pytest.raises(ConfigurationError, match='unknown reachability map option'):
        MapOptions.from_mapping({'voxel': 0.03})


def test_worker_processes_build_the_same_map(reference_robot):
    options = MapOptions(samples_per_joint=8, resolution_m=0.05)
    alone = ReachabilityMap.build(reference_robot, options, jobs=1)
    shared = ReachabilityMap.build(reference_robot, options, jobs=2)
    assert alone.content_hash == shared.content_hash
    with pytest.raises(ConfigurationError, match='jobs = 0'):
        ReachabilityMap.build(reference_robot, options, jobs=0)


def test_an_obstacle_across_the_only_way_to_a_disc_removes_exactly_that_disc(
        reference_robot, small_map):
    # Discs on a counter in front of the base, 0.3 m apart, facing up (where the coarse
    # map reaches them).
    centres = np.array([[0.45, y, 0.75] for y in (-0.45, -0.15, 0.15, 0.45)])
    normals = np.tile([0.0, 0.0, 1.0], (len(centres), 1))
    bases, lift = np.zeros((1, 3)), 0.0
    free = ArmReach(reference_robot, small_map).query(bases, centres, normals, lift)
    assert free.reachable[0].all()
    # The arm's last checked joint (the skeleton's second to last point) is the length of
    # the unchecked tool segment from the tool point, inside the 20 deg cone about the
    # normal, give or take a map cell (the map answers a cell, not the point): points
    # filling that cap block every way to disc 3, and no other.
    chain = arm_chain(reference_robot)
    skeleton = forward_kinematics(chain, np.zeros((1, 6))).skeleton[0]
    tool_m = float(np.linalg.norm(skeleton[-1] - skeleton[-2]))
    assert chain.segment_radii[-1] == 0.0 and np.all(chain.segment_radii[:-1] > 0)
    slop = small_map.resolution_m * math.sqrt(2.0)
    across = tool_m * math.sin(math.radians(20.0)) + slop
    grid = np.arange(-across, across + 1e-9, 0.02)
    cap = np.array([[centres[3, 0] + dx, centres[3, 1] + dy, centres[3, 2] + dz]
                    for dx in grid for dy in grid
                    for dz in np.arange(tool_m * math.cos(math.radians(20.0)) - slop,
                                        tool_m + slop + 1e-9, 0.02)])
    occupancy = Occupancy(cap, resolution_m=0.02)
    blocked = ArmReach(reference_robot, small_map).query(bases, centres, normals, lift,
                                                         occupancy=occupancy)
    assert blocked.reachable[0].tolist() == [True, True, True, False]
    # The same obstacle off the flange's cap, below the counter, takes nothing.
    below = Occupancy(cap - [0.0, 0.0, 0.5], resolution_m=0.02)
    assert ArmReach(reference_robot, small_map).query(bases, centres, normals, lift,
                                                      occupancy=below).reachable[0].all()


def _dilated_collides(points, resolution_m, skeletons, radii):
    """Check as it was (oracle): segments sampled in a grid dilated by the widest radius."""
    collides = np.zeros(len(skeletons), dtype=bool)
    radius = float(radii.max())
    steps = int(math.ceil(radius / resolution_m))
    offsets = np.array([(i, j, k) for i in range(-steps, steps + 1)
                        for j in range(-steps, steps + 1) for k in range(-steps, steps + 1)
                        if (np.linalg.norm((i, j, k)) - math.sqrt(3)) * resolution_m <= radius])
    cells = np.unique(np.floor(points / resolution_m).astype(np.int64), axis=0)
    occupied = {tuple(c) for c in (cells[:, None] + offsets[None]).reshape(-1, 3)}
    for k in np.flatnonzero(radii > 0):
        start, end = skeletons[:, k], skeletons[:, k + 1]
        length = float(np.max(np.linalg.norm(end - start, axis=-1)))
        count = max(2, int(math.ceil(length / resolution_m)) + 1)
        samples = start[:, None] + np.linspace(0, 1, count)[None, :, None] * (end - start)[:, None]
        index = np.floor(samples / resolution_m).astype(np.int64)
        collides |= np.array([any(tuple(c) in occupied for c in row) for row in index])
    return collides


def test_occupancy_distance_field_agrees_with_the_dilated_grid():
    rng = np.random.default_rng(11)
    points = rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 0.4], (300, 3))
    radii = np.array([0.06, 0.05, 0.0, 0.04])
    starts = rng.uniform([-0.6, -0.6, -0.3], [0.6, 0.6, 0.7], (400, 1, 3))
    skeletons = starts + np.cumsum(rng.normal(scale=0.12, size=(400, 5, 3)), axis=1)
    occupancy = Occupancy(points, resolution_m=0.02)
    got = occupancy.collides(skeletons, radii)
    assert 50 < got.sum() < 350
    # The same answer within a voxel: never a hit the dilated grid would not give a voxel
    # farther out, never a miss it would give a voxel nearer in; and all but a few alike.
    assert not np.any(got & ~_dilated_collides(points, 0.02, skeletons, radii + 0.02))
    assert not np.any(~got & _dilated_collides(points, 0.02, skeletons, radii - 0.02))
    assert np.mean(got == _dilated_collides(points, 0.02, skeletons, radii)) > 0.98
    # Far from the voxels nothing collides, and no radius checks nothing.
    assert not occupancy.collides(skeletons + [5.0, 0.0, 0.0], radii).any()
    assert not occupancy.collides(skeletons, np.zeros(4)).any()


def _random_skeletons(seed, count):
    """Skeletons of 4 segments wandering in and out of a 0.6 x 0.6 x 0.4 m box of points."""
    rng = np.random.default_rng(seed)
    points = rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 0.4], (60, 3))
    starts = rng.uniform([-0.6, -0.6, -0.3], [0.6, 0.6, 0.7], (count, 1, 3))
    steps = rng.normal(scale=0.15, size=(count, 5, 3))
    return points, (starts + np.cumsum(steps, axis=1)).astype(np.float32)


def test_occupancy_looks_up_what_sampling_every_point_would():
    """Oracle: every sample of the documented rule, distances from a k-d tree of voxels."""
    radii = np.array([0.06, 0.05, 0.0, 0.04])
    for seed in range(10):
        points, skeletons = _random_skeletons(seed, 2000)
        occupancy = Occupancy(points, resolution_m=0.02)
        got = occupancy.collides(skeletons, radii)
        cells = np.unique(np.floor(points / 0.02).astype(np.int64), axis=0)
        tree = cKDTree(cells + 0.5)
        bound = 0.06 / 0.02 + math.sqrt(3.0)
        pad = int(math.ceil(bound)) + 1
        low, high = cells.min(axis=0) - pad, cells.max(axis=0) + pad
        expected = np.zeros(len(skeletons), dtype=bool)
        voxels = (skeletons.astype(float) - low * 0.02) / 0.02
        for k in np.flatnonzero(radii > 0):
            for p in np.flatnonzero(~expected):
                start, end = voxels[p, k], voxels[p, k + 1]
                # Each segment's own samples: ceil(length) + 1 of them (2 at least),
                # evenly spaced.
                last = max(1, math.ceil(float(np.linalg.norm(end - start))))
                samples = start + np.linspace(0, 1, last + 1)[:, None] * (end - start)
                index = np.clip(samples, 0.0, high - low).astype(np.int64)
                distance, _ = tree.query(index + low + 0.5)
                expected[p] = bool(np.any(distance <= bound))
        assert 200 < expected.sum() < 1800
        assert np.array_equal(got, expected)


def test_occupancy_against_the_exact_capsule_check_of_coal():
    """
    Oracle: coal's distance of each segment to each occupied voxel (a box).

    The check refuses every skeleton with a segment closer than the widest radius less
    half a voxel (its samples are a voxel apart at most) to an occupied voxel, and none
    whose segments all stay farther than the radius plus 1.5 voxel diagonals.
    """
    radii = np.array([0.06, 0.05, 0.0, 0.04])
    points, skeletons = _random_skeletons(40, 300)
    resolution = 0.02
    got = Occupancy(points, resolution_m=resolution).collides(skeletons, radii)
    cells = np.unique(np.floor(points / resolution).astype(np.int64), axis=0)
    box = coal.Box(resolution, resolution, resolution)
    placed = []
    for cell in cells:
        pose = coal.Transform3s()
        pose.setTranslation((cell + 0.5) * resolution)
        placed.append(pose)
    thin = 1e-4
    nearest = np.full(len(skeletons), np.inf)
    for p, skeleton in enumerate(skeletons.astype(float)):
        for k in np.flatnonzero(radii > 0):
            a, b = skeleton[k], skeleton[k + 1]
            length = float(np.linalg.norm(b - a))
            pose = coal.Transform3s()
            pose.setTranslation(0.5 * (a + b))
            pose.setRotation(pin.Quaternion.FromTwoVectors(
                np.array([0.0, 0.0, 1.0]), (b - a) / length).matrix())
            segment = coal.Capsule(thin, length)
            for voxel in placed:
                distance = coal.distance(segment, pose, box, voxel, coal.DistanceRequest(),
                                         coal.DistanceResult()) + thin
                nearest[p] = min(nearest[p], distance)
    radius = float(radii.max())
    assert not np.any(~got & (nearest < radius - 0.5 * resolution - 1e-6))
    assert not np.any(got & (nearest > radius + 1.5 * math.sqrt(3.0) * resolution + 1e-6))
    assert 50 < got.sum() < 250


def test_occupancy_refuses_a_voxel_grid_beyond_its_bound():
    with pytest.raises(InputError, match='occupancy voxels span'):
        Occupancy(np.array([[0.0, 0.0, 0.0], [30.0, 30.0, 2.0]]), resolution_m=0.02)


def held_at(reachability_map, held_rad: float):
    """Return the map with joint 1's held value changed (its skeletons are FK at it)."""
    metadata = dict(reachability_map.metadata)
    joint1 = metadata['arm_joints'][0]
    metadata['held_joints'] = dict(metadata['held_joints'], **{joint1: held_rad})
    return ReachabilityMap(dict(reachability_map.arrays), metadata)


@pytest.mark.parametrize('held_rad', [0.0, 0.4])
def test_query_skeletons_are_the_chain_of_each_pair(reference_robot, small_map, held_rad):
    # Joint 1 held at 0.4 rad: the cached skeletons are turned by q1 minus it, not plus.
    small_map = held_at(small_map, held_rad)
    assert small_map.first_joint_held_rad == held_rad
    rng = np.random.default_rng(5)
    config = rng.integers(0, small_map.metadata['stored_configurations'], 50)
    q1 = rng.uniform(-math.pi, math.pi, 50)
    world_T_mount = np.tile(np.eye(4), (50, 1, 1))
    yaw = rng.uniform(-math.pi, math.pi, 50)
    world_T_mount[:, 0, 0], world_T_mount[:, 0, 1] = np.cos(yaw), -np.sin(yaw)
    world_T_mount[:, 1, 0], world_T_mount[:, 1, 1] = np.sin(yaw), np.cos(yaw)
    world_T_mount[:, :3, 3] = rng.uniform(-2.0, 2.0, (50, 3))
    skeleton = forward_kinematics(arm_chain(reference_robot),
                                  small_map.joint_configurations(config, q1)).skeleton
    expected = np.einsum('pij,psj->psi', world_T_mount[:, :3, :3], skeleton) + \
        world_T_mount[:, None, :3, 3]
    got = ArmReach(reference_robot, small_map).world_skeletons(config, q1, world_T_mount)
    assert np.allclose(got, expected, atol=1e-5)
    # The query's form: a pose per base and each pair's base.
    base_index = rng.integers(0, 50, 80)
    config, q1 = config[base_index % 50], rng.uniform(-math.pi, math.pi, 80)
    reach = ArmReach(reference_robot, small_map)
    per_base = reach.world_skeletons(config, q1, world_T_mount, base_index)
    per_pair = reach.world_skeletons(config, q1, world_T_mount[base_index])
    assert per_base.shape == (80, 7, 3) and np.array_equal(per_base, per_pair)


@pytest.mark.parametrize('held_rad', [0.0, -0.7])
def test_skeletons_turn_about_a_first_joint_off_the_mount_origin(reference_robot, small_map,
                                                                 held_rad):
    # The reference arm's joint 1 sits at the mount's origin, where the turn's offset
    # term vanishes: here it is moved and tilted, and each pair's own chain is the oracle.
    small_map = held_at(small_map, held_rad)
    rng = np.random.default_rng(8)
    reach = ArmReach(reference_robot, small_map)
    moved = reach.chain.placements.copy()
    tilt = pin.rpy.rpyToMatrix(0.2, -0.1, 0.3)
    moved[0] = moved[0] @ np.block([[tilt, np.array([[0.05], [-0.03], [0.1]])],
                                    [np.zeros((1, 3)), np.ones((1, 1))]])
    reach.chain = replace(reach.chain, placements=moved)
    config = rng.integers(0, small_map.metadata['stored_configurations'], 40)
    q1 = rng.uniform(-math.pi, math.pi, 40)
    world_T_mount = world_T_base(rng.uniform(-1.0, 1.0, (40, 3)))
    world_T_mount[:, 2, 3] = 0.4
    skeleton = forward_kinematics(reach.chain,
                                  small_map.joint_configurations(config, q1)).skeleton
    expected = np.einsum('pij,psj->psi', world_T_mount[:, :3, :3], skeleton) + \
        world_T_mount[:, None, :3, 3]
    assert np.allclose(reach.world_skeletons(config, q1, world_T_mount), expected, atol=1e-9)
