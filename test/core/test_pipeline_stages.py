"""The pipeline's stage logic: the front's filter, the choice, a set's plan, the summary."""

from itertools import permutations
import math

from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.core.objectives import PlacementProblem, TourCache
from bpo_ros.core.optimization import NsgaOptions
from bpo_ros.core.pipeline import _non_dominated, _plan_of_set, Plan, plan, PlannedPlacement
from bpo_ros.core.pipeline import PlannerOptions, PlanningResult, select
from bpo_ros.core.placements import PlacementOptions
from bpo_ros.core.surface import SurfaceDiscs
import numpy as np
import pytest


def front_of(pairs):
    return [Plan([], c, None, t, 0.0, 0.0, np.zeros(0, int)) for c, t in pairs]


# -- the Pareto filter ---------------------------------------------------------------------


def kept_by_loops(rows):
    """Keep a row unless another is no worse in all three objectives and better in one."""
    kept = []
    for a in rows:
        beaten = any(b[0] >= a[0] and b[1] <= a[1] and b[2] >= a[2] and
                     (b[0] > a[0] or b[1] < a[1] or b[2] > a[2]) for b in rows)
        kept.append(not beaten)
    return kept


@pytest.mark.parametrize('seed', range(30))
def test_non_dominated_matches_plain_loops(seed):
    rng = np.random.default_rng(1000 + seed)
    rows = int(rng.integers(1, 30))
    if seed % 3 == 0:       # ties and duplicate rows
        values = rng.integers(0, 2, (rows, 3)).astype(float)
    elif seed % 3 == 1:     # ties in one objective at a time
        values = np.column_stack([rng.integers(0, 3, rows) / 2, rng.uniform(10, 20, rows),
                                  rng.integers(0, 3, rows).astype(float)])
    else:
        values = np.column_stack([rng.uniform(0.5, 1, rows), rng.uniform(50, 300, rows),
                                  rng.uniform(0, 5, rows)])
    assert _non_dominated(values).tolist() == kept_by_loops(values.tolist())


def test_non_dominated_by_hand():
    values = np.array([[0.9, 100.0, 1.0],     # kept: the best coverage
                       [0.9, 100.0, 1.0],     # its duplicate: kept too (neither better)
                       [0.8, 50.0, 1.0],      # kept: the fastest
                       [0.8, 60.0, 1.0],      # beaten by row 2 in time alone
                       [0.8, 50.0, 0.5],      # beaten by row 2 in manipulability alone
                       [0.7, 100.0, 2.0],     # kept: the best manipulability
                       [0.85, 100.0, 1.0]])   # beaten by row 0 in coverage alone
    assert _non_dominated(values).tolist() == [True, True, True, False, False, True, False]
    assert _non_dominated(values[:1]).tolist() == [True]


# -- the choice ----------------------------------------------------------------------------


def knee_by_loops(pairs):
    """Nearest (scaled) to the ideal point of best coverage and least time."""
    coverage = [c for c, _ in pairs]
    times = [t for _, t in pairs]
    span_c = max(max(coverage) - min(coverage), 1e-9)
    span_t = max(max(times) - min(times), 1e-9)
    distances = [math.hypot((max(coverage) - c) / span_c, (t - min(times)) / span_t)
                 for c, t in pairs]
    return distances.index(min(distances))


@pytest.mark.parametrize('seed', range(25))
def test_policies_match_plain_loops(seed):
    rng = np.random.default_rng(seed)
    count = int(rng.integers(1, 12))
    pairs = [(float(c), float(t)) for c, t in zip(
        np.round(rng.uniform(0.6, 1.0, count), 2), np.round(rng.uniform(20, 400, count)))]
    front = front_of(pairs)
    target = float(rng.uniform(0.6, 1.0))
    best = max(c for c, _ in pairs)
    fastest_best = min((t, i) for i, (c, t) in enumerate(pairs) if c == best)[1]
    assert select(front, 'max_coverage', target) == fastest_best
    eligible = [(t, i) for i, (c, t) in enumerate(pairs) if c >= target]
    assert select(front, 'min_time', target) == (min(eligible)[1] if eligible
                                                 else fastest_best)
    assert select(front, 'knee', target) == knee_by_loops(pairs)


def test_max_coverage_ties_within_a_millionth_go_to_the_faster():
    front = front_of([(0.97, 120.0), (0.97 + 5e-7, 200.0), (0.9, 10.0)])
    assert select(front, 'max_coverage', 0.95) == 0
    # A coverage better by more than the tie margin wins, however slow.
    front = front_of([(0.97, 120.0), (0.97 + 5e-6, 200.0), (0.9, 10.0)])
    assert select(front, 'max_coverage', 0.95) == 1


def test_min_time_target_is_inclusive_and_falls_back_to_max_coverage():
    front = front_of([(0.95, 100.0), (0.99, 300.0), (0.90, 50.0)])
    assert select(front, 'min_time', 0.95) == 0
    # Rounding of the area sum: 1e-10 short of the target still counts.
    front = front_of([(0.95 - 1e-10, 100.0), (0.99, 300.0), (0.90, 50.0)])
    assert select(front, 'min_time', 0.95) == 0
    front = front_of([(0.95 - 1e-6, 100.0), (0.99, 300.0), (0.90, 50.0)])
    assert select(front, 'min_time', 0.95) == 1
    # Nothing reaches the target: the best coverage (the faster of two ties).
    front = front_of([(0.9, 100.0), (0.93, 300.0), (0.93, 250.0)])
    assert select(front, 'min_time', 0.95) == 2
    # Several reach it: the fastest of those, not the fastest overall.
    front = front_of([(0.90, 10.0), (0.96, 100.0), (0.97, 80.0), (0.99, 90.0)])
    assert select(front, 'min_time', 0.95) == 2


def test_the_robust_objective_chooses_by_robust_coverage():
    front = front_of([(0.99, 100.0), (0.95, 120.0), (0.97, 90.0)])
    for plan_, robust in zip(front, (0.80, 0.90, 0.85)):
        plan_.robust_coverage = robust
    assert select(front, 'max_coverage', 0.95) == 0
    assert select(front, 'max_coverage', 0.95, 'robust') == 1
    assert select(front, 'min_time', 0.95) == 2
    assert select(front, 'min_time', 0.85, 'robust') == 2
    assert select(front, 'min_time', 0.86, 'robust') == 1
    assert select(front, 'knee', 0.95, 'nominal') == select(front, 'knee', 0.95)


def test_knee_scales_a_time_span_under_a_second():
    # Spans 0.2 and 0.5 s: b (0.5, 0.2) -> 0.54 beats c (0, 1) -> 1.
    front = front_of([(0.8, 100.0), (0.9, 100.1), (1.0, 100.5)])
    assert select(front, 'knee', 0.9) == 1


def test_knee_by_hand():
    # Scaled: coverage span 0.2, time span 200 s. Distances to (1.0, 100 s):
    # a: (1, 0) -> 1; b: (0.25, 0.25) -> 0.354; c: (0, 1) -> 1; d: (0.5, 0.1) -> 0.51.
    front = front_of([(0.8, 100.0), (0.95, 150.0), (1.0, 300.0), (0.9, 120.0)])
    assert select(front, 'knee', 0.95) == 1
    # One coverage for all (span 0): the fastest; one time for all: the best coverage.
    assert select(front_of([(0.9, 300.0), (0.9, 100.0), (0.9, 200.0)]), 'knee', 0.9) == 1
    assert select(front_of([(0.8, 100.0), (0.95, 100.0), (0.9, 100.0)]), 'knee', 0.9) == 1
    assert select(front_of([(0.5, 7.0)]), 'knee', 0.9) == 0


# -- a set's plan --------------------------------------------------------------------------


def three_placement_problem():
    """
    Three placements, five discs of areas 1..5, by hand.

    P0 (0, 0) reaches discs 0 (0, 0.5) and 1 (0.3, 0.5); P1 (2, 0) reaches 2 (2, 0.5) and
    3 (2.4, 0.5); P2 (1, 1) reaches disc 1 only, 0.86 m away where P0 is 0.58 m away, so
    P0 cleans it and P2 cleans nothing. Disc 4 (5, 5) is out of reach; P3 (5, -5)
    reaches nothing.
    """
    reachable = np.array([[1, 1, 0, 0, 0], [0, 0, 1, 1, 0], [0, 1, 0, 0, 0], [0, 0, 0, 0, 0]],
                         dtype=bool)
    return PlacementProblem(
        poses=np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.5], [1.0, 1.0, -0.5], [5.0, -5.0, 0.0]]),
        reachable=reachable,
        manipulability=np.array([[0.5, 0.3, 0, 0, 0], [0, 0, 0.2, 0.7, 0],
                                 [0, 0.9, 0, 0, 0], [0, 0, 0, 0, 0]]),
        centres=np.array([[0.0, 0.5, 0.8], [0.3, 0.5, 0.8], [2.0, 0.5, 0.8],
                          [2.4, 0.5, 0.8], [5.0, 5.0, 0.8]]),
        areas=np.array([1.0, 2.0, 3.0, 4.0, 5.0]), pitch_m=0.1, arm_speed_mps=0.1,
        base_speed_mps=0.2)


@pytest.mark.parametrize('genes', [[0, 1, 2], [2, 1, 0], [1, -1, 0], [-1, 2, 1, 0]])
def test_plan_of_a_set_by_hand(genes):
    problem = three_placement_problem()
    lifts = np.array([0.1, 0.2, 0.3, 0.4])
    result, rows = _plan_of_set(problem, TourCache(problem), np.array(genes), lifts)
    # P2 cleans nothing: left out. P0 and P1 in visiting order (either way round).
    assert sorted(rows) == [0, 1] and len(result.placements) == 2
    for placement, row in zip(result.placements, rows):
        assert np.array_equal(placement.pose, problem.poses[row])
        assert placement.lift_m == lifts[row]
        assert placement.joint_solutions is None and placement.path_length_m is None
    by_row = dict(zip(rows, result.placements))
    assert sorted(by_row[0].disc_indices.tolist()) == [0, 1]
    assert sorted(by_row[1].disc_indices.tolist()) == [2, 3]
    # Tours: 0.3 m and 0.4 m at 0.1 m/s; P0's manipulability 0.5 + 0.3, P1's 0.2 + 0.7.
    assert by_row[0].tour_length_m == pytest.approx(0.3)
    assert by_row[1].tour_length_m == pytest.approx(0.4)
    assert by_row[0].cleaning_time_s == pytest.approx(3.0)
    assert by_row[1].cleaning_time_s == pytest.approx(4.0)
    assert by_row[0].manipulability == pytest.approx(0.8)
    assert by_row[1].manipulability == pytest.approx(0.9)
    # Driving between the placements kept (P0 -> P1, 2 m at 0.2 m/s), not through P2.
    assert result.driving_time_s == pytest.approx(10.0)
    assert result.time_s == pytest.approx(3.0 + 4.0 + 10.0)
    assert result.coverage == pytest.approx(10.0 / 15.0)
    assert result.manipulability == pytest.approx(0.5 + 0.3 + 0.2 + 0.7)
    assert result.uncovered.tolist() == [4]
    assert result.verified_coverage is None and result.robust_coverage is None
    # The plan holds copies: changing it leaves the problem as it was.
    result.placements[0].pose[0] = 99.0
    assert problem.poses[rows[0], 0] != 99.0


def test_plan_of_a_set_visits_in_the_shortest_order():
    """Four placements that each clean a disc: the drive is the shortest open path."""
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(0, 3, 4), rng.uniform(0, 3, 4), np.zeros(4)])
    centres = np.column_stack([poses[:, :2] + 0.1, np.full(4, 0.8)])
    problem = PlacementProblem(poses, np.eye(4, dtype=bool), np.eye(4) * 0.1, centres,
                               np.ones(4), 0.1, 0.1, 0.25)
    result, rows = _plan_of_set(problem, TourCache(problem), np.array([3, 0, 2, 1]),
                                np.zeros(4))
    shortest = min(sum(np.linalg.norm(poses[a, :2] - poses[b, :2]) for a, b in zip(p, p[1:]))
                   for p in permutations(range(4)))
    drive = sum(np.linalg.norm(poses[a, :2] - poses[b, :2]) for a, b in zip(rows, rows[1:]))
    assert sorted(rows) == [0, 1, 2, 3]
    assert drive == pytest.approx(shortest)
    assert result.driving_time_s == pytest.approx(shortest / 0.25)
    assert [p.disc_indices.tolist() for p in result.placements] == [[r] for r in rows]
    assert result.time_s == pytest.approx(shortest / 0.25)      # one disc each: no tour


def test_plan_of_one_placement_has_no_driving():
    problem = three_placement_problem()
    result, rows = _plan_of_set(problem, TourCache(problem), np.array([1, -1]),
                                np.array([0.1, 0.2, 0.3, 0.4]))
    assert rows == [1] and result.driving_time_s == 0.0
    assert result.time_s == pytest.approx(4.0)
    assert result.coverage == pytest.approx(7.0 / 15.0)
    assert result.uncovered.tolist() == [0, 1, 4]
    alone, rows = _plan_of_set(problem, TourCache(problem), np.array([2, -1]), np.zeros(4))
    # P2 alone cleans disc 1: its plan, with its manipulability there.
    assert rows == [2] and alone.manipulability == pytest.approx(0.9)
    # A placement that reaches nothing: an empty plan, no driving.
    empty, rows = _plan_of_set(problem, TourCache(problem), np.array([3, -1]), np.zeros(4))
    assert rows == [] and empty.placements == []
    assert (empty.coverage, empty.time_s, empty.driving_time_s, empty.manipulability) == \
        (0.0, 0.0, 0.0, 0.0)
    assert empty.uncovered.tolist() == [0, 1, 2, 3, 4]


def robust_problem():
    """
    Robust and exact-pose reach differ, by hand (areas 1..6; mount at the base).

    P0 (0, 0), P1 (2, 0), P2 (0.3, 1). Robustly: P0 reaches discs 0 (0, 0.5) and 1 (0.3,
    0.5), P1 disc 2 (2, 0.5), P2 nothing. At the exact poses also: P0 disc 5 (0.3, 1.3),
    P1 disc 3 (2.4, 0.5), P2 discs 1 and 5. Disc 1 stays with P0 (robust), though P2 is
    nearer (0.5 against 0.58 m); disc 3 goes to P1, disc 5 to the nearer P2 (0.3 m),
    disc 6 (0, 0.2) to P0, the only one reaching it; disc 4 (5, 5) to nobody.
    """
    robust = np.zeros((3, 7), dtype=bool)
    robust[0, [0, 1]] = robust[1, 2] = True
    nominal = robust.copy()
    nominal[0, [5, 6]] = nominal[1, 3] = nominal[2, 1] = nominal[2, 5] = True
    manipulability = np.zeros((3, 7))
    manipulability[0, [0, 1, 5, 6]] = [0.5, 0.3, 0.1, 0.2]
    manipulability[1, [2, 3]] = [0.2, 0.7]
    manipulability[2, [1, 5]] = [0.9, 0.4]
    problem = PlacementProblem(
        poses=np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.5], [0.3, 1.0, -0.5]]),
        reachable=robust, manipulability=manipulability,
        centres=np.array([[0.0, 0.5, 0.8], [0.3, 0.5, 0.8], [2.0, 0.5, 0.8],
                          [2.4, 0.5, 0.8], [5.0, 5.0, 0.8], [0.3, 1.3, 0.8],
                          [0.0, 0.2, 0.8]]),
        areas=np.arange(1.0, 8.0), pitch_m=0.1, arm_speed_mps=0.1, base_speed_mps=0.2)
    return problem, nominal


@pytest.mark.parametrize('genes', [[0, 1, 2], [2, -1, 1, 0]])
def test_plan_of_a_set_with_the_robust_objective_by_hand(genes):
    problem, nominal = robust_problem()
    result, rows = _plan_of_set(problem, TourCache(problem), np.array(genes),
                                np.array([0.1, 0.2, 0.3]), nominal)
    assert sorted(rows) == [0, 1, 2]
    by_row = {row: sorted(p.disc_indices.tolist()) for row, p in zip(rows, result.placements)}
    assert by_row == {0: [0, 1, 6], 1: [2, 3], 2: [5]}
    # Both coverages: what the placements clean (23 of 28), what they reach robustly (6).
    assert result.coverage == pytest.approx(23 / 28)
    assert result.robust_coverage == pytest.approx(6 / 28)
    assert result.uncovered.tolist() == [4]
    # Manipulability of the discs each cleans: 0.5 + 0.3 + 0.2, 0.2 + 0.7, 0.4 (not
    # P2's 0.9 at disc 1).
    assert result.manipulability == pytest.approx(1.0 + 0.9 + 0.4)
    # Visiting P0, P2, P1 (or back): 1.044 + 1.972 m at 0.2 m/s; tours 0.6, 0.4, 0 m.
    drive = (np.hypot(0.3, 1.0) + np.hypot(1.7, 1.0)) / 0.2
    assert result.driving_time_s == pytest.approx(drive)
    assert rows[1] == 2
    assert result.time_s == pytest.approx(6.0 + 4.0 + drive)


# -- the summary ---------------------------------------------------------------------------


def planning_result(verified=0.81234, robust=None, path_length=1.23456):
    placements = [
        PlannedPlacement(pose=np.array([1.23456, -0.98765, 0.5]), lift_m=0.12345,
                         disc_indices=np.array([3, 1, 2]), manipulability=0.5,
                         tour_length_m=2.34567, cleaning_time_s=45.678,
                         path_length_m=path_length),
        PlannedPlacement(pose=np.array([0.0, 2.0, -math.pi / 4]), lift_m=0.0,
                         disc_indices=np.array([0]), manipulability=0.25, tour_length_m=0.0,
                         cleaning_time_s=5.04)]
    chosen = Plan(placements, coverage=0.876543, verified_coverage=verified, time_s=123.456,
                  driving_time_s=12.345, manipulability=1.23456, uncovered=np.array([4, 5]),
                  unverified=np.array([2]), robust_coverage=robust)
    discs = SurfaceDiscs(centres=np.zeros((6, 3)), normals=np.tile([0, 0, 1.0], (6, 1)),
                         radii=np.full(6, 0.04), areas=np.ones(6))
    return PlanningResult(plan=chosen, front=[chosen, chosen, chosen], discs=discs,
                          favoured_poses=np.zeros((9, 3)),
                          timings={'surface_discs': 0.12345, 'total': 1.98765},
                          stats={'discs': 6, 'front_size': 3}, provenance={'seed': 42},
                          history={})


def test_summary_rounds_and_names_everything():
    summary = planning_result(robust=0.654321).summary()
    assert summary == {
        'coverage': 0.8765, 'verified_coverage': 0.8123, 'robust_coverage': 0.6543,
        'time_s': 123.5, 'driving_time_s': 12.3, 'manipulability': 1.235, 'discs': 6,
        'uncovered': [4, 5], 'unverified': [2],
        'placements': [
            {'x_m': 1.235, 'y_m': -0.988, 'yaw_deg': 28.6, 'lift_m': 0.123, 'discs': 3,
             'tour_length_m': 2.35, 'path_length_m': 1.23, 'cleaning_time_s': 45.7},
            {'x_m': 0.0, 'y_m': 2.0, 'yaw_deg': -45.0, 'lift_m': 0.0, 'discs': 1,
             'tour_length_m': 0.0, 'path_length_m': None, 'cleaning_time_s': 5.0}],
        'front_size': 3, 'counts': {'discs': 6, 'front_size': 3},
        'timings_s': {'surface_discs': 0.123, 'total': 1.988}, 'seed': 42}
    assert all(type(i) is int for i in summary['uncovered'] + summary['unverified'])


def test_summary_of_an_unverified_plan():
    summary = planning_result(verified=None, robust=None, path_length=None).summary()
    assert summary['verified_coverage'] is None and summary['robust_coverage'] is None
    assert summary['placements'][0]['path_length_m'] is None


# -- the stages in order (one whole plan: left out of the mutation runs) ------------------


QUICK = PlannerOptions(optimization=NsgaOptions(population_size=8, generations=3),
                       placements=PlacementOptions(step_x_m=0.15, step_y_m=0.15,
                                                   region=((-1.4, -1.2), (1.4, 1.2))),
                       min_placements=1, max_placements=2, fine_tune=False,
                       verify_with_ik=False, time_with_trajectories=False)


def test_whole_plan_runs_the_stages_in_order_and_hands_on_their_results(
        reference_robot, coarse_reach, small_table):
    stages = []
    result = plan(small_table, coarse_reach, QUICK, seed=2,
                  progress=lambda stage, info: stages.append(stage))
    order = [s for i, s in enumerate(stages) if i == 0 or stages[i - 1] != s]
    assert order == ['surface_discs', 'favoured_placements', 'optimization', 'tours',
                     'final_check']
    assert set(result.timings) == set(order) | {'total'}
    assert result.stats['discs'] == len(result.discs)
    assert result.problem.reachable.shape == (len(result.favoured_poses), len(result.discs))
    # The front is filtered on the searched coverage (robust by default: no member
    # dominated by another) and sorted by time.
    assert QUICK.objective == 'robust'
    values = [[p.robust_coverage, p.time_s, p.manipulability] for p in result.front]
    assert all(kept_by_loops(values))
    assert [p.time_s for p in result.front] == sorted(p.time_s for p in result.front)
    assert result.stats['front_size'] == len(result.front)
    # Unverified (no IK stage): nothing claimed.
    assert result.plan.verified_coverage is None
    assert set(result.history) == {1, 2}


def test_whole_plan_cancel_stops_before_the_next_stage(
        reference_robot, coarse_reach, small_table):
    stages = []

    def cancelled():
        return 'favoured_placements' in stages     # once favoured placements has started
    # Answered inside favoured_placements (the lift choice's robust check and the map
    # query check between blocks), at the latest before optimization starts.
    with pytest.raises(PlanningCancelled,
                       match='during the (robust )?reachability (query|check)|before stage '
                             'optimization'):
        plan(small_table, coarse_reach, QUICK, seed=2,
             progress=lambda stage, info: stages.append(stage), cancelled=cancelled)
    assert stages == ['surface_discs', 'favoured_placements']
