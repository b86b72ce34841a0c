"""The planning core must run without ROS: importing it loads no rclpy and no messages."""

from pathlib import Path
import subprocess
import sys

import bpo_ros.core

CORE = Path(bpo_ros.core.__file__).parent
MODULES = sorted(f'bpo_ros.core.{p.stem}' for p in CORE.glob('*.py') if p.stem != '__init__')
ROS_PREFIXES = ('rclpy', 'rosidl', 'rcl_interfaces', 'builtin_interfaces', 'ament_index')


def test_core_has_modules():
    assert 'bpo_ros.core.reachability' in MODULES


def test_importing_the_core_loads_no_ros_module():
    script = (
        'import importlib, sys\n'
        f'for name in {MODULES!r}:\n'
        '    importlib.import_module(name)\n'
        'print("\\n".join(sorted(sys.modules)))\n')
    loaded = subprocess.run([sys.executable, '-c', script], check=True, capture_output=True,
                            text=True).stdout.split()
    offending = [m for m in loaded if m.split('.')[0].startswith(ROS_PREFIXES) or
                 m.split('.')[0].endswith('_msgs') or m.split('.')[0].endswith('_interfaces')]
    assert offending == []
