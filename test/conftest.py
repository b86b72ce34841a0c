"""Test-session setup: keep ROS traffic on loopback, in a DDS domain of this session's own."""

from pathlib import Path

from bpo_ros.cli.ros_domain import claim_domain, remove_dead_shared_memory
import pytest


def pytest_configure(config):
    # Loopback only, and a domain of this session's own (50..101; shells take 1..49).
    claim_domain(50, 101)


@pytest.fixture(autouse=True, scope='module')
def no_dead_shared_memory():
    """Remove what nodes killed by the modules before left of Fast DDS's shared memory."""
    remove_dead_shared_memory()


@pytest.fixture(scope='session')
def reference_robot():
    from bpo_ros.core.robot import load_robot
    return load_robot()


@pytest.fixture(scope='session')
def coarse_map(reference_robot):
    """Build a small, quick map of the reference robot (seconds; tests only)."""
    from bpo_ros.core.reachability import ReachabilityMap
    from bpo_ros.core.reachability_format import MapOptions
    return ReachabilityMap.build(reference_robot, MapOptions(samples_per_joint=18,
                                                             resolution_m=0.05))


@pytest.fixture(scope='session')
def small_table():
    """Return a 1 x 0.6 m table top at 0.75 m, 1 cm grid, 2 mm noise (read-only)."""
    import numpy as np
    rng = np.random.default_rng(0)
    xs, ys = np.meshgrid(np.arange(-0.5, 0.5, 0.01), np.arange(-0.3, 0.3, 0.01))
    points = np.column_stack([xs.ravel(), ys.ravel(), 0.75 + rng.normal(0, 0.002, xs.size)])
    points.flags.writeable = False      # shared by the session's tests
    return points


DATA = Path(__file__).resolve().parent / 'data'
