"""
The stock ament linters, with their own settings (ament_flake8.ini, pep257 conventions).

They run in their own processes: flake8 forks a worker pool, and forking this test
process after ROS tests have started DDS threads in it can deadlock the pool.
"""

from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parent.parent
PATHS = [str(ROOT / name) for name in ('bpo_ros', 'test', 'bench', 'setup.py')
         if (ROOT / name).exists()]
BIN = Path(sys.executable).parent


def run_linter(name):
    return subprocess.run([str(BIN / name), *PATHS], capture_output=True, text=True,
                          timeout=300)


@pytest.mark.linter
def test_flake8():
    result = run_linter('ament_flake8')
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.linter
def test_pep257():
    result = run_linter('ament_pep257')
    assert result.returncode == 0, result.stdout + result.stderr
