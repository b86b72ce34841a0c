"""
Inverse kinematics for a tool pressed onto a disc: position plus approach within a cone.

The reachability map answers from samples; this is the check it is measured against (and
the plan's verification): pinocchio's frame Jacobian in a damped least-squares iteration
on the tool point and the approach axis only (the roll about the approach axis is free),
joint limits kept, the result checked for self-collision with coal.
"""

from dataclasses import dataclass
import math

from bpo_ros.core.robot import Robot
import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class IkOptions:
    """Tolerances and iteration limits of :func:`solve_disc_ik`."""

    #: Largest accepted distance between tool point and target [m].
    position_tolerance_m: float = 0.005
    #: Largest accepted angle between the tool's approach axis and the target direction [deg].
    approach_cone_deg: float = 20.0
    #: Iterations per seed.
    max_iterations: int = 100
    #: Damping of the least-squares step [-].
    damping: float = 1e-3
    #: Longest joint step per iteration [rad].
    max_step_rad: float = 0.3


@dataclass(frozen=True)
class IkSolution:
    """An arm configuration that puts the tool on a disc, and how well."""

    success: bool
    #: Arm joint values [rad].
    arm_q: np.ndarray
    position_error_m: float
    approach_angle_deg: float
    self_collision: bool


class DiscIk:
    """IK solver bound to a robot and a lift height; reuse it for many targets."""

    def __init__(self, robot: Robot, lift_m: float = 0.0, options: IkOptions = IkOptions()):
        self.robot = robot
        self.options = options
        self.lift_m = float(lift_m)
        self._data = robot.model.createData()
        self._geometry_data = pin.GeometryData(robot.collision_model)
        self._tool = robot.model.getFrameId(robot.tool_link)
        self._arm_v = np.array([robot.model.idx_vs[robot.model.getJointId(j)]
                                for j in robot.arm_joints])
        self._low, self._high = robot.arm_joint_limits[:, 0], robot.arm_joint_limits[:, 1]
        # Revolute joints with a turn or more of travel wrap instead of stopping at a limit.
        revolute = np.array([robot.model.joints[robot.model.getJointId(j)].shortname()
                             .startswith('JointModelR') for j in robot.arm_joints])
        self._wraps = revolute & (self._high - self._low >= 2.0 * math.pi - 1e-9)
        # Aim a degree inside the cone so that the final angle is not on its edge.
        self._aim_rad = max(0.0, math.radians(options.approach_cone_deg - 1.0))

    def _limit(self, q: np.ndarray) -> np.ndarray:
        wrapped = self._low + np.mod(q - self._low, 2.0 * math.pi)
        return np.clip(np.where(self._wraps & ((q < self._low) | (q > self._high)), wrapped, q),
                       self._low, self._high)

    def _tool_state(self, q_full: np.ndarray):
        pin.framesForwardKinematics(self.robot.model, self._data, q_full)
        pose = self._data.oMf[self._tool]
        return pose.translation.copy(), pose.rotation @ self.robot.approach_axis

    def solve(self, target_m: np.ndarray, direction: np.ndarray,
              seeds: np.ndarray) -> IkSolution:
        """
        Find arm joints putting the tool at ``target_m`` approaching along ``direction``.

        :param target_m: tool point target in base_link [m].
        :param direction: desired approach direction in base_link (unit; e.g. -normal).
        :param seeds: (S, n) arm configurations to start from, tried in order.
        """
        options = self.options
        direction = np.asarray(direction, float) / np.linalg.norm(direction)
        best = None
        for seed in np.atleast_2d(seeds):
            q = self._limit(np.asarray(seed, float))
            for _ in range(options.max_iterations):
                full = self.robot.configuration(q, self.lift_m)
                position, approach = self._tool_state(full)
                position_error = target_m - position
                cosine = float(np.clip(approach @ direction, -1.0, 1.0))
                angle = math.acos(cosine)
                if np.linalg.norm(position_error) <= 0.5 * options.position_tolerance_m and \
                        angle <= self._aim_rad + 1e-9:
                    break
                axis = np.cross(approach, direction)
                norm = np.linalg.norm(axis)
                if angle > self._aim_rad and norm > 1e-9:
                    rotation_error = axis / norm * (angle - self._aim_rad)
                elif angle > self._aim_rad:     # opposite: any axis across the approach
                    rotation_error = np.cross(approach, [1.0, 0.0, 0.0])
                    if np.linalg.norm(rotation_error) < 1e-6:
                        rotation_error = np.cross(approach, [0.0, 1.0, 0.0])
                    rotation_error *= angle / np.linalg.norm(rotation_error)
                else:
                    rotation_error = np.zeros(3)
                jacobian = pin.computeFrameJacobian(self.robot.model, self._data, full,
                                                    self._tool, pin.LOCAL_WORLD_ALIGNED)
                jacobian = jacobian[:, self._arm_v]
                # The roll about the approach axis is free: drop it from the angular rows.
                free_roll = np.eye(3) - np.outer(approach, approach)
                task = np.vstack([jacobian[:3], free_roll @ jacobian[3:]])
                error = np.concatenate([position_error, rotation_error])
                step = task.T @ np.linalg.solve(task @ task.T + options.damping * np.eye(6),
                                                error)
                largest = np.max(np.abs(step))
                if largest > options.max_step_rad:
                    step *= options.max_step_rad / largest
                q = self._limit(q + step)
            full = self.robot.configuration(q, self.lift_m)
            position, approach = self._tool_state(full)
            error_m = float(np.linalg.norm(target_m - position))
            angle_deg = math.degrees(math.acos(float(np.clip(approach @ direction, -1, 1))))
            reached = error_m <= options.position_tolerance_m and \
                angle_deg <= options.approach_cone_deg
            collision = bool(reached and pin.computeCollisions(
                self.robot.model, self._data, self.robot.collision_model,
                self._geometry_data, full, True))
            solution = IkSolution(reached and not collision, q, error_m, angle_deg, collision)
            if solution.success:
                return solution
            if best is None or error_m < best.position_error_m:
                best = solution
        return best
