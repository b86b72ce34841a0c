"""
Placement error: the share of a plan's coverage kept when the base stands a little off.

For each scene (the washbasin, a table, an L-shaped counter) and each objective (robust,
the default, and nominal), the chosen plan (default options, m = 2..4; the sweep timing and
the IK check are left out: they change neither the placements nor the discs) is perturbed
by Monte Carlo draws of the placement error, sigma 2 cm in x and y and 2 deg in yaw (the
simulated localisation's), every placement independently. For each draw the map (with the
environment check) is asked, at the drawn pose and the placement's lift, for the discs that
placement is assigned. Kept share: the area of the planned discs still reached over the
area planned: for robust plans the discs counted in ``robust_coverage`` (reached from the
pose and every perturbed pose), for nominal plans all their discs (``coverage``). Also
printed: the coverage left in the draw (all assigned discs still reached, over the whole
surface), comparable across the objectives. Median and 5th percentile over the draws.

    python bench/robustness.py                        # 200 draws, all scenes
    python bench/robustness.py --draws 500 --scenes washbasin
    python bench/robustness.py --objectives robust --position-error-m 0.03   # other settings
"""

import argparse
import json
from pathlib import Path
import sys
import time

from bpo_ros.core.arm_reach import ArmReach
from bpo_ros.core.environment import Occupancy
from bpo_ros.core.pipeline import plan, PlannerOptions
from bpo_ros.core.placements import robust_reachable, RobustOptions
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.reachability_format import default_map_path
from bpo_ros.core.robot import load_robot
from bpo_ros.core.scenes import scene_options, SCENES
from bpo_ros.core.surface import fixture_points
import numpy as np

SIGMA_M = 0.02
SIGMA_DEG = 2.0


def monte_carlo(robot, reachability_map, result, options: PlannerOptions, points, draws: int,
                rng) -> dict:
    """Draw placement errors for a plan's placements; return the kept shares per draw."""
    discs = result.discs
    occupancy = Occupancy(fixture_points(points, options.surface),
                          options.occupancy_resolution_m)
    placements = result.plan.placements
    poses = np.array([p.pose for p in placements])
    lifts = np.array([p.lift_m for p in placements])
    arm_reach = ArmReach(robot, reachability_map)
    nominal = arm_reach.query(poses, discs.centres, discs.normals, lifts,
                              occupancy=occupancy).reachable
    robust = robust_reachable(arm_reach, discs, poses, lifts, nominal, options.robust, occupancy)
    area = discs.areas
    planned_area = 0.0
    kept_planned = np.zeros(draws)
    kept_all = np.zeros(draws)
    for k, placement in enumerate(placements):
        owned = placement.disc_indices
        planned = robust[k, owned] if options.objective == 'robust' else nominal[k, owned]
        planned_area += float(area[owned][planned].sum())
        error = rng.normal(0.0, 1.0, (draws, 3)) * [SIGMA_M, SIGMA_M, np.radians(SIGMA_DEG)]
        drawn = placement.pose + error
        answer = arm_reach.query(drawn, discs.centres[owned], discs.normals[owned],
                                 placement.lift_m, occupancy=occupancy).reachable  # (draws, n)
        kept_planned += (answer & planned) @ area[owned]
        kept_all += answer @ area[owned]
    return {'planned_coverage': planned_area / area.sum(),
            'kept_share': kept_planned / planned_area,
            'coverage_in_draw': kept_all / area.sum()}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--draws', type=int, default=200)
    parser.add_argument('--seed', type=int, default=0, help='plan seed and error draws')
    parser.add_argument('--scenes', nargs='+', default=list(SCENES))
    parser.add_argument('--objectives', nargs='+', default=['robust', 'nominal'],
                        choices=['robust', 'nominal'])
    defaults = RobustOptions()
    parser.add_argument('--position-error-m', type=float, default=defaults.position_error_m,
                        help='planning.robust.position_error_m of the plans')
    parser.add_argument('--yaw-error-deg', type=float, default=defaults.yaw_error_deg,
                        help='planning.robust.yaw_error_deg of the plans')
    parser.add_argument('--perturbed-poses', type=int, default=defaults.perturbed_poses,
                        help='planning.robust.perturbed_poses of the plans')
    parser.add_argument('--json', type=Path,
                        default=Path(__file__).parent / 'results' / 'robustness.json')
    arguments = parser.parse_args(argv)
    robust = RobustOptions(arguments.position_error_m, arguments.yaw_error_deg,
                           arguments.perturbed_poses)
    print(f'robust check: {robust}; draws sigma {SIGMA_M} m, {SIGMA_DEG} deg', flush=True)
    robot = load_robot()
    reachability_map = ReachabilityMap.load(default_map_path(robot), robot)
    rows = []
    print(f'{"scene":10s} {"objective":9s} {"m":>2s} {"coverage":>8s} {"robust":>7s} '
          f'{"planned":>7s} | {"kept median":>11s} {"kept p5":>8s} | '
          f'{"left median":>11s} {"left p5":>8s} | plan s', flush=True)
    for name in arguments.scenes:
        scene = SCENES[name]()
        for objective in arguments.objectives:
            options = PlannerOptions(**{**scene_options(scene).__dict__,
                                        'objective': objective, 'robust': robust,
                                        'time_with_trajectories': False,
                                        'verify_with_ik': False})
            started = time.perf_counter()
            result = plan(scene.points, ArmReach(robot, reachability_map), options,
                          seed=arguments.seed)
            wall = time.perf_counter() - started
            draws = monte_carlo(robot, reachability_map, result, options, scene.points,
                                arguments.draws, np.random.default_rng(arguments.seed))
            kept, left = draws['kept_share'], draws['coverage_in_draw']
            row = {'scene': name, 'objective': objective,
                   'placements': len(result.plan.placements),
                   'coverage': round(result.plan.coverage, 4),
                   'robust_coverage': round(result.plan.robust_coverage, 4),
                   'planned_coverage': round(draws['planned_coverage'], 4),
                   'kept_share_median': round(float(np.median(kept)), 4),
                   'kept_share_p5': round(float(np.percentile(kept, 5)), 4),
                   'coverage_in_draw_median': round(float(np.median(left)), 4),
                   'coverage_in_draw_p5': round(float(np.percentile(left, 5)), 4),
                   'plan_wall_s': round(wall, 2), 'draws': arguments.draws,
                   'sigma_m': SIGMA_M, 'sigma_deg': SIGMA_DEG, 'seed': arguments.seed,
                   'robust_check': robust.__dict__}
            rows.append(row)
            print(f'{name:10s} {objective:9s} {row["placements"]:2d} '
                  f'{100 * row["coverage"]:7.1f}% {100 * row["robust_coverage"]:6.1f}% '
                  f'{100 * row["planned_coverage"]:6.1f}% | '
                  f'{100 * row["kept_share_median"]:10.1f}% {100 * row["kept_share_p5"]:7.1f}% | '
                  f'{100 * row["coverage_in_draw_median"]:10.1f}% '
                  f'{100 * row["coverage_in_draw_p5"]:7.1f}% | {wall:.1f}', flush=True)
    arguments.json.parent.mkdir(parents=True, exist_ok=True)
    arguments.json.write_text(json.dumps({'rows': rows}, indent=1))
    print(f'wrote {arguments.json}', file=sys.stderr)


if __name__ == '__main__':
    main()
