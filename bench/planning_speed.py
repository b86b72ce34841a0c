"""
Planning speed: the whole plan per scene, medians over repeated runs, beside the exact MILP.

For each scene (the washbasin, the L-shaped counter), the whole plan with the default
options (config/planner.yaml: m = 2..4, environment check, fine-tuning, IK verification,
sweeps timed by their IK trajectories) runs ``--runs`` times in this one process with the
same seed: the first run is the warm-up (caches, lazy imports) and is reported apart, the
others give the medians of the wall time, the process CPU time and each stage. Beside them:
the exact maximum coverage of the exported problem (the very matrix NSGA-II searched) by
HiGHS (``exact_max_coverage`` of bench/plan_quality.py) and its solve time per m.

BLAS runs on one thread by default (``--blas-threads 1``, set before numpy loads): the
issue's figures are for one core, and on this shared 2-core machine OpenBLAS's second
thread made a (3809 x 239) matrix-vector product 20 to 30 times slower (12-17 ms against
0.6 ms) whenever the other core was busy. ``--blas-threads 0`` leaves the library default.

    python bench/planning_speed.py                         # both scenes, 8 runs each
    python bench/planning_speed.py --scenes washbasin --runs 4 --workers 2
    python bench/planning_speed.py --query-threads 2 --workers 2   # both cores
"""

import argparse
from dataclasses import replace
import json
import os
from pathlib import Path
import statistics
import sys
import time


def _blas_threads(argv) -> str:
    """Return the --blas-threads value of ``argv`` (it must act before numpy is imported)."""
    for index, word in enumerate(argv):
        if word == '--blas-threads' and index + 1 < len(argv):
            return argv[index + 1]
        if word.startswith('--blas-threads='):
            return word.split('=', 1)[1]
    return '1'


if __name__ == '__main__' and _blas_threads(sys.argv[1:]) != '0':
    for _name in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ[_name] = _blas_threads(sys.argv[1:])

from bpo_ros.core.arm_reach import ArmReach  # noqa: E402
from bpo_ros.core.pipeline import plan  # noqa: E402
from bpo_ros.core.reachability import ReachabilityMap  # noqa: E402
from bpo_ros.core.reachability_format import default_map_path  # noqa: E402
from bpo_ros.core.robot import load_robot  # noqa: E402
from bpo_ros.core.scenes import scene_options, SCENES  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from plan_quality import exact_max_coverage  # noqa: E402, I100

#: The issue's targets for the whole plan [s] (median, one core).
TARGETS_S = {'washbasin': 1.0, 'l_counter': 3.0}


def time_scene(name: str, robot, reachability_map, runs: int, workers: int, seed: int,
               milp_time_limit_s: float = 120.0, query_threads: int = 1) -> dict:
    """Plan one scene ``runs`` times; medians of the runs after the first, the MILP beside."""
    scene = SCENES[name]()
    options = scene_options(scene)
    if workers != 1:
        options = replace(options, optimization=replace(options.optimization, workers=workers))
    walls, cpus, stages, stage_cpus, result = [], [], [], [], None
    for run in range(runs):
        # CPU time per stage, from the stage announcements: on a shared machine the wall
        # time says as much about the other users as about the planner.
        cpu_of, current = {}, {'name': None, 'since': 0.0}

        def progress(stage, info, cpu_of=cpu_of, current=current):
            now = time.process_time()
            if stage != current['name']:
                if current['name'] is not None:
                    cpu_of[current['name']] = now - current['since']
                current.update(name=stage, since=now)
        wall, cpu = time.perf_counter(), time.process_time()
        result = plan(scene.points, ArmReach(robot, reachability_map, query_threads), options,
                      seed=seed, progress=progress)
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
        cpu_of[current['name']] = time.process_time() - current['since']
        stages.append(result.timings)
        stage_cpus.append(cpu_of)
        print(f'  {name} run {run}: {walls[-1]:.2f} s wall, {cpus[-1]:.2f} s CPU  '
              + '  '.join(f'{k} {v:.2f}' for k, v in result.timings.items()), flush=True)
    timed = slice(1, None) if runs > 1 else slice(0, None)
    names = list(stages[-1])
    problem = result.problem
    milp = {}
    for m in range(options.min_placements, options.max_placements + 1):
        try:
            optimum, bound, seconds = exact_max_coverage(problem.reachable, problem.areas, m,
                                                         milp_time_limit_s)
        except Exception as error:  # noqa: B902 (the timings must survive a MILP failure)
            milp[m] = {'exact_optimum': float('nan'), 'solve_s': float('nan'),
                       'error': f'{type(error).__name__}: {error}'}
            print(f'  {name} MILP m = {m} failed: {milp[m]["error"]}', flush=True)
            continue
        milp[m] = {'exact_optimum': round(float(optimum), 4), 'bound': round(float(bound), 4),
                   'solve_s': round(seconds, 3)}
    return {
        'scene': name, 'runs_timed': len(walls[timed]), 'workers': workers,
        'query_threads': query_threads, 'seed': seed,
        'warm_up_s': round(walls[0], 3),
        'wall_s_median': round(statistics.median(walls[timed]), 3),
        'wall_s_all': [round(w, 3) for w in walls],
        'cpu_s_median': round(statistics.median(cpus[timed]), 3),
        'stage_s_median': {k: round(statistics.median(s.get(k, 0.0) for s in stages[timed]), 3)
                           for k in names},
        'stage_cpu_s_median': {k: round(statistics.median(s.get(k, 0.0)
                                                          for s in stage_cpus[timed]), 3)
                               for k in names if k != 'total'},
        'target_s': TARGETS_S.get(name),
        'coverage': round(result.plan.coverage, 4), 'time_s': round(result.plan.time_s, 1),
        'placements': len(result.plan.placements),
        'problem_shape': list(problem.reachable.shape), 'milp': milp,
    }


def print_table(rows):
    stage_names = []
    for row in rows:
        stage_names += [k for k in row['stage_s_median'] if k not in stage_names]
    short = {'surface_discs': 'discs', 'favoured_placements': 'favoured',
             'optimization': 'nsga2', 'fine_tuning': 'tuning', 'sweep_timing': 'sweeps',
             'ik_verification': 'ik', 'final_check': 'check'}
    header = f'{"scene":<10} {"warm-up":>7} {"median":>7} {"target":>6} {"cpu":>6} ' + \
        ' '.join(f'{short.get(k, k):>8}' for k in stage_names) + '   plan          MILP s per m'
    print(header)
    for row in rows:
        stages = ' '.join(f'{row["stage_s_median"].get(k, float("nan")):8.2f}'
                          for k in stage_names)
        milp = ', '.join(f'm={m}: {v["solve_s"]:.2f} ({100 * v["exact_optimum"]:.1f} %)'
                         for m, v in row['milp'].items())
        target = '' if row['target_s'] is None else f'{row["target_s"]:.1f}'
        print(f'{row["scene"]:<10} {row["warm_up_s"]:7.2f} {row["wall_s_median"]:7.2f} '
              f'{target:>6} {row["cpu_s_median"]:6.2f} {stages}   '
              f'{row["placements"]} pl {100 * row["coverage"]:5.1f} % {row["time_s"]:6.1f} s   '
              f'{milp}')
        cpu = ' '.join(f'{row["stage_cpu_s_median"].get(k, row["cpu_s_median"]):8.2f}'
                       for k in stage_names)
        print(f'{"  CPU s":<10} {"":>7} {row["cpu_s_median"]:7.2f} {"":>6} {"":>6} {cpu}')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenes', nargs='+', default=['washbasin', 'l_counter'],
                        choices=sorted(SCENES))
    parser.add_argument('--runs', type=int, default=8,
                        help='plans per scene; the first is the warm-up (default 8: 7 timed)')
    parser.add_argument('--workers', type=int, default=1,
                        help='processes for the NSGA-II runs (optimization.workers)')
    parser.add_argument('--query-threads', type=int, default=1,
                        help='threads each map query shares (query_threads)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--milp-time-limit', type=float, default=120.0,
                        help="HiGHS's time limit per m [s]; its bound is printed when hit")
    parser.add_argument('--blas-threads', default='1',
                        help='BLAS threads, set before numpy loads; 0 = the library default')
    parser.add_argument('--json', type=Path,
                        default=Path(__file__).parent / 'results' / 'planning_speed.json')
    arguments = parser.parse_args(argv)
    if arguments.runs < 1:
        parser.error('--runs must be >= 1')
    robot = load_robot()
    reachability_map = ReachabilityMap.load(default_map_path(robot), robot)
    rows = [time_scene(name, robot, reachability_map, arguments.runs, arguments.workers,
                       arguments.seed, arguments.milp_time_limit, arguments.query_threads)
            for name in arguments.scenes]
    print(f'\nmedians of {max(arguments.runs - 1, 1)} runs after a warm-up [s]; '
          f'{arguments.workers} NSGA-II worker(s), {arguments.query_threads} query thread(s), '
          'BLAS threads '
          f'{os.environ.get("OPENBLAS_NUM_THREADS", "library default")}; load average '
          f'{os.getloadavg()[0]:.1f} at the end')
    print_table(rows)
    arguments.json.parent.mkdir(parents=True, exist_ok=True)
    arguments.json.write_text(json.dumps({
        'blas_threads': os.environ.get('OPENBLAS_NUM_THREADS', 'library default'),
        'load_average_at_end': os.getloadavg()[0], 'scenes': rows}, indent=1))
    print(f'wrote {arguments.json}', file=sys.stderr)


if __name__ == '__main__':
    main()
