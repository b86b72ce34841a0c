"""Surface discs on synthetic clouds of known geometry."""

import math
import subprocess
import sys
import time

from bpo_ros.core.errors import CloudError, ConfigurationError, PlanningCancelled
from bpo_ros.core.surface import fit_slds, fixture_points, load_cloud, SurfaceOptions
from bpo_ros.core.surface import voxel_means
import numpy as np
import open3d as o3d
import pytest

from .conftest import by_rows, cancel_looks


def plane(width, depth, spacing=0.01, tilt_deg=0.0, noise=0.002, seed=0):
    """Make a rectangle in the xy plane turned by ``tilt_deg`` about x, with range noise."""
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.arange(0, width, spacing), np.arange(0, depth, spacing))
    points = np.column_stack([xs.ravel(), ys.ravel(), rng.normal(0, noise, xs.size)])
    tilt = math.radians(tilt_deg)
    rotation = np.array([[1, 0, 0], [0, math.cos(tilt), -math.sin(tilt)],
                         [0, math.sin(tilt), math.cos(tilt)]])
    return points @ rotation.T + [0.0, 0.0, 0.8], rotation[:, 2]


@pytest.mark.parametrize('tilt_deg', [0.0, 30.0, 60.0])
def test_discs_cover_a_plane_with_its_normal(tilt_deg):
    points, normal = plane(1.0, 0.6, tilt_deg=tilt_deg)
    discs = fit_slds(points, SurfaceOptions(disc_radius_m=0.04, normal_hint=(0, -0.3, 1)))
    pitch = 0.04 * math.sqrt(2)
    expected = math.ceil(1.0 / pitch) * math.ceil(0.6 / pitch)
    assert 0.85 * expected <= len(discs) <= 1.25 * expected
    angles = np.degrees(np.arccos(np.clip(discs.normals @ normal, -1, 1)))
    assert np.percentile(angles, 95) < 5.0
    assert abs(discs.areas.sum() - 0.6) < 0.1
    # Coverage: every surface point lies within a disc radius of some centre.
    gaps = np.min(np.linalg.norm(points[::7, None] - discs.centres[None], axis=-1), axis=1)
    assert np.percentile(gaps, 99) <= 0.045


def test_region_of_interest_and_exclusion_boxes():
    points, _ = plane(1.0, 1.0)
    everything = fit_slds(points)
    roi = fit_slds(points, SurfaceOptions(region_of_interest=((0, 0, 0), (0.5, 1.0, 1.0))))
    hole = fit_slds(points, SurfaceOptions(exclusion_boxes=(((0.3, 0.3, 0), (0.7, 0.7, 1)),)))
    assert np.all(roi.centres[:, 0] <= 0.5) and len(roi) < 0.6 * len(everything)
    inside = np.all((hole.centres[:, :2] > 0.32) & (hole.centres[:, :2] < 0.68), axis=1)
    assert not inside.any() and len(hole) < len(everything)


def test_outliers_are_removed():
    points, _ = plane(0.6, 0.6)
    speckle = np.random.default_rng(1).uniform([0, 0, 1.2], [0.6, 0.6, 1.6], (30, 3))
    discs = fit_slds(np.vstack([points, speckle]))
    assert discs.centres[:, 2].max() < 0.82


def test_nan_points_are_dropped_and_counted():
    points, _ = plane(0.5, 0.5)
    points[::10] = np.nan
    discs = fit_slds(points)
    assert discs.stats['finite_points'] == len(points) - len(points[::10])
    assert len(discs) > 20


@pytest.mark.parametrize('points, message', [
    (np.empty((0, 3)), 'the cloud is empty'),
    (np.full((100, 3), np.nan), 'no finite point'),
    (np.random.default_rng(0).uniform(0, 1, (20, 3)), 'usable points after cleaning'),
    (np.column_stack([np.linspace(0, 1, 500), np.zeros(500), np.zeros(500)]), 'degenerate'),
    (np.zeros((10, 2)), 'expected N x 3'),
])
def test_bad_clouds_are_named(points, message):
    with pytest.raises(CloudError, match=message):
        fit_slds(points)


@pytest.mark.parametrize('options, message', [
    ({'disc_radius_m': 0.0}, 'disc_radius_m = 0.0'),
    ({'normal_hint': (0, 0, 0)}, 'normal_hint'),
    ({'exclusion_boxes': (((1, 0, 0), (0, 1, 1)),)}, 'exclusion_boxes box'),
])
def test_bad_options_are_named(options, message):
    with pytest.raises(ConfigurationError, match=message):
        SurfaceOptions(**options)


def test_cloud_files_round_trip(tmp_path):
    points, _ = plane(0.3, 0.3)
    np.save(tmp_path / 'cloud.npy', points)
    assert np.allclose(load_cloud(tmp_path / 'cloud.npy'), points)
    with pytest.raises(CloudError, match='unknown format'):
        (tmp_path / 'cloud.txt').write_text('1 2 3')
        load_cloud(tmp_path / 'cloud.txt')
    with pytest.raises(CloudError, match='does not exist'):
        load_cloud(tmp_path / 'missing.ply')


HUGE = """
import resource, numpy as np
from bpo_ros.core.surface import fit_slds
rng = np.random.default_rng(0)
points = np.column_stack([rng.uniform(0, 2, 10_000_000), rng.uniform(0, 1, 10_000_000),
                          rng.normal(0.8, 0.002, 10_000_000)])
discs = fit_slds(points)
print(len(discs), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


@pytest.mark.slow
def test_a_ten_million_point_cloud_is_thinned_within_two_gigabytes():
    out = subprocess.run([sys.executable, '-c', HUGE], check=True, capture_output=True,
                         text=True).stdout.split()
    discs, peak_kib = int(out[0]), int(out[1])
    assert 500 < discs < 800          # 2 m x 1 m at a 5.7 cm pitch: about 36 x 18
    assert peak_kib < 2 * 1024 * 1024, f'peak memory {peak_kib / 1024:.0f} MiB'


@pytest.mark.parametrize('scale, voxel_m', [(1.0, 0.01), (1.0, 0.003), (30.0, 0.0125),
                                            (18_000.0, 0.00125)])   # keys up to 1e15
def test_voxel_means_are_open3d_voxel_down_sample(scale, voxel_m):
    rng = np.random.default_rng(3)
    # Two blocks of rows (bpo_ros.core.point_cloud._BLOCK_POINTS): voxels merged across them.
    points = rng.uniform(-0.5, 0.5, (700_000, 3)) * [scale, 0.6 * scale, 0.01]
    points[:1000] = points[0]        # a crowded voxel
    theirs = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    theirs = np.asarray(theirs.voxel_down_sample(voxel_m).points)
    mine = voxel_means(points, voxel_m)
    assert mine.shape == theirs.shape
    assert np.abs(by_rows(mine) - by_rows(theirs)).max() < 1e-9


def huge_table(count=3_000_000):
    rng = np.random.default_rng(1)
    return np.column_stack([rng.uniform(-0.5, 0.5, count), rng.uniform(-0.3, 0.3, count),
                            0.75 + rng.normal(0, 0.002, count)])


@pytest.mark.parametrize('function', [fit_slds, fixture_points])
def test_a_huge_cloud_looks_at_the_cancel_flag_within_a_block(function):
    points = huge_table()
    # This thread's CPU time: the shared machine's load stretches wall time, not this.
    looks = []

    def cancelled():
        looks.append(time.thread_time())
        return False
    started = time.thread_time()
    function(points, SurfaceOptions(), cancelled)
    times = [started, *looks, time.thread_time()]
    whole, gaps = times[-1] - started, np.diff(times)
    # A block of rows is a fifteenth of the work or less (the check, the thinning, the box
    # of the obstacles: 6 blocks each). Measured: 0.8 s in all, 0.07 s between two looks.
    assert gaps.max() < max(0.2, whole / 5), (
        f'{len(looks)} looks in {whole:.2f} s of CPU; {gaps.max():.2f} s without one, from '
        f'{times[int(np.argmax(gaps))] - started:.2f} s')

    # A cancel a third of the way in: the next look raises.
    started = time.thread_time()
    with pytest.raises(PlanningCancelled, match='cancelled during the'):
        function(points, SurfaceOptions(), lambda: time.thread_time() > started + whole / 3)
    assert time.thread_time() - started < whole / 3 + max(0.2, whole / 5)


def test_a_read_only_cloud_is_accepted_and_left_as_it_is(small_table):
    # The pipeline and the node hand over frozen arrays (views of a message's buffer).
    points = np.array(small_table, dtype=np.float64)
    points.flags.writeable = False
    before = points.copy()
    discs = fit_slds(points)
    obstacles = fixture_points(points)
    assert len(discs.centres) > 10 and len(obstacles) > 100
    assert np.array_equal(points, before)


def test_disc_areas_are_the_surface_they_stand_for_not_the_points():
    # A 1 m x 0.6 m plane sampled four times as densely on its left half as on its right,
    # 500 000 points: more than the working points, so thinned first to voxel means of a
    # quarter radius, denser than the points on both halves. Each half is 0.3 m^2 of
    # surface, each interior disc a pitch squared of it. (A cloud of fewer points is not
    # thinned first, and the statistical outlier removal then drops points where the cloud
    # is sparser than on average: not tested here.)
    rng = np.random.default_rng(3)
    left = np.column_stack([rng.uniform(0.0, 0.5, 400000), rng.uniform(0.0, 0.6, 400000)])
    right = np.column_stack([rng.uniform(0.5, 1.0, 100000), rng.uniform(0.0, 0.6, 100000)])
    flat = np.vstack([left, right])
    points = np.column_stack([flat, np.full(len(flat), 0.8)])
    radius = 0.03
    discs = fit_slds(points, SurfaceOptions(disc_radius_m=radius))
    pitch = radius * math.sqrt(2.0)
    assert discs.areas.sum() == pytest.approx(pitch * pitch * len(discs))
    # The total is a pitch squared a disc (the border discs' cells stick out of the
    # surface); the halves share it as their surfaces do, not as their points.
    on_left = discs.centres[:, 0] < 0.5
    assert discs.areas[on_left].sum() == pytest.approx(discs.areas[~on_left].sum(), rel=0.05)
    interior = np.all((discs.centres[:, :2] > [pitch, pitch]) &
                      (discs.centres[:, :2] < [1.0 - pitch, 0.6 - pitch]), axis=1)
    assert interior.sum() > 0.5 * len(discs)
    assert np.median(discs.areas[interior]) == pytest.approx(pitch * pitch, rel=0.1)
    # Each disc's area is its share of the surface nearest to it: on a fine uniform grid
    # of the plane, the cells nearest each centre.
    xs, ys = np.meshgrid(np.arange(0.0025, 1.0, 0.005), np.arange(0.0025, 0.6, 0.005))
    cells = np.column_stack([xs.ravel(), ys.ravel()])
    nearest = np.argmin(np.linalg.norm(cells[:, None] - discs.centres[None, :, :2], axis=-1),
                        axis=1)
    share = np.bincount(nearest, minlength=len(discs)) / len(cells)
    assert np.abs(discs.areas / discs.areas.sum() - share).max() < 0.35 * pitch * pitch / 0.6


def grid_plane(width, depth, spacing, height=0.8):
    """Make a noiseless grid of points on z = height."""
    xs, ys = np.meshgrid(np.arange(0.0, width + 1e-9, spacing),
                         np.arange(0.0, depth + 1e-9, spacing))
    return np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, height)])


def test_disc_centres_are_surface_points_a_pitch_apart():
    points = grid_plane(0.8, 0.5, 0.01)
    radius = 0.04
    discs = fit_slds(points, SurfaceOptions(disc_radius_m=radius, outlier_neighbours=0))
    # Snapped: each centre is one of the cloud's points (no voxel means below 400 000).
    matches = np.all(np.abs(discs.centres[:, None, :] - points[None, :, :]) < 1e-12, axis=2)
    assert np.all(matches.sum(axis=1) == 1)
    # On the pitch's grid: the nearest other centre is a pitch away, to a grid step.
    gaps = np.linalg.norm(discs.centres[:, None] - discs.centres[None], axis=-1)
    np.fill_diagonal(gaps, np.inf)
    pitch = radius * math.sqrt(2.0)
    assert np.median(gaps.min(axis=1)) == pytest.approx(pitch, abs=0.011)
    assert gaps.min() > 0.5 * pitch
    # As many as the pitch's cells of the plane.
    cells = math.ceil(0.8 / pitch + 1e-9) * math.ceil(0.5 / pitch + 1e-9)
    assert 0.8 * cells <= len(discs) <= 1.2 * cells
    assert np.array_equal(discs.radii, np.full(len(discs), radius))
    assert discs.pitch_m == pytest.approx(pitch)
    # Every point of the plane is within a radius of a centre, to a grid step.
    assert np.min(np.linalg.norm(points[:, None] - discs.centres[None], axis=-1),
                  axis=1).max() <= radius + 0.011


@pytest.mark.parametrize('hint', [(0.0, -1.0, 0.2), (0.0, 1.0, 0.0), (0.3, -1.0, -0.5)])
def test_normals_are_unit_and_turned_to_the_hint_s_side(hint):
    # A wall in the xz plane at y = 1: its normals are +-y, on the hint's side.
    xs, zs = np.meshgrid(np.arange(0.0, 0.6, 0.01), np.arange(0.5, 1.0, 0.01))
    wall = np.column_stack([xs.ravel(), np.full(xs.size, 1.0), zs.ravel()])
    discs = fit_slds(wall, SurfaceOptions(normal_hint=hint))
    assert np.allclose(np.linalg.norm(discs.normals, axis=1), 1.0)
    side = math.copysign(1.0, hint[1])
    assert np.allclose(discs.normals, [0.0, side, 0.0], atol=1e-9)


def test_a_disc_needs_five_points_within_its_radius():
    # A 3 cm grid: with discs of 4 cm, a point and its four nearest neighbours (the
    # diagonal ones are 4.2 cm away), five, are within a radius of every inner centre.
    discs = fit_slds(grid_plane(0.6, 0.6, 0.03), SurfaceOptions(outlier_neighbours=0))
    assert len(discs) > 20
    # Border and corner points have 4 and 3: the discs snapped there are dropped.
    assert np.all((discs.centres[:, :2] > 0.01) & (discs.centres[:, :2] < 0.59))
    # A 4.5 cm grid has one point within a radius of any point: no disc at all.
    with pytest.raises(CloudError, match='no surface patch has enough points for a disc; '
                                         'the cloud is too sparse for discs of radius 0.04 m'):
        fit_slds(grid_plane(0.9, 0.9, 0.045), SurfaceOptions(outlier_neighbours=0))


@pytest.mark.parametrize('width, degenerate', [(0.03, True), (0.04, False)])
def test_a_surface_narrower_than_a_quarter_radius_is_degenerate(width, degenerate):
    # A strip of uniform width w spreads w / sqrt(12) across: 8.7 mm and 11.5 mm against
    # the bound of a quarter of the 4 cm radius (10 mm).
    rng = np.random.default_rng(1)
    strip = np.column_stack([rng.uniform(0, 1.0, 20000), rng.uniform(0, width, 20000),
                             np.full(20000, 0.8)])
    options = SurfaceOptions(outlier_neighbours=0)
    if degenerate:
        with pytest.raises(CloudError, match=r'the surface is degenerate: it spreads 0\.2\d\d m '
                                             r'one way but only 0\.008\d m across'):
            fit_slds(strip, options)
    else:
        assert len(fit_slds(strip, options)) > 10


def test_the_cleaning_steps_are_counted():
    points, _ = plane(0.6, 0.5, noise=0.0)
    rng = np.random.default_rng(4)
    far = rng.uniform(5.0, 5.2, (40, 3))                         # another cluster
    speck = np.array([[0.3, 0.25, 0.9]])                         # an outlier above it
    cloud = np.vstack([points, far, speck, np.full((7, 3), np.nan)])
    options = SurfaceOptions(exclusion_boxes=(((0.0, 0.0, 0.0), (0.1, 0.5, 1.0)),))
    discs = fit_slds(cloud, options)
    stats = discs.stats
    excluded = int(np.sum(points[:, 0] <= 0.1))
    assert stats['input_points'] == len(cloud)
    assert stats['finite_points'] == len(cloud) - 7
    assert stats['points_in_region'] == len(cloud) - 7 - excluded
    assert stats['thinned_points'] == stats['points_in_region']          # not thinned
    assert stats['fixture_points'] == stats['points_in_region'] - 40
    assert stats['inlier_points'] < stats['fixture_points']
    assert stats['discs'] == len(discs)
    assert discs.centres[:, 0].min() > 0.1 and discs.centres[:, 2].max() < 0.81


@pytest.mark.parametrize('options, message', [
    ({'disc_radius_m': 0.0049}, r'disc_radius_m = 0\.0049; expected a number in \[0\.005, 0\.5\]'),
    ({'disc_radius_m': 0.51}, 'disc_radius_m = 0.51'),
    ({'disc_radius_m': math.inf}, 'disc_radius_m = inf'),
    ({'disc_radius_m': '0.04'}, "disc_radius_m = '0.04'"),
    ({'normal_hint': (0, 1)}, r'normal_hint = \(0, 1\); expected a non-zero \[x, y, z\]'),
    ({'normal_hint': (0, math.nan, 1)}, 'normal_hint'),
    ({'normal_hint': (0, 1e-10, 0)}, 'normal_hint'),
    ({'region_of_interest': ((0, 0, 0), (1, 1))}, 'region_of_interest box'),
    ({'region_of_interest': ((0, 0, 2), (1, 1, 1))}, 'region_of_interest box'),
    ({'region_of_interest': 'box'}, 'region_of_interest box'),
    ({'region_of_interest': ((0, 0, 0), (1, 1, 2e6))},
     r'surface\.region_of_interest box .* has a bound beyond'),
    ({'exclusion_boxes': (((0, 0, 0), (1, 1, 1)), ((0, 0, -math.inf), (1, 1, 1)))},
     r'surface\.exclusion_boxes box .* \(or not finite\)'),
    ({'min_points': 2}, 'min_points = 2; expected >= 3'),
    ({'min_points': 10.0}, 'min_points = 10.0'),
    ({'outlier_neighbours': 1}, r'surface\.outlier_neighbours = 1; expected 0 \(no outlier '
                                r'removal\) or 2 to 200 \(open3d counts a point as its own '
                                r'neighbour: with 1, every point would be dropped\)'),
    ({'outlier_neighbours': 201}, 'outlier_neighbours = 201'),
    ({'outlier_neighbours': -1}, 'outlier_neighbours = -1'),
    ({'outlier_neighbours': 16.0}, 'outlier_neighbours = 16.0'),
    ({'outlier_neighbours': True}, 'outlier_neighbours = True'),
])
def test_more_bad_options_are_named(options, message):
    with pytest.raises(ConfigurationError, match=message):
        SurfaceOptions(**options)


@pytest.mark.parametrize('options', [{'disc_radius_m': 0.005}, {'disc_radius_m': 0.5},
                                     {'min_points': 3}, {'outlier_neighbours': 0},
                                     {'outlier_neighbours': 2}, {'outlier_neighbours': 200},
                                     {'region_of_interest': ((0, 0, 0), (0, 0, 0))},
                                     {'normal_hint': (0, 0, -2)}])
def test_options_at_their_bounds_are_accepted(options):
    SurfaceOptions(**options)


def test_too_few_points_are_named_with_the_counts():
    points = grid_plane(0.3, 0.3, 0.01)
    with pytest.raises(CloudError, match=r'the cloud has 961 usable points after cleaning '
                                         r'\(of 961\); expected at least 1000'):
        fit_slds(points, SurfaceOptions(min_points=1000, outlier_neighbours=0))
    # The largest connected part counts on its own: here a quarter of the points.
    apart = np.vstack([grid_plane(0.1, 0.1, 0.01) + [dx, 0, 0] for dx in (0, 1, 2, 3)])
    with pytest.raises(CloudError, match=r'the fixture \(the largest connected part of the '
                                         r'cloud\) has 121 points; expected at least 200'):
        fit_slds(apart, SurfaceOptions(min_points=200, outlier_neighbours=0))
    only = SurfaceOptions(min_points=121, outlier_neighbours=0)
    assert fit_slds(apart, only).stats['fixture_points'] == 121
    with pytest.raises(CloudError, match='the cloud has 117 points after outlier removal; '
                                         'expected at least 121'):
        fit_slds(apart, SurfaceOptions(min_points=121))


def test_fixture_points_keep_what_is_near_and_ignore_the_region():
    points = grid_plane(0.6, 0.4, 0.01)
    rng = np.random.default_rng(5)
    near = rng.uniform([0.0, 2.0, 0.0], [0.6, 3.3, 0.5], (400, 3))     # within 3 m of it
    far = rng.uniform([0.0, 3.5, 0.0], [0.6, 5.0, 0.5], (400, 3))      # beyond 3 m
    options = SurfaceOptions(region_of_interest=((0.0, 0.0, 0.7), (0.3, 0.4, 0.9)),
                             outlier_neighbours=0)
    obstacles = fixture_points(np.vstack([points, near, far]), options)
    assert len(obstacles) == len(points) + 400
    assert obstacles[:, 1].max() <= 3.4 + 1e-9
    assert obstacles[:, 0].max() == pytest.approx(0.6)              # not only the region
    with pytest.raises(CloudError, match='the fixture has 2 points after cleaning; expected at '
                                         'least 3'):
        fixture_points(np.array([[0, 0, 0], [0, 0, 0.001], [np.nan, 0, 0]]),
                       SurfaceOptions(outlier_neighbours=0))


def test_the_fit_looks_at_the_cancel_flag_at_every_step():
    # 49 discs: the disc loop looks before discs 0, 8, ..., 48 (7 looks).
    points = grid_plane(0.35, 0.35, 0.01)
    options = SurfaceOptions(region_of_interest=((-1, -1, 0), (2, 2, 2)),
                             exclusion_boxes=(((5, 5, 5), (6, 6, 6)),))
    discs = fit_slds(points, options)
    assert len(discs) == 49
    places = cancel_looks(fit_slds, points, options)
    fit = 'cancelled during the fit of the surface discs'
    assert places == ['cancelled during the check of the cloud',
                      'cancelled during the region of the cloud',
                      'cancelled during the region of the cloud',
                      'cancelled during the cleaning of the cloud',
                      fit, *[fit] * math.ceil(49 / 8), fit,
                      'cancelled during the areas of the surface discs']


def test_the_obstacle_points_look_at_the_cancel_flag_at_every_step():
    points = grid_plane(0.35, 0.35, 0.01)
    options = SurfaceOptions(region_of_interest=((-1, -1, 0), (2, 2, 2)))
    places = cancel_looks(fixture_points, points, options)
    assert places == ['cancelled during the check of the cloud',
                      'cancelled during the region of the cloud',
                      'cancelled during the region of the cloud',
                      'cancelled during the cleaning of the obstacle points']


def test_the_cleaning_messages_are_whole():
    with pytest.raises(CloudError, match='^the cloud is empty$'):
        fit_slds(np.zeros((0, 3)))
    with pytest.raises(CloudError, match='^the cloud must be an array of numbers$'):
        fit_slds([['a', 'b', 'c']] * 60)
    with pytest.raises(CloudError, match=r'^the cloud has shape \(4,\); expected N x 3'):
        fit_slds(np.zeros(4))


def test_point_counts_at_their_bounds_are_enough():
    points = grid_plane(0.3, 0.3, 0.01)                  # 961 points
    exact = SurfaceOptions(min_points=961, outlier_neighbours=0)
    assert fit_slds(points, exact).stats['inlier_points'] == 961
    # Outlier removal with the fewest neighbours still runs: a point 4 cm above a plane of
    # random points (its part of the cloud, 20 cm cells) goes.
    rng = np.random.default_rng(8)
    scattered = np.column_stack([rng.uniform(0, 0.3, (961, 2)), np.full(961, 0.8)])
    above = np.vstack([scattered, [[0.15, 0.15, 0.84]]])
    stats = fit_slds(above, SurfaceOptions(outlier_neighbours=2)).stats
    assert stats['fixture_points'] == 962 and 900 < stats['inlier_points'] <= 961
    obstacles = fixture_points(above, SurfaceOptions(outlier_neighbours=2))
    assert 900 < len(obstacles) <= 961 and obstacles[:, 2].max() < 0.81
    # As many points as neighbours: nothing to compare, no removal.
    few = scattered[:60]
    assert fit_slds(few, SurfaceOptions(outlier_neighbours=60)).stats['inlier_points'] == 60
    assert len(fixture_points(few, SurfaceOptions(outlier_neighbours=60))) == 60
    # Three obstacle points are enough.
    three = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]])
    assert len(fixture_points(three, SurfaceOptions(outlier_neighbours=0))) == 3


def test_a_region_bound_at_the_coordinate_limit_is_accepted():
    SurfaceOptions(region_of_interest=((-10_000.0, -1, -1), (10_000.0, 1, 1)))


def test_a_huge_cloud_is_thinned_to_quarter_radius_voxel_means():
    rng = np.random.default_rng(6)
    count = 450_000
    points = np.column_stack([rng.uniform(0, 0.8, count), rng.uniform(0, 0.5, count),
                              np.full(count, 0.8)])
    radius = 0.04
    stats = fit_slds(points, SurfaceOptions(disc_radius_m=radius)).stats
    voxel = radius / 4.0
    low = points.min(axis=0) - 0.5 * voxel
    voxels = np.unique(np.floor((points - low) / voxel).astype(np.int64), axis=0)
    assert stats['thinned_points'] == len(voxels)


def test_disc_areas_are_the_shares_of_the_quarter_radius_voxels_nearest_them():
    # Random points: no voxel mean is equally near two centres.
    rng = np.random.default_rng(9)
    points = np.column_stack([rng.uniform(0, 0.6, (20000, 2)), np.full(20000, 0.8)])
    radius = 0.04
    discs = fit_slds(points, SurfaceOptions(disc_radius_m=radius, outlier_neighbours=0))
    means = voxel_means(points, radius / 4.0)
    nearest = np.argmin(np.linalg.norm(means[:, None] - discs.centres[None], axis=-1), axis=1)
    share = np.bincount(nearest, minlength=len(discs)) / len(means)
    pitch = radius * math.sqrt(2.0)
    assert discs.areas == pytest.approx(share * pitch * pitch * len(discs), abs=1e-12)
