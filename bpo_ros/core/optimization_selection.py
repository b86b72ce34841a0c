"""
NSGA-II's selection: Pareto fronts, crowded comparison, tournaments, survivors.

:func:`sort_nondominated` gives the fronts DEAP's log-time non-dominated sort gives, from
a dominance matrix; :func:`assign_ranks` puts each individual's Pareto rank and crowding
distance on it, which :func:`tournament` compares (lower rank, then larger crowding
distance: the paper's crowded comparison) to pick parents; :func:`select_nsga2` is DEAP's
``selNSGA2``, the environmental selection of the next population. Objectives come as
DEAP weighted fitnesses: coverage (max), time (min), manipulability (max).
"""

import math
import random

import numba
import numpy as np


def sort_nondominated(individuals, k: int, first_front_only: bool = False):
    """
    Return the Pareto fronts of ``individuals`` as DEAP's ``sortLogNondominated`` does.

    The same fronts in the same order (fitnesses lexicographically descending, equal
    fitnesses in their order of appearance; fronts until k individuals are held), from a
    dominance matrix of the distinct fitnesses (:func:`_pareto_ranks`, compiled: for the
    160 individuals of a selection that is 30 us, where DEAP's divide and conquer costs
    2 ms of Python and numpy passes over the matrix 0.3 ms).
    """
    if k == 0 or not individuals:
        return []
    unique: dict[tuple, list] = {}
    for individual in individuals:
        unique.setdefault(individual.fitness.wvalues, []).append(individual)
    fitnesses = sorted(unique, reverse=True)
    rank = _pareto_ranks(np.array(fitnesses, dtype=float))
    fronts = [[] for _ in range(int(rank.max()) + 1)]
    for fitness, index in zip(fitnesses, rank.tolist()):
        fronts[index].extend(unique[fitness])
    if first_front_only:
        return fronts[0]
    count = 0
    for index, front in enumerate(fronts):
        count += len(front)
        if count >= k:
            return fronts[:index + 1]
    return fronts


@numba.njit(cache=True, nogil=True)
def _pareto_ranks(values):
    """
    Each row's front (0: non-dominated) of distinct weighted fitnesses (U, k), by peeling.

    Row a dominates b when it is no worse in every weighted objective (``>=``, which a NaN
    fails) and better in one; each level takes every row that only rows of earlier levels
    dominate.
    """
    count = values.shape[0]
    dominates = np.zeros((count, count), dtype=np.bool_)
    dominators = np.zeros(count, dtype=np.int64)
    for a in range(count):
        for b in range(count):
            no_worse, better = True, False
            for i in range(values.shape[1]):
                if not values[a, i] >= values[b, i]:
                    no_worse = False
                    break
                if values[a, i] > values[b, i]:
                    better = True
            if no_worse and better:
                dominates[a, b] = True
                dominators[b] += 1
    rank = np.full(count, -1, dtype=np.int64)
    current = np.empty(count, dtype=np.int64)
    level, ranked = 0, 0
    while ranked < count:
        size = 0
        for b in range(count):
            if rank[b] < 0 and dominators[b] == 0:
                current[size] = b
                size += 1
        for t in range(size):
            rank[current[t]] = level
        for t in range(size):
            for b in range(count):
                if dominates[current[t], b]:
                    dominators[b] -= 1
        ranked += size
        level += 1
    return rank


def assign_crowding(front) -> None:
    """
    Put DEAP's crowding distance (``assignCrowdingDist``) on each individual of a front.

    The same numbers (:func:`_crowding_distances`), compiled: DEAP's Python sorts and loops
    were 0.1 s of a washbasin plan.
    """
    if not front:
        return
    distances = _crowding_distances(np.array([ind.fitness.values for ind in front],
                                             dtype=float))
    for individual, distance in zip(front, distances.tolist()):
        individual.fitness.crowding_dist = distance


@numba.njit(cache=True, nogil=True)
def _crowding_distances(values):
    """
    Crowding distances of a front's fitness values (n, k), as DEAP's assignCrowdingDist.

    Per objective, in turn: a stable sort of the order the last objective's sort left (the
    first starts from the front's), both ends infinite, each inner one adding its
    neighbours' gap over k times the span; no span, no gaps.
    """
    count, objectives = values.shape
    distances = np.zeros(count)
    order = np.arange(count)
    for i in range(objectives):
        column = np.empty(count)
        for j in range(count):
            column[j] = values[order[j], i]
        order = order[np.argsort(column, kind='mergesort')]
        first, last = order[0], order[count - 1]
        distances[first] = np.inf
        distances[last] = np.inf
        if values[last, i] == values[first, i]:
            continue
        norm = objectives * (values[last, i] - values[first, i])
        for j in range(1, count - 1):
            distances[order[j]] += (values[order[j + 1], i] - values[order[j - 1], i]) / norm
    return distances


def select_nsga2(individuals, k: int):
    """Return DEAP's ``selNSGA2(individuals, k, nd='log')``, on :func:`sort_nondominated`."""
    fronts = sort_nondominated(individuals, k)
    for front in fronts:
        assign_crowding(front)
    chosen = [individual for front in fronts[:-1] for individual in front]
    k -= len(chosen)
    if k > 0:
        chosen.extend(sorted(fronts[-1], key=lambda ind: ind.fitness.crowding_dist,
                             reverse=True)[:k])
    return chosen


def assign_ranks(population) -> list:
    """Put the Pareto rank and crowding distance on every individual; return the fronts."""
    fronts = sort_nondominated(population, len(population))
    for rank, front in enumerate(fronts):
        assign_crowding(front)
        for ind in front:
            ind.rank = rank
    return fronts


def crowded_keys(population) -> list:
    """Each individual's crowded-comparison key (rank, minus crowding): lower is better."""
    return [(ind.rank, -ind.fitness.crowding_dist) for ind in population]


def tournament(population, size: int, rng: random.Random, keys: list | None = None):
    """
    Return the best of ``size`` individuals drawn without replacement (crowded comparison).

    The contenders are ``rng.sample(population, size)``'s, drawn the same way from the same
    stream (:func:`sample_indices`); the first best of them in draw order wins. ``keys``:
    :func:`crowded_keys` of the population, made once per generation by the caller.
    """
    if keys is None:
        keys = crowded_keys(population)
    contenders = sample_indices(len(population), min(size, len(population)), rng)
    return population[min(contenders, key=keys.__getitem__)]


def sample_indices(n: int, k: int, rng: random.Random) -> list:
    """
    Return the indices of ``rng.sample(range(n), k)``, drawn as CPython 3.11 draws them.

    random.sample is Python calling ``_randbelow`` per draw: its two ways (a pool for a
    small population, a set of the drawn otherwise) written out here on ``getrandbits``
    cost a third of it, and the tournaments of a plan were a tenth of NSGA-II's time. The
    draws and the generator's state after them are sample's (a test compares the two).
    """
    getrandbits = rng.getrandbits
    chosen = [0] * k
    small_set = 21
    if k > 5:
        small_set += 4 ** math.ceil(math.log(k * 3, 4))
    if n <= small_set:
        pool = list(range(n))
        for i in range(k):
            left = n - i
            bits = left.bit_length()
            j = getrandbits(bits)
            while j >= left:
                j = getrandbits(bits)
            chosen[i] = pool[j]
            pool[j] = pool[left - 1]
    else:
        drawn = set()
        bits = n.bit_length()
        for i in range(k):
            j = getrandbits(bits)
            while j >= n or j in drawn:
                j = getrandbits(bits)
            drawn.add(j)
            chosen[i] = j
    return chosen
