"""Fixtures of the core tests."""

import pytest


@pytest.fixture(scope='session')
def coarse_reach(reference_robot, coarse_map):
    """Return the reference robot with the coarse map: what the planning stages receive."""
    from bpo_ros.core.arm_reach import ArmReach
    return ArmReach(reference_robot, coarse_map)
