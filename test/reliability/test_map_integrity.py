"""
A reachability map that is not an intact map of the robot stops planner_node at start.

Tampered arrays with valid zip checksums, a truncated or corrupt file, another robot's map,
another format version, a directory, a missing file: each ends the node with exit code 1
and a reason that names the file and what is wrong with it.
"""

import hashlib
import json

from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.reachability_format import MapOptions
from bpo_ros.core.robot import load_robot
import numpy as np
import pytest

from .conftest import Codes, PlannerClient, start_planner
from ..conftest import DATA

pytestmark = pytest.mark.ros


def write_map(path, arrays, metadata, rehash=True):
    """Write a map file as ReachabilityMap.save does; rehash: a tamperer's valid hash."""
    if rehash:
        digest = hashlib.sha256()
        for name in sorted(arrays):
            digest.update(name.encode())
            digest.update(np.ascontiguousarray(arrays[name]).tobytes())
        described = {key: value for key, value in metadata.items()
                     if key not in ('content_hash', 'built_at', 'build_seconds')}
        digest.update(json.dumps(described, sort_keys=True).encode())
        metadata = dict(metadata, content_hash=digest.hexdigest())
    np.savez(path, metadata=np.frombuffer(json.dumps(metadata).encode(), dtype=np.uint8),
             **arrays)
    return path


def shuffled(arrays, metadata):
    candidates = arrays['candidates'].copy()
    np.random.default_rng(0).shuffle(candidates)
    return dict(arrays, candidates=candidates), metadata, False


def nan_manipulability(arrays, metadata):
    values = arrays['config_manipulability'].copy()
    values[7] = np.nan
    return dict(arrays, config_manipulability=values), metadata, True


def index_out_of_range(arrays, metadata):
    candidates = arrays['candidates'].copy()
    candidates[3, 0] = metadata['stored_configurations'] + 5
    return dict(arrays, candidates=candidates), metadata, True


def grid_index_out_of_range(arrays, metadata):
    index = arrays['config_grid_index'].copy()
    index[0, 0] = len(metadata['joint_grid'][0])
    return dict(arrays, config_grid_index=index), metadata, True


def missing_key(arrays, metadata):
    return arrays, {k: v for k, v in metadata.items() if k != 'radial_cells'}, False


def fewer_configurations(arrays, metadata):
    return dict(arrays, config_azimuth=arrays['config_azimuth'][:-1]), metadata, True


def edited_metadata(arrays, metadata):
    return arrays, dict(metadata, radial_cells=metadata['radial_cells'] + 1), False


def huge_key_table(arrays, metadata):
    # Loading would allocate the key table from these counts (x 864 approach bins).
    return arrays, dict(metadata, radial_cells=10 ** 6, height_cells=10 ** 6), True


CASES = {
    'shuffled candidates, checksums of the zip intact': (
        shuffled, ['arrays and metadata hash to', 'but its metadata records content_hash']),
    'NaN manipulability with a recomputed hash': (
        nan_manipulability, ['array config_manipulability has 1 non-finite values']),
    'out-of-range configuration index': (
        index_out_of_range, ['array candidates has indices from -1 to', 'expected -1 (none)']),
    'out-of-range joint grid index': (
        grid_index_out_of_range, ['array config_grid_index reaches', 'the joint grids hold']),
    'a metadata key missing': (missing_key, ["its metadata has no key 'radial_cells'"]),
    'metadata edited, its hash not': (
        edited_metadata, ['arrays and metadata hash to', 'but its metadata records']),
    'a key table of 8.6e14 entries, hashed anew': (
        huge_key_table, ['its key table would hold 864000000000000 entries', 'at most 268435456']),
    'arrays shorter than the metadata says': (
        fewer_configurations, ['array config_azimuth has shape', 'its metadata says']),
}


def truncated(folder, good):
    path = folder / 'truncated.npz'
    path.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    return path


def not_a_map(folder, good):
    path = folder / 'corrupt.npz'
    path.write_bytes(b'not a reachability map\n' * 200)
    return path


def another_robots(folder, good):
    # A real map of another robot (a planar arm), intact: only its robot is wrong.
    planar = load_robot(DATA / 'planar_robot.yaml')
    return ReachabilityMap.build(planar, MapOptions(samples_per_joint=18, resolution_m=0.05)) \
        .save(folder / 'planar_robot.npz')


def another_format_version(folder, good):
    with np.load(good) as archive:
        arrays = {name: archive[name] for name in archive.files if name != 'metadata'}
        metadata = json.loads(archive['metadata'].tobytes().decode())
    return write_map(folder / 'version_999.npz', arrays, dict(metadata, format_version=999))


def a_directory(folder, good):
    path = folder / 'a_directory.npz'
    path.mkdir()
    (path / 'map.npz').write_bytes(good.read_bytes())
    return path


def missing(folder, good):
    return folder / 'no_such_map.npz'


#: Files that are not an intact map of this robot, each with what the reason must say.
FILE_CASES = {
    'truncated to half': (truncated, ['truncated.npz is truncated or corrupt']),
    'not a zip file': (not_a_map, ['corrupt.npz is truncated or corrupt']),
    "another robot's map": (another_robots, [
        "was built for robot 'planar_test_robot'", 'not for', 'build_reachability_map --robot']),
    'another format version': (another_format_version, [
        'has format version 999; this bpo_ros reads version']),
    'a directory': (a_directory, ['a_directory.npz is a directory, not a map file']),
    'missing': (missing, ['no_such_map.npz does not exist']),
}


@pytest.fixture(scope='module')
def map_files(tmp_path_factory, coarse_map):
    folder = tmp_path_factory.mktemp('maps')
    good = coarse_map.save(folder / 'good.npz')
    arrays, metadata = dict(coarse_map.arrays), dict(coarse_map.metadata)
    files = {}
    for name, (damage, _) in CASES.items():
        damaged, meta, rehash = damage(arrays, metadata)
        files[name] = write_map(folder / f'{len(files)}.npz', damaged, meta, rehash)
    for name, (make, _) in FILE_CASES.items():
        files[name] = make(folder, good)
    return good, files


def test_damaged_maps_stop_the_node_with_the_reason(tmp_path, map_files):
    _, files = map_files
    nodes = {}
    for index, (name, path) in enumerate(files.items()):
        folder = tmp_path / str(index)
        folder.mkdir()
        nodes[name] = start_planner(folder, extra=f"    reachability_map: '{path}'\n")
    failures = []
    for name, node in nodes.items():
        try:
            node.process.wait(timeout=90)
        finally:
            code = node.stop()
        output = node.output()
        expected = ['build_reachability_map'] + (
            ['is damaged or was altered'] + CASES[name][1] if name in CASES
            else FILE_CASES[name][1])
        missing = [f for f in expected if f not in output]
        if code != 1 or missing or 'Traceback' in output:
            failures.append(f'{name}: exit code {code}, missing {missing}:\n{output[-1500:]}')
    assert not failures, '\n'.join(failures)


def test_the_untouched_map_loads_and_plans(tmp_path, map_files):
    good, _ = map_files
    node = start_planner(tmp_path, extra=f"    reachability_map: '{good}'\n")
    client = PlannerClient('intact_map_client', node)
    try:
        answer = client.good()
        assert answer.error_code == Codes.NONE
    finally:
        client.close()
        assert node.stop() == 0, node.output()
