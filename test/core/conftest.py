"""Fixtures and helpers of the core tests."""

from bpo_ros.core.errors import PlanningCancelled
import numpy as np
import pytest


@pytest.fixture(scope='session')
def coarse_reach(reference_robot, coarse_map):
    """Return the reference robot with the coarse map: what the planning stages receive."""
    from bpo_ros.core.arm_reach import ArmReach
    return ArmReach(reference_robot, coarse_map)


def cancel_looks(function, *arguments):
    """
    Return where ``function(*arguments, cancelled)`` looks at its cancel flag, in order.

    It is run once with a cancel at each look in turn (the message names the step), then
    once to its end, which must make exactly as many looks.
    """
    places = []
    while True:
        calls = []

        def cancelled():
            calls.append(None)
            return len(calls) > len(places)
        try:
            function(*arguments, cancelled)
        except PlanningCancelled as error:
            places.append(str(error))
            continue
        assert len(calls) == len(places)          # every look was made, none raised
        return places


def by_rows(points):
    """Return the rows of ``points`` sorted lexicographically (to compare point sets)."""
    return points[np.lexsort(points.T[::-1])]


def edited_robot_files(folder, yaml_edits=(), urdf_edits=()):
    """
    Write the reference robot.yaml and URDF into ``folder``, edited; return the robot.yaml.

    Each edit is (old, new) text; each old text must be found exactly once.
    """
    from bpo_ros.core.robot import REFERENCE_ROBOT
    for name, source, edits in (('robot.yaml', REFERENCE_ROBOT, yaml_edits),
                                ('robot.urdf', REFERENCE_ROBOT.parent / 'robot.urdf',
                                 urdf_edits)):
        text = source.read_text()
        for old, new in edits:
            assert text.count(old) == 1, old
            text = text.replace(old, new)
        (folder / name).write_text(text)
    return folder / 'robot.yaml'
