"""
NSGA-II over sets of favoured base placements (the paper's section III-D), with DEAP.

:func:`nsga2` is one run with m genes: an initial population, then per generation
offspring by tournaments, crossover and mutation, evaluated, and the environmental
selection of the next population; :func:`nsga2_runs` makes one run per number of
placements, in worker processes if asked. The chromosome and its operators are in
:mod:`~bpo_ros.core.optimization_encoding` (genes distinct and ``min_spacing_m`` apart,
uniform crossover, mutation of ``mutated_genes`` genes with probability
``mutation_probability``), the Pareto fronts, crowded comparison (tournaments of
``tournament_size``) and DEAP's ``selNSGA2`` in :mod:`~bpo_ros.core.optimization_selection`.
Objectives (DEAP weights): coverage (max), time (min), manipulability (max).

The initial population is seeded with greedy set-cover solutions (:func:`greedy_cover`:
greedy + 1-swap local search is near-optimal in coverage, measured here, and costs
milliseconds), the rest random. Randomness comes from one ``random.Random(seed)``, so runs
are reproducible and independent.
"""

import concurrent.futures
from dataclasses import dataclass, field
import functools
import math
import multiprocessing
import os
import random
import threading
import time

from bpo_ros.core.errors import check_number, InfeasibleRequestError, InputError
from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.core.objectives import evaluate, PlacementProblem
from bpo_ros.core.optimization_encoding import Chromosomes, MUTATION_NEIGHBOURS, neighbours
from bpo_ros.core.optimization_selection import assign_ranks, select_nsga2, sort_nondominated
from bpo_ros.core.optimization_selection import crowded_keys, tournament
from bpo_ros.core.tour import distances
import numpy as np

__all__ = ['GenerationStats', 'greedy_cover', 'nsga2', 'nsga2_runs', 'NsgaOptions',
           'NsgaResult', 'select_nsga2', 'sort_nondominated']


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
        gap = distances(positions, positions[others]).min(axis=1)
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


def greedy_covered_area(reachable: np.ndarray, areas: np.ndarray, m: int) -> float:
    """Return the area :func:`greedy_cover` covers with m of the rows, no spacing asked."""
    problem = PlacementProblem(np.zeros((len(reachable), 3)), reachable,
                               np.zeros(reachable.shape), np.zeros((len(areas), 3)), areas,
                               0.0, 1.0, 1.0)
    chosen = greedy_cover(problem, m, np.ones(len(reachable), dtype=bool), 0.0)
    return float(areas[reachable[chosen].any(axis=0)].sum())


def _stats(generation: int, population, front_size: int) -> GenerationStats:
    values = np.array([ind.fitness.values for ind in population])

    def summary(column, best):
        return (float(values[:, column].mean()), float(values[:, column].std()),
                float(best(values[:, column])))
    return GenerationStats(generation, summary(0, np.max), summary(1, np.min),
                           summary(2, np.max), front_size)


def nsga2(problem: PlacementProblem, m: int, options: NsgaOptions, seed: int,
          progress=None, cancelled=None, pose_neighbours: np.ndarray | None = None
          ) -> NsgaResult:
    """
    One NSGA-II run with m genes.

    :param progress: called after each generation with its :class:`GenerationStats`.
    :param cancelled: called between generations; if it returns True the run stops with
        :class:`PlanningCancelled`.
    :param pose_neighbours: :func:`~bpo_ros.core.optimization_encoding.neighbours` of the
        problem's poses, if the caller has them (the runs for each m share one search).
    """
    if m < 1:
        raise InputError(f'number of placements m = {m}; expected >= 1')
    if m > len(problem.poses):
        raise InfeasibleRequestError(
            f'{m} placements asked for, but there are only {len(problem.poses)} favoured '
            'placements')
    rng = random.Random(seed)
    chromosomes = Chromosomes(problem.poses, m, options.min_spacing_m, options.mutated_genes,
                              rng, pose_neighbours)
    population = _initial_population(problem, m, options, chromosomes)
    evaluations = _assign_fitness(problem, population)
    history = [_stats(0, population, len(assign_ranks(population)[0]))]
    if progress:
        progress(history[-1])
    for generation in range(1, options.generations + 1):
        if cancelled is not None and cancelled():
            raise PlanningCancelled(f'cancelled at generation {generation} of m = {m}')
        if generation > 1:
            front_size = len(assign_ranks(population)[0])
            history.append(_stats(generation - 1, population, front_size))
            if progress:
                progress(history[-1])
        offspring = _offspring(population, chromosomes, options, rng)
        evaluations += _assign_fitness(problem, offspring)
        population = select_nsga2(population + offspring, options.population_size)
    front = sort_nondominated(population, len(population), first_front_only=True)
    if options.generations:
        history.append(_stats(options.generations, population, len(front)))
        if progress:
            progress(history[-1])
    unique = sorted({tuple(sorted(ind)) for ind in front})
    genes = np.array([[g - 1 for g in ind] for ind in unique], dtype=np.int64)
    return NsgaResult(front=genes, history=history, evaluations=evaluations)


def _initial_population(problem: PlacementProblem, m: int, options: NsgaOptions,
                        chromosomes: Chromosomes) -> list:
    """Greedy set covers from the best few single placements, then random chromosomes."""
    population = []
    allowed = np.ones(len(problem.poses), dtype=bool)
    best_single = problem.reachable @ problem.areas
    starts = [None] + [int(i) for i in np.argsort(-best_single)[1:options.greedy_seeds]]
    for first in starts[:options.greedy_seeds]:
        genes = greedy_cover(problem, m, allowed, options.min_spacing_m, first)
        population.append(chromosomes.repair(chromosomes.individual(genes + [-1] *
                                                                    (m - len(genes)))))
    while len(population) < options.population_size:
        population.append(chromosomes.random_individual())
    return population


def _offspring(population: list, chromosomes: Chromosomes, options: NsgaOptions,
               rng: random.Random) -> list:
    """Mate a generation: parents by tournament, crossover and mutation; unevaluated."""
    offspring, keys = [], crowded_keys(population)
    while len(offspring) < options.population_size:
        first = chromosomes.clone(tournament(population, options.tournament_size, rng, keys))
        second = chromosomes.clone(tournament(population, options.tournament_size, rng, keys))
        if rng.random() < options.crossover_probability:
            first, second = chromosomes.crossover(first, second)
            del first.fitness.values, second.fitness.values
        for child in (first, second):
            if rng.random() < options.mutation_probability:
                chromosomes.mutate(child)
                if child.fitness.valid:
                    del child.fitness.values
        offspring.extend([first, second])
    return offspring[:options.population_size]


def _assign_fitness(problem: PlacementProblem, individuals) -> int:
    """Evaluate the individuals without a fitness; return how many were evaluated."""
    fresh = [ind for ind in individuals if not ind.fitness.valid]
    if not fresh:
        return 0
    genes = np.array([[g - 1 for g in ind] for ind in fresh])
    result = evaluate(problem, genes)
    for ind, c, t, w in zip(fresh, result.coverage, result.time_s, result.manipulability):
        ind.fitness.values = (float(c), float(t), float(w))
    return len(fresh)


#: Worker processes kept between plans (a planner node plans many times): (count, pool).
_POOL: dict = {}
_POOL_LOCK = threading.Lock()


#: How often a pool process looks whether the process owning the pool still runs [s].
OWNER_CHECK_S = 0.5


def _owner_alive(owner: int) -> bool:
    """Tell whether process ``owner`` runs (a zombie, killed but not reaped, does not)."""
    try:
        with open(f'/proc/{owner}/stat') as status:     # every OWNER_CHECK_S: closed
            stat = status.read()
    except OSError:
        try:                    # no /proc: only whether the pid exists
            os.kill(owner, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            pass
        return True
    return stat.rsplit(')', 1)[-1].split()[0] not in ('Z', 'X')


def _end_with(owner: int) -> None:
    """
    Make this pool process end once ``owner`` (the process that made the pool) is gone.

    A pool's processes are the fork server's children and hold both ends of their job
    queue, so they outlived an owner ended by SIGKILL (planner_node kills its planning
    process on a cancel not honoured in time, and on close): three processes left behind
    per planning process.
    """
    def watch():
        while _owner_alive(owner):
            time.sleep(OWNER_CHECK_S)
        os._exit(0)
    threading.Thread(target=watch, name='end_with_owner', daemon=True).start()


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
            pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=workers, mp_context=context, initializer=_end_with,
                initargs=(os.getpid(),))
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
    # The placements' neighbours depend on the poses alone: one search for all the runs.
    shared = neighbours(problem.poses, MUTATION_NEIGHBOURS) if counts else None
    if workers <= 1:
        return [nsga2(problem, m, options, seed, cancelled=cancelled,
                      progress=None if progress is None else functools.partial(progress, m),
                      pose_neighbours=shared)
                for m, seed in zip(counts, seeds)]
    pool = _pool(workers)
    futures = [pool.submit(nsga2, problem, m, options, seed, pose_neighbours=shared)
               for m, seed in zip(counts, seeds)]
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
