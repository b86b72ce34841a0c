"""The execution's local base search (the paper's): its poses and its choice, by hand."""

import math
from types import SimpleNamespace

from bpo_ros.core.floor_polygons import polygons_overlap, transform_polygon
from bpo_ros.core.local_base_search import best_correction, correction_poses
from bpo_ros.core.surface import fit_slds
import numpy as np
import pytest


@pytest.fixture(scope='module')
def counter():
    """Return a 0.8 m x 0.4 m counter at 0.85 m from y = 0 on, as a plan holds its discs."""
    xs, ys = np.meshgrid(np.arange(-0.4, 0.4, 0.01), np.arange(0.0, 0.4, 0.01))
    discs = fit_slds(np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.85)]))
    return SimpleNamespace(centres=discs.centres, normals=discs.normals)


def search_grid(pose, step_m, step_yaw_rad):
    """Every pose of the 5 x 5 x 3 grid about ``pose`` (offsets in its frame), itself left out."""
    poses = []
    for i in range(-2, 3):
        for j in range(-2, 3):
            for k in range(-1, 2):
                if i == j == k == 0:
                    continue
                dx, dy = i * step_m, j * step_m
                yaw = pose[2] + k * step_yaw_rad
                poses.append(((math.hypot(dx, dy) + 0.1 * abs(k * step_yaw_rad)),
                              (pose[0] + math.cos(pose[2]) * dx - math.sin(pose[2]) * dy,
                               pose[1] + math.sin(pose[2]) * dx + math.cos(pose[2]) * dy,
                               math.atan2(math.sin(yaw), math.cos(yaw)))))
    return poses


def nearest_disc(plan, xy):
    return float(np.min(np.hypot(*(plan.centres[:, :2] - np.asarray(xy)).T)))


def test_the_search_poses_are_the_grid_nearest_first_never_nearer_the_fixture(
        reference_robot, counter):
    pose = np.array([0.1, -0.45, math.pi / 2 + 0.3])      # facing the counter, turned
    step, turn = 0.03, math.radians(4.0)
    got = correction_poses(reference_robot, counter, pose, step, turn)
    grid = search_grid(pose, step, turn)
    planned = nearest_disc(counter, pose[:2])
    kept = [(key, p) for key, p in grid if nearest_disc(counter, p[:2]) >= planned - 1e-9]
    assert 0 < len(kept) < len(grid) == 74
    assert len(got) == len(kept)
    # Nearest first: the keys never fall along the answer; each answer is a kept pose.
    keys = []
    for row in got:
        match = [key for key, p in kept if np.allclose(p, row, atol=1e-12)]
        assert len(match) == 1, row
        keys.append(match[0])
    assert np.all(np.diff(keys) >= -1e-12)
    assert sorted(np.round(keys, 12)) == sorted(np.round([key for key, _ in kept], 12))


def test_the_search_poses_stay_out_of_keep_out_polygons(reference_robot, counter):
    pose = np.array([0.0, -0.5, math.pi / 2])
    step, turn = 0.04, math.radians(5.0)
    # Just beside the robot's side (x = +0.25 at yaw 90 deg): the poses moved +x enter it.
    keep_out = [np.array([[0.27, -0.9], [0.6, -0.9], [0.6, -0.6], [0.27, -0.6]])]
    free = correction_poses(reference_robot, counter, pose, step, turn)
    kept = correction_poses(reference_robot, counter, pose, step, turn, keep_out)
    outlines = transform_polygon(reference_robot.footprint, free)
    overlap = polygons_overlap(outlines, keep_out[0])
    assert overlap.any() and not overlap.all()
    assert np.array_equal(kept, free[~overlap])
    # Two polygons, one each side: both are kept out.
    other = keep_out[0] * [-1.0, 1.0]
    both = correction_poses(reference_robot, counter, pose, step, turn, [keep_out[0], other])
    either = overlap | polygons_overlap(outlines, other)
    assert either.sum() > overlap.sum()
    assert np.array_equal(both, free[~either])


def test_the_correction_reaches_most_of_the_remaining_discs_nearest_first(
        reference_robot, coarse_reach, counter):
    pose = np.array([0.0, -0.55, math.pi / 2])
    step, turn = 0.03, math.radians(5.0)
    lift = 0.3
    candidates = correction_poses(reference_robot, counter, pose, step, turn)
    every = np.arange(len(counter.centres))
    reached = np.array([coarse_reach.query(c[None], counter.centres, counter.normals,
                                           lift).reachable[0] for c in candidates])
    # The discs the pose itself misses that some search pose reaches.
    at_pose = coarse_reach.query(pose[None], counter.centres, counter.normals,
                                 lift).reachable[0]
    remaining = every[~at_pose & reached.any(axis=0)]
    assert len(remaining) >= 3
    gains = reached[:, remaining].sum(axis=1)
    best = best_correction(coarse_reach, counter, pose, lift, remaining, step, turn)
    first_best = candidates[int(np.flatnonzero(gains == gains.max())[0])]
    assert np.array_equal(best, first_best)
    # The poses gain unequally (the choice is not any pose), and some tie at the best
    # (the nearest of them is taken).
    assert gains.max() > gains.min() and (gains == gains.max()).sum() >= 2
    # Nothing to gain: no correction.
    unreachable = every[~reached.any(axis=0)]
    assert len(unreachable)
    assert best_correction(coarse_reach, counter, pose, lift, unreachable, step, turn) is None
    assert best_correction(coarse_reach, counter, pose, lift, np.zeros(0, np.int64), step,
                           turn) is None


def test_the_correction_stays_out_of_keep_out_polygons(reference_robot, coarse_reach,
                                                       counter):
    pose = np.array([0.0, -0.55, math.pi / 2])
    step, turn, lift = 0.03, math.radians(5.0), 0.3
    at_pose = coarse_reach.query(pose[None], counter.centres, counter.normals,
                                 lift).reachable[0]
    remaining = np.flatnonzero(~at_pose)
    best = best_correction(coarse_reach, counter, pose, lift, remaining, step, turn)
    assert best is not None
    # A small square inside the best pose's footprint, outside the pose's own.
    outline = transform_polygon(reference_robot.footprint, best[None])[0]
    start = transform_polygon(reference_robot.footprint, pose[None])[0]
    square = None
    for corner in outline:
        inside = corner + 0.01 * (best[:2] - corner) / np.linalg.norm(best[:2] - corner)
        candidate = inside + 0.003 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
        if not polygons_overlap(start[None], candidate)[0]:
            square = candidate
            break
    assert square is not None
    kept_out = best_correction(coarse_reach, counter, pose, lift, remaining, step, turn,
                               [square])
    assert kept_out is not None and not np.allclose(kept_out, best)
    assert not polygons_overlap(transform_polygon(reference_robot.footprint,
                                                  kept_out[None]), square)[0]
    # Every search pose kept out: no correction.
    around = pose[:2] + 0.6 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    assert not len(correction_poses(reference_robot, counter, pose, step, turn, [around]))
    assert best_correction(coarse_reach, counter, pose, lift, remaining, step, turn,
                           [around]) is None
