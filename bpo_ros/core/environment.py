"""
The environment the arm must keep out of: a distance field of the fixture's voxels.

The map's query checks the arm's collision skeleton (the links robot.yaml names in
``environment_collision_links``, each a segment with a radius) against it.
"""

import math
import threading

from bpo_ros.core.errors import finite_array, InputError
from bpo_ros.core.query_kernels import skeletons_collide
import numpy as np
from scipy.ndimage import distance_transform_edt

#: Cells of an :class:`Occupancy` voxel grid at most (its box, padded by the link radius):
#: the distance field costs about 20 bytes a cell while it is built, so 2 x 10^7 cells
#: (an 8 m x 5 m x 2 m fixture at 2 cm) stay under half a gigabyte.
MAX_OCCUPANCY_CELLS = 20_000_000
#: Slack for the rounding of sample coordinates in the certification [voxels].
_SLACK = 1e-3


class Occupancy:
    """
    World voxels the arm must stay out of, e.g. from the fixture's point cloud.

    A link collides when a sample of its skeleton segment (each segment's own samples, at
    most a voxel apart) lies in a voxel whose centre is within the widest link radius plus
    a voxel diagonal of an occupied voxel's centre. That distance is read off a Euclidean
    distance transform of the voxels, built once per radius.

    Most samples are never looked up, and the answer is the same as looking up all
    (:func:`~bpo_ros.core.query_kernels.segment_blocked`):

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
            skeletons_collide(skeletons, *grid, collides)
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
