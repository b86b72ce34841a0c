"""launch/bringup.launch.py: launch is not on PyPI, so check what can be checked here."""

import ast
from importlib.metadata import entry_points
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'launch' / 'bringup.launch.py'


def _keyword_values(tree, name):
    return [node.value.value for node in ast.walk(tree)
            if isinstance(node, ast.keyword) and node.arg == name and
            isinstance(node.value, ast.Constant)]


def test_the_launch_file_compiles_and_names_only_our_entry_points():
    source = LAUNCH.read_text()
    compile(source, str(LAUNCH), 'exec')
    tree = ast.parse(source)
    scripts = {e.name for e in entry_points(group='console_scripts')
               if e.value.startswith('bpo_ros.')}
    executables = _keyword_values(tree, 'executable')
    assert sorted(executables) == ['execution_node', 'planner_node', 'sim_robot']
    assert set(executables) <= scripts, scripts
    assert set(_keyword_values(tree, 'package')) == {'bpo_ros'}
    assert any(isinstance(node, ast.FunctionDef) and node.name == 'generate_launch_description'
               for node in tree.body)


def test_the_launch_file_uses_parameter_files_that_exist():
    source = LAUNCH.read_text()
    for name in ('planner.yaml', 'execution.yaml', 'sim_robot.yaml', 'washbasin.yaml'):
        assert name in source and (ROOT / 'config' / name).is_file(), name
