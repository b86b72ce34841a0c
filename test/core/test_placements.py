"""Candidate grid and favoured-placement filter on hand-checked cases."""

import math
import re
import sys

from bpo_ros.core import placements
from bpo_ros.core.environment import Occupancy
from bpo_ros.core.errors import CloudError, InputError, NoFavouredPlacementError
from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.core.placement_query import robust_reachable, RobustOptions
from bpo_ros.core.placements import candidate_count, candidate_placements, collision_free
from bpo_ros.core.placements import favoured_placements, FloorFootprint, MAX_CANDIDATES
from bpo_ros.core.placements import mounts_within_reach
from bpo_ros.core.placements import PlacementOptions, points_in_polygon
from bpo_ros.core.placements import polygons_overlap, transform_polygon, validate_keep_out
from bpo_ros.core.surface import fit_slds
import numpy as np
import pytest

SQUARE = np.array([[0.3, -0.25], [0.3, 0.25], [-0.3, 0.25], [-0.3, -0.25]])


def test_candidate_grid_counts():
    grid = candidate_placements(((0, 0), (1, 0.5)), PlacementOptions())
    assert len(grid) == 21 * 11 * 4
    assert set(np.round(np.degrees(grid[:, 2]))) == {0, 90, 180, -90}


def test_footprint_is_turned_and_moved():
    placed = transform_polygon(SQUARE, np.array([[1.0, 2.0, math.pi / 2]]))[0]
    assert np.allclose(placed[0], [1.25, 2.3])


def test_point_in_polygon_and_polygon_overlap():
    assert list(points_in_polygon(np.array([[0, 0], [0.35, 0], [0.29, 0.24]]), SQUARE)) == \
        [True, False, True]
    keep_out = np.array([[0.5, -1.0], [1.5, -1.0], [1.5, 1.0], [0.5, 1.0]])
    poses = np.array([[0.0, 0.0, 0.0],     # 0.2 m clear of the keep-out
                      [0.3, 0.0, 0.0],     # its front edge 0.1 m inside
                      [1.0, 0.0, 0.0],     # inside it entirely
                      [0.0, 0.0, math.pi / 2]])  # turned: front at x = 0.25, clear
    overlap = polygons_overlap(transform_polygon(SQUARE, poses), keep_out)
    assert list(overlap) == [False, True, True, False]
    small = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]])   # inside the robot
    assert polygons_overlap(transform_polygon(SQUARE, np.zeros((1, 3))), small)[0]


def test_fixture_footprint_with_clearance_by_hand():
    # A 1 m x 0.4 m counter from y = 0 to 0.4: a robot centred at y = -0.33 has its back
    # edge (yaw 90 deg: half-length 0.3 towards +y) at y = -0.03, inside a 5 cm clearance;
    # at x = 0.8 its side (x = 0.5) overlaps the counter, at x = 0.9 (x = 0.6) it is clear.
    xs, ys = np.meshgrid(np.linspace(-0.5, 0.5, 51), np.linspace(0, 0.4, 21))
    counter = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.85)])
    fixture = FloorFootprint(counter, 0.01, 0.05)
    poses = np.array([[0.0, -0.33, math.pi / 2], [0.0, -0.37, math.pi / 2],
                      [0.0, -0.20, 0.0], [0.0, -0.31, 0.0], [0.8, 0.2, 0.0], [0.9, 0.2, 0.0]])
    free = collision_free(poses, SQUARE, fixture, [])
    assert list(free) == [False, True, False, True, False, True]


def test_keep_out_polygons_are_validated():
    with pytest.raises(InputError, match='keep-out polygon 1 has shape'):
        validate_keep_out([SQUARE, [[0, 0], [1, 1]]])
    with pytest.raises(InputError, match='non-finite'):
        validate_keep_out([[[0, 0], [1, np.nan], [1, 1]]])


def counter_cloud():
    xs, ys = np.meshgrid(np.arange(-0.4, 0.4, 0.01), np.arange(0.0, 0.4, 0.01))
    return np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.85)])


def test_favoured_placements_reach_and_stay_clear(reference_robot, coarse_reach):
    cloud = counter_cloud()
    discs = fit_slds(cloud)
    favoured, answer = favoured_placements(
        coarse_reach, discs, cloud, PlacementOptions(region=((-1, -1.2), (1, 0))),
        lift_m=0.3)
    stats = favoured.stats
    assert stats['candidates'] > stats['collision_free'] >= stats['near'] >= stats['favoured']
    assert len(favoured) == stats['favoured'] > 0
    assert answer.reachable.shape == (len(favoured), len(discs))
    assert np.all(answer.reachable.any(axis=1))
    fixture = FloorFootprint(cloud, 0.02, 0.05)
    assert np.all(collision_free(favoured.poses, reference_robot.footprint, fixture, []))


def test_a_fixture_out_of_reach_has_no_favoured_placement(reference_robot, coarse_reach):
    cloud = counter_cloud()
    with pytest.raises(NoFavouredPlacementError, match='no favoured base placement'):
        favoured_placements(coarse_reach, fit_slds(cloud), cloud,
                            PlacementOptions(region=((5, 5), (6, 6))), lift_m=0.3)


@pytest.mark.parametrize('shift', [(0.0, 0.0), (7.3, -4.1)])
def test_the_distance_field_shortcut_changes_no_footprint_answer(monkeypatch, shift):
    # An L-shaped counter: its bounding box holds much free floor the field proves clear.
    # Moved away from the origin too (its raster's origin is then far from zero).
    from bpo_ros.core.scenes import l_counter
    points = np.asarray(l_counter().points, dtype=float) + [shift[0], shift[1], 0.0]
    fixture = FloorFootprint(points, 0.02, 0.05)
    rng = np.random.default_rng(4)
    (x0, y0), (x1, y1) = fixture.bounds
    poses = np.column_stack([rng.uniform(x0 - 0.5, x1 + 0.5, 6000),
                             rng.uniform(y0 - 0.5, y1 + 0.5, 6000),
                             rng.uniform(-math.pi, math.pi, 6000)])
    radius = float(np.max(np.linalg.norm(SQUARE, axis=1)))
    clear = fixture.clear_around(poses[:, :2], radius)
    assert 300 < clear.sum() < 5000         # the shortcut takes many, not all
    fast = collision_free(poses, SQUARE, fixture, [])
    with monkeypatch.context() as patch:
        patch.setattr(FloorFootprint, 'clear_around',
                      lambda self, centres, radius_m: np.zeros(len(centres), dtype=bool))
        every_sample = collision_free(poses, SQUARE, fixture, [])
    assert np.array_equal(fast, every_sample)
    assert 0 < fast.sum() < len(poses)


def by_hand_grid(region, step_x, step_y, step_yaw_deg):
    """Lay the candidate grid by hand: x-major, then y, then yaw (from 0 up, in (-pi, pi])."""
    (x0, y0), (x1, y1) = region
    xs = [x0 + i * step_x for i in range(int(math.floor((x1 - x0) / step_x + 1e-6)) + 1)]
    ys = [y0 + j * step_y for j in range(int(math.floor((y1 - y0) / step_y + 1e-6)) + 1)]
    yaws = [math.atan2(math.sin(math.radians(yaw)), math.cos(math.radians(yaw)))
            for yaw in np.arange(0.0, 360.0 - 1e-6, step_yaw_deg)]
    return np.array([(x, y, yaw) for x in xs for y in ys for yaw in yaws])


def footprint_gaps(grid, points, half):
    """Each pose's rectangle footprint (half sizes ``half``) to the nearest point: (C,), (C,)."""
    distance, inside = np.empty(len(grid)), np.empty(len(grid), dtype=bool)
    for start in range(0, len(grid), 400):
        block = grid[start:start + 400]
        offset = points[None, :, :2] - block[:, None, :2]
        cos, sin = np.cos(block[:, 2])[:, None], np.sin(block[:, 2])[:, None]
        local = np.stack([cos * offset[..., 0] + sin * offset[..., 1],
                          -sin * offset[..., 0] + cos * offset[..., 1]], axis=-1)
        distance[start:start + 400] = np.linalg.norm(
            np.maximum(np.abs(local) - half, 0.0), axis=-1).min(axis=1)
        inside[start:start + 400] = np.all(np.abs(local) < half - 0.02, axis=-1).any(axis=1)
    return distance, inside


def separation(grid, half, polygon):
    """Signed gap between each pose's rectangle and a convex polygon (separating axes)."""
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * half
    outlines = []
    for x, y, yaw in grid:
        turn = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
        outlines.append(corners @ turn.T + [x, y])
    gaps = []
    for outline in outlines:
        best = -np.inf
        for shape in (outline, polygon):
            for a, b in zip(shape, np.roll(shape, -1, axis=0)):
                axis = np.array([b[1] - a[1], a[0] - b[0]]) / np.hypot(*(b - a))
                one, two = outline @ axis, polygon @ axis
                best = max(best, one.min() - two.max(), two.min() - one.max())
        gaps.append(best)
    return np.array(gaps)


CASES = {
    # A region in front of the counter and past its end (its first candidate reaches),
    # nominal reach; the default region all round, robust,
    # with the environment check and a keep-out polygon beside the counter.
    'region': {'region': ((-0.2, -0.6), (1.6, 0.0)), 'robust': None, 'environment': False,
               'keep_out': None},
    'all_round': {'region': None, 'robust': RobustOptions(), 'environment': True,
                  'keep_out': np.array([[0.45, -0.3], [1.2, -0.3], [1.2, 0.5], [0.45, 0.5]])},
}


@pytest.mark.parametrize('name', sorted(CASES))
def test_favoured_placements_are_every_clear_candidate_that_reaches(reference_robot,
                                                                    coarse_reach, name):
    # Oracle, sharing none of the filter's code: the grid laid by hand over the region
    # (the default: the counter's floor box grown by the reach and the mount's offset),
    # the footprint's distance to the fixture's points in the robot's frame (the
    # reference robot's footprint is a rectangle about base_link), keep-out overlap by
    # separating axes, and the map asked for every candidate.
    case = CASES[name]
    half = np.array([0.3, 0.25])
    assert np.allclose(np.abs(reference_robot.footprint), half)
    cloud = counter_cloud()
    discs = fit_slds(cloud)
    region = case['region']
    if region is None:
        grow = coarse_reach.reach_m + float(np.hypot(*reference_robot.base_T_mount_at_zero_lift[
            :2, 3]))
        region = (tuple(cloud[:, :2].min(axis=0) - grow), tuple(cloud[:, :2].max(axis=0) + grow))
    options = PlacementOptions(region=case['region'], step_x_m=0.1, step_y_m=0.1)
    # The environment check against the counter and a backsplash rising behind it (only
    # the arm keeps out of it: the discs and the floor footprint are the counter's).
    xs, zs = np.meshgrid(np.arange(-0.4, 0.4, 0.01), np.arange(0.85, 1.3, 0.01))
    backsplash = np.column_stack([xs.ravel(), np.full(xs.size, 0.4), zs.ravel()])
    occupancy = Occupancy(np.vstack([cloud, backsplash]), 0.02) \
        if case['environment'] else None
    keep_out = [] if case['keep_out'] is None else [case['keep_out']]
    favoured, answer = favoured_placements(coarse_reach, discs, cloud, options, keep_out,
                                           lift_m=0.3, occupancy=occupancy,
                                           robust=case['robust'])
    grid = by_hand_grid(region, 0.1, 0.1, 90.0)
    distance, inside = footprint_gaps(grid, cloud, half)
    # Clear beyond the clearance (5 cm) with room for the 2 cm rasters; or surely hit.
    clear = distance > options.clearance_m + 0.06
    blocked = inside.copy()
    if keep_out:
        gap = separation(grid, half, keep_out[0])
        clear &= gap > 1e-3
        blocked |= gap < -1e-3
        assert (gap < -1e-3).sum() >= 10
        kept_out = (gap < -1e-3) & (distance > options.clearance_m + 0.06)
    answers = coarse_reach.query(grid, discs.centres, discs.normals, lift_heights_m=0.3,
                                 occupancy=occupancy)
    reached = answers.reachable
    if case['robust'] is not None:
        reached = robust_reachable(coarse_reach, discs, grid, 0.3, reached, case['robust'],
                                   occupancy)
    reaches = reached.any(axis=1)
    if occupancy is not None:       # the check takes pairs the map alone would give
        unchecked = coarse_reach.query(grid, discs.centres, discs.normals,
                                       lift_heights_m=0.3).reachable
        assert (unchecked & ~answers.reachable).sum() >= 10
    if keep_out:        # it keeps out some that would be favoured
        assert (kept_out & reaches).any()
    assert (clear & reaches).sum() >= 20 and inside.sum() >= 20 and (clear & ~reaches).any()
    index = {tuple(np.round(pose, 6)): k for k, pose in enumerate(grid)}
    rows = np.array([index[tuple(np.round(pose, 6))] for pose in favoured.poses])
    assert len(set(rows)) == len(rows)
    chosen = np.zeros(len(grid), dtype=bool)
    chosen[rows] = True
    assert not (chosen & blocked).any()
    assert not (chosen & ~reaches).any()
    missing = np.flatnonzero(clear & reaches & ~chosen)
    assert not len(missing), grid[missing]
    if name == 'region':
        assert chosen[0]
    if name == 'all_round':      # favoured beyond the counter's front, back and left side
        x, y = favoured.poses[:, 0], favoured.poses[:, 1]
        assert (y < 0.0).any() and (y > 0.4).any() and (x < -0.4).any()
    # Their rows are the map's for them, the robust ones the robust check's.
    assert np.array_equal(answer.reachable, answers.reachable[rows])
    assert np.array_equal(answer.manipulability, answers.manipulability[rows])
    assert np.array_equal(answer.config_index, answers.config_index[rows])
    if case['robust'] is None:
        assert favoured.robust_reachable is None
    else:
        assert np.array_equal(favoured.robust_reachable, reached[rows])
        assert favoured.robust_reachable.sum() < answer.reachable.sum()
    assert favoured.stats['candidates'] == len(grid)
    assert favoured.stats['favoured'] == len(rows)


@pytest.mark.parametrize('region, steps', [
    (((0.0, 0.0), (1.0, 0.5)), (0.05, 0.05, 90.0)),      # bounds on the steps exactly
    (((-0.33, 0.1), (0.41, 0.52)), (0.1, 0.07, 45.0)),
    (((2.0, -1.0), (2.0, -1.0)), (0.05, 0.05, 120.0)),    # one point
    (((0.0, 0.0), (0.02, 0.02)), (0.05, 0.05, 1.0)),      # one-degree yaw steps
])
def test_the_candidate_grid_is_laid_x_then_y_then_yaw_and_counted_first(region, steps):
    options = PlacementOptions(step_x_m=steps[0], step_y_m=steps[1], step_yaw_deg=steps[2])
    grid = candidate_placements(region, options)
    want = by_hand_grid(region, *steps)
    assert candidate_count(region, options) == len(grid) == len(want)
    assert np.allclose(grid, want, atol=1e-9)


def test_too_many_candidates_are_refused_before_they_are_made():
    options = PlacementOptions(step_x_m=1.0, step_y_m=1.0)
    exactly = ((0.0, 0.0), (249.0, 199.0))      # 250 x 200 x 4 = MAX_CANDIDATES
    assert candidate_count(exactly, options) == MAX_CANDIDATES
    assert len(candidate_placements(exactly, options)) == MAX_CANDIDATES
    with pytest.raises(InputError, match=re.escape(
            'the candidate region spans 249 m x 200 m: 2.01e+05 candidate placements at '
            'steps 1.0 m, 1.0 m, 90.0 deg; expected at most 200000: set placements.region '
            'or take larger steps')):
        candidate_placements(((0.0, 0.0), (249.0, 200.0)), options)
    assert candidate_count(((0.0, 0.0), (math.inf, 1.0)), options) == math.inf


@pytest.mark.parametrize('resolution, clearance', [(0.02, 0.05), (0.01, 0.04)])
def test_the_fixture_footprint_keeps_its_clearance_on_every_side(resolution, clearance):
    # A 1 m x 0.4 m counter; a robot (0.6 m x 0.5 m, yaw 0) a little inside the clearance
    # off each side is not clear, a little beyond it is. Its raster's cells are
    # ``resolution`` wide, so the edges are known to a cell.
    xs, ys = np.meshgrid(np.linspace(-0.5, 0.5, 101), np.linspace(0, 0.4, 41))
    counter = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.85)])
    fixture = FloorFootprint(counter, resolution, clearance)
    # Inside by three quarters of a cell: on the clearance's last cell (its grid's first on the
    # low sides, when the clearance is a whole number of cells).
    near, far = clearance - 0.75 * resolution, clearance + 1.5 * resolution
    for gap, want in ((near, False), (far, True)):
        poses = np.array([[-0.5 - 0.3 - gap, 0.2, 0.0], [0.5 + 0.3 + gap, 0.2, 0.0],
                          [0.0, -0.25 - gap, 0.0], [0.0, 0.4 + 0.25 + gap, 0.0]])
        assert list(collision_free(poses, SQUARE, fixture, [])) == [want] * 4, gap


def test_a_floor_footprint_too_large_is_refused_before_it_is_made():
    # 100 m x 16 m at 2 cm, grown by 3 cells: 5007 x 807 cells.
    points = np.array([[0.0, 0.0, 0.8], [100.0, 16.0, 0.8]])
    with pytest.raises(CloudError, match=re.escape(
            'the floor footprint of the fixture spans 100.1 m x 16.1 m: 4.04e+06 cells of '
            '0.02 m; expected at most 4000000: cut the cloud with '
            'surface.region_of_interest or raise placements.footprint_resolution_m')):
        FloorFootprint(points, 0.02, 0.05)
    assert FloorFootprint(points[:1], 0.02, 0.05).grid.shape == (7, 7)


def test_without_clearance_the_footprint_is_the_occupied_cells():
    points = np.array([[0.005, 0.005, 0.8], [0.035, 0.015, 0.8], [0.015, 0.035, 0.8]])
    fixture = FloorFootprint(points, 0.01, 0.0)
    assert fixture.grid.shape == (4, 4) and np.array_equal(fixture.origin, [0, 0])
    want = np.zeros((4, 4), dtype=bool)
    want[0, 0] = want[3, 1] = want[1, 3] = True
    assert np.array_equal(fixture.grid, want)
    points = np.array([[0.005, 0.005], [0.015, 0.005], [0.035, 0.019], [-0.005, 0.0],
                       [0.5, 0.5]])
    # Each point alone, at the origin's pose.
    assert [bool(fixture.footprints_hit(point[None], np.zeros((1, 3)))[0])
            for point in points] == [True, False, True, False, False]


def occupied_by_numpy(fixture, points: np.ndarray) -> np.ndarray:
    """(..., 2) floor points -> (...) bool: in a set cell of the fixture's grown raster."""
    index = np.floor(points / fixture.resolution_m).astype(np.int64) - fixture.origin
    inside = np.all((index >= 0) & (index < fixture.grid.shape), axis=-1)
    result = np.zeros(points.shape[:-1], dtype=bool)
    result[inside] = fixture.grid[index[inside][:, 0], index[inside][:, 1]]
    return result


def test_placed_footprints_hit_exactly_the_occupied_cells_their_points_fall_in():
    # The compiled loop against a numpy lookup of the placed points: poses around
    # and over an L of cells, on the cells' corners (x, y multiples of the resolution,
    # yaws of whole quarter turns put sample points on cell faces) and off the grid.
    rng = np.random.default_rng(7)
    cloud = np.vstack([np.column_stack([rng.uniform(0.0, 1.2, 400), rng.uniform(0.0, 0.3, 400),
                                        np.full(400, 0.8)]),
                       np.column_stack([rng.uniform(0.0, 0.3, 200), rng.uniform(0.3, 1.0, 200),
                                        np.full(200, 0.8)])])
    fixture = FloorFootprint(cloud, 0.02, 0.05)
    samples = placements._footprint_samples(SQUARE, 0.02)
    poses = np.vstack([
        np.column_stack([rng.uniform(-1.0, 2.2, 600), rng.uniform(-1.0, 2.0, 600),
                         rng.uniform(-math.pi, math.pi, 600)]),
        np.column_stack([np.round(rng.uniform(-1.0, 2.2, 300), 2),
                         np.round(rng.uniform(-1.0, 2.0, 300), 2),
                         rng.integers(-2, 3, 300) * math.pi / 2]),
        [[50.0, 50.0, 0.0], [-50.0, -50.0, 1.0]]])
    expected = occupied_by_numpy(fixture, transform_polygon(samples, poses)).any(axis=1)
    assert 200 < expected.sum() < len(poses) - 200
    got = fixture.footprints_hit(samples, poses)
    assert got.dtype == bool and np.array_equal(got, expected)
    assert fixture.footprints_hit(samples, poses[:0]).shape == (0,)


def test_each_footprint_is_screened_with_its_own_samples():
    # collision_free keeps each footprint's samples on the fixture's raster: a second,
    # wider footprint must not be screened with the first one's samples.
    cloud = np.column_stack([np.linspace(0.0, 1.0, 200), np.zeros(200), np.full(200, 0.8)])
    fixture = FloorFootprint(cloud, 0.02, 0.05)
    wide = SQUARE * np.array([2.0, 1.0])
    for footprint in (SQUARE, wide, SQUARE):
        assert np.array_equal(fixture.samples_of(footprint),
                              placements._footprint_samples(footprint, 0.02))
    # Sampled in double precision whatever the footprint's type.
    single = fixture.samples_of(wide.astype(np.float32))
    assert single.dtype == float and np.array_equal(
        single, placements._footprint_samples(wide.astype(np.float32).astype(float), 0.02))
    # Between the two footprints' reaches: clear for the square, not for the wide one.
    pose = np.array([[0.5, -0.25 - 0.05 - 0.04, 0.0], [1.0 + 0.3 + 0.05 + 0.1, 0.0, 0.0]])
    assert collision_free(pose, SQUARE, fixture, []).tolist() == [True, True]
    assert collision_free(pose, wide, fixture, []).tolist() == [True, False]
    assert collision_free(pose, SQUARE, fixture, []).tolist() == [True, True]


def test_mounts_within_reach_are_those_numpys_nearest_disc_distance_keeps():
    # The compiled screening against numpy's norms, with reaches equal to some mount's
    # nearest distance (the boundary, kept), a hair below it and with no disc at all.
    rng = np.random.default_rng(11)
    mounts = rng.uniform(-2.0, 2.0, (500, 2))
    centres = np.vstack([rng.uniform(-0.4, 0.4, (60, 2)),
                         np.round(rng.uniform(-1.0, 1.0, (20, 2)), 1)])
    nearest = np.linalg.norm(mounts[:, None] - centres[None], axis=-1).min(axis=1)
    for reach in (nearest[3], np.nextafter(nearest[3], 0.0), float(np.median(nearest)), 0.0):
        near = mounts_within_reach(mounts, centres, reach)
        assert near.dtype == bool and np.array_equal(near, nearest <= reach)
    assert near.sum() == 0
    assert 200 < mounts_within_reach(mounts, centres, float(np.median(nearest))).sum() < 300
    assert not mounts_within_reach(mounts, centres[:0], 10.0).any()
    assert mounts_within_reach(mounts[:0], centres, 10.0).shape == (0,)


def test_favoured_placements_name_what_they_refuse(reference_robot, coarse_reach, monkeypatch):
    cloud = counter_cloud()
    discs = fit_slds(cloud)
    options = PlacementOptions(region=((-1, -1.2), (1, 0)), step_x_m=0.1, step_y_m=0.1)
    far = PlacementOptions(region=((5, 5), (6, 6)), step_x_m=0.5, step_y_m=0.5)
    with pytest.raises(NoFavouredPlacementError, match=re.escape(
            'no favoured base placement: 36 candidates in region [[5.0, 5.0], [6.0, 6.0]], '
            '36 collision-free, 0 within reach, 0 reach a disc at the exact pose, none '
            '(fixture out of reach or region too small)')):
        favoured_placements(coarse_reach, discs, cloud, far, lift_m=0.3)
    with pytest.raises(NoFavouredPlacementError, match=re.escape(
            'none under the placement error (fixture out of reach')):
        favoured_placements(coarse_reach, discs, cloud, far, lift_m=0.3,
                            robust=RobustOptions())
    monkeypatch.setattr(placements, 'MAX_PLACEMENT_DISC_PAIRS', 1000)
    with pytest.raises(InputError, match=r'^\d+ candidate placements x \d+ discs = '
                       r'[0-9.e+]+ pairs to ask the map; expected at most 1e\+03: shrink '
                       r'placements.region, take larger placement steps or larger discs '
                       r'\(surface.disc_radius_m\)$') as refused:
        favoured_placements(coarse_reach, discs, cloud, options, lift_m=0.3)
    kept, count = map(int, re.findall(r'^(\d+) candidate placements x (\d+)',
                                      str(refused.value))[0])
    assert count == len(discs) and f'= {float(kept) * count:.3g} pairs' in str(refused.value)


def test_without_a_lift_the_search_lift_is_chosen_and_asked(reference_robot, coarse_reach,
                                                            monkeypatch):
    cloud = counter_cloud()
    discs = fit_slds(cloud)
    occupancy = Occupancy(cloud, 0.02)
    options = PlacementOptions(region=((-1, -1.2), (1, 0)), step_x_m=0.1, step_y_m=0.1)
    robust = RobustOptions()
    asked = []
    search_lift = placements.search_lift

    def cancelled():
        return False

    def recorded(*args):
        asked.append(args)
        return search_lift(*args)
    monkeypatch.setattr(placements, 'search_lift', recorded)
    favoured, answer = favoured_placements(coarse_reach, discs, cloud, options,
                                           occupancy=occupancy, robust=robust,
                                           placement_counts=(2, 3), cancelled=cancelled)
    (reach, asked_discs, kept, asked_occupancy, asked_robust, counts, flag), = asked
    assert reach is coarse_reach and asked_discs is discs and asked_occupancy is occupancy
    assert asked_robust is robust and counts == (2, 3) and flag is cancelled
    assert set(map(tuple, favoured.poses)) <= set(map(tuple, kept))
    lift = favoured.stats['search_lift_m']
    assert lift == search_lift(coarse_reach, discs, kept, occupancy, robust, (2, 3))
    by_hand = coarse_reach.query(favoured.poses, discs.centres, discs.normals,
                                 lift_heights_m=lift, occupancy=occupancy)
    assert np.array_equal(answer.reachable, by_hand.reachable)


@pytest.mark.parametrize('where', ['the reachability query', 'the robust reachability check'])
def test_favoured_placements_see_a_cancel_in_their_queries(reference_robot, coarse_reach,
                                                           where):
    cloud = counter_cloud()
    discs = fit_slds(cloud)
    options = PlacementOptions(region=((-1, -1.2), (1, 0)), step_x_m=0.1, step_y_m=0.1)

    def cancelled():
        # True once the stage named is under way (the frames up the stack name it; a
        # name containing it: the mutation tester renames functions it wraps).
        frame, names = sys._getframe(1), set()
        while frame is not None:
            names.add(frame.f_code.co_name)
            frame = frame.f_back
        robust_check = any('robust_reachable' in name for name in names)
        return robust_check == (where != 'the reachability query')
    with pytest.raises(PlanningCancelled, match=f'^cancelled during {where}$'):
        favoured_placements(coarse_reach, discs, cloud, options, lift_m=0.3,
                            robust=RobustOptions(), cancelled=cancelled)
