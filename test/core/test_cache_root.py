"""One cache root for the map, the planner's last plan and the executor's progress."""

from pathlib import Path

from bpo_ros.core.execution_progress import default_progress_directory
from bpo_ros.core.parameters import cache_root
from bpo_ros.core.reachability_format import default_map_path
from bpo_ros.core.robot import load_robot, REFERENCE_ROBOT


def test_the_cache_root_follows_bpo_ros_cache_then_xdg_then_home(monkeypatch, tmp_path):
    monkeypatch.setenv('BPO_ROS_CACHE', str(tmp_path / 'bpo'))
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path / 'xdg'))
    assert cache_root() == tmp_path / 'bpo'
    monkeypatch.delenv('BPO_ROS_CACHE')
    assert cache_root() == tmp_path / 'xdg' / 'bpo_ros'
    monkeypatch.delenv('XDG_CACHE_HOME')
    monkeypatch.setenv('HOME', str(tmp_path / 'home'))
    assert cache_root() == tmp_path / 'home' / '.cache' / 'bpo_ros'


def test_every_default_location_is_under_the_cache_root(monkeypatch, tmp_path):
    monkeypatch.setenv('BPO_ROS_CACHE', str(tmp_path))
    assert default_progress_directory() == tmp_path / 'execution_node'
    path = default_map_path(load_robot(REFERENCE_ROBOT))
    assert path.parent == tmp_path / 'maps' and path.suffix == '.npz'
    assert isinstance(path, Path)
