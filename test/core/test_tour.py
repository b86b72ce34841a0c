"""Open tours against brute force."""

from itertools import permutations

from bpo_ros.core.tour import distance_matrix, held_karp, nearest_neighbour, open_tour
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
