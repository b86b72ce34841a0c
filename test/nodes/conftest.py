"""Fixtures that start real nodes in their own processes and a client node to talk to them."""

import os
from pathlib import Path
import signal
import subprocess
import sys

from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.cli.ros_domain import die_with_parent
from bpo_ros.testing.ros_client import SpinningClient
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

ROOT = Path(__file__).resolve().parents[2]
Codes = ComputeBasePlacements.Response
#: What a late subscriber to a latched topic (placement_plan, base_placements) asks for.
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)

#: planner_node's quick settings (a coarse candidate grid, a small NSGA-II) for the table
#: below: ``QUICK.format(data=<data directory>, generations=<NSGA-II generations>)``.
QUICK = """
planner_node:
  ros__parameters:
    data_directory: '{data}'
    placements:
      step_x_m: 0.1
      step_y_m: 0.1
      region: [-1.4, -1.2, 1.4, 1.2]
    optimization:
      population_size: 16
      generations: {generations}
    planning:
      min_placements: 1
      max_placements: 2
"""


def table_points(offset=(0.0, 0.0, 0.0)):
    """Make a 1 m x 0.6 m table top at 0.75 m, 1 cm spacing, 2 mm noise (6000 points)."""
    rng = np.random.default_rng(0)
    xs, ys = np.meshgrid(np.arange(-0.5, 0.5, 0.01), np.arange(-0.3, 0.3, 0.01))
    points = np.column_stack([xs.ravel(), ys.ravel(), 0.75 + rng.normal(0, 0.002, xs.size)])
    return points + np.asarray(offset)


class NodeProcess:
    """A node started as a user would: its entry point, a parameter file, its own process."""

    def __init__(self, module: str, params_files: list[Path], log: Path, env=None):
        arguments = [sys.executable, '-m', module, '--ros-args']
        for path in params_files:
            arguments += ['--params-file', str(path)]
        self.log = log
        self._stream = open(log, 'w')
        self.process = subprocess.Popen(arguments, stdout=self._stream, stderr=subprocess.STDOUT,
                                        env=dict(os.environ, PYTHONUNBUFFERED='1',
                                                 **(env or {})),
                                        preexec_fn=die_with_parent)

    def output(self) -> str:
        return self.log.read_text()

    def stop(self) -> int:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._stream.close()
        return self.process.returncode


#: The test client: its action clients (``client.action_client(...)``) send every request
#: while its spinning thread is held (rclpy 7.1 drops an answer taken before the request
#: is filed; see bpo_ros.testing.ros_client).
Client = SpinningClient


@pytest.fixture
def client_factory():
    clients = []

    def make(name):
        clients.append(Client(name))
        return clients[-1]
    yield make
    for client in clients:
        client.close()
