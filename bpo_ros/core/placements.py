"""
Candidate and favoured base placements (the paper's section IV-A).

Candidates: an (x, y, yaw) grid over a floor region. Favoured: the candidates whose robot
footprint stays clear of the fixture's floor footprint (the cloud projected on the
floor, grown by a clearance) and of keep-out polygons, and from which the arm reaches at
least one disc. Footprints are polygons in the floor plane; the fixture's footprint is a
raster at ``footprint_resolution_m``, keep-out polygons are tested exactly
(:mod:`~bpo_ros.core.floor_polygons`).

The map is asked in blocks of placements (:func:`query_in_blocks`, a cancel is answered
between them); the search's lift and the robust answers come from
:mod:`~bpo_ros.core.placement_query`.
"""

from dataclasses import dataclass, field, replace
import math

from bpo_ros.core.errors import check_cancelled, check_number, CloudError, ConfigurationError
from bpo_ros.core.errors import InputError, NoFavouredPlacementError
# check_keep_out_sizes and polygons_overlap: imported from here by the nodes and execution.
from bpo_ros.core.floor_polygons import check_keep_out_sizes, polygons_overlap  # noqa: F401
from bpo_ros.core.floor_polygons import footprints_overlap, points_in_polygon
from bpo_ros.core.floor_polygons import transform_polygon, validate_keep_out
from bpo_ros.core.objectives import PlacementProblem
from bpo_ros.core.placement_query import ANSWER_ARRAYS, robust_reachable, RobustOptions
from bpo_ros.core.placement_query import search_lift, select_rows
import numba
import numpy as np
from scipy.ndimage import distance_transform_edt

#: Most candidate placements one grid may hold (the washbasin's: 8308).
MAX_CANDIDATES = 200_000
#: Most (favoured placement, disc) pairs one map query may answer (about 20 bytes each).
MAX_PLACEMENT_DISC_PAIRS = 20_000_000
#: Most cells of the fixture's floor raster.
MAX_FOOTPRINT_CELLS = 4_000_000


@dataclass(frozen=True)
class PlacementOptions:
    """The candidate grid and the favoured-placement filter."""

    #: Grid steps (paper, Table I: 0.05 m, 0.05 m, 90 deg).
    step_x_m: float = 0.05
    step_y_m: float = 0.05
    step_yaw_deg: float = 90.0
    #: Floor rectangle [[xmin, ymin], [xmax, ymax]] of candidates [m]; None = the
    #: fixture's floor footprint grown by the arm's horizontal reach.
    region: tuple | None = None
    #: Gap kept between the robot's footprint and the fixture's footprint [m].
    clearance_m: float = 0.05
    #: Raster cell of the fixture's floor footprint [m].
    footprint_resolution_m: float = 0.02

    def __post_init__(self):
        for name, high in (('step_x_m', 10.0), ('step_y_m', 10.0), ('step_yaw_deg', 360.0),
                           ('footprint_resolution_m', 1.0)):
            check_number(name, getattr(self, name), 1e-4, high)
        check_number('clearance_m', self.clearance_m, 0.0, 10.0)
        if self.region is not None:
            try:
                region = np.asarray(self.region, dtype=float)
            except (TypeError, ValueError):
                region = np.zeros(0)
            if region.shape != (2, 2) or not np.all(region[0] < region[1]):
                raise ConfigurationError(
                    f'region = {self.region!r}; expected [[xmin, ymin], [xmax, ymax]] with '
                    'min < max')
            count = candidate_count(self.region, self)
            if count > MAX_CANDIDATES:
                raise ConfigurationError(
                    f'placements.region {region.ravel().tolist()} with steps '
                    f'{self.step_x_m} m, {self.step_y_m} m, {self.step_yaw_deg} deg gives '
                    f'{count:.3g} candidate placements; expected at most {MAX_CANDIDATES}: '
                    'shrink the region or take larger steps')


@dataclass(frozen=True)
class FavouredPlacements:
    """The favoured base placements and how they were chosen."""

    #: (F, 3) x [m], y [m], yaw [rad] of base_link in the planning frame.
    poses: np.ndarray
    #: Counts per filter step: candidates, collision-free, favoured.
    stats: dict = field(default_factory=dict)
    #: (F, M) bool: the discs each reaches robustly (:func:`robust_reachable`); None when
    #: not asked for.
    robust_reachable: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.poses)


def candidate_count(region, options: PlacementOptions) -> float:
    """Count the placements of :func:`candidate_placements`, without making them."""
    (x0, y0), (x1, y1) = np.asarray(region, dtype=float)
    if not np.all(np.isfinite([x0, y0, x1, y1])):
        return math.inf
    return float(max(0, math.ceil((x1 + 1e-9 - x0) / options.step_x_m)) *
                 max(0, math.ceil((y1 + 1e-9 - y0) / options.step_y_m)) *
                 math.ceil((360.0 - 1e-9) / options.step_yaw_deg))


def candidate_placements(region, options: PlacementOptions) -> np.ndarray:
    """
    Lay the (x, y, yaw) grid over ``region`` [[xmin, ymin], [xmax, ymax]]: (C, 3).

    :raises InputError: more than :data:`MAX_CANDIDATES` placements (counted first).
    """
    count = candidate_count(region, options)
    if count > MAX_CANDIDATES:
        extent = np.ptp(np.asarray(region, dtype=float), axis=0)
        raise InputError(
            f'the candidate region spans {extent[0]:.3g} m x {extent[1]:.3g} m: '
            f'{count:.3g} candidate placements at steps {options.step_x_m} m, '
            f'{options.step_y_m} m, {options.step_yaw_deg} deg; expected at most '
            f'{MAX_CANDIDATES}: set placements.region or take larger steps')
    (x0, y0), (x1, y1) = np.asarray(region, dtype=float)
    xs = np.arange(x0, x1 + 1e-9, options.step_x_m)
    ys = np.arange(y0, y1 + 1e-9, options.step_y_m)
    yaws = np.radians(np.arange(0.0, 360.0 - 1e-9, options.step_yaw_deg))
    yaws = np.where(yaws > math.pi, yaws - 2 * math.pi, yaws)
    x, y, yaw = np.meshgrid(xs, ys, yaws, indexing='ij')
    return np.stack([x.ravel(), y.ravel(), yaw.ravel()], axis=1)


class FloorFootprint:
    """The floor area a fixture takes: its cloud projected on the floor, rastered and grown."""

    def __init__(self, points: np.ndarray, resolution_m: float, clearance_m: float):
        """
        Raster ``points`` (N, 3) [m] at ``resolution_m``, grown by ``clearance_m``.

        :raises CloudError: a raster of more than :data:`MAX_FOOTPRINT_CELLS` cells
            (counted before anything is allocated).
        """
        self.resolution_m = resolution_m
        cells = np.floor(points[:, :2] / resolution_m).astype(np.int64)
        grow = int(math.ceil(clearance_m / resolution_m))
        low, high = cells.min(axis=0) - grow, cells.max(axis=0) + grow
        shape = high - low + 1
        if float(shape[0]) * float(shape[1]) > MAX_FOOTPRINT_CELLS:
            raise CloudError(
                f'the floor footprint of the fixture spans {shape[0] * resolution_m:.1f} m x '
                f'{shape[1] * resolution_m:.1f} m: {float(shape[0]) * shape[1]:.3g} cells of '
                f'{resolution_m} m; expected at most {MAX_FOOTPRINT_CELLS}: cut the cloud '
                'with surface.region_of_interest or raise placements.footprint_resolution_m')
        self.origin = low
        occupied = np.zeros(shape, dtype=bool)
        index = cells - low
        occupied[index[:, 0], index[:, 1]] = True
        # Every cell within the clearance of an occupied one (distances between cell
        # indices, as a disc of offsets would give).
        distance = distance_transform_edt(~occupied) if grow else np.where(occupied, 0.0, 1.0)
        self.grid = distance * resolution_m <= clearance_m + 1e-9
        self.bounds = np.array([self.origin, self.origin + self.grid.shape]) * resolution_m
        self._free_distance = None
        self._samples: dict[bytes, np.ndarray] = {}

    def samples_of(self, footprint: np.ndarray) -> np.ndarray:
        """
        Return :func:`_footprint_samples` of a robot footprint at this raster's resolution.

        Kept per footprint: fine-tuning screens each of its moves with the same footprint
        (72 screenings of a washbasin plan, 0.6 ms of sampling each).
        """
        # A footprint is (K, 2): its bytes tell its vertices apart, and their count.
        footprint = np.ascontiguousarray(footprint, dtype=float)
        key = footprint.tobytes()
        if key not in self._samples:
            self._samples[key] = _footprint_samples(footprint, self.resolution_m)
        return self._samples[key]

    def clear_around(self, centres: np.ndarray, radius_m: float) -> np.ndarray:
        """
        (N,) bool: no point within ``radius_m`` of each centre (N, 2) is in the footprint.

        A point within r of a centre lies in a cell less than r / resolution + sqrt(2)
        cells from the centre's cell, so a centre whose cell is farther than that (plus a
        cell for rounding) from every footprint cell is clear; False means: not known.
        """
        if self._free_distance is None:     # cells to the nearest footprint cell
            self._free_distance = distance_transform_edt(~self.grid) if self.grid.any() \
                else np.full(self.grid.shape, np.inf)
        index = np.floor(centres / self.resolution_m).astype(np.int64) - self.origin
        inside = np.all((index >= 0) & (index < self.grid.shape), axis=-1)
        clear = np.zeros(len(centres), dtype=bool)
        clear[inside] = self._free_distance[index[inside, 0], index[inside, 1]] > \
            radius_m / self.resolution_m + math.sqrt(2.0) + 1.0
        return clear

    def footprints_hit(self, samples: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """
        (N,) bool: some point of ``samples`` (K, 2), placed at each pose (N, 3), is occupied.

        A point is occupied when the grown raster's cell it falls in is set (a point outside
        the raster is not). The points are placed by
        :func:`~bpo_ros.core.floor_polygons.transform_polygon`'s arithmetic, in its order
        (the cosines and sines from numpy), in a compiled loop that stops at a pose's first
        occupied point: the (N, K) arrays of the numpy form cost the L-counter's screening
        0.6 s.
        """
        hit = np.zeros(len(poses), dtype=bool)
        _footprints_hit(np.ascontiguousarray(samples, dtype=float), np.cos(poses[:, 2]),
                        np.sin(poses[:, 2]), np.ascontiguousarray(poses[:, 0]),
                        np.ascontiguousarray(poses[:, 1]), float(self.resolution_m),
                        int(self.origin[0]), int(self.origin[1]), self.grid, hit)
        return hit


@numba.njit(nogil=True, cache=True)
def _footprints_hit(samples, cos_y, sin_y, xs, ys, resolution, origin_x, origin_y, grid, hit):
    """Set ``hit[n]``: a sample placed at pose n lies in an occupied cell of ``grid``."""
    for n in range(len(cos_y)):
        for k in range(samples.shape[0]):
            x = cos_y[n] * samples[k, 0] - sin_y[n] * samples[k, 1] + xs[n]
            y = sin_y[n] * samples[k, 0] + cos_y[n] * samples[k, 1] + ys[n]
            i = int(math.floor(x / resolution)) - origin_x
            j = int(math.floor(y / resolution)) - origin_y
            if 0 <= i < grid.shape[0] and 0 <= j < grid.shape[1] and grid[i, j]:
                hit[n] = True
                break


def mounts_within_reach(mounts: np.ndarray, centres: np.ndarray, reach_m: float) -> np.ndarray:
    """(N,) bool: some disc centre (M, 2) is within ``reach_m`` of each mount (N, 2) [m]."""
    near = np.zeros(len(mounts), dtype=bool)
    _within_reach(np.ascontiguousarray(mounts, dtype=float),
                  np.ascontiguousarray(centres, dtype=float), float(reach_m), near)
    return near


@numba.njit(nogil=True, cache=True)
def _within_reach(mounts, centres, reach, near):
    """
    Set ``near[n]``: some disc centre (M, 2) is within ``reach`` of mount n (N, 2) [m].

    The distance is numpy's norm of the difference (the root of dx dx + dy dy), and a mount
    stops at its first disc within reach: the (N, M) norms in numpy cost the L-counter's
    screening 0.13 s.
    """
    for n in range(mounts.shape[0]):
        for m in range(centres.shape[0]):
            dx, dy = mounts[n, 0] - centres[m, 0], mounts[n, 1] - centres[m, 1]
            if math.sqrt(dx * dx + dy * dy) <= reach:
                near[n] = True
                break


def _footprint_samples(polygon: np.ndarray, spacing: float) -> np.ndarray:
    """Points covering a polygon's inside and outline at ``spacing``, in its frame."""
    low, high = polygon.min(axis=0), polygon.max(axis=0)
    xs = np.arange(low[0], high[0] + spacing, spacing)
    ys = np.arange(low[1], high[1] + spacing, spacing)
    grid = np.stack(np.meshgrid(xs, ys, indexing='ij'), axis=-1).reshape(-1, 2)
    grid = grid[points_in_polygon(grid, polygon)]
    outline = []
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0)):
        count = max(2, int(math.ceil(np.linalg.norm(b - a) / spacing)) + 1)
        outline.append(a + np.linspace(0, 1, count)[:, None] * (b - a))
    return np.vstack([grid] + outline)


def collision_free(poses: np.ndarray, footprint: np.ndarray, fixture: FloorFootprint,
                   keep_out: list[np.ndarray]) -> np.ndarray:
    """(N,) bool: the robot's footprint at each pose is clear of the fixture and keep-outs."""
    samples = fixture.samples_of(footprint)
    free = np.ones(len(poses), dtype=bool)
    # Only footprints whose bounding circle meets the fixture's box need the raster test.
    radius = float(np.max(np.linalg.norm(footprint, axis=1)))
    low, high = fixture.bounds
    gap = np.linalg.norm(np.maximum(np.maximum(low - poses[:, :2], poses[:, :2] - high), 0.0),
                         axis=1)
    near = np.flatnonzero(gap <= radius)
    # Nor those whose bounding circle the floor raster's distance field proves clear.
    near = near[~fixture.clear_around(poses[near, :2], radius)]
    free[near] = ~fixture.footprints_hit(samples, poses[near])
    if keep_out:
        free &= ~footprints_overlap(transform_polygon(footprint, poses), keep_out)
    return free


def default_region(fixture_points: np.ndarray, reach_m: float) -> tuple:
    """Grow the fixture's floor bounding box by the arm's horizontal reach."""
    low, high = fixture_points[:, :2].min(axis=0), fixture_points[:, :2].max(axis=0)
    return (tuple(low - reach_m), tuple(high + reach_m))


def favoured_placements(arm_reach, discs, fixture_points: np.ndarray,
                        options: PlacementOptions = PlacementOptions(), keep_out=(),
                        lift_m: float | None = None, occupancy=None,
                        fixture: FloorFootprint | None = None,
                        robust: RobustOptions | None = None, cancelled=None,
                        placement_counts=(2, 3, 4)):
    """
    Filter the candidate grid to the favoured placements and query the map for them.

    :param arm_reach: the robot and its map (:class:`~bpo_ros.core.arm_reach.ArmReach`).
    :param discs: the :class:`~bpo_ros.core.surface.SurfaceDiscs` to cover.
    :param fixture_points: the fixture's cloud (its floor projection is an obstacle).
    :param keep_out: floor polygons (K, 2) the footprint must not overlap.
    :param lift_m: lift height of the query [m]; None = the level (of six over the lift's
        travel) whose sample of candidates covers most, robustly under ``robust``
        (:func:`~bpo_ros.core.placement_query.search_lift`, over ``placement_counts``).
    :param occupancy: the fixture's voxels the arm must keep out of, in the query and the
        lift choice (:class:`~bpo_ros.core.environment.Occupancy`), or None.
    :param fixture: the fixture's floor footprint, if the caller has it already.
    :param robust: the placement error: a favoured placement then reaches some disc from
        its pose and every perturbed pose, and ``robust_reachable`` holds which.
    :param cancelled: returns True to stop; checked between blocks of the map queries.
    :returns: the favoured placements and the map's answer for them x the discs (at the
        poses themselves).
    :raises InputError: no favoured placement (the fixture is out of reach or the region
        too small); the message gives the counts of each step.
    """
    keep_out = validate_keep_out(keep_out)
    robot = arm_reach.robot
    reach = arm_reach.reach_m + \
        float(np.hypot(*robot.base_T_mount_at_zero_lift[:2, 3]))
    region = options.region if options.region is not None else \
        default_region(fixture_points, reach)
    candidates = candidate_placements(region, options)
    if fixture is None:
        fixture = FloorFootprint(fixture_points, options.footprint_resolution_m,
                                 options.clearance_m)
    free = collision_free(candidates, robot.footprint, fixture, keep_out)
    # Not too far: the arm mount within horizontal reach of some disc.
    mount = transform_polygon(robot.base_T_mount_at_zero_lift[None, :2, 3], candidates)[:, 0]
    near = mounts_within_reach(mount, discs.centres[:, :2], reach)
    kept = candidates[free & near]
    stats = {'candidates': int(len(candidates)), 'collision_free': int(free.sum()),
             'near': int((free & near).sum()), 'region': [list(map(float, c)) for c in region]}
    if float(len(kept)) * len(discs) > MAX_PLACEMENT_DISC_PAIRS:
        raise InputError(
            f'{len(kept)} candidate placements x {len(discs)} discs = '
            f'{float(len(kept)) * len(discs):.3g} pairs to ask the map; expected at most '
            f'{MAX_PLACEMENT_DISC_PAIRS:.3g}: shrink placements.region, take larger '
            'placement steps or larger discs (surface.disc_radius_m)')
    if lift_m is None:
        lift_m = search_lift(arm_reach, discs, kept, occupancy, robust, placement_counts,
                             cancelled)
    stats['search_lift_m'] = float(lift_m)
    if len(kept):
        result = query_in_blocks(arm_reach, kept, discs, lift_m, occupancy, cancelled)
        useful = result.reachable.any(axis=1)
    else:
        result, useful = None, np.zeros(0, dtype=bool)
    stats['favoured_nominal'] = int(useful.sum())
    robust_rows = None
    if robust is not None and useful.any():
        robust_rows = np.zeros_like(result.reachable)
        robust_rows[useful] = robust_reachable(arm_reach, discs, kept[useful], lift_m,
                                               result.reachable[useful], robust, occupancy,
                                               cancelled)
        useful = robust_rows.any(axis=1)
    stats['favoured'] = int(useful.sum())
    if not useful.any():
        raise NoFavouredPlacementError(
            f'no favoured base placement: {stats["candidates"]} candidates in region '
            f'{stats["region"]}, {stats["collision_free"]} collision-free, {stats["near"]} '
            f'within reach, {stats["favoured_nominal"]} reach a disc at the exact pose, '
            f'none{" under the placement error" if robust is not None else ""} (fixture out '
            'of reach or region too small)')
    favoured = FavouredPlacements(
        poses=kept[useful], stats=stats,
        robust_reachable=None if robust_rows is None else robust_rows[useful])
    return favoured, select_rows(result, useful)


def search_problem(arm_reach, discs, fixture_points: np.ndarray,
                   options: PlacementOptions, keep_out, lift_m: float | None, occupancy,
                   fixture: FloorFootprint, robust: RobustOptions | None, cancelled=None,
                   placement_counts=(2, 3, 4)):
    """
    Screen the favoured placements and make the matrix the search runs on.

    The arguments are :func:`favoured_placements`'s.

    :returns: the problem (robust reachability when ``robust`` is given, else the map's
        answer; manipulability at the exact poses), the favoured placements, and the map's
        answer at their exact poses.
    """
    favoured, answer = favoured_placements(arm_reach, discs, fixture_points, options, keep_out,
                                           lift_m=lift_m, occupancy=occupancy, fixture=fixture,
                                           robust=robust, cancelled=cancelled,
                                           placement_counts=placement_counts)
    robot = arm_reach.robot
    problem = PlacementProblem(
        poses=favoured.poses,
        reachable=answer.reachable if robust is None else favoured.robust_reachable,
        manipulability=answer.manipulability, centres=discs.centres, areas=discs.areas,
        pitch_m=discs.pitch_m, arm_speed_mps=robot.arm_cartesian_speed_mps,
        base_speed_mps=robot.base_speed_mps,
        mount_offset_m=tuple(robot.base_T_mount_at_zero_lift[:2, 3]))
    return problem, favoured, answer


#: Placements per map query between two cancel checks (about 0.1-0.3 s of work each).
QUERY_BLOCK = 512


def query_in_blocks(arm_reach, poses: np.ndarray, discs, lift_m, occupancy, cancelled):
    """
    Query the map for ``poses`` x ``discs`` in blocks of placements, checking for a cancel.

    The map answers each pair on its own, so the blocks' answers stacked are the one
    query's answer.
    """
    if cancelled is None or len(poses) <= QUERY_BLOCK:
        check_cancelled(cancelled, 'the reachability query')
        return arm_reach.query(poses, discs.centres, discs.normals, lift_heights_m=lift_m,
                               occupancy=occupancy)
    lifts = np.broadcast_to(np.asarray(lift_m, dtype=float), (len(poses),))
    answers = []
    for start in range(0, len(poses), QUERY_BLOCK):
        check_cancelled(cancelled, 'the reachability query')
        answers.append(arm_reach.query(
            poses[start:start + QUERY_BLOCK], discs.centres, discs.normals,
            lift_heights_m=lifts[start:start + QUERY_BLOCK], occupancy=occupancy))
    return replace(answers[0], **{name: np.concatenate([getattr(a, name) for a in answers])
                                  for name in ANSWER_ARRAYS})
