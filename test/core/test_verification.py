"""
IK verification of a plan's claims, against targets made by the DH oracle.

The map is a stand-in that claims every disc it is asked about and answers the
configuration it was given: discs made from a configuration's tool point must come out
verified (with joints that put the tool there), a disc it claims but no configuration
reaches must not.
"""

import math

from bpo_ros.core import verification
from bpo_ros.core.verification import verify_assignment
import numpy as np

from .test_inverse_kinematics import random_free_configurations, tool_in_base


class Discs:
    """Centres and normals in the world frame, as SurfaceDiscs carries them."""

    def __init__(self, centres, normals):
        self.centres, self.normals = np.asarray(centres), np.asarray(normals)

    def __len__(self):
        return len(self.centres)


class ClaimingMap:
    """A map claiming every disc: configuration ``i`` of its table, first joint added."""

    def __init__(self, table, robot):
        self.table = np.asarray(table)
        self.robot = robot          # verify_assignment takes the robot and map as one

    def joint_configurations(self, index, first_joint_rad):
        q = self.table[np.asarray(index)].copy()
        q[:, 0] += first_joint_rad
        return q


def world_T_base(pose):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    result = np.eye(4)
    result[:2, :2] = [[c, -s], [s, c]]
    result[:2, 3] = pose[:2]
    return result


def test_claimed_discs_are_verified_only_where_a_configuration_reaches(reference_robot):
    robot = reference_robot
    poses = np.array([[1.0, -0.5, 0.4], [-0.3, 0.8, -2.0]])
    lifts_m = np.array([0.1, 0.45])
    configurations = random_free_configurations(robot, 0.3, 6, seed=21)
    centres, normals, table = [], [], []
    # Discs 0..2 from placement 0, 3..5 from placement 1, each the tool point of one
    # configuration at that placement's pose and lift; the normal faces the tool.
    for slot, (pose, lift) in enumerate(zip(poses, lifts_m)):
        for q in configurations[3 * slot:3 * slot + 3]:
            tool, approach = tool_in_base(robot, q, lift)
            world = world_T_base(pose)
            centres.append(world[:3, :3] @ tool + world[:3, 3])
            normals.append(-(world[:3, :3] @ approach))
            table.append(q)
    # Disc 6: 3 m from both placements, out of any arm's reach; claimed by placement 1.
    centres.append([4.0, 3.0, 0.8])
    normals.append([0.0, 0.0, 1.0])
    table.append(configurations[0])
    discs = Discs(centres, normals)
    # The map seeds each disc with its own configuration, first joint stored apart.
    first_joint = np.array([[q[0] for q in table]] * 2)
    stored = np.array(table)
    stored[:, 0] = 0.0
    config_index = np.tile(np.arange(len(table)), (2, 1))
    assigned = [np.array([2, 0, 1]), np.array([5, 6, 3, 4])]
    verified, solutions = verify_assignment(ClaimingMap(stored, robot), discs, poses, lifts_m,
                                            assigned, config_index, first_joint, 20.0)
    assert verified.dtype == bool and verified.tolist() == [True] * 6 + [False]
    assert [s.shape for s in solutions] == [(3, 6), (4, 6)]
    assert np.all(np.isnan(solutions[1][1]))
    for slot, rows in enumerate(assigned):
        base_T_world = np.linalg.inv(world_T_base(poses[slot]))
        for row, disc in enumerate(rows):
            if not verified[disc]:
                continue
            tool, approach = tool_in_base(robot, solutions[slot][row], lifts_m[slot])
            target = base_T_world[:3, :3] @ discs.centres[disc] + base_T_world[:3, 3]
            inward = -(base_T_world[:3, :3] @ discs.normals[disc])
            assert np.linalg.norm(tool - target) <= 0.005
            assert math.degrees(math.acos(np.clip(approach @ inward, -1, 1))) <= 20.0


def test_a_disc_is_checked_at_its_own_placement_and_lift(reference_robot):
    robot = reference_robot
    q = random_free_configurations(robot, 0.2, 1, seed=22)[0]
    tool, approach = tool_in_base(robot, q, 0.2)
    discs = Discs([tool], [-approach])        # placement at the origin, lift 0.2 m
    stored = q.copy()[None]
    stored[0, 0] = 0.0

    def verify(poses, lifts_m):
        return verify_assignment(ClaimingMap(stored, robot), discs, np.array(poses),
                                 np.array(lifts_m), [np.array([0])], np.zeros((1, 1), int),
                                 np.full((1, 1), q[0]), 20.0)[0][0]

    assert verify([[0.0, 0.0, 0.0]], [0.2])
    # Another placement puts the disc out of reach: the claim is checked where it was made.
    assert not verify([[-1.5, 0.0, 0.0]], [0.2])


def test_the_plans_cone_is_the_one_checked(reference_robot, monkeypatch):
    asked = []

    class Recording(verification.DiscIk):
        def __init__(self, robot, lift_m, options):
            asked.append((lift_m, options.approach_cone_deg))
            super().__init__(robot, lift_m, options)

    monkeypatch.setattr(verification, 'DiscIk', Recording)
    discs = Discs([[0.5, 0.0, 0.8]], [[0.0, 0.0, 1.0]])
    verify_assignment(ClaimingMap(np.zeros((1, 6)), reference_robot), discs,
                      np.zeros((2, 3)), np.array([0.1, 0.3]), [np.array([0]), np.array([0])],
                      np.zeros((2, 1), int), np.zeros((2, 1)), 12.5)
    assert asked == [(0.1, 12.5), (0.3, 12.5)]
