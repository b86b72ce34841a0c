"""The query's and the robust check's fast paths answer as plain references do."""

import json
import math
import subprocess
import sys

from bpo_ros.core import arm_reach, placement_query
from bpo_ros.core.environment import Occupancy
from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.core.kinematics import forward_kinematics
from bpo_ros.core.placement_query import robust_reachable, RobustOptions
from bpo_ros.core.placements import candidate_placements, PlacementOptions
from bpo_ros.core.reachability import ArmReach, ReachabilityMap, world_T_base
from bpo_ros.core.surface import fit_slds
import numpy as np
import pytest

ANSWERS = ('reachable', 'manipulability', 'config_index', 'first_joint_rad')


@pytest.fixture(scope='module')
def case(reference_robot, coarse_map, small_table):
    """Poses around the table, its discs, and a slab over one end the arm must avoid."""
    discs = fit_slds(np.array(small_table))
    poses = candidate_placements(((-1.2, -1.0), (1.2, 1.0)),
                                 PlacementOptions(step_x_m=0.3, step_y_m=0.25))
    xs, ys, zs = np.meshgrid(np.arange(0.2, 0.5, 0.02), np.arange(-0.3, 0.3, 0.02),
                             np.arange(0.85, 0.95, 0.02), indexing='ij')
    slab = Occupancy(np.column_stack([xs.ravel(), ys.ravel(), zs.ravel()]), 0.02)
    lifts = np.linspace(0.0, 0.4, len(poses))
    return discs, poses, lifts, slab


def by_pair(reach, poses, lifts, discs, occupancy):
    """One query per (pose, disc) pair: no batching, no table, no merged checks."""
    answer = {name: np.zeros((len(poses), len(discs))) for name in ANSWERS}
    for i, (pose, lift) in enumerate(zip(poses, lifts)):
        for j in range(len(discs)):
            one = reach.query(pose[None], discs.centres[j:j + 1],
                              discs.normals[j:j + 1], lift, occupancy=occupancy)
            for name in ANSWERS:
                answer[name][i, j] = getattr(one, name)[0, 0]
    return answer


@pytest.mark.parametrize('environment', [False, True])
def test_a_batched_query_answers_each_pair_as_alone(reference_robot, coarse_reach, case,
                                                    environment):
    discs, poses, lifts, slab = case
    occupancy = slab if environment else None
    rows = np.arange(0, len(poses), 9)[:12]
    batch = coarse_reach.query(poses[rows], discs.centres, discs.normals,
                               lifts[rows], occupancy=occupancy)
    alone = by_pair(coarse_reach, poses[rows], lifts[rows], discs, occupancy)
    assert batch.reachable.sum() > 50
    for name in ANSWERS:
        assert np.array_equal(getattr(batch, name), alone[name]), name


@pytest.mark.parametrize('cached', [10 ** 6, 1])
def test_the_skeleton_cache_changes_no_answer(reference_robot, coarse_map, case, monkeypatch,
                                              cached):
    # A fresh ArmReach (nothing cached), the same one asked again (all cached), and one
    # whose cache starts over at every query (at most one skeleton kept).
    discs, poses, lifts, slab = case
    monkeypatch.setattr(arm_reach, 'MAX_CACHED_SKELETONS', cached)
    reach = ArmReach(reference_robot, coarse_map)
    expected = ArmReach(reference_robot, coarse_map).query(
        poses, discs.centres, discs.normals, lifts, occupancy=slab)
    for _ in range(2):
        answer = reach.query(poses, discs.centres, discs.normals, lifts, occupancy=slab)
        for name in ANSWERS:
            assert np.array_equal(getattr(answer, name), getattr(expected, name)), name
    # Half the poses first: the second query finds some skeletons cached, some not.
    half = ArmReach(reference_robot, coarse_map)
    half.query(poses[::2], discs.centres, discs.normals, lifts[::2], occupancy=slab)
    answer = half.query(poses, discs.centres, discs.normals, lifts, occupancy=slab)
    for name in ANSWERS:
        assert np.array_equal(getattr(answer, name), getattr(expected, name)), name


def test_a_full_skeleton_cache_starts_over_without_stale_rows(reference_robot, coarse_map, case,
                                                              monkeypatch):
    # The cache holds exactly the first pose set's skeletons; the second set's start it
    # over; the first set asked again must not read rows the second set's now fill.
    discs, poses, lifts, slab = case
    first, second = slice(0, len(poses) // 2), slice(len(poses) // 2, None)
    reach = ArmReach(reference_robot, coarse_map)
    expected = reach.query(poses[first], discs.centres, discs.normals, lifts[first],
                           occupancy=slab)
    monkeypatch.setattr(arm_reach, 'MAX_CACHED_SKELETONS', reach._skeleton_count)
    reach = ArmReach(reference_robot, coarse_map)
    reach.query(poses[first], discs.centres, discs.normals, lifts[first], occupancy=slab)
    reach.query(poses[second], discs.centres, discs.normals, lifts[second], occupancy=slab)
    again = reach.query(poses[first], discs.centres, discs.normals, lifts[first],
                        occupancy=slab)
    for name in ANSWERS:
        assert np.array_equal(getattr(again, name), getattr(expected, name)), name


def test_world_skeletons_are_the_chains_at_the_pose(reference_robot, coarse_map, coarse_reach,
                                                    case, monkeypatch):
    # Against forward kinematics of each pair's own joint values, placed by the mount.
    discs, poses, lifts, _ = case
    answer = coarse_reach.query(poses, discs.centres, discs.normals, lifts)
    base, disc = np.nonzero(answer.reachable)
    config, q1 = answer.config_index[base, disc], answer.first_joint_rad[base, disc]
    world_T_mount = world_T_base(poses[base]) @ reference_robot.base_T_mount(lifts[base])
    chain = coarse_reach.chain
    local = forward_kinematics(chain, coarse_map.joint_configurations(config, q1)).skeleton
    expected = np.einsum('pij,pkj->pki', world_T_mount[:, :3, :3], local) + \
        world_T_mount[:, None, :3, 3]
    for cached in (10 ** 6, 1):
        monkeypatch.setattr(arm_reach, 'MAX_CACHED_SKELETONS', cached)
        got = coarse_reach.world_skeletons(config, q1, world_T_mount)
        assert np.allclose(got, expected, atol=2e-6)


def test_environment_collides_is_what_the_query_refuses(reference_robot, coarse_reach, case):
    # The pairs whose configuration the query without the fixture answers: the slab
    # query changes exactly those whose skeleton collides (it moves on to a later
    # candidate, or to none); the placed skeletons' own check says the same.
    discs, poses, lifts, slab = case
    bare = coarse_reach.query(poses, discs.centres, discs.normals, lifts)
    base, disc = np.nonzero(bare.reachable)
    config, q1 = bare.config_index[base, disc], bare.first_joint_rad[base, disc]
    mounts = world_T_base(poses) @ reference_robot.base_T_mount(lifts)
    got = coarse_reach.environment_collides(config, q1, mounts, base, slab)
    assert got.shape == (len(config),) and got.dtype == bool
    assert 20 < got.sum() < len(got) - 20
    skeletons = coarse_reach.world_skeletons(config, q1, mounts, base)
    assert np.array_equal(got, slab.collides(skeletons, coarse_reach.chain.segment_radii))
    with_slab = coarse_reach.query(poses, discs.centres, discs.normals, lifts, occupancy=slab)
    assert np.array_equal(with_slab.config_index[base, disc] != config, got)
    nothing = Occupancy(np.zeros((0, 3)), 0.02)
    assert not coarse_reach.environment_collides(config, q1, mounts, base, nothing).any()
    assert coarse_reach.environment_collides(config[:0], q1[:0], mounts, base[:0],
                                             slab).shape == (0,)


def test_asked_pairs_are_answered_as_in_the_whole_query(reference_robot, coarse_reach, case):
    discs, poses, lifts, slab = case
    whole = coarse_reach.query(poses, discs.centres, discs.normals, lifts,
                               occupancy=slab)
    asked = np.random.default_rng(3).random(whole.reachable.shape) < 0.5
    part = coarse_reach.query(poses, discs.centres, discs.normals, lifts,
                              occupancy=slab, asked=asked)
    assert np.array_equal(part.reachable, whole.reachable & asked)
    for name in ANSWERS[1:]:
        assert np.array_equal(getattr(part, name)[asked], getattr(whole, name)[asked]), name
    with pytest.raises(arm_reach.InputError, match='asked has shape'):
        coarse_reach.query(poses, discs.centres, discs.normals, lifts,
                           asked=asked[1:])


@pytest.mark.parametrize('base_top', ['real', 'everywhere', 'nowhere'])
@pytest.mark.parametrize('environment', [False, True])
def test_reaches_is_the_querys_reachable(reference_robot, coarse_map, case, monkeypatch,
                                         base_top, environment):
    # Against the query (itself checked pair by pair above): a fresh ArmReach (no
    # skeleton cached: the fixture's pairs go to the query), then cached, asked subsets,
    # on three threads in slices of a few pairs; every candidate or none for coal's check
    # against the base (the query's own bound moved alike).
    discs, poses, lifts, slab = case
    occupancy = slab if environment else None
    if base_top != 'real':
        top = np.inf if base_top == 'everywhere' else -np.inf
        monkeypatch.setattr(ArmReach, '_base_tops', lambda self, lifts: np.full(len(lifts), top))
    expected = ArmReach(reference_robot, coarse_map).query(
        poses, discs.centres, discs.normals, lifts, occupancy=occupancy).reachable
    assert 100 < expected.sum() < expected.size - 100
    reach = ArmReach(reference_robot, coarse_map)
    for _ in range(2):
        got = reach.reaches(poses, discs.centres, discs.normals, lifts, occupancy=occupancy)
        assert got.dtype == bool and np.array_equal(got, expected)
    asked = np.random.default_rng(5).random(expected.shape) < 0.4
    assert np.array_equal(reach.reaches(poses, discs.centres, discs.normals, lifts,
                                        occupancy=occupancy, asked=asked), expected & asked)
    monkeypatch.setattr(arm_reach, 'PAIRS_PER_THREAD', 7)
    on_three = ArmReach(reference_robot, coarse_map, threads=3)
    assert np.array_equal(on_three.reaches(poses, discs.centres, discs.normals, lifts,
                                           occupancy=occupancy), expected)


def test_reaches_keeps_joint_1_and_the_robots_base_as_the_query_does(
        reference_robot, coarse_map):
    # Discs low around the mount (the arm reaches down past the base: coal refuses some
    # candidates), joint 1 narrowed to 1 rad (some azimuths leave no candidate) or held
    # off zero, with a wall the arm must keep out of: reaches must agree with the query.
    rng = np.random.default_rng(21)
    centres = rng.uniform([-0.3, -0.9, 0.2], [1.1, 0.9, 1.2], (300, 3))
    normals = [0.0, 0.0, 1.0] + rng.normal(scale=0.6, size=(300, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    wall = Occupancy(rng.uniform([0.3, -0.3, 0.5], [0.5, 0.3, 1.5], (400, 3)))
    bases = np.array([[0.0, 0.0, 0.0], [0.1, 0.2, 2.0], [-0.2, 0.1, -1.0]])
    lifts = np.array([0.0, 0.2, 0.4])
    metadata = dict(coarse_map.metadata)
    limits = [list(limit) for limit in metadata['joint_limits']]
    limits[0][:2] = [-0.5, 0.5]
    narrowed = ReachabilityMap(dict(coarse_map.arrays),
                               dict(metadata, joint_limits=limits))
    # Joint 1 held at 0.4 rad: skeletons are turned by joint 1 minus it.
    held = dict(metadata, held_joints=dict(metadata['held_joints'],
                                           **{metadata['arm_joints'][0]: 0.4}))
    held = ReachabilityMap(dict(coarse_map.arrays), held)
    for store in (coarse_map, narrowed, held):
        expected = ArmReach(reference_robot, store).query(bases, centres, normals, lifts,
                                                          occupancy=wall).reachable
        reach = ArmReach(reference_robot, store)
        for _ in range(2):      # nothing cached, then cached
            assert np.array_equal(reach.reaches(bases, centres, normals, lifts,
                                                occupancy=wall), expected)
        no_base = ArmReach(reference_robot, store)
        no_base._base_tops = lambda lifts: np.full(len(lifts), -np.inf)
        assert (no_base.query(bases, centres, normals, lifts, occupancy=wall).reachable &
                ~expected).sum() >= 3
    full = ArmReach(reference_robot, coarse_map).reaches(bases, centres, normals, lifts)
    part = ArmReach(reference_robot, narrowed).reaches(bases, centres, normals, lifts)
    assert part.sum() > 10 and part.sum() < 0.7 * full.sum() and not (part & ~full).any()


def base_top_in_mount_frame(robot, lift_m: float) -> float:
    """Return the base box's highest corner in the arm mount's frame, by pinocchio's FK."""
    import pinocchio as pin
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, robot.configuration(np.zeros(6), lift_m))
    box = robot.collision_model.geometryObjects[robot.collision_model.getGeometryId(
        'base_link_0')]
    local = data.oMf[model.getFrameId(robot.arm_mount_link)].inverse() * \
        data.oMi[box.parentJoint] * box.placement
    corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * \
        box.geometry.halfSide
    return float((corners @ local.rotation.T + local.translation)[:, 2].max())


@pytest.mark.parametrize('carried_m', [None, -0.2, 0.05])
def test_the_base_check_starts_at_the_bases_top_in_the_mount_frame(reference_robot,
                                                                   coarse_map, carried_m):
    # Below the base's top (its box, the lift at each height: the mount rises, the base
    # sinks in its frame) or a part the lift carries, whichever is higher, plus the
    # margin and 2 mm: the configurations coal checks against the base.
    store = coarse_map
    if carried_m is not None:
        store = ReachabilityMap(dict(coarse_map.arrays),
                                dict(coarse_map.metadata, carried_top_m=carried_m))
    reach = ArmReach(reference_robot, store)
    lifts = np.array([0.0, 0.25, 0.5])
    expected = [max(base_top_in_mount_frame(reference_robot, lift),
                    -np.inf if carried_m is None else carried_m) +
                store.collision_margin_m + 0.002 for lift in lifts]
    got = reach._base_tops(lifts)
    assert got.dtype == float and got.shape == (3,)
    assert got == pytest.approx(expected, abs=1e-9)
    if carried_m is None:       # the base sinks by the lift's rise in the mount frame
        assert got[0] - got[2] == pytest.approx(0.5, abs=1e-9)


def test_reaches_keeps_the_callers_cone_and_normals_as_the_query_does(reference_robot,
                                                                      coarse_map, case):
    # A cone narrower than the map's, its undecided pairs (nothing cached) asked of the
    # query at that cone too; normals of any length; a zero normal named by its row.
    discs, poses, lifts, slab = case
    expected = ArmReach(reference_robot, coarse_map).query(
        poses, discs.centres, discs.normals, lifts, occupancy=slab,
        approach_cone_deg=8.0).reachable
    wide = ArmReach(reference_robot, coarse_map).query(
        poses, discs.centres, discs.normals, lifts, occupancy=slab).reachable
    assert 50 < expected.sum() < wide.sum() - 50 and not (expected & ~wide).any()
    reach = ArmReach(reference_robot, coarse_map)
    assert np.array_equal(reach.reaches(poses, discs.centres, 3.0 * discs.normals, lifts,
                                        occupancy=slab, approach_cone_deg=8.0), expected)
    assert np.array_equal(reach.reaches(poses, discs.centres, 0.5 * discs.normals, lifts,
                                        occupancy=slab, approach_cone_deg=8.0), expected)
    assert np.array_equal(ArmReach(reference_robot, coarse_map).reaches(
        poses, discs.centres, discs.normals, lifts, approach_cone_deg=0.5),
        ArmReach(reference_robot, coarse_map).query(
            poses, discs.centres, discs.normals, lifts, approach_cone_deg=0.5).reachable)
    normals = discs.normals.copy()
    normals[2] = 0.0
    for ask in (reach.reaches, reach.query):
        with pytest.raises(arm_reach.InputError, match='disc_normals row 2 has zero length'):
            ask(poses, discs.centres, normals, lifts)


def record_querys_asked(monkeypatch, reach, asked_of_query: list) -> None:
    """Append the pairs each call of ``reach.query`` asks to ``asked_of_query``."""
    monkeypatch.setattr(reach, 'query', lambda *a, query=reach.query, **k: (
        asked_of_query.append(a[6]), query(*a, **k))[1])


def test_reaches_leaves_to_the_query_only_what_it_cannot_decide(
        reference_robot, coarse_map, case, monkeypatch):
    # The query answers the pairs a candidate of which needs coal's base check or an
    # uncached skeleton, and only those: once cached and with no base check, none.
    discs, poses, lifts, slab = case
    reach = ArmReach(reference_robot, coarse_map)
    asked_of_query = []
    record_querys_asked(monkeypatch, reach, asked_of_query)
    first = reach.reaches(poses, discs.centres, discs.normals, lifts, occupancy=slab)
    assert len(asked_of_query) == 1
    # Nothing cached yet: every pair with a candidate inside the cone goes to the query.
    assert asked_of_query[0].sum() >= first.sum()
    asked_of_query.clear()
    monkeypatch.setattr(ArmReach, '_base_tops', lambda self, lifts: np.full(len(lifts), -np.inf))
    expected = ArmReach(reference_robot, coarse_map).query(
        poses, discs.centres, discs.normals, lifts, occupancy=slab).reachable
    assert np.array_equal(reach.reaches(poses, discs.centres, discs.normals, lifts,
                                        occupancy=slab), expected)
    assert asked_of_query == []
    # Without the fixture no skeleton is needed: with every candidate for coal's check,
    # the pairs within reach of one go to the query, and they are the query's asked.
    monkeypatch.setattr(ArmReach, '_base_tops', lambda self, lifts: np.full(len(lifts), np.inf))
    fresh = ArmReach(reference_robot, coarse_map)
    record_querys_asked(monkeypatch, fresh, asked_of_query)
    answer = fresh.reaches(poses, discs.centres, discs.normals, lifts)
    bare = ArmReach(reference_robot, coarse_map).query(poses, discs.centres, discs.normals,
                                                       lifts)
    assert np.array_equal(answer, bare.reachable) and len(asked_of_query) == 1


def robust_by_hand(reach, poses, lifts, discs, nominal, options, occupancy):
    """AND the nominal answer with each perturbed pose's whole query (poses moved by hand)."""
    answer = nominal.copy()
    for k in range(options.perturbed_poses):
        angle = 2.0 * math.pi * k / options.perturbed_poses
        dx = options.position_error_m * math.cos(angle)
        dy = options.position_error_m * math.sin(angle)
        turn = math.radians(options.yaw_error_deg) * (1.0 if k % 2 == 0 else -1.0)
        moved = np.column_stack([
            poses[:, 0] + np.cos(poses[:, 2]) * dx - np.sin(poses[:, 2]) * dy,
            poses[:, 1] + np.sin(poses[:, 2]) * dx + np.cos(poses[:, 2]) * dy,
            poses[:, 2] + turn])
        answer &= reach.query(moved, discs.centres, discs.normals, lifts,
                              occupancy=occupancy).reachable
    return answer


@pytest.mark.parametrize('block, one_by_one_above', [(3, 0), (3, 10 ** 9), (128, 0),
                                                     (128, 10 ** 9)])
def test_the_robust_check_is_the_whole_queries_of_the_perturbed_poses(
        reference_robot, coarse_reach, case, monkeypatch, block, one_by_one_above):
    discs, poses, lifts, slab = case
    options = RobustOptions(position_error_m=0.05, yaw_error_deg=5.0, perturbed_poses=4)
    nominal = coarse_reach.query(poses, discs.centres, discs.normals, lifts,
                                 occupancy=slab).reachable
    expected = robust_by_hand(coarse_reach, poses, lifts, discs, nominal,
                              options, slab)
    assert 0 < expected.sum() < nominal.sum()      # the error loses some pairs, not all
    monkeypatch.setattr(placement_query, '_ROBUST_BLOCK', block)
    monkeypatch.setattr(placement_query, '_ONE_BY_ONE_ABOVE', one_by_one_above)
    got = robust_reachable(coarse_reach, discs, poses, lifts, nominal, options,
                           slab)
    assert np.array_equal(got, expected)
    # Blocks shared out to three threads, each asking its queries on one.
    on_threads = ArmReach(reference_robot, coarse_reach.reachability_map, threads=3)
    asked_on = []
    monkeypatch.setattr(on_threads, 'reaches', lambda *a, reaches=on_threads.reaches, **k: (
        asked_on.append(k['threads']), reaches(*a, **k))[1])
    assert np.array_equal(robust_reachable(on_threads, discs, poses, lifts, nominal, options,
                                           slab), expected)
    assert set(asked_on) == {1} and len(asked_on) >= 2


def test_the_robust_check_asks_only_the_pairs_still_standing(reference_robot, coarse_reach,
                                                             case, monkeypatch):
    # One perturbed pose at a time (every block above the bound): each query asks only
    # the pairs the ones before kept, so fewer in all than the four poses at once, which
    # (every block below the bound) make one query a block of all its standing pairs.
    discs, poses, lifts, slab = case
    options = RobustOptions(position_error_m=0.05, yaw_error_deg=5.0, perturbed_poses=4)
    nominal = coarse_reach.query(poses, discs.centres, discs.normals, lifts,
                                 occupancy=slab).reachable
    expected = robust_by_hand(coarse_reach, poses, lifts, discs, nominal, options, slab)
    monkeypatch.setattr(placement_query, '_ROBUST_BLOCK', 5)
    blocks = -(-int(nominal.any(axis=1).sum()) // 5)
    asked_in = {}
    for one_by_one_above in (0, 10 ** 9):
        monkeypatch.setattr(placement_query, '_ONE_BY_ONE_ABOVE', one_by_one_above)
        calls = asked_in[one_by_one_above] = []

        def reaches(*arguments, **keywords):
            calls.append((len(arguments[0]), keywords['asked']))
            return ArmReach.reaches(coarse_reach, *arguments, **keywords)
        with monkeypatch.context() as spying:      # the shared coarse_reach, for this call
            spying.setattr(coarse_reach, 'reaches', reaches)
            assert np.array_equal(robust_reachable(coarse_reach, discs, poses, lifts,
                                                   nominal, options, slab), expected)
        assert all(asked is not None for _, asked in calls)
    one, together = asked_in[0], asked_in[10 ** 9]
    assert len(together) == blocks and 3 * blocks < len(one) <= 4 * blocks
    assert sum(count for count, _ in together) == 4 * int(nominal.any(axis=1).sum())
    assert sum(asked.sum() for _, asked in together) == 4 * nominal.sum()
    assert sum(asked.sum() for _, asked in one) < sum(asked.sum() for _, asked in together)


@pytest.mark.parametrize('position_m, yaw_deg', [(0.0, 5.0), (0.05, 0.0)])
def test_a_position_or_a_yaw_error_alone_is_checked(reference_robot, coarse_reach, case,
                                                    position_m, yaw_deg):
    # Only both errors zero leave the nominal answer: one alone still moves the poses.
    discs, poses, lifts, slab = case
    options = RobustOptions(position_error_m=position_m, yaw_error_deg=yaw_deg,
                            perturbed_poses=4)
    nominal = coarse_reach.query(poses, discs.centres, discs.normals, lifts,
                                 occupancy=slab).reachable
    expected = robust_by_hand(coarse_reach, poses, lifts, discs, nominal, options, slab)
    assert expected.sum() < nominal.sum()
    assert np.array_equal(robust_reachable(coarse_reach, discs, poses, lifts, nominal,
                                           options, slab), expected)


def test_each_on_threads_runs_every_item_once_and_raises_the_first_failure():
    import threading
    seen, lock = [], threading.Lock()

    def record(item):
        with lock:
            seen.append((item, threading.current_thread().name))
    # None is an item like any other (no end marker).
    arm_reach.for_each_on_threads([None] + list(range(40)), record, 3)
    assert sorted(item for item, _ in seen if item is not None) == list(range(40))
    assert sum(item is None for item, _ in seen) == 1
    done = []

    def fail_at_5(item):
        if item == 5:
            raise PlanningCancelled('stop')
        done.append(item)
    with pytest.raises(PlanningCancelled, match='stop'):
        arm_reach.for_each_on_threads(range(1000), fail_at_5, 2)
    assert len(done) < 100           # the others stopped taking items
    # Three items that wait for each other can only end on three threads at once; one
    # thread (threads=1) runs them in the caller's thread, in order.
    barrier = threading.Barrier(3, timeout=10.0)
    ran = []

    def meet(item):
        barrier.wait()
        with lock:
            ran.append(threading.current_thread().name)
    arm_reach.for_each_on_threads(range(3), meet, 3)
    assert len(set(ran)) == 3 and threading.current_thread().name in ran
    order = []
    arm_reach.for_each_on_threads(range(5), lambda item: order.append(
        (item, threading.current_thread().name)), 1)
    assert order == [(item, threading.current_thread().name) for item in range(5)]


def sample_coverage(rows, areas, counts):
    """Score one level's sample rows as the product does (greedy, 1-swap), computed alone."""
    from bpo_ros.core.optimization import greedy_covered_area
    return sum(greedy_covered_area(rows, areas, m) for m in counts)


def test_the_search_lift_covers_most_of_the_sample_robustly(reference_robot, coarse_reach,
                                                            case):
    discs, poses, _, slab = case
    options = RobustOptions(position_error_m=0.05, yaw_error_deg=5.0, perturbed_poses=4)
    levels = np.linspace(*reference_robot.lift_limits_m, 6)
    sample = poses[np.linspace(0, len(poses) - 1, min(150, len(poses))).astype(int)]
    scores = []
    for level in levels:
        nominal = coarse_reach.query(sample, discs.centres, discs.normals, level,
                                     occupancy=slab).reachable
        robust = robust_by_hand(coarse_reach, sample, np.full(len(sample), level), discs,
                                nominal, options, slab)
        scores.append(sample_coverage(robust, discs.areas, (2, 3)))
    assert len(set(np.round(scores, 12))) > 1
    chosen = placement_query.search_lift(coarse_reach, discs, poses, slab, options, (2, 3))
    assert chosen in levels
    assert scores[int(np.argmin(np.abs(levels - chosen)))] >= max(scores) - 1e-12


class LevelMap:
    """A map asker whose reach depends on the lift and the pose's x (a candidate's number)."""

    threads = 1

    def __init__(self, robot, reached, blocked=(), moved=(), blocked_moved=()):
        self.robot = robot
        self.reached = reached          # (level index, candidate) -> reached discs
        self.blocked = blocked          # levels the occupancy, when given, leaves nothing
        self.moved = moved              # levels a pose off the grid (perturbed) reaches nothing
        self.blocked_moved = blocked_moved      # levels where both together leave nothing

    def query(self, base_poses, disc_centres, disc_normals, lift_heights_m=None,
              occupancy=None, asked=None, threads=None):
        low, high = self.robot.lift_limits_m
        levels = np.rint((np.asarray(lift_heights_m) - low) / (high - low) * 5).astype(int)
        levels = np.broadcast_to(levels, (len(base_poses),))
        reachable = np.zeros((len(base_poses), len(disc_centres)), dtype=bool)
        for row, (level, pose) in enumerate(zip(levels, base_poses)):
            off_grid = abs(pose[0] - round(pose[0])) > 1e-9 or abs(pose[1]) > 1e-9
            fixture = occupancy is not None
            if (fixture and level in self.blocked) or (off_grid and level in self.moved) or \
                    (fixture and off_grid and level in self.blocked_moved):
                continue
            reachable[row, self.reached(level, int(round(pose[0])))] = True
        if asked is not None:
            reachable &= asked
        return type('Answer', (), {'reachable': reachable})()

    def reaches(self, *arguments, **keywords):
        return self.query(*arguments, **keywords).reachable


def twenty_discs():
    """Twenty stand-in discs of 1e-3 m2 (LevelMap decides which a candidate reaches)."""
    count = 20
    return type('Discs', (), {'centres': np.zeros((count, 3)), 'normals': np.tile(
        [0.0, 0.0, 1.0], (count, 1)), 'areas': np.full(count, 1e-3), 'pitch_m': 0.05})()


def numbered_candidates(count: int) -> np.ndarray:
    """Candidates (count, 3) at x = their number (LevelMap's candidate), y = yaw = 0."""
    return np.column_stack([np.arange(float(count)), np.zeros(count), np.zeros(count)])


def test_the_search_lift_is_the_covering_level_not_the_busiest(reference_robot):
    # Level 2: every candidate reaches the same 10 of 20 discs (the most pairs, half the
    # surface); level 4: candidate i reaches 6 discs from 6 i on (fewer pairs, more
    # surface for 2 or 3 placements). The level reaching most pairs covers less.
    discs = twenty_discs()

    def reached(level, candidate):
        if level == 2:
            return np.arange(10)
        if level == 4:
            return (6 * candidate + np.arange(6)) % len(discs.centres)
        return np.zeros(0, dtype=int)
    candidates = numbered_candidates(30)
    levels = np.linspace(*reference_robot.lift_limits_m, 6)
    chosen = placement_query.search_lift(LevelMap(reference_robot, reached), discs,
                                         candidates, None, None, (2, 3))
    assert chosen == levels[4]


@pytest.mark.parametrize('case_name', ['more pairs', 'lower', 'sampled', 'sampled, robust'])
def test_the_search_lift_ties_and_sample(reference_robot, case_name):
    # 'more pairs': levels 1 and 3 cover the same surface, 3 with more pairs; 'lower':
    # 1 and 3 alike in both; 'sampled': of 300 candidates only those of the fixed-stride
    # sample of 150 count (the others reach everything at level 1, where the sampled
    # reach less than at level 3); 'sampled, robust': as 'sampled', asked robustly.
    discs, levels = twenty_discs(), np.linspace(*reference_robot.lift_limits_m, 6)
    sample = set(np.linspace(0, 299, 150).astype(int).tolist())

    def reached(level, candidate):
        if case_name == 'more pairs':
            return {1: np.arange(8) if candidate % 2 else np.arange(4),
                    3: np.arange(8)}.get(level, np.zeros(0, dtype=int))
        if case_name == 'lower':
            return np.arange(8) if level in (1, 3) else np.zeros(0, dtype=int)
        if candidate not in sample:
            return np.arange(20) if level == 1 else np.zeros(0, dtype=int)
        return {1: np.arange(5), 3: np.arange(6)}.get(level, np.zeros(0, dtype=int))
    count = 30 if case_name in ('more pairs', 'lower') else 300
    candidates = numbered_candidates(count)
    robust = RobustOptions(position_error_m=0.01, yaw_error_deg=0.0, perturbed_poses=2) \
        if case_name.endswith('robust') else None
    chosen = placement_query.search_lift(LevelMap(reference_robot, reached), discs,
                                         candidates, None, robust, (2, 3))
    assert chosen == levels[1 if case_name == 'lower' else 3]


@pytest.mark.parametrize('robust', [False, True])
def test_the_search_lift_asks_with_the_fixture_and_the_error(reference_robot, robust):
    # Level 3 covers most, but the fixture (occupancy given) leaves it nothing (robustly:
    # at its perturbed poses); robustly, level 2 loses everything to the error (its
    # perturbed poses reach nothing).
    discs, levels = twenty_discs(), np.linspace(*reference_robot.lift_limits_m, 6)
    widths = {1: 4, 2: 8, 3: 12}

    def reached(level, candidate):
        return np.arange(widths.get(level, 0))
    candidates = numbered_candidates(30)
    options = RobustOptions(position_error_m=0.01, yaw_error_deg=1.0, perturbed_poses=2) \
        if robust else None
    asker = LevelMap(reference_robot, reached, moved=(2,),
                     **{'blocked_moved' if robust else 'blocked': (3,)})
    assert placement_query.search_lift(asker, discs, candidates, None, options) == levels[3]
    assert placement_query.search_lift(asker, discs, candidates, 'fixture', options) == \
        levels[1 if robust else 2]
    if robust:
        with pytest.raises(PlanningCancelled, match='robust reachability check'):
            placement_query.search_lift(asker, discs, candidates, 'fixture', options,
                                        cancelled=lambda: True)


@pytest.mark.parametrize('gap, level', [(2e-12, 1), (1e-9, 3)])
def test_the_search_lift_ties_within_a_billionth_of_the_surface(reference_robot, gap, level):
    # Levels 1 and 3 cover the same share of the surface but for disc 8's area beside disc
    # 7's: ``gap`` more [m2]. A difference of 2e-10 of the surface is rounding (the level
    # reaching more pairs, 1, wins); 1e-7 is not (3 covers more).
    discs, levels = twenty_discs(), np.linspace(*reference_robot.lift_limits_m, 6)
    discs.areas = np.full(20, 1e-3)
    discs.areas[8] += gap

    def reached(lift_level, candidate):
        if lift_level == 1:
            return np.arange(8)
        if lift_level == 3 and candidate % 2:
            return np.r_[np.arange(7), 8]
        return np.zeros(0, dtype=int)
    candidates = numbered_candidates(30)
    assert placement_query.search_lift(LevelMap(reference_robot, reached), discs,
                                       candidates, None, None, (2, 3)) == levels[level]


def test_the_search_lift_of_a_fixed_lift_or_no_candidate_is_the_low_end(reference_robot):
    discs = twenty_discs()
    candidates = np.zeros((4, 3))
    fixed = type('FixedLift', (), {'lift_limits_m': (0.3, 0.3)})()
    asked = []
    never = type('Never', (), {'robot': fixed, 'query': lambda *a, **k: asked.append(a)})()
    assert placement_query.search_lift(never, discs, candidates) == 0.3
    free = type('Free', (), {'robot': reference_robot, 'query': never.query})()
    assert placement_query.search_lift(free, discs, candidates[:0]) == \
        reference_robot.lift_limits_m[0]
    assert not asked


@pytest.mark.parametrize('asked_every', [None, 3])
def test_a_query_split_over_threads_answers_as_on_one(reference_robot, coarse_map, case,
                                                      monkeypatch, asked_every):
    # Slices of a few pairs each (the bound lowered), so that every loop of the query runs
    # on several threads at once; the answers must be one thread's, bit for bit.
    import threading
    discs, poses, lifts, slab = case
    asked = None if asked_every is None else \
        np.arange(len(poses) * len(discs)).reshape(len(poses), -1) % asked_every == 0
    expected = ArmReach(reference_robot, coarse_map).query(
        poses, discs.centres, discs.normals, lifts, occupancy=slab, asked=asked)
    monkeypatch.setattr(arm_reach, 'PAIRS_PER_THREAD', 7)
    ran_on, calls = {}, {}
    for kernel in ('map_rows', 'ranked_candidates', 'first_free_candidates'):
        def recorded(*arguments, kernel=kernel, compiled=getattr(arm_reach, kernel)):
            ran_on.setdefault(kernel, set()).add(threading.current_thread().name)
            calls[kernel] = calls.get(kernel, 0) + 1
            return compiled(*arguments)
        monkeypatch.setattr(arm_reach, kernel, recorded)
    answer = ArmReach(reference_robot, coarse_map, threads=3).query(
        poses, discs.centres, discs.normals, lifts, occupancy=slab, asked=asked)
    assert answer.reachable.sum() > 100
    for name in ANSWERS + ('approach_angle_deg',):
        assert np.array_equal(getattr(answer, name), getattr(expected, name),
                              equal_nan=True), name
    # Three slices each, the first on the calling thread (the pool may run the other two
    # on one of its threads).
    assert calls['map_rows'] == calls['ranked_candidates'] == 3
    assert calls['first_free_candidates'] % 3 == 0
    assert all(len(names) >= 2 and threading.current_thread().name in names
               for names in ran_on.values()), ran_on


@pytest.mark.parametrize('threads', [0, 65, 1.5, True, '2'])
def test_query_threads_outside_1_to_64_are_refused(reference_robot, coarse_map, threads):
    with pytest.raises(arm_reach.InputError, match=r'threads = .*expected a whole number in '
                                                   r'\[1, 64\]'):
        ArmReach(reference_robot, coarse_map, threads=threads)


#: A fresh process: the kernels' compiled signatures before and after warm_up, and after
#: a whole plan of a small table with the default options (a few NSGA-II generations).
WARM_UP = r"""
import json
import numba
import numpy as np
import importlib, pkgutil
import bpo_ros.core
from bpo_ros.core.arm_reach import ArmReach
from bpo_ros.core.pipeline import plan
from bpo_ros.core.planner_options import PlannerOptions
from bpo_ros.core.optimization import NsgaOptions
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.reachability_format import default_map_path
from bpo_ros.core.robot import load_robot
robot = load_robot()
reach = ArmReach(robot, ReachabilityMap.load(default_map_path(robot), robot))
# Every core module: a kernel in a new one is read too.
MODULES = [importlib.import_module(f'bpo_ros.core.{info.name}')
           for info in pkgutil.iter_modules(bpo_ros.core.__path__)]

def compiled():
    return {f'{module.__name__}.{name}': [str(s) for s in kernel.signatures]
            for module in MODULES
            for name, kernel in vars(module).items()
            if isinstance(kernel, numba.core.registry.CPUDispatcher)}
fresh = compiled()
reach.warm_up()
warm = compiled()
rng = np.random.default_rng(0)
xs, ys = np.meshgrid(np.arange(-0.5, 0.5, 0.01), np.arange(-0.3, 0.3, 0.01))
table = np.column_stack([xs.ravel(), ys.ravel(), 0.75 + rng.normal(0, 0.002, xs.size)])
plan(table, reach, PlannerOptions(optimization=NsgaOptions(population_size=8, generations=2)),
     seed=1)
print(json.dumps({'fresh': fresh, 'warm': warm, 'planned': compiled()}))
"""


def test_warm_up_compiles_every_kernel_a_plan_runs():
    # warm_up is what keeps a node's first request (and a cancel waiting on it) from
    # paying 10-25 s of compiling: a plan after it must find every signature it runs.
    out = subprocess.run([sys.executable, '-c', WARM_UP], check=True, capture_output=True,
                         text=True, timeout=300)
    kernels = json.loads(out.stdout.strip().splitlines()[-1])
    assert not any(kernels['fresh'].values())
    assert kernels['planned'] == kernels['warm']
    used = {name.rsplit('.', 1)[1] for name, signatures in kernels['planned'].items()
            if signatures}
    assert len({name.rsplit('.', 1)[0] for name in kernels['planned']}) >= 8
    assert used >= {'map_rows', 'ranked_candidates', 'first_free_candidates', 'reached_pairs',
                    '_footprints_hit', '_damped_least_squares', '_nearest_neighbour',
                    '_improving_moves', '_reverse_apart', '_within_reach', '_partition',
                    '_pareto_ranks', '_crowding_distances', '_nearest_turn', 'spline_slopes',
                    'path_speeds'}


#: A fresh process: a split query, then the same query in a child forked after it.
FORKED = r"""
import multiprocessing, sys
import numpy as np
from bpo_ros.core.arm_reach import ArmReach
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.reachability_format import default_map_path
from bpo_ros.core.robot import load_robot
robot = load_robot()
reach = ArmReach(robot, ReachabilityMap.load(default_map_path(robot), robot), threads=2)
rng = np.random.default_rng(0)
poses = rng.uniform(-1.0, 1.0, (400, 3))       # 120 000 pairs: two slices
centres = rng.uniform(-0.5, 0.5, (300, 3)) + [0.0, 0.0, 0.8]
normals = np.tile([0.0, 0.0, 1.0], (300, 1))
expected = reach.query(poses, centres, normals).reachable


def child(answers):
    answers.put(reach.query(poses, centres, normals).reachable)


context = multiprocessing.get_context('fork')
answers = context.Queue()
process = context.Process(target=child, args=(answers,))
process.start()
try:
    # Read before joining: a child's queued answer must be read before it can exit.
    answer = answers.get(timeout=30.0)
except Exception:
    process.kill()
    print('the forked child never answered')
    sys.exit(0)
process.join()
print('same' if np.array_equal(answer, expected) else 'different', int(expected.sum()))
"""


def test_a_child_forked_after_a_split_query_splits_its_own():
    # The thread pool a forked child inherits has no threads in it (they stayed in the
    # parent): the child's first split query waited on them for ever.
    out = subprocess.run([sys.executable, '-c', FORKED], check=True, capture_output=True,
                         text=True, timeout=300)
    verdict, reached = out.stdout.strip().splitlines()[-1].rsplit(' ', 1)
    assert verdict == 'same' and int(reached) > 1000
