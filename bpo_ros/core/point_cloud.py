"""
The cloud before the surface: reading, checking, thinning and the fixture's cluster.

:mod:`~bpo_ros.core.surface` fits the paper's discs to what these leave: a cloud read from
a file (:func:`load_cloud`), its rows checked (:func:`check_cloud`), thinned by voxel
means (:func:`voxel_means`), the fixture as its largest connected cluster
(:func:`largest_cluster`) within a bounded extent (:func:`check_fixture_extent`).
"""

from pathlib import Path

from bpo_ros.core.errors import check_cancelled, CloudError
import numpy as np
import open3d as o3d
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

#: Rows of a huge cloud checked or thinned at a time: a cancel is answered between two
#: blocks (0.1 s a block on the 2-core machine; a 5 M-point cloud took 2.3 s in one piece).
_BLOCK_POINTS = 500_000
#: Largest coordinate a cloud may hold [m]: beyond it, the data are not metres about the
#: planning frame (float64 read as float32, the wrong byte order, a unit mix-up).
MAX_COORDINATE_M = 10_000.0
#: The fixture is the largest cluster of points connected through cells of this size
#: [m]: parts closer than this belong together, points some cells away do not.
CLUSTER_CELL_M = 0.2
#: Largest extent of the fixture along any axis [m]; everything derived from the cloud
#: (candidate grid, floor raster, voxels) is sized from the fixture, so this bounds it.
MAX_FIXTURE_EXTENT_M = 20.0


def in_box(points: np.ndarray, box, cancelled=None) -> np.ndarray:
    """Mark the rows inside an axis-aligned box, :data:`_BLOCK_POINTS` rows at a time."""
    low, high = np.asarray(box, dtype=float)
    inside = np.empty(len(points), dtype=bool)
    for start in range(0, len(points), _BLOCK_POINTS):
        check_cancelled(cancelled, 'the region of the cloud')
        block = points[start:start + _BLOCK_POINTS]
        inside[start:start + _BLOCK_POINTS] = np.all((block >= low) & (block <= high), axis=1)
    return inside


def check_cloud(points: np.ndarray, cancelled=None) -> np.ndarray:
    """
    Return the finite rows of an (N, 3) cloud, refusing clouds no fixture can come from.

    :param cancelled: returns True to stop (looked at every :data:`_BLOCK_POINTS` rows).
    :raises CloudError: empty, no finite point, or coordinates beyond
        :data:`MAX_COORDINATE_M` (the message says which and how far).
    """
    if len(points) == 0:
        raise CloudError('the cloud is empty')
    finite = np.empty(len(points), dtype=bool)
    largest = 0.0
    for start in range(0, len(points), _BLOCK_POINTS):
        check_cancelled(cancelled, 'the check of the cloud')
        block = points[start:start + _BLOCK_POINTS]
        finite_rows = np.all(np.isfinite(block), axis=1)
        finite[start:start + _BLOCK_POINTS] = finite_rows
        if finite_rows.any():
            largest = max(largest, float(np.max(np.abs(block[finite_rows]))))
    if not finite.any():
        raise CloudError(f'the cloud has no finite point (all {len(points)} are NaN or '
                         'infinite)')
    # A copy of a huge cloud only where a row is dropped.
    finite = points if finite.all() else points[finite]
    if largest > MAX_COORDINATE_M:
        raise CloudError(
            f'the cloud has coordinates up to {largest:.3g} m; expected metres within '
            f'+-{MAX_COORDINATE_M:g} m of the planning frame (float64 data labelled '
            'FLOAT32, or the wrong byte order, give values like these)')
    return finite


def voxel_means(points: np.ndarray, voxel_m: float, cancelled=None) -> np.ndarray:
    """
    Replace the points of each voxel of ``voxel_m`` by their mean: (V, 3), by voxel.

    The voxels are open3d's ``voxel_down_sample``'s (the grid starts half a voxel below
    the cloud's lowest corner), and so are the means; the cloud is read in blocks of
    :data:`_BLOCK_POINTS` rows, with a look at ``cancelled`` before each (open3d's
    thinning of 5 M points is one call of a second or more).
    """
    low, high = np.full(3, np.inf), np.full(3, -np.inf)
    for start in range(0, len(points), _BLOCK_POINTS):       # the cloud's box, in blocks
        check_cancelled(cancelled, 'the thinning of the cloud')
        block = points[start:start + _BLOCK_POINTS]
        low, high = np.minimum(low, block.min(axis=0)), np.maximum(high, block.max(axis=0))
    low -= 0.5 * voxel_m
    span = np.floor((high - low) / voxel_m).astype(np.int64) + 1
    # One integer a voxel where the grid's size allows it (any fixture within the
    # coordinate bound at 1 cm voxels), else rows of three.
    scalar = float(span[0]) * float(span[1]) * float(span[2]) < 2.0 ** 62
    axis = None if scalar else 0       # rows of three: unique rows

    def voxels_of(indices):
        if scalar:
            return (indices[:, 0] * span[1] + indices[:, 1]) * span[2] + indices[:, 2]
        return indices

    keys, sums, counts = [], [], []
    for start in range(0, len(points), _BLOCK_POINTS):
        check_cancelled(cancelled, 'the thinning of the cloud')
        block = points[start:start + _BLOCK_POINTS]
        # At least half a voxel above ``low``: truncation is the floor, and cheaper.
        indices = ((block - low) / voxel_m).astype(np.int64)
        unique, owner = np.unique(voxels_of(indices), return_inverse=True, axis=axis)
        owner = owner.reshape(-1)
        keys.append(unique)
        sums.append(np.column_stack([np.bincount(owner, block[:, k], len(unique))
                                     for k in range(3)]))
        counts.append(np.bincount(owner, minlength=len(unique)))
    check_cancelled(cancelled, 'the thinning of the cloud')
    unique, owner = np.unique(np.concatenate(keys), return_inverse=True, axis=axis)
    owner = owner.reshape(-1)
    total = np.concatenate(sums)
    count = np.bincount(owner, np.concatenate(counts), len(unique))
    return np.column_stack([np.bincount(owner, total[:, k], len(unique))
                            for k in range(3)]) / count[:, None]


def largest_cluster(points: np.ndarray, cell_m: float = CLUSTER_CELL_M) -> np.ndarray:
    """
    Mark the points of the largest connected part of a cloud: (N,) bool.

    Points are binned in cells of ``cell_m``; cells touching (26 neighbours) are
    connected. Time and memory grow with the number of points, not with the cloud's
    extent. Ties go to the part holding the first point.
    """
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    cells = np.floor(points / cell_m).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 2
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    unique, owner = np.unique(keys, return_inverse=True)
    owner = owner.reshape(-1)
    first = np.empty(len(unique), dtype=np.int64)
    first[owner[::-1]] = np.arange(len(points))[::-1]
    base = cells[first]
    rows, columns = [], []
    for offset in [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                   if (i, j, k) > (0, 0, 0)]:
        neighbour = base + offset
        valid = np.all(neighbour >= 0, axis=1)
        key = (neighbour[:, 0] * span[1] + neighbour[:, 1]) * span[2] + neighbour[:, 2]
        at = np.minimum(np.searchsorted(unique, key), len(unique) - 1)
        hit = valid & (unique[at] == key)
        rows.append(np.flatnonzero(hit))
        columns.append(at[hit])
    rows, columns = np.concatenate(rows), np.concatenate(columns)
    graph = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, columns)),
                       shape=(len(unique), len(unique)))
    _, label = connected_components(graph, directed=False)
    part = label[owner]
    sizes = np.bincount(part)
    # Of the largest parts, the one whose first point comes first (the components are
    # numbered in cell order, not point order).
    largest = sizes == sizes.max()
    return part == part[int(np.argmax(largest[part]))]


def check_fixture_extent(points: np.ndarray) -> None:
    """
    Refuse a fixture wider than :data:`MAX_FIXTURE_EXTENT_M` along any axis.

    :raises CloudError: naming the extent and the bound.
    """
    if not len(points):
        return
    extent = points.max(axis=0) - points.min(axis=0)
    if np.any(extent > MAX_FIXTURE_EXTENT_M):
        raise CloudError(
            f'the fixture (the largest connected part of the cloud) spans '
            f'{extent[0]:.1f} x {extent[1]:.1f} x {extent[2]:.1f} m; expected at most '
            f'{MAX_FIXTURE_EXTENT_M:g} m along each axis: cut it with '
            'surface.region_of_interest')


def load_cloud(path) -> np.ndarray:
    """
    Read a point cloud file: .ply or .pcd (open3d) or .npy (an N x 3 array) -> (N, 3).

    :raises CloudError: missing file, unknown format, or no points in it.
    """
    path = Path(path)
    if not path.is_file():
        raise CloudError(f'cloud file {path} does not exist')
    suffix = path.suffix.lower()
    if suffix == '.npy':
        try:
            points = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as error:
            raise CloudError(f'cloud file {path} cannot be read: {error}') from None
    elif suffix in ('.ply', '.pcd'):
        points = np.asarray(o3d.io.read_point_cloud(str(path)).points)
    else:
        raise CloudError(f'cloud file {path}: unknown format {suffix!r}; expected .ply, .pcd '
                         'or .npy')
    if points.ndim != 2 or points.shape[1] < 3 or len(points) == 0:
        raise CloudError(f'cloud file {path} holds no N x 3 points (shape {points.shape})')
    return np.asarray(points[:, :3], dtype=np.float64)
