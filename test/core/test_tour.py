"""Open tours against brute force."""

from itertools import permutations

from bpo_ros.core.tour import distance_matrix, distances, held_karp, nearest_neighbour
from bpo_ros.core.tour import open_tour
from bpo_ros.core.tour import or_opt, path_length, two_opt
import numpy as np
import pytest


def brute_force(points):
    distances = distance_matrix(points)
    return min(path_length(distances, order) for order in permutations(range(len(points))))


@pytest.mark.parametrize('count', [1, 2, 3, 5, 8])
def test_held_karp_is_optimal(count):
    rng = np.random.default_rng(count)
    for _ in range(4):
        points = rng.uniform(0, 1, (count, 2))
        length, order = held_karp(distance_matrix(points))
        assert sorted(order) == list(range(count))
        assert np.isclose(length, brute_force(points))
        assert np.isclose(length, path_length(distance_matrix(points), order))


def test_heuristics_are_close_to_optimal_and_valid():
    rng = np.random.default_rng(5)
    gaps = []
    for _ in range(10):
        points = rng.uniform(0, 1, (8, 2))
        distances = distance_matrix(points)
        order = two_opt(distances, or_opt(distances, two_opt(distances,
                                                             nearest_neighbour(distances))))
        assert sorted(order) == list(range(8))
        gaps.append(path_length(distances, order) / brute_force(points) - 1)
    assert np.mean(gaps) < 0.02 and max(gaps) < 0.1


def test_a_grid_is_swept_without_detours():
    grid = np.stack(np.meshgrid(np.arange(8), np.arange(6)), axis=-1).reshape(-1, 2) * 0.05
    length, order = open_tour(grid)
    assert sorted(order) == list(range(48))
    assert length <= 47 * 0.05 * 1.02       # (n - 1) x pitch is optimal on a grid


def numpy_two_opt(distances, order):
    """2-opt as whole-matrix numpy passes (the code before the compiled loops), by move."""
    order = np.asarray(order, dtype=np.int64)
    n = len(order)
    if n < 3:
        return order.tolist()
    i_idx, j_idx = np.triu_indices(n, k=1)
    while True:
        path = distances[np.ix_(order, order)]
        edges = np.diagonal(path, offset=1)
        before = np.zeros((n, n))
        after = np.zeros((n, n))
        before[1:] = edges[:, None] - path[:-1]
        after[:, :-1] = edges[None, :] - path[:, 1:]
        gain = (before + after)[np.triu(np.ones((n, n), dtype=bool), k=1)]
        improving = np.flatnonzero(gain > 1e-12)
        if not len(improving):
            return order.tolist()
        taken = np.zeros(n + 1, dtype=bool)
        for move in improving[np.argsort(-gain[improving])][:64]:
            i, j = i_idx[move], j_idx[move]
            low, high = max(i - 1, 0), min(j + 1, n - 1)
            if not taken[low:high + 1].any():
                taken[low:high + 1] = True
                order[i:j + 1] = order[i:j + 1][::-1].copy()


def numpy_nearest_neighbour(distances, start):
    order, visited = [start], np.zeros(len(distances), dtype=bool)
    visited[start] = True
    for _ in range(len(distances) - 1):
        order.append(int(np.argmin(np.where(visited, np.inf, distances[order[-1]]))))
        visited[order[-1]] = True
    return order


@pytest.mark.parametrize('layout', ['random', 'grid'])
def test_the_compiled_2_opt_and_nearest_neighbour_make_the_numpy_paths(layout):
    # The plans were measured with the numpy passes: the same moves in the same order,
    # ties (a grid's equal distances) broken the same way, give the same tours.
    rng = np.random.default_rng(11)
    for n in list(range(1, 12)) + [20, 37, 64, 101, 150]:
        if layout == 'random':
            points = rng.uniform(0, 1, (n, 2))
        else:
            side = int(np.ceil(np.sqrt(n)))
            points = 0.05 * np.stack(np.meshgrid(np.arange(side), np.arange(side)),
                                     axis=-1).reshape(-1, 2)[:n]
        distances = distance_matrix(points)
        start = int(rng.integers(0, n))
        path = numpy_nearest_neighbour(distances, start)
        assert nearest_neighbour(distances, start) == path, n
        assert two_opt(distances, path) == numpy_two_opt(distances, path), n
        shuffled = rng.permutation(n).tolist()
        assert two_opt(distances, shuffled) == numpy_two_opt(distances, shuffled), n


def by_hand_distances(points):
    points = np.asarray(points, dtype=float)
    return np.array([[float(np.sqrt(sum((a - b) ** 2 for a, b in zip(p, q))))
                      for q in points] for p in points])


def by_hand_length(distances, order):
    return sum(distances[a][b] for a, b in zip(order, order[1:]))


def reversals(order):
    """Every order one 2-opt move away: a segment order[i:j + 1] reversed, i < j."""
    for i in range(len(order) - 1):
        for j in range(i + 1, len(order)):
            yield order[:i] + order[i:j + 1][::-1] + order[j + 1:]


def run_moves(order):
    """Every order one Or-opt move away: a run of 1-3 moved elsewhere, either way round."""
    for run in (1, 2, 3):
        for start in range(len(order) - run + 1):
            segment = order[start:start + run]
            rest = order[:start] + order[start + run:]
            for gap in range(len(rest) + 1):
                for piece in (segment, segment[::-1]):
                    yield rest[:gap] + piece + rest[gap:]


@pytest.mark.parametrize('dimensions', [1, 2, 3])
def test_distance_matrix_by_hand(dimensions):
    points = np.random.default_rng(dimensions).uniform(-1, 1, (7, dimensions))
    assert np.allclose(distance_matrix(points), by_hand_distances(points), rtol=0, atol=1e-15)
    assert distance_matrix(points.astype(np.float32)).dtype == float
    assert distance_matrix(np.zeros((0, dimensions))).shape == (0, 0)
    assert np.array_equal(distance_matrix(np.zeros((3, 0))), np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r'points of shape \(4,\); expected \(n, d\)'):
        distance_matrix(np.zeros(4))


def test_the_distances_are_np_linalg_norm_s_bit_for_bit():
    points = np.random.default_rng(8).uniform(-1, 1, (30, 3))
    assert np.array_equal(distance_matrix(points),
                          np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1))


def test_path_length_by_hand():
    distances = by_hand_distances(np.random.default_rng(2).uniform(0, 1, (6, 2)))
    for order in ([0, 1, 2, 3, 4, 5], [5, 3, 1, 0, 2, 4], [2, 4]):
        assert np.isclose(path_length(distances, order), by_hand_length(distances, order))
    assert path_length(distances, [3]) == 0.0 and path_length(distances, []) == 0.0


def shuffled_path(seed, fewest, most):
    """Return the distances of a random point set and a random order of its points."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(0, 1, (int(rng.integers(fewest, most)), 2))
    return distance_matrix(points), rng.permutation(len(points)).tolist()


def assert_improved_to_a_local_optimum(distances, start, order, neighbours):
    """Check that ``order`` visits each point once, is shorter than ``start``, and best."""
    assert sorted(order) == list(range(len(distances)))
    length = by_hand_length(distances, order)
    assert length < by_hand_length(distances, start)
    assert min(by_hand_length(distances, other) for other in neighbours(order)) >= length - 1e-9


@pytest.mark.parametrize('seed', range(6))
def test_two_opt_ends_at_a_2_opt_local_optimum(seed):
    distances, start = shuffled_path(seed, 4, 30)
    assert_improved_to_a_local_optimum(distances, start, two_opt(distances, start), reversals)
    # One round at most applies improving moves only.
    once = two_opt(distances, start, max_rounds=1)
    assert sorted(once) == sorted(start) and \
        by_hand_length(distances, once) < by_hand_length(distances, start)
    assert two_opt(distances, start, max_rounds=0) == start


def test_nearest_neighbour_starts_at_the_first_point_unless_told():
    distances = distance_matrix(np.array([[0.0, 0], [3, 0], [1, 0], [2.5, 0]]))
    assert nearest_neighbour(distances) == [0, 2, 3, 1]
    assert nearest_neighbour(distances, 1) == [1, 3, 2, 0]


def test_two_opt_of_short_paths_is_the_path():
    distances = by_hand_distances([[0, 0], [1, 0], [0.5, 0]])
    assert two_opt(distances, [0, 1]) == [0, 1] and two_opt(distances, [2]) == [2]
    assert two_opt(distances, [0, 1, 2]) in ([0, 2, 1], [1, 2, 0])


@pytest.mark.parametrize('seed', range(6))
def test_or_opt_ends_where_no_run_moved_helps(seed):
    distances, start = shuffled_path(20 + seed, 5, 14)
    assert_improved_to_a_local_optimum(distances, start, or_opt(distances, start), run_moves)
    # Its first move is the best single move of a run.
    first = or_opt(distances, start, max_moves=1)
    best = min(by_hand_length(distances, other) for other in run_moves(start))
    assert np.isclose(by_hand_length(distances, first), best)
    assert or_opt(distances, start, max_moves=0) == start


def test_or_opt_puts_two_swapped_points_on_a_line_in_order():
    # Visited at x = 0, 1, 2, 4, 3, 5 (length 7): one point moved gives the line (5).
    points = np.array([[0.0, 0], [1, 0], [2, 0], [4, 0], [3, 0], [5, 0]])
    distances = distance_matrix(points)
    order = or_opt(distances, [0, 1, 2, 3, 4, 5])
    assert by_hand_length(distances, order) == pytest.approx(5.0)
    assert or_opt(distances, [0, 1]) == [0, 1] and or_opt(distances, [0]) == [0]


def test_or_opt_s_first_move_is_the_best_one_on_many_small_paths():
    # Small paths make the moves to and from the open ends often the best.
    for seed in range(60):
        rng = np.random.default_rng(seed)
        distances = distance_matrix(rng.uniform(0, 1, (5, 2)))
        start = rng.permutation(5).tolist()
        best = min(by_hand_length(distances, other) for other in run_moves(start))
        first = or_opt(distances, start, max_moves=1)
        assert by_hand_length(distances, first) == pytest.approx(min(
            best, by_hand_length(distances, start)), abs=1e-12), seed


@pytest.mark.parametrize('count, seed', [(2, 2), (5, 5), (9, 9), (12, 1)])
def test_open_tour_is_exact_up_to_the_limit(count, seed):
    points = np.random.default_rng(seed).uniform(0, 1, (count, 2))
    length, order = open_tour(points)
    assert sorted(order) == list(range(count))
    assert np.isclose(length, by_hand_length(by_hand_distances(points), order))
    if count <= 8:
        assert np.isclose(length, brute_force(points))
    assert np.isclose(length, held_karp(distance_matrix(points))[0])


def test_open_tour_of_none_or_one_point():
    assert open_tour(np.zeros((0, 2))) == (0.0, [])
    assert open_tour(np.array([[1.0, 2.0]])) == (0.0, [0])


# Seeds whose 2-opt path Or-opt then improves (the polish is seen).
@pytest.mark.parametrize('count, seed', [(13, 4), (40, 0), (80, 1), (81, 0)])
def test_open_tour_above_the_limit_starts_at_an_end_and_is_locally_optimal(count, seed):
    rng = np.random.default_rng(seed)
    # Spread along x: the longest axis, so the start is the lowest x.
    # Far from the origin across that axis: an axis of the uncentred points would be y.
    points = rng.uniform(0, 1, (count, 2)) * [3.0, 0.5] + [0.0, 10.0]
    length, order = open_tour(points)
    distances = by_hand_distances(points)
    assert sorted(order) == list(range(count))
    assert np.isclose(length, by_hand_length(distances, order))
    assert min(by_hand_length(distances, other) for other in reversals(order)) >= length - 1e-9
    # The nearest-neighbour path starts at an end of x (the axis' sign is the SVD's).
    unpolished = open_tour(points, polish=False)
    computed = distance_matrix(points)
    ends = [int(np.argmin(points[:, 0])), int(np.argmax(points[:, 0]))]
    plains = [two_opt(computed, nearest_neighbour(computed, end)) for end in ends]
    assert unpolished[1] in plains
    plain = unpolished[1]
    assert np.isclose(unpolished[0], by_hand_length(distances, plain))
    if count <= 80:
        assert order == two_opt(computed, or_opt(computed, plain)) != plain
        assert min(by_hand_length(distances, other) for other in run_moves(order)) >= \
            length - 1e-9
    else:
        assert order == plain


@pytest.mark.parametrize('first, second', [((300, 2), (70, 2)), ((40, 4, 2), (40, 4, 2)),
                                           ((12, 3), (12, 3)), ((5, 1), (7, 1)),
                                           ((5, 2), (3, 4, 2))])
def test_distances_are_numpys_norms_bit_for_bit(first, second):
    """The objectives' ties (nearest mount, first shortest drive) rest on the exact bits."""
    rng = np.random.default_rng(len(first) + first[0])
    a, b = 3.0 * rng.normal(size=first), rng.normal(size=second)
    expected = np.linalg.norm(a[..., :, None, :] - b[..., None, :, :], axis=-1)
    found = distances(a, b)
    assert found.shape == expected.shape
    assert np.array_equal(found, expected)
    assert np.array_equal(distance_matrix(a.reshape(-1, a.shape[-1])),
                          np.linalg.norm(a.reshape(-1, 1, a.shape[-1]) -
                                         a.reshape(1, -1, a.shape[-1]), axis=-1))
    # Single precision in, the double-precision distances of its values out.
    single_a, single_b = a.astype(np.float32), b.astype(np.float32)
    for pair in ((single_a, b), (a, single_b)):
        wide = [p.astype(float) for p in pair]
        found = distances(*pair)
        assert found.dtype == float
        assert np.array_equal(found, np.linalg.norm(
            wide[0][..., :, None, :] - wide[1][..., None, :, :], axis=-1))
