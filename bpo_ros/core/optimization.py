"""
NSGA-II over sets of favoured base placements (the paper's section III-D), with DEAP.

A chromosome has m genes; a gene is a favoured placement's index + 1, or 0 for "no
placement" (so a run with m genes also finds sets of fewer placements). Genes of one
chromosome are distinct and at least ``min_spacing_m`` apart, when created and when
mutated. Mating: tournaments of ``tournament_size`` by crowded comparison (Pareto rank,
then crowding distance); uniform crossover; mutation of ``mutated_genes`` genes with
probability ``mutation_probability``; environmental selection: DEAP's ``selNSGA2`` (its
log-time non-dominated sort redone on a dominance matrix, same fronts, same order).
Objectives (DEAP weights): coverage (max), time (min), manipulability (max).

The initial population is seeded with greedy set-cover solutions (greedy + 1-swap local
search is near-optimal in coverage, measured here, and costs milliseconds), the rest
random. Randomness comes from one ``random.Random(seed)``: DEAP's own operators, which
draw from the global ``random``, are not used, so runs are reproducible and independent.
"""

import concurrent.futures
from dataclasses import dataclass, field
import functools
import math
import multiprocessing
import random
import threading

from bpo_ros.core.errors import check_number, InfeasibleRequestError, InputError
from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.core.objectives import evaluate, PlacementProblem
from deap import base, creator, tools
import numpy as np
import open3d as o3d

# DEAP's creator registers classes in its module namespace: once per process.
if not hasattr(creator, 'BpoFitness'):
    creator.create('BpoFitness', base.Fitness, weights=(1.0, -1.0, 1.0))
if not hasattr(creator, 'BpoIndividual'):
    creator.create('BpoIndividual', list, fitness=creator.BpoFitness)


@dataclass(frozen=True)
class NsgaOptions:
    """NSGA-II settings (defaults: the paper's Table I)."""

    population_size: int = 40
    generations: int = 80
    mutation_probability: float = 0.6
    mutated_genes: int = 1
    crossover_probability: float = 0.9
    tournament_size: int = 20
    #: Least distance between two placements of one set [m].
    min_spacing_m: float = 0.1
    #: Greedy set-cover seeds in the initial population (0 = all random).
    greedy_seeds: int = 4
    #: Processes the runs for different m share (:func:`nsga2_runs`); 1 = all in this one.
    #: The fronts are the same whatever the number: each run has its own seed.
    workers: int = 1

    def __post_init__(self):
        for name, low, high in (('population_size', 4, 10000), ('generations', 0, 100000),
                                ('mutated_genes', 1, 16), ('tournament_size', 1, 10000),
                                ('greedy_seeds', 0, 10000), ('workers', 1, 64)):
            check_number(name, getattr(self, name), low, high, whole=True)
        for name in ('mutation_probability', 'crossover_probability'):
            check_number(name, getattr(self, name), 0.0, 1.0)
        check_number('min_spacing_m', self.min_spacing_m, 0.0, math.inf)


@dataclass
class GenerationStats:
    """Mean, standard deviation and best of each objective over one generation."""

    generation: int
    coverage: tuple[float, float, float]
    time_s: tuple[float, float, float]
    manipulability: tuple[float, float, float]
    front_size: int


@dataclass
class NsgaResult:
    """The final population's non-dominated sets and the history of one run."""

    #: (K, m) genes as favoured indices (-1 = none), one row per front member.
    front: np.ndarray
    history: list[GenerationStats] = field(default_factory=list)
    evaluations: int = 0


def greedy_cover(problem: PlacementProblem, m: int, allowed: np.ndarray,
                 min_spacing_m: float, first: int | None = None) -> list[int]:
    """
    Greedy maximum coverage with m placements (area-weighted), then 1-swap improvement.

    :param allowed: (F,) bool: placements it may use.
    :param first: start from this placement instead of the best single one.
    """
    reach = problem.reachable
    areas = problem.areas
    # Gains as one matrix-vector product on a float copy made once: masking the (F, M)
    # boolean matrix per step and casting it to float (what ``(reach & ~covered) @ areas``
    # does) cost 0.15 s per call on the washbasin's 3809 x 239; the products are the same
    # numbers (an area or 0), summed alike.
    weights = reach.astype(np.float64)
    positions = problem.poses[:, :2]
    chosen: list[int] = []
    covered = np.zeros(reach.shape[1], dtype=bool)

    def spaced(candidates: np.ndarray, others: list[int]) -> np.ndarray:
        if not others:
            return candidates
        gap = np.linalg.norm(positions[:, None] - positions[others][None], axis=-1).min(axis=1)
        return candidates & (gap >= min_spacing_m)

    for step in range(m):
        ok = spaced(allowed.copy(), chosen)
        ok[chosen] = False
        if not ok.any():
            break
        if step == 0 and first is not None:
            pick = first
        else:
            gain = weights @ np.where(covered, 0.0, areas)
            gain[~ok] = -1.0
            pick = int(np.argmax(gain))
            if gain[pick] <= 0:
                break
        chosen.append(pick)
        covered |= reach[pick]

    def covered_area(selection):
        return float(areas[reach[selection].any(axis=0)].sum()) if selection else 0.0

    improved = True
    while improved and chosen:
        improved = False
        for slot in range(len(chosen)):
            others = chosen[:slot] + chosen[slot + 1:]
            rest = reach[others].any(axis=0) if others else np.zeros(reach.shape[1], bool)
            gain = weights @ np.where(rest, 0.0, areas)
            ok = spaced(allowed.copy(), others)
            ok[others] = False
            gain[~ok] = -1.0
            pick = int(np.argmax(gain))
            if gain[pick] > covered_area(chosen) - covered_area(others) + 1e-12:
                chosen[slot] = pick
                improved = True
    return chosen


class _Run:
    """One NSGA-II run with m genes."""

    def __init__(self, problem: PlacementProblem, m: int, options: NsgaOptions,
                 rng: random.Random):
        self.problem, self.m, self.options, self.rng = problem, m, options, rng
        self.count = len(problem.poses)
        self.positions = problem.poses[:, :2]
        # Plain floats: spacing checks on a handful of genes are faster without numpy.
        self.xy = [tuple(p) for p in self.positions.tolist()]
        self.evaluations = 0
        self.neighbours = _neighbours(problem.poses, 12)

    # -- genes -------------------------------------------------------------------------

    def _far_from(self, index: int, others) -> bool:
        x, y = self.xy[index]
        spacing = self.options.min_spacing_m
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
            allowed = np.flatnonzero(gap >= self.options.min_spacing_m)
            allowed = allowed[~np.isin(allowed, taken)]
            if len(allowed):
                return int(allowed[self.rng.randrange(len(allowed))])
        return -1

    def _individual(self, genes) -> 'creator.BpoIndividual':
        return creator.BpoIndividual(int(g) + 1 for g in genes)

    def random_individual(self):
        genes: list[int] = []
        for _ in range(self.m):
            pick = self._spaced_choice(genes)
            if pick >= 0:
                genes.append(pick)
        return self._individual(genes + [-1] * (self.m - len(genes)))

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
        for _ in range(self.options.mutated_genes):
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
        for slot in range(self.m):
            if self.rng.random() < 0.5:
                first[slot], second[slot] = second[slot], first[slot]
        return self.repair(first), self.repair(second)

    # -- evaluation and selection --------------------------------------------------------

    def assign_fitness(self, individuals):
        fresh = [ind for ind in individuals if not ind.fitness.valid]
        if not fresh:
            return
        genes = np.array([[g - 1 for g in ind] for ind in fresh])
        result = evaluate(self.problem, genes)
        for ind, c, t, w in zip(fresh, result.coverage, result.time_s, result.manipulability):
            ind.fitness.values = (float(c), float(t), float(w))
        self.evaluations += len(fresh)

    def rank(self, population):
        """Pareto rank and crowding distance on every individual (for mating)."""
        fronts = sort_nondominated(population, len(population))
        for rank, front in enumerate(fronts):
            tools.emo.assignCrowdingDist(front)
            for ind in front:
                ind.rank = rank
        return fronts

    def tournament(self, population):
        size = min(self.options.tournament_size, len(population))
        contenders = self.rng.sample(population, size)
        return min(contenders, key=lambda ind: (ind.rank, -ind.fitness.crowding_dist))

    def clone(self, individual):
        copy = creator.BpoIndividual(individual)
        if individual.fitness.valid:
            copy.fitness.values = individual.fitness.values
        return copy


def _neighbours(poses: np.ndarray, count: int) -> np.ndarray:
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


def _stats(generation: int, population, front_size: int) -> GenerationStats:
    values = np.array([ind.fitness.values for ind in population])

    def summary(column, best):
        return (float(values[:, column].mean()), float(values[:, column].std()),
                float(best(values[:, column])))
    return GenerationStats(generation, summary(0, np.max), summary(1, np.min),
                           summary(2, np.max), front_size)


def nsga2(problem: PlacementProblem, m: int, options: NsgaOptions, seed: int,
          progress=None, cancelled=None) -> NsgaResult:
    """
    One NSGA-II run with m genes.

    :param progress: called after each generation with its :class:`GenerationStats`.
    :param cancelled: called between generations; if it returns True the run stops with
        :class:`PlanningCancelled`.
    """
    if m < 1:
        raise InputError(f'number of placements m = {m}; expected >= 1')
    if m > len(problem.poses):
        raise InfeasibleRequestError(
            f'{m} placements asked for, but there are only {len(problem.poses)} favoured '
            'placements')
    rng = random.Random(seed)
    run = _Run(problem, m, options, rng)
    population = []
    allowed = np.ones(len(problem.poses), dtype=bool)
    best_single = problem.reachable @ problem.areas
    starts = [None] + [int(i) for i in np.argsort(-best_single)[1:options.greedy_seeds]]
    for first in starts[:options.greedy_seeds]:
        genes = greedy_cover(problem, m, allowed, options.min_spacing_m, first)
        population.append(run.repair(run._individual(genes + [-1] * (m - len(genes)))))
    while len(population) < options.population_size:
        population.append(run.random_individual())
    run.assign_fitness(population)
    history = [_stats(0, population, len(run.rank(population)[0]))]
    if progress:
        progress(history[-1])
    for generation in range(1, options.generations + 1):
        if cancelled is not None and cancelled():
            raise PlanningCancelled(f'cancelled at generation {generation} of m = {m}')
        if generation > 1:
            front_size = len(run.rank(population)[0])
            history.append(_stats(generation - 1, population, front_size))
            if progress:
                progress(history[-1])
        offspring = []
        while len(offspring) < options.population_size:
            first, second = run.clone(run.tournament(population)), \
                run.clone(run.tournament(population))
            if rng.random() < options.crossover_probability:
                first, second = run.crossover(first, second)
                del first.fitness.values, second.fitness.values
            for child in (first, second):
                if rng.random() < options.mutation_probability:
                    run.mutate(child)
                    if child.fitness.valid:
                        del child.fitness.values
            offspring.extend([first, second])
        offspring = offspring[:options.population_size]
        run.assign_fitness(offspring)
        population = select_nsga2(population + offspring, options.population_size)
    front = sort_nondominated(population, len(population), first_front_only=True)
    if options.generations:
        history.append(_stats(options.generations, population, len(front)))
        if progress:
            progress(history[-1])
    unique = sorted({tuple(sorted(ind)) for ind in front})
    genes = np.array([[g - 1 for g in ind] for ind in unique], dtype=np.int64)
    return NsgaResult(front=genes, history=history, evaluations=run.evaluations)


#: Worker processes kept between plans (a planner node plans many times): (count, pool).
_POOL: dict = {}
_POOL_LOCK = threading.Lock()


def _pool(workers: int) -> concurrent.futures.ProcessPoolExecutor:
    """
    Return the process pool of ``workers`` processes, made on first use and kept.

    Its processes come from a fork server that has imported this module once: forking the
    planner itself could copy another thread's held lock (a node's executor threads), and
    starting fresh interpreters per plan would cost more than a run.
    """
    with _POOL_LOCK:
        count, pool = _POOL.get('pool', (0, None))
        if pool is None or count != workers:
            if pool is not None:
                pool.shutdown(wait=False, cancel_futures=True)
            context = multiprocessing.get_context('forkserver')
            context.set_forkserver_preload([__name__])
            pool = concurrent.futures.ProcessPoolExecutor(max_workers=workers,
                                                          mp_context=context)
            _POOL['pool'] = (workers, pool)
        return pool


def nsga2_runs(problem: PlacementProblem, counts, options: NsgaOptions, seeds,
               progress=None, cancelled=None) -> list[NsgaResult]:
    """
    One NSGA-II run per number of placements in ``counts``, each with its own seed.

    With ``options.workers`` > 1 the runs go to that many worker processes; a run's result
    depends only on the problem, m, the options and its seed, so the fronts are the same
    bit for bit whatever the number of workers. Progress is then reported per generation
    when a run has finished (in the order of ``counts``), and a cancel is honoured within
    50 ms while waiting (a run in a worker finishes in the background).

    :param progress: ``progress(m, statistics)`` after each generation of the run with m.
    :param cancelled: returns True to stop: :class:`PlanningCancelled` is raised.
    """
    counts, seeds = [int(m) for m in counts], [int(s) for s in seeds]
    if len(counts) != len(seeds):
        raise InputError(f'{len(counts)} placement counts but {len(seeds)} seeds')
    workers = min(options.workers, len(counts))
    if workers <= 1:
        return [nsga2(problem, m, options, seed, cancelled=cancelled,
                      progress=None if progress is None else functools.partial(progress, m))
                for m, seed in zip(counts, seeds)]
    pool = _pool(workers)
    futures = [pool.submit(nsga2, problem, m, options, seed) for m, seed in zip(counts, seeds)]
    results = []
    try:
        for m, future in zip(counts, futures):
            while True:
                if cancelled is not None and cancelled():
                    raise PlanningCancelled(f'cancelled during the NSGA-II run with m = {m}')
                try:
                    result = future.result(timeout=0.05)
                    break
                except concurrent.futures.TimeoutError:
                    continue
            if progress is not None:
                for statistics in result.history:
                    progress(m, statistics)
            results.append(result)
    finally:
        for future in futures:
            future.cancel()
    return results
