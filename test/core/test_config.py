"""The planner's parameter table: one place for each default; one way to the default map."""

from dataclasses import fields
import sys

from bpo_ros.cli import build_reachability_map
from bpo_ros.core import parameters
from bpo_ros.core.config import planner_options, PLANNER_PARAMETERS, reachability_map_path
from bpo_ros.core.pipeline import PlannerOptions
from bpo_ros.core.reachability_format import default_map_options, default_map_path
from bpo_ros.core.reachability_format import load_map_options, MapOptions
import pytest


def flat(options, prefix=''):
    """Nested option dataclasses -> {dotted field name: value}."""
    values = {}
    for field in fields(options):
        value = getattr(options, field.name)
        if hasattr(value, '__dataclass_fields__'):
            values.update(flat(value, f'{prefix}{field.name}.'))
        else:
            values[f'{prefix}{field.name}'] = value
    return values


def test_every_table_default_is_the_option_dataclasses_default():
    options = flat(PlannerOptions())
    table = PLANNER_PARAMETERS.defaults()
    # Table names of the top-level options are under planning.; None has a sentinel.
    sentinels = {'planning.search_lift_m': (-1.0, None),
                 'surface.region_of_interest': ([], None), 'placements.region': ([], None),
                 'surface.exclusion_boxes': ([], ())}
    for name, default in table.items():
        field = name.replace('planning.', '', 1)
        if '.' not in name:         # the node's own (files, frame): no planner option
            assert field not in options, name
            continue
        if name in sentinels:
            assert (default, options[field]) == sentinels[name], name
        elif isinstance(default, list):
            assert tuple(default) == tuple(options[field]), name
        else:
            assert default == options[field] and type(default) is type(options[field]), name
    # Every option is in the table but the cloud filter's least point count (not a ROS
    # parameter: the table's defaults come from the dataclasses, so it cannot disagree).
    assert set(options) - {n.replace('planning.', '', 1) for n in table} == {
        'surface.min_points'}
    assert planner_options({}) == PlannerOptions()


def test_the_default_map_follows_config_reachability_map_yaml(
        tmp_path, monkeypatch, capsys, reference_robot):
    # As shipped: the file's parameters are the ones the map is found by.
    shipped = load_map_options(parameters.SOURCE_CONFIG_DIR / 'reachability_map.yaml')
    assert default_map_options() == shipped
    assert default_map_path(reference_robot) == default_map_path(reference_robot, shipped)
    # Changed: setup (build_reachability_map), the nodes and the plan command all follow.
    changed = tmp_path / 'reachability_map.yaml'
    changed.write_text((parameters.SOURCE_CONFIG_DIR / 'reachability_map.yaml').read_text()
                       .replace('resolution_m: 0.02', 'resolution_m: 0.03'))
    monkeypatch.setattr(parameters, 'SOURCE_CONFIG_DIR', tmp_path)
    assert default_map_options().resolution_m == 0.03
    assert build_reachability_map.main(['--print-default-path']) == 0
    built = capsys.readouterr().out.strip()
    assert built == str(default_map_path(reference_robot))
    assert built == str(reachability_map_path('', reference_robot))
    assert built != str(default_map_path(reference_robot, shipped))
    # A file named explicitly wins.
    assert reachability_map_path('/maps/mine.npz', reference_robot).as_posix() == \
        '/maps/mine.npz'


def test_without_a_config_file_the_defaults_apply(tmp_path, monkeypatch):
    monkeypatch.setattr(parameters, 'SOURCE_CONFIG_DIR', tmp_path / 'no_source_tree')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    monkeypatch.setattr(sys, 'prefix', str(tmp_path))
    assert default_map_options() == MapOptions()
    share = tmp_path / 'share' / 'bpo_ros' / 'config'
    share.mkdir(parents=True)
    (share / 'reachability_map.yaml').write_text('reachability_map: {resolution_m: 0.04}\n')
    assert default_map_options() == MapOptions(resolution_m=0.04)


@pytest.mark.parametrize('name', ['optimization.mutation_probability',
                                  'optimization.crossover_probability',
                                  'refinement.max_rounds', 'placements.step_yaw_deg'])
def test_the_issues_examples_agree(name):
    section, _, field = name.partition('.')
    options = getattr(PlannerOptions(), section)
    assert PLANNER_PARAMETERS.defaults()[name] == getattr(options, field)
