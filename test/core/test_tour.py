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
