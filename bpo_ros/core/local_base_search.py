"""
Where the discs a placement lost go: re-partition to later placements, local base search.

A placement reached a few centimetres off its plan may not reach all of its discs. They
move to the first later placement whose map answer reaches them (:func:`repartition`);
those no later placement reaches get the paper's local base placement search: poses a
step apart around the reached one (:func:`correction_poses`), the one that reaches the
most of them chosen (:func:`best_correction`). Pure functions of the map, the robot and
the plan; :mod:`bpo_ros.core.execution` drives, relocalises and cleans.
"""

from bpo_ros.core.floor_pose import compose_floor_poses
from bpo_ros.core.placements import polygons_overlap, transform_polygon
from bpo_ros.core.tour import distances
import numpy as np


def reachable_discs(arm_reach, plan, pose: np.ndarray, lift_m: float, discs: np.ndarray):
    """Map query of ``discs`` from one base pose: (reachable mask, IK seeds per disc)."""
    robot = arm_reach.robot
    if not len(discs):
        return np.zeros(0, bool), np.zeros((0, len(robot.arm_joints)))
    answer = arm_reach.query(np.asarray(pose)[None], plan.centres[discs], plan.normals[discs],
                             lift_m)
    reachable = answer.reachable[0]
    seeds = np.full((len(discs), len(robot.arm_joints)), np.nan)
    if reachable.any():
        seeds[reachable] = arm_reach.joint_configurations(
            answer.config_index[0, reachable], answer.first_joint_rad[0, reachable])
    return reachable, seeds


def repartition(arm_reach, plan, index: int, lost: np.ndarray, carried: dict) -> np.ndarray:
    """
    Move lost discs to the first later placement that reaches them; return the rest.

    :param carried: placement index -> discs moved to it so far; updated.
    """
    tasks = plan.placements
    for later in range(index + 1, len(tasks)):
        if not len(lost):
            break
        reachable, _ = reachable_discs(arm_reach, plan, tasks[later].pose, tasks[later].lift_m,
                                       lost)
        carried[later] = np.union1d(carried.get(later, np.zeros(0, np.int64)),
                                    lost[reachable])
        lost = lost[~reachable]
    return lost


def correction_poses(robot, plan, pose: np.ndarray, step_m: float, step_yaw_rad: float,
                     keep_out=()) -> np.ndarray:
    """
    Poses of the local base search around ``pose``, nearest first, footprint clear.

    A 5 x 5 grid of ``step_m`` and three yaws ``step_yaw_rad`` apart, without ``pose``
    itself, none inside a keep-out polygon and none nearer to the discs than ``pose`` (the
    footprint stays off the fixture).
    """
    steps = np.arange(-2, 3)
    dx, dy, dyaw = np.meshgrid(steps * step_m, steps * step_m,
                               np.arange(-1, 2) * step_yaw_rad, indexing='ij')
    offsets = np.column_stack([dx.ravel(), dy.ravel(), dyaw.ravel()])
    offsets = offsets[np.any(offsets != 0, axis=1)]
    offsets = offsets[np.argsort(np.hypot(offsets[:, 0], offsets[:, 1]) +
                                 0.1 * np.abs(offsets[:, 2]), kind='stable')]
    poses = np.array([compose_floor_poses(pose, o) for o in offsets])
    if len(keep_out):
        outlines = transform_polygon(robot.footprint, poses)
        clear = np.ones(len(poses), bool)
        for polygon in keep_out:
            clear &= ~polygons_overlap(outlines, polygon)
        poses = poses[clear]
    centres = plan.centres[:, :2]
    nearest = distances(poses[:, :2], centres).min(axis=1)
    planned = float(np.min(np.linalg.norm(centres - pose[:2], axis=1)))
    return poses[nearest >= planned - 1e-9]


def best_correction(arm_reach, plan, pose: np.ndarray, lift_m: float, remaining: np.ndarray,
                    step_m: float, step_yaw_rad: float, keep_out=()) -> np.ndarray | None:
    """Return the search pose that reaches most of ``remaining`` (nearest among equals)."""
    candidates = correction_poses(arm_reach.robot, plan, pose, step_m, step_yaw_rad, keep_out)
    if not len(candidates) or not len(remaining):
        return None
    answer = arm_reach.query(candidates, plan.centres[remaining], plan.normals[remaining],
                             lift_m)
    gains = answer.reachable.sum(axis=1)
    best = int(np.argmax(gains))       # nearest first among equals
    return None if gains[best] == 0 else candidates[best]
