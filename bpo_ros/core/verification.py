"""
Check a plan's claims with inverse kinematics.

The map answers from samples; every disc a plan assigns to a placement is checked with
:class:`~bpo_ros.core.inverse_kinematics.DiscIk`, seeded from the map's configuration, at
that placement's pose and lift. The plan reports both shares (map, IK) and the discs IK
could not confirm.
"""

from bpo_ros.core.arm_reach import world_T_base
from bpo_ros.core.inverse_kinematics import DiscIk, IkOptions
import numpy as np


def verify_assignment(arm_reach, discs, poses: np.ndarray, lifts_m: np.ndarray,
                      assigned: list[np.ndarray], config_index: np.ndarray,
                      first_joint_rad: np.ndarray, approach_cone_deg: float):
    """
    Confirm each assigned disc with IK.

    :param assigned: per placement, the indices of the discs it cleans.
    :param config_index: (k, M) the map's configuration per placement and disc.
    :returns: (M,) bool verified, and per placement the (n_k, 6) joint solutions (NaN rows
        where IK failed), in the order of ``assigned``.
    """
    robot = arm_reach.robot
    verified = np.zeros(len(discs), dtype=bool)
    solutions = []
    options = IkOptions(approach_cone_deg=approach_cone_deg)
    for slot, disc_indices in enumerate(assigned):
        solver = DiscIk(robot, float(lifts_m[slot]), options)
        base_T_world = np.linalg.inv(world_T_base(poses[slot])[0])
        seeds = arm_reach.joint_configurations(config_index[slot, disc_indices],
                                               first_joint_rad[slot, disc_indices])
        joint_solutions = np.full((len(disc_indices), len(robot.arm_joints)), np.nan)
        for row, disc in enumerate(disc_indices):
            target = base_T_world[:3, :3] @ discs.centres[disc] + base_T_world[:3, 3]
            direction = -(base_T_world[:3, :3] @ discs.normals[disc])
            solution = solver.solve(target, direction, seeds[row][None])
            if solution.success:
                verified[disc] = True
                joint_solutions[row] = solution.arm_q
        solutions.append(joint_solutions)
    return verified, solutions
