"""
Scale-Like Discs (SLDs, the paper's section III-B): a surface as small flat discs.

A point cloud of the fixture is cleaned (non-finite points dropped, region of interest and
exclusion boxes applied, statistical outliers removed), thinned, and covered by disc
centres on a grid of pitch ``radius * sqrt(2)`` (so that discs of ``radius`` leave no gap
on a flat patch). Each disc's normal is fitted to its neighbourhood and oriented out of
the fixture; its area is the share of the surface closest to it.
"""

from dataclasses import dataclass, field, replace
import math
from pathlib import Path

from bpo_ros.core.errors import CloudError, ConfigurationError
import numpy as np
import open3d as o3d

#: Points kept after the first thinning: bounds memory and time for huge clouds.
_MAX_WORKING_POINTS = 400_000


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
                array = np.asarray(box, dtype=float)
                if array.shape != (2, 3) or not np.all(array[0] <= array[1]):
                    raise ConfigurationError(
                        f'{name} box {box!r}; expected [[xmin, ymin, zmin], [xmax, ymax, zmax]]')
        if not isinstance(self.min_points, int) or self.min_points < 3:
            raise ConfigurationError(f'min_points = {self.min_points!r}; expected >= 3')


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


def _in_box(points: np.ndarray, box) -> np.ndarray:
    low, high = np.asarray(box, dtype=float)
    return np.all((points >= low) & (points <= high), axis=1)


def clean_cloud(points: np.ndarray, options: SurfaceOptions) -> tuple[np.ndarray, dict]:
    """
    Drop non-finite points, apply the region of interest and exclusions, remove outliers.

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
    points = points[np.all(np.isfinite(points), axis=1)]
    stats['finite_points'] = int(len(points))
    if len(points) == 0:
        raise CloudError(f'the cloud has no finite point (all {stats["input_points"]} are '
                         'NaN or infinite)')
    if options.region_of_interest is not None:
        points = points[_in_box(points, options.region_of_interest)]
    for box in options.exclusion_boxes:
        points = points[~_in_box(points, box)]
    stats['points_in_region'] = int(len(points))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    spacing = options.disc_radius_m / 4.0
    if len(points) > _MAX_WORKING_POINTS:
        # Much denser than the discs need: thin first, at a quarter of the disc radius.
        cloud = cloud.voxel_down_sample(spacing)
    stats['thinned_points'] = int(len(cloud.points))
    if len(cloud.points) < options.min_points:
        raise CloudError(
            f'the cloud has {len(cloud.points)} usable points after cleaning (of '
            f'{stats["input_points"]}); expected at least {options.min_points}')
    if options.outlier_neighbours > 0 and len(cloud.points) > options.outlier_neighbours:
        cloud, _ = cloud.remove_statistical_outlier(options.outlier_neighbours,
                                                    options.outlier_std_ratio)
    stats['inlier_points'] = int(len(cloud.points))
    kept = np.asarray(cloud.points)
    if len(kept) < options.min_points:
        raise CloudError(f'the cloud has {len(kept)} points after outlier removal; expected '
                         f'at least {options.min_points}')
    return kept, stats


def fit_slds(points: np.ndarray, options: SurfaceOptions = SurfaceOptions()) -> SurfaceDiscs:
    """
    Approximate the surface sampled by ``points`` with discs of ``options.disc_radius_m``.

    :param points: (N, 3) cloud in the planning frame [m]; NaN rows are dropped.
    :raises InputError: empty or too small a cloud, a degenerate (line-like) surface.
    """
    kept, stats = clean_cloud(points, options)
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
    tree = o3d.geometry.KDTreeFlann(cloud)

    # Snap each centre to the nearest surface point (a voxel average can float off a
    # curved or stepped surface), then fit its normal to the points within the radius.
    hint = np.asarray(options.normal_hint, dtype=float)
    hint /= np.linalg.norm(hint)
    normals = np.empty_like(centres)
    keep = np.ones(len(centres), dtype=bool)
    for i, centre in enumerate(centres):
        _, nearest, _ = tree.search_knn_vector_3d(centre, 1)
        centres[i] = kept[nearest[0]]
        count, neighbours, _ = tree.search_radius_vector_3d(centres[i], radius)
        if count < 5:
            keep[i] = False     # an isolated speck, not a surface patch
            continue
        patch = kept[np.asarray(neighbours)]
        normal = np.linalg.svd(patch - patch.mean(axis=0))[2][2]
        normals[i] = normal if normal @ hint >= 0 else -normal
    centres, normals = centres[keep], normals[keep]
    if len(centres) == 0:
        raise CloudError('no surface patch has enough points for a disc; the cloud is too '
                         f'sparse for discs of radius {radius} m')

    # Area: the share of the (uniformly thinned) surface points closest to each disc.
    thinned = np.asarray(cloud.voxel_down_sample(radius / 4.0).points)
    owner = _nearest(centres, thinned)
    counts = np.bincount(owner, minlength=len(centres)).astype(float)
    total_area = pitch * pitch * len(centres)
    areas = total_area * counts / max(counts.sum(), 1.0)
    stats['discs'] = int(len(centres))
    return SurfaceDiscs(centres=centres, normals=normals,
                        radii=np.full(len(centres), radius), areas=areas, stats=stats)


def _nearest(centres: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Index of the nearest centre of each point, in blocks of a bounded size."""
    owner = np.empty(len(points), dtype=np.int64)
    block = max(1, 4_000_000 // max(len(centres), 1))
    squared = np.sum(centres ** 2, axis=1)
    for start in range(0, len(points), block):
        part = points[start:start + block]
        owner[start:start + block] = np.argmin(squared[None, :] - 2.0 * part @ centres.T, axis=1)
    return owner


def fixture_points(points: np.ndarray, options: SurfaceOptions = SurfaceOptions()) -> np.ndarray:
    """
    Return the whole fixture as obstacle points: finite, thinned, outliers removed.

    Unlike the surface to cover, nothing is left out by region or exclusion box: the
    insides of basins are still part of the fixture the robot must not hit.
    """
    return clean_cloud(points, replace(options, region_of_interest=None, exclusion_boxes=(),
                                       min_points=3))[0]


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
