"""
The README's ``ros2 topic echo`` lines receive the latched messages, with the CLI's QoS.

The ros2 CLI is not on PyPI: each line's QoS is made here as Jazzy's ``ros2 topic echo``
makes it (any ``--qos-*`` option: the ``sensor_data`` profile, best effort, changed by the
options given; no option: reliability and durability matched to the publishers) and a
subscriber with exactly that QoS must get the latched message.
"""

import re
import shlex

from bpo_interfaces.msg import PlacementPlan
from geometry_msgs.msg import PoseArray
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile
from rclpy.qos import ReliabilityPolicy
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from ..nodes.conftest import ROOT

pytestmark = pytest.mark.ros
TYPES = {'/planner_node/summary': String, '/base_placements': PoseArray,
         '/placement_plan': PlacementPlan, '/planner_node/markers': MarkerArray}


def cli_qos(options: dict) -> QoSProfile:
    """Make the QoS ``ros2 topic echo`` (Jazzy) subscribes with, to a reliable latched topic."""
    keys = ('--qos-profile', '--qos-reliability', '--qos-durability', '--qos-depth',
            '--qos-history')
    profile = QoSProfile(history=qos_profile_sensor_data.history,
                         depth=qos_profile_sensor_data.depth,
                         reliability=qos_profile_sensor_data.reliability,
                         durability=qos_profile_sensor_data.durability)
    if not any(k in options for k in keys):
        profile.reliability = ReliabilityPolicy.RELIABLE        # all publishers are
        profile.durability = DurabilityPolicy.TRANSIENT_LOCAL
        return profile
    assert options.get('--qos-profile', 'sensor_data') == 'sensor_data'
    if '--qos-reliability' in options:
        profile.reliability = ReliabilityPolicy[options['--qos-reliability'].upper()]
    if '--qos-durability' in options:
        profile.durability = DurabilityPolicy[options['--qos-durability'].upper()]
    if '--qos-history' in options:
        profile.history = HistoryPolicy[options['--qos-history'].upper()]
    if '--qos-depth' in options:
        profile.depth = int(options['--qos-depth'])
    return profile


def readme_echo_lines():
    text = (ROOT / 'README.md').read_text()
    section = text[text.index('## Use it from ROS'):]
    section = section[:section.index('\n## ', 4)]
    lines = [line.split('#')[0].strip() for line in section.splitlines()
             if line.startswith('ros2 topic echo ')]
    assert lines, 'the README shows no ros2 topic echo line'
    return lines


def parse(line):
    words = shlex.split(line)[3:]
    topic, options, index = words[0], {}, 1
    while index < len(words):
        if re.match(r'--qos-|--field', words[index]):
            options[words[index]] = words[index + 1]
            index += 2
        else:
            index += 1
    return topic, options


def test_each_readme_echo_line_receives_the_latched_message(client):
    for line in readme_echo_lines():
        topic, options = parse(line)
        message = client.latched(TYPES[topic], topic, qos=cli_qos(options))
        assert message is not None, f'nothing received by: {line}'


def test_the_old_readme_line_received_nothing(client):
    # `--qos-durability transient_local` alone: best effort, so nothing latched arrives.
    # This is what the README said before; the check above would catch it.
    qos = cli_qos({'--qos-durability': 'transient_local'})
    assert qos.reliability == ReliabilityPolicy.BEST_EFFORT
    assert client.latched(PoseArray, '/base_placements', qos=qos, timeout=3.0) is None
