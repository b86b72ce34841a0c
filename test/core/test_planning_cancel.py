"""A cancel is answered inside the long planning stages, not when they end."""

from bpo_ros.core import placements
from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.core.optimization import NsgaOptions
from bpo_ros.core.pipeline import plan, PlannerOptions
from bpo_ros.core.placements import candidate_placements, PlacementOptions, query_in_blocks
from bpo_ros.core.surface import fit_slds
import numpy as np
import pytest

QUICK = PlannerOptions(optimization=NsgaOptions(population_size=8, generations=3),
                       placements=PlacementOptions(step_x_m=0.1, step_y_m=0.1,
                                                   region=((-1.4, -1.2), (1.4, 1.2))),
                       min_placements=1, max_placements=2)


def test_the_blocks_answer_as_the_one_query(reference_robot, coarse_reach, small_table,
                                            monkeypatch):
    discs = fit_slds(np.asarray(small_table))
    poses = candidate_placements(((-1.4, -1.2), (1.4, 1.2)), PlacementOptions(
        step_x_m=0.2, step_y_m=0.2))
    lifts = np.linspace(0.0, 0.4, len(poses))
    whole = coarse_reach.query(poses, discs.centres, discs.normals,
                               lift_heights_m=lifts)
    assert whole.reachable.any()
    monkeypatch.setattr(placements, 'QUERY_BLOCK', 7)     # many blocks, a partial last one
    blocks = query_in_blocks(coarse_reach, poses, discs, lifts, None,
                             cancelled=lambda: False)
    for name in ('reachable', 'manipulability', 'config_index', 'first_joint_rad',
                 'approach_angle_deg'):
        assert np.array_equal(getattr(blocks, name), getattr(whole, name), equal_nan=True)


@pytest.mark.parametrize('stage', ['surface_discs', 'favoured_placements', 'fine_tuning',
                                   'sweep_timing'])
def test_a_cancel_during_a_long_stage_stops_it_there(reference_robot, coarse_reach,
                                                     small_table, stage):
    announced = []

    def cancelled():
        return stage in announced

    with pytest.raises(PlanningCancelled) as raised:
        plan(np.asarray(small_table), coarse_reach, QUICK, seed=1,
             progress=lambda name, info: announced.append(name), cancelled=cancelled)
    # "before stage <next>" would mean the stage ran to its end despite the cancel.
    assert 'during' in str(raised.value), str(raised.value)
    assert announced[-1] == stage
