"""
The planner's parameters, declared once: name, default, unit, range, meaning.

The ROS node declares each entry as a ROS parameter (with a descriptor built from this
table), the ``plan`` command reads the same names from the same YAML files
(``config/planner.yaml``: ROS parameter-file layout, ``<node>: ros__parameters: ...``),
and :func:`planner_options` turns the flat values into a validated
:class:`~bpo_ros.core.pipeline.PlannerOptions`.
"""

from dataclasses import dataclass
from pathlib import Path

from bpo_ros.core.coverage_path import CoveragePathOptions
from bpo_ros.core.errors import ConfigurationError
from bpo_ros.core.optimization import NsgaOptions
from bpo_ros.core.pipeline import PlannerOptions, SELECTION_POLICIES
from bpo_ros.core.placements import PlacementOptions
from bpo_ros.core.refinement import RefinementOptions
from bpo_ros.core.surface import SurfaceOptions
import yaml


@dataclass(frozen=True)
class Parameter:
    """One parameter: dotted name, default (its type is the parameter's), meaning, range."""

    name: str
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple = ()
    #: A float array whose length must be a multiple of this (0: any length).
    group: int = 0
    read_only: bool = False


PLANNER_PARAMETERS = (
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
    # Surface discs.
    Parameter('surface.disc_radius_m', 0.04, 'disc (SLD) radius [m]', 0.005, 0.5),
    Parameter('surface.region_of_interest', [], 'keep only points inside '
              '[xmin, ymin, zmin, xmax, ymax, zmax] [m]; empty = all', group=6),
    Parameter('surface.exclusion_boxes', [], 'leave out points inside these boxes, '
              '6 numbers each: xmin, ymin, zmin, xmax, ymax, zmax [m]', group=6),
    Parameter('surface.normal_hint', [0.0, 0.0, 1.0], 'disc normals point to this side '
              '(x, y, z): up for counters, towards the robot for walls', group=3),
    Parameter('surface.outlier_neighbours', 16, 'statistical outlier removal: neighbours '
              '(0 = off)', 0, 200),
    Parameter('surface.outlier_std_ratio', 2.5, 'statistical outlier removal: spread '
              'beyond which a point is dropped [std]', 0.5, 10.0),
    # Candidate and favoured placements.
    Parameter('placements.step_x_m', 0.05, 'candidate grid step in x [m]', 0.005, 1.0),
    Parameter('placements.step_y_m', 0.05, 'candidate grid step in y [m]', 0.005, 1.0),
    Parameter('placements.step_yaw_deg', 90.0, 'candidate grid step in yaw [deg]', 1.0, 360.0),
    Parameter('placements.region', [], 'candidate region [xmin, ymin, xmax, ymax] '
              '[m]; empty = the fixture footprint grown by the arm reach', group=4),
    Parameter('placements.clearance_m', 0.05, 'gap between robot and fixture footprints [m]',
              0.0, 1.0),
    Parameter('placements.footprint_resolution_m', 0.02, 'raster of the fixture footprint '
              '[m]', 0.005, 0.2),
    # NSGA-II (defaults: the paper's Table I).
    Parameter('optimization.population_size', 40, 'NSGA-II population', 4, 1000),
    Parameter('optimization.generations', 80, 'NSGA-II generations', 0, 10000),
    Parameter('optimization.mutation_probability', 0.6, 'probability of mutating a child',
              0.0, 1.0),
    Parameter('optimization.mutated_genes', 1, 'genes changed by a mutation', 1, 6),
    Parameter('optimization.crossover_probability', 0.9, 'probability of crossing a pair',
              0.0, 1.0),
    Parameter('optimization.tournament_size', 20, 'mating tournament participants', 1, 1000),
    Parameter('optimization.min_spacing_m', 0.1, 'least distance between two placements '
              'of a set [m]', 0.0, 10.0),
    Parameter('optimization.greedy_seeds', 4, 'greedy set-cover solutions in the first '
              'population', 0, 100),
    # Fine-tuning.
    Parameter('refinement.step_xy_m', 0.01, 'fine-tuning step in x and y [m]', 0.001, 0.5),
    Parameter('refinement.step_yaw_deg', 5.0, 'fine-tuning step in yaw [deg]', 0.1, 90.0),
    Parameter('refinement.steps', 1, 'fine-tuning moves per axis and side per round', 1, 10),
    Parameter('refinement.lift_levels', 11, 'lift positions tried over the travel', 1, 101),
    Parameter('refinement.max_rounds', 8, 'fine-tuning rounds at most', 0, 100),
    # Coverage path: raster passes over each placement's discs, and their time model (the
    # chosen plan's cleaning time; the execution sweeps the same path).
    Parameter('coverage_path.tool_width_m', 0.08, 'width one pass of the tool cleans [m]',
              0.005, 1.0),
    Parameter('coverage_path.pass_overlap', 0.1, 'share of the tool width neighbouring '
              'passes overlap', 0.0, 0.9),
    Parameter('coverage_path.waypoint_spacing_m', 0.02, 'spacing of tool waypoints along '
              'a pass [m]', 0.001, 0.5),
    Parameter('coverage_path.transfer_clearance_m', 0.05, 'tool lifted off the surface '
              'along the normal between strips [m]', 0.0, 0.5),
    Parameter('coverage_path.acceleration_mps2', 0.5, 'tool acceleration of the time '
              'model and the arm trajectories [m/s^2]', 0.01, 10.0),
    # The plan.
    Parameter('planning.min_placements', 2, 'fewest placements (NSGA-II runs per count)', 1, 6),
    Parameter('planning.max_placements', 4, 'most placements', 1, 6),
    Parameter('planning.selection_policy', 'max_coverage', 'which Pareto-front plan to '
              'choose', choices=SELECTION_POLICIES),
    Parameter('planning.target_coverage', 0.95, 'coverage the min_time policy must reach',
              0.01, 1.0),
    Parameter('planning.fine_tune', True, 'fine-tune the chosen placements'),
    Parameter('planning.verify_with_ik', True, 'confirm the chosen plan with IK'),
    Parameter('planning.time_with_trajectories', True, "time each chosen placement's sweep "
              'by its IK trajectory (what the execution sends; exact where joint limits '
              'bind, about 2 ms per waypoint) instead of the Cartesian model'),
    Parameter('planning.environment_collision', True, 'keep the arm out of the fixture '
              'voxels in the chosen plan'),
    Parameter('planning.occupancy_resolution_m', 0.02, 'fixture voxel size [m]', 0.005, 0.2),
    Parameter('planning.search_lift_m', -1.0, 'lift height during the search [m]; '
              '-1 = automatic', -1.0, 10.0),
)

_BY_NAME = {p.name: p for p in PLANNER_PARAMETERS}


def check_value(name: str, value, source: str = 'parameter'):
    """Validate one value against the table; return it converted to the default's type."""
    if name not in _BY_NAME:
        raise ConfigurationError(f'{source}: unknown parameter {name!r}')
    spec = _BY_NAME[name]
    default = spec.default
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigurationError(f'{source}: {name} = {value!r}; expected true or false')
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigurationError(f'{source}: {name} = {value!r}; expected a whole number')
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigurationError(f'{source}: {name} = {value!r}; expected a number')
        value = float(value)
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigurationError(f'{source}: {name} = {value!r}; expected text')
    elif isinstance(default, list):
        if not isinstance(value, (list, tuple)) or \
                not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise ConfigurationError(f'{source}: {name} = {value!r}; expected a list of numbers')
        value = [float(v) for v in value]
        if spec.group and len(value) % spec.group:
            raise ConfigurationError(
                f'{source}: {name} has {len(value)} numbers; expected a multiple of {spec.group}')
    if spec.low is not None and not spec.low <= value <= spec.high:
        raise ConfigurationError(
            f'{source}: {name} = {value!r}; expected a value in [{spec.low}, {spec.high}]')
    if spec.choices and value not in spec.choices:
        raise ConfigurationError(
            f'{source}: {name} = {value!r}; expected one of {", ".join(spec.choices)}')
    return value


def defaults() -> dict:
    """Every parameter at its default."""
    return {p.name: (list(p.default) if isinstance(p.default, list) else p.default)
            for p in PLANNER_PARAMETERS}


def _flatten(tree: dict, prefix: str = '') -> dict:
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(_flatten(value, f'{name}.'))
        else:
            flat[name] = value
    return flat


def load_parameter_file(path: str | Path, node: str = 'planner_node') -> dict:
    """
    Read ``<node>: ros__parameters:`` (or ``/**:``) of a ROS parameter file, flattened.

    :raises ConfigurationError: unreadable file, unknown names, bad values (named with
        the file).
    """
    path = Path(path)
    try:
        content = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ConfigurationError(f'cannot read parameter file {path}: {error}') from None
    if not isinstance(content, dict):
        raise ConfigurationError(f'{path}: expected "{node}: ros__parameters: ..."')
    values = {}
    for key in ('/**', node, f'/{node}'):
        section = content.get(key)
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            values.update(_flatten(section['ros__parameters']))
    if not values and content:
        raise ConfigurationError(f'{path}: no "{node}: ros__parameters:" section')
    return {name: check_value(name, value, str(path)) for name, value in values.items()}


def planner_options(values: dict) -> PlannerOptions:
    """Turn flat parameter values (missing ones: defaults) into validated planner options."""
    merged = defaults()
    merged.update({name: check_value(name, value) for name, value in values.items()})

    def boxes(flat, size):
        return tuple((tuple(flat[i:i + size // 2]), tuple(flat[i + size // 2:i + size]))
                     for i in range(0, len(flat), size))

    roi = merged['surface.region_of_interest']
    region = merged['placements.region']
    surface = SurfaceOptions(
        disc_radius_m=merged['surface.disc_radius_m'],
        region_of_interest=boxes(roi, 6)[0] if roi else None,
        exclusion_boxes=boxes(merged['surface.exclusion_boxes'], 6),
        normal_hint=tuple(merged['surface.normal_hint']),
        outlier_neighbours=merged['surface.outlier_neighbours'],
        outlier_std_ratio=merged['surface.outlier_std_ratio'])
    placements = PlacementOptions(
        step_x_m=merged['placements.step_x_m'], step_y_m=merged['placements.step_y_m'],
        step_yaw_deg=merged['placements.step_yaw_deg'],
        region=boxes(region, 4)[0] if region else None,
        clearance_m=merged['placements.clearance_m'],
        footprint_resolution_m=merged['placements.footprint_resolution_m'])
    optimization = NsgaOptions(**{name.split('.', 1)[1]: merged[name] for name in merged
                                  if name.startswith('optimization.')})
    refinement = RefinementOptions(**{name.split('.', 1)[1]: merged[name] for name in merged
                                      if name.startswith('refinement.')})
    planning = {name.split('.', 1)[1]: merged[name] for name in merged
                if name.startswith('planning.')}
    lift = planning.pop('search_lift_m')
    coverage_path = CoveragePathOptions(**{name.split('.', 1)[1]: merged[name]
                                           for name in merged
                                           if name.startswith('coverage_path.')})
    return PlannerOptions(surface=surface, placements=placements, optimization=optimization,
                          refinement=refinement, search_lift_m=None if lift < 0 else lift,
                          coverage_path=coverage_path, **planning)


def resolve_path(text: str) -> Path:
    """
    Resolve a file path, or ``package://bpo_ros/<path>`` for a file shipped in bpo_ros.

    :raises ConfigurationError: a ``package://`` URI of another package (resolve those
        with ROS tools before passing them here).
    """
    prefix = 'package://'
    if not text.startswith(prefix):
        return Path(text).expanduser()
    package, _, relative = text[len(prefix):].partition('/')
    if package != 'bpo_ros':
        raise ConfigurationError(f'{text}: only package://bpo_ros/... is resolved here')
    return Path(__file__).resolve().parent.parent / relative


def parameter_file_text(node: str = 'planner_node') -> str:
    """
    Write the table as a ROS parameter file with every default: config/planner.yaml.

    ``python -m bpo_ros.core.config > config/planner.yaml`` regenerates it; a test keeps
    the file and the table equal.
    """
    lines = ['# Parameters of planner_node (and of the plan command), in ROS 2 parameter-file',
             '# layout:',
             '#   planner_node --ros-args --params-file config/planner.yaml',
             '#   plan --params config/planner.yaml --cloud FILE',
             '# Generated from the one parameter table, bpo_ros/core/config.py, with',
             '#   python -m bpo_ros.core.config > config/planner.yaml',
             '# (a test keeps the two equal). Units are in the names and comments.',
             f'{node}:', '  ros__parameters:']
    section = None
    for spec in PLANNER_PARAMETERS:
        group, _, key = spec.name.rpartition('.')
        indent = '      ' if group else '    '
        if group and group != section:
            section = group
            lines.append(f'    {group}:')
        value = spec.default
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, str):
            text = repr(value)
        else:
            text = str(value)
        notes = spec.description
        if spec.low is not None:
            notes += f' [{spec.low} .. {spec.high}]'
        if spec.choices:
            notes += f' ({" | ".join(spec.choices)})'
        if spec.read_only:
            notes += ' (read at start)'
        lines += [f'{indent}# {notes}', f'{indent}{key}: {text}']
    return '\n'.join(lines) + '\n'


if __name__ == '__main__':
    print(parameter_file_text(), end='')
