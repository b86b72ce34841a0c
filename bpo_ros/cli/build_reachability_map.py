"""
build_reachability_map: build (or locate) the offline reachability map of a robot.

    build_reachability_map                         # the reference robot, default parameters
    build_reachability_map --if-missing            # only if the cached map is missing
    build_reachability_map --print-default-path    # where the default map lives
    build_reachability_map --robot my_robot.yaml --samples-per-joint 40 --jobs 2
"""

import argparse
import json
from pathlib import Path
import sys

from bpo_ros.core.errors import BpoError, ReachabilityMapError
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.reachability_format import default_map_options, default_map_path
from bpo_ros.core.reachability_format import load_map_options, MapOptions
from bpo_ros.core.robot import load_robot, REFERENCE_ROBOT


def parse_arguments(argv):
    parser = argparse.ArgumentParser(
        prog='build_reachability_map',
        description='Build the offline reachability map of a robot (paper section III-C).')
    parser.add_argument('--robot', type=Path, default=REFERENCE_ROBOT,
                        help='robot.yaml of the robot (default: the bundled reference robot)')
    parser.add_argument('--config', type=Path, default=None,
                        help='YAML with a reachability_map section (default: '
                             'config/reachability_map.yaml of bpo_ros)')
    parser.add_argument('--resolution', type=float, dest='resolution_m',
                        help='cell edge [m] (overrides the config)')
    parser.add_argument('--samples-per-joint', type=int, dest='samples_per_joint',
                        help='samples per sampled joint (overrides the config)')
    parser.add_argument('--approach-cone', type=float, dest='approach_cone_deg',
                        help='widest approach cone [deg] (overrides the config)')
    parser.add_argument('--jobs', type=int, default=1, help='worker processes (default 1)')
    parser.add_argument('--output', type=Path, default=None,
                        help='map file to write (default: the cache path, see '
                             '--print-default-path)')
    parser.add_argument('--if-missing', action='store_true',
                        help='do nothing if the output already holds a valid map for this robot')
    parser.add_argument('--print-default-path', action='store_true',
                        help='print the default map path for the robot and parameters, and exit')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    return parser.parse_args(argv)


def main(argv=None) -> int:
    arguments = parse_arguments(sys.argv[1:] if argv is None else argv)
    try:
        robot = load_robot(arguments.robot)
        options = load_map_options(arguments.config) if arguments.config \
            else default_map_options()
        overrides = {name: getattr(arguments, name)
                     for name in ('resolution_m', 'samples_per_joint', 'approach_cone_deg')
                     if getattr(arguments, name) is not None}
        if overrides:
            options = MapOptions(**{**options.__dict__, **overrides})
        output = arguments.output or default_map_path(robot, options)
        if arguments.print_default_path:
            print(default_map_path(robot, options))
            return 0
        if arguments.if_missing and output.is_file():
            try:
                existing = ReachabilityMap.load(output, robot)
                if existing.metadata['options'] == options.__dict__:
                    print(f'reachability map up to date: {output}')
                    return 0
            except ReachabilityMapError as error:
                print(f'rebuilding: {error}', file=sys.stderr)
        if not arguments.quiet:
            print(f'building the reachability map of {robot.name} ({robot.description_path}) '
                  f'with {json.dumps(options.__dict__)}', file=sys.stderr)
        reachability_map = ReachabilityMap.build(
            robot, options, jobs=arguments.jobs, progress=None if arguments.quiet else sys.stderr)
        reachability_map.save(output)
    except BpoError as error:
        print(f'build_reachability_map: error: {error}', file=sys.stderr)
        return 2
    metadata = reachability_map.metadata
    print(f'wrote {output}: {metadata["stored_configurations"]} configurations of '
          f'{metadata["sampled_configurations"]} sampled '
          f'({metadata["collision_free_configurations"]} collision-free), '
          f'{metadata["keys"]} keys, {output.stat().st_size / 1e6:.1f} MB, '
          f'{metadata["build_seconds"]:.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
