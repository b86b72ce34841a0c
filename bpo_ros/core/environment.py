"""
The environment the arm must keep out of: a distance field of the fixture's voxels.

The map's query checks the arm's collision skeleton (the links robot.yaml names in
``environment_collision_links``, each a segment with a radius) against it.
"""

import math

from bpo_ros.core.errors import finite_array, InputError
import numpy as np
from scipy.ndimage import distance_transform_edt

#: Cells of an :class:`Occupancy` voxel grid at most (its box, padded by the link radius):
#: the distance field costs about 20 bytes a cell while it is built, so 2 x 10^7 cells
#: (an 8 m x 5 m x 2 m fixture at 2 cm) stay under half a gigabyte.
MAX_OCCUPANCY_CELLS = 20_000_000
#: Segment samples looked up at once (memory: about 40 bytes each).
_SAMPLES_PER_BLOCK = 1 << 20


class Occupancy:
    """
    World voxels the arm must stay out of, e.g. from the fixture's point cloud.

    A link collides when a sample of its skeleton segment (taken at the voxel size) lies in
    a voxel whose centre is within the widest link radius plus a voxel diagonal of an
    occupied voxel's centre. That distance is read off a Euclidean distance transform of
    the voxels, built once per radius; a segment whose midpoint is farther from every
    occupied voxel than half its length plus that bound cannot collide and is not sampled.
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

    def _check_size(self, shape: np.ndarray) -> None:
        cells = float(np.prod(shape.astype(float)))
        if cells > MAX_OCCUPANCY_CELLS:
            extent = ' x '.join(f'{n * self.resolution_m:.2f}' for n in shape)
            raise InputError(
                f'the occupancy voxels span {extent} m: {cells:.3g} cells of '
                f'{self.resolution_m} m; expected at most {MAX_OCCUPANCY_CELLS:.3g}: cut the '
                'cloud (surface.region_of_interest) or raise planning.occupancy_resolution_m')

    def _field(self, radius_m: float) -> tuple:
        """Return the grid origin and shape [cells] and which voxels a skeleton may not enter."""
        key = round(radius_m, 4)
        if key not in self._fields:
            bound = radius_m / self.resolution_m + math.sqrt(3.0)
            # Voxels beyond the padding are farther than the bound in one axis alone, and a
            # point outside the grid is no nearer the fixture than the border voxel it is
            # clamped to (the projection onto a box holding the fixture).
            pad = int(math.ceil(bound)) + 1
            origin = self._cells.min(axis=0) - pad
            shape = self._cells.max(axis=0) - origin + 1 + pad
            self._check_size(shape)
            occupied = np.zeros(shape, dtype=bool)
            index = self._cells - origin
            occupied[index[:, 0], index[:, 1], index[:, 2]] = True
            blocked = distance_transform_edt(~occupied) <= bound
            self._fields[key] = (origin, shape, blocked.ravel())
        return self._fields[key]

    def collides(self, skeletons: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """(P,) bool: which skeletons (P, n + 1, 3) have a checked segment in the grid."""
        collides = np.zeros(len(skeletons), dtype=bool)
        checked = np.flatnonzero(radii > 0)
        if not len(checked) or not len(self._cells) or not len(skeletons):
            return collides
        origin, shape, blocked = self._field(float(radii.max()))
        strides = (int(shape[1] * shape[2]), int(shape[2]), 1)
        # Voxel coordinates relative to the grid, in float32 (a 20 m fixture at 5 mm is
        # 4000 voxels across, where float32 still resolves 1e-3 of a voxel).
        voxels = (skeletons / np.float32(self.resolution_m) - origin.astype(np.float32)).astype(
            np.float32)
        for k in checked:
            rows = np.flatnonzero(~collides)
            if not len(rows):
                break
            start, end = voxels[rows, k], voxels[rows, k + 1]
            # Samples one voxel apart at most along the longest segment, as many for all.
            count = max(2, int(math.ceil(float(np.max(np.linalg.norm(end - start, axis=-1))))) + 1)
            fractions = np.linspace(0.0, 1.0, count, dtype=np.float32)[None]
            block = max(1, _SAMPLES_PER_BLOCK // count)
            for first in range(0, len(rows), block):
                part = slice(first, first + block)
                index = 0
                # One axis at a time: three (block, count) passes are cheaper than one
                # (block, count, 3); clamped to the grid, truncation is the floor.
                for axis in range(3):
                    value = fractions * (end[part, axis] - start[part, axis])[:, None]
                    value += start[part, axis, None]
                    np.clip(value, 0.0, float(shape[axis] - 1), out=value)
                    index = index + value.astype(np.int32) * np.int32(strides[axis])
                collides[rows[part]] |= blocked.take(index).any(axis=1)
        return collides
