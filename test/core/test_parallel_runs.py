"""The NSGA-II runs for several m on worker processes: the same fronts as in one process."""

from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.core.objectives import PlacementProblem
from bpo_ros.core.optimization import nsga2, nsga2_runs, NsgaOptions
import numpy as np
import pytest


def grid_problem(seed, placements=300, discs=120):
    """Placements on a floor strip, each reaching the discs within 0.6 m (unequal areas)."""
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(0, 3, placements), rng.uniform(-1, 0, placements),
                             rng.uniform(-np.pi, np.pi, placements)])
    centres = np.column_stack([rng.uniform(0, 3, discs), rng.uniform(0.1, 0.5, discs),
                               np.full(discs, 0.85)])
    gap = np.linalg.norm(poses[:, None, :2] - centres[None, :, :2], axis=-1)
    reachable = (gap < 0.6 + 0.3 * rng.random((placements, discs))) & (gap > 0.25)
    manipulability = np.where(reachable, rng.uniform(0.01, 0.1, (placements, discs)), 0.0)
    return PlacementProblem(poses, reachable, manipulability, centres,
                            rng.uniform(1e-3, 3e-3, discs), 0.056, 0.1, 0.2)


def snapshot(results):
    """Everything a run returns, as exact values."""
    return [(r.front.tolist(), r.evaluations,
             [(h.generation, h.coverage, h.time_s, h.manipulability, h.front_size)
              for h in r.history]) for r in results]


@pytest.mark.parametrize('seed', [0, 1])
def test_two_workers_give_the_fronts_of_one_bit_for_bit(seed):
    problem = grid_problem(seed)
    counts, seeds = [2, 3, 4], [seed * 1009 + m for m in (2, 3, 4)]
    options = NsgaOptions(population_size=20, generations=15)
    one = nsga2_runs(problem, counts, options, seeds)
    two = nsga2_runs(problem, counts, NsgaOptions(population_size=20, generations=15,
                                                  workers=2), seeds)
    assert snapshot(two) == snapshot(one)
    # And both are the plain runs, one after the other (the pipeline's old loop).
    plain = [nsga2(problem, m, options, s) for m, s in zip(counts, seeds)]
    assert snapshot(one) == snapshot(plain)
    # Not a vacuous comparison: another seed gives another history.
    other = nsga2_runs(problem, counts, options, [s + 1 for s in seeds])
    assert snapshot(other) != snapshot(one)


def test_progress_reports_every_generation_of_every_run_with_workers():
    problem = grid_problem(3)
    seen = []
    nsga2_runs(problem, [2, 3], NsgaOptions(population_size=10, generations=4, workers=2),
               [5, 6], progress=lambda m, statistics: seen.append((m, statistics.generation)))
    assert seen == [(2, g) for g in range(5)] + [(3, g) for g in range(5)]


def test_cancel_while_workers_run():
    problem = grid_problem(4)
    with pytest.raises(PlanningCancelled, match='m = 2'):
        nsga2_runs(problem, [2, 3], NsgaOptions(population_size=10, generations=4, workers=2),
                   [1, 2], cancelled=lambda: True)
    # The pool is still usable afterwards.
    assert len(nsga2_runs(problem, [2, 3], NsgaOptions(population_size=10, generations=2,
                                                       workers=2), [1, 2])) == 2
