"""
Fast DDS's shared memory: a node's exit leaves none behind; a killed one's is removed.

Left behind, a dead participant's ports are reused by the next participants of the domain
and their traffic came seconds late or not at all (test_burst after test_shutdown).
"""

from pathlib import Path
import time

from bpo_ros.cli import ros_domain
import pytest

from .conftest import NodeProcess, ROOT

SHM = Path('/dev/shm')


def lock_files():
    return {p.name for p in SHM.glob('fastrtps_*') if p.name.endswith(('_el', '_sl'))}


def its_files(before, deadline_s=30.0):
    """Wait for the lock files a new participant adds; return them."""
    deadline = time.monotonic() + deadline_s
    while not lock_files() - before:
        assert time.monotonic() < deadline, 'the node made no shared-memory files'
        time.sleep(0.1)
    time.sleep(1.0)
    return lock_files() - before


@pytest.mark.ros
@pytest.mark.parametrize('module', ['bpo_ros.nodes.planner', 'bpo_ros.nodes.execution'])
def test_a_node_that_stops_leaves_no_shared_memory(tmp_path, module):
    ros_domain.remove_dead_shared_memory()
    before = lock_files()
    config = 'planner.yaml' if module.endswith('planner') else 'execution.yaml'
    node = NodeProcess(module, [ROOT / 'config' / config], tmp_path / 'node.log')
    mine = its_files(before)
    deadline = time.monotonic() + 60
    while 'ready' not in node.output():
        assert node.process.poll() is None and time.monotonic() < deadline, node.output()
        time.sleep(0.1)
    assert node.stop() == 0, node.output()
    left = mine & lock_files()
    assert not left, f'{module} left {sorted(left)} in /dev/shm'


@pytest.mark.ros
def test_a_killed_nodes_shared_memory_is_removed(tmp_path):
    ros_domain.remove_dead_shared_memory()
    before = lock_files()
    node = NodeProcess('bpo_ros.nodes.sim_robot', [ROOT / 'config' / 'sim_robot.yaml'],
                       tmp_path / 'sim.log')
    mine = its_files(before)
    ros_domain.remove_dead_shared_memory()
    assert mine <= lock_files()                 # alive: its files stay
    node.process.kill()
    node.process.wait()
    node.stop()
    assert mine <= lock_files()                 # killed: they stay behind...
    assert ros_domain.remove_dead_shared_memory()
    assert not mine & lock_files()              # ...until removed
    for name in mine:
        assert not (SHM / name[:-3]).exists()
