"""A damaged or altered reachability map stops planner_node at start, with the reason."""

import hashlib
import json

import numpy as np
import pytest

from .conftest import Codes, PlannerClient, start_planner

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


@pytest.fixture(scope='module')
def map_files(tmp_path_factory, coarse_map):
    folder = tmp_path_factory.mktemp('maps')
    good = coarse_map.save(folder / 'good.npz')
    arrays, metadata = dict(coarse_map.arrays), dict(coarse_map.metadata)
    files = {}
    for name, (damage, _) in CASES.items():
        damaged, meta, rehash = damage(arrays, metadata)
        files[name] = write_map(folder / f'{len(files)}.npz', damaged, meta, rehash)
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
        expected = ['is damaged or was altered', 'build_reachability_map'] + CASES[name][1]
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
