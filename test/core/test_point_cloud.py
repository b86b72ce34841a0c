"""
The cloud's checks, thinning and fixture cluster, against plain-Python oracles.

- The largest cluster: cells joined by a breadth-first walk over their 26 neighbours.
- Voxel means: points grouped by their voxel in a dictionary.
- The checks: rows and bounds looked at one by one.
"""

from collections import deque
import itertools
import math

from bpo_ros.core import point_cloud
from bpo_ros.core.errors import CloudError
from bpo_ros.core.point_cloud import check_cloud, check_fixture_extent, in_box, largest_cluster
from bpo_ros.core.point_cloud import load_cloud, MAX_COORDINATE_M, MAX_FIXTURE_EXTENT_M
from bpo_ros.core.point_cloud import voxel_means
import numpy as np
import open3d as o3d
import pytest

from .conftest import by_rows, cancel_looks


def clusters_by_walk(points, cell_m):
    """Label each point with its part: cells touching in any of 26 directions are one."""
    cell_of = [tuple(int(c) for c in np.floor(p / cell_m)) for p in points]
    cells = set(cell_of)
    label, parts = {}, 0
    for start in cell_of:                       # parts numbered in order of first point
        if start in label:
            continue
        label[start] = parts
        queue = deque([start])
        while queue:
            cell = queue.popleft()
            for offset in itertools.product((-1, 0, 1), repeat=3):
                neighbour = tuple(c + o for c, o in zip(cell, offset))
                if neighbour in cells and neighbour not in label:
                    label[neighbour] = parts
                    queue.append(neighbour)
        parts += 1
    return np.array([label[cell] for cell in cell_of])


def largest_by_walk(points, cell_m):
    labels = clusters_by_walk(points, cell_m)
    sizes = np.bincount(labels)
    return labels == int(np.argmax(sizes))      # ties: the lowest label, the first point's


def blob(rng, centre, count, spread=0.1):
    return rng.normal(centre, spread, (count, 3))


@pytest.mark.parametrize('seed', range(5))
def test_the_largest_cluster_is_the_walked_one(seed):
    rng = np.random.default_rng(seed)
    parts = [blob(rng, rng.uniform(-3, 3, 3), int(rng.integers(5, 200)),
                  rng.uniform(0.02, 0.3)) for _ in range(int(rng.integers(2, 7)))]
    points = rng.permutation(np.vstack(parts))
    expected = largest_by_walk(points, point_cloud.CLUSTER_CELL_M)
    marked = largest_cluster(points)
    assert marked.dtype == bool and marked.tolist() == expected.tolist()
    assert 0 < expected.sum() < len(points) or len(set(clusters_by_walk(
        points, point_cloud.CLUSTER_CELL_M))) == 1


def test_cluster_cells_touch_through_edges_and_corners():
    cell = 0.2
    # Cells (0, 0, 0) and (1, 1, 1) touch at a corner; (3, 0, 0) is two cells off.
    points = np.array([[0.1, 0.1, 0.1], [0.3, 0.3, 0.3], [0.31, 0.3, 0.3], [0.7, 0.1, 0.1],
                       [0.71, 0.1, 0.1]])
    assert largest_cluster(points, cell).tolist() == [True, True, True, False, False]
    # Negative coordinates: cells below zero are floored, not truncated.
    assert largest_cluster(points - 5.0, cell).tolist() == [True, True, True, False, False]
    # A tie goes to the part holding the first point.
    tie = np.array([[3.1, 0.1, 0.1], [3.15, 0.1, 0.1], [0.1, 0.1, 0.1], [0.15, 0.1, 0.1]])
    assert largest_cluster(tie, cell).tolist() == [True, True, False, False]
    assert largest_cluster(tie[::-1], cell).tolist() == [True, True, False, False]
    assert largest_cluster(np.zeros((0, 3))).shape == (0,)
    assert largest_cluster(np.zeros((0, 3))).dtype == bool
    # Cells diagonal across an axis's lowest cell: (0, 1, 0) and (1, 0, 0).
    diagonal = np.array([[0.1, 0.3, 0.1], [0.3, 0.1, 0.1]])
    assert largest_cluster(diagonal, cell).tolist() == [True, True]
    assert largest_cluster(np.array([[1.0, 2.0, 3.0]])).tolist() == [True]


def means_by_dictionary(points, voxel_m):
    """Voxel means with the grid half a voxel below the cloud's lowest corner."""
    low = points.min(axis=0) - 0.5 * voxel_m
    groups = {}
    for p in points:
        groups.setdefault(tuple(np.floor((p - low) / voxel_m).astype(int)), []).append(p)
    return np.array([np.mean(group, axis=0) for group in groups.values()])


@pytest.mark.parametrize('voxel_m, block', [(0.05, 500_000), (0.013, 97), (0.2, 1)])
def test_voxel_means_are_the_dictionary_s(monkeypatch, voxel_m, block):
    monkeypatch.setattr(point_cloud, '_BLOCK_POINTS', block)
    # Below zero on every axis (the grid is sized from the box's extent, not its ends),
    # the lowest corner's point first.
    points = np.random.default_rng(4).uniform([-0.4, -1.4, -0.8], [0.3, -1.0, -0.7], (600, 3))
    points[:50] = points[0]
    points[0] = points.min(axis=0) - 0.02             # below the others by 0.1-1.5 voxels
    mine = voxel_means(points, voxel_m)
    expected = means_by_dictionary(points, voxel_m)
    assert mine.shape == expected.shape
    assert np.abs(by_rows(mine) - by_rows(expected)).max() < 1e-12


@pytest.mark.parametrize('extent', [(20_000.0, 20_000.0, 200.0), (20_000.0, 200.0, 20_000.0),
                                    (200.0, 20_000.0, 20_000.0)])
@pytest.mark.parametrize('block', [500_000, 64])
def test_voxel_means_of_a_box_too_wide_for_one_integer_a_voxel(monkeypatch, extent, block):
    # 1 mm voxels over 20 km x 20 km x 200 m: 8e19 voxels, more than an int64 key holds,
    # so voxels are rows of three indices (a crowded voxel repeated across blocks).
    monkeypatch.setattr(point_cloud, '_BLOCK_POINTS', block)
    rng = np.random.default_rng(5)
    points = rng.uniform(-0.5, 0.5, (300, 3)) * extent
    points[100:180] = points[3] + rng.uniform(0, 1e-4, (80, 3))
    mine = voxel_means(points, 0.001)
    expected = means_by_dictionary(points, 0.001)
    assert mine.shape == expected.shape and len(mine) in (220, 221)    # one voxel: 80 points
    assert np.abs(by_rows(mine) - by_rows(expected)).max() < 1e-9


@pytest.mark.parametrize('spans_log2, apart_log2',
                         [((24, 24, 24), 16), ((25, 16, 24), 24), ((25, 24, 16), 24)])
def test_voxels_whose_one_integer_keys_would_wrap_stay_apart(spans_log2, apart_log2):
    # Voxels of 2^-10 m, a box of 2^a x 2^b x 2^c of them (a corner point at each end):
    # more than 2^62, so rows of three. One integer a voxel, (i * 2^b + j) * 2^c + k, would
    # wrap modulo 2^64 and make voxels 2^(64 - b - c) apart in x one: they must stay two.
    voxel = 2.0 ** -10
    far = [(2 ** n - 1) * voxel for n in spans_log2]
    near = np.array([5.0, 7.0, 9.0]) * voxel
    points = np.array([[0.0, 0.0, 0.0], far, near, near + [2 ** apart_log2 * voxel, 0, 0]])
    assert 2 ** (64 - spans_log2[1] - spans_log2[2]) == 2 ** apart_log2 < 2 ** spans_log2[0]
    means = voxel_means(points, voxel)
    assert len(means) == 4 and np.array_equal(by_rows(means), by_rows(points))


def test_in_box_is_inclusive_and_the_same_in_blocks(monkeypatch):
    points = np.array([[0, 0, 0], [1, 1, 1], [1, 1, 1.0000001], [0.5, -1e-12, 0.5],
                       [0.2, 0.3, 0.4]], dtype=float)
    box = ((0, 0, 0), (1, 1, 1))
    assert in_box(points, box).tolist() == [True, True, False, False, True]
    assert in_box(points, box).dtype == bool
    monkeypatch.setattr(point_cloud, '_BLOCK_POINTS', 2)
    assert in_box(points, box).tolist() == [True, True, False, False, True]
    assert in_box(points[::-1], box).tolist() == [True, False, False, True, True]
    assert in_box(points[:0], box).shape == (0,)


@pytest.mark.parametrize('block', [500_000, 3])
def test_check_cloud_keeps_the_finite_rows_in_order(monkeypatch, block):
    monkeypatch.setattr(point_cloud, '_BLOCK_POINTS', block)
    points = np.array([[0, 0, 0], [np.nan, 1, 1], [1, 2, 3], [np.inf, 0, 0], [4, 5, 6],
                       [7, 8, -np.inf], [9, 9, 9]], dtype=float)
    assert check_cloud(points).tolist() == [[0, 0, 0], [1, 2, 3], [4, 5, 6], [9, 9, 9]]
    finite = np.arange(12.0).reshape(4, 3)
    assert check_cloud(finite) is finite                 # no copy when nothing is dropped


@pytest.mark.parametrize('block', [500_000, 2])
def test_check_cloud_bounds_the_finite_coordinates(monkeypatch, block):
    monkeypatch.setattr(point_cloud, '_BLOCK_POINTS', block)
    edge = np.array([[0, 0, 0], [1, 1, 1], [0, -MAX_COORDINATE_M, 0]], dtype=float)
    assert len(check_cloud(edge)) == 3
    # A huge value in a row that is dropped (another coordinate NaN) does not count.
    dropped = np.array([[0, 0, 0], [1e30, np.nan, 0], [1, 1, 1]], dtype=float)
    assert len(check_cloud(dropped)) == 2
    beyond = np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2], [3, 3, -1.5e4]], dtype=float)
    with pytest.raises(CloudError, match=r'^the cloud has coordinates up to 1\.5e\+04 m; '
                                         r'expected metres within \+-10000 m of the planning '
                                         r'frame \(float64 data labelled FLOAT32, or the wrong '
                                         r'byte order, give values like these\)$'):
        check_cloud(beyond)


def test_check_cloud_refuses_empty_and_non_finite_clouds():
    with pytest.raises(CloudError, match='^the cloud is empty$'):
        check_cloud(np.zeros((0, 3)))
    with pytest.raises(CloudError, match=r'the cloud has no finite point \(all 4 are NaN or '
                                         r'infinite\)'):
        check_cloud(np.array([[np.nan, 0, 0]] * 3 + [[0, np.inf, 0]]))


def test_fixture_extent_bound():
    check_fixture_extent(np.zeros((0, 3)))
    # Far from the origin: the extent is the box's, not its ends'.
    far = np.array([[100.0, -50.0, 7.0], [100.0 + MAX_FIXTURE_EXTENT_M, -49.0, 9.0]])
    check_fixture_extent(far)
    check_fixture_extent(np.array([[-5.0, 3.0, 1.0], [5.0, 4.0, 2.0], [0.0, 3.5, 12.0]]))
    with pytest.raises(CloudError, match=r'^the fixture \(the largest connected part of the '
                                         r'cloud\) spans 1\.0 x 20\.1 x 0\.5 m; expected at '
                                         r'most 20 m along each axis: cut it with '
                                         r'surface\.region_of_interest$'):
        check_fixture_extent(np.array([[30, 40, 5], [31, 60.1, 5.5]]))


def test_load_cloud_reads_each_format(tmp_path):
    points = np.random.default_rng(2).uniform(-1, 1, (50, 3))
    np.save(tmp_path / 'four.npy', np.column_stack([points, np.ones(50)]))
    assert np.array_equal(load_cloud(tmp_path / 'four.npy'), points)
    assert load_cloud(tmp_path / 'four.npy').dtype == np.float64
    with open(tmp_path / 'small.NPY', 'wb') as file:       # np.save would add '.npy'
        np.save(file, points.astype(np.float32))
    assert load_cloud(tmp_path / 'small.NPY').dtype == np.float64
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    for name in ('cloud.ply', 'cloud.pcd', 'CLOUD.PLY'):
        o3d.io.write_point_cloud(str(tmp_path / name), cloud)
        assert np.allclose(load_cloud(tmp_path / name), points, atol=1e-6)


@pytest.mark.parametrize('name, content, message', [
    ('flat.npy', np.zeros((5, 2)), r'holds no N x 3 points \(shape \(5, 2\)\)'),
    ('line.npy', np.zeros(9), r'holds no N x 3 points \(shape \(9,\)\)'),
    ('none.npy', np.zeros((0, 3)), r'holds no N x 3 points \(shape \(0, 3\)\)'),
    ('broken.npy', b'not an array', 'cannot be read'),
    ('objects.npy', np.array([{'a': 1}], dtype=object), 'cannot be read'),
    ('cloud.xyz', b'1 2 3', r"unknown format '\.xyz'; expected \.ply, \.pcd or \.npy"),
])
def test_load_cloud_names_what_is_wrong(tmp_path, name, content, message):
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        np.save(path, content, allow_pickle=True)
    with pytest.raises(CloudError, match=message):
        load_cloud(path)
    with pytest.raises(CloudError, match=r'cloud file .*missing\.ply does not exist'):
        load_cloud(tmp_path / 'missing.ply')
    with pytest.raises(CloudError, match='does not exist'):
        load_cloud(tmp_path)                             # a directory is not a file


def test_an_empty_ply_holds_no_points(tmp_path):
    (tmp_path / 'empty.ply').write_text('ply\nformat ascii 1.0\nelement vertex 0\n'
                                        'property float x\nproperty float y\n'
                                        'property float z\nend_header\n')
    with pytest.raises(CloudError, match='holds no N x 3 points'):
        load_cloud(tmp_path / 'empty.ply')


def test_the_bounds_are_the_documented_ones():
    assert (MAX_COORDINATE_M, MAX_FIXTURE_EXTENT_M, point_cloud.CLUSTER_CELL_M) == \
        (10_000.0, 20.0, 0.2)
    assert math.isclose(point_cloud._BLOCK_POINTS, 500_000)


@pytest.mark.parametrize('axis', [0, 1, 2])
def test_a_line_of_cells_along_an_axis_is_one_cluster(axis):
    # 12 points 0.19 m apart along one axis (each in the cell after the last's), and a
    # blob of 11 elsewhere: the line is the largest part.
    line = np.zeros((12, 3))
    line[:, axis] = 0.05 + 0.19 * np.arange(12)
    blob_points = np.random.default_rng(axis).normal([5.0, 5.0, 5.0], 0.01, (11, 3))
    points = np.vstack([blob_points, line])
    assert largest_cluster(points).tolist() == [False] * 11 + [True] * 12
    assert largest_by_walk(points, point_cloud.CLUSTER_CELL_M).tolist() == \
        [False] * 11 + [True] * 12


def test_every_block_of_rows_looks_at_the_cancel_flag(monkeypatch):
    monkeypatch.setattr(point_cloud, '_BLOCK_POINTS', 4)
    points = np.random.default_rng(3).uniform(0, 1, (10, 3))       # 3 blocks
    assert cancel_looks(check_cloud, points) == ['cancelled during the check of the cloud'] * 3
    assert cancel_looks(in_box, points, ((0, 0, 0), (1, 1, 1))) == \
        ['cancelled during the region of the cloud'] * 3
    # The box in blocks, the voxels in blocks, then their union.
    thinning = 'cancelled during the thinning of the cloud'
    assert cancel_looks(voxel_means, points, 0.1) == [thinning] * 7
