"""
The map file's format: its content hash, every integrity check, writing, options, paths.

The tampered maps are a built map with one thing changed and its hash made anew (as a map
built elsewhere, or altered by someone who knows the format, would be); each check's
message is compared whole, as written by hand here.
"""

import hashlib
import json
import os
from types import SimpleNamespace

from bpo_ros.core import reachability_format
from bpo_ros.core.errors import ConfigurationError, ReachabilityMapError
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.reachability_format import content_hash, default_map_path, direction_bin
from bpo_ros.core.reachability_format import direction_bin_geometry, integrity_problem
from bpo_ros.core.reachability_format import load_map_options, MapOptions, read_map_file
from bpo_ros.core.reachability_format import write_map_file
import numpy as np
import pytest


@pytest.fixture(scope='module')
def built(reference_robot):
    """Arrays and metadata of a small map (a second of building)."""
    built = ReachabilityMap.build(reference_robot, MapOptions(
        samples_per_joint=6, configurations_per_bin=4, resolution_m=0.1))
    return {name: np.array(array) for name, array in built.arrays.items()}, built.metadata


def _rehashed(arrays, metadata):
    return arrays, dict(metadata, content_hash=content_hash(arrays, metadata))


def test_the_content_hash_is_of_every_array_byte_and_the_metadata(built):
    arrays, metadata = built
    # An oracle of its own: hashlib over the documented byte sequence.
    digest = hashlib.sha256()
    for name in sorted(arrays):
        digest.update(name.encode() + np.ascontiguousarray(arrays[name]).tobytes())
    digest.update(json.dumps({k: v for k, v in metadata.items() if k not in (
        'content_hash', 'built_at', 'build_seconds')}, sort_keys=True).encode())
    assert content_hash(arrays, metadata) == digest.hexdigest() == metadata['content_hash']
    assert content_hash(dict(reversed(arrays.items())), metadata) == metadata['content_hash']
    for name, array in arrays.items():
        changed = array.copy()
        changed.view(np.uint8).reshape(-1)[-1] ^= 1
        assert content_hash(dict(arrays, **{name: changed}), metadata) != \
            metadata['content_hash'], name
    for key in ('radial_cells', 'height_cells', 'lowest_height_cell', 'keys'):
        assert content_hash(arrays, dict(metadata, **{key: metadata[key] + 1})) != \
            metadata['content_hash'], key
    # When and how long the build ran, and the hash itself, are not hashed.
    assert content_hash(arrays, dict(metadata, built_at='then', build_seconds=1.0,
                                     content_hash='x')) == metadata['content_hash']


def test_an_untouched_map_has_no_problem_and_reads_back(tmp_path, built):
    arrays, metadata = built
    assert integrity_problem(arrays, metadata) is None
    path = write_map_file(tmp_path / 'a' / 'b' / 'map.npz', arrays, metadata)  # folders made
    read_arrays, read_metadata = read_map_file(path)
    assert read_metadata == metadata and sorted(read_arrays) == sorted(arrays)
    # The last key of the table and the last stored configuration are within bounds.
    keys = arrays['keys'].copy()
    keys[-1] = metadata['radial_cells'] * metadata['height_cells'] * 6 * 12 ** 2 - 1
    candidates = arrays['candidates'].copy()
    candidates[0, 0] = metadata['stored_configurations'] - 1
    manipulability = arrays['config_manipulability'].copy()
    manipulability[0] = 0.0
    assert integrity_problem(*_rehashed(dict(arrays, keys=keys, candidates=candidates,
                                             config_manipulability=manipulability),
                                        metadata)) is None
    keys[0] = 0                                               # the table's first key
    assert integrity_problem(*_rehashed(dict(arrays, keys=keys), metadata)) is None
    # One radial or one height cell (the table still holding every key).
    cells = int(arrays['keys'].max()) // 864 + 1
    for radial_cells, height_cells in ((1, cells), (cells, 1)):
        assert integrity_problem(*_rehashed(arrays, dict(
            metadata, radial_cells=radial_cells, height_cells=height_cells))) is None
    # Joint grids of different sizes: each joint's indices are bounded by its own grid.
    grid = [values + [values[-1]] * 5 if j == 0 else values
            for j, values in enumerate(metadata['joint_grid'])]
    index = arrays['config_grid_index'].copy()
    index[0, 0] = len(grid[0]) - 1
    assert integrity_problem(*_rehashed(dict(arrays, config_grid_index=index),
                                        dict(metadata, joint_grid=grid))) is None


def _edit_array(name, edit):
    def damage(arrays, metadata):
        array = arrays[name].copy()
        return dict(arrays, **{name: edit(array, metadata)}), metadata
    return damage


def _set(index, value):
    def edit(array, metadata):
        array[index] = value
        return array
    return edit


def _edit_metadata(**changes):
    def damage(arrays, metadata):
        return arrays, dict(metadata, **{
            key: change(metadata) if callable(change) else change
            for key, change in changes.items()})
    return damage


def _option(**changes):
    return _edit_metadata(options=lambda m: dict(m['options'], **changes))


def _table(metadata):
    return metadata['radial_cells'] * metadata['height_cells'] * 864


#: name: (damage, expected message; formatted with the map's arrays and metadata).
TAMPERED = {
    'keys out of order': (
        _edit_array('keys', lambda a, m: a[::-1].copy()),
        'array keys is not increasing within [0, {table}) (from {keys_min} to {keys_max})'),
    'a key twice': (
        _edit_array('keys', lambda a, m: np.r_[a[:1], a[:-1]].astype(a.dtype)),
        'array keys is not increasing within [0, {table}) (from {keys_min} to {keys_max})'),
    'a first key below 0': (
        _edit_array('keys', _set(0, -1)),
        'array keys is not increasing within [0, {table}) (from -1 to {keys_max})'),
    'a last key past the table': (
        _edit_array('keys', lambda a, m: _set(-1, _table(m))(a, m)),
        'array keys is not increasing within [0, {table}) (from {keys_min} to {table})'),
    'keys of floats': (
        _edit_array('keys', lambda a, m: a.astype(float)),
        'array keys holds float64; expected integers'),
    'a candidate below -1': (
        _edit_array('candidates', _set((2, 1), -2)),
        'array candidates has indices from -2 to {cand_max}; expected -1 (none) or 0 .. '
        '{last}, and a first one in every row'),
    'a candidate past the stored ones': (
        _edit_array('candidates', lambda a, m: _set((2, 1), m['stored_configurations'])(a, m)),
        'array candidates has indices from -1 to {stored}; expected -1 (none) or 0 .. '
        '{last}, and a first one in every row'),
    'a bin without a first candidate': (
        _edit_array('candidates', _set((3, 0), -1)),
        'array candidates has indices from -1 to {cand_max}; expected -1 (none) or 0 .. '
        '{last}, and a first one in every row'),
    'a joint grid index past its grid': (
        _edit_array('config_grid_index', _set((2, 1), 6)),
        'array config_grid_index reaches {index_min} .. {index_max}; the joint grids hold '
        '{sizes} values (indices from 0)'),
    'NaN azimuths': (
        _edit_array('config_azimuth', _set(slice(0, 2), np.nan)),
        'array config_azimuth has 2 non-finite values'),
    'an infinite approach': (
        _edit_array('config_approach', _set((1, 2), np.inf)),
        'array config_approach has 1 non-finite values'),
    'NaN manipulability': (
        _edit_array('config_manipulability', _set(slice(0, 3), np.nan)),
        'array config_manipulability has 3 non-finite values'),
    'NaN lowest points': (
        _edit_array('config_lowest_m', _set(4, np.nan)),
        'array config_lowest_m has 1 non-finite values'),
    'negative manipulability': (
        _edit_array('config_manipulability', _set(5, -0.25)),
        'array config_manipulability has negative values'),
    'no bins per face': (
        _option(direction_bins_per_face=0),
        'its metadata options: reachability map option direction_bins_per_face = 0; '
        'expected a whole number in [1, 64]'),
    'an unknown option': (
        _option(speed=1.0),
        "its metadata options: unknown reachability map option(s) ['speed']; known: "
        "['approach_cone_deg', 'collision_margin_m', 'configurations_per_bin', "
        "'direction_bins_per_face', 'resolution_m', 'samples_per_joint']"),
    'an option not a number': (
        _option(resolution_m='fine'),
        "its metadata options.resolution_m is 'fine'; expected a number"),
    'no radial cells': (
        _edit_metadata(radial_cells=0),
        'its metadata has radial_cells 0 and height_cells {height_cells}; expected 1 or more '
        'of each'),
    'no height cells': (
        _edit_metadata(height_cells=0),
        'its metadata has radial_cells {radial_cells} and height_cells 0; expected 1 or more '
        'of each'),
    'a key table past the bound': (
        _edit_metadata(radial_cells=2 ** 20),
        'its key table would hold {huge} entries (1048576 radial x {height_cells} height '
        'cells x 864 approach bins); at most 268435456'),
    'a flag for a count': (
        _edit_metadata(radial_cells=True),
        "its metadata key 'radial_cells' is True; expected a int"),
    'no arm joints': (
        _edit_metadata(arm_joints=[]),
        'its metadata held_joints {held} lacks the first arm joint (arm joints [])'),
    'joint limits of words': (
        _edit_metadata(joint_limits=lambda m: [['low', 'high']] * len(m['arm_joints'])),
        'its metadata joint_limits {words!r}; expected a finite [low, high] for each of the '
        '{joints} arm joints'),
    'ragged joint limits': (
        _edit_metadata(joint_limits=[[0.0], [1.0, 2.0]]),
        'its metadata joint_limits [[0.0], [1.0, 2.0]]; expected a finite [low, high] for '
        'each of the {joints} arm joints'),
    'joint limits of one joint, finite': (
        _edit_metadata(joint_limits=[[-3.0, 3.0]]),
        'its metadata joint_limits [[-3.0, 3.0]]; expected a finite [low, high] for each of '
        'the {joints} arm joints'),
    'a held joint not of the arm': (
        _edit_metadata(held_joints=lambda m: dict(m['held_joints'], gripper=0.0)),
        'its joints disagree: arm {arm}, sampled {sampled}, held {held_gripper}, '
        '{grids} joint grids'),
    'a joint grid fewer': (
        _edit_metadata(joint_grid=lambda m: m['joint_grid'][:-1]),
        'its joints disagree: arm {arm}, sampled {sampled}, held {held}, {fewer} joint grids'),
    'an empty joint grid': (
        _edit_metadata(joint_grid=lambda m: [[]] + m['joint_grid'][1:]),
        'a joint grid is empty or not finite'),
    'a word in a joint grid': (
        _edit_metadata(joint_grid=lambda m: [['0.1'] + m['joint_grid'][0][1:]] +
                       m['joint_grid'][1:]),
        'a joint grid is empty or not finite'),
    'an infinite joint grid value': (
        _edit_metadata(joint_grid=lambda m: [[float('inf')] + m['joint_grid'][0][1:]] +
                       m['joint_grid'][1:]),
        'a joint grid is empty or not finite'),
}


@pytest.mark.parametrize('name', list(TAMPERED))
def test_each_tampered_map_is_refused_with_what_is_wrong(built, name):
    arrays, metadata = built
    damage, message = TAMPERED[name]
    damaged_arrays, damaged_metadata = _rehashed(*damage(dict(arrays), dict(metadata)))
    keys, candidates = damaged_arrays['keys'], damaged_arrays['candidates']
    held = sorted(metadata['held_joints'])
    expected = message.format(
        table=_table(metadata), keys_min=keys.min(), keys_max=keys.max(),
        cand_max=candidates.max(), last=metadata['stored_configurations'] - 1,
        stored=metadata['stored_configurations'], radial_cells=metadata['radial_cells'],
        height_cells=metadata['height_cells'], huge=2 ** 20 * metadata['height_cells'] * 864,
        held=held, held_gripper=sorted(held + ['gripper']), arm=metadata['arm_joints'],
        sampled=metadata['sampled_joints'], grids=len(metadata['joint_grid']),
        fewer=len(metadata['joint_grid']) - 1, joints=len(metadata['arm_joints']),
        words=[['low', 'high']] * len(metadata['arm_joints']),
        index_min=damaged_arrays['config_grid_index'].min(axis=0).tolist(),
        index_max=damaged_arrays['config_grid_index'].max(axis=0).tolist(),
        sizes=[len(values) for values in metadata['joint_grid']])
    assert integrity_problem(damaged_arrays, damaged_metadata) == expected


def test_an_edit_without_a_new_hash_is_named_by_both_hashes(built):
    arrays, metadata = built
    edited = dict(metadata, lowest_height_cell=metadata['lowest_height_cell'] - 1)
    assert integrity_problem(arrays, edited) == (
        f'its arrays and metadata hash to {content_hash(arrays, edited)}, but its metadata '
        f'records content_hash {metadata["content_hash"]}')
    assert integrity_problem(arrays, [metadata]) == 'its metadata is a list, not a mapping'


def test_reading_names_what_the_file_holds(tmp_path, built):
    arrays, metadata = built
    rebuild = 'rebuild it with: build_reachability_map --output {}'
    path = write_map_file(tmp_path / 'extra.npz', dict(arrays, extra=np.zeros(2)), metadata)
    with pytest.raises(ReachabilityMapError) as raised:
        read_map_file(path)
    assert str(raised.value) == (
        f'reachability map {path} holds arrays {sorted([*arrays, "extra"])}; expected '
        f'{sorted(arrays)}; ' + rebuild.format(path))
    path = write_map_file(tmp_path / 'robot.npz', arrays, metadata)
    with pytest.raises(ReachabilityMapError) as raised:
        read_map_file(path, 'f' * 64, 'elsewhere/robot.yaml')
    assert str(raised.value).startswith(
        f"reachability map {path} was built for robot {metadata['robot_name']!r} with "
        f"description hash {metadata['robot_hash']}, not for elsewhere/robot.yaml (hash "
        f"{'f' * 64}); rebuild it with: build_reachability_map --robot elsewhere/robot.yaml")
    path = tmp_path / 'list.npz'
    np.savez(path, metadata=np.frombuffer(json.dumps([1]).encode(), dtype=np.uint8))
    with pytest.raises(ReachabilityMapError) as raised:
        read_map_file(path)
    assert str(raised.value) == (f'reachability map {path} has metadata that is a list, not '
                                 'a mapping; ' + rebuild.format(path))


def test_a_map_is_written_beside_its_file_and_nothing_is_left_when_writing_fails(
        tmp_path, built, monkeypatch):
    arrays, metadata = built
    renamed = []
    replace = os.replace
    monkeypatch.setattr(reachability_format.os, 'replace',
                        lambda source, target: renamed.append((source, target)) or
                        replace(source, target))
    path = write_map_file(tmp_path / 'map.npz', arrays, metadata)
    (source, target), = renamed
    assert target == path and os.path.dirname(source) == str(tmp_path)   # one filesystem
    assert os.path.basename(source).startswith('map.npz') and source.endswith('.partial')
    before = path.read_bytes()

    def failing(stream, **named):
        stream.write(b'half a map')
        raise OSError('disk full')
    monkeypatch.setattr(reachability_format.np, 'savez', failing)
    with pytest.raises(OSError, match='disk full'):
        write_map_file(path, arrays, metadata)
    assert list(tmp_path.iterdir()) == [path] and path.read_bytes() == before


@pytest.mark.parametrize('name, low, high, whole', [
    ('resolution_m', 0.001, 1.0, False), ('samples_per_joint', 2, 200, True),
    ('approach_cone_deg', 0.5, 90.0, False), ('direction_bins_per_face', 1, 64, True),
    ('configurations_per_bin', 1, 32, True), ('collision_margin_m', 0.0, 0.2, False)])
def test_map_options_take_their_range_and_nothing_beyond(name, low, high, whole):
    kind = 'a whole number' if whole else 'a number'
    for value in (low, high):
        assert getattr(MapOptions(**{name: value}), name) == value
    step = 1 if whole else 1e-6
    for value in [low - step, high + step] + ([low + 0.5] if whole else []):
        with pytest.raises(ConfigurationError) as raised:
            MapOptions(**{name: value})
        assert str(raised.value) == (f'reachability map option {name} = {value!r}; expected '
                                     f'{kind} in [{low}, {high}]')
    with pytest.raises(ConfigurationError) as raised:
        MapOptions.from_mapping({'speed': 1})
    assert str(raised.value).startswith("options: unknown reachability map option(s) ['speed']")


def test_map_option_files_are_named_in_their_errors(tmp_path):
    missing = tmp_path / 'missing.yaml'
    with pytest.raises(ConfigurationError) as raised:
        load_map_options(missing)
    assert str(raised.value).startswith(f'cannot read reachability map options {missing}: ')
    for text in ('[1, 2]', 'other: {}', 'reachability_map: 3'):
        path = tmp_path / 'options.yaml'
        path.write_text(text)
        with pytest.raises(ConfigurationError) as raised:
            load_map_options(path)
        assert str(raised.value) == f'{path}: expected a mapping under key reachability_map'
    path.write_text('reachability_map: {resolution_m: 0.05, speed: 1}')
    with pytest.raises(ConfigurationError) as raised:
        load_map_options(path)
    assert str(raised.value).startswith(f"{path}: unknown reachability map option(s) ['speed']")
    path.write_text('reachability_map: {resolution_m: 0.05}')
    assert load_map_options(path) == MapOptions(resolution_m=0.05)


def test_the_default_map_path_is_stable(monkeypatch, tmp_path):
    # The cache file's name is a contract: another name makes every user rebuild the map.
    monkeypatch.setenv('BPO_ROS_CACHE', str(tmp_path))
    robot = SimpleNamespace(name='arm', description_hash='0' * 64)
    assert default_map_path(robot, MapOptions()) == \
        tmp_path / 'maps' / 'arm-a69236d2fc8ea1f9.npz'
    assert default_map_path(robot, MapOptions(resolution_m=0.03)).name != \
        'arm-a69236d2fc8ea1f9.npz'


def test_direction_bins_keep_the_input_shape_and_take_integers():
    directions = np.random.default_rng(4).normal(size=(2, 5, 3))
    bins = direction_bin(directions, 3)
    assert bins.shape == (2, 5)
    assert np.array_equal(bins.ravel(), direction_bin(directions.reshape(-1, 3), 3))
    assert direction_bin([[0, 0, 5], [0, -2, 0]], 2).tolist() == \
        direction_bin([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0]], 2).tolist()


@pytest.mark.parametrize('per_face', [1, 3])
def test_a_bins_radius_is_the_angle_to_its_farthest_corner(per_face):
    # Each face's square [-1, 1]^2 cut into per_face^2 bins; the corners of each, nudged
    # inside, are directions of that bin at the radius from its centre.
    centres, radii = direction_bin_geometry(per_face)
    edges = np.linspace(-1.0, 1.0, per_face + 1)
    nudge = 1e-9
    for face in range(6):
        axis, sign = face // 2, (-1.0 if face % 2 else 1.0)
        for iu in range(per_face):
            for iv in range(per_face):
                corners = []
                for u in (edges[iu] + nudge, edges[iu + 1] - nudge):
                    for v in (edges[iv] + nudge, edges[iv + 1] - nudge):
                        corner = np.zeros(3)
                        corner[axis], corner[(axis + 1) % 3], corner[(axis + 2) % 3] = \
                            sign, u, v
                        corners.append(corner / np.linalg.norm(corner))
                bins = direction_bin(np.array(corners), per_face)
                assert len(set(bins.tolist())) == 1
                angles = np.arccos(np.clip(np.array(corners) @ centres[bins[0]], -1, 1))
                assert abs(angles.max() - radii[bins[0]]) < 1e-6
