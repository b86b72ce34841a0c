"""
The execution's sweep from a pose a few centimetres off the plan's: as fast as planned.

The bundled washbasin plan and map, and reached poses off the planned ones by draws of the
simulated localisation error (sigma 2 cm / 2 deg) for which the execution used to take a
sweep 1.2-1.6 times slower than the planner's (ci30: 74.1 s against 40.5 s planned).
"""

from pathlib import Path

from bpo_ros.core.arm_reach import ArmReach
from bpo_ros.core.execution_config import execution_options, EXECUTION_PARAMETERS
from bpo_ros.core.pipeline import plan
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.reachability_format import default_map_path
from bpo_ros.core.scenes import scene_options, SCENES
from bpo_ros.core.trajectory import plan_sweep
import numpy as np
import pytest

CONFIG = Path(__file__).resolve().parents[2] / 'config'
#: (placement, reached - planned: dx [m], dy [m], dyaw [rad]) of the washbasin plan (seed
#: 0) where the sweep chosen by the most waypoints, from the map's seeds only, took
#: 118.5, 154.7, 135.2, 50.1, 50.4, 50.7 and 50.6 s against 97.6 s (placement 2) and
#: 40.5 s (placement 3) planned (the offsets rounded to the millimetre: five of them
#: still fail on that code).
SLOW_BEFORE = [
    (2, (0.032, 0.026, 0.022)), (2, (0.007, 0.008, -0.010)), (2, (0.005, 0.015, -0.058)),
    (3, (-0.045, 0.008, -0.020)), (3, (0.014, -0.015, 0.050)), (3, (0.007, -0.013, 0.030)),
    (3, (-0.017, -0.004, 0.002)),
]


@pytest.fixture(scope='module')
def washbasin(reference_robot):
    arm_reach = ArmReach(reference_robot,
                         ReachabilityMap.load(default_map_path(reference_robot),
                                              reference_robot))
    scene = SCENES['washbasin']()
    # The search lift the offsets were found at (before search_lift chose 0.5 m): the plan
    # they were drawn around.
    options = scene_options(scene, search_lift_m=0.4)
    result = plan(scene.points, arm_reach, options, seed=0)
    assert [round(p.cleaning_time_s, 1) for p in result.plan.placements][2:] == [97.6, 40.5]
    execution = execution_options(EXECUTION_PARAMETERS.load_file(CONFIG / 'execution.yaml'),
                                  reference_robot)
    return arm_reach, result, options, execution


def sweep_from(washbasin, index, pose, seed_poses=()):
    arm_reach, result, options, execution = washbasin
    placement = result.plan.placements[index]
    discs = result.discs
    return plan_sweep(arm_reach, discs.centres, discs.normals, float(discs.radii.max()),
                      pose, placement.lift_m, placement.disc_indices, options.coverage_path,
                      execution.trajectory, np.asarray(execution.stow_arm_positions, float),
                      seed_poses=seed_poses)


def cleaning_s(sweep):
    return sweep.trajectory.cleaning_end_s - sweep.trajectory.cleaning_start_s


def discs_reached(sweep):
    return set(sweep.path.discs[sweep.solution.reachable].tolist())


@pytest.mark.parametrize('index, error', SLOW_BEFORE)
def test_a_sweep_a_few_centimetres_off_is_as_fast_as_planned(washbasin, index, error):
    planned_pose = np.asarray(washbasin[1].plan.placements[index].pose, float)
    planned = sweep_from(washbasin, index, planned_pose)
    reached = sweep_from(washbasin, index, planned_pose + error, seed_poses=(planned_pose,))
    assert cleaning_s(reached) <= 1.1 * cleaning_s(planned) + 1.0, \
        f'{cleaning_s(reached):.1f} s against {cleaning_s(planned):.1f} s planned'
    # Not bought with coverage: the discs of the sweep from the map's seeds there.
    alone = sweep_from(washbasin, index, planned_pose + error)
    assert len(discs_reached(reached)) >= len(discs_reached(alone))
