"""Test-session setup: keep ROS traffic on loopback, in a DDS domain of this session's own."""

import fcntl
import os
from pathlib import Path
import tempfile

import pytest

_DOMAIN_LOCKS = Path(tempfile.gettempdir()) / 'bpo_ros_test_domains'
_lock = None


def _claim_domain() -> int:
    """
    Take the first free ROS domain in 50..101.

    scripts/env.bash gives shells domains 1..49; ids above 101 overlap Linux's ephemeral
    ports. A lock file per domain keeps two test sessions on one machine apart.
    """
    global _lock
    _DOMAIN_LOCKS.mkdir(exist_ok=True)
    for domain in range(50, 102):
        stream = open(_DOMAIN_LOCKS / f'{domain}.lock', 'w')
        try:
            fcntl.flock(stream, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            stream.close()
            continue
        _lock = stream   # held (and the domain ours) until this process exits
        return domain
    raise RuntimeError(f'no free ROS domain: every lock in {_DOMAIN_LOCKS} is held')


def pytest_configure(config):
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(_claim_domain())


@pytest.fixture(scope='session')
def reference_robot():
    from bpo_ros.core.robot import load_robot
    return load_robot()


@pytest.fixture(scope='session')
def coarse_map(reference_robot):
    """Build a small, quick map of the reference robot (seconds; tests only)."""
    from bpo_ros.core.reachability import MapOptions, ReachabilityMap
    return ReachabilityMap.build(reference_robot, MapOptions(samples_per_joint=18,
                                                             resolution_m=0.05))


DATA = Path(__file__).resolve().parent / 'data'
