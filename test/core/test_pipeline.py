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

from .test_query_fast_paths import robust_by_hand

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
def table_plan(reference_robot, coarse_reach):
    return plan(small_table(), coarse_reach, QUICK, seed=3)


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


def test_same_seed_same_plan(reference_robot, coarse_reach, table_plan):
    again = plan(small_table(), coarse_reach, QUICK, seed=3)
    assert np.allclose([p.pose for p in again.plan.placements],
                       [p.pose for p in table_plan.plan.placements])
    assert again.plan.coverage == table_plan.plan.coverage


def test_keep_out_polygons_are_respected(reference_robot, coarse_reach):
    keep_out = [np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, -0.3], [-2.0, -0.3]])]
    result = plan(small_table(), coarse_reach, QUICK, seed=1, keep_out=keep_out)
    outlines = transform_polygon(reference_robot.footprint,
                                 np.array([p.pose for p in result.plan.placements]))
    assert not polygons_overlap(outlines, keep_out[0]).any()


def test_fine_tuning_does_not_lower_coverage(reference_robot, coarse_reach):
    # The coverage fine-tuning raises is the objective's: robust by default.
    rough = plan(small_table(), coarse_reach,
                 PlannerOptions(**{**QUICK.__dict__, 'fine_tune': False}), seed=5)
    tuned = plan(small_table(), coarse_reach, QUICK, seed=5)
    assert tuned.plan.robust_coverage >= rough.plan.robust_coverage - 1e-9
    assert tuned.plan.coverage >= tuned.plan.robust_coverage - 1e-9


def test_infeasible_requests_are_named(reference_robot, coarse_reach):
    few = PlannerOptions(**{**QUICK.__dict__, 'placements': PlacementOptions(
        step_x_m=0.5, step_y_m=0.5, step_yaw_deg=180, region=((-0.9, -0.9), (-0.8, -0.8)))})
    with pytest.raises(Exception) as error:
        plan(small_table(), coarse_reach,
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
        reference_robot, coarse_reach):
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
    checked = plan(cloud, coarse_reach, options, seed=2)
    unchecked = plan(cloud, coarse_reach,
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


@pytest.mark.parametrize('objective', ['nominal', 'robust'])
def test_the_search_matrix_has_the_environment_check(reference_robot, coarse_map, coarse_reach,
                                                     objective, tmp_path):
    # The slab over the table's end: the matrix NSGA-II searched (what --export-problem
    # writes) is the map's answer for the favoured poses with the fixture's voxels (and,
    # robust, from every perturbed pose too), and so never claims a disc the chosen plan's
    # own check would refuse.
    from bpo_ros.cli.plan import export_problem
    from bpo_ros.core.environment import Occupancy
    from bpo_ros.core.surface import fixture_points
    xs, ys, zs = np.meshgrid(np.arange(0.2, 0.8, 0.02), np.arange(-0.5, 0.5, 0.02),
                             np.arange(0.95, 1.08, 0.02))
    cloud = np.vstack([small_table(), np.column_stack([xs.ravel(), ys.ravel(), zs.ravel()])])
    surface = SurfaceOptions(region_of_interest=((-1.0, -1.0, 0.7), (1.0, 1.0, 0.8)))
    options = replace(QUICK, surface=surface, time_with_trajectories=False, fine_tune=False,
                      objective=objective)
    result = plan(cloud, coarse_reach, options, seed=2)
    problem, discs = result.problem, result.discs
    assert np.array_equal(problem.poses, result.favoured_poses)
    occupancy = Occupancy(fixture_points(cloud, surface))
    lift = result.stats['search_lift_m']
    nominal = coarse_reach.query(problem.poses, discs.centres, discs.normals,
                                 lift, occupancy=occupancy).reachable
    robust = robust_by_hand(coarse_reach, problem.poses, lift, discs, nominal,
                            options.robust, occupancy)
    assert robust.sum() < nominal.sum()
    assert np.array_equal(problem.reachable, robust if objective == 'robust' else nominal)
    assert problem.reachable.any(axis=1).all()
    # The export is exactly the searched matrix.
    export_problem(tmp_path / 'problem.npz', result, reference_robot, coarse_map)
    exported = np.load(tmp_path / 'problem.npz')
    assert np.array_equal(exported['reachable'], problem.reachable)
    assert np.array_equal(exported['favoured_poses'], problem.poses)
    assert str(exported['objective']) == objective
    # Without fine-tuning the plan is a front member of that matrix: nothing to repair.
    best = max(p.robust_coverage if objective == 'robust' else p.coverage
               for p in result.front)
    chosen = result.plan.robust_coverage if objective == 'robust' else result.plan.coverage
    assert chosen == pytest.approx(best, abs=1e-9)
    assert result.plan.robust_coverage <= result.plan.coverage + 1e-9


def test_a_disc_a_2_cm_error_loses_is_not_robustly_covered(reference_robot, coarse_reach):
    # A narrow counter running away from the robot, which may stand at one spot only: from
    # there the map reaches its nearer discs; a few of the farthest it reaches are lost
    # when the base is 2 cm off (found by plain queries of the perturbed poses; the
    # environment check is left out here, the test above has it). A 2 cm / 2 degree error
    # with 4 perturbed poses: the spot reaches nothing robustly under the defaults.
    from bpo_ros.core.placements import robust_reachable, RobustOptions
    error = RobustOptions(position_error_m=0.02, yaw_error_deg=2.0, perturbed_poses=4)
    xs, ys = np.meshgrid(np.arange(0.0, 1.2, 0.01), np.arange(-0.15, 0.15, 0.01))
    cloud = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.75)])
    spot = np.array([[-0.35, 0.0, 0.0]])
    only_the_spot = PlacementOptions(step_yaw_deg=360.0, region=((-0.35, 0.0), (-0.34, 0.01)),
                                     clearance_m=0.0)
    options = replace(QUICK, placements=only_the_spot, min_placements=1, max_placements=1,
                      fine_tune=False, time_with_trajectories=False, search_lift_m=0.3,
                      environment_collision=False, robust=error)
    nominal_plan = plan(cloud, coarse_reach, replace(options, objective='nominal'))
    robust_plan = plan(cloud, coarse_reach, options)
    discs = robust_plan.discs
    nominal = coarse_reach.query(spot, discs.centres, discs.normals, 0.3,
                                 occupancy=None).reachable
    lost = nominal & ~robust_by_hand(coarse_reach, spot, 0.3, discs, nominal,
                                     error, None)
    assert lost.sum() >= 2
    # The function: drops exactly those; no error at all: the nominal answer.
    robust = robust_reachable(coarse_reach, discs, spot, 0.3, nominal, error)
    assert np.array_equal(robust, nominal & ~lost)
    assert np.array_equal(robust_reachable(coarse_reach, discs, spot, 0.3,
                                           nominal, RobustOptions(0.0, 0.0)), nominal)
    # The plans: both stand at the spot facing the counter; the searched matrices differ
    # by the lost discs; the robust plan still cleans them (its nominal coverage) but does
    # not count them robust.
    for result in (nominal_plan, robust_plan):
        assert np.allclose(result.plan.placements[0].pose, spot[0], atol=1e-9)
    row = np.flatnonzero(np.all(np.isclose(robust_plan.problem.poses, spot), axis=1))
    assert np.array_equal(robust_plan.problem.reachable[row[0]], robust[0])
    row = np.flatnonzero(np.all(np.isclose(nominal_plan.problem.poses, spot), axis=1))
    assert np.array_equal(nominal_plan.problem.reachable[row[0]], nominal[0])
    area = discs.areas.sum()
    for result in (nominal_plan, robust_plan):
        assert result.plan.coverage == pytest.approx(discs.areas[nominal[0]].sum() / area)
        assert result.plan.robust_coverage == pytest.approx(discs.areas[robust[0]].sum() / area)
        assert result.plan.robust_coverage < result.plan.coverage
        assert set(result.plan.placements[0].disc_indices) == set(np.flatnonzero(nominal[0]))
    assert robust_plan.summary()['robust_coverage'] == round(robust_plan.plan.robust_coverage, 4)


def test_the_objective_is_a_parameter():
    assert PlannerOptions().objective == 'robust'
    assert planner_options({'planning.objective': 'nominal'}).objective == 'nominal'
    options = planner_options({'planning.robust.position_error_m': 0.03,
                               'planning.robust.perturbed_poses': 8})
    assert (options.robust.position_error_m, options.robust.perturbed_poses) == (0.03, 8)
    with pytest.raises(ConfigurationError, match="objective = 'fastest'"):
        PlannerOptions(objective='fastest')
    with pytest.raises(ConfigurationError, match=r'expected a value in \[0.0, 0.5\]'):
        planner_options({'planning.robust.position_error_m': 0.6})
