"""
The execution's replanned sweep against the planner's, from poses off by localisation error.

Plans the bundled washbasin (config/planner.yaml, seed 0), then for each placement draws
``--draws`` reached poses off the planned one (sigma ``--sigma-m`` and ``--sigma-deg``, the
simulated localisation's 2 cm / 2 deg by default) and replans the sweep there as the
execution does (plan_sweep from the stowed arm, the planned pose's seeds too). Prints, per
placement and in all: the replanned cleaning time over the planned one (median, max), the
draws over test_execution_node's bound (1.1 x planned + 1 s), the discs the replanned sweep
lost against the planned one's, and the replanning's CPU time.

    python bench/replanned_sweep.py                    # 10 draws per placement, seed 0
    python bench/replanned_sweep.py --draws 30 --rng 1
"""

import argparse
import math
import os
from pathlib import Path
import statistics
import time

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

from bpo_ros.core.arm_reach import ArmReach  # noqa: E402
from bpo_ros.core.execution_config import execution_options  # noqa: E402
from bpo_ros.core.execution_config import EXECUTION_PARAMETERS  # noqa: E402
from bpo_ros.core.pipeline import plan  # noqa: E402
from bpo_ros.core.reachability import ReachabilityMap  # noqa: E402
from bpo_ros.core.reachability_format import default_map_path  # noqa: E402
from bpo_ros.core.robot import load_robot  # noqa: E402
from bpo_ros.core.scenes import scene_options, SCENES  # noqa: E402
from bpo_ros.core.trajectory import plan_sweep  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--draws', type=int, default=10, help='reached poses per placement')
    parser.add_argument('--rng', type=int, default=0, help='seed of the draws')
    parser.add_argument('--sigma-m', type=float, default=0.02)
    parser.add_argument('--sigma-deg', type=float, default=2.0)
    arguments = parser.parse_args(argv)
    robot = load_robot()
    arm_reach = ArmReach(robot, ReachabilityMap.load(default_map_path(robot), robot))
    scene = SCENES['washbasin']()
    options = scene_options(scene)
    result = plan(scene.points, arm_reach, options, seed=0)
    execution = execution_options(
        EXECUTION_PARAMETERS.load_file(ROOT / 'config' / 'execution.yaml'), robot)
    stow = np.asarray(execution.stow_arm_positions, float)
    discs = result.discs
    radius = float(discs.radii.max())
    rng = np.random.default_rng(arguments.rng)
    sigma = np.array([arguments.sigma_m, arguments.sigma_m, math.radians(arguments.sigma_deg)])

    def sweep(placement, pose, seed_poses=()):
        return plan_sweep(arm_reach, discs.centres, discs.normals, radius, pose,
                          placement.lift_m, placement.disc_indices, options.coverage_path,
                          execution.trajectory, stow, seed_poses=seed_poses)

    def reached_discs(s):
        return set() if s is None else set(s.path.discs[s.solution.reachable].tolist())

    ratios, over, lost, cpus = [], 0, 0, []
    for index, placement in enumerate(result.plan.placements):
        pose = np.asarray(placement.pose, float)
        planned = sweep(placement, pose)
        planned_s = planned.trajectory.cleaning_end_s - planned.trajectory.cleaning_start_s
        own = []
        for _ in range(arguments.draws):
            reached = pose + rng.normal(0.0, sigma)
            started = time.process_time()
            replanned = sweep(placement, reached, seed_poses=(pose,))
            cpus.append(time.process_time() - started)
            if replanned is None:
                lost += len(reached_discs(planned))
                continue
            cleaning_s = replanned.trajectory.cleaning_end_s - \
                replanned.trajectory.cleaning_start_s
            own.append(cleaning_s / planned_s)
            over += cleaning_s > 1.1 * planned_s + 1.0
            lost += len(reached_discs(planned) - reached_discs(replanned))
        ratios += own
        print(f'placement {index}: planned {planned_s:6.1f} s, replanned / planned median '
              f'{statistics.median(own):.3f}, max {max(own):.3f}', flush=True)
    print(f'\n{len(ratios)} replanned sweeps: replanned / planned median '
          f'{statistics.median(ratios):.3f}, max {max(ratios):.3f}; {over} over 1.1 x + 1 s; '
          f'{lost} discs lost against the planned sweeps; CPU median '
          f'{statistics.median(cpus):.2f} s, max {max(cpus):.2f} s')


if __name__ == '__main__':
    main()
