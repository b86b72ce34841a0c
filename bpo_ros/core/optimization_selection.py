"""
NSGA-II's selection: Pareto fronts, crowded comparison, tournaments, survivors.

:func:`sort_nondominated` gives the fronts DEAP's log-time non-dominated sort gives, from
a dominance matrix; :func:`assign_ranks` puts each individual's Pareto rank and crowding
distance on it, which :func:`tournament` compares (lower rank, then larger crowding
distance: the paper's crowded comparison) to pick parents; :func:`select_nsga2` is DEAP's
``selNSGA2``, the environmental selection of the next population. Objectives come as
DEAP weighted fitnesses: coverage (max), time (min), manipulability (max).
"""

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


def tournament(population, size: int, rng: random.Random):
    """Return the best of ``size`` individuals drawn without replacement (crowded comparison)."""
    contenders = rng.sample(population, min(size, len(population)))
    return min(contenders, key=lambda ind: (ind.rank, -ind.fitness.crowding_dist))
