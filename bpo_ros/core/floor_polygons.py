"""
Floor polygons: placing a footprint at poses, point and overlap tests, keep-out checks.

Exact tests (even-odd parity, segment crossings), vectorised over poses and edges; the
robot's footprint and keep-out polygons are (K, 2) arrays of [x, y] vertices [m].
"""

from bpo_ros.core.errors import InputError
import numpy as np

#: Most keep-out polygons per request, vertices per polygon, and vertices in all.
MAX_KEEP_OUT_POLYGONS = 64
MAX_KEEP_OUT_VERTICES = 256
MAX_KEEP_OUT_TOTAL_VERTICES = 1024
#: Elements of the intermediate arrays of one block of the footprint/polygon test.
_BLOCK_ELEMENTS = 1_000_000


def transform_polygon(polygon: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """
    Place a base-frame polygon (K, 2) at each pose (N, 3): (N, K, 2) in the world.

    The core's one planar transform of base-frame points: footprints, the arm mount
    (placements' reach filter, objectives' partition) and the robust check's perturbed
    poses (placement_query). Those two summed ``(x + c dx) - s dy`` before, which differs
    from this ``(c dx - s dy) + x`` by up to 4.4e-16 m in 17 % of the perturbed
    positions; the washbasin and L-counter plans (and their searched matrices) came out
    byte-identical with this order.
    """
    cos_y, sin_y = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    x = cos_y * polygon[None, :, 0] - sin_y * polygon[None, :, 1] + poses[:, None, 0]
    y = sin_y * polygon[None, :, 0] + cos_y * polygon[None, :, 1] + poses[:, None, 1]
    return np.stack([x, y], axis=-1)


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd test of points (P, 2) against a simple polygon (K, 2): (P,) bool."""
    inside = np.zeros(len(points), dtype=bool)
    x, y = points[:, 0], points[:, 1]
    for (xa, ya), (xb, yb) in zip(polygon, np.roll(polygon, -1, axis=0)):
        crosses = (ya > y) != (yb > y)
        with np.errstate(divide='ignore', invalid='ignore'):
            at_x = xa + (y - ya) * (xb - xa) / (yb - ya)
        inside ^= crosses & (x < at_x)
    return inside


def _segments_cross(a0, a1, b0, b1) -> np.ndarray:
    """Tell whether segments a0-a1 and b0-b1 intersect (broadcast over leading axes)."""
    def orientation(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) -
                       (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))
    o1, o2 = orientation(a0, a1, b0), orientation(a0, a1, b1)
    o3, o4 = orientation(b0, b1, a0), orientation(b0, b1, a1)
    return (o1 != o2) & (o3 != o4)


def polygons_overlap(footprints: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """
    Which placed footprints (N, K, 2) overlap a polygon (L, 2), exactly: (N,) bool.

    Two simple polygons overlap when an edge of one crosses an edge of the other, or one
    holds a vertex of the other.
    """
    return footprints_overlap(footprints, [np.asarray(polygon, dtype=float)])


def footprints_overlap(footprints: np.ndarray, polygons: list[np.ndarray]) -> np.ndarray:
    """
    Which placed footprints (N, K, 2) overlap any of ``polygons`` (each (L, 2)): (N,) bool.

    Exact, and vectorised over all polygons' E edges at once: O(N x E) comparisons for
    the point-in-polygon parities and the edges' bounding boxes, then segment tests only
    for the (footprint, edge) pairs whose boxes meet; blocks of footprints keep the
    intermediate arrays under a million elements.
    """
    overlap = np.zeros(len(footprints), dtype=bool)
    if not len(polygons) or not len(footprints):
        return overlap
    sizes = np.array([len(p) for p in polygons])
    starts = np.r_[0, np.cumsum(sizes)[:-1]]
    b0 = np.vstack(polygons)
    b1 = np.vstack([np.roll(p, -1, axis=0) for p in polygons])
    edge_low, edge_high = np.minimum(b0, b1), np.maximum(b0, b1)
    firsts = b0[starts]                                            # (P, 2)
    count, sides = footprints.shape[:2]
    block = max(1, _BLOCK_ELEMENTS // max(len(b0), len(polygons) * sides))
    for start in range(0, count, block):
        placed = footprints[start:start + block]                   # (n, K, 2)
        # A footprint vertex inside a polygon: even-odd parity over each polygon's edges.
        x, y = placed[:, 0, 0][:, None], placed[:, 0, 1][:, None]
        crosses = (b0[None, :, 1] > y) != (b1[None, :, 1] > y)
        with np.errstate(divide='ignore', invalid='ignore'):
            at_x = b0[:, 0] + (y - b0[:, 1]) * (b1[:, 0] - b0[:, 0]) / (b1[:, 1] - b0[:, 1])
        parity = np.add.reduceat((crosses & (x < at_x)).astype(np.int32), starts, axis=1)
        hit = np.any(parity & 1, axis=1)
        # A polygon's first vertex inside the footprint.
        a0, a1 = placed, np.roll(placed, -1, axis=1)               # (n, K, 2)
        qx, qy = firsts[None, :, None, 0], firsts[None, :, None, 1]
        crosses = (a0[:, None, :, 1] > qy) != (a1[:, None, :, 1] > qy)   # (n, P, K)
        with np.errstate(divide='ignore', invalid='ignore'):
            at_x = a0[:, None, :, 0] + (qy - a0[:, None, :, 1]) * \
                (a1[:, None, :, 0] - a0[:, None, :, 0]) / (a1[:, None, :, 1] - a0[:, None, :, 1])
        hit |= np.any(np.sum(crosses & (qx < at_x), axis=2) & 1, axis=1)
        # Crossing edges, only where an edge's box meets the footprint's box.
        low, high = placed.min(axis=1), placed.max(axis=1)         # (n, 2)
        meet = np.all((low[:, None] <= edge_high[None]) & (high[:, None] >= edge_low[None]),
                      axis=2) & ~hit[:, None]
        rows, edges = np.nonzero(meet)
        step = max(1, _BLOCK_ELEMENTS // sides)
        for first in range(0, len(rows), step):
            r, e = rows[first:first + step], edges[first:first + step]
            crossing = _segments_cross(a0[r], a1[r], b0[e][:, None], b1[e][:, None])
            hit[r[crossing.any(axis=1)]] = True
        overlap[start:start + block] = hit
    return overlap


def check_keep_out_sizes(vertex_counts) -> None:
    """
    Refuse too many keep-out polygons or vertices, before anything is converted.

    :param vertex_counts: the number of vertices of each polygon.
    :raises InputError: naming the polygon, its count and the bound.
    """
    vertex_counts = list(vertex_counts)
    if len(vertex_counts) > MAX_KEEP_OUT_POLYGONS:
        raise InputError(f'keep_out has {len(vertex_counts)} polygons; expected at most '
                         f'{MAX_KEEP_OUT_POLYGONS}')
    for index, count in enumerate(vertex_counts):
        if count > MAX_KEEP_OUT_VERTICES:
            raise InputError(f'keep-out polygon {index} has {count} vertices; expected at most '
                             f'{MAX_KEEP_OUT_VERTICES}')
    if sum(vertex_counts) > MAX_KEEP_OUT_TOTAL_VERTICES:
        raise InputError(f'keep_out has {sum(vertex_counts)} vertices in all; expected at '
                         f'most {MAX_KEEP_OUT_TOTAL_VERTICES}')


def validate_keep_out(polygons) -> list[np.ndarray]:
    """
    Turn keep-out polygons into (K, 2) arrays, naming the first bad one.

    Each must have 3 to :data:`MAX_KEEP_OUT_VERTICES` finite [x, y] vertices (a last one
    repeating the first is dropped), a non-zero area, and no two edges that cross.

    :raises InputError: naming the polygon, what is wrong with it and what was expected.
    """
    polygons = list(polygons or [])
    check_keep_out_sizes(len(p) if hasattr(p, '__len__') else 0 for p in polygons)
    checked = []
    for index, polygon in enumerate(polygons):
        try:
            array = np.asarray(polygon, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f'keep-out polygon {index} is not numbers') from None
        if array.ndim != 2 or array.shape[1] < 2 or len(array) < 3:
            raise InputError(
                f'keep-out polygon {index} has shape {array.shape}; expected 3 or more [x, y] '
                'points')
        if not np.all(np.isfinite(array[:, :2])):
            raise InputError(f'keep-out polygon {index} has a non-finite point')
        array = array[:, :2]
        if len(array) > 3 and np.array_equal(array[0], array[-1]):
            array = array[:-1]
        crossing = _self_crossing(array)
        if crossing is not None:
            raise InputError(f'keep-out polygon {index} crosses itself (edges {crossing[0]} '
                             f'and {crossing[1]}); expected a simple polygon')
        x, y = array[:, 0], array[:, 1]
        area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
        if not area > 1e-12:
            raise InputError(f'keep-out polygon {index} has zero area (its {len(array)} '
                             'vertices are on a line or repeated); expected a simple polygon')
        checked.append(array)
    return checked


def _self_crossing(polygon: np.ndarray) -> tuple[int, int] | None:
    """Two edges of a polygon (K, 2) that meet but are not neighbours, or None."""
    count = len(polygon)
    a0, a1 = polygon, np.roll(polygon, -1, axis=0)
    crossing = _segments_cross(a0[:, None], a1[:, None], a0[None], a1[None])
    i, j = np.meshgrid(np.arange(count), np.arange(count), indexing='ij')
    apart = (j > i + 1) & ~((i == 0) & (j == count - 1))
    pairs = np.argwhere(crossing & apart)
    return (int(pairs[0][0]), int(pairs[0][1])) if len(pairs) else None
