"""The whole plan on a small scene, end to end; fine-tuning; the parameter table."""

from dataclasses import replace
from pathlib import Path

from bpo_ros.core.config import load_parameter_file, planner_options
from bpo_ros.core.config import parameter_file_text, PLANNER_PARAMETERS, resolve_path
from bpo_ros.core.errors import ConfigurationError, InfeasibleRequestError
from bpo_ros.core.optimization import NsgaOptions
from bpo_ros.core.pipeline import plan, PlannerOptions
from bpo_ros.core.placements import collision_free, FloorFootprint, PlacementOptions
from bpo_ros.core.placements import polygons_overlap, transform_polygon
from bpo_ros.core.scenes import washbasin
from bpo_ros.core.surface import load_cloud, SurfaceOptions
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def small_table():
    rng = np.random.default_rng(0)
    xs, ys = np.meshgrid(np.arange(-0.5, 0.5, 0.01), np.arange(-0.3, 0.3, 0.01))
    return np.column_stack([xs.ravel(), ys.ravel(), 0.75 + rng.normal(0, 0.002, xs.size)])


QUICK = PlannerOptions(optimization=NsgaOptions(population_size=16, generations=15),
                       placements=PlacementOptions(step_x_m=0.1, step_y_m=0.1,
                                                   region=((-1.4, -1.2), (1.4, 1.2))),
                       min_placements=1, max_placements=3)


@pytest.fixture(scope='module')
def table_plan(reference_robot, coarse_map):
    return plan(small_table(), reference_robot, coarse_map, QUICK, seed=3)


def test_plan_partitions_the_covered_discs(table_plan):
    result = table_plan
    assigned = np.concatenate([p.disc_indices for p in result.plan.placements])
    assert len(assigned) == len(set(assigned.tolist()))          # each disc once
    covered = np.setdiff1d(np.arange(len(result.discs)), result.plan.uncovered)
    assert set(assigned.tolist()) == set(covered.tolist())
    area = result.discs.areas
    assert np.isclose(result.plan.coverage, area[covered].sum() / area.sum())
    assert result.plan.coverage > 0.9
    assert 0.0 <= result.plan.verified_coverage <= result.plan.coverage + 1e-9
    cleaning = sum(p.cleaning_time_s for p in result.plan.placements)
    assert np.isclose(result.plan.time_s, cleaning + result.plan.driving_time_s)
    for placement in result.plan.placements:
        assert placement.joint_solutions.shape == (len(placement.disc_indices), 6)
        low, high = (0.0, 0.5)
        assert low <= placement.lift_m <= high


def test_plan_reports_front_timings_and_provenance(table_plan, reference_robot, coarse_map):
    result = table_plan
    assert len(result.front) >= 1
    times = [p.time_s for p in result.front]
    assert times == sorted(times)
    assert {'surface_discs', 'favoured_placements', 'optimization', 'fine_tuning',
            'ik_verification', 'total'} <= set(result.timings)
    assert result.provenance['seed'] == 3
    assert result.provenance['reachability_map_hash'] == coarse_map.content_hash
    assert result.provenance['robot_hash'] == reference_robot.description_hash
    assert 'min_placements: 1' in result.provenance['options_yaml']
    assert set(result.history) == {1, 2, 3} and len(result.history[2]) == 16


def test_placements_stay_clear_of_the_table(table_plan, reference_robot):
    fixture = FloorFootprint(small_table(), 0.02, 0.05)
    poses = np.array([p.pose for p in table_plan.plan.placements])
    assert np.all(collision_free(poses, reference_robot.footprint, fixture, []))


def test_same_seed_same_plan(reference_robot, coarse_map, table_plan):
    again = plan(small_table(), reference_robot, coarse_map, QUICK, seed=3)
    assert np.allclose([p.pose for p in again.plan.placements],
                       [p.pose for p in table_plan.plan.placements])
    assert again.plan.coverage == table_plan.plan.coverage


def test_keep_out_polygons_are_respected(reference_robot, coarse_map):
    keep_out = [np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, -0.3], [-2.0, -0.3]])]
    result = plan(small_table(), reference_robot, coarse_map, QUICK, seed=1, keep_out=keep_out)
    outlines = transform_polygon(reference_robot.footprint,
                                 np.array([p.pose for p in result.plan.placements]))
    assert not polygons_overlap(outlines, keep_out[0]).any()


def test_fine_tuning_does_not_lower_coverage(reference_robot, coarse_map):
    rough = plan(small_table(), reference_robot, coarse_map,
                 PlannerOptions(**{**QUICK.__dict__, 'fine_tune': False}), seed=5)
    tuned = plan(small_table(), reference_robot, coarse_map, QUICK, seed=5)
    assert tuned.plan.coverage >= rough.plan.coverage - 1e-9


def test_infeasible_requests_are_named(reference_robot, coarse_map):
    few = PlannerOptions(**{**QUICK.__dict__, 'placements': PlacementOptions(
        step_x_m=0.5, step_y_m=0.5, step_yaw_deg=180, region=((-0.9, -0.9), (-0.8, -0.8)))})
    with pytest.raises(Exception) as error:
        plan(small_table(), reference_robot, coarse_map,
             PlannerOptions(**{**few.__dict__, 'min_placements': 3}), seed=0)
    assert isinstance(error.value, (InfeasibleRequestError,)) or 'favoured' in str(error.value)
    with pytest.raises(ConfigurationError, match='min_placements = 3 > max_placements = 2'):
        PlannerOptions(min_placements=3, max_placements=2)
    with pytest.raises(ConfigurationError, match="selection_policy = 'fastest'"):
        PlannerOptions(selection_policy='fastest')


def test_planner_yaml_holds_every_default():
    assert (ROOT / 'config' / 'planner.yaml').read_text() == parameter_file_text()
    values = load_parameter_file(ROOT / 'config' / 'planner.yaml')
    assert values == PLANNER_PARAMETERS.defaults()
    assert len(values) == len(PLANNER_PARAMETERS)
    assert planner_options(values) == PlannerOptions()


def test_washbasin_yaml_matches_the_bundled_scene():
    values = load_parameter_file(ROOT / 'config' / 'washbasin.yaml')
    scene = washbasin()
    options = planner_options(values)
    assert np.allclose(np.array(options.surface.exclusion_boxes),
                       np.array(scene.exclusion_boxes), atol=1e-4)
    assert np.allclose(options.placements.region, scene.placement_region)
    cloud = load_cloud(resolve_path(values['default_cloud']))
    assert np.allclose(cloud, scene.points, atol=1e-6)


@pytest.mark.parametrize('name, value, message', [
    ('surface.disc_radius_m', 0.0, r'expected a value in \[0.005, 0.5\]'),
    ('planning.selection_policy', 'fastest', 'expected one of'),
    ('surface.exclusion_boxes', [1.0, 2.0], 'multiple of 6'),
    ('optimization.generations', 2.5, 'whole number'),
    ('nonsense', 1, "unknown parameter 'nonsense'"),
])
def test_bad_parameters_are_named(name, value, message):
    with pytest.raises(ConfigurationError, match=message):
        planner_options({name: value})


def test_an_obstacle_over_part_of_the_table_takes_exactly_the_discs_beneath(
        reference_robot, coarse_map):
    # A slab 0.2..0.32 m over the table's end x > 0.2 m (a shelf): within the 20 deg cone
    # the arm's last checked joint is 0.24..0.29 m above a disc (the unchecked tool
    # segment's length), so it cannot reach a disc well under the slab by any way;
    # the map alone, which knows nothing of the slab, says it can.
    xs, ys, zs = np.meshgrid(np.arange(0.2, 0.8, 0.02), np.arange(-0.5, 0.5, 0.02),
                             np.arange(0.95, 1.08, 0.02))
    slab = np.column_stack([xs.ravel(), ys.ravel(), zs.ravel()])
    # Discs only on the table top (the slab is an obstacle, not a surface to clean).
    surface = SurfaceOptions(region_of_interest=((-1.0, -1.0, 0.7), (1.0, 1.0, 0.8)))
    options = replace(QUICK, surface=surface, time_with_trajectories=False)
    cloud = np.vstack([small_table(), slab])
    checked = plan(cloud, reference_robot, coarse_map, options, seed=2)
    unchecked = plan(cloud, reference_robot, coarse_map,
                     replace(options, environment_collision=False), seed=2)
    discs = checked.discs
    beneath = (discs.centres[:, 0] > 0.2 + 0.15) & (np.abs(discs.centres[:, 1]) < 0.3)
    elsewhere = discs.centres[:, 0] < 0.2 - 0.15

    def covered(result):
        return np.concatenate([p.disc_indices for p in result.plan.placements])

    assert beneath.sum() > 10
    assert np.any(beneath[covered(unchecked)])
    assert not np.any(beneath[covered(checked)])
    assert checked.stats['environment_collision_lost_coverage'] > 0.0
    # Away from the slab, the check takes nothing: (nearly) every disc there is covered.
    assert np.mean(np.isin(np.flatnonzero(elsewhere), covered(checked))) > 0.95


def test_the_search_matrix_has_the_environment_check(reference_robot, coarse_map):
    # The slab over the table's end: the matrix NSGA-II searched (what --export-problem
    # writes) is the map's answer for the favoured poses with the fixture's voxels, and so
    # never claims a disc the chosen plan's own check would refuse.
    from bpo_ros.core.environment import Occupancy
    from bpo_ros.core.surface import fixture_points
    xs, ys, zs = np.meshgrid(np.arange(0.2, 0.8, 0.02), np.arange(-0.5, 0.5, 0.02),
                             np.arange(0.95, 1.08, 0.02))
    cloud = np.vstack([small_table(), np.column_stack([xs.ravel(), ys.ravel(), zs.ravel()])])
    surface = SurfaceOptions(region_of_interest=((-1.0, -1.0, 0.7), (1.0, 1.0, 0.8)))
    options = replace(QUICK, surface=surface, time_with_trajectories=False, fine_tune=False)
    result = plan(cloud, reference_robot, coarse_map, options, seed=2)
    problem, discs = result.problem, result.discs
    assert np.array_equal(problem.poses, result.favoured_poses)
    expected = coarse_map.query(reference_robot, problem.poses, discs.centres, discs.normals,
                                result.stats['search_lift_m'],
                                occupancy=Occupancy(fixture_points(cloud, surface))).reachable
    assert np.array_equal(problem.reachable, expected)
    # Without fine-tuning the plan is a front member of that matrix: nothing to repair.
    best = max(p.coverage for p in result.front)
    assert result.plan.coverage == pytest.approx(best, abs=1e-9)


def test_robust_coverage_counts_discs_reachable_under_placement_error(
        table_plan, reference_robot, coarse_map):
    from bpo_ros.core.pipeline import robust_reachability
    result = table_plan
    plan_ = result.plan
    assert 0.0 < plan_.robust_coverage <= plan_.coverage + 1e-9
    assert result.summary()['robust_coverage'] == round(plan_.robust_coverage, 4)
    poses = np.array([p.pose for p in plan_.placements])
    lifts = np.array([p.lift_m for p in plan_.placements])
    # No error: the nominal answer; an error is an AND over perturbed poses, so it can only
    # take discs away (a large one many).
    nominal = coarse_map.query(reference_robot, poses, result.discs.centres,
                               result.discs.normals, lifts).reachable
    assert np.array_equal(robust_reachability(reference_robot, coarse_map, result.discs, poses,
                                              lifts, error_m=0.0, error_deg=0.0), nominal)
    small = robust_reachability(reference_robot, coarse_map, result.discs, poses, lifts)
    large = robust_reachability(reference_robot, coarse_map, result.discs, poses, lifts,
                                error_m=0.1, error_deg=10.0)
    assert not np.any(small & ~nominal) and not np.any(large & ~nominal)
    assert large.sum() < small.sum() <= nominal.sum()
