"""
The environment the arm must keep out of: a distance field of the fixture's voxels.

The map's query checks the arm's collision skeleton (the links robot.yaml names in
``environment_collision_links``, each a segment with a radius) against it.
"""

import math
import threading

from bpo_ros.core.errors import finite_array, InputError
import numpy as np
from scipy.ndimage import distance_transform_edt

#: Cells of an :class:`Occupancy` voxel grid at most (its box, padded by the link radius):
#: the distance field costs about 20 bytes a cell while it is built, so 2 x 10^7 cells
#: (an 8 m x 5 m x 2 m fixture at 2 cm) stay under half a gigabyte.
MAX_OCCUPANCY_CELLS = 20_000_000
#: Segments checked at once (memory: a few hundred bytes each).
_SEGMENTS_PER_BLOCK = 1 << 16
#: Slack for float32 rounding of sample coordinates in the certification [voxels].
_SLACK = 1e-3


class Occupancy:
    """
    World voxels the arm must stay out of, e.g. from the fixture's point cloud.

    A link collides when a sample of its skeleton segment (samples at most a voxel apart)
    lies in a voxel whose centre is within the widest link radius plus a voxel diagonal of
    an occupied voxel's centre. That distance is read off a Euclidean distance transform of
    the voxels, built once per radius.

    Most samples are never looked up, and the answer is the same as looking up all:

    - a sample outside the grid is clamped to a border voxel, and the border is padded
      clear of the fixture, so only the part of a segment inside the grid's box counts;
    - the distance field is 1-Lipschitz, so that part is clear when its middle point's
      voxel is farther than the bound plus half the part's length plus a voxel diagonal
      from every occupied voxel (one lookup);
    - the samples of the parts left are looked up, those of the part inside the box only.
    """

    def __init__(self, points: np.ndarray, resolution_m: float = 0.02):
        """
        Voxelise ``points`` (N, 3) [m] at ``resolution_m``.

        :raises InputError: a resolution that is not positive, or a voxel box of more than
            :data:`MAX_OCCUPANCY_CELLS` cells (counted before anything is allocated).
        """
        points = finite_array('occupancy points', points, (None, 3))
        if not resolution_m > 0:
            raise InputError(f'occupancy resolution_m = {resolution_m}; expected > 0')
        self.resolution_m = float(resolution_m)
        self.points = points
        self._cells = np.unique(np.floor(points / self.resolution_m).astype(np.int64), axis=0)
        if len(self._cells):
            self._check_size(self._cells.max(axis=0) - self._cells.min(axis=0) + 1)
        self._fields: dict[float, tuple] = {}
        self._lock = threading.Lock()

    def _check_size(self, shape: np.ndarray) -> None:
        cells = float(np.prod(shape.astype(float)))
        if cells > MAX_OCCUPANCY_CELLS:
            extent = ' x '.join(f'{n * self.resolution_m:.2f}' for n in shape)
            raise InputError(
                f'the occupancy voxels span {extent} m: {cells:.3g} cells of '
                f'{self.resolution_m} m; expected at most {MAX_OCCUPANCY_CELLS:.3g}: cut the '
                'cloud (surface.region_of_interest) or raise planning.occupancy_resolution_m')

    def _field(self, radius_m: float) -> tuple:
        """
        Return the grid of a link radius: origin and shape [cells], bound [voxels], field.

        The field: which voxels a skeleton sample may not enter (flat bool), and each
        voxel's distance to the nearest occupied one, floored, at most 255 [voxels] (flat
        uint8: a lower bound for the certification).
        """
        key = round(radius_m, 4)
        with self._lock:    # one field per radius, even when two threads ask at once
            if key not in self._fields:
                bound = radius_m / self.resolution_m + math.sqrt(3.0)
                # Voxels beyond the padding are farther than the bound in one axis alone,
                # and a point outside the grid is no nearer the fixture than the border
                # voxel it is clamped to (the projection onto a box holding the fixture).
                pad = int(math.ceil(bound)) + 1
                origin = self._cells.min(axis=0) - pad
                shape = self._cells.max(axis=0) - origin + 1 + pad
                self._check_size(shape)
                occupied = np.zeros(shape, dtype=bool)
                index = self._cells - origin
                occupied[index[:, 0], index[:, 1], index[:, 2]] = True
                distance = distance_transform_edt(~occupied)
                clearance = np.minimum(distance, 255.0).astype(np.uint8)
                self._fields[key] = (origin, shape, bound, (distance <= bound).ravel(),
                                     clearance.ravel())
            return self._fields[key]

    def collides(self, skeletons: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """(P,) bool: which skeletons (P, n + 1, 3) have a checked segment in the grid."""
        return self.collides_points(np.moveaxis(np.asarray(skeletons), 0, -1), radii)

    def collides_points(self, points: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """(P,) bool: :meth:`collides` of skeletons given point by point (n + 1, 3, P)."""
        collides = np.zeros(points.shape[-1], dtype=bool)
        checked = np.flatnonzero(radii > 0)
        if not len(checked) or not len(self._cells) or not len(collides):
            return collides
        field = self._field(float(radii.max()))
        origin = field[0].astype(np.float32)
        scale = np.float32(self.resolution_m)
        # Voxel coordinates relative to the grid, in float32 (a 20 m fixture at 5 mm is
        # 4000 voxels across, where float32 still resolves 1e-3 of a voxel); one
        # contiguous (3, P) array per skeleton point.
        voxels = {}
        for point in sorted(set(checked) | set(checked + 1)):
            voxels[point] = np.stack([(points[point, axis] / scale - origin[axis]).astype(
                np.float32) for axis in range(3)])
        for k in checked:
            rows = np.flatnonzero(~collides)
            if not len(rows):
                break
            everyone = len(rows) == len(collides)
            start = voxels[k] if everyone else voxels[k][:, rows]
            end = voxels[k + 1] if everyone else voxels[k + 1][:, rows]
            step = end - start
            # Samples one voxel apart at most along the longest segment, as many for all.
            longest = float(np.sqrt(np.max(step[0] ** 2 + step[1] ** 2 + step[2] ** 2)))
            count = max(2, int(math.ceil(longest)) + 1)
            fractions = np.linspace(0.0, 1.0, count, dtype=np.float32)
            for first in range(0, len(rows), _SEGMENTS_PER_BLOCK):
                part = slice(first, first + _SEGMENTS_PER_BLOCK)
                collides[rows[part]] = _segments_hit(start[:, part], step[:, part], fractions,
                                                     field)
        return collides


def _voxel_index(start: np.ndarray, step: np.ndarray, fraction: np.ndarray,
                 shape: np.ndarray) -> np.ndarray:
    """Flat voxel index of the points ``start + fraction * step`` (float32, (3, ...)), clamped."""
    index = 0
    strides = (int(shape[1] * shape[2]), int(shape[2]), 1)
    # One axis at a time: clamped to the grid, truncation is the floor.
    for axis in range(3):
        value = fraction * step[axis]
        value += start[axis]
        np.clip(value, 0.0, float(shape[axis] - 1), out=value)
        index = index + value.astype(np.int32) * np.int32(strides[axis])
    return index


def _inside(start: np.ndarray, step: np.ndarray, shape: np.ndarray) -> tuple:
    """
    Return the parameters (t0, t1) of ``start + t * step`` inside the grid's box, in [0, 1].

    t0 > t1: none. float32 and one axis at a time (the caller looks up a sample more at
    each end); a point on the box's faces may count as outside, being in a border voxel.
    """
    t0 = np.zeros(start.shape[1], dtype=np.float32)
    t1 = np.ones(start.shape[1], dtype=np.float32)
    with np.errstate(divide='ignore', invalid='ignore'):
        for axis in range(3):
            inverse = np.float32(1.0) / step[axis]
            to_low = -start[axis] * inverse
            to_high = (np.float32(shape[axis] - 1) - start[axis]) * inverse
            # fmin/fmax skip the NaN of a segment parallel to a face and on it.
            np.fmax(t0, np.fmin(to_low, to_high), out=t0)
            np.fmin(t1, np.fmax(to_low, to_high), out=t1)
    return t0, t1


def _segments_hit(start: np.ndarray, step: np.ndarray, fractions: np.ndarray,
                  field: tuple) -> np.ndarray:
    """
    Return which segments (R,) have a sample in a blocked voxel.

    Sample i of a segment is ``start + fractions[i] * step`` (each (3, R), in voxels of the
    grid), as the check has always taken them; only those that could be blocked are
    looked up (see :class:`Occupancy`).
    """
    _, shape, bound, blocked, clearance = field
    last = len(fractions) - 1
    t0, t1 = _inside(start, step, shape)
    length = np.sqrt(step[0] ** 2 + step[1] ** 2 + step[2] ** 2)
    # The middle of the inside part is at most half its length from each of its samples,
    # and each point at most half a voxel diagonal from its voxel's centre.
    inside = t0 <= t1
    with np.errstate(invalid='ignore'):     # inf - inf where no part is inside
        middle = np.where(inside, np.float32(0.5) * (t0 + t1), np.float32(0.0))
        half = np.where(inside, np.float32(0.5) * (t1 - t0) * length, np.float32(0.0))
    index = _voxel_index(start, step, middle, shape)
    near = inside & (clearance.take(index) <= np.float32(bound + math.sqrt(3.0) + _SLACK) + half)
    rows = np.flatnonzero(near)
    hit = np.zeros(start.shape[1], dtype=bool)
    if not len(rows):
        return hit
    # The samples of the inside part, and one more at each end (outside the box: clear)
    # against rounding; parts of similar length together, as wide as the widest.
    first = np.clip(np.floor(t0[rows] * last).astype(np.int64) - 1, 0, last)
    final = np.clip(np.ceil(t1[rows] * last).astype(np.int64) + 1, 0, last)
    width = np.ceil(np.log2(final - first + 1)).astype(np.int64)
    for group in np.unique(width):
        chosen = np.flatnonzero(width == group)
        sample = np.minimum(first[chosen, None] + np.arange(min(2 ** int(group), last + 1)),
                            final[chosen, None])
        row = rows[chosen]
        index = _voxel_index(start[:, row, None], step[:, row, None], fractions[sample], shape)
        hit[row[blocked.take(index).any(axis=1)]] = True
    return hit
