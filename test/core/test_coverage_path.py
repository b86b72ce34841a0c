"""Raster coverage paths against geometry computed here; the time model by hand; the planner."""

import math

from bpo_ros.core.config import planner_options
from bpo_ros.core.coverage_path import cleaning_time_s, CoveragePath, CoveragePathOptions
from bpo_ros.core.coverage_path import plan_coverage_path
from bpo_ros.core.errors import ConfigurationError, InputError
from bpo_ros.core.pipeline import plan
import numpy as np
import pytest
import yaml

RADIUS_M = 0.04
PITCH_M = RADIUS_M * math.sqrt(2.0)
OPTIONS = CoveragePathOptions()
SPACING_M = 0.08 * (1.0 - 0.1)


def grid(width_m, depth_m, keep=None):
    """Disc centres of a flat grid at z = 0.8 (pitch r sqrt 2), optionally filtered."""
    xs, ys = np.meshgrid(np.arange(0.0, width_m + 1e-9, PITCH_M),
                         np.arange(0.0, depth_m + 1e-9, PITCH_M))
    centres = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.8)])
    if keep is not None:
        centres = centres[keep(centres)]
    return centres, np.tile([0.0, 0.0, 1.0], (len(centres), 1))


def about_z(angle_rad):
    """Return the rotation by ``angle_rad`` about the vertical."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def about_x(angle_rad):
    """Return the rotation by ``angle_rad`` about x."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def turned_grid(width_m, depth_m, turn_deg, jitter_m=0.0, seed=0):
    """Make a grid's centres (z = 0.8), turned about the vertical and jittered in plane."""
    centres, normals = grid(width_m, depth_m)
    jitter = np.random.default_rng(seed).uniform(-jitter_m, jitter_m, centres.shape)
    jitter[:, 2] = 0.0
    return (centres + jitter) @ about_z(math.radians(turn_deg)).T, normals


def distance_to_path(points, path):
    """Distance of each point to the contact path: strips as polylines, lone waypoints."""
    best = np.full(len(points), np.inf)
    for strip in np.unique(path.strips):
        vertices = path.positions[path.strips == strip]
        if len(vertices) == 1:
            best = np.minimum(best, np.linalg.norm(points - vertices[0], axis=1))
            continue
        for a, b in zip(vertices[:-1], vertices[1:]):
            along = np.clip((points - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
            foot = a + along[:, None] * (b - a)
            best = np.minimum(best, np.linalg.norm(points - foot, axis=1))
    return best


def nearest_centre_gap(points, centres):
    return np.min(np.linalg.norm(points[:, None, :] - centres[None, :, :], axis=2), axis=1)


def passes(path):
    """
    Group the strips into passes: strips on one line (the passes are parallel lines).

    :returns: list of passes in execution order, each a list of strip ids.
    """
    long = max(range(path.strip_count), key=lambda k: np.sum(path.strips == k))
    ends = path.positions[path.strips == long]
    direction = (ends[-1] - ends[0]) / np.linalg.norm(ends[-1] - ends[0])
    normal = np.cross(direction, path.normals[0])
    offsets = []
    for k in range(path.strip_count):
        offsets.append(float(path.positions[path.strips == k][0] @ normal))
    groups = []
    for k, offset in enumerate(offsets):
        if groups and abs(offsets[groups[-1][0]] - offset) < 1e-6:
            groups[-1].append(k)
        else:
            groups.append([k])
    return groups, direction


def check_attribution(path, centres, patch):
    """Every disc of the patch has waypoints, and each waypoint lies on its disc."""
    assert set(path.discs.tolist()) == set(patch.tolist())
    gaps = np.linalg.norm(path.positions - centres[path.discs], axis=1)
    assert np.all(gaps <= RADIUS_M + 1e-9)


def check_covers(path, centres, radius_m=RADIUS_M):
    # Every disc centre within half a pass spacing of the contact path.
    assert np.all(distance_to_path(centres, path) <= 0.5 * SPACING_M + 1e-6)
    # No waypoint farther than a radius from every disc of the patch.
    assert np.all(nearest_centre_gap(path.positions, centres) <= radius_m + 1e-9)
    # Waypoints of a strip consecutive, strips numbered in order.
    assert np.all(np.diff(path.strips) >= 0) and path.strips[0] == 0
    assert np.allclose(np.linalg.norm(path.normals, axis=1), 1.0)
    steps = np.linalg.norm(np.diff(path.positions, axis=0), axis=1)[np.diff(path.strips) == 0]
    assert np.all(steps <= OPTIONS.waypoint_spacing_m + 1e-9)


def test_flat_rectangle_is_covered_and_lies_on_the_discs():
    centres, normals = grid(0.6, 0.3)
    path = plan_coverage_path(centres, normals, RADIUS_M, np.arange(len(centres)))
    check_covers(path, centres)
    assert np.allclose(path.positions[:, 2], 0.8, atol=1e-12)
    assert np.allclose(path.normals, [0.0, 0.0, 1.0], atol=1e-12)
    check_attribution(path, centres, np.arange(len(centres)))
    # A plain rectangle: one strip per pass, passes along its long side (x).
    groups, direction = passes(path)
    assert all(len(g) == 1 for g in groups)
    assert abs(direction[0]) > 0.999
    # Enough passes to cover the 0.3 m depth at 0.072 m, and no more.
    assert len(groups) == math.ceil((centres[:, 1].max() - centres[:, 1].min()) / SPACING_M)


def test_snake_order_alternates_and_strips_follow_their_pass():
    keep = lambda c: ~((c[:, 0] > 0.2) & (c[:, 0] < 0.45) & (c[:, 1] > 0.08)   # noqa: E731
                       & (c[:, 1] < 0.25))
    centres, normals = grid(0.7, 0.34, keep)
    path = plan_coverage_path(centres, normals, RADIUS_M, np.arange(len(centres)))
    groups, direction = passes(path)
    travel = []
    for group in groups:
        first = path.positions[path.strips == group[0]]
        last = path.positions[path.strips == group[-1]]
        sign = np.sign((last[-1] - first[0]) @ direction)
        travel.append(sign)
        # Within the pass every strip runs the pass's way, each after the previous one.
        for a, b in zip(group[:-1], group[1:]):
            end = path.positions[path.strips == a][-1]
            start = path.positions[path.strips == b][0]
            assert (start - end) @ direction * sign > 0
    assert all(a == -b for a, b in zip(travel[:-1], travel[1:]))


def test_a_hole_splits_the_passes_through_it():
    hole = ((0.2, 0.45), (0.09, 0.25))
    keep = lambda c: ~((c[:, 0] > hole[0][0]) & (c[:, 0] < hole[0][1]) &   # noqa: E731
                       (c[:, 1] > hole[1][0]) & (c[:, 1] < hole[1][1]))
    centres, normals = grid(0.7, 0.34, keep)
    path = plan_coverage_path(centres, normals, RADIUS_M, np.arange(len(centres)))
    check_covers(path, centres)
    # Lines across the hole come in two strips, lifted over it: nothing inside the hole
    # farther than a radius from its rim.
    groups, _ = passes(path)
    across = [g for g in groups if hole[1][0] + RADIUS_M <
              path.positions[path.strips == g[0]][0, 1] < hole[1][1] - RADIUS_M]
    assert across and all(len(g) == 2 for g in across)
    x, y = path.positions[:, 0], path.positions[:, 1]
    inner = (x > hole[0][0] + 0.05) & (x < hole[0][1] - 0.05) & \
        (y > hole[1][0] + 0.05) & (y < hole[1][1] - 0.05)
    assert not inner.any()


def test_l_shaped_patch_is_covered():
    keep = lambda c: (c[:, 0] < 0.25) | (c[:, 1] < 0.2)   # noqa: E731
    centres, normals = grid(0.8, 0.6, keep)
    path = plan_coverage_path(centres, normals, RADIUS_M, np.arange(len(centres)))
    check_covers(path, centres)
    inside_corner = (path.positions[:, 0] > 0.25 + RADIUS_M + 1e-6) & \
        (path.positions[:, 1] > 0.2 + RADIUS_M + 1e-6)
    assert not inside_corner.any()


def test_tilted_plane_path_lies_on_the_plane():
    centres, _ = grid(0.5, 0.3)
    rotation = about_z(0.4) @ about_x(math.radians(35.0))
    centres = (centres - [0.0, 0.0, 0.8]) @ rotation.T + [1.0, -0.5, 1.1]
    normal = rotation @ [0.0, 0.0, 1.0]
    normals = np.tile(normal, (len(centres), 1))
    path = plan_coverage_path(centres, normals, RADIUS_M, np.arange(len(centres)))
    check_covers(path, centres)
    assert np.allclose((path.positions - centres[0]) @ normal, 0.0, atol=1e-9)
    assert np.allclose(path.normals, normal, atol=1e-9)


def test_curved_patch_path_follows_the_surface():
    # A cylinder of radius 0.5 m about the x axis (a rounded counter edge).
    bend_m = 0.5
    centres, _ = grid(0.4, 0.4)
    angle = (centres[:, 1] - 0.2) / bend_m
    centres = np.column_stack([centres[:, 0], bend_m * np.sin(angle),
                               0.8 + bend_m * (np.cos(angle) - 1.0)])
    normals = np.column_stack([np.zeros(len(angle)), np.sin(angle), np.cos(angle)])
    path = plan_coverage_path(centres, normals, RADIUS_M, np.arange(len(centres)))
    assert np.all(distance_to_path(centres, path) <= 0.5 * SPACING_M + 1e-3)
    # On the surface within 2 mm (the discs are flat), normals within 5 degrees.
    radial = path.positions[:, 1:] - [0.0, 0.8 - bend_m]
    assert np.all(np.abs(np.linalg.norm(radial, axis=1) - bend_m) <= 0.002)
    true_normals = np.column_stack([np.zeros(len(radial)),
                                    radial / np.linalg.norm(radial, axis=1, keepdims=True)])
    assert np.all(np.sum(path.normals * true_normals, axis=1) >= math.cos(math.radians(5.0)))


def test_patch_selects_discs_by_global_index():
    centres, normals = grid(0.6, 0.3)
    patch = np.flatnonzero(centres[:, 0] < 0.3)
    path = plan_coverage_path(centres, normals, RADIUS_M, patch)
    check_covers(path, centres[patch])
    check_attribution(path, centres, patch)


def test_subset_splits_strips_at_removed_waypoints():
    x = np.arange(10) * 0.02
    positions = np.column_stack([np.concatenate([x, x[::-1]]), np.repeat([0.0, 0.07], 10),
                                 np.zeros(20)])
    path = CoveragePath(positions, np.tile([0.0, 0.0, 1.0], (20, 1)), np.repeat([0, 1], 10),
                        np.arange(20))
    assert path.strip_count == 2
    assert np.isclose(path.contact_length_m, 2 * 9 * 0.02)
    assert path.segment_lengths[0] == 0.0 and path.segment_lengths[10] == 0.0
    mask = np.ones(20, dtype=bool)
    mask[4] = False
    mask[19] = False
    kept = path.subset(mask)
    assert [s.stop - s.start for s in kept.strip_slices()] == [4, 5, 9]
    assert np.isclose(kept.contact_length_m, (3 + 4 + 8) * 0.02)
    per_disc = kept.contact_length_per_disc(np.arange(20))
    assert np.isclose(per_disc.sum(), kept.contact_length_m)
    assert per_disc[0] == 0.0 and per_disc[5] == 0.0 and np.isclose(per_disc[6], 0.02)
    assert path.subset(np.ones(20, dtype=bool)).strip_count == 2
    with pytest.raises(InputError, match='one entry per waypoint'):
        path.subset(np.ones(3, dtype=bool))


def line_path(*strips):
    """Straight strips: each (start, end, count) on z = 0 with normals up."""
    positions, ids = [], []
    for number, (start, end, count) in enumerate(strips):
        positions.append(np.linspace(start, end, count))
        ids += [number] * count
    positions = np.vstack(positions)
    return CoveragePath(positions, np.tile([0.0, 0.0, 1.0], (len(positions), 1)),
                        np.array(ids), np.zeros(len(ids), dtype=np.int64))


def test_cleaning_time_by_hand():
    # One 1 m strip at 0.1 m/s, 0.5 m/s^2: cruise 1 / 0.1 plus 0.1 / 0.5 for the ramps.
    strip = line_path(([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 51))
    assert np.isclose(cleaning_time_s(strip, 0.1, OPTIONS), 10.2)
    # 1 cm is shorter than the 2 cm both ramps need: a triangle, 2 sqrt(L / a).
    short = line_path(([0.0, 0.0, 0.0], [0.01, 0.0, 0.0], 2))
    assert np.isclose(cleaning_time_s(short, 0.1, OPTIONS), 2.0 * math.sqrt(0.01 / 0.5))
    # Two strips and a transfer: retract 5 cm (0.5 + 0.2 s), 10 cm across (1.0 + 0.2 s),
    # descend 5 cm (0.7 s).
    two = line_path(([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 51),
                    ([1.0, 0.1, 0.0], [0.0, 0.1, 0.0], 51))
    assert np.isclose(cleaning_time_s(two, 0.1, OPTIONS), 2 * 10.2 + 0.7 + 1.2 + 0.7)
    slower = CoveragePathOptions(acceleration_mps2=0.05, transfer_clearance_m=0.0)
    # Ramps of 0.1^2 / 0.05 = 0.2 m: a trapezoid for each 1 m strip (10 + 2 s), a triangle
    # for the 0.1 m move across; no lift.
    assert np.isclose(cleaning_time_s(two, 0.1, slower),
                      2 * (10.0 + 2.0) + 2.0 * math.sqrt(0.1 / 0.05))


def test_empty_patch_gives_an_empty_path():
    centres, normals = grid(0.2, 0.2)
    path = plan_coverage_path(centres, normals, RADIUS_M, [])
    assert len(path) == 0 and path.strip_count == 0 and path.contact_length_m == 0.0
    assert path.strip_slices() == []
    assert cleaning_time_s(path, 0.1, OPTIONS) == 0.0


def test_single_disc_gets_a_pass_over_its_centre():
    centres = np.array([[0.3, 0.2, 0.9]])
    path = plan_coverage_path(centres, [[0.0, 0.0, 1.0]], RADIUS_M, [0])
    assert distance_to_path(centres, path)[0] <= 0.5 * SPACING_M + 1e-9
    assert np.all(nearest_centre_gap(path.positions, centres) <= RADIUS_M + 1e-9)


@pytest.mark.parametrize('tilt_deg', [0.0, 40.0])
def test_two_discs_get_a_pass_over_both_on_their_surface(tilt_deg):
    # Two discs fix no plane: the mean normal does (its length is that of the two).
    tilt = math.radians(tilt_deg)
    normal = np.array([0.0, -math.sin(tilt), math.cos(tilt)])
    centres = np.array([[0.3, 0.2, 0.9], [0.3 + PITCH_M, 0.2, 0.9]])
    path = plan_coverage_path(centres, [normal, normal], RADIUS_M, [0, 1])
    check_attribution(path, centres, np.array([0, 1]))
    assert np.all(distance_to_path(centres, path) <= 0.5 * SPACING_M + 1e-9)
    # On the discs' plane, the path's normals theirs.
    assert np.allclose((path.positions - centres[0]) @ normal, 0.0, atol=1e-9)
    assert np.allclose(path.normals, normal, atol=1e-9)


@pytest.mark.parametrize('turn_deg', [17.0, 122.0])
def test_a_turned_strip_of_discs_is_swept_along_its_length(turn_deg):
    # A 0.9 m x 0.17 m grid of discs turned about the vertical: the passes run along it
    # (three passes, not a dozen across), and the path is the unturned one turned.
    centres, normals = grid(0.9, 0.17)
    rotation = about_z(math.radians(turn_deg))
    turned = (centres - [0.45, 0.085, 0.0]) @ rotation.T + [0.45, 0.085, 0.0]
    straight = plan_coverage_path(centres, normals, RADIUS_M, np.arange(len(centres)))
    path = plan_coverage_path(turned, normals, RADIUS_M, np.arange(len(centres)))
    check_covers(path, turned)
    check_attribution(path, turned, np.arange(len(centres)))
    groups, direction = passes(path)
    assert len(groups) == len(passes(straight)[0]) <= 3
    assert abs(abs(direction @ rotation[:, 0]) - 1.0) < 1e-6
    assert len(path) == len(straight)
    assert path.contact_length_m == pytest.approx(straight.contact_length_m, abs=1e-9)
    assert cleaning_time_s(path, 0.1, OPTIONS) == pytest.approx(
        cleaning_time_s(straight, 0.1, OPTIONS), abs=1e-9)


def test_bad_input_is_refused_with_the_values():
    centres, normals = grid(0.2, 0.2)
    everything = np.arange(len(centres))
    with pytest.raises(InputError, match='radius_m = 0.0'):
        plan_coverage_path(centres, normals, 0.0, everything)
    bad = centres.copy()
    bad[3, 1] = np.nan
    with pytest.raises(InputError, match='centres row 3 is not finite'):
        plan_coverage_path(bad, normals, RADIUS_M, everything)
    with pytest.raises(InputError, match='disc_indices span'):
        plan_coverage_path(centres, normals, RADIUS_M, [0, len(centres)])
    # Two discs 100 m apart: some 7 million waypoints; refused before anything is made.
    far = np.array([[0.0, 0.0, 0.8], [100.0, 0.0, 0.8]])
    with pytest.raises(InputError, match=r'spans 100\.000 m.*at most 200000'):
        plan_coverage_path(far, [[0.0, 0.0, 1.0]] * 2, RADIUS_M, [0, 1])


@pytest.mark.parametrize('name, value, low, high', [
    ('tool_width_m', 0.0, 0.005, 1.0), ('tool_width_m', 1.01, 0.005, 1.0),
    ('pass_overlap', 0.95, 0.0, 0.9), ('pass_overlap', -0.01, 0.0, 0.9),
    ('waypoint_spacing_m', -0.1, 0.001, 0.5), ('waypoint_spacing_m', 0.51, 0.001, 0.5),
    ('transfer_clearance_m', float('nan'), 0.0, 0.5), ('transfer_clearance_m', 0.51, 0.0, 0.5),
    ('acceleration_mps2', 0.0, 0.01, 10.0), ('acceleration_mps2', 10.5, 0.01, 10.0)])
def test_options_out_of_range_are_named(name, value, low, high):
    with pytest.raises(ConfigurationError, match=rf'^{name} = .*; expected .* in '
                                                 rf'\[{low}, {high}\]$'):
        CoveragePathOptions(**{name: value})
    CoveragePathOptions(**{name: low})
    CoveragePathOptions(**{name: high})


def test_pass_spacing_is_the_tool_width_less_the_overlap():
    assert np.isclose(CoveragePathOptions(tool_width_m=0.1, pass_overlap=0.25).pass_spacing_m,
                      0.075)


def test_the_planner_times_its_plan_with_the_coverage_path(reference_robot, coarse_reach):
    rng = np.random.default_rng(0)
    xs, ys = np.meshgrid(np.arange(-0.4, 0.4, 0.01), np.arange(-0.25, 0.25, 0.01))
    cloud = np.column_stack([xs.ravel(), ys.ravel(), 0.75 + rng.normal(0, 0.002, xs.size)])
    values = {'optimization.population_size': 12, 'optimization.generations': 8,
              'placements.step_x_m': 0.1, 'placements.step_y_m': 0.1,
              'placements.region': [-1.3, -1.1, 1.3, 1.1], 'planning.min_placements': 1,
              'planning.max_placements': 2, 'coverage_path.tool_width_m': 0.1,
              'coverage_path.acceleration_mps2': 0.8, 'planning.time_with_trajectories': False}
    options = planner_options(values)
    assert options.coverage_path == CoveragePathOptions(tool_width_m=0.1,
                                                        acceleration_mps2=0.8)
    result = plan(cloud, coarse_reach, options, seed=2)
    discs = result.discs
    for placement in result.plan.placements:
        path = plan_coverage_path(discs.centres, discs.normals, RADIUS_M,
                                  placement.disc_indices, options.coverage_path)
        assert placement.path_length_m == pytest.approx(path.contact_length_m)
        assert placement.cleaning_time_s == pytest.approx(cleaning_time_s(
            path, reference_robot.arm_cartesian_speed_mps, options.coverage_path))
        assert placement.path_length_m > 0.0
    assert result.plan.time_s == pytest.approx(
        sum(p.cleaning_time_s for p in result.plan.placements) + result.plan.driving_time_s)
    # The options travel with the plan: the execution reads the same section back.
    carried = yaml.safe_load(result.provenance['options_yaml'])['coverage_path']
    assert CoveragePathOptions(**carried) == options.coverage_path


def test_the_planner_times_its_plan_by_the_trajectories_the_execution_sends(
        reference_robot, coarse_reach):
    from bpo_ros.core.trajectory import plan_sweep, TrajectoryOptions
    rng = np.random.default_rng(0)
    xs, ys = np.meshgrid(np.arange(-0.4, 0.4, 0.01), np.arange(-0.25, 0.25, 0.01))
    cloud = np.column_stack([xs.ravel(), ys.ravel(), 0.75 + rng.normal(0, 0.002, xs.size)])
    values = {'optimization.population_size': 12, 'optimization.generations': 8,
              'placements.step_x_m': 0.1, 'placements.step_y_m': 0.1,
              'placements.region': [-1.3, -1.1, 1.3, 1.1], 'planning.min_placements': 1,
              'planning.max_placements': 2}
    options = planner_options(values)
    assert options.time_with_trajectories
    result = plan(cloud, coarse_reach, options, seed=2)
    discs = result.discs
    assert 'sweep_timing' in result.timings
    for placement in result.plan.placements:
        sweep = plan_sweep(coarse_reach, discs.centres, discs.normals, RADIUS_M,
                           placement.pose, placement.lift_m, placement.disc_indices,
                           options.coverage_path, TrajectoryOptions(
                               cartesian_speed_mps=reference_robot.arm_cartesian_speed_mps))
        swept = sweep.trajectory.cleaning_end_s - sweep.trajectory.cleaning_start_s
        assert placement.cleaning_time_s == pytest.approx(swept)
        # On a flat table within easy reach the joint limits hardly bind: the Cartesian
        # model and the trajectory agree.
        path = plan_coverage_path(discs.centres, discs.normals, RADIUS_M,
                                  placement.disc_indices, options.coverage_path)
        model = cleaning_time_s(path, reference_robot.arm_cartesian_speed_mps,
                                options.coverage_path)
        assert abs(swept - model) <= 0.15 * model


@pytest.mark.parametrize('turn_deg', [23.0, 61.0, -12.5])
def test_a_turned_square_grid_is_swept_along_its_rows(turn_deg):
    # A square grid of discs, turned off the fan's 5-degree steps and jittered as voxel
    # centroids are: its principal axes say nothing (the jitter sets them), but passes along a row
    # direction (either) cross no edge at a slant, so each pass line is one strip.
    turned, normals = turned_grid(0.4, 0.4, turn_deg, jitter_m=0.003,
                                  seed=int(abs(turn_deg) * 10))
    rotation = about_z(math.radians(turn_deg))
    path = plan_coverage_path(turned, normals, RADIUS_M, np.arange(len(turned)))
    check_covers(path, turned)
    groups, direction = passes(path)
    along_rows = max(abs(direction @ rotation[:, 0]), abs(direction @ rotation[:, 1]))
    assert along_rows > math.cos(math.radians(1.0))
    assert all(len(group) == 1 for group in groups)
    assert len(groups) <= math.ceil(0.4 / SPACING_M) + 1


def row_direction_by_hand(points):
    """Return the median nearest-neighbour direction, folded to (-45, 45] degrees."""
    folded = []
    for k, point in enumerate(points):
        others = [j for j in range(len(points)) if np.linalg.norm(points[j] - point) > 1e-12]
        nearest = min(others, key=lambda j: np.linalg.norm(points[j] - point))
        angle = math.degrees(math.atan2(*(points[nearest] - point)[::-1]))
        while angle <= -45.0:
            angle += 90.0
        while angle > 45.0:
            angle -= 90.0
        folded.append(angle)
    return float(np.median(folded))


@pytest.mark.parametrize('turn_deg', [17.0, 38.0, -29.0])
def test_the_candidate_directions_are_a_fan_and_the_grids_rows(turn_deg):
    from bpo_ros.core.coverage_path import _directions
    centres, _ = turned_grid(0.3, 0.2, turn_deg, jitter_m=0.003, seed=int(turn_deg) % 7)
    plane = centres[:, :2] - centres[:, :2].mean(axis=0)
    directions = np.degrees(_directions(plane))
    # Half a turn in 5-degree steps from the long axis (0), then the rows' two directions.
    assert directions[:36] == pytest.approx(np.arange(0.0, 180.0, 5.0), abs=1e-12)
    row = row_direction_by_hand(plane)
    assert directions[36:] == pytest.approx([row % 180.0, (row + 90.0) % 180.0], abs=1e-9)
    # The grid's rows, within the jitter's reach.
    assert abs((row - turn_deg + 45.0) % 90.0 - 45.0) < 1.0
    # Three centres have rows, two have none.
    assert len(_directions(plane[:3])) == 38 and len(_directions(plane[:2])) == 36


def test_a_large_patchs_rows_are_found_from_a_sample_of_its_centres():
    from bpo_ros.core.coverage_path import _directions
    centres, _ = turned_grid(2.0, 1.0, 12.0)             # 36 x 18 = 648 discs
    assert len(centres) > 500
    row = math.degrees(_directions(centres[:, :2])[36])
    assert row == pytest.approx(12.0, abs=1e-6)


def flat_time(path):
    return cleaning_time_s(path, 0.1, OPTIONS)


@pytest.mark.parametrize('shape', ['rectangle', 'l', 'band', 'turned'])
def test_the_path_is_the_fastest_of_its_candidate_directions(shape, monkeypatch):
    # Each candidate direction planned alone (the others taken away), timed by the
    # cleaning-time model: the path planned is the fastest of them, and the time that
    # chose it is that model's time of the path made along it (the patch is flat).
    from bpo_ros.core import coverage_path
    if shape == 'rectangle':
        centres, normals = grid(0.6, 0.3)
    elif shape == 'l':
        centres, normals = grid(0.8, 0.6, lambda c: (c[:, 0] < 0.25) | (c[:, 1] < 0.2))
    elif shape == 'band':
        # Discs of an x-aligned grid within a band 20 degrees off x.
        along = np.array([math.cos(math.radians(20.0)), math.sin(math.radians(20.0)), 0.0])
        centres, normals = grid(1.0, 0.5, lambda c: np.abs(
            (c - [0.5, 0.25, 0.8]) @ [-along[1], along[0], 0.0]) < 0.09)
    else:
        centres, normals = turned_grid(0.5, 0.3, 33.0, jitter_m=0.002, seed=3)
    patch = np.arange(len(centres))
    real_directions, candidates = coverage_path._directions, []
    monkeypatch.setattr(coverage_path, '_directions',
                        lambda plane: candidates.extend(real_directions(plane)) or candidates)
    chosen = plan_coverage_path(centres, normals, RADIUS_M, patch)
    assert len(candidates) == 38
    times = []
    timed = []
    real_runs = coverage_path._Runs

    class TimedRuns(real_runs):
        def time_s(self, options):
            timed.append(super().time_s(options))
            return timed[-1]
    monkeypatch.setattr(coverage_path, '_Runs', TimedRuns)
    for angle in list(candidates):
        monkeypatch.setattr(coverage_path, '_directions', lambda plane, angle=angle: [angle])
        timed.clear()
        path = plan_coverage_path(centres, normals, RADIUS_M, patch)
        times.append(flat_time(path))
        assert timed == [pytest.approx(times[-1], abs=1e-9)]
    assert flat_time(chosen) == pytest.approx(min(times), abs=1e-9)
    if shape == 'band':
        # Along the band, not along the rows: the rows would zigzag through its edges.
        _, direction = passes(chosen)
        assert abs(direction @ along) > math.cos(math.radians(3.0))


def test_each_bad_input_is_named_with_its_value():
    centres, normals = grid(0.2, 0.1)                   # 4 x 2 discs
    every = np.arange(len(centres))

    def refused(message, centres=centres, normals=normals, radius_m=RADIUS_M,
                indices=every):
        with pytest.raises(InputError) as raised:
            plan_coverage_path(centres, normals, radius_m, indices)
        assert str(raised.value) == message
    refused('centres: expected an (N, 3) array of numbers',
            centres=[['a', 'b', 'c']] * len(centres))
    refused('normals has shape (8, 2); expected (N, 3)', normals=normals[:, :2])
    refused('centres has shape (3,); expected (N, 3)', centres=[0.0, 0.0, 0.8])
    bad = normals.copy()
    bad[2, 0] = np.nan
    refused('normals row 2 is not finite: [nan, 0.0, 1.0]', normals=bad)
    refused('7 normals for 8 centres', normals=normals[:7])
    for radius in (True, math.inf, '0.04', -1.0):
        refused(f'radius_m = {radius!r}; expected a finite number > 0', radius_m=radius)
    refused('disc_indices has dtype float64; expected whole numbers', indices=[0.0, 1.0])
    refused('disc_indices span [-1, 8]; expected indices into 8 discs', indices=[5, -1, 8, 3])
    zero = normals.copy()
    zero[5] = 0.0
    refused('normal of disc 5 has zero length', normals=zero, indices=[1, 5, 6])
    # The size bound, by hand: 100 m between the two discs, passes 0.072 m apart with
    # waypoints every 0.02 m and a reach of 0.04 m: (1388 + 1) x (5004 + 2) lines x samples.
    far = np.array([[0.0, 0.0, 0.8], [100.0, 0.0, 0.8]])
    with pytest.raises(InputError) as raised:
        plan_coverage_path(far, [[0.0, 0.0, 1.0]] * 2, RADIUS_M, [0, 1])
    assert f'could give {1389 * 5006} waypoints; at most 200000' in str(raised.value)


def test_indices_of_any_shape_and_normals_of_any_length_give_the_same_path():
    centres, normals = turned_grid(0.4, 0.3, 10.0)
    # A curved patch, so that each waypoint's height comes from its discs' planes.
    centres[:, 2] += 0.3 * centres[:, 1] ** 2
    normals = np.column_stack([np.zeros(len(centres)), -0.6 * centres[:, 1],
                               np.ones(len(centres))])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    patch = np.arange(len(centres) - len(centres) % 2)
    path = plan_coverage_path(centres, normals, RADIUS_M, patch)
    scaled = normals * np.linspace(0.1, 3.0, len(normals))[:, None]
    again = plan_coverage_path(centres, scaled, RADIUS_M, patch.reshape(2, -1))
    assert np.array_equal(again.discs, path.discs)
    assert again.positions == pytest.approx(path.positions, abs=1e-12)
    assert again.normals == pytest.approx(path.normals, abs=1e-12)


def test_the_same_patch_in_another_order_gives_the_same_path():
    # Equal patches, equal paths: the discs listed in another order (the plane fit's axes
    # may come out with either sign) give the same waypoints in the same order.
    centres, normals = turned_grid(0.5, 0.3, 25.0, jitter_m=0.002, seed=5)
    path = plan_coverage_path(centres, normals, RADIUS_M, np.arange(len(centres)))
    for seed in range(6):
        order = np.random.default_rng(seed).permutation(len(centres))
        shuffled = plan_coverage_path(centres[order], normals[order], RADIUS_M,
                                      np.arange(len(centres)))
        assert shuffled.positions == pytest.approx(path.positions, abs=1e-9), seed
        assert np.array_equal(order[shuffled.discs], path.discs)


def test_a_path_keeps_the_options_it_was_made_with():
    centres, normals = grid(0.2, 0.1)
    options = CoveragePathOptions(tool_width_m=0.1, waypoint_spacing_m=0.03)
    assert plan_coverage_path(centres, normals, RADIUS_M, [], options).options == options
    assert plan_coverage_path(centres, normals, RADIUS_M, [0, 1], options).options == options


def unit(vector):
    vector = np.asarray(vector, float)
    return vector / np.linalg.norm(vector)


def frame_of(centres, normals):
    from bpo_ros.core.coverage_path import _patch_frame
    normals = np.asarray(normals, float)
    return _patch_frame(np.asarray(centres, float),
                        normals / np.linalg.norm(normals, axis=1, keepdims=True))


def check_frame(frame, origin, u, w):
    """Check the frame is (origin, u, w x u, w), u's largest component positive."""
    assert frame[0] == pytest.approx(origin, abs=1e-12)
    u = np.asarray(u, float) * np.sign(u[int(np.argmax(np.abs(u)))])
    assert frame[1] == pytest.approx(u, abs=1e-9)
    assert frame[3] == pytest.approx(w, abs=1e-9)
    assert frame[2] == pytest.approx(np.cross(w, u), abs=1e-9)


def test_the_patch_frame_is_its_principal_axes_or_its_mean_normal():
    # A tilted rectangle whose long axis points mostly along -x and +y: the fit's axes.
    centres, _ = turned_grid(0.5, 0.2, 100.0)
    lean = about_x(math.radians(25.0))
    centres = centres @ lean.T
    normal = lean @ [0.0, 0.0, 1.0]
    long_axis = lean @ [math.cos(math.radians(100.0)), math.sin(math.radians(100.0)), 0.0]
    check_frame(frame_of(centres, [normal] * len(centres)), centres.mean(axis=0),
                long_axis, normal)
    # Three discs on a level plane, their normals leaning 30 degrees: the plane fitted to
    # the centres, not the mean normal.
    three = np.array([[0.0, 0.0, 0.8], [0.3, 0.0, 0.8], [0.1, 0.1, 0.8]])
    leaning = [0.0, math.sin(math.radians(30.0)), math.cos(math.radians(30.0))]
    frame = frame_of(three, [leaning] * 3)
    assert frame[3] == pytest.approx([0.0, 0.0, 1.0], abs=1e-9)
    # One row of discs (no plane to fit): the mean normal, passes along the row.
    row = np.array([[0.0, 0.0, 0.8], [0.1, 0.0, 0.8], [0.2, 0.0, 0.8], [0.3, 0.0, 0.8]])
    turn = math.radians(30.0)
    row = row @ about_z(turn).T
    across = [-math.sin(turn), math.cos(turn), 0.0]
    leaning = unit(np.array([0.0, 0.0, 1.0]) + 0.4 * np.array(across))
    check_frame(frame_of(row, [leaning] * 4), row.mean(axis=0),
                [math.cos(turn), math.sin(turn), 0.0], leaning)
    # A row climbing at 20 degrees over level discs: along the row, laid into their plane.
    rise = math.radians(20.0)
    climbing = np.outer(np.arange(4) * 0.1, [0.0, math.cos(rise), math.sin(rise)])
    check_frame(frame_of(climbing, [[0.0, 0.0, 1.0]] * 4), climbing.mean(axis=0),
                [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])
    # One disc: the world axis least along its normal, laid into its plane.
    facing = unit([0.6, 0.1, 0.8])
    check_frame(frame_of([[1.0, 2.0, 0.5]], [facing]), [1.0, 2.0, 0.5],
                unit(np.array([0.0, 1.0, 0.0]) - facing[1] * facing), facing)
    # Normals that cancel (two faces of a plate): the first disc's; a ridge's: their mean.
    pair = np.array([[0.0, 0.0, 0.8], [0.1, 0.0, 0.8]])
    check_frame(frame_of(pair, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]), pair.mean(axis=0),
                [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    ridge = [[0.0, math.sin(a), math.cos(a)] for a in np.radians([70.0, -70.0])]
    check_frame(frame_of(pair, ridge), pair.mean(axis=0), [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])


def bent(bend_m, width_m=0.4, depth_m=7 * PITCH_M, jitter_m=0.0):
    """Lay a grid over a cylinder about the x axis (radius ``bend_m``); with normals."""
    centres, _ = grid(width_m, depth_m)
    centres[:, :2] += np.random.default_rng(1).uniform(-jitter_m, jitter_m, (len(centres), 2))
    angle = (centres[:, 1] - 0.5 * depth_m) / bend_m
    centres = np.column_stack([centres[:, 0], bend_m * np.sin(angle),
                               0.8 + bend_m * (np.cos(angle) - 1.0)])
    return centres, np.column_stack([np.zeros(len(angle)), np.sin(angle), np.cos(angle)])


@pytest.mark.parametrize('bend_m', [0.5, 0.15])
def test_each_waypoint_is_the_blend_of_its_discs_planes(bend_m):
    # Symmetric about the xz plane, so the patch's plane is level (w = z) and a waypoint's
    # height is measured up from the centres' mean height. Each disc within twice the
    # reach weighs (1 - d / 2 reach)^2 (d: apart across the plane); a disc less than
    # 0.3 along w (the 0.15 m bend's steep sides) gives its centre's height, the others
    # the height of their plane there.
    centres, normals = bent(bend_m)
    path = plan_coverage_path(centres, normals, RADIUS_M, np.arange(len(centres)))
    reach = max(RADIUS_M, 0.5 * SPACING_M)
    base = centres[:, 2].mean()
    steep = np.abs(normals[:, 2]) < 0.3
    assert steep.any() == (bend_m < 0.2)
    for position, normal in zip(path.positions, path.normals):
        apart = np.hypot(*(centres[:, :2] - position[:2]).T)
        weight = np.clip(1.0 - apart / (2.0 * reach), 0.0, None) ** 2
        at = np.array([position[0], position[1], base])
        height = np.where(steep, centres[:, 2] - base,
                          ((centres - at) * normals).sum(axis=1) / np.where(
                              steep, 1.0, normals[:, 2]))
        assert position[2] == pytest.approx(base + weight @ height / weight.sum(), abs=1e-9)
        assert normal == pytest.approx(unit(weight @ normals), abs=1e-9)


def clustered():
    """Make a long row of discs; beside it a cluster of more discs than its line has waypoints."""
    rng = np.random.default_rng(4)
    row = np.column_stack([np.arange(16) * 0.05, rng.uniform(-0.01, 0.01, 16)])
    cluster = np.column_stack([0.3 + rng.uniform(0.0, 0.03, 14),
                               0.07 + rng.uniform(-0.0005, 0.0005, 14)])
    centres = np.column_stack([np.vstack([row, cluster]), np.full(30, 0.8)])
    return centres, np.tile([0.0, 0.0, 1.0], (30, 1))


@pytest.mark.parametrize('patch', ['grid', 'cluster'])
def test_waypoints_go_to_their_nearest_disc_and_each_disc_claims_one(patch):
    # By hand: each waypoint's nearest disc; then each disc, closest to its pass line
    # first, takes the free waypoint of that line nearest its centre along the line
    # (the cluster's line has fewer waypoints than discs: the last of them take none).
    if patch == 'grid':
        centres, normals = turned_grid(0.4, 0.25, 8.0, jitter_m=0.004, seed=2)
    else:
        centres, normals = clustered()
    path = plan_coverage_path(centres, normals, RADIUS_M, np.arange(len(centres)))
    _, along = passes(path)
    across = np.cross([0.0, 0.0, 1.0], along)
    line_of = np.round(path.positions @ across, 9)
    lines = np.unique(line_of)
    owner = [int(np.argmin(np.hypot(*(centres[:, :2] - p[:2]).T))) for p in path.positions]
    disc_t = centres @ across
    nearest_line = lines[np.argmin(np.abs(disc_t[:, None] - lines[None, :]), axis=1)]
    taken = set()
    for disc in sorted(range(len(centres)), key=lambda d: abs(disc_t[d] - nearest_line[d])):
        free = [k for k in np.flatnonzero(line_of == nearest_line[disc]) if k not in taken]
        if free:
            best = min(free, key=lambda k: abs((path.positions[k] - centres[disc]) @ along))
            owner[best] = disc
            taken.add(best)
    assert path.discs.tolist() == owner
    if patch == 'cluster':
        assert len(taken) < len(centres)


def test_a_row_of_discs_is_one_line_and_a_run_is_sampled_to_its_exact_ends():
    # Two discs 0.06 m apart on one line (across: 0): one line, and one run from 0.04 m
    # before the first to 0.04 m past the second, 0.14 m, in 7 steps of 0.02 m exactly.
    from bpo_ros.core.coverage_path import _Runs
    runs = _Runs(np.array([0.0, 0.06]), np.zeros(2), 0.04, OPTIONS)
    assert runs.line_count == 1 and len(runs.run_line) == 1
    s, t, line = runs.samples()
    assert s == pytest.approx(np.linspace(-0.04, 0.10, 8), abs=1e-12)
    assert np.all(t == 0.0) and np.all(line == 0)
    # One row of a grid: one pass over it.
    centres, normals = grid(0.6, 0.0)
    assert plan_coverage_path(centres, normals, RADIUS_M,
                              np.arange(len(centres))).strip_count == 1


def test_a_long_patchs_passes_stay_apart():
    # Passes 1.5 m long: each line's runs are merged on their own line only.
    centres, normals = grid(1.5, 0.2)
    path = plan_coverage_path(centres, normals, RADIUS_M, np.arange(len(centres)))
    check_covers(path, centres)
    groups, direction = passes(path)
    assert all(len(group) == 1 for group in groups) and abs(direction[0]) > 0.999
    assert len(groups) == math.ceil(0.2 / SPACING_M - 1e-9)
