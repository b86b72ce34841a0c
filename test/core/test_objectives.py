"""Objectives by hand on a three-disc case; NSGA-II against brute force; selection."""

from itertools import combinations, permutations

from bpo_ros.core.errors import InfeasibleRequestError, PlanningCancelled
from bpo_ros.core.objectives import evaluate, PlacementProblem, TourCache
from bpo_ros.core.optimization import greedy_cover, nsga2, NsgaOptions
from bpo_ros.core.pipeline import _non_dominated, Plan, select
import numpy as np
import pytest


def three_disc_problem():
    # Discs on a line 0.1 m apart; placement 0 reaches discs 0, 1; placement 1 reaches 1, 2
    # (better at 1); placement 2 reaches nothing. Placements 0 and 1 are 3 m apart.
    return PlacementProblem(
        poses=np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 4.0, 0.0]]),
        reachable=np.array([[1, 1, 0], [0, 1, 1], [0, 0, 0]], dtype=bool),
        manipulability=np.array([[0.05, 0.02, 0.0], [0.0, 0.04, 0.06], [0.0, 0.0, 0.0]]),
        centres=np.array([[0.0, 0.0, 0.8], [0.1, 0.0, 0.8], [0.2, 0.0, 0.8]]),
        areas=np.array([1.0, 1.0, 2.0]), pitch_m=0.1, arm_speed_mps=0.1, base_speed_mps=0.2)


def test_objectives_by_hand():
    problem = three_disc_problem()
    result = evaluate(problem, np.array([[0, 1], [0, -1], [2, -1], [0, 2]]))
    # {0, 1}: all area; disc 1 (0.1 m from placement 0, 2.9 m from placement 1) goes to
    # the nearer placement 0: discs {0, 1} and {2}.
    assert np.allclose(result.coverage, [1.0, 0.5, 0.0, 0.5])
    assert list(result.owner[0]) == [0, 0, 1]
    assert np.isclose(result.manipulability[0], 0.05 + 0.02 + 0.06)
    # Tours (estimate): (2 - 1) x 0.1 m at 0.1 m/s = 1 s and 0; driving 3 m at 0.2 m/s.
    assert np.isclose(result.time_s[0], 1.0 + 15.0)
    assert np.isclose(result.driving_s[3], 4.0 / 0.2)
    assert np.isclose(result.time_s[1], 1.0)


def test_real_tours_of_a_set():
    problem = three_disc_problem()
    owner = evaluate(problem, np.array([[0, 1]])).owner[0]
    tours = TourCache(problem).placement_tours(np.array([0, 1]), owner)
    assert sorted(map(sorted, (list(t.disc_indices) for t in tours))) == [[0, 1], [2]]
    assert np.isclose(tours[0].tour_length_m, 0.1)
    assert np.isclose(tours[0].cleaning_time_s, 1.0)
    assert tours[1].tour_length_m == 0.0


def random_problem(seed, placements=40, discs=30):
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(0, 4, placements), rng.uniform(0, 2, placements),
                             np.zeros(placements)])
    centres = np.column_stack([rng.uniform(0, 4, discs), rng.uniform(0, 2, discs),
                               np.full(discs, 0.8)])
    gap = np.linalg.norm(poses[:, None, :2] - centres[None, :, :2], axis=-1)
    reachable = gap < 1.0
    manipulability = np.where(reachable, 0.1 - 0.05 * gap, 0.0)
    return PlacementProblem(poses, reachable, manipulability, centres,
                            rng.uniform(0.5, 1.5, discs), 0.05, 0.1, 0.2)


def best_coverage(problem, m):
    best = 0.0
    for combo in combinations(range(len(problem.poses)), m):
        best = max(best, problem.areas[problem.reachable[list(combo)].any(axis=0)].sum())
    return best / problem.total_area


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_nsga2_finds_the_brute_force_optimum(seed):
    problem = random_problem(seed)
    options = NsgaOptions(min_spacing_m=0.0, greedy_seeds=0, generations=60)
    result = nsga2(problem, 2, options, seed=seed)
    found = evaluate(problem, result.front).coverage.max()
    assert found >= best_coverage(problem, 2) - 1e-9


def test_greedy_cover_respects_spacing():
    problem = random_problem(3)
    chosen = greedy_cover(problem, 3, np.ones(40, bool), min_spacing_m=1.0)
    positions = problem.poses[chosen, :2]
    gaps = [np.linalg.norm(a - b) for a, b in combinations(positions, 2)]
    assert len(chosen) == 3 and min(gaps) >= 1.0


def test_same_seed_same_front_and_spacing_kept():
    problem = random_problem(4)
    options = NsgaOptions(generations=20, min_spacing_m=0.5)
    first = nsga2(problem, 3, options, seed=11)
    second = nsga2(problem, 3, options, seed=11)
    assert np.array_equal(first.front, second.front)
    assert [h.coverage for h in first.history] == [h.coverage for h in second.history]
    for genes in first.front:
        positions = problem.poses[genes[genes >= 0], :2]
        for a, b in combinations(positions, 2):
            assert np.linalg.norm(a - b) >= 0.5 - 1e-9
        assert len(set(genes[genes >= 0])) == len(genes[genes >= 0])
    assert len(first.history) == 21


def test_cancel_and_infeasible():
    problem = random_problem(5)
    with pytest.raises(PlanningCancelled):
        nsga2(problem, 2, NsgaOptions(), seed=0, cancelled=lambda: True)
    with pytest.raises(InfeasibleRequestError, match='only 40 favoured'):
        nsga2(problem, 41, NsgaOptions(), seed=0)


def test_selection_policies():
    def plan(coverage, time_s):
        return Plan([], coverage, None, time_s, 0.0, 0.0, np.zeros(0, int))
    front = [plan(0.80, 50), plan(0.95, 70), plan(0.97, 120), plan(0.97, 110), plan(0.99, 300)]
    assert select(front, 'max_coverage', 0.95) == 4
    assert select(front, 'min_time', 0.95) == 1
    assert select(front, 'min_time', 0.999) == 4        # unreachable target: max coverage
    assert select(front, 'knee', 0.95) == 1
    front[4] = plan(0.97, 100)
    assert select(front, 'max_coverage', 0.95) == 4     # ties on coverage: the faster


def two_placement_problem():
    """
    Two placements, four discs of areas 1, 2, 3, 4 (by hand; the arm mount is off centre).

    Mount offset (0.2, 0.1) m in base_link: placement 0 at (0, 0), yaw 90 deg has its mount
    at (-0.1, 0.2); placement 1 at (1.0, 0.2), yaw 180 deg at (0.8, 0.1).
    """
    return PlacementProblem(
        poses=np.array([[0.0, 0.0, np.pi / 2], [1.0, 0.2, np.pi]]),
        reachable=np.array([[1, 1, 1, 0], [0, 1, 1, 1]], dtype=bool),
        manipulability=np.array([[0.5, 0.3, 0.2, 0.0], [0.0, 0.1, 0.4, 0.6]]),
        centres=np.array([[0.0, 0.2, 0.8], [0.4, 0.2, 0.8], [0.5, 0.1, 0.8],
                          [0.9, 0.1, 0.8]]),
        areas=np.array([1.0, 2.0, 3.0, 4.0]), pitch_m=0.1, arm_speed_mps=0.1,
        base_speed_mps=0.2, mount_offset_m=(0.2, 0.1))


def test_partition_and_objectives_with_unequal_areas_by_hand():
    problem = two_placement_problem()
    assert np.allclose(problem.mount_positions(np.arange(2)), [[-0.1, 0.2], [0.8, 0.1]])
    # Disc 1 at (0.4, 0.2): 0.5 m from mount 0, 0.41 m from mount 1 (from the bases it
    # is the other way round: 0.45 against 0.6 m), so placement 1 cleans it.
    assert np.allclose(problem.mount_gaps[:, 1], [0.5, np.hypot(0.4, 0.1)])
    result = evaluate(problem, np.array([[0, 1], [1, 0], [0, -1], [-1, 1], [1, -1]]))
    assert result.owner.tolist() == [[0, 1, 1, 1], [1, 0, 0, 0], [0, 0, 0, -1],
                                     [-1, 1, 1, 1], [-1, 0, 0, 0]]
    # Coverage by area, not by count: 6 / 10 and 9 / 10 (both cover three discs).
    assert np.allclose(result.coverage, [1.0, 1.0, 0.6, 0.9, 0.9])
    # Manipulability of the disc's owner (the best per disc would be 1.8).
    assert np.allclose(result.manipulability, [0.5 + 0.1 + 0.4 + 0.6] * 2 + [1.0, 1.1, 1.1])
    # Tours (n - 1) x 0.1 m at 0.1 m/s; driving 1.0198 m at 0.2 m/s.
    drive = np.hypot(1.0, 0.2) / 0.2
    assert np.allclose(result.driving_s, [drive, drive, 0.0, 0.0, 0.0])
    assert np.allclose(result.time_s, [2.0 + drive, 2.0 + drive, 2.0, 2.0, 2.0])
    assert result.visiting_order[2].tolist() == [0, -1]
    assert result.visiting_order[3].tolist() == [1, -1]
    # The greedy cover weighs by area: placement 1 alone (9) before placement 0 (6).
    assert greedy_cover(problem, 1, np.ones(2, bool), 0.0) == [1]


@pytest.mark.parametrize('seed', range(6))
def test_driving_order_is_the_shortest_by_enumeration(seed):
    rng = np.random.default_rng(seed)
    count = 7
    problem = PlacementProblem(
        poses=np.column_stack([rng.uniform(0, 3, count), rng.uniform(0, 3, count),
                               np.zeros(count)]),
        reachable=np.ones((count, 1), bool), manipulability=np.ones((count, 1)),
        centres=np.zeros((1, 3)), areas=np.ones(1), pitch_m=0.1, arm_speed_mps=0.1,
        base_speed_mps=0.25)
    genes = np.array([rng.permutation(count)[:4] for _ in range(20)])
    genes[::3, 3] = -1
    genes[::4, 1] = -1
    result = evaluate(problem, genes)
    for row, order in zip(genes, result.visiting_order):
        active = [g for g in row if g >= 0]
        best = min(sum(np.linalg.norm(problem.poses[a, :2] - problem.poses[b, :2])
                       for a, b in zip(p, p[1:])) for p in permutations(active))
        length = sum(np.linalg.norm(problem.poses[a, :2] - problem.poses[b, :2])
                     for a, b in zip(order[:len(active)], order[1:len(active)]))
        assert sorted(order[:len(active)]) == sorted(active)
        assert np.all(order[len(active):] == -1)
        assert np.isclose(length, best)
    assert np.allclose(result.driving_s, [
        min(sum(np.linalg.norm(problem.poses[a, :2] - problem.poses[b, :2])
                for a, b in zip(p, p[1:])) for p in permutations([g for g in row if g >= 0]))
        for row in genes] / np.float64(0.25))


@pytest.mark.parametrize('xs, genes', [
    ((0.0, 0.7), (1, 0)),
    ((0.1, 0.3, 0.7), (1, 0, 2)),
    ((0.1, 0.3, 0.7, 1.3), (2, 0, 3, 1)),
    ((0.1, 0.3, 0.7, 1.3), (3, -1, 0, 1)),
    ((0.1, 0.3, 0.7, 1.3, 1.9), (4, 2, 0, 3, 1))])
def test_of_equally_short_orders_the_first_enumerated_is_driven(xs, genes):
    # Placements on a line: an order and its reverse drive the same (summed in another
    # order, the last bits may differ); the order kept is the first in itertools' order
    # of the slots within a billionth of the shortest: the same set always drives alike.
    count = len(xs)
    problem = PlacementProblem(
        poses=np.column_stack([xs, np.zeros(count), np.zeros(count)]),
        reachable=np.ones((count, 1), bool), manipulability=np.ones((count, 1)),
        centres=np.zeros((1, 3)), areas=np.ones(1), pitch_m=0.1, arm_speed_mps=0.1,
        base_speed_mps=0.25)
    slots = [k for k, g in enumerate(genes) if g >= 0]

    def length(order):
        return sum(abs(xs[genes[a]] - xs[genes[b]]) for a, b in zip(order, order[1:]))
    shortest = min(length(order) for order in permutations(slots))
    first = next(order for order in permutations(slots) if length(order) <= shortest + 1e-9)
    result = evaluate(problem, np.array([genes]))
    expected = [genes[k] for k in first] + [-1] * (len(genes) - len(slots))
    assert result.visiting_order[0].tolist() == expected
    assert result.driving_s[0] == pytest.approx(shortest / 0.25, abs=1e-12)


def brute_force_non_dominated(values):
    """Plain loops: a row is kept unless another is no worse in all three, better in one."""
    keep = []
    for i, a in enumerate(values):
        dominated = False
        for j, b in enumerate(values):
            no_worse = b[0] >= a[0] and b[1] <= a[1] and b[2] >= a[2]
            better = b[0] > a[0] or b[1] < a[1] or b[2] > a[2]
            dominated = dominated or (j != i and no_worse and better)
        keep.append(not dominated)
    return np.array(keep)


@pytest.mark.parametrize('seed', range(40))
def test_non_dominated_filter_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    rows = int(rng.integers(1, 40))
    if seed % 2:    # few distinct values: ties and duplicates
        values = rng.integers(0, 3, (rows, 3)).astype(float)
    else:
        values = np.column_stack([rng.uniform(0.5, 1.0, rows), rng.uniform(50, 300, rows),
                                  rng.uniform(0, 5, rows)])
    assert np.array_equal(_non_dominated(values), brute_force_non_dominated(values))


def test_one_gene_and_one_placement():
    problem = two_placement_problem()
    single = PlacementProblem(problem.poses[1:], problem.reachable[1:],
                              problem.manipulability[1:], problem.centres, problem.areas,
                              0.1, 0.1, 0.2, (0.2, 0.1))
    result = evaluate(single, np.array([[0], [-1]]))
    assert np.allclose(result.coverage, [0.9, 0.0])
    assert result.owner.tolist() == [[-1, 0, 0, 0], [-1, -1, -1, -1]]
    assert np.allclose(result.time_s, [2.0, 0.0]) and np.allclose(result.driving_s, 0.0)
    # One gene: the visiting order is that gene, once.
    assert result.visiting_order.tolist() == [[0], [-1]]
    assert np.allclose(evaluate(single, np.array([[0, -1]])).coverage, [0.9])


def test_tours_skip_empty_genes_and_carry_their_placement():
    problem = two_placement_problem()
    owner = evaluate(problem, np.array([[-1, 1]])).owner[0]
    tours = TourCache(problem).placement_tours(np.array([-1, 1]), owner)
    assert len(tours) == 1 and tours[0].favoured_index == 1
    assert sorted(tours[0].disc_indices.tolist()) == [1, 2, 3]
    assert np.isclose(tours[0].manipulability, 0.1 + 0.4 + 0.6)
    assert np.isclose(tours[0].tour_length_m, np.hypot(0.1, 0.1) + 0.4)


def test_whole_number_float_genes_are_the_integer_genes():
    """Genes given as floats (a front's array) are indices: cast, not used as floats."""
    problem = two_placement_problem()
    genes = np.array([[0, 1], [-1, 1], [1, -1]])
    as_ints, as_floats = evaluate(problem, genes), evaluate(problem, genes.astype(float))
    for name in ('coverage', 'time_s', 'manipulability', 'owner', 'driving_s'):
        assert np.array_equal(getattr(as_ints, name), getattr(as_floats, name)), name
    assert as_floats.visiting_order.dtype == np.int64


def test_mount_positions_of_a_table_of_rows_by_hand():
    """Rows of any shape give (..., 2): the mount 0.2 m ahead and 0.1 m left, turned by yaw."""
    problem = PlacementProblem(np.array([[0.0, 0.0, 0.0], [1.0, 2.0, np.pi / 2]]),
                               np.ones((2, 1), bool), np.ones((2, 1)), np.zeros((1, 3)),
                               np.ones(1), 0.1, 0.1, 0.2, (0.2, 0.1))
    expected = {0: [0.2, 0.1], 1: [1.0 - 0.1, 2.0 + 0.2]}
    rows = np.array([[0, 1, 1], [1, 0, 0]])
    found = problem.mount_positions(rows)
    assert found.shape == (2, 3, 2)
    for index in np.ndindex(rows.shape):
        assert found[index] == pytest.approx(expected[int(rows[index])])


def test_tours_are_polished_only_when_asked():
    """25 random discs (beyond the exact limit), where Or-opt shortens 2-opt's tour."""
    from bpo_ros.core.tour import open_tour
    rng = np.random.default_rng(3)
    centres = np.column_stack([rng.uniform(0, 1, 25), rng.uniform(0, 1, 25), np.zeros(25)])
    problem = PlacementProblem(np.zeros((1, 3)), np.ones((1, 25), bool), np.ones((1, 25)),
                               centres, np.ones(25), 0.1, 0.1, 0.2)
    discs = np.arange(25)
    plain, polished = open_tour(centres, polish=False)[0], open_tour(centres, polish=True)[0]
    assert polished < plain - 0.05
    assert TourCache(problem).tour(0, discs)[0] == pytest.approx(plain)
    assert TourCache(problem, polish=False).tour(0, discs)[0] == pytest.approx(plain)
    assert TourCache(problem, polish=True).tour(0, discs)[0] == pytest.approx(polished)


def _numpy_partition(problem, genes):
    """Return the partition by numpy passes (the formulation before the compiled one)."""
    active = genes >= 0
    safe = np.where(active, genes, 0)
    reach = problem.reachable[safe] & active[:, :, None]
    nearest = np.argmin(np.where(reach, problem.mount_gaps[safe], np.inf), axis=1)
    covered = reach.any(axis=1)
    owner = np.where(covered, nearest, -1)
    chosen = np.take_along_axis(problem.manipulability[safe], nearest[:, None], 1)[:, 0]
    return (owner, (covered * problem.areas).sum(axis=1) / problem.total_area,
            np.where(covered, chosen, 0.0).sum(axis=1))


@pytest.mark.parametrize('seed', range(8))
def test_the_partition_is_the_numpy_passes_bit_for_bit(seed):
    """Random sets, repeated and missing genes, placements on a grid: equal gaps tie."""
    rng = np.random.default_rng(seed)
    placements, discs, m = 12, 60, int(rng.integers(1, 6))
    dtype = np.float32 if seed % 2 else np.float64
    problem = PlacementProblem(
        poses=np.column_stack([rng.integers(0, 3, (placements, 2)) * 0.5,
                               rng.choice([0.0, np.pi / 2], placements)]),
        reachable=rng.random((placements, discs)) < 0.4,
        manipulability=rng.random((placements, discs)).astype(dtype),
        centres=np.column_stack([rng.integers(0, 4, (discs, 2)) * 0.25, np.full(discs, 0.8)]),
        areas=rng.uniform(0.5, 2.0, discs), pitch_m=0.1, arm_speed_mps=0.1,
        base_speed_mps=0.2)
    genes = rng.integers(-1, placements, (50, m))
    genes[:5, :] = genes[:5, :1]                      # one placement in every slot
    result = evaluate(problem, genes)
    owner, coverage, manipulability = _numpy_partition(problem, genes)
    assert np.array_equal(result.owner, owner)
    assert np.array_equal(result.coverage, coverage)
    assert result.manipulability.dtype == manipulability.dtype
    assert np.array_equal(result.manipulability, manipulability)
    assert (owner[:5] <= 0).all()                      # ties went to the first slot
    counts = np.stack([(owner == k).sum(axis=1) for k in range(m)], axis=1)
    tours = np.maximum(counts - 1, 0) * problem.pitch_m
    assert np.array_equal(result.time_s,
                          tours.sum(axis=1) / problem.arm_speed_mps + result.driving_s)
