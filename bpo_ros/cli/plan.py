"""
plan: compute base placements for a point cloud, without ROS.

    plan --params config/planner.yaml --params config/washbasin.yaml \
         --json plan.json --plot plan.png --export-problem problem.npz

Prints a summary table; ``--json`` writes the whole plan and Pareto front,
``--export-problem`` the favoured placements, the discs and the boolean reachability
matrix (favoured placement x disc) so that optimality can be checked independently.
"""

import argparse
import json
import math
from pathlib import Path
import sys

from bpo_ros.core.arm_reach import ArmReach
from bpo_ros.core.config import load_parameter_file, planner_options, reachability_map_path
from bpo_ros.core.config import resolve_path
from bpo_ros.core.errors import BpoError
from bpo_ros.core.pipeline import plan, PlannerOptions
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.robot import load_robot, robot_description_path
from bpo_ros.core.surface import load_cloud
import numpy as np


def parse_arguments(argv):
    parser = argparse.ArgumentParser(prog='plan', description=__doc__.split('\n\n')[0])
    parser.add_argument('--cloud', default=None,
                        help='.ply, .pcd or .npy cloud (default: the default_cloud parameter)')
    parser.add_argument('--params', action='append', default=[], type=Path,
                        help='ROS parameter file(s) for planner_node, later ones win')
    parser.add_argument('--robot', type=Path, default=None, help='robot.yaml')
    parser.add_argument('--map', type=Path, default=None, help='reachability map file')
    parser.add_argument('--min-placements', type=int, default=None)
    parser.add_argument('--max-placements', type=int, default=None)
    parser.add_argument('--policy', default=None, help='max_coverage | min_time | knee')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--no-fine-tuning', action='store_true')
    parser.add_argument('--json', type=Path, default=None, help='write plan and front as JSON')
    parser.add_argument('--export-problem', type=Path, default=None,
                        help='write favoured poses, discs and reachability matrix (.npz)')
    parser.add_argument('--plot', type=Path, default=None, help='write a top view (.png)')
    return parser.parse_args(argv)


def plan_to_json(result) -> dict:
    """Everything about a planning result, as JSON-ready data."""
    def plan_data(p):
        return {
            'coverage': p.coverage, 'verified_coverage': p.verified_coverage,
            'robust_coverage': p.robust_coverage, 'time_s': p.time_s,
            'driving_time_s': p.driving_time_s,
            'manipulability': p.manipulability, 'uncovered': p.uncovered.tolist(),
            'unverified': p.unverified.tolist(),
            'placements': [{
                'x_m': float(q.pose[0]), 'y_m': float(q.pose[1]), 'yaw_rad': float(q.pose[2]),
                'lift_m': q.lift_m, 'disc_indices': q.disc_indices.tolist(),
                'manipulability': q.manipulability, 'tour_length_m': q.tour_length_m,
                'cleaning_time_s': q.cleaning_time_s} for q in p.placements]}
    discs = result.discs
    return {'plan': plan_data(result.plan), 'pareto_front': [plan_data(p) for p in result.front],
            'discs': {'centres': discs.centres.tolist(), 'normals': discs.normals.tolist(),
                      'radii': discs.radii.tolist(), 'areas': discs.areas.tolist()},
            'timings_s': result.timings, 'stats': result.stats,
            'provenance': result.provenance, 'history': result.history}


def print_summary(result, options: PlannerOptions = PlannerOptions(), stream=sys.stdout):
    p = result.plan
    error = options.robust
    verified = 'n/a' if p.verified_coverage is None else f'{100 * p.verified_coverage:.1f} %'
    print(f'discs: {len(result.discs)}   favoured placements: {len(result.favoured_poses)} '
          f'(of {result.stats["candidates"]} candidates)   front: {len(result.front)} plans',
          file=stream)
    robust = 'n/a' if p.robust_coverage is None else f'{100 * p.robust_coverage:.1f} %'
    print(f'coverage {100 * p.coverage:.1f} % (IK-verified {verified}, robust to '
          f'{100 * error.position_error_m:g} cm / {error.yaw_error_deg:g} deg {robust}; '
          f'objective {options.objective})   time {p.time_s:.1f} s '
          f'(driving {p.driving_time_s:.1f} s)   manipulability {p.manipulability:.2f}',
          file=stream)
    print(f'{"#":>2} {"x m":>7} {"y m":>7} {"yaw deg":>8} {"lift m":>7} {"discs":>6} '
          f'{"tour m":>7} {"clean s":>8}', file=stream)
    for index, placement in enumerate(p.placements):
        x, y, yaw = placement.pose
        print(f'{index:>2} {x:7.3f} {y:7.3f} {math.degrees(yaw):8.1f} {placement.lift_m:7.3f} '
              f'{len(placement.disc_indices):6d} {placement.tour_length_m:7.2f} '
              f'{placement.cleaning_time_s:8.1f}', file=stream)
    timings = '  '.join(f'{k} {v:.2f}' for k, v in result.timings.items())
    print(f'timings [s]: {timings}', file=stream)


def export_problem(path: Path, result, robot, reachability_map):
    """
    Write the problem NSGA-II searched: favoured poses and lifts x discs, reachability.

    The matrix is the search's own (environment check included when it was on; robust
    reachability with the robust objective), so the exact optimum of the file bounds the
    objective's coverage of the plan before fine-tuning.
    """
    problem = result.problem
    lifts = np.full(len(problem.poses), result.stats['search_lift_m'])
    np.savez_compressed(path, favoured_poses=problem.poses, lift_m=lifts,
                        disc_centres=result.discs.centres, disc_normals=result.discs.normals,
                        disc_areas=problem.areas, reachable=problem.reachable,
                        manipulability=problem.manipulability,
                        objective=np.array(result.stats.get('objective', 'nominal')))


def plot_plan(path: Path, result, robot, cloud: np.ndarray):
    """Top view: fixture points, discs coloured by placement, footprints, tours."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from bpo_ros.core.placements import transform_polygon
    figure, axes = plt.subplots(figsize=(10, 6))
    axes.scatter(cloud[:, 0], cloud[:, 1], s=0.3, c='0.8', label='fixture')
    discs = result.discs
    colours = plt.cm.tab10.colors
    for index in result.plan.uncovered:
        axes.add_patch(plt.Circle(discs.centres[index, :2], discs.radii[index], fill=False,
                                  color='red'))
    for k, placement in enumerate(result.plan.placements):
        colour = colours[k % len(colours)]
        for index in placement.disc_indices:
            axes.add_patch(plt.Circle(discs.centres[index, :2], discs.radii[index],
                                      color=colour, alpha=0.35))
        tour = discs.centres[placement.disc_indices]
        axes.plot(tour[:, 0], tour[:, 1], '-', color=colour, linewidth=0.8)
        outline = transform_polygon(robot.footprint, placement.pose[None])[0]
        axes.fill(outline[:, 0], outline[:, 1], color=colour, alpha=0.25)
        x, y, yaw = placement.pose
        axes.arrow(x, y, 0.25 * math.cos(yaw), 0.25 * math.sin(yaw), width=0.01, color=colour)
        axes.annotate(f'{k}: lift {placement.lift_m:.2f} m', (x, y), fontsize=8)
    axes.set_aspect('equal')
    axes.set_xlabel('x [m]')
    axes.set_ylabel('y [m]')
    axes.set_title(f'coverage {100 * result.plan.coverage:.1f} %, time '
                   f'{result.plan.time_s:.0f} s, {len(result.plan.placements)} placements')
    figure.savefig(path, dpi=120, bbox_inches='tight')
    plt.close(figure)


def main(argv=None) -> int:
    arguments = parse_arguments(sys.argv[1:] if argv is None else argv)
    try:
        values = {}
        for path in arguments.params:
            values.update(load_parameter_file(path))
        overrides = {'planning.min_placements': arguments.min_placements,
                     'planning.max_placements': arguments.max_placements,
                     'planning.selection_policy': arguments.policy}
        values.update({k: v for k, v in overrides.items() if v is not None})
        if arguments.no_fine_tuning:
            values['planning.fine_tune'] = False
        options = planner_options(values)
        robot_file = arguments.robot or robot_description_path(
            values.get('robot_description', ''))
        robot = load_robot(robot_file)
        map_file = arguments.map or reachability_map_path(values.get('reachability_map', ''),
                                                          robot)
        reachability_map = ReachabilityMap.load(map_file, robot)
        cloud_name = arguments.cloud or values.get('default_cloud')
        if not cloud_name:
            raise BpoError('no cloud: pass --cloud FILE or set default_cloud')
        cloud = load_cloud(resolve_path(cloud_name))
        arm_reach = ArmReach(robot, reachability_map, values.get('query_threads', 1))
        result = plan(cloud, arm_reach, options, seed=arguments.seed)
    except BpoError as error:
        print(f'plan: error: {error}', file=sys.stderr)
        return 2
    print_summary(result, options)
    if arguments.json:
        arguments.json.write_text(json.dumps(plan_to_json(result), indent=1))
        print(f'wrote {arguments.json}')
    if arguments.export_problem:
        export_problem(arguments.export_problem, result, robot, reachability_map)
        print(f'wrote {arguments.export_problem}')
    if arguments.plot:
        plot_plan(arguments.plot, result, robot, cloud)
        print(f'wrote {arguments.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
