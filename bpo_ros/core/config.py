"""
The planner's parameters, declared once: name, default, unit, range, meaning.

The ROS node declares each entry as a ROS parameter (with a descriptor built from this
table), the ``plan`` command reads the same names from the same YAML files
(``config/planner.yaml``: ROS parameter-file layout, ``<node>: ros__parameters: ...``),
and :func:`planner_options` turns the flat values into a validated
:class:`~bpo_ros.core.pipeline.PlannerOptions`.
"""

from pathlib import Path
import re

from bpo_ros.core.arm_reach import MAX_QUERY_THREADS
from bpo_ros.core.coverage_path import CoveragePathOptions
from bpo_ros.core.errors import ConfigurationError
from bpo_ros.core.optimization import NsgaOptions
from bpo_ros.core.parameters import Parameter, ParameterTable, resolve_path  # noqa: F401
from bpo_ros.core.pipeline import OBJECTIVES, PlannerOptions, SELECTION_POLICIES
from bpo_ros.core.placements import PlacementOptions, RobustOptions
from bpo_ros.core.reachability_format import reachability_map_path  # noqa: F401
from bpo_ros.core.refinement import RefinementOptions
from bpo_ros.core.surface import SurfaceOptions

# The defaults are the option dataclasses' own (one place); the table adds what ROS
# needs: the flat names, units, ranges and descriptions.
_SURFACE, _PLACEMENTS, _NSGA = SurfaceOptions(), PlacementOptions(), NsgaOptions()
_REFINEMENT, _COVERAGE, _PLANNER = RefinementOptions(), CoveragePathOptions(), PlannerOptions()
_ROBUST = RobustOptions()


PLANNER_PARAMETERS = ParameterTable('planner_node', (
    # Node-level settings (read at start).
    Parameter('reachability_map', '', 'reachability map file; empty = the default map of '
              'the robot (build_reachability_map --print-default-path)', read_only=True),
    Parameter('robot_description', '', 'robot.yaml of the robot; empty = the bundled '
              'reference robot', read_only=True),
    Parameter('planning_frame', 'map', 'frame of clouds, placements and plans'),
    Parameter('default_cloud', '', 'cloud file (.ply, .pcd, .npy) used when a request has '
              'no cloud and none was received on target_cloud; empty = none'),
    Parameter('data_directory', '', 'directory of the last good plan (republished after a '
              'restart); nothing is written outside it; empty = $BPO_ROS_CACHE/planner_node '
              '(default ~/.cache/bpo_ros/planner_node)', read_only=True),
    Parameter('planning_worker', 'process', 'where the planning runs: a process of its own '
              '(the callbacks keep the interpreter lock; a cancel not honoured in 0.25 s '
              'ends it and starts a fresh one) or a thread of the node',
              choices=('process', 'thread'), read_only=True),
    Parameter('query_threads', 1, 'threads each reachability map query shares (its '
              'compiled loops split the pairs); the same plans whatever the number',
              1, MAX_QUERY_THREADS, read_only=True),
    # Surface discs.
    Parameter('surface.disc_radius_m', _SURFACE.disc_radius_m,
              'disc (SLD) radius [m]', 0.005, 0.5),
    Parameter('surface.region_of_interest', [], 'keep only points inside '
              '[xmin, ymin, zmin, xmax, ymax, zmax] [m]; empty = all', group=6),
    Parameter('surface.exclusion_boxes', [], 'leave out points inside these boxes, '
              '6 numbers each: xmin, ymin, zmin, xmax, ymax, zmax [m]', group=6),
    Parameter('surface.normal_hint', [float(v) for v in _SURFACE.normal_hint],
              'disc normals point to this side (x, y, z): up for counters, towards the robot for '
              'walls', group=3),
    Parameter('surface.outlier_neighbours', _SURFACE.outlier_neighbours,
              'statistical outlier removal: neighbours (0 = off; 1 is refused: a point is its '
              'own nearest)', 0, 200),
    Parameter('surface.outlier_std_ratio', _SURFACE.outlier_std_ratio,
              'statistical outlier removal: spread beyond which a point is dropped [std]',
              0.5, 10.0),
    # Candidate and favoured placements.
    Parameter('placements.step_x_m', _PLACEMENTS.step_x_m,
              'candidate grid step in x [m]', 0.005, 1.0),
    Parameter('placements.step_y_m', _PLACEMENTS.step_y_m,
              'candidate grid step in y [m]', 0.005, 1.0),
    Parameter('placements.step_yaw_deg', _PLACEMENTS.step_yaw_deg,
              'candidate grid step in yaw [deg]', 1.0, 360.0),
    Parameter('placements.region', [], 'candidate region [xmin, ymin, xmax, ymax] '
              '[m]; empty = the fixture footprint grown by the arm reach', group=4),
    Parameter('placements.clearance_m', _PLACEMENTS.clearance_m,
              'gap between robot and fixture footprints [m]', 0.0, 1.0),
    Parameter('placements.footprint_resolution_m', _PLACEMENTS.footprint_resolution_m,
              'raster of the fixture footprint [m]', 0.005, 0.2),
    # NSGA-II (defaults: the paper's Table I).
    Parameter('optimization.population_size', _NSGA.population_size,
              'NSGA-II population', 4, 1000),
    Parameter('optimization.generations', _NSGA.generations, 'NSGA-II generations', 0, 10000),
    Parameter('optimization.mutation_probability', _NSGA.mutation_probability,
              'probability of mutating a child', 0.0, 1.0),
    Parameter('optimization.mutated_genes', _NSGA.mutated_genes,
              'genes changed by a mutation', 1, 6),
    Parameter('optimization.crossover_probability', _NSGA.crossover_probability,
              'probability of crossing a pair', 0.0, 1.0),
    Parameter('optimization.tournament_size', _NSGA.tournament_size,
              'mating tournament participants', 1, 1000),
    Parameter('optimization.min_spacing_m', _NSGA.min_spacing_m,
              'least distance between two placements of a set [m]', 0.0, 10.0),
    Parameter('optimization.greedy_seeds', _NSGA.greedy_seeds,
              'greedy set-cover solutions in the first population', 0, 100),
    Parameter('optimization.workers', _NSGA.workers,
              'processes the NSGA-II runs (one per placement count) share; the same fronts '
              'whatever the number', 1, 64),
    # Fine-tuning.
    Parameter('refinement.step_xy_m', _REFINEMENT.step_xy_m,
              'fine-tuning step in x and y [m]', 0.001, 0.5),
    Parameter('refinement.step_yaw_deg', _REFINEMENT.step_yaw_deg,
              'fine-tuning step in yaw [deg]', 0.1, 90.0),
    Parameter('refinement.steps', _REFINEMENT.steps,
              'fine-tuning moves per axis and side per round', 1, 10),
    Parameter('refinement.lift_levels', _REFINEMENT.lift_levels,
              'lift positions tried over the travel', 1, 101),
    Parameter('refinement.max_rounds', _REFINEMENT.max_rounds,
              'fine-tuning rounds at most', 0, 100),
    # Coverage path: raster passes over each placement's discs, and their time model (the
    # chosen plan's cleaning time; the execution sweeps the same path).
    Parameter('coverage_path.tool_width_m', _COVERAGE.tool_width_m,
              'width one pass of the tool cleans [m]', 0.005, 1.0),
    Parameter('coverage_path.pass_overlap', _COVERAGE.pass_overlap,
              'share of the tool width neighbouring passes overlap', 0.0, 0.9),
    Parameter('coverage_path.waypoint_spacing_m', _COVERAGE.waypoint_spacing_m,
              'spacing of tool waypoints along a pass [m]', 0.001, 0.5),
    Parameter('coverage_path.transfer_clearance_m', _COVERAGE.transfer_clearance_m,
              'tool lifted off the surface along the normal between strips [m]', 0.0, 0.5),
    Parameter('coverage_path.acceleration_mps2', _COVERAGE.acceleration_mps2,
              'tool acceleration of the time model and the arm trajectories [m/s^2]', 0.01, 10.0),
    # The plan.
    Parameter('planning.min_placements', _PLANNER.min_placements,
              'fewest placements (NSGA-II runs per count)', 1, 6),
    Parameter('planning.max_placements', _PLANNER.max_placements, 'most placements', 1, 6),
    Parameter('planning.selection_policy', _PLANNER.selection_policy, 'which Pareto-front plan to '
              'choose', choices=SELECTION_POLICIES),
    Parameter('planning.target_coverage', _PLANNER.target_coverage,
              'coverage the min_time policy must reach', 0.01, 1.0),
    Parameter('planning.fine_tune', _PLANNER.fine_tune, 'fine-tune the chosen placements'),
    Parameter('planning.verify_with_ik', _PLANNER.verify_with_ik,
              'confirm the chosen plan with IK'),
    Parameter('planning.time_with_trajectories', _PLANNER.time_with_trajectories,
              "time each chosen placement's sweep by its IK trajectory (what the execution sends;"
              ' exact where joint limits bind, about 2 ms per waypoint) instead of the Cartesian '
              'model'),
    Parameter('planning.environment_collision', _PLANNER.environment_collision,
              'keep the arm out of the fixture voxels in the chosen plan'),
    Parameter('planning.occupancy_resolution_m', _PLANNER.occupancy_resolution_m,
              'fixture voxel size [m]', 0.005, 0.2),
    Parameter('planning.search_lift_m', -1.0, 'lift height during the search [m]; '
              '-1 = automatic', -1.0, 10.0),
    Parameter('planning.objective', _PLANNER.objective, 'what the search maximises: robust '
              'coverage (a disc counts only if reached from the pose and every perturbed pose) '
              'or nominal coverage (at the exact pose)', choices=OBJECTIVES),
    # The placement error of robust coverage (reported under either objective).
    Parameter('planning.robust.position_error_m', _ROBUST.position_error_m,
              'base position error a robustly covered disc must stay reachable under: the '
              'radius of the perturbed poses [m] (1.5 sigma of the localisation; 0 with yaw '
              '0: nominal)', 0.0, 0.5),
    Parameter('planning.robust.yaw_error_deg', _ROBUST.yaw_error_deg,
              'base yaw error of the perturbed poses [deg]', 0.0, 30.0),
    Parameter('planning.robust.perturbed_poses', _ROBUST.perturbed_poses,
              'perturbed poses on the error circle, every 360/n deg, turned by + and - the '
              'yaw error in turn', 1, 16),
), finite_lists=False, list_noun='numbers')


def load_parameter_file(path: str | Path) -> dict:
    """
    Read the planner's values from a ROS parameter file (``planner_node:`` or ``/**:``).

    :raises ConfigurationError: unreadable file, unknown names, bad values (named with
        the file).
    """
    return PLANNER_PARAMETERS.load_file(path)


def _named_by_parameter(section: str, make):
    """
    Return ``make()``; its refusal of a field names the parameter (section.field).

    The options say ``normal_hint = ...``; whoever set it knows it as
    ``surface.normal_hint``, the name ``ros2 param set`` takes.
    """
    try:
        return make()
    except ConfigurationError as error:
        text = str(error)
        field = re.match(r'[a-z_]+', text)
        if field is None or f'{section}.{field.group()}' not in PLANNER_PARAMETERS:
            raise
        raise ConfigurationError(f'parameter: {section}.{text}') from None


def planner_options(values: dict) -> PlannerOptions:
    """Turn flat parameter values (missing ones: defaults) into validated planner options."""
    merged = PLANNER_PARAMETERS.defaults()
    merged.update({name: PLANNER_PARAMETERS.check(name, value)
                   for name, value in values.items()})

    def boxes(flat, size):
        return tuple((tuple(flat[i:i + size // 2]), tuple(flat[i + size // 2:i + size]))
                     for i in range(0, len(flat), size))

    roi = merged['surface.region_of_interest']
    region = merged['placements.region']
    surface = _named_by_parameter('surface', lambda: SurfaceOptions(
        disc_radius_m=merged['surface.disc_radius_m'],
        region_of_interest=boxes(roi, 6)[0] if roi else None,
        exclusion_boxes=boxes(merged['surface.exclusion_boxes'], 6),
        normal_hint=tuple(merged['surface.normal_hint']),
        outlier_neighbours=merged['surface.outlier_neighbours'],
        outlier_std_ratio=merged['surface.outlier_std_ratio']))
    placements = _named_by_parameter('placements', lambda: PlacementOptions(
        step_x_m=merged['placements.step_x_m'], step_y_m=merged['placements.step_y_m'],
        step_yaw_deg=merged['placements.step_yaw_deg'],
        region=boxes(region, 4)[0] if region else None,
        clearance_m=merged['placements.clearance_m'],
        footprint_resolution_m=merged['placements.footprint_resolution_m']))
    optimization = NsgaOptions(**{name.split('.', 1)[1]: merged[name] for name in merged
                                  if name.startswith('optimization.')})
    refinement = RefinementOptions(**{name.split('.', 1)[1]: merged[name] for name in merged
                                      if name.startswith('refinement.')})
    planning = {name.split('.', 1)[1]: merged[name] for name in merged
                if name.startswith('planning.')}
    lift = planning.pop('search_lift_m')
    robust = RobustOptions(**{name.split('.', 1)[1]: planning.pop(name)
                              for name in list(planning) if name.startswith('robust.')})
    coverage_path = CoveragePathOptions(**{name.split('.', 1)[1]: merged[name]
                                           for name in merged
                                           if name.startswith('coverage_path.')})
    return PlannerOptions(surface=surface, placements=placements, optimization=optimization,
                          refinement=refinement, search_lift_m=None if lift < 0 else lift,
                          robust=robust,
                          coverage_path=coverage_path, **planning)


def parameter_file_text() -> str:
    """
    Write the table as a ROS parameter file with every default: config/planner.yaml.

    ``python -m bpo_ros.core.config > config/planner.yaml`` regenerates it; a test keeps
    the file and the table equal.
    """
    return PLANNER_PARAMETERS.file_text([
        'Parameters of planner_node (and of the plan command), in ROS 2 parameter-file',
        'layout:',
        '  planner_node --ros-args --params-file config/planner.yaml',
        '  plan --params config/planner.yaml --cloud FILE',
        'Generated from the one parameter table, bpo_ros/core/config.py, with',
        '  python -m bpo_ros.core.config > config/planner.yaml',
        '(a test keeps the two equal). Units are in the names and comments.'])


if __name__ == '__main__':
    print(parameter_file_text(), end='')
