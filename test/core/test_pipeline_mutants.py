"""
The stage seams plan() is made of (b059267): the front's plans, the final plan, the clock.

Fast, so mutation testing runs them per mutant (the whole-plan tests take minutes):
``_front`` against plain-loop Pareto filtering of every set's plan, ``_final_plan`` by
hand, ``_Stages`` against a hand-kept record of what it was told.
"""

from dataclasses import replace
import time

from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.core.objectives import PlacementProblem, TourCache
from bpo_ros.core.pipeline import _final_plan, _front, _plan_of_set, _Stages
from bpo_ros.core.refinement import RefinedSet
from bpo_ros.core.tour import open_tour
import numpy as np
import pytest

from .test_pipeline_stages import kept_by_loops

SETS = np.array([[0, 1], [3, 1], [0, -1], [3, -1], [1, 2], [0, 2], [2, -1], [1, 0]])
LIFTS = np.array([0.1, 0.2, 0.3, 0.4])


def line_problem():
    """
    Four placements that each reach one disc (no tour: time is driving), by hand.

    P0 (0, 0), P1 (1, 0), P2 (3, 0) reach discs 0, 1, 2 (areas 1, 2, 3) with
    manipulability 0.5, 0.6, 0.4; P3 (0, 0.5) reaches disc 0 with 0.1. So P3 alone is
    beaten by P0 alone, {P3, P1} by {P0, P1} (a longer drive), {P0, P2} by {P1, P2}.
    """
    reachable = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=bool)
    return PlacementProblem(
        poses=np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 0.5, 0.0]]),
        reachable=reachable,
        manipulability=reachable * np.array([[0.5], [0.6], [0.4], [0.1]]),
        centres=np.array([[0.0, 0.5, 0.8], [1.0, 0.5, 0.8], [3.0, 0.5, 0.8]]),
        areas=np.array([1.0, 2.0, 3.0]), pitch_m=0.1, arm_speed_mps=0.1,
        base_speed_mps=0.2)


def front_by_loops(problem, nominal, objective):
    """Every set's plan, the non-dominated ones kept by plain loops, fastest first."""
    plans = [_plan_of_set(problem, TourCache(problem), genes, LIFTS, nominal)[0]
             for genes in SETS]
    rows = [((p.robust_coverage if objective == 'robust' else p.coverage), p.time_s,
             p.manipulability) for p in plans]
    kept = [p for p, keep in zip(plans, kept_by_loops(rows)) if keep]
    return sorted(kept, key=lambda p: p.time_s)


def summary(plans):
    """Return each plan's objectives and poses, to 1e-9."""
    def rounded(value):
        return None if value is None else round(value, 9)
    return [(rounded(p.coverage), rounded(p.robust_coverage), rounded(p.time_s),
             rounded(p.manipulability), [q.pose.tolist() for q in p.placements])
            for p in plans]


def test_front_keeps_the_non_dominated_plans_fastest_first():
    problem = line_problem()
    front = _front(problem, SETS, LIFTS, None, 'nominal')
    expected = front_by_loops(problem, None, 'nominal')
    assert summary(front) == summary(expected)
    # {P3}, {P3, P1} and {P0, P2} are beaten; {P0, P1} twice (as [1, 0] too).
    assert len(front) == len(SETS) - 3
    assert [p.time_s for p in front] == sorted(p.time_s for p in front)
    assert all(p.robust_coverage is None for p in front)


def test_front_of_the_robust_objective_filters_on_robust_coverage():
    """P1 reaches disc 1 only at its exact pose: robustly it covers nothing."""
    problem = line_problem()
    robust = problem.reachable.copy()
    robust[1, 1] = False
    robust_problem = replace(problem, reachable=robust)
    front = _front(robust_problem, SETS, LIFTS, problem.reachable, 'robust')
    expected = front_by_loops(robust_problem, problem.reachable, 'robust')
    assert summary(front) == summary(expected)
    assert all(p.robust_coverage is not None for p in front)
    # A plan with P1 covers disc 1 (2 of 6) nominally, not robustly.
    with_p1 = [p for p in front if any(np.allclose(q.pose, problem.poses[1])
                                       for q in p.placements)]
    assert with_p1 and all(p.coverage - p.robust_coverage == pytest.approx(2 / 6)
                           for p in with_p1)
    # Filtered on the robust coverage: {P0, P2} (4 of 6 robustly) is kept now.
    assert any(sorted(q.pose[0] for q in p.placements) == [0.0, 3.0] for p in front)
    nominal_filter = front_by_loops(robust_problem, problem.reachable, 'nominal')
    assert summary(nominal_filter) != summary(front)


def test_stages_time_each_stage_and_report_it_once():
    seen = []
    before = time.perf_counter()
    stages = _Stages(lambda name, details: seen.append((name, details)), None)
    stages.enter('surface_discs')
    time.sleep(0.05)
    stages.enter('favoured_placements')
    timings = stages.finish()
    wall = time.perf_counter() - before
    assert list(timings) == ['surface_discs', 'favoured_placements', 'total']
    assert timings['surface_discs'] >= 0.05
    assert 0.0 <= timings['favoured_placements'] < timings['surface_discs']
    assert wall >= timings['total'] >= timings['surface_discs'] + \
        timings['favoured_placements']
    assert seen == [('surface_discs', {}), ('favoured_placements', {})]
    # No callbacks at all: the same clock.
    quiet = _Stages(None, None)
    quiet.enter('tours')
    assert list(quiet.finish()) == ['tours', 'total']


@pytest.mark.parametrize('looks, message', [(1, 'cancelled before stage surface_discs'),
                                            (2, 'cancelled before stage tours'),
                                            (3, 'cancelled before stage the end')])
def test_stages_honour_a_cancel_before_the_next_stage(looks, message):
    seen, asked = [], []

    def cancelled():
        asked.append(1)
        return len(asked) >= looks

    stages = _Stages(lambda name, details: seen.append(name), cancelled)
    with pytest.raises(PlanningCancelled, match=f'^{message}$'):
        stages.enter('surface_discs')
        stages.enter('tours')
        stages.finish()
    # Announced only the stages that started; the one cancelled is not.
    assert seen == ['surface_discs', 'tours'][:looks - 1]
    never = _Stages(None, lambda: False)
    never.enter('tours')
    assert 'total' in never.finish()


def refined_line():
    """
    Fine-tune the line problem's P0, P1, P2 by hand; add P3 (0, -1), far behind P0.

    Nominally P3 reaches discs 0 and 1, each nearer to P0 or P1, so it cleans nothing;
    robustly P1 loses disc 1, which then only P3 reaches, and P2 loses disc 2, which no
    placement reaches robustly (P2 keeps it: the nominal fallback). Manipulability 0.7,
    0.8, 0.9, 0.3 per placement (the problem's own differ).
    """
    reachable = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]], dtype=bool)
    robust = reachable.copy()
    robust[1, 1] = robust[2, 2] = False
    return RefinedSet(
        poses=np.array([[0.0, 0.0, 0.1], [1.0, 0.0, 0.2], [3.0, 0.0, 0.3], [0.0, -1.0, 0.0]]),
        lifts_m=np.array([0.1, 0.2, 0.3, 0.4]), reachable=reachable,
        manipulability=reachable * np.array([[0.7], [0.8], [0.9], [0.3]]),
        config_index=np.zeros((4, 3), dtype=np.int64), first_joint_rad=np.zeros((4, 3)),
        robust_reachable=robust)


@pytest.mark.parametrize('objective', ['nominal', 'robust'])
def test_final_plan_by_hand(objective):
    refined = refined_line()
    final, rows = _final_plan(line_problem(), refined, objective)
    # Nominal: P3 cleans nothing and is left out; robustly it cleans disc 1, P1 nothing.
    cleaning = [0, 1, 2] if objective == 'nominal' else [0, 2, 3]
    assert sorted(rows) == cleaning
    for placement, row in zip(final.placements, rows):
        assert np.array_equal(placement.pose, refined.poses[row])
        assert placement.lift_m == refined.lifts_m[row]
    owner = {int(d): row for placement, row in zip(final.placements, rows)
             for d in placement.disc_indices}
    assert owner == ({0: 0, 1: 1, 2: 2} if objective == 'nominal' else {0: 0, 1: 3, 2: 2})
    # Disc 2 (3 of 6) robustly unreached is still covered, by the nominal fallback.
    assert final.coverage == pytest.approx(1.0)
    assert final.uncovered.tolist() == []
    # Robust coverage by the rows kept: disc 0 (1 of 6) without P3, discs 0, 1 with it.
    assert final.robust_coverage == pytest.approx(1 / 6 if objective == 'nominal' else 3 / 6)
    # The fine-tuned manipulability, not the problem's.
    assert [p.manipulability for p in final.placements] == \
        pytest.approx([{0: 0.7, 1: 0.8, 2: 0.9, 3: 0.3}[row] for row in rows])
    assert final.manipulability == pytest.approx(2.4 if objective == 'nominal' else 1.9)


def test_final_plan_polishes_its_tours():
    """20 discs round one placement whose Or-opt polish shortens the 2-opt tour."""
    rng = np.random.default_rng(0)
    centres = np.column_stack([rng.uniform(0, 0.5, 20), rng.uniform(0, 0.5, 20),
                               np.full(20, 0.8)])
    problem = PlacementProblem(np.array([[0.25, -0.3, 0.0]]), np.ones((1, 20), bool),
                               np.full((1, 20), 0.1), centres, np.ones(20), 0.1, 0.1, 0.2)
    refined = RefinedSet(problem.poses, np.zeros(1), problem.reachable, problem.manipulability,
                         np.zeros((1, 20), np.int64), np.zeros((1, 20)),
                         robust_reachable=problem.reachable)
    final, rows = _final_plan(problem, refined, 'nominal')
    polished, _ = open_tour(centres, polish=True)
    plain, _ = open_tour(centres, polish=False)
    assert rows == [0] and polished < plain - 0.01
    assert final.placements[0].tour_length_m == pytest.approx(polished)
