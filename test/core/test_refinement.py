"""
Fine-tuning against a brute-force local search, and the rows it keeps against asking anew.

Also: a local optimum at the end, clear of keep-out polygons, cancels, options.
"""

from dataclasses import replace
import itertools
import math
import sys
from types import SimpleNamespace

from bpo_ros.core import refinement
from bpo_ros.core.arm_reach import ArmReach
from bpo_ros.core.environment import Occupancy
from bpo_ros.core.errors import ConfigurationError, PlanningCancelled
from bpo_ros.core.floor_polygons import polygons_overlap, transform_polygon
from bpo_ros.core.objectives import evaluate, PlacementProblem
from bpo_ros.core.placement_query import robust_reachable, RobustOptions
from bpo_ros.core.placements import collision_free, FloorFootprint, PlacementOptions
from bpo_ros.core.placements import search_problem
from bpo_ros.core.refinement import refine, refine_chosen, RefinementOptions
from bpo_ros.core.surface import fit_slds
import numpy as np
import pytest

FIELDS = ('poses', 'lifts_m', 'reachable', 'manipulability', 'config_index',
          'first_joint_rad', 'robust_reachable')


@pytest.fixture(scope='module')
def table_problem(reference_robot, coarse_reach, small_table):
    """Search the small table (robust, environment check); pick two placements to tune."""
    points = np.array(small_table)
    discs = fit_slds(points)
    fixture = FloorFootprint(points, 0.02, 0.05)
    occupancy = Occupancy(points, 0.02)
    options = PlacementOptions(step_x_m=0.1, step_y_m=0.1, region=((-1.4, -1.2), (1.4, 1.2)))
    problem, favoured, _ = search_problem(coarse_reach, discs, points, options,
                                          (), 0.2, occupancy, fixture, RobustOptions())
    # Two placements on opposite sides that each reach a fair share: room to move.
    reached = problem.reachable.sum(axis=1)
    left = np.flatnonzero(favoured.poses[:, 0] < 0)
    right = np.flatnonzero(favoured.poses[:, 0] > 0)
    chosen = [left[np.argmax(reached[left])], right[np.argmax(reached[right])]]
    return discs, fixture, occupancy, problem, favoured.poses[chosen]


def counted(arm_reach, monkeypatch):
    """Count the map's queries and the placements they ask."""
    asked = {'queries': 0, 'poses': 0}
    query = arm_reach.query

    def counting(poses, *args, **kwargs):
        asked['queries'] += 1
        asked['poses'] += len(poses)
        return query(poses, *args, **kwargs)
    monkeypatch.setattr(arm_reach, 'query', counting)
    return asked


@pytest.mark.parametrize('robust', [None, RobustOptions()])
def test_kept_rows_give_the_result_of_asking_anew(reference_robot, coarse_map, table_problem,
                                                  monkeypatch, robust, coarse_reach):
    discs, fixture, occupancy, problem, poses = table_problem
    lifts = np.full(len(poses), 0.2)
    options = RefinementOptions(max_rounds=4)

    def tuned():
        return refine(coarse_reach, discs, poses, lifts, fixture, (), problem,
                      options, occupancy=occupancy, robust=robust)
    with monkeypatch.context() as patch:
        patch.setattr(refinement, '_KEPT_PAIRS', 0)        # nothing kept: every row asked
        anew_asked = counted(coarse_reach, patch)
        anew = tuned()
    kept_asked = counted(coarse_reach, monkeypatch)
    kept = tuned()
    assert anew.moves >= 2 and kept.moves == anew.moves
    for name in FIELDS:
        if robust is None and name == 'robust_reachable':
            continue
        assert np.array_equal(getattr(kept, name), getattr(anew, name)), name
    # The rows kept are really used: fewer placements asked.
    assert kept_asked['poses'] < 0.9 * anew_asked['poses'], (kept_asked, anew_asked)


# --- fine-tuning against a brute-force local search (shares no code with refinement) ---

def _set_scores(coarse_reach, discs, problem, poses, lifts, occupancy, robust):
    """(coverage, time) of the whole set (poses, lifts), each row asked anew."""
    answer = coarse_reach.query(poses, discs.centres, discs.normals, lift_heights_m=lifts,
                                occupancy=occupancy)
    reach = answer.reachable
    if robust is not None:
        reach = robust_reachable(coarse_reach, discs, poses, lifts, reach, robust, occupancy)
    whole = PlacementProblem(
        poses=poses, reachable=reach, manipulability=answer.manipulability,
        centres=problem.centres, areas=problem.areas, pitch_m=problem.pitch_m,
        arm_speed_mps=problem.arm_speed_mps, base_speed_mps=problem.base_speed_mps,
        mount_offset_m=problem.mount_offset_m)
    scores = evaluate(whole, np.arange(len(poses))[None])
    return float(scores.coverage[0]), float(scores.time_s[0]), answer, reach


def _stage_moves(reference_robot, pose, lift, stage, options):
    """Return the moves of one stage, in the order the docstring's search tries them."""
    if stage == 'lift':
        low, high = reference_robot.lift_limits_m
        return [(pose, level) for level in np.linspace(low, high, options.lift_levels)]
    offsets = np.arange(-options.steps, options.steps + 1)
    moves = []
    for dx, dy, turn in itertools.product(offsets * options.step_xy_m,
                                          offsets * options.step_xy_m,
                                          offsets * math.radians(options.step_yaw_deg)):
        yaw = math.atan2(math.sin(pose[2] + turn), math.cos(pose[2] + turn))
        moves.append((np.array([pose[0] + dx, pose[1] + dy, yaw]), lift))
    return moves


def _scored_moves(coarse_reach, reference_robot, discs, fixture, problem, poses, lifts,
                  slot, stage, options, occupancy, robust):
    """Yield each collision-free move of one stage of ``slot``: pose, lift, coverage, time."""
    for pose, lift in _stage_moves(reference_robot, poses[slot], lifts[slot], stage, options):
        if not collision_free(pose[None], reference_robot.footprint, fixture, [])[0]:
            continue
        trial_poses, trial_lifts = poses.copy(), lifts.copy()
        trial_poses[slot], trial_lifts[slot] = pose, lift
        yield (pose, lift) + _set_scores(coarse_reach, discs, problem, trial_poses,
                                         trial_lifts, occupancy, robust)[:2]


def brute_force_refine(coarse_reach, reference_robot, discs, fixture, problem, poses, lifts,
                       options, occupancy, robust):
    """
    Run the local search as the module's docstring states it, each move scored on its own.

    Each placement in turn, its lift sweep then its pose grid; of a stage's collision-free
    moves the best (coverage to 1e-6 first, then time; the first of equals) is taken when
    it raises coverage by more than 1e-6, or keeps it within 1e-6 and saves more than
    1e-6 s. Rounds until none moves. Returns the poses, lifts and moves.
    """
    poses, lifts = np.array(poses, dtype=float), np.array(lifts, dtype=float)
    moves = 0
    for _ in range(options.max_rounds):
        moved = False
        for slot in range(len(poses)):
            for stage in ('lift', 'pose'):
                now = _set_scores(coarse_reach, discs, problem, poses, lifts, occupancy,
                                  robust)[:2]
                tried = [(-round(coverage, 6), time_s, k, pose, lift, coverage)
                         for k, (pose, lift, coverage, time_s) in enumerate(_scored_moves(
                             coarse_reach, reference_robot, discs, fixture, problem, poses,
                             lifts, slot, stage, options, occupancy, robust))]
                if not tried:
                    continue
                _, time_s, _, pose, lift, coverage = min(tried, key=lambda t: t[:3])
                if coverage > now[0] + 1e-6 or (abs(coverage - now[0]) <= 1e-6 and
                                                time_s < now[1] - 1e-6):
                    poses[slot], lifts[slot] = pose, lift
                    moves += 1
                    moved = True
        if not moved:
            break
    return poses, lifts, moves


@pytest.mark.parametrize('robust', [None, RobustOptions()])
def test_fine_tuning_is_the_local_search_it_states(reference_robot, table_problem, robust,
                                                   coarse_reach):
    discs, fixture, occupancy, problem, poses = table_problem
    lifts = np.full(len(poses), 0.2)
    options = RefinementOptions(max_rounds=4)
    tuned = refine(coarse_reach, discs, poses, lifts, fixture, (), problem, options,
                   occupancy=occupancy, robust=robust)
    want_poses, want_lifts, want_moves = brute_force_refine(
        coarse_reach, reference_robot, discs, fixture, problem, poses, lifts, options,
        occupancy, robust)
    assert want_moves >= 2
    assert tuned.moves == want_moves
    assert np.allclose(tuned.poses, want_poses, atol=1e-12), (tuned.poses, want_poses)
    assert np.allclose(tuned.lifts_m, want_lifts, atol=1e-12), (tuned.lifts_m, want_lifts)
    # The rows returned are the map's for the tuned placements, asked anew.
    _, _, answer, reach = _set_scores(coarse_reach, discs, problem, tuned.poses,
                                      tuned.lifts_m, occupancy, robust)
    assert np.array_equal(tuned.reachable, answer.reachable)
    assert np.array_equal(tuned.manipulability, answer.manipulability)
    assert np.array_equal(tuned.config_index, answer.config_index)
    assert np.array_equal(tuned.first_joint_rad, answer.first_joint_rad)
    if robust is not None:
        assert np.array_equal(tuned.robust_reachable, reach)


def test_fine_tuning_ends_where_no_move_of_a_stage_is_better(reference_robot, table_problem,
                                                             coarse_reach):
    # Rounds enough to converge: the result is a local optimum of every placement's stages.
    discs, fixture, occupancy, problem, poses = table_problem
    lifts = np.full(len(poses), 0.2)
    options = RefinementOptions(max_rounds=30)
    tuned = refine(coarse_reach, discs, poses, lifts, fixture, (), problem, options,
                   occupancy=occupancy)
    start = _set_scores(coarse_reach, discs, problem, poses, lifts, occupancy, None)
    end = _set_scores(coarse_reach, discs, problem, tuned.poses, tuned.lifts_m, occupancy,
                      None)
    assert tuned.moves >= 2
    assert end[0] > start[0] + 1e-6 or (end[0] >= start[0] - 1e-6 and end[1] < start[1])
    for slot in range(len(poses)):
        for stage in ('lift', 'pose'):
            for pose, lift, coverage, time_s in _scored_moves(
                    coarse_reach, reference_robot, discs, fixture, problem, tuned.poses,
                    tuned.lifts_m, slot, stage, options, occupancy, None):
                assert coverage <= end[0] + 1e-6, (slot, stage, pose, lift)
                assert not (abs(coverage - end[0]) <= 1e-6 and time_s < end[1] - 1e-6), \
                    (slot, stage, pose, lift)


def test_fine_tuned_moves_stay_clear_of_keep_out_and_fixture(reference_robot, table_problem,
                                                             coarse_reach):
    # A small keep-out polygon where a placement's free search ended: that move is refused,
    # and every footprint stays out of it and out of the fixture's.
    discs, fixture, occupancy, problem, poses = table_problem
    lifts = np.full(len(poses), 0.2)
    options = RefinementOptions(max_rounds=6, step_xy_m=0.03)
    free = refine(coarse_reach, discs, poses, lifts, fixture, (), problem, options,
                  occupancy=occupancy)
    moved = np.flatnonzero(np.any(np.abs(free.poses[:, :2] - poses[:, :2]) > 1e-9, axis=1))
    assert len(moved)
    slot = int(moved[0])
    # A small square just inside a corner of the footprint the free search ended at, where
    # no starting footprint is.
    final = transform_polygon(reference_robot.footprint, free.poses[slot:slot + 1])[0]
    keep_out = None
    for corner in final:
        inside = corner + 0.015 * (free.poses[slot, :2] - corner) / \
            np.linalg.norm(free.poses[slot, :2] - corner)
        square = [inside + 0.004 * np.array(offset)
                  for offset in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        if collision_free(poses, reference_robot.footprint, fixture, [np.array(square)]).all():
            keep_out = [np.array(square)]
            break
    assert keep_out is not None
    kept = refine(coarse_reach, discs, poses, lifts, fixture, keep_out, problem, options,
                  occupancy=occupancy)
    # The chosen plan's fine-tuning honours them too.
    chosen = refine_chosen(coarse_reach, discs, poses, lifts, fixture, keep_out, problem,
                           options, RobustOptions(), False, occupancy=occupancy)
    assert np.array_equal(chosen.poses, kept.poses)
    outlines = transform_polygon(reference_robot.footprint, kept.poses)
    assert not polygons_overlap(outlines, keep_out[0]).any()
    assert collision_free(kept.poses, reference_robot.footprint, fixture, keep_out).all()
    assert collision_free(free.poses, reference_robot.footprint, fixture, []).all()
    assert not np.allclose(kept.poses[slot], free.poses[slot])


def test_without_fine_tuning_the_placements_are_only_asked(reference_robot, table_problem,
                                                           coarse_reach):
    discs, fixture, occupancy, problem, poses = table_problem
    lifts = np.array([0.2, 0.35])
    robust = RobustOptions()
    asked = refine_chosen(coarse_reach, discs, poses, lifts, fixture, (), problem,
                          RefinementOptions(), robust, robust_objective=False,
                          occupancy=occupancy, fine_tune=False)
    assert asked.moves == 0
    assert np.array_equal(asked.poses, poses) and np.array_equal(asked.lifts_m, lifts)
    _, _, answer, reach = _set_scores(coarse_reach, discs, problem, poses, lifts, occupancy,
                                      robust)
    assert np.array_equal(asked.reachable, answer.reachable)
    assert np.array_equal(asked.robust_reachable, reach)
    # The share the environment check takes: the map's answer without it, less with it.
    unchecked = coarse_reach.query(poses, discs.centres, discs.normals,
                                   lift_heights_m=lifts).reachable.any(axis=0)
    checked = answer.reachable.any(axis=0)
    assert (unchecked & ~checked).any()
    want = (discs.areas[unchecked].sum() - discs.areas[checked].sum()) / discs.areas.sum()
    assert asked.environment_lost_coverage == pytest.approx(want, abs=1e-12)
    assert refine_chosen(coarse_reach, discs, poses, lifts, fixture, (), problem,
                         RefinementOptions(), robust, robust_objective=False,
                         fine_tune=False).environment_lost_coverage is None


@pytest.mark.parametrize('robust_objective', [False, True])
def test_the_chosen_plan_is_tuned_on_its_objective_and_carries_both_rows(
        reference_robot, table_problem, coarse_reach, robust_objective):
    discs, fixture, occupancy, problem, poses = table_problem
    lifts = np.full(len(poses), 0.2)
    robust = RobustOptions()
    options = RefinementOptions(max_rounds=3)
    chosen = refine_chosen(coarse_reach, discs, poses, lifts, fixture, (), problem, options,
                           robust, robust_objective, occupancy=occupancy)
    want_poses, want_lifts, want_moves = brute_force_refine(
        coarse_reach, reference_robot, discs, fixture, problem, poses, lifts, options,
        occupancy, robust if robust_objective else None)
    assert chosen.moves == want_moves >= 1
    assert np.allclose(chosen.poses, want_poses, atol=1e-12)
    assert np.allclose(chosen.lifts_m, want_lifts, atol=1e-12)
    _, _, answer, reach = _set_scores(coarse_reach, discs, problem, want_poses, want_lifts,
                                      occupancy, robust)
    assert np.array_equal(chosen.reachable, answer.reachable)
    assert np.array_equal(chosen.robust_reachable, reach)
    assert reach.sum() < answer.reachable.sum()     # the robust rows are their own
    unchecked = coarse_reach.query(want_poses, discs.centres, discs.normals,
                                   lift_heights_m=want_lifts).reachable.any(axis=0)
    want = (discs.areas[unchecked].sum() - discs.areas[answer.reachable.any(axis=0)].sum()) \
        / discs.areas.sum()
    assert chosen.environment_lost_coverage == pytest.approx(want, abs=1e-12)


def in_robust_check() -> bool:
    """Tell whether the caller runs inside robust_reachable (a cancel flag answering so)."""
    frame = sys._getframe(1)
    while frame is not None and frame.f_code.co_name != 'robust_reachable':
        frame = frame.f_back
    return frame is not None


def test_a_cancel_is_seen_inside_the_fine_tunings_robust_check(table_problem, coarse_reach):
    # The flag answers True only when asked from within the robust check: fine-tuning must
    # hand it on there, or a cancel waits for the check's every query.
    discs, fixture, occupancy, problem, poses = table_problem
    with pytest.raises(PlanningCancelled, match='robust reachability check'):
        refine(coarse_reach, discs, poses, np.full(len(poses), 0.2), fixture, (), problem,
               RefinementOptions(max_rounds=2), occupancy=occupancy, robust=RobustOptions(),
               cancelled=in_robust_check)


def test_a_move_is_better_by_coverage_first_then_time():
    better = refinement._better
    assert better((0.601, 500.0), (0.6, 100.0))          # more coverage, however slow
    assert not better((0.5, 10.0), (0.6, 100.0))         # less coverage, however fast
    assert better((0.6 + 5e-7, 99.0), (0.6, 100.0))      # the same coverage, faster
    assert not better((0.6 - 5e-7, 100.0 - 5e-7), (0.6, 100.0))   # nor by a microsecond
    assert not better((0.6, 100.0), (0.6, 100.0))


def test_a_robot_without_lift_travel_has_no_lift_stage(reference_robot):
    fixed = SimpleNamespace(lift_limits_m=(0.3, 0.3))
    options = RefinementOptions(steps=2)
    pose = np.array([0.1, -0.5, 3.1])
    poses, lifts = refinement._neighbours(pose, 0.3, 'lift', fixed, options)
    assert poses.shape == (0, 3) and lifts.shape == (0,)
    poses, lifts = refinement._neighbours(pose, 0.3, 'pose', fixed, options)
    assert poses.shape == (125, 3) and np.all(lifts == 0.3)
    # The pose grid wraps its yaws into [-pi, pi].
    assert np.all(np.abs(poses[:, 2]) <= math.pi) and np.any(poses[:, 2] < 0)


@pytest.mark.parametrize('name, value, message', [
    ('step_xy_m', 0.0, r'step_xy_m = 0.0; expected a number in \[0.0001, 1.0\]'),
    ('step_xy_m', 1.5, r'step_xy_m = 1.5; expected a number in \[0.0001, 1.0\]'),
    ('step_yaw_deg', 0.005, r'step_yaw_deg = 0.005; expected a number in \[0.01, 180.0\]'),
    ('step_yaw_deg', 180.5, r'step_yaw_deg = 180.5; expected a number in \[0.01, 180.0\]'),
    ('steps', 0, r'steps = 0; expected a whole number in \[1, 1000\]'),
    ('steps', 2.5, r'steps = 2.5; expected a whole number in \[1, 1000\]'),
    ('lift_levels', 0, r'lift_levels = 0; expected a whole number in \[1, 1000\]'),
    ('lift_levels', 1001, r'lift_levels = 1001; expected a whole number in \[1, 1000\]'),
    ('max_rounds', -1, r'max_rounds = -1; expected a whole number in \[0, 1000\]'),
])
def test_refinement_options_out_of_range_are_named(name, value, message):
    with pytest.raises(ConfigurationError, match=f'^{message}$'):
        RefinementOptions(**{name: value})


@pytest.mark.parametrize('name, value', [('step_xy_m', 1.0), ('step_yaw_deg', 0.01),
                                         ('step_yaw_deg', 180.0), ('lift_levels', 1),
                                         ('max_rounds', 0), ('steps', 1000)])
def test_refinement_options_at_their_bounds_are_taken(name, value):
    assert getattr(RefinementOptions(**{name: value}), name) == value


def recorded_stages(monkeypatch) -> list:
    """Record the slot of every stage whose moves fine-tuning scores (``_best_move``)."""
    stages, best_move = [], refinement._best_move
    monkeypatch.setattr(refinement, '_best_move',
                        lambda *a: (stages.append(a[4]), best_move(*a))[1])
    return stages


def test_fine_tuning_keeps_at_most_its_bound_of_rows_and_stops_a_round_early(
        table_problem, coarse_reach, monkeypatch):
    discs, fixture, occupancy, problem, poses = table_problem
    made, stages = [], recorded_stages(monkeypatch)

    class Recorded(refinement._MapAnswers):
        def __init__(self, *args):
            super().__init__(*args)
            made.append(self)
    monkeypatch.setattr(refinement, '_MapAnswers', Recorded)
    monkeypatch.setattr(refinement, '_KEPT_PAIRS', 7 * len(discs))     # room for 7 rows
    tuned = refine(coarse_reach, discs, poses, np.full(len(poses), 0.2), fixture, (),
                   problem, RefinementOptions(max_rounds=30), occupancy=occupancy,
                   robust=RobustOptions())
    kept = made[0]
    assert len(kept._nominal) + len(kept._robust) == 7
    # Rounds until one moves nothing (every stage of the table has moves to try): the
    # moves, then one round more, far fewer than 30.
    rounds = len(stages) // (2 * len(poses))
    assert len(stages) == rounds * 2 * len(poses)
    assert tuned.moves >= rounds - 1 >= 1 and rounds < 30


def test_a_cancel_in_fine_tuning_names_it(table_problem, coarse_reach):
    discs, fixture, occupancy, problem, poses = table_problem
    with pytest.raises(PlanningCancelled, match='^cancelled during fine-tuning$'):
        refine(coarse_reach, discs, poses, np.full(len(poses), 0.2), fixture, (), problem,
               RefinementOptions(), occupancy=occupancy, cancelled=lambda: True)


def test_a_cancel_between_stages_is_seen_at_the_next_stage(table_problem, coarse_reach,
                                                           monkeypatch):
    # True from the second look on: the round's look, then the first stage's, before any
    # move of it is scored.
    discs, fixture, occupancy, problem, poses = table_problem
    looks, scored = [], recorded_stages(monkeypatch)

    def cancelled():
        looks.append(1)
        return len(looks) >= 2
    with pytest.raises(PlanningCancelled, match='^cancelled during fine-tuning$'):
        refine(coarse_reach, discs, poses, np.full(len(poses), 0.2), fixture, (), problem,
               RefinementOptions(), occupancy=occupancy, cancelled=cancelled)
    assert len(looks) == 2 and not scored


@pytest.mark.parametrize('robust_objective', [False, True])
def test_the_chosen_plans_fine_tuning_and_robust_rows_see_a_cancel(
        table_problem, coarse_reach, robust_objective):
    discs, fixture, occupancy, problem, poses = table_problem
    lifts = np.full(len(poses), 0.2)
    # Seen first where the work starts: the searched rows' robust check (robust objective)
    # or the first round.
    with pytest.raises(PlanningCancelled, match='^cancelled during ' + (
            'the robust reachability check$' if robust_objective else 'fine-tuning$')):
        refine_chosen(coarse_reach, discs, poses, lifts, fixture, (), problem,
                      RefinementOptions(), RobustOptions(), robust_objective,
                      occupancy=occupancy, cancelled=lambda: True)
    # Not fine-tuned: the robust rows are still asked, and see it.
    with pytest.raises(PlanningCancelled, match='robust reachability check'):
        refine_chosen(coarse_reach, discs, poses, lifts, fixture, (), problem,
                      RefinementOptions(), RobustOptions(), robust_objective,
                      occupancy=occupancy, fine_tune=False, cancelled=in_robust_check)


def test_a_robot_without_lift_travel_is_fine_tuned_on_its_pose_grid(
        reference_robot, coarse_map, table_problem):
    discs, fixture, occupancy, problem, poses = table_problem
    fixed = replace(reference_robot, lift_limits_m=(0.2, 0.2))
    tuned = refine(ArmReach(fixed, coarse_map), discs, poses, np.full(len(poses), 0.2),
                   fixture, (), problem, RefinementOptions(max_rounds=3),
                   occupancy=occupancy)
    assert tuned.moves >= 1 and np.all(tuned.lifts_m == 0.2)
    assert not np.allclose(tuned.poses, poses)
