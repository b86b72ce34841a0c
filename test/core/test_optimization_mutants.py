"""
The NSGA-II runs' parallel path and its process pool, cheap enough for mutation testing.

:func:`nsga2_runs` with ``workers`` > 1 hands its runs to the pool ``_pool`` returns and
waits for them in the order of the counts. Here that pool is a thread pool whose runs
start when the test opens a gate, so the waiting, the cancel and the progress are checked
in this process against plain :func:`nsga2` runs (the results-per-seed contract that
test_parallel_runs checks with real worker processes, seconds a run). ``_pool`` itself is
checked on real process pools.
"""

import concurrent.futures
import multiprocessing.forkserver
import os
import random
import threading
import time

from bpo_ros.core import optimization
from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.core.objectives import PlacementProblem
from bpo_ros.core.optimization import nsga2, nsga2_runs, NsgaOptions
import numpy as np
import pytest

#: The longest a gated run waits for its gate (a mutant that never asks for a result).
GATE_LIMIT_S = 3.0


class GatedThreads(concurrent.futures.ThreadPoolExecutor):
    """Threads in place of the worker processes; the runs start once ``gate`` is open."""

    def __init__(self, workers: int, opened: bool = True):
        super().__init__(max_workers=workers)
        self.gate = threading.Event()
        if opened:
            self.gate.set()
        self.submitted = []

    def submit(self, fn, /, *args, **kwargs):
        future = super().submit(self._after_gate, fn, *args, **kwargs)
        self.submitted.append(future)
        return future

    def _after_gate(self, fn, *args, **kwargs):
        self.gate.wait(GATE_LIMIT_S)
        return fn(*args, **kwargs)


@pytest.fixture
def thread_pools(monkeypatch):
    """Make ``_pool(workers)`` answer a new :class:`GatedThreads`; record what was asked."""
    made = []

    def pool(workers):
        made.append(GatedThreads(workers, opened=not getattr(pool, 'closed', False)))
        return made[-1]

    monkeypatch.setattr(optimization, '_pool', pool)
    yield pool, made
    for executor in made:
        executor.gate.set()
        executor.shutdown(wait=True, cancel_futures=True)


def small_problem(seed, placements=25, discs=30):
    """Random reach with unequal areas over a 2 x 2 m floor."""
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(0, 2, placements), rng.uniform(0, 2, placements),
                             rng.uniform(-np.pi, np.pi, placements)])
    reachable = rng.random((placements, discs)) < 0.2
    manipulability = np.where(reachable, rng.uniform(0.01, 0.1, (placements, discs)), 0.0)
    centres = np.column_stack([rng.uniform(0, 2, discs), rng.uniform(0, 2, discs),
                               np.full(discs, 0.8)])
    return PlacementProblem(poses, reachable, manipulability, centres,
                            rng.uniform(0.2, 3.0, discs), 0.05, 0.1, 0.2)


def snapshot(result):
    """Return a run's front, evaluation count and history, as exact values."""
    return (result.front.tolist(), result.evaluations,
            [(h.generation, h.coverage, h.time_s, h.manipulability, h.front_size)
             for h in result.history])


OPTIONS = NsgaOptions(population_size=8, generations=4, min_spacing_m=0.2)


def with_workers(workers):
    return NsgaOptions(population_size=8, generations=4, min_spacing_m=0.2, workers=workers)


@pytest.mark.parametrize('workers, counts, asked', [
    (2, [2, 3], 2), (4, [2, 3], 2), (2, [2, 3, 4], 2), (3, [3, 2, 4], 3)])
def test_runs_on_workers_are_the_plain_runs_in_the_order_of_the_counts(thread_pools, workers,
                                                                       counts, asked):
    pool, made = thread_pools
    problem = small_problem(1)
    seeds = [11 * m + 3 for m in counts]
    seen = []
    results = nsga2_runs(problem, counts, with_workers(workers), seeds,
                         progress=lambda m, statistics: seen.append((m, statistics)))
    # As many workers as asked for, but never more than there are runs.
    assert [executor._max_workers for executor in made] == [asked]
    plain = [nsga2(problem, m, OPTIONS, seed) for m, seed in zip(counts, seeds)]
    assert [snapshot(r) for r in results] == [snapshot(r) for r in plain]
    assert [r.front.shape[1] for r in results] == counts
    # Progress: every generation of every run, run by run in the order of the counts.
    assert seen == [(m, h) for m, run in zip(counts, plain) for h in run.history]
    # Without a progress callback the same runs.
    again = nsga2_runs(problem, counts, with_workers(workers), seeds)
    assert [snapshot(r) for r in again] == [snapshot(r) for r in plain]


@pytest.mark.parametrize('workers, counts', [(1, [2, 3]), (2, [3]), (5, [2])])
def test_one_worker_or_one_run_stays_in_this_process(thread_pools, workers, counts):
    pool, made = thread_pools
    problem = small_problem(2)
    seeds = [5 + m for m in counts]
    generations = []
    results = nsga2_runs(problem, counts, with_workers(workers), seeds,
                         progress=lambda m, statistics: generations.append(m))
    assert made == []
    assert [snapshot(r) for r in results] == \
        [snapshot(nsga2(problem, m, OPTIONS, s)) for m, s in zip(counts, seeds)]
    assert generations == [m for m in counts for _ in range(OPTIONS.generations + 1)]


def test_a_cancel_before_any_run_ends_stops_waiting_and_drops_the_queued_runs(thread_pools):
    pool, made = thread_pools
    pool.closed = True      # the runs wait at the gate: none can end before the cancel
    seen = []
    with pytest.raises(PlanningCancelled,
                       match='^cancelled during the NSGA-II run with m = 2$'):
        nsga2_runs(small_problem(3), [2, 3, 4], with_workers(2), [1, 2, 3],
                   progress=lambda m, statistics: seen.append(m), cancelled=lambda: True)
    assert seen == []
    executor, = made
    # Two threads for three runs: the third, still queued, is cancelled; none ended.
    assert len(executor.submitted) == 3 and executor.submitted[-1].cancelled()
    assert not any(f.done() and not f.cancelled() for f in executor.submitted)


def test_a_cancel_is_answered_within_the_poll_interval(thread_pools):
    """The first run cannot end (gate closed): the second look at the cancel, 50 ms on."""
    pool, made = thread_pools
    pool.closed = True
    looks = []

    def cancelled():
        looks.append(time.monotonic())
        return len(looks) >= 2

    with pytest.raises(PlanningCancelled, match='m = 2$'):
        nsga2_runs(small_problem(4), [2, 3], with_workers(2), [1, 2], cancelled=cancelled)
    assert len(looks) == 2
    # 50 ms, and a loaded machine's scheduling; a wait for the run itself is the gate's 3 s.
    assert looks[1] - looks[0] < 0.6


def test_a_cancel_after_the_first_run_keeps_its_progress(thread_pools):
    pool, made = thread_pools
    problem = small_problem(5)
    seen = []
    with pytest.raises(PlanningCancelled, match='m = 3$'):
        nsga2_runs(problem, [2, 3], with_workers(2), [7, 8],
                   progress=lambda m, statistics: seen.append((m, statistics)),
                   cancelled=lambda: any(m == 2 for m, _ in seen))
    assert seen == [(2, h) for h in nsga2(problem, 2, OPTIONS, 7).history]
    # Never cancelled: both runs, as the plain ones.
    results = nsga2_runs(problem, [2, 3], with_workers(2), [7, 8], cancelled=lambda: False)
    assert [snapshot(r) for r in results] == \
        [snapshot(nsga2(problem, m, OPTIONS, s)) for m, s in ((2, 7), (3, 8))]


@pytest.fixture
def fresh_pools(monkeypatch):
    """Give ``_pool`` an empty pool cache; shut every pool it made down afterwards."""
    server = multiprocessing.forkserver._forkserver
    if server._forkserver_pid is not None:
        try:
            os.waitpid(server._forkserver_pid, os.WNOHANG)
        except ChildProcessError:
            # A fork of the process that started the fork server (mutmut runs each mutant
            # in one) cannot use its parent's server: this process starts its own.
            server._forkserver_pid = server._forkserver_address = None
            server._forkserver_alive_fd = None
    cache = {}
    monkeypatch.setattr(optimization, '_POOL', cache)
    made = []
    real = optimization._pool

    def recorded(workers):
        made.append(real(workers))
        return made[-1]

    yield recorded
    for pool in made:
        pool.shutdown(wait=False, cancel_futures=True)


def test_the_pool_is_made_once_per_worker_count_from_a_fork_server(fresh_pools):
    two = fresh_pools(2)
    assert isinstance(two, concurrent.futures.ProcessPoolExecutor)
    assert two._max_workers == 2
    # Not a fork of this (threaded) process: a fork server's children.
    assert two._mp_context.get_start_method() == 'forkserver'
    assert fresh_pools(2) is two
    three = fresh_pools(3)
    assert three is not two and three._max_workers == 3
    assert fresh_pools(3) is three
    # The pool it replaced takes no more runs.
    with pytest.raises(RuntimeError, match='shutdown'):
        two.submit(int)
    assert fresh_pools(2)._max_workers == 2 and fresh_pools(2) is not two


def test_a_replaced_pool_drops_its_queued_runs_without_waiting(fresh_pools):
    """A new worker count must not wait for the old pool's runs nor let queued ones run."""
    one = fresh_pools(1)
    assert one.submit(int, '7').result(timeout=60) == 7       # its worker has started
    sleeps = [one.submit(time.sleep, 1.5) for _ in range(4)]
    # Two sleeps handed to the worker (3 s of work), the other two queued in the pool.
    deadline = time.monotonic() + 10.0
    while not sleeps[1].running() and time.monotonic() < deadline:
        time.sleep(0.01)
    start = time.monotonic()
    fresh_pools(2)
    assert time.monotonic() - start < 1.0
    # The worker's call queue holds the first ones; the last, still the pool's, is
    # cancelled by its manager thread (soon after; it would end 6 s on if run).
    # (Polled: concurrent.futures.wait is not woken by a cancel outside its pool's loop.)
    deadline = time.monotonic() + 10.0
    while not sleeps[-1].done() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert sleeps[-1].cancelled()


def first_population(problem, m, greedy_seeds, population_size=6):
    options = NsgaOptions(population_size=population_size, greedy_seeds=greedy_seeds,
                          min_spacing_m=0.1)
    chromosomes = optimization.Chromosomes(problem.poses, m, 0.1, 1, random.Random(0))
    return [list(ind) for ind in optimization._initial_population(problem, m, options,
                                                                  chromosomes)]


def two_local_optima():
    """
    Four placements whose greedy covers differ by start (test_optimization's blocked swap).

    A (1.05, 0), B (0, 0), C (1, 0), D (0.05, 0), 0.1 m apart at least: A-C and B-D may
    not stand together. Discs (area): X (5) reached by A, B; Y (5) by C, D; w (2) by A;
    z (1.5) by D; u (1) by B; v (0.5) by C. Singles: A 7, D 6.5, B 6, C 5.5. From A the
    cover is A + D, from D: D + A, from B: B + C, from C: C + B (no swap crosses the
    spacing).
    """
    reach = np.array([  # X  Y  w  z  u  v
        [1, 0, 1, 0, 0, 0],     # A
        [1, 0, 0, 0, 1, 0],     # B
        [0, 1, 0, 0, 0, 1],     # C
        [0, 1, 0, 1, 0, 0]],    # D
        dtype=bool)
    return PlacementProblem(np.array([[1.05, 0, 0], [0, 0, 0], [1.0, 0, 0], [0.05, 0, 0]]),
                            reach, reach * 0.05, np.zeros((6, 3)),
                            np.array([5.0, 5.0, 2.0, 1.5, 1.0, 0.5]), 0.05, 0.1, 0.2)


@pytest.mark.parametrize('greedy_seeds', [1, 2, 3, 4])
def test_greedy_seeds_start_from_the_best_singles_in_order(greedy_seeds):
    """Seed k starts from the k-th best single: A, D, B, C (genes are indices + 1)."""
    population = first_population(two_local_optima(), 2, greedy_seeds)
    assert len(population) == 6
    assert population[:greedy_seeds] == [[1, 4], [4, 1], [2, 3], [3, 2]][:greedy_seeds]


def test_a_greedy_seed_short_of_m_genes_is_padded_with_no_placement():
    """Only P0 reaches anything: its seed of three genes is P0 and two empty genes."""
    poses = np.column_stack([np.arange(4.0), np.zeros(4), np.zeros(4)])
    reach = np.zeros((4, 4), dtype=bool)
    reach[0, 0] = True
    lonely = PlacementProblem(poses, reach, reach * 0.05, np.zeros((4, 3)), np.ones(4), 0.05,
                              0.1, 0.2)
    population = first_population(lonely, 3, 1)
    assert population[0] == [1, 0, 0]
