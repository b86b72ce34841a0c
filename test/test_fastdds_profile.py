"""The Fast DDS profile every bpo_ros process uses, and how a process comes to use it."""

import os
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

from bpo_ros.cli import ros_domain
from bpo_ros.core import parameters

NAMESPACE = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'
ROOT = Path(__file__).resolve().parents[1]


def test_the_shipped_profile_shortens_the_default_writers_heartbeat_and_nothing_else():
    profiles = ElementTree.parse(ROOT / 'config' / 'fastdds_profile.xml').getroot()
    # Transports and discovery stay the rmw's (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    # keeps traffic on loopback only while no participant profile overrides it).
    assert [child.tag for child in profiles] == [NAMESPACE + 'data_writer']
    writer = profiles[0]
    assert writer.get('is_default_profile') == 'true'
    period = writer.find(f'{NAMESPACE}times/{NAMESPACE}heartbeatPeriod')
    seconds = int(period.find(NAMESPACE + 'sec').text) + \
        int(period.find(NAMESPACE + 'nanosec').text) * 1e-9
    assert 0.01 <= seconds <= 0.2, seconds


def test_an_unset_variable_is_pointed_at_the_shipped_profile(monkeypatch):
    monkeypatch.delenv(ros_domain.FASTDDS_PROFILES_VARIABLE, raising=False)
    chosen = ros_domain.use_fastdds_profile()
    assert chosen == os.environ[ros_domain.FASTDDS_PROFILES_VARIABLE]
    assert Path(chosen).resolve() == (ROOT / 'config' / 'fastdds_profile.xml').resolve()


def test_the_users_own_profiles_file_is_kept(monkeypatch, tmp_path):
    own = tmp_path / 'mine.xml'
    monkeypatch.setenv(ros_domain.FASTDDS_PROFILES_VARIABLE, str(own))
    assert ros_domain.use_fastdds_profile() == str(own)
    assert os.environ[ros_domain.FASTDDS_PROFILES_VARIABLE] == str(own)


def test_the_installed_copy_is_found_where_the_source_tree_has_none(monkeypatch, tmp_path):
    installed = tmp_path / 'prefix' / 'share' / 'bpo_ros' / 'config' / 'fastdds_profile.xml'
    installed.parent.mkdir(parents=True)
    installed.write_text('<profiles/>')
    monkeypatch.setattr(parameters, 'SOURCE_CONFIG_DIR', tmp_path / 'no_source_tree')
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.pathsep.join(
        [str(tmp_path / 'elsewhere'), str(tmp_path / 'prefix')]))
    assert parameters.shipped_config_file('fastdds_profile.xml') == installed
    assert parameters.shipped_config_file('absent.xml') is None


def _profiles_file_seen_by(code):
    """Run ``code`` in a fresh interpreter without the variable; the value it leaves."""
    env = {k: v for k, v in os.environ.items() if k != ros_domain.FASTDDS_PROFILES_VARIABLE}
    script = code + '\nimport os; print(os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"))'
    out = subprocess.run([sys.executable, '-c', script], env=env, cwd=ROOT, check=True,
                         capture_output=True, text=True, timeout=60).stdout
    return out.strip().splitlines()[-1]


def test_the_nodes_and_every_claimed_domain_use_the_profile():
    shipped = str((ROOT / 'config' / 'fastdds_profile.xml').resolve())
    # The nodes' start (planner_node and execution_node), before rclpy.init reads it.
    nodes = _profiles_file_seen_by(
        'import rclpy\n'
        'rclpy.init = lambda **_: None\n'
        'from bpo_ros.nodes import shutdown\n'
        'shutdown.init_with_stop_signals([])')
    assert str(Path(nodes).resolve()) == shipped
    claimed = _profiles_file_seen_by(
        'from bpo_ros.cli.ros_domain import claim_domain\nclaim_domain(50, 101)')
    assert str(Path(claimed).resolve()) == shipped
