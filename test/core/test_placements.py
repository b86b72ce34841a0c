"""Candidate grid and favoured-placement filter on hand-checked cases."""

import math

from bpo_ros.core.errors import InputError, NoFavouredPlacementError
from bpo_ros.core.placements import candidate_placements, collision_free, FloorFootprint
from bpo_ros.core.placements import favoured_placements, PlacementOptions, points_in_polygon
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


def test_the_distance_field_shortcut_changes_no_footprint_answer(monkeypatch):
    # An L-shaped counter: its bounding box holds much free floor the field proves clear.
    from bpo_ros.core.scenes import l_counter
    points = np.asarray(l_counter().points, dtype=float)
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
