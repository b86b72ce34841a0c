"""
Candidate and favoured base placements (the paper's section IV-A).

Candidates: an (x, y, yaw) grid over a floor region. Favoured: the candidates whose robot
footprint stays clear of the fixture's floor footprint (the cloud projected on the
floor, grown by a clearance) and of keep-out polygons, and from which the arm reaches at
least one disc. Footprints are polygons in the floor plane; the fixture's footprint is a
raster at ``footprint_resolution_m``, keep-out polygons are tested exactly.
"""

from dataclasses import dataclass, field, replace
import math

from bpo_ros.core.errors import check_number, ConfigurationError, InputError
from bpo_ros.core.errors import NoFavouredPlacementError
import numpy as np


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
            region = np.asarray(self.region, dtype=float)
            if region.shape != (2, 2) or not np.all(region[0] < region[1]):
                raise ConfigurationError(
                    f'region = {self.region!r}; expected [[xmin, ymin], [xmax, ymax]] with '
                    'min < max')


@dataclass(frozen=True)
class FavouredPlacements:
    """The favoured base placements and how they were chosen."""

    #: (F, 3) x [m], y [m], yaw [rad] of base_link in the planning frame.
    poses: np.ndarray
    #: Counts per filter step: candidates, collision-free, favoured.
    stats: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.poses)


def candidate_placements(region, options: PlacementOptions) -> np.ndarray:
    """Lay the (x, y, yaw) grid over ``region`` [[xmin, ymin], [xmax, ymax]]: (C, 3)."""
    (x0, y0), (x1, y1) = np.asarray(region, dtype=float)
    xs = np.arange(x0, x1 + 1e-9, options.step_x_m)
    ys = np.arange(y0, y1 + 1e-9, options.step_y_m)
    yaws = np.radians(np.arange(0.0, 360.0 - 1e-9, options.step_yaw_deg))
    yaws = np.where(yaws > math.pi, yaws - 2 * math.pi, yaws)
    x, y, yaw = np.meshgrid(xs, ys, yaws, indexing='ij')
    return np.stack([x.ravel(), y.ravel(), yaw.ravel()], axis=1)


def transform_polygon(polygon: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Place a base-frame polygon (K, 2) at each pose (N, 3): (N, K, 2) in the world."""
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
    polygon = np.asarray(polygon, dtype=float)
    a0, a1 = footprints, np.roll(footprints, -1, axis=1)          # (N, K, 2)
    b0, b1 = polygon, np.roll(polygon, -1, axis=0)                # (L, 2)
    crossing = _segments_cross(a0[:, :, None], a1[:, :, None], b0[None, None], b1[None, None])
    overlap = crossing.any(axis=(1, 2))
    overlap |= points_in_polygon(footprints[:, 0], polygon)
    for n in np.flatnonzero(~overlap):
        overlap[n] = points_in_polygon(polygon[:1], footprints[n])[0]
    return overlap


class FloorFootprint:
    """The floor area a fixture takes: its cloud projected on the floor, rastered and grown."""

    def __init__(self, points: np.ndarray, resolution_m: float, clearance_m: float):
        self.resolution_m = resolution_m
        cells = np.unique(np.floor(points[:, :2] / resolution_m).astype(np.int64), axis=0)
        grow = int(math.ceil(clearance_m / resolution_m))
        offsets = np.array([(i, j) for i in range(-grow, grow + 1) for j in range(-grow, grow + 1)
                            if math.hypot(i, j) * resolution_m <= clearance_m + 1e-9])
        grown = (cells[:, None] + offsets[None]).reshape(-1, 2)
        self.origin = grown.min(axis=0)
        self.grid = np.zeros(grown.max(axis=0) - self.origin + 1, dtype=bool)
        index = grown - self.origin
        self.grid[index[:, 0], index[:, 1]] = True
        self.bounds = np.array([self.origin, self.origin + self.grid.shape]) * resolution_m

    def occupied(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) floor points -> (...) bool: inside the grown footprint."""
        index = np.floor(points / self.resolution_m).astype(np.int64) - self.origin
        inside = np.all((index >= 0) & (index < self.grid.shape), axis=-1)
        result = np.zeros(points.shape[:-1], dtype=bool)
        result[inside] = self.grid[index[inside][:, 0], index[inside][:, 1]]
        return result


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
    samples = _footprint_samples(footprint, fixture.resolution_m)
    free = np.ones(len(poses), dtype=bool)
    # Only footprints whose bounding circle meets the fixture's box need the raster test.
    radius = float(np.max(np.linalg.norm(footprint, axis=1)))
    low, high = fixture.bounds
    gap = np.linalg.norm(np.maximum(np.maximum(low - poses[:, :2], poses[:, :2] - high), 0.0),
                         axis=1)
    near = np.flatnonzero(gap <= radius)
    block = 4096
    for start in range(0, len(near), block):
        rows = near[start:start + block]
        free[rows] = ~fixture.occupied(transform_polygon(samples, poses[rows])).any(axis=1)
    if keep_out:
        outlines = transform_polygon(footprint, poses)
        for polygon in keep_out:
            free &= ~polygons_overlap(outlines, polygon)
    return free


def validate_keep_out(polygons) -> list[np.ndarray]:
    """Turn keep-out polygons into (K, 2) arrays, naming the first bad one."""
    checked = []
    for index, polygon in enumerate(polygons or []):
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
        checked.append(array[:, :2])
    return checked


def default_region(fixture_points: np.ndarray, reach_m: float) -> tuple:
    """Grow the fixture's floor bounding box by the arm's horizontal reach."""
    low, high = fixture_points[:, :2].min(axis=0), fixture_points[:, :2].max(axis=0)
    return (tuple(low - reach_m), tuple(high + reach_m))


def favoured_placements(robot, reachability_map, discs, fixture_points: np.ndarray,
                        options: PlacementOptions = PlacementOptions(), keep_out=(),
                        lift_m: float | None = None, occupancy=None,
                        fixture: FloorFootprint | None = None):
    """
    Filter the candidate grid to the favoured placements and query the map for them.

    :param discs: the :class:`~bpo_ros.core.surface.SurfaceDiscs` to cover.
    :param fixture_points: the fixture's cloud (its floor projection is an obstacle).
    :param keep_out: floor polygons (K, 2) the footprint must not overlap.
    :param lift_m: lift height of the query [m]; None = the level (of six over the lift's
        travel) that reaches most (candidate, disc) pairs of a sample of 150 candidates.
    :param fixture: the fixture's floor footprint, if the caller has it already.
    :returns: the favoured placements and the map's answer for them x the discs.
    :raises InputError: no favoured placement (the fixture is out of reach or the region
        too small); the message gives the counts of each step.
    """
    keep_out = validate_keep_out(keep_out)
    reach = reachability_map.radial_cells * reachability_map.resolution_m + \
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
    near = np.zeros(len(candidates), dtype=bool)
    for start in range(0, len(candidates), 4096):
        gap = np.linalg.norm(mount[start:start + 4096, None] - discs.centres[None, :, :2], axis=-1)
        near[start:start + 4096] = gap.min(axis=1) <= reach
    kept = candidates[free & near]
    stats = {'candidates': int(len(candidates)), 'collision_free': int(free.sum()),
             'near': int((free & near).sum()), 'region': [list(map(float, c)) for c in region]}
    if lift_m is None:
        lift_m = _busiest_lift(robot, reachability_map, discs, kept)
    stats['search_lift_m'] = float(lift_m)
    if len(kept):
        result = reachability_map.query(robot, kept, discs.centres, discs.normals,
                                        lift_heights_m=lift_m, occupancy=occupancy)
        useful = result.reachable.any(axis=1)
    else:
        result, useful = None, np.zeros(0, dtype=bool)
    stats['favoured'] = int(useful.sum())
    if not useful.any():
        raise NoFavouredPlacementError(
            f'no favoured base placement: {stats["candidates"]} candidates in region '
            f'{stats["region"]}, {stats["collision_free"]} collision-free, {stats["near"]} '
            'within reach, none reaches a disc (fixture out of reach or region too small)')
    favoured = FavouredPlacements(poses=kept[useful], stats=stats)
    return favoured, _select_rows(result, useful)


def _busiest_lift(robot, reachability_map, discs, candidates: np.ndarray) -> float:
    low, high = robot.lift_limits_m
    if high <= low or not len(candidates):
        return low
    # A fixed stride through the candidates: deterministic and spread over the region.
    sample = candidates[np.linspace(0, len(candidates) - 1, min(150, len(candidates))).astype(int)]
    levels = np.linspace(low, high, 6)
    counts = [reachability_map.query(robot, sample, discs.centres, discs.normals,
                                     lift_heights_m=level).reachable.sum() for level in levels]
    return float(levels[int(np.argmax(counts))])


def _select_rows(result, rows: np.ndarray):
    return replace(result, reachable=result.reachable[rows],
                   manipulability=result.manipulability[rows],
                   config_index=result.config_index[rows],
                   first_joint_rad=result.first_joint_rad[rows],
                   approach_angle_deg=result.approach_angle_deg[rows])
