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

from deap import tools
import numpy as np


def sort_nondominated(individuals, k: int, first_front_only: bool = False):
    """
    Return the Pareto fronts of ``individuals`` as DEAP's ``sortLogNondominated`` does.

    The same fronts in the same order (fitnesses lexicographically descending, equal
    fitnesses in their order of appearance; fronts until k individuals are held), from a
    dominance matrix of the distinct fitnesses: for the 80 individuals of a generation
    that is a few numpy operations where DEAP's divide and conquer costs 2 ms of Python,
    a third of a run.
    """
    if k == 0:
        return []
    unique: dict[tuple, list] = {}
    for individual in individuals:
        unique.setdefault(individual.fitness.wvalues, []).append(individual)
    fitnesses = sorted(unique, reverse=True)
    values = np.array(fitnesses, dtype=float)
    # dominates[a, b]: a is no worse than b in every weighted objective and better in one.
    dominates = np.all(values[:, None, :] >= values[None, :, :], axis=2) & \
        np.any(values[:, None, :] > values[None, :, :], axis=2)
    rank = np.full(len(fitnesses), -1, dtype=np.int64)
    dominators = dominates.sum(axis=0)
    level = 0
    while (rank < 0).any():
        current = (rank < 0) & (dominators == 0)
        rank[current] = level
        dominators = dominators - dominates[current].sum(axis=0)
        dominators[rank >= 0] = -1
        level += 1
    fronts = [[] for _ in range(level)]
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


def select_nsga2(individuals, k: int):
    """Return DEAP's ``selNSGA2(individuals, k, nd='log')``, on :func:`sort_nondominated`."""
    fronts = sort_nondominated(individuals, k)
    for front in fronts:
        tools.emo.assignCrowdingDist(front)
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
        tools.emo.assignCrowdingDist(front)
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
