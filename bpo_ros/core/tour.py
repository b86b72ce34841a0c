"""
Open tours (shortest Hamiltonian paths) through disc centres: the cleaning path's length.

The paper solves a TSP per placement by dynamic programming. Here: exact Held-Karp for
small sets (its table vectorised over all subsets of one size at a time), nearest
neighbour + 2-opt + Or-opt above. The path is open: the tool may start and end anywhere.
"""

from itertools import combinations

import numba
import numpy as np

#: Largest set solved exactly (Held-Karp: n^2 2^n work; 13 points take ~0.1 s).
EXACT_LIMIT = 12


def distance_matrix(points: np.ndarray) -> np.ndarray:
    """Euclidean distances between all points (n, d) -> (n, n)."""
    points = np.asarray(points, dtype=float)
    if points.ndim != 2:
        raise ValueError(f'points of shape {points.shape}; expected (n, d)')
    return distances(points, points)


def distances(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """
    Return how far each point (..., n, d) is from each point (..., k, d): (..., n, k).

    The same numbers as ``np.linalg.norm(first[..., :, None, :] - second[..., None, :, :],
    axis=-1)``: coordinate by coordinate, summed in the order it sums them, without its
    (..., n, k, d) temporaries (20 times faster for the (3417 x 670) mount-disc gaps).
    """
    first, second = np.asarray(first, dtype=float), np.asarray(second, dtype=float)
    squares = np.zeros(np.broadcast_shapes(first.shape[:-1] + (1,),
                                           second.shape[:-2] + (1, second.shape[-2])))
    for column in range(first.shape[-1]):
        gap = first[..., :, None, column] - second[..., None, :, column]
        squares += gap * gap
    return np.sqrt(squares)


def path_length(distances: np.ndarray, order) -> float:
    """Length of the open path visiting ``order``."""
    order = np.asarray(order, dtype=np.int64)
    return float(distances[order[:-1], order[1:]].sum()) if len(order) > 1 else 0.0


def held_karp(distances: np.ndarray) -> tuple[float, list[int]]:
    """Shortest open path through every point, exactly. Returns (length, order)."""
    n = len(distances)
    if n <= 1:
        return 0.0, list(range(n))
    size = 1 << n
    cost = np.full((size, n), np.inf)
    parent = np.full((size, n), -1, dtype=np.int64)
    for j in range(n):
        cost[1 << j, j] = 0.0
    bits = np.array([1 << j for j in range(n)])
    for count in range(2, n + 1):
        masks = np.array([sum(1 << j for j in subset) for subset in combinations(range(n), count)])
        member = (masks[:, None] & bits[None, :]) != 0                     # (S, n)
        previous = masks[:, None] ^ bits[None, :]                          # mask without j
        # candidate[s, j, k] = cost[mask without j, k] + d[k, j]
        candidate = cost[previous][:, :, :] + distances.T[None, :, :]
        candidate[~member] = np.inf
        candidate[~(member[:, None, :] & member[:, :, None])] = np.inf
        candidate[:, np.arange(n), np.arange(n)] = np.inf
        best = np.argmin(candidate, axis=2)
        cost[masks[:, None], np.arange(n)[None, :]] = np.where(
            member, np.take_along_axis(candidate, best[:, :, None], axis=2)[:, :, 0], np.inf)
        parent[masks[:, None], np.arange(n)[None, :]] = np.where(member, best, -1)
    full = size - 1
    last = int(np.argmin(cost[full]))
    length = float(cost[full, last])
    order, mask = [], full
    while last >= 0:
        order.append(last)
        previous = int(parent[mask, last])
        mask ^= 1 << last
        last = previous
    return length, order[::-1]


def nearest_neighbour(distances: np.ndarray, start: int = 0) -> list[int]:
    """Greedy open path from ``start`` (ties: the lowest index)."""
    order = np.empty(len(distances), dtype=np.int64)
    _nearest_neighbour(np.ascontiguousarray(distances, dtype=float), int(start), order)
    return order.tolist()


@numba.njit(cache=True, nogil=True)
def _nearest_neighbour(distances, start, order):
    n = len(distances)
    visited = np.zeros(n, dtype=np.bool_)
    order[0], visited[start] = start, True
    for step in range(1, n):
        last, best, nearest = order[step - 1], np.inf, -1
        for j in range(n):
            if not visited[j] and (nearest < 0 or distances[last, j] < best):
                best, nearest = distances[last, j], j
        order[step], visited[nearest] = nearest, True


@numba.njit(cache=True, nogil=True)
def _improving_moves(distances, order, moves, gains, edges):
    """
    Set the improving moves (i, j) of ``order`` and their gains; return how many there are.

    In the order of the upper triangle's rows, i < j. A move's gain is the removed edge
    (i-1, i) less the new (i-1, j), plus the removed (j, j+1) less the new (i, j+1), each
    0 at an open end: the same operations, so the same bits, as the whole-matrix numpy
    passes this replaced (their tie order, under the argsort that ranks the moves, is
    what keeps the plans). The path's edges are read once into ``edges`` (n - 1,): inside
    the loop the removed (j, j+1) was a read from another row of ``distances`` per move,
    half of the loop's time.
    """
    n = len(order)
    for j in range(n - 1):
        edges[j] = distances[order[j], order[j + 1]]
    count = 0
    for i in range(n - 1):
        head = order[i]
        tail = order[i - 1] if i > 0 else head
        for j in range(i + 1, n):
            before = 0.0 if i == 0 else edges[i - 1] - distances[tail, order[j]]
            after = 0.0 if j == n - 1 else edges[j] - distances[head, order[j + 1]]
            gain = before + after
            if gain > 1e-12:
                moves[count, 0], moves[count, 1] = i, j
                gains[count] = gain
                count += 1
    return count


@numba.njit(cache=True, nogil=True)
def _reverse_apart(order, moves, ranked, taken):
    """Reverse the ranked moves' segments, skipping those touching one already reversed."""
    n = len(order)
    taken[:] = False
    for move in ranked:
        i, j = moves[move, 0], moves[move, 1]
        low, high = max(i - 1, 0), min(j + 1, n - 1)
        if taken[low:high + 1].any():
            continue
        taken[low:high + 1] = True
        order[i:j + 1] = order[i:j + 1][::-1].copy()


def two_opt(distances: np.ndarray, order: list[int], max_rounds: int = 1000) -> list[int]:
    """
    Improve an open path by reversing segments until no reversal shortens it.

    A move reverses ``order[i:j + 1]``, replacing edges (i-1, i) and (j, j+1) by (i-1, j)
    and (i, j+1); at the path's open ends there is no edge to replace. Each round computes
    every move's gain (compiled: numpy passes over the (n, n) matrix were most of the
    tours' time) and applies the best 64 whose segments (with their neighbours) do not
    overlap: such reversals do not interact.
    """
    order = np.array(order, dtype=np.int64)
    n = len(order)
    if n < 3:
        return order.tolist()
    distances = np.ascontiguousarray(distances, dtype=float)
    moves = np.empty((n * (n - 1) // 2, 2), dtype=np.int64)
    gains = np.empty(len(moves))
    taken = np.zeros(n + 1, dtype=bool)         # positions touched by accepted moves
    edges = np.empty(n - 1)
    for _ in range(max_rounds):
        count = _improving_moves(distances, order, moves, gains, edges)
        if not count:
            break
        # numpy's argsort (its tie order), as before the loops were compiled.
        ranked = np.argsort(-gains[:count])[:64]
        _reverse_apart(order, moves, ranked, taken)
    return order.tolist()


def or_opt(distances: np.ndarray, order: list[int], max_moves: int = 10000) -> list[int]:
    """
    Move runs of 1 to 3 consecutive points elsewhere (either way round) while that helps.

    For each run, the gain of cutting it out and the cost of every insertion gap of the
    remaining path are computed at once; the best improving move is applied.
    """
    order = list(order)
    n = len(order)
    for _ in range(max_moves):
        best_gain, best_move = 1e-12, None
        for run in (1, 2, 3):
            for start in range(0, n - run + 1):
                segment = order[start:start + run]
                rest = order[:start] + order[start + run:]
                if not rest:
                    continue
                head, tail = segment[0], segment[-1]
                before = order[start - 1] if start > 0 else None
                after = order[start + run] if start + run < n else None
                removed = (distances[before, head] if before is not None else 0.0) + \
                    (distances[tail, after] if after is not None else 0.0) - \
                    (distances[before, after] if before is not None and after is not None
                     else 0.0)
                rest_array = np.asarray(rest)
                left = np.r_[-1, rest_array]           # gap g lies between left[g], right[g]
                right = np.r_[rest_array, -1]
                has_left, has_right = left >= 0, right >= 0
                left_safe, right_safe = np.where(has_left, left, 0), np.where(has_right, right, 0)
                bridge = np.where(has_left & has_right, distances[left_safe, right_safe], 0.0)
                for piece_head, piece_tail, reverse in ((head, tail, False), (tail, head, True)):
                    added = np.where(has_left, distances[left_safe, piece_head], 0.0) + \
                        np.where(has_right, distances[piece_tail, right_safe], 0.0) - bridge
                    gain = removed - added
                    gap = int(np.argmax(gain))
                    if gain[gap] > best_gain and not (gap == start and not reverse):
                        best_gain, best_move = gain[gap], (start, run, gap, reverse)
        if best_move is None:
            break
        start, run, gap, reverse = best_move
        segment = order[start:start + run]
        rest = order[:start] + order[start + run:]
        order = rest[:gap] + (segment[::-1] if reverse else segment) + rest[gap:]
    return order


#: Or-opt's cost grows fast with n; above this many points, 2-opt alone.
OR_OPT_LIMIT = 80


def open_tour(points: np.ndarray, polish: bool = True) -> tuple[float, list[int]]:
    """
    Short open path through ``points`` (n, d): exact up to EXACT_LIMIT points.

    :param polish: add Or-opt moves to 2-opt (sets of up to OR_OPT_LIMIT points).
    :returns: (length [same unit as points], visiting order).
    """
    points = np.asarray(points, dtype=float)
    n = len(points)
    if n <= 1:
        return 0.0, list(range(n))
    distances = distance_matrix(points)
    if n <= EXACT_LIMIT:
        return held_karp(distances)
    # Start from an end of the point set's longest axis: a natural end of a sweep.
    axis = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)[2][0]
    order = nearest_neighbour(distances, int(np.argmin(points @ axis)))
    order = two_opt(distances, order)
    if polish and n <= OR_OPT_LIMIT:
        order = two_opt(distances, or_opt(distances, order))
    return path_length(distances, order), order
