"""
Whole-plan CPU of two checkouts, interleaved: the ratio a noisy shared machine still gives.

On this project's shared 2-core machines the same plan's CPU time drifts by 1.5-2x within
minutes (other tenants: the stages a change did not touch drift with the rest), so two
benchmark runs one after the other can show a change that is not there. Here one worker
process per checkout (``--before DIR``, and this checkout) loads robot and map once, then
the two plan the same scene in turn, ``--runs`` times each after a warm-up; the figures
are the medians per checkout and per stage, and the median of the paired ratios
(before / after, each pair planned back to back).

The two sides may also be one checkout with other settings: the threads of each map query
(``--threads-before`` / ``--threads-after``, the ``query_threads`` parameter) and the
NSGA-II processes (``--workers-before`` / ``--workers-after``); with more than one thread
the figure that counts is the wall time (``--clock wall``), CPU time being summed over
the threads.

    python bench/ab_planning.py --before /tmp/before --scenes washbasin l_counter --runs 7
    python bench/ab_planning.py --threads-after 2 --workers-after 2 --clock wall
"""

import argparse
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys

#: The worker: plans on request, answers per plan with its CPU time per stage.
WORKER = r"""
import json, sys, time
from dataclasses import replace
from bpo_ros.core.arm_reach import ArmReach
from bpo_ros.core.pipeline import plan
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.reachability_format import default_map_path
from bpo_ros.core.robot import load_robot
from bpo_ros.core.scenes import scene_options, SCENES
robot = load_robot()
threads, workers, clock = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
# (ArmReach takes the threads since 7025bad: older checkouts only run with one)
arm_reach = ArmReach(robot, ReachabilityMap.load(default_map_path(robot), robot),
                     *([threads] if threads != 1 else []))
now = time.perf_counter if clock == 'wall' else time.process_time
print(json.dumps({'ready': True}), flush=True)
for line in sys.stdin:
    scene = SCENES[line.strip()]()
    stages, current = {}, {'name': None, 'since': 0.0}

    def progress(stage, info):
        at = now()
        if stage != current['name']:
            if current['name'] is not None:
                stages[current['name']] = at - current['since']
            current.update(name=stage, since=at)
    options = scene_options(scene)
    options = replace(options, optimization=replace(options.optimization, workers=workers))
    started = now()
    result = plan(scene.points, arm_reach, options, seed=0, progress=progress)
    stages[current['name']] = now() - current['since']
    print(json.dumps({'seconds': now() - started, 'stages': stages,
                      'coverage': result.plan.coverage, 'time_s': result.plan.time_s}),
          flush=True)
"""


def worker(checkout: Path, threads: int, workers: int, clock: str) -> subprocess.Popen:
    """Start a worker importing bpo_ros from ``checkout``; wait until it has loaded."""
    path = os.pathsep.join([str(checkout), os.environ.get('PYTHONPATH', '')])
    environment = dict(os.environ, OPENBLAS_NUM_THREADS='1', PYTHONPATH=path)
    process = subprocess.Popen([sys.executable, '-c', WORKER, str(threads), str(workers), clock],
                               cwd=checkout, env=environment,
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    json.loads(process.stdout.readline())
    return process


def ask(process: subprocess.Popen, scene: str) -> dict:
    """Plan ``scene`` in ``process``; return its answer."""
    process.stdin.write(scene + '\n')
    process.stdin.flush()
    return json.loads(process.stdout.readline())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--before', type=Path, default=None,
                        help='the other checkout (e.g. a git worktree of an older commit); '
                        'default: this one')
    for side in ('before', 'after'):
        parser.add_argument(f'--threads-{side}', type=int, default=1,
                            help='threads of each map query (query_threads)')
        parser.add_argument(f'--workers-{side}', type=int, default=1,
                            help='NSGA-II processes (optimization.workers)')
    parser.add_argument('--clock', choices=('cpu', 'wall'), default='cpu',
                        help="the process's CPU time (summed over its threads) or the wall "
                        'time')
    parser.add_argument('--scenes', nargs='+', default=['washbasin', 'l_counter'])
    parser.add_argument('--runs', type=int, default=7, help='timed plans per checkout')
    arguments = parser.parse_args(argv)
    after = Path(__file__).resolve().parents[1]
    before = after if arguments.before is None else arguments.before.resolve()
    workers = {'before': worker(before, arguments.threads_before, arguments.workers_before,
                                arguments.clock),
               'after': worker(after, arguments.threads_after, arguments.workers_after,
                               arguments.clock)}
    try:
        for scene in arguments.scenes:
            answers = {name: [] for name in workers}
            for run in range(arguments.runs + 1):
                for name, process in workers.items():
                    answer = ask(process, scene)
                    if run:                         # the first: warm-up
                        answers[name].append(answer)
            ratios = [b['seconds'] / a['seconds']
                      for b, a in zip(answers['before'], answers['after'])]
            median = {name: statistics.median(x['seconds'] for x in answers[name])
                      for name in workers}
            print(f'{scene}: {arguments.clock} median before {median["before"]:.2f} s, '
                  f'after {median["after"]:.2f} s; '
                  f'paired ratio median {statistics.median(ratios):.2f} '
                  f'(range {min(ratios):.2f}-{max(ratios):.2f}, {len(ratios)} pairs)')
            for name in workers:
                last = answers[name][-1]
                stages = {stage: statistics.median(x['stages'].get(stage, 0.0)
                                                   for x in answers[name])
                          for stage in last['stages']}
                print(f'  {name:6s} plan {100 * last["coverage"]:.1f} % {last["time_s"]:.1f} s; '
                      + '  '.join(f'{stage} {value:.2f}' for stage, value in stages.items()))
    finally:
        for process in workers.values():
            process.stdin.close()
            process.wait(timeout=30)


if __name__ == '__main__':
    main()
