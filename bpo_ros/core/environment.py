"""
The environment the arm must keep out of: a distance field of the fixture's voxels.

The map's query checks the arm's collision skeleton (the links robot.yaml names in
``environment_collision_links``, each a segment with a radius) against it.
"""

import math
import threading

from bpo_ros.core.errors import finite_array, InputError
import numba
import numpy as np
from scipy.ndimage import distance_transform_edt

#: Cells of an :class:`Occupancy` voxel grid at most (its box, padded by the link radius):
#: the distance field costs about 20 bytes a cell while it is built, so 2 x 10^7 cells
#: (an 8 m x 5 m x 2 m fixture at 2 cm) stay under half a gigabyte.
MAX_OCCUPANCY_CELLS = 20_000_000
#: Slack for float32 rounding of sample coordinates in the certification [voxels].
_SLACK = 1e-3


class Occupancy:
    """
    World voxels the arm must stay out of, e.g. from the fixture's point cloud.

    A link collides when a sample of its skeleton segment (each segment's own samples, at
    most a voxel apart) lies in a voxel whose centre is within the widest link radius plus
    a voxel diagonal of an occupied voxel's centre. That distance is read off a Euclidean
    distance transform of the voxels, built once per radius.

    Most samples are never looked up, and the answer is the same as looking up all
    (:func:`segment_blocked`):

    - a sample outside the grid is clamped to a border voxel, and the border is padded
      clear of the fixture, so only the part of a segment inside the grid's box counts;
    - the distance field is 1-Lipschitz, so a run of samples is clear when its middle
      sample's voxel is farther than the bound plus the run's half length plus a voxel
      diagonal from every occupied voxel (one lookup); else the run is halved.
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
        skeletons = np.ascontiguousarray(skeletons, dtype=float)
        collides = np.zeros(len(skeletons), dtype=bool)
        grid = self.grid(radii)
        if grid is not None and len(collides):
            _skeletons_collide(skeletons, *grid, collides)
        return collides

    def grid(self, radii: np.ndarray) -> tuple | None:
        """
        Return what the compiled checks take of the field of ``radii``, or None: no check.

        ``(checked segments, voxel size [m], grid origin [m], shape, certified clearance,
        blocked, clearance)``; None when no segment is checked or nothing is occupied.
        """
        radii = np.asarray(radii, dtype=float)
        checked = np.flatnonzero(radii > 0).astype(np.int64)
        if not len(checked) or not len(self._cells):
            return None
        origin, shape, bound, blocked, clearance = self._field(float(radii.max()))
        return (checked, self.resolution_m, origin * self.resolution_m,
                shape.astype(np.int64), bound + math.sqrt(3.0) + _SLACK, blocked, clearance)


# The check's loops are compiled (numba), pair by pair: each segment is looked at until its
# first blocked sample, and a run of samples the distance field proves clear is not looked
# at, which numpy passes over (segment, sample) arrays cannot do. Measured on the washbasin
# plan's largest query (222 759 pairs): 144 ns a pair to place and check, against 395 ns
# in numpy passes (bench/environment_check.py). The kernels live in this one module:
# numba's cache knows a function's own file, not those of the functions it calls. Helpers
# take scalars: an array argument or an array made per segment costs more than the check.
_JIT = {'nogil': True, 'cache': True}


@numba.njit(**_JIT)
def _inside(start: float, step: float, high: float, t0: float, t1: float) -> tuple:
    """Narrow the parameters (t0, t1) of ``start + t * step`` to [0, high] on one axis."""
    if step == 0.0:
        return (t0, t1) if 0.0 < start < high else (1.0, 0.0)
    to_low, to_high = -start / step, (high - start) / step
    return max(t0, min(to_low, to_high)), min(t1, max(to_low, to_high))


@numba.njit(**_JIT)
def segment_blocked(x: float, y: float, z: float, end_x: float, end_y: float, end_z: float,
                    shape: tuple, certified: float, blocked: np.ndarray,
                    clearance: np.ndarray, runs: np.ndarray) -> bool:
    """
    Whether a sample of the segment (x, y, z) -> (end_x, end_y, end_z) is blocked.

    The coordinates are the grid's [voxels]. The segment's samples are ``ceil(length) + 1``
    (at least 2), evenly spaced: at most a voxel apart. Those outside the grid's box are
    not looked at (the border is clear). The others are halved into runs: a run is clear,
    unlooked at, when its middle sample's voxel is farther from every occupied voxel than
    ``certified`` plus the run's half length (the field is 1-Lipschitz, and so is the
    clamping to the grid), else its middle sample is looked up and its halves in turn.

    :param shape: the grid's (3,) cells, a tuple of ints.
    :param runs: scratch space, int64 (64, 2) (64 halvings: any segment's samples).
    """
    high_x, high_y, high_z = shape[0] - 1.0, shape[1] - 1.0, shape[2] - 1.0
    dx, dy, dz = end_x - x, end_y - y, end_z - z
    t0, t1 = _inside(x, dx, high_x, 0.0, 1.0)
    t0, t1 = _inside(y, dy, high_y, t0, t1)
    t0, t1 = _inside(z, dz, high_z, t0, t1)
    if t0 > t1:
        return False
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    last = max(1, int(math.ceil(length)))
    spacing = length / last
    # The samples of the inside part, and one more at each end against rounding.
    runs[0, 0] = min(max(int(math.floor(t0 * last)) - 1, 0), last)
    runs[0, 1] = min(max(int(math.ceil(t1 * last)) + 1, 0), last)
    pending = 1
    while pending:
        pending -= 1
        low, high = runs[pending, 0], runs[pending, 1]
        middle = (low + high) // 2
        fraction = middle / last
        # Clamped to the grid, truncation is the floor.
        i = int(min(max(x + fraction * dx, 0.0), high_x))
        j = int(min(max(y + fraction * dy, 0.0), high_y))
        k = int(min(max(z + fraction * dz, 0.0), high_z))
        voxel = (i * shape[1] + j) * shape[2] + k
        if clearance[voxel] > certified + spacing * max(middle - low, high - middle):
            continue
        if blocked[voxel]:
            return True
        if low < middle:
            runs[pending, 0], runs[pending, 1] = low, middle - 1
            pending += 1
        if middle < high:
            runs[pending, 0], runs[pending, 1] = middle + 1, high
            pending += 1
    return False


@numba.njit(**_JIT)
def _skeletons_collide(skeletons, checked, voxel_m, origin_m, shape, certified, blocked,
                       clearance, collides):
    """Set ``collides[p]`` where a checked segment of skeleton p (world [m]) is blocked."""
    runs = np.empty((64, 2), dtype=np.int64)
    grid = (shape[0], shape[1], shape[2])
    points = np.empty((skeletons.shape[1], 3))
    for p in range(skeletons.shape[0]):
        for point in range(skeletons.shape[1]):
            for i in range(3):
                points[point, i] = (skeletons[p, point, i] - origin_m[i]) / voxel_m
        for k in checked:
            if segment_blocked(points[k, 0], points[k, 1], points[k, 2], points[k + 1, 0],
                               points[k + 1, 1], points[k + 1, 2], grid, certified, blocked,
                               clearance, runs):
                collides[p] = True
                break


@numba.njit(inline='always', **_JIT)
def _turned_mount(turn, mount, base, axis, origin, rotation, offset):
    """
    Set ``rotation`` (3, 3) and ``offset`` (3,): mount ``base`` of ``mount`` (N, 3, 4) turned.

    The turn is ``turn`` [rad] about joint 1's unit axis ``axis`` (through ``origin``, in
    the mount frame), by Rodrigues: R = cos I + sin K + (1 - cos) axis axis^T.
    """
    cosine, sine = math.cos(turn), math.sin(turn)
    versine = 1.0 - cosine
    x, y, z = axis[0], axis[1], axis[2]
    r00, r01, r02 = (cosine + versine * x * x, versine * x * y - sine * z,
                     versine * x * z + sine * y)
    r10, r11, r12 = (versine * y * x + sine * z, cosine + versine * y * y,
                     versine * y * z - sine * x)
    r20, r21, r22 = (versine * z * x - sine * y, versine * z * y + sine * x,
                     cosine + versine * z * z)
    for i in range(3):
        m0, m1, m2 = mount[base, i, 0], mount[base, i, 1], mount[base, i, 2]
        rotation[i, 0] = m0 * r00 + m1 * r10 + m2 * r20
        rotation[i, 1] = m0 * r01 + m1 * r11 + m2 * r21
        rotation[i, 2] = m0 * r02 + m1 * r12 + m2 * r22
        offset[i] = mount[base, i, 3] + (m0 - rotation[i, 0]) * origin[0] + \
            (m1 - rotation[i, 1]) * origin[1] + (m2 - rotation[i, 2]) * origin[2]


@numba.njit(inline='always', **_JIT)
def _place(reference, u, rotation, offset, points, first, final, shift, scale):
    """Set ``points[first:final + 1]``: reference skeleton u placed, ``(p - shift) / scale``."""
    for k in range(first, final + 1):
        for i in range(3):
            points[k, i] = (offset[i] - shift[i] + rotation[i, 0] * reference[u, k, 0] +
                            rotation[i, 1] * reference[u, k, 1] +
                            rotation[i, 2] * reference[u, k, 2]) / scale


@numba.njit(**_JIT)
def place_skeletons(reference, inverse, turn, base_index, mount, axis, origin, skeletons):
    """
    Set ``skeletons[p]`` (n + 1, 3) [m]: pair p's reference skeleton placed in the world.

    Pair p's is ``reference[inverse[p]]`` (in the mount frame, at joint 1's held value),
    turned by ``turn[p]`` about joint 1's axis, on mount ``base_index[p]`` of ``mount``.
    """
    rotation, offset, zero = np.empty((3, 3)), np.empty(3), np.zeros(3)
    for p in range(len(inverse)):
        _turned_mount(turn[p], mount, base_index[p], axis, origin, rotation, offset)
        _place(reference, inverse[p], rotation, offset, skeletons[p], 0,
               reference.shape[1] - 1, zero, 1.0)


@numba.njit(**_JIT)
def placed_skeletons_collide(reference, inverse, turn, base_index, mount, axis, origin, checked,
                             voxel_m, origin_m, shape, certified, blocked, clearance, collides):
    """Set ``collides[p]`` where pair p's placed skeleton (:func:`place_skeletons`) is blocked."""
    rotation, offset = np.empty((3, 3)), np.empty(3)
    points = np.empty((reference.shape[1], 3))
    runs = np.empty((64, 2), dtype=np.int64)
    grid = (shape[0], shape[1], shape[2])
    first, final = checked.min(), checked.max() + 1
    for p in range(len(inverse)):
        _turned_mount(turn[p], mount, base_index[p], axis, origin, rotation, offset)
        _place(reference, inverse[p], rotation, offset, points, first, final, origin_m, voxel_m)
        for k in checked:
            if segment_blocked(points[k, 0], points[k, 1], points[k, 2], points[k + 1, 0],
                               points[k + 1, 1], points[k + 1, 2], grid, certified, blocked,
                               clearance, runs):
                collides[p] = True
                break
