"""
Plan quality against the exact optimum, greedy and random placements; planning wall time.

For each scene (the washbasin, a table, an L-shaped counter) and m = 2, 3, 4 placements,
over several seeds: the chosen plan's coverage (NSGA-II + fine-tuning, default options:
environment check, IK, the robust objective; ``--objective nominal`` for the paper's):
the objective's coverage (robust: reached from the pose and every perturbed pose) and the
nominal one, the best coverage on the NSGA-II front before fine-tuning,
per-generation coverage (mean/std/best over the population, averaged over seeds: the
paper's Fig. 3), time, manipulability and stage times; side by side with the exact maximum
coverage of m favoured placements on the very matrix NSGA-II searched (what
``--export-problem`` writes: environment check included, robust with the robust
objective; an area-weighted ILP, HiGHS through scipy; no spacing constraint, so an upper
bound for the search), the gap of each seed to it, greedy set cover, and the best of 1000
random sets; one line per (scene, m, seed): chosen, optimum, gap, plan time, MILP time.
Then the whole washbasin plan with the default options (m = 2..4) is timed.

    python bench/plan_quality.py                    # 10 seeds, all scenes
    python bench/plan_quality.py --seeds 3 --scenes washbasin --repeats 0
"""

import argparse
import json
from pathlib import Path
import statistics
import sys
import time

from bpo_ros.core.arm_reach import ArmReach
from bpo_ros.core.objectives import evaluate, PlacementProblem
from bpo_ros.core.optimization import greedy_cover
from bpo_ros.core.pipeline import plan, PlannerOptions, searched_coverage
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.reachability_format import default_map_path
from bpo_ros.core.robot import load_robot
from bpo_ros.core.scenes import scene_options, SCENES
import numpy as np


def undominated(reachable: np.ndarray) -> np.ndarray:
    """
    Return the distinct rows that reach some disc and lie inside no other row.

    A placement whose disc set is inside another's never helps coverage: row i is inside
    row j when it has no disc j lacks (the rows are distinct, so j is bigger). Being
    inside is transitive: the rows kept from several matrices' kept rows stacked are the
    stack's (bench/lift_levels.py reduces its six levels so, once).
    """
    rows = np.unique(reachable[reachable.any(axis=1)], axis=0)
    inside = rows.astype(np.float32)
    outside = (~rows).astype(np.float32).T
    keep = np.ones(len(rows), dtype=bool)
    for start in range(0, len(rows), 1024):
        missing = inside[start:start + 1024] @ outside                 # (b, F) discs j lacks
        block = np.arange(len(missing))
        missing[block, start + block] = 1.0                            # not inside itself
        keep[start:start + 1024] = ~np.any(missing == 0, axis=1)
    return rows[keep]


def exact_max_coverage(reachable: np.ndarray, areas: np.ndarray, m: int,
                       time_limit_s: float = 120.0,
                       known_area: float = 0.0) -> tuple[float, float, float]:
    """
    Maximum coverage of m placements by MILP, after dropping dominated placements.

    :param known_area: the covered area of a set known to be feasible (greedy's): HiGHS
        may stop at its time limit with no set of its own, and a best-known value below
        a feasible one would flatter the search.
    :returns: the best coverage known (HiGHS's, or ``known_area``'s when larger), an upper
        bound on the optimum (HiGHS's dual bound; the LP relaxation's when HiGHS stopped
        before it had one; equal to the best when solved to optimality within
        ``time_limit_s``), and the solve time [s].
    """
    from scipy.optimize import Bounds, LinearConstraint, milp
    from scipy.sparse import csr_matrix, hstack, identity
    started = time.perf_counter()
    rows = undominated(reachable)
    placements, discs = rows.shape
    # Variables: x (placements, binary) then y (discs, [0, 1]); maximise areas . y.
    cost = np.concatenate([np.zeros(placements), -areas])
    cover = hstack([-csr_matrix(rows.T.astype(float)), identity(discs)])     # y - R^T x <= 0
    count = csr_matrix(np.concatenate([np.ones(placements), np.zeros(discs)])[None])
    result = milp(cost, constraints=[LinearConstraint(cover, -np.inf, 0.0),
                                     LinearConstraint(count, 0, m)],
                  integrality=np.concatenate([np.ones(placements), np.zeros(discs)]),
                  bounds=Bounds(0, 1), options={'time_limit': time_limit_s})
    best = max(-result.fun if result.fun is not None else 0.0, known_area)
    if result.status == 0:
        bound = -result.fun
    elif getattr(result, 'mip_dual_bound', None) is not None and \
            np.isfinite(result.mip_dual_bound):
        bound = -result.mip_dual_bound
    else:
        relaxed = milp(cost, constraints=[LinearConstraint(cover, -np.inf, 0.0),
                                          LinearConstraint(count, 0, m)],
                       bounds=Bounds(0, 1))
        bound = -relaxed.fun if relaxed.fun is not None else float(areas.sum())
    return best / areas.sum(), bound / areas.sum(), time.perf_counter() - started


def random_best(problem: PlacementProblem, m: int, rng, draws: int = 1000) -> float:
    genes = np.array([rng.choice(len(problem.poses), m, replace=False) for _ in range(draws)])
    return float(evaluate(problem, genes).coverage.max())


def run_scene(name, robot, reachability_map, seeds, placements_counts, objective,
              milp_time_limit_s=120.0):
    scene = SCENES[name]()
    options = scene_options(scene, objective=objective)
    rows = []
    for m in placements_counts:
        run_options = PlannerOptions(**{**options.__dict__, 'min_placements': m,
                                        'max_placements': m})
        chosen, front_best, times, manips, walls, stages, curves = [], [], [], [], [], [], []
        nominal = []
        optimum = None
        for seed in range(seeds):
            started = time.perf_counter()
            result = plan(scene.points, ArmReach(robot, reachability_map), run_options,
                          seed=seed)
            walls.append(time.perf_counter() - started)
            if optimum is None:
                # The matrix NSGA-II searched (what --export-problem writes): the same for
                # every seed, since the screening draws nothing at random.
                problem = result.problem
                greedy = evaluate(problem, np.array([greedy_cover(
                    problem, m, np.ones(len(problem.poses), bool),
                    options.optimization.min_spacing_m)])).coverage[0]
                optimum, bound, ilp_s = exact_max_coverage(
                    problem.reachable, problem.areas, m, milp_time_limit_s,
                    known_area=float(greedy) * float(problem.areas.sum()))
                rnd = random_best(problem, m, np.random.default_rng(0))
            chosen.append(searched_coverage(result.plan, objective))
            nominal.append(result.plan.coverage)
            front_best.append(max(searched_coverage(p, objective) for p in result.front))
            print(f'  {name:10s} m={m} seed {seed}: chosen {100 * chosen[-1]:6.2f} % '
                  f'(nominal {100 * nominal[-1]:6.2f} %)  optimum of the export '
                  f'{100 * optimum:6.2f} % (bound {100 * bound:6.2f} %)  '
                  f'gap {100 * (chosen[-1] - optimum):+5.2f} pp '
                  f'(to the bound {100 * (chosen[-1] - bound):+5.2f} pp)  '
                  f'plan {walls[-1]:.2f} s  milp {ilp_s:.2f} s', flush=True)
            times.append(result.plan.time_s)
            manips.append(result.plan.manipulability)
            stages.append(result.timings)
            curves.append([h['coverage'] for h in result.history[m]])
        curve = np.array(curves)          # (seeds, generations + 1, [mean, std, best])
        generations = curve.shape[1] - 1
        marks = sorted({0, min(10, generations), generations // 2, generations})
        rows.append({
            'scene': name, 'm': m, 'objective': objective, 'discs': len(result.discs),
            'favoured': len(result.favoured_poses),
            'candidates': result.stats['candidates'],
            'exact_optimum': round(optimum, 4), 'milp_bound': round(bound, 4),
            'ilp_s': round(ilp_s, 2),
            'gap_pp_min': round(100 * (min(chosen) - optimum), 2),
            'gap_pp_per_seed': [round(100 * (c - optimum), 2) for c in chosen],
            'gap_to_bound_pp_min': round(100 * (min(chosen) - bound), 2),
            'wall_s_per_seed': [round(w, 2) for w in walls],
            'nominal_coverage_median': round(statistics.median(nominal), 4),
            'greedy': round(float(greedy), 4), 'random_best_of_1000': round(rnd, 4),
            'chosen_coverage_median': round(statistics.median(chosen), 4),
            'chosen_coverage_min': round(min(chosen), 4),
            'chosen_coverage_mean': round(float(np.mean(chosen)), 4),
            'chosen_coverage_std': round(float(np.std(chosen)), 4),
            'front_best_before_fine_tuning_median': round(statistics.median(front_best), 4),
            'time_s_median': round(statistics.median(times), 1),
            'manipulability_median': round(statistics.median(manips), 3),
            'wall_s_median': round(statistics.median(walls), 3),
            'stage_s_median': {k: round(statistics.median(s.get(k, 0.0) for s in stages), 3)
                               for k in stages[0]},
            'coverage_by_generation': {
                str(g): {'mean': round(float(curve[:, g, 0].mean()), 4),
                         'std': round(float(curve[:, g, 1].mean()), 4),
                         'best': round(float(curve[:, g, 2].mean()), 4)} for g in marks},
        })
        row = rows[-1]
        sweep = row['stage_s_median'].get('sweep_timing', 0.0)
        print(f'{name:10s} m={m} discs {row["discs"]:4d} favoured {row["favoured"]:5d} | '
              f'optimum {100 * optimum:6.2f}  '
              f'chosen median {100 * row["chosen_coverage_median"]:6.2f} '
              f'(min {100 * row["chosen_coverage_min"]:6.2f}, gap {row["gap_pp_min"]:+5.2f} pp)  '
              f'front {100 * row["front_best_before_fine_tuning_median"]:6.2f}  '
              f'greedy {100 * greedy:6.2f}  random {100 * rnd:6.2f} | '
              f'plan {row["wall_s_median"]:.2f} s (sweep timing {sweep:.2f} s)  '
              f'milp {ilp_s:.2f} s', flush=True)
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, default=10)
    parser.add_argument('--scenes', nargs='+', default=list(SCENES))
    parser.add_argument('--placements', type=int, nargs='+', default=[2, 3, 4])
    parser.add_argument('--repeats', type=int, default=7, help='timed whole-plan runs')
    parser.add_argument('--objective', default='robust', choices=('robust', 'nominal'))
    parser.add_argument('--milp-time-limit', type=float, default=120.0, help='[s]')
    parser.add_argument('--json', type=Path,
                        default=Path(__file__).parent / 'results' / 'plan_quality.json')
    arguments = parser.parse_args(argv)
    robot = load_robot()
    reachability_map = ReachabilityMap.load(default_map_path(robot), robot)
    rows = []
    for name in arguments.scenes:
        rows.extend(run_scene(name, robot, reachability_map, arguments.seeds,
                              arguments.placements, arguments.objective,
                              arguments.milp_time_limit))
    whole = whole_washbasin_plan(robot, reachability_map, arguments.repeats) \
        if arguments.repeats else None
    arguments.json.parent.mkdir(parents=True, exist_ok=True)
    arguments.json.write_text(json.dumps({'rows': rows, 'whole_washbasin_plan': whole},
                                         indent=1))
    print(f'wrote {arguments.json}', file=sys.stderr)


def whole_washbasin_plan(robot, reachability_map, repeats: int) -> dict:
    """Time the whole washbasin plan with the default options, ``repeats`` times."""
    scene = SCENES['washbasin']()
    options = scene_options(scene)
    walls, stage_times = [], []
    for seed in range(repeats):
        started = time.perf_counter()
        result = plan(scene.points, ArmReach(robot, reachability_map), options, seed=seed)
        walls.append(time.perf_counter() - started)
        stage_times.append(result.timings)
    whole = {'wall_s_median': round(statistics.median(walls), 3),
             'wall_s_all': [round(w, 3) for w in walls],
             'stage_s_median': {k: round(statistics.median(s[k] for s in stage_times), 3)
                                for k in stage_times[0]},
             'coverage': result.plan.coverage, 'verified_coverage': result.plan.verified_coverage,
             'environment_collision_lost_coverage':
                 result.stats.get('environment_collision_lost_coverage')}
    print(f'whole washbasin plan (m = 2..4, fine-tuning, IK): median '
          f'{whole["wall_s_median"]:.2f} s over {repeats} runs; '
          f'stages {whole["stage_s_median"]}')
    return whole


if __name__ == '__main__':
    main()
