"""
Scale-Like Discs (SLDs, the paper's section III-B): a surface as small flat discs.

A point cloud of the fixture is cleaned (non-finite points dropped, region of interest and
exclusion boxes applied, statistical outliers removed), thinned, and covered by disc
centres on a grid of pitch ``radius * sqrt(2)`` (so that discs of ``radius`` leave no gap
on a flat patch). Each disc's normal is fitted to its neighbourhood and oriented out of
the fixture; its area is the share of the surface closest to it. Reading, checking and
thinning the cloud and finding the fixture's cluster are :mod:`~bpo_ros.core.point_cloud`'s.
"""

from dataclasses import dataclass, field
import math

from bpo_ros.core.errors import check_cancelled, CloudError, ConfigurationError
# The cloud's reading and checks were this module's: importers from here keep working.
from bpo_ros.core.point_cloud import check_cloud, check_fixture_extent, in_box  # noqa: F401
from bpo_ros.core.point_cloud import largest_cluster, load_cloud, MAX_COORDINATE_M  # noqa: F401
from bpo_ros.core.point_cloud import voxel_means  # noqa: F401
import numpy as np
import open3d as o3d

#: Points kept after the first thinning: bounds memory and time for huge clouds.
_MAX_WORKING_POINTS = 400_000
#: Discs fitted between two looks at the cancel flag.
_BLOCK_DISCS = 8
#: Points this far around the fixture's box [m] are kept as obstacles: a robot within
#: reach of the fixture (reference robot: 1.25 m from its arm mount, a 0.4 m base radius,
#: a 1.1 m arm) cannot touch anything farther. Points beyond it are ignored.
OBSTACLE_MARGIN_M = 3.0


@dataclass(frozen=True)
class SurfaceOptions:
    """How to turn a cloud into discs."""

    #: Disc radius [m] (paper: 0.04).
    disc_radius_m: float = 0.04
    #: Keep only points inside this axis-aligned box [[xmin, ymin, zmin], [xmax, ymax,
    #: zmax]] [m]; None = everywhere.
    region_of_interest: tuple | None = None
    #: Drop points inside any of these boxes (same form), e.g. the insides of basins.
    exclusion_boxes: tuple = ()
    #: Statistical outlier removal: neighbours considered, and the spread (in standard
    #: deviations of the mean neighbour distance) beyond which a point is dropped.
    outlier_neighbours: int = 16
    outlier_std_ratio: float = 2.5
    #: Normals are turned to point towards this side (unit vector, world frame): up for
    #: counters and tables; towards the robot for walls.
    normal_hint: tuple = (0.0, 0.0, 1.0)
    #: Fewest points a usable cloud has after cleaning.
    min_points: int = 50

    def __post_init__(self):
        if not (isinstance(self.disc_radius_m, (int, float)) and
                math.isfinite(self.disc_radius_m) and 0.005 <= self.disc_radius_m <= 0.5):
            raise ConfigurationError(
                f'disc_radius_m = {self.disc_radius_m!r}; expected a number in [0.005, 0.5] m')
        hint = np.asarray(self.normal_hint, dtype=float)
        if hint.shape != (3,) or not np.all(np.isfinite(hint)) or np.linalg.norm(hint) < 1e-9:
            raise ConfigurationError(
                f'normal_hint = {self.normal_hint!r}; expected a non-zero [x, y, z]')
        for name, boxes in (('region_of_interest', [self.region_of_interest]
                             if self.region_of_interest is not None else []),
                            ('exclusion_boxes', list(self.exclusion_boxes))):
            for box in boxes:
                try:
                    array = np.asarray(box, dtype=float)
                except (TypeError, ValueError):
                    array = np.zeros(0)
                if array.shape != (2, 3) or not np.all(array[0] <= array[1]):
                    raise ConfigurationError(
                        f'{name} box {box!r}; expected [[xmin, ymin, zmin], [xmax, ymax, zmax]]')
                if not np.all(np.abs(array) <= MAX_COORDINATE_M):
                    raise ConfigurationError(
                        f'surface.{name} box {box!r} has a bound beyond {MAX_COORDINATE_M:g} m '
                        f'(or not finite); expected finite numbers within '
                        f'+-{MAX_COORDINATE_M:g} m')
        if not isinstance(self.min_points, int) or self.min_points < 3:
            raise ConfigurationError(f'min_points = {self.min_points!r}; expected >= 3')
        # open3d counts each point among its own nearest neighbours: with one, every
        # point's mean distance is 0 and the removal drops the whole cloud.
        if isinstance(self.outlier_neighbours, bool) or \
                not isinstance(self.outlier_neighbours, int) or \
                not (self.outlier_neighbours == 0 or 2 <= self.outlier_neighbours <= 200):
            raise ConfigurationError(
                f'surface.outlier_neighbours = {self.outlier_neighbours!r}; expected 0 (no '
                'outlier removal) or 2 to 200 (open3d counts a point as its own neighbour: '
                'with 1, every point would be dropped)')


@dataclass(frozen=True)
class SurfaceDiscs:
    """M discs: centres (M, 3) [m], unit normals (M, 3), radii (M,) [m], areas (M,) [m^2]."""

    centres: np.ndarray
    normals: np.ndarray
    radii: np.ndarray
    areas: np.ndarray
    #: Counts at each cleaning step, for reports.
    stats: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.centres)

    @property
    def pitch_m(self) -> float:
        """Spacing of neighbouring disc centres [m]."""
        return float(self.radii.max(initial=0.0)) * math.sqrt(2.0)


def clean_cloud(points: np.ndarray, options: SurfaceOptions,
                cancelled=None) -> tuple[np.ndarray, dict]:
    """
    Drop non-finite points, apply the region of interest and exclusions, remove outliers.

    :param cancelled: returns True to stop (:func:`~bpo_ros.core.errors.check_cancelled`,
        between blocks of a huge cloud and between the steps).
    :returns: the kept points (K, 3) and counts per step.
    """
    try:
        points = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise CloudError('the cloud must be an array of numbers') from None
    if points.ndim != 2 or points.shape[1] != 3:
        raise CloudError(f'the cloud has shape {points.shape}; expected N x 3 (x, y, z)')
    stats = {'input_points': int(len(points))}
    if len(points) == 0:
        raise CloudError('the cloud is empty')
    points = check_cloud(points, cancelled)
    stats['finite_points'] = int(len(points))
    points = _in_region(points, options, cancelled)
    stats['points_in_region'] = int(len(points))
    cloud = _thinned(points, options, cancelled)
    stats['thinned_points'] = int(len(cloud.points))
    if len(cloud.points) < options.min_points:
        raise CloudError(
            f'the cloud has {len(cloud.points)} usable points after cleaning (of '
            f'{stats["input_points"]}); expected at least {options.min_points}')
    thinned = np.asarray(cloud.points)
    fixture = largest_cluster(thinned)
    stats['fixture_points'] = int(fixture.sum())
    if not fixture.all():
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(thinned[fixture]))
    check_fixture_extent(np.asarray(cloud.points))
    if len(cloud.points) < options.min_points:
        raise CloudError(
            f'the fixture (the largest connected part of the cloud) has {len(cloud.points)} '
            f'points; expected at least {options.min_points}')
    check_cancelled(cancelled, 'the cleaning of the cloud')
    if options.outlier_neighbours > 0 and len(cloud.points) > options.outlier_neighbours:
        cloud, _ = cloud.remove_statistical_outlier(options.outlier_neighbours,
                                                    options.outlier_std_ratio)
    stats['inlier_points'] = int(len(cloud.points))
    kept = np.asarray(cloud.points)
    if len(kept) < options.min_points:
        raise CloudError(f'the cloud has {len(kept)} points after outlier removal; expected '
                         f'at least {options.min_points}')
    return kept, stats


def _in_region(points: np.ndarray, options: SurfaceOptions, cancelled=None) -> np.ndarray:
    if options.region_of_interest is not None:
        points = points[in_box(points, options.region_of_interest, cancelled)]
    for box in options.exclusion_boxes:
        points = points[~in_box(points, box, cancelled)]
    return points


def _thinned(points: np.ndarray, options: SurfaceOptions,
             cancelled=None) -> o3d.geometry.PointCloud:
    if len(points) > _MAX_WORKING_POINTS:
        # Much denser than the discs need: thin first, at a quarter of the disc radius.
        points = voxel_means(points, options.disc_radius_m / 4.0, cancelled)
    if not points.flags.writeable:
        # open3d's vector takes a writeable array only (a caller's frozen cloud, a view).
        points = points.copy()
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))


def fit_slds(points: np.ndarray, options: SurfaceOptions = SurfaceOptions(),
             cancelled=None) -> SurfaceDiscs:
    """
    Approximate the surface sampled by ``points`` with discs of ``options.disc_radius_m``.

    :param points: (N, 3) cloud in the planning frame [m]; NaN rows are dropped.
    :param cancelled: returns True to stop: :class:`~bpo_ros.core.errors.PlanningCancelled`
        is raised within a block of work (rows of a huge cloud, discs, area points).
    :raises InputError: empty or too small a cloud, a degenerate (line-like) surface.
    """
    kept, stats = clean_cloud(points, options, cancelled)
    check_cancelled(cancelled, 'the fit of the surface discs')
    radius = options.disc_radius_m
    centroid = kept.mean(axis=0)
    _, singular, axes = np.linalg.svd(kept - centroid, full_matrices=False)
    extent = singular / math.sqrt(len(kept))
    if extent[1] < 0.25 * radius:
        raise CloudError(
            f'the surface is degenerate: it spreads {extent[0]:.3f} m one way but only '
            f'{extent[1]:.4f} m across (standard deviations); expected a surface at least '
            f'{radius:.3f} m wide, not a line')

    pitch = radius * math.sqrt(2.0)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(kept))
    # The grid is laid in the cloud's principal axes: on a tilted plane, axis-aligned
    # voxels would cut a staircase and hold a third more discs than the surface needs.
    aligned = o3d.geometry.PointCloud(o3d.utility.Vector3dVector((kept - centroid) @ axes.T))
    centres = np.asarray(aligned.voxel_down_sample(pitch).points) @ axes + centroid
    centres, normals = _snapped_with_normals(centres, kept, cloud, radius,
                                             options.normal_hint, cancelled)
    if len(centres) == 0:
        raise CloudError('no surface patch has enough points for a disc; the cloud is too '
                         f'sparse for discs of radius {radius} m')

    # Area: the share of the (uniformly thinned) surface points closest to each disc.
    check_cancelled(cancelled, 'the fit of the surface discs')
    thinned = np.asarray(cloud.voxel_down_sample(radius / 4.0).points)
    owner = _nearest(centres, thinned, cancelled)
    counts = np.bincount(owner, minlength=len(centres)).astype(float)
    total_area = pitch * pitch * len(centres)
    areas = total_area * counts / max(counts.sum(), 1.0)
    stats['discs'] = int(len(centres))
    return SurfaceDiscs(centres=centres, normals=normals,
                        radii=np.full(len(centres), radius), areas=areas, stats=stats)


def _snapped_with_normals(centres: np.ndarray, kept: np.ndarray, cloud, radius: float,
                          normal_hint, cancelled=None) -> tuple[np.ndarray, np.ndarray]:
    """
    Snap each centre to its nearest surface point, fit its normal to the points around it.

    A voxel average can float off a curved or stepped surface, hence the snap. Centres
    with fewer than 5 points within ``radius`` (isolated specks) are dropped. Normals
    point to the side of ``normal_hint``.
    """
    tree = o3d.geometry.KDTreeFlann(cloud)
    hint = np.asarray(normal_hint, dtype=float)
    hint /= np.linalg.norm(hint)
    normals = np.empty_like(centres)
    keep = np.ones(len(centres), dtype=bool)
    for i, centre in enumerate(centres):
        if i % _BLOCK_DISCS == 0:
            check_cancelled(cancelled, 'the fit of the surface discs')
        _, nearest, _ = tree.search_knn_vector_3d(centre, 1)
        centres[i] = kept[nearest[0]]
        count, neighbours, _ = tree.search_radius_vector_3d(centres[i], radius)
        if count < 5:
            keep[i] = False
            continue
        patch = kept[np.asarray(neighbours)]
        # full_matrices=False: the full U of a dense patch (k x k) took 25 ms per disc.
        normal = np.linalg.svd(patch - patch.mean(axis=0), full_matrices=False)[2][2]
        normals[i] = normal if normal @ hint >= 0 else -normal
    return centres[keep], normals[keep]


def _nearest(centres: np.ndarray, points: np.ndarray, cancelled=None) -> np.ndarray:
    """Index of the nearest centre of each point, in blocks of a bounded size."""
    owner = np.empty(len(points), dtype=np.int64)
    block = max(1, 4_000_000 // max(len(centres), 1))
    squared = np.sum(centres ** 2, axis=1)
    for start in range(0, len(points), block):
        check_cancelled(cancelled, 'the areas of the surface discs')
        part = points[start:start + block]
        owner[start:start + block] = np.argmin(squared[None, :] - 2.0 * part @ centres.T, axis=1)
    return owner


def fixture_points(points: np.ndarray, options: SurfaceOptions = SurfaceOptions(),
                   cancelled=None) -> np.ndarray:
    """
    Return the whole fixture as obstacle points: finite, thinned, outliers removed.

    Unlike the surface to cover, nothing is left out by region or exclusion box: the
    insides of basins are still part of the fixture the robot must not hit. Around the
    surface's fixture (its largest connected part, as :func:`fit_slds` finds it), every
    point within :data:`OBSTACLE_MARGIN_M` is kept, connected or not; farther points
    cannot touch a robot in reach of the fixture and are left out, so that they size
    nothing. ``cancelled``: as for :func:`fit_slds`.
    """
    points = check_cloud(np.asarray(points, dtype=np.float64).reshape(-1, 3), cancelled)
    surface = np.asarray(_thinned(_in_region(points, options, cancelled), options,
                                  cancelled).points)
    if len(surface):
        fixture = surface[largest_cluster(surface)]
        check_fixture_extent(fixture)
        low = fixture.min(axis=0) - OBSTACLE_MARGIN_M
        high = fixture.max(axis=0) + OBSTACLE_MARGIN_M
        inside = in_box(points, (low, high), cancelled)
        points = points if inside.all() else points[inside]
    cloud = _thinned(points, options, cancelled)
    check_cancelled(cancelled, 'the cleaning of the obstacle points')
    if options.outlier_neighbours > 0 and len(cloud.points) > options.outlier_neighbours:
        cloud, _ = cloud.remove_statistical_outlier(options.outlier_neighbours,
                                                    options.outlier_std_ratio)
    kept = np.asarray(cloud.points)
    if len(kept) < 3:
        raise CloudError(f'the fixture has {len(kept)} points after cleaning; expected at '
                         'least 3')
    return kept
