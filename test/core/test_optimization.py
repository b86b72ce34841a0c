"""NSGA-II and the greedy cover against brute force, hand-made cases and their contracts."""

from itertools import combinations

from bpo_ros.core.errors import ConfigurationError, InfeasibleRequestError, InputError
from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.core.objectives import evaluate, PlacementProblem
from bpo_ros.core.optimization import greedy_cover, nsga2, nsga2_runs, NsgaOptions
from bpo_ros.core.optimization import select_nsga2, sort_nondominated
from bpo_ros.core.optimization_selection import assign_crowding
from deap import creator, tools
import numpy as np
import pytest


def random_problem(seed, placements=8, discs=10, density=0.35):
    """Random reach and unequal areas; placements spread over 2 x 2 m."""
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(0, 2, placements), rng.uniform(0, 2, placements),
                             rng.uniform(-np.pi, np.pi, placements)])
    reachable = rng.random((placements, discs)) < density
    manipulability = np.where(reachable, rng.uniform(0.01, 0.1, (placements, discs)), 0.0)
    centres = np.column_stack([rng.uniform(0, 2, discs), rng.uniform(0, 2, discs),
                               np.full(discs, 0.8)])
    return PlacementProblem(poses, reachable, manipulability, centres,
                            rng.uniform(0.2, 3.0, discs), 0.05, 0.1, 0.2)


def area(problem, chosen):
    """Covered area of a set, by a plain loop over the discs."""
    return sum(a for disc, a in enumerate(problem.areas)
               if any(problem.reachable[p, disc] for p in chosen))


def spaced(problem, chosen, spacing):
    return all(np.hypot(*(problem.poses[a, :2] - problem.poses[b, :2])) >= spacing
               for a, b in combinations(chosen, 2))


def dominates(a, b):
    """(coverage max, time min, manipulability max): a no worse everywhere, better once."""
    no_worse = a[0] >= b[0] and a[1] <= b[1] and a[2] >= b[2]
    return no_worse and (a[0] > b[0] or a[1] < b[1] or a[2] > b[2])


# -- options ---------------------------------------------------------------------------


@pytest.mark.parametrize('name, low, high', [
    ('population_size', 4, 10000), ('generations', 0, 100000), ('mutated_genes', 1, 16),
    ('tournament_size', 1, 10000), ('greedy_seeds', 0, 10000), ('workers', 1, 64)])
def test_whole_number_options_have_their_ranges(name, low, high):
    NsgaOptions(**{name: low})
    NsgaOptions(**{name: high})
    for bad in (low - 1, high + 1, float(low), True):
        with pytest.raises(ConfigurationError, match=f'^{name} = '):
            NsgaOptions(**{name: bad})


@pytest.mark.parametrize('name', ['mutation_probability', 'crossover_probability'])
def test_probabilities_are_in_the_unit_interval(name):
    NsgaOptions(**{name: 0.0})
    NsgaOptions(**{name: 1})
    for bad in (-0.01, 1.01, float('nan'), '0.5'):
        with pytest.raises(ConfigurationError, match=f'^{name} = '):
            NsgaOptions(**{name: bad})


def test_spacing_is_finite_and_not_negative():
    NsgaOptions(min_spacing_m=0.0)
    for bad in (-0.1, float('inf'), float('nan')):
        with pytest.raises(ConfigurationError, match='^min_spacing_m = '):
            NsgaOptions(min_spacing_m=bad)


def test_defaults_are_the_papers_table():
    options = NsgaOptions()
    assert (options.population_size, options.generations, options.mutation_probability,
            options.crossover_probability, options.tournament_size) == (40, 80, 0.6, 0.9, 20)


# -- greedy cover ------------------------------------------------------------------------


def test_one_placement_is_the_best_single_by_area():
    for seed in range(20):
        problem = random_problem(seed)
        chosen = greedy_cover(problem, 1, np.ones(8, bool), 0.0)
        best = max(area(problem, [p]) for p in range(8))
        assert len(chosen) == 1 and np.isclose(area(problem, chosen), best)


def cover_case(seed):
    """Draw a random instance: problem, m, spacing, allowed placements, start (or None)."""
    problem = random_problem(seed)
    rng = np.random.default_rng(100 + seed)
    m = int(rng.integers(1, 4))
    spacing = float(rng.choice([0.0, 0.3, 0.6]))
    allowed = rng.random(8) < 0.8
    first = [None, int(rng.choice(np.flatnonzero(allowed)))][seed % 2] if allowed.any() \
        else None
    return problem, m, spacing, allowed, first


def best_spaced_cover(problem, m, spacing, allowed):
    """Brute force: the most area any allowed, spaced set of at most m placements covers."""
    candidates = list(np.flatnonzero(allowed))
    return max([area(problem, list(c)) for size in range(1, m + 1)
                for c in combinations(candidates, size)
                if spaced(problem, list(c), spacing)] or [0.0])


@pytest.mark.parametrize('seed', range(300))
def test_greedy_cover_is_a_spaced_one_swap_optimum(seed):
    """No single swap (to an allowed, spaced placement) covers more: checked by brute force."""
    problem, m, spacing, allowed, first = cover_case(seed)
    chosen = greedy_cover(problem, m, allowed, spacing, first)
    assert len(chosen) <= m and len(set(chosen)) == len(chosen)
    assert all(allowed[p] for p in chosen)
    assert spaced(problem, chosen, spacing)
    value = area(problem, chosen)
    for slot in range(len(chosen)):
        others = chosen[:slot] + chosen[slot + 1:]
        for candidate in np.flatnonzero(allowed):
            if candidate in others or not spaced(problem, others + [candidate], spacing):
                continue
            assert area(problem, others + [candidate]) <= value + 1e-9, (chosen, candidate)
    # Room left and area left to gain: a greedy cover never stops short.
    if len(chosen) < m:
        for candidate in np.flatnonzero(allowed):
            if candidate not in chosen and spaced(problem, chosen + [candidate], spacing):
                assert area(problem, chosen + [candidate]) <= value + 1e-9
    if first is not None:
        assert value >= area(problem, [first]) - 1e-9


# Instances (found by a search over seeds) where a greedy that forgets its earlier picks,
# or a single round of swaps, falls short of the optimum that greedy + swaps reaches.
@pytest.mark.parametrize('seed', [82, 124, 535, 909, 1270, 171, 251, 683, 955, 2522])
def test_greedy_cover_reaches_the_brute_force_optimum(seed):
    problem, m, spacing, allowed, first = cover_case(seed)
    chosen = greedy_cover(problem, m, allowed, spacing, first)
    assert area(problem, chosen) == pytest.approx(best_spaced_cover(problem, m, spacing,
                                                                    allowed))


@pytest.mark.parametrize('seed', range(12))
def test_greedy_cover_is_near_the_brute_force_optimum(seed):
    """Greedy + swaps keep greedy's guarantee: at least (1 - 1/e) of the optimum."""
    problem = random_problem(seed, placements=7, discs=9)
    chosen = greedy_cover(problem, 2, np.ones(7, bool), 0.0)
    best = max(area(problem, list(c)) for c in combinations(range(7), 2))
    assert area(problem, chosen) >= (1 - 1 / np.e) * best - 1e-9


def blocked_swap_problem():
    """
    Two 1-swap optima that spacing keeps apart, by hand.

    Placements A (1.05, 0), B (0, 0), C (1, 0), D (0.05, 0): A-C and B-D closer than
    0.1 m. Discs (area): X (5) reached by A, B; Y (5) by C, D; u (1) by B; v (1) by C;
    w (2) by A; z (2) by D. {A, D} covers 14, {B, C} 12, and from {B, C} no single
    swap gains: A is too close to C, D to B.
    """
    reach = np.array([  # X  Y  u  v  w  z
        [1, 0, 0, 0, 1, 0],     # A
        [1, 0, 1, 0, 0, 0],     # B
        [0, 1, 0, 1, 0, 0],     # C
        [0, 1, 0, 0, 0, 1]],    # D
        dtype=bool)
    return PlacementProblem(
        poses=np.array([[1.05, 0, 0], [0, 0, 0], [1.0, 0, 0], [0.05, 0, 0]]),
        reachable=reach, manipulability=reach * 0.05, centres=np.zeros((6, 3)),
        areas=np.array([5.0, 5.0, 1.0, 1.0, 2.0, 2.0]), pitch_m=0.05, arm_speed_mps=0.1,
        base_speed_mps=0.2)


def test_start_placement_and_spacing_by_hand():
    problem = blocked_swap_problem()
    everything = np.ones(4, bool)
    # From the best single (A, first of the two sevens): A, then D (C is too close).
    assert sorted(greedy_cover(problem, 2, everything, 0.1)) == [0, 3]
    # Started from B, it stays at {B, C}: the swaps cannot cross the spacing.
    assert sorted(greedy_cover(problem, 2, everything, 0.1, first=1)) == [1, 2]
    # Without spacing, the swaps reach the optimum from B too.
    assert sorted(greedy_cover(problem, 2, everything, 0.0, first=1)) == [0, 3]
    # A gap equal to the spacing is allowed: B-C are 1.0 m apart (else {A, B}).
    assert sorted(greedy_cover(problem, 2, everything, 1.0, first=1)) == [1, 2]
    # Only what is allowed: without A and D, {B, C}.
    assert sorted(greedy_cover(problem, 3, np.array([0, 1, 1, 0], bool), 0.1)) == [1, 2]
    assert greedy_cover(problem, 2, np.zeros(4, bool), 0.1) == []


def test_greedy_stops_when_nothing_more_is_gained():
    problem = blocked_swap_problem()
    only = PlacementProblem(problem.poses, problem.reachable & np.eye(6, dtype=bool)[0],
                            problem.manipulability, problem.centres, problem.areas, 0.05,
                            0.1, 0.2)
    # A and B reach X alone: one placement covers it, a second gains nothing.
    assert greedy_cover(only, 3, np.ones(4, bool), 0.0) == [0]
    nothing = PlacementProblem(problem.poses, np.zeros((4, 6), bool), problem.manipulability,
                               problem.centres, problem.areas, 0.05, 0.1, 0.2)
    assert greedy_cover(nothing, 2, np.ones(4, bool), 0.0) == []


def test_swap_takes_only_a_strict_gain():
    """Two placements that cover the same: the first found stays (no swapping for ties)."""
    reach = np.array([[1, 1], [1, 1], [1, 0]], bool)
    problem = PlacementProblem(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]]), reach,
                               reach * 0.1, np.zeros((2, 3)), np.array([1.0, 1.0]), 0.05,
                               0.1, 0.2)
    assert greedy_cover(problem, 1, np.ones(3, bool), 0.0) == [0]
    assert greedy_cover(problem, 1, np.ones(3, bool), 0.0, first=1) == [1]
    assert greedy_cover(problem, 1, np.ones(3, bool), 0.0, first=2) == [0]


# -- NSGA-II -----------------------------------------------------------------------------


def every_set(problem, m):
    """Every set of 1..m placements, padded with -1 to m genes."""
    rows = []
    for size in range(1, m + 1):
        for combo in combinations(range(len(problem.poses)), size):
            rows.append(list(combo) + [-1] * (m - size))
    return np.array(rows)


def objective_table(problem, genes):
    result = evaluate(problem, genes)
    return np.column_stack([result.coverage, result.time_s, result.manipulability])


@pytest.mark.parametrize('seed', range(4))
def test_front_is_the_true_pareto_front_of_a_tiny_problem(seed):
    """Six placements, two genes: 21 sets, enumerated; the run's front is their front."""
    problem = random_problem(seed, placements=6, discs=8, density=0.45)
    options = NsgaOptions(population_size=24, generations=40, min_spacing_m=0.0,
                          greedy_seeds=2, tournament_size=4)
    result = nsga2(problem, 2, options, seed=seed)
    candidates = every_set(problem, 2)
    table = objective_table(problem, candidates)
    true_front = {tuple(sorted(g)) for g, row in zip(candidates, table)
                  if not any(dominates(other, row) for other in table)}
    found = {tuple(sorted(g)) for g in result.front}
    # Sets equal as sets of placements (order and padding aside); a set and its
    # objectives are one, so equal objective rows could stand for one another.
    found_values = {tuple(np.round(v, 9)) for v in objective_table(problem, result.front)}
    true_values = {tuple(np.round(v, 9)) for g, v in zip(candidates, table)
                   if tuple(sorted(g)) in true_front}
    assert found_values == true_values
    assert found <= true_front


@pytest.mark.parametrize('seed', range(3))
def test_front_members_are_valid_distinct_and_mutually_non_dominated(seed):
    problem = random_problem(seed, placements=30, discs=25, density=0.15)
    options = NsgaOptions(population_size=16, generations=15, min_spacing_m=0.4)
    result = nsga2(problem, 3, options, seed=seed)
    assert result.front.shape[1] == 3 and len(result.front) >= 1
    assert result.front.dtype == np.int64
    sets = [tuple(sorted(g[g >= 0])) for g in result.front]
    assert len(set(sets)) == len(sets)
    for genes in result.front:
        active = [int(g) for g in genes if g >= 0]
        assert active and all(0 <= g < 30 for g in active) and np.all(genes >= -1)
        assert len(set(active)) == len(active)
        assert spaced(problem, active, 0.4 - 1e-12)
    table = objective_table(problem, result.front)
    for i, row in enumerate(table):
        assert not any(dominates(other, row) for j, other in enumerate(table) if j != i)


def test_same_seed_same_run_and_history_by_generation():
    problem = random_problem(7, placements=20, discs=20, density=0.2)
    options = NsgaOptions(population_size=12, generations=6, min_spacing_m=0.2)
    seen = []
    first = nsga2(problem, 3, options, seed=5, progress=seen.append)
    second = nsga2(problem, 3, options, seed=5)
    assert np.array_equal(first.front, second.front)
    assert first.evaluations == second.evaluations
    assert [h.generation for h in first.history] == list(range(7))
    assert seen == first.history
    assert [(h.coverage, h.time_s, h.manipulability, h.front_size) for h in first.history] \
        == [(h.coverage, h.time_s, h.manipulability, h.front_size) for h in second.history]


def test_history_statistics_and_elitism():
    """Mean <= best (max) of coverage, best time <= mean; the best coverage never drops."""
    problem = random_problem(8, placements=20, discs=20, density=0.2)
    options = NsgaOptions(population_size=12, generations=8, min_spacing_m=0.0,
                          greedy_seeds=0)
    result = nsga2(problem, 2, options, seed=3)
    best = [h.coverage[2] for h in result.history]
    assert best == sorted(best)
    for h in result.history:
        assert 0 <= h.coverage[0] <= h.coverage[2] <= 1 and h.coverage[1] >= 0
        assert h.time_s[2] <= h.time_s[0] and h.manipulability[0] <= h.manipulability[2]
        assert 1 <= h.front_size <= 12
    final = objective_table(problem, result.front)
    assert np.isclose(final[:, 0].max(), best[-1])
    assert np.isclose(final[:, 1].min(), result.history[-1].time_s[2])
    assert np.isclose(final[:, 2].max(), result.history[-1].manipulability[2])
    assert result.history[-1].front_size == len(result.front) or \
        result.history[-1].front_size >= len(result.front)


def test_greedy_seeds_put_the_greedy_cover_in_the_first_population():
    problem = random_problem(9, placements=30, discs=30, density=0.1)
    options = NsgaOptions(population_size=8, generations=0, min_spacing_m=0.3, greedy_seeds=1)
    result = nsga2(problem, 3, options, seed=0)
    greedy = area(problem, greedy_cover(problem, 3, np.ones(30, bool), 0.3))
    assert len(result.history) == 1
    assert np.isclose(result.history[0].coverage[2], greedy / problem.total_area)
    assert np.isclose(objective_table(problem, result.front)[:, 0].max(),
                      greedy / problem.total_area)


def test_more_greedy_seeds_start_from_the_best_singles():
    """Seeds k >= 1 start from the k-th best single placement: each is in the population."""
    problem = blocked_swap_problem()
    options = NsgaOptions(population_size=4, generations=0, min_spacing_m=0.1, greedy_seeds=4)
    result = nsga2(problem, 2, options, seed=0)
    # Best singles: A and D (7), then B and C (6): the seeds from A, D, B include {B, C}.
    coverage = objective_table(problem, result.front)[:, 0]
    assert np.isclose(coverage.max(), 14 / 16)
    assert evaluate(problem, np.array([[1, 2]])).coverage[0] == pytest.approx(12 / 16)
    assert result.evaluations == 4


def test_evaluations_count_only_new_individuals():
    problem = random_problem(10, placements=20, discs=20, density=0.2)
    # Neither crossover nor mutation: offspring are copies and keep their fitness.
    still = NsgaOptions(population_size=10, generations=5, crossover_probability=0.0,
                        mutation_probability=0.0, min_spacing_m=0.0)
    assert nsga2(problem, 2, still, seed=1).evaluations == 10
    # Every child crossed or mutated: every child is evaluated.
    crossed = NsgaOptions(population_size=10, generations=5, crossover_probability=1.0,
                          mutation_probability=0.0, min_spacing_m=0.0)
    assert nsga2(problem, 2, crossed, seed=1).evaluations == 10 * 6
    mutated = NsgaOptions(population_size=10, generations=5, crossover_probability=0.0,
                          mutation_probability=1.0, min_spacing_m=0.0)
    assert nsga2(problem, 2, mutated, seed=1).evaluations == 10 * 6
    # An odd population: the offspring list is cut to the population size.
    odd = NsgaOptions(population_size=5, generations=3, crossover_probability=1.0,
                      min_spacing_m=0.0)
    assert nsga2(problem, 2, odd, seed=1).evaluations == 5 * 4


def test_copies_without_variation_keep_the_first_population():
    """No crossover, no mutation: the front is made of the first population's members."""
    problem = random_problem(11, placements=20, discs=20, density=0.2)
    still = NsgaOptions(population_size=10, generations=4, crossover_probability=0.0,
                        mutation_probability=0.0, min_spacing_m=0.0, greedy_seeds=0)
    start = nsga2(problem, 2, NsgaOptions(population_size=10, generations=0,
                                          min_spacing_m=0.0, greedy_seeds=0), seed=2)
    later = nsga2(problem, 2, still, seed=2)
    assert {tuple(g) for g in later.front} <= {tuple(g) for g in start.front}


def test_heavy_mutation_keeps_sets_valid():
    problem = random_problem(12, placements=25, discs=20, density=0.2)
    options = NsgaOptions(population_size=10, generations=10, mutation_probability=1.0,
                          mutated_genes=4, min_spacing_m=0.5, tournament_size=10000)
    result = nsga2(problem, 4, options, seed=4)
    for genes in result.front:
        active = [int(g) for g in genes if g >= 0]
        assert active and len(set(active)) == len(active) and spaced(problem, active, 0.5)


def test_one_placement_one_gene():
    problem = random_problem(13, placements=1, discs=4, density=1.0)
    result = nsga2(problem, 1, NsgaOptions(population_size=4, generations=3), seed=0)
    assert result.front.tolist() == [[0]]


def test_spacing_too_wide_for_two_leaves_single_placements():
    problem = random_problem(14, placements=6, discs=8, density=0.5)
    options = NsgaOptions(population_size=8, generations=5, min_spacing_m=100.0,
                          mutation_probability=1.0)
    result = nsga2(problem, 3, options, seed=1)
    assert all(np.sum(genes >= 0) == 1 for genes in result.front)
    assert np.all(result.front >= -1)


def test_bad_counts_and_cancel():
    problem = random_problem(15, placements=5)
    with pytest.raises(InputError, match='m = 0'):
        nsga2(problem, 0, NsgaOptions(), seed=0)
    with pytest.raises(InfeasibleRequestError,
                       match='6 placements asked for, but there are only 5 favoured placements'):
        nsga2(problem, 6, NsgaOptions(), seed=0)
    nsga2(problem, 5, NsgaOptions(population_size=4, generations=1), seed=0)
    calls = []

    def cancelled():
        calls.append(1)
        return len(calls) >= 3

    seen = []
    with pytest.raises(PlanningCancelled, match='generation 3 of m = 2'):
        nsga2(problem, 2, NsgaOptions(population_size=4, generations=10), seed=0,
              progress=seen.append, cancelled=cancelled)
    assert [h.generation for h in seen] == [0, 1]
    # Never cancelled: the run ends with its full history.
    result = nsga2(problem, 2, NsgaOptions(population_size=4, generations=2), seed=0,
                   cancelled=lambda: False)
    assert len(result.history) == 3


def test_first_population_holds_the_greedy_seeds_by_hand():
    """Seeds from the best single (A or D), the second (D or A), B and C, by hand."""
    problem = blocked_swap_problem()
    options = NsgaOptions(population_size=4, generations=0, min_spacing_m=0.1, greedy_seeds=4)
    for m in (2, 3):
        # Three genes: nothing spaced is left after two, the third gene stays empty.
        result = nsga2(problem, m, options, seed=0)
        population = np.array([[0, 3], [3, 0], [1, 2], [2, 1]])
        values = objective_table(problem, population)
        stats = result.history[0]
        for column, (mean, std, best) in enumerate((stats.coverage, stats.time_s,
                                                    stats.manipulability)):
            pick = np.min if column == 1 else np.max
            assert (mean, std, best) == pytest.approx((values[:, column].mean(),
                                                       values[:, column].std(),
                                                       pick(values[:, column])))
        assert np.all(result.front >= -1) and result.front.shape[1] == m
        assert {tuple(sorted(g[g >= 0])) for g in result.front} <= {(0, 3), (1, 2)}
        assert (0, 3) in {tuple(sorted(g[g >= 0])) for g in result.front}


def line_problem(along_y=True, count=3, gap=0.5):
    """Placements ``gap`` apart on a line, each reaching a disc of its own."""
    offsets = gap * np.arange(count)
    poses = np.column_stack([np.zeros(count), offsets, np.zeros(count)]) if along_y else \
        np.column_stack([offsets, np.zeros(count), np.zeros(count)])
    return PlacementProblem(poses, np.eye(count, dtype=bool), np.eye(count) * 0.1,
                            np.column_stack([poses[:, :2], np.full(count, 0.8)]),
                            np.ones(count), 0.05, 0.1, 0.2)


@pytest.mark.parametrize('along_y', [True, False])
def test_a_gap_equal_to_the_spacing_is_allowed_in_the_run(along_y):
    """Three placements exactly 0.5 m apart (in y, then x): all three make one set."""
    options = NsgaOptions(population_size=8, generations=10, min_spacing_m=0.5,
                          greedy_seeds=0)
    result = nsga2(line_problem(along_y), 3, options, seed=0)
    assert objective_table(line_problem(along_y), result.front)[:, 0].max() == 1.0
    wider = NsgaOptions(population_size=8, generations=10, min_spacing_m=0.5001,
                        greedy_seeds=0)
    result = nsga2(line_problem(along_y), 3, wider, seed=0)
    assert objective_table(line_problem(along_y), result.front)[:, 0].max() == 2 / 3


def test_random_sets_find_the_few_spaced_placements():
    """
    60 placements within 1 cm and two far ones: random draws rarely hit the far ones.

    Every random set of three still gets three spaced genes (one near, both far): the
    first population's coverage is three discs for every member.
    """
    poses = np.zeros((62, 3))
    poses[:60, 0] = np.linspace(0, 0.01, 60)
    poses[60:, 0] = [5.0, 10.0]
    problem = PlacementProblem(poses, np.eye(62, dtype=bool), np.eye(62) * 0.1,
                               np.column_stack([poses[:, :2], np.full(62, 0.8)]),
                               np.ones(62), 0.05, 0.1, 0.2)
    options = NsgaOptions(population_size=30, generations=0, min_spacing_m=1.0,
                          greedy_seeds=0)
    for seed in range(3):
        stats = nsga2(problem, 3, options, seed=seed).history[0]
        assert stats.coverage == pytest.approx((3 / 62, 0.0, 3 / 62))


def test_neighbours_are_the_nearest_in_position_and_heading():
    """Brute force in (x, y, 0.3 cos yaw, 0.3 sin yaw): the k nearest others, in order."""
    from bpo_ros.core.optimization_encoding import neighbours as _neighbours
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(0, 2, 40), rng.uniform(0, 2, 40),
                             rng.uniform(-np.pi, np.pi, 40)])
    found = _neighbours(poses, 5)
    assert found.shape == (40, 5) and found.dtype == np.int64
    embedded = np.column_stack([poses[:, :2], 0.3 * np.cos(poses[:, 2]),
                                0.3 * np.sin(poses[:, 2])])
    for i in range(40):
        distance = [np.linalg.norm(embedded[i] - embedded[j]) if j != i else np.inf
                    for j in range(40)]
        assert found[i].tolist() == sorted(range(40), key=distance.__getitem__)[:5]
    assert _neighbours(poses[:2], 5).tolist() == [[1], [0]]
    single = _neighbours(poses[:1], 5)
    assert single.shape == (1, 0) and single.dtype == np.int64


@pytest.mark.parametrize('seed', range(3))
def test_mutation_alone_finds_the_true_front_with_smaller_sets(seed):
    """
    Three genes, no greedy seeds, no crossover: the true front holds single placements.

    Only mutation (a gene switched off, moved to a neighbour, or drawn anew) and repair
    can reach them from the random sets of three.
    """
    problem = random_problem(20 + seed, placements=6, discs=8, density=0.45)
    options = NsgaOptions(population_size=24, generations=40, min_spacing_m=0.0,
                          greedy_seeds=0, crossover_probability=0.0,
                          mutation_probability=1.0, tournament_size=4)
    result = nsga2(problem, 3, options, seed=seed)
    candidates = every_set(problem, 3)
    table = objective_table(problem, candidates)
    true_values = {tuple(np.round(v, 9)) for v in table
                   if not any(dominates(other, v) for other in table)}
    found = {tuple(np.round(v, 9)) for v in objective_table(problem, result.front)}
    assert found == true_values


def population(seed, count, distinct):
    """Individuals with random fitnesses from ``distinct`` values per objective (ties)."""
    rng = np.random.default_rng(seed)
    individuals = []
    for _ in range(count):
        individual = creator.BpoIndividual([0])
        individual.fitness.values = tuple(float(v) for v in rng.integers(0, distinct, 3))
        individuals.append(individual)
    return individuals


def fronts_as_ids(fronts):
    return [[id(ind) for ind in front] for front in fronts]


@pytest.mark.parametrize('seed', range(20))
def test_sort_nondominated_is_deaps_log_sort(seed):
    """Compare with sortLogNondominated of DEAP (another algorithm): ties and all."""
    rng = np.random.default_rng(seed)
    individuals = population(seed, int(rng.integers(1, 60)), int(rng.choice([2, 4, 50])))
    for k in (0, 1, len(individuals) // 2, len(individuals), len(individuals) + 3):
        assert fronts_as_ids(sort_nondominated(individuals, k)) == \
            fronts_as_ids(tools.sortLogNondominated(individuals, k))
    assert [id(i) for i in sort_nondominated(individuals, len(individuals), True)] == \
        [id(i) for i in tools.sortLogNondominated(individuals, len(individuals), True)]


@pytest.mark.parametrize('seed', range(30))
def test_crowding_distances_are_deaps_to_the_bit(seed):
    """assign_crowding against DEAP's assignCrowdingDist: ties, equal columns, 1 and 2."""
    rng = np.random.default_rng(300 + seed)
    count = int(rng.choice([1, 2, 3, int(rng.integers(4, 90))]))
    individuals = population(seed, count, int(rng.choice([1, 2, 3, 50, 10 ** 6])))
    if seed % 3 == 0:       # real-valued fitnesses, as a run's
        for individual in individuals:
            individual.fitness.values = (float(rng.uniform()), float(rng.uniform(10, 900)),
                                         float(rng.uniform()))
    tools.emo.assignCrowdingDist(individuals)
    theirs = [ind.fitness.crowding_dist for ind in individuals]
    for individual in individuals:
        del individual.fitness.crowding_dist
    assign_crowding(individuals)
    assert [ind.fitness.crowding_dist for ind in individuals] == theirs
    assign_crowding([])


def test_no_individuals_have_no_front():
    assert sort_nondominated([], 3) == []       # (DEAP's log sort raises IndexError)


@pytest.mark.parametrize('seed', range(20))
def test_select_nsga2_is_deaps_selection(seed):
    rng = np.random.default_rng(100 + seed)
    individuals = population(seed, int(rng.integers(4, 60)), int(rng.choice([3, 50])))
    for k in (1, len(individuals) // 2, len(individuals)):
        mine = [id(i) for i in select_nsga2(individuals, k)]
        deaps = [id(i) for i in tools.selNSGA2(individuals, k, nd='log')]
        assert mine == deaps


def test_runs_in_one_process_are_the_plain_runs_with_progress_per_m():
    problem = random_problem(16, placements=20, discs=20, density=0.2)
    options = NsgaOptions(population_size=8, generations=3, min_spacing_m=0.2)
    seen = []
    results = nsga2_runs(problem, [2, 3], options, [7, 8],
                         progress=lambda m, statistics: seen.append((m, statistics)))
    plain = [nsga2(problem, 2, options, 7), nsga2(problem, 3, options, 8)]
    for result, alone in zip(results, plain):
        assert np.array_equal(result.front, alone.front)
        assert result.evaluations == alone.evaluations and result.history == alone.history
    assert seen == [(2, h) for h in plain[0].history] + [(3, h) for h in plain[1].history]
    assert nsga2_runs(problem, [2], options, [7])[0].history == plain[0].history
    with pytest.raises(InputError, match='2 placement counts but 1 seeds'):
        nsga2_runs(problem, [2, 3], options, [7])
    with pytest.raises(PlanningCancelled):
        nsga2_runs(problem, [2, 3], options, [7, 8], cancelled=lambda: True)


def test_the_runs_share_one_neighbour_search(monkeypatch):
    """nsga2_runs searches the placements' neighbours once; a run given them searches none."""
    import bpo_ros.core.optimization as optimization
    import bpo_ros.core.optimization_encoding as encoding
    real, calls = encoding.neighbours, []

    def counting(poses, count):
        calls.append(len(poses))
        return real(poses, count)
    monkeypatch.setattr(optimization, 'neighbours', counting)
    monkeypatch.setattr(encoding, 'neighbours', counting)
    problem = random_problem(3, placements=30, discs=20)
    options = NsgaOptions(population_size=10, generations=2)
    nsga2_runs(problem, [2, 3, 4], options, [1, 2, 3])
    assert calls == [30]
    calls.clear()
    assert nsga2_runs(problem, [], options, []) == []
    assert calls == []
    shared = real(problem.poses, encoding.MUTATION_NEIGHBOURS)
    given = nsga2(problem, 2, options, 5, pose_neighbours=shared)
    assert calls == []
    own = nsga2(problem, 2, options, 5)
    assert calls == [30]
    assert given.front.tolist() == own.front.tolist()
    assert given.evaluations == own.evaluations
