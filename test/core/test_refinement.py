"""Fine-tuning keeps the map's rows it asked for: the same result as asking anew each time."""

from bpo_ros.core import refinement
from bpo_ros.core.environment import Occupancy
from bpo_ros.core.placement_query import RobustOptions
from bpo_ros.core.placements import FloorFootprint, PlacementOptions, search_problem
from bpo_ros.core.refinement import refine, RefinementOptions
from bpo_ros.core.surface import fit_slds
import numpy as np
import pytest

FIELDS = ('poses', 'lifts_m', 'reachable', 'manipulability', 'config_index',
          'first_joint_rad', 'robust_reachable')


@pytest.fixture(scope='module')
def table_problem(reference_robot, coarse_reach, small_table):
    """Search the small table (robust, environment check); pick two placements to tune."""
    points = np.array(small_table)
    discs = fit_slds(points)
    fixture = FloorFootprint(points, 0.02, 0.05)
    occupancy = Occupancy(points, 0.02)
    options = PlacementOptions(step_x_m=0.1, step_y_m=0.1, region=((-1.4, -1.2), (1.4, 1.2)))
    problem, favoured, _ = search_problem(coarse_reach, discs, points, options,
                                          (), 0.2, occupancy, fixture, RobustOptions())
    # Two placements on opposite sides that each reach a fair share: room to move.
    reached = problem.reachable.sum(axis=1)
    left = np.flatnonzero(favoured.poses[:, 0] < 0)
    right = np.flatnonzero(favoured.poses[:, 0] > 0)
    chosen = [left[np.argmax(reached[left])], right[np.argmax(reached[right])]]
    return discs, fixture, occupancy, problem, favoured.poses[chosen]


def counted(arm_reach, monkeypatch):
    """Count the map's queries and the placements they ask."""
    asked = {'queries': 0, 'poses': 0}
    query = arm_reach.query

    def counting(poses, *args, **kwargs):
        asked['queries'] += 1
        asked['poses'] += len(poses)
        return query(poses, *args, **kwargs)
    monkeypatch.setattr(arm_reach, 'query', counting)
    return asked


@pytest.mark.parametrize('robust', [None, RobustOptions()])
def test_kept_rows_give_the_result_of_asking_anew(reference_robot, coarse_map, table_problem,
                                                  monkeypatch, robust, coarse_reach):
    discs, fixture, occupancy, problem, poses = table_problem
    lifts = np.full(len(poses), 0.2)
    options = RefinementOptions(max_rounds=4)

    def tuned():
        return refine(coarse_reach, discs, poses, lifts, fixture, (), problem,
                      options, occupancy=occupancy, robust=robust)
    with monkeypatch.context() as patch:
        patch.setattr(refinement, '_KEPT_PAIRS', 0)        # nothing kept: every row asked
        anew_asked = counted(coarse_reach, patch)
        anew = tuned()
    kept_asked = counted(coarse_reach, monkeypatch)
    kept = tuned()
    assert anew.moves >= 2 and kept.moves == anew.moves
    for name in FIELDS:
        if robust is None and name == 'robust_reachable':
            continue
        assert np.array_equal(getattr(kept, name), getattr(anew, name)), name
    # The rows kept are really used: fewer placements asked.
    assert kept_asked['poses'] < 0.9 * anew_asked['poses'], (kept_asked, anew_asked)
