"""
NSGA-II's encoding: a chromosome of m genes over the favoured placements, and its operators.

A gene is a favoured placement's index + 1, or 0 for "no placement" (so a run with m
genes also finds sets of fewer placements). Genes of one chromosome are distinct and at
least ``min_spacing_m`` apart, when created and when mutated (:meth:`Chromosomes.
repair`). Mating: uniform crossover; mutation of ``mutated_genes`` genes, half of them a
step to a neighbouring placement (:func:`neighbours`). Randomness comes from the run's
own ``random.Random``: DEAP's operators, which draw from the global ``random``, are not
used, so runs are reproducible and independent.
"""

import math
import random

from deap import base, creator
import numpy as np
import open3d as o3d

# DEAP's creator registers classes in its module namespace: once per process.
if not hasattr(creator, 'BpoFitness'):
    creator.create('BpoFitness', base.Fitness, weights=(1.0, -1.0, 1.0))
if not hasattr(creator, 'BpoIndividual'):
    creator.create('BpoIndividual', list, fitness=creator.BpoFitness)


#: Nearest placements a neighbour step of a mutation chooses among (:func:`neighbours`).
MUTATION_NEIGHBOURS = 12


class Chromosomes:
    """The chromosomes of one run: m genes over ``poses``, and their operators."""

    def __init__(self, poses: np.ndarray, m: int, min_spacing_m: float, mutated_genes: int,
                 rng: random.Random, pose_neighbours: np.ndarray | None = None):
        self.m, self.min_spacing_m, self.mutated_genes, self.rng = \
            m, min_spacing_m, mutated_genes, rng
        self.count = len(poses)
        self.positions = poses[:, :2]
        # Plain floats: spacing checks on a handful of genes are faster without numpy.
        self.xy = [tuple(p) for p in self.positions.tolist()]
        #: :func:`neighbours` of the poses (given: a caller's, for the same poses).
        self.neighbours = neighbours(poses, MUTATION_NEIGHBOURS) if pose_neighbours is None \
            else pose_neighbours

    def _far_from(self, index: int, others) -> bool:
        x, y = self.xy[index]
        spacing = self.min_spacing_m
        return all(math.hypot(x - self.xy[o][0], y - self.xy[o][1]) >= spacing for o in others)

    def _spaced_choice(self, taken: list[int]) -> int:
        """Pick a random favoured index (0-based) at least min_spacing from ``taken``."""
        for _ in range(50):
            pick = self.rng.randrange(self.count)
            if pick not in taken and self._far_from(pick, taken):
                return pick
        if taken:
            gap = np.linalg.norm(self.positions[:, None] - self.positions[taken][None],
                                 axis=-1).min(axis=1)
            allowed = np.flatnonzero(gap >= self.min_spacing_m)
            allowed = allowed[~np.isin(allowed, taken)]
            if len(allowed):
                return int(allowed[self.rng.randrange(len(allowed))])
        return -1

    def individual(self, genes) -> 'creator.BpoIndividual':
        """Return the chromosome of favoured indices ``genes`` (0-based, -1 = none)."""
        return creator.BpoIndividual(int(g) + 1 for g in genes)

    def random_individual(self):
        """Return a chromosome of m random genes, spaced (fewer where none is left)."""
        genes: list[int] = []
        for _ in range(self.m):
            pick = self._spaced_choice(genes)
            if pick >= 0:
                genes.append(pick)
        return self.individual(genes + [-1] * (self.m - len(genes)))

    def repair(self, individual):
        """Drop duplicate and too-close genes (to 0, 'no placement'); keep one at least."""
        kept: list[int] = []
        for slot, gene in enumerate(individual):
            index = gene - 1
            if index < 0:
                continue
            if index in kept or not self._far_from(index, kept):
                individual[slot] = 0
                continue
            kept.append(index)
        if not kept:
            individual[self.rng.randrange(self.m)] = self.rng.randrange(self.count) + 1
        return individual

    def mutate(self, individual):
        """Change ``mutated_genes`` random genes in place: off, a neighbour or anywhere."""
        for _ in range(self.mutated_genes):
            slot = self.rng.randrange(self.m)
            others = [g - 1 for s, g in enumerate(individual) if s != slot and g > 0]
            # Now and then a gene switches off: how the run finds smaller sets.
            current = individual[slot] - 1
            draw = self.rng.random()
            if others and draw < 0.1:
                individual[slot] = 0
            elif current >= 0 and draw < 0.55 and self.neighbours.shape[1]:
                row = self.neighbours[current]
                individual[slot] = int(row[self.rng.randrange(len(row))]) + 1
            else:
                individual[slot] = self._spaced_choice(others) + 1
        return self.repair(individual)

    def crossover(self, first, second):
        """Swap each gene between two chromosomes with probability 1/2 (uniform), in place."""
        for slot in range(self.m):
            if self.rng.random() < 0.5:
                first[slot], second[slot] = second[slot], first[slot]
        return self.repair(first), self.repair(second)

    def clone(self, individual):
        """Return a copy of a chromosome, with its fitness if it has one."""
        copy = creator.BpoIndividual(individual)
        if individual.fitness.valid:
            copy.fitness.values = individual.fitness.values
        return copy


def neighbours(poses: np.ndarray, count: int) -> np.ndarray:
    """
    Each placement's nearest others in (x, y, yaw), yaw weighted 0.3 m per radian.

    Half of all mutations move a gene to one of them: a local step that a uniform draw
    over thousands of placements rarely makes.
    """
    count = min(count, len(poses) - 1)
    if count < 1:
        return np.zeros((len(poses), 0), dtype=np.int64)
    embedded = np.column_stack([poses[:, :2], 0.3 * np.cos(poses[:, 2]),
                                0.3 * np.sin(poses[:, 2])])
    tree = o3d.geometry.KDTreeFlann(embedded.T.copy())
    found = np.empty((len(poses), count), dtype=np.int64)
    for i, point in enumerate(embedded):
        found[i] = np.asarray(tree.search_knn_vector_xd(point, count + 1)[1])[1:count + 1]
    return found
