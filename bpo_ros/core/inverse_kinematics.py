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
    """Tolerances and iteration limits of :class:`DiscIk`."""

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
        # The configuration vector at this lift with the arm at zero: each iteration only
        # writes the arm's entries (robot.configuration rebuilds it, and its indices, per
        # call; this loop runs tens of thousands of times per plan).
        self._template = robot.configuration(np.zeros(len(robot.arm_joints)), self.lift_m)
        self._arm_q = robot.arm_q_indices
        self._approach_axis = np.asarray(robot.approach_axis, dtype=float)
        self._identity = (np.eye(3), options.damping * np.eye(6))

    def _limit(self, q: np.ndarray) -> np.ndarray:
        # Inside the limits clipping and wrapping change nothing: the common case, cheaply.
        if not ((q < self._low).any() or (q > self._high).any()):
            return q
        wrapped = self._low + np.mod(q - self._low, 2.0 * math.pi)
        return np.clip(np.where(self._wraps & ((q < self._low) | (q > self._high)), wrapped, q),
                       self._low, self._high)

    def solve(self, target_m: np.ndarray, direction: np.ndarray,
              seeds: np.ndarray) -> IkSolution:
        """
        Find arm joints putting the tool at ``target_m`` approaching along ``direction``.

        :param target_m: tool point target in base_link [m].
        :param direction: desired approach direction in base_link (unit; e.g. -normal).
        :param seeds: (S, n) arm configurations to start from, tried in order.
        """
        direction = np.asarray(direction, float) / np.linalg.norm(direction)
        tolerance = self.options.position_tolerance_m
        best = None
        for seed in np.atleast_2d(seeds):
            solution = self._finish(target_m, direction,
                                    self._iterate(target_m, direction, seed, [tolerance])[0],
                                    tolerance)
            if solution.success:
                return solution
            if best is None or solution.position_error_m < best.position_error_m:
                best = solution
        return best

    def solve_tiers(self, target_m: np.ndarray, direction: np.ndarray, seed: np.ndarray,
                    tolerances_m) -> IkSolution | None:
        """
        Return the solution of the tightest tolerance that succeeds from one seed, or None.

        The same as solving with ``position_tolerance_m`` = each of ``tolerances_m``
        (ascending) in turn until one succeeds, for the price of one solve: the iterates do
        not depend on the tolerance, only where they stop does, so a looser solve is the
        tighter one's run cut where it first met its own criterion.
        """
        direction = np.asarray(direction, float) / np.linalg.norm(direction)
        tolerances_m = [float(t) for t in tolerances_m]
        for state, tolerance in zip(self._iterate(target_m, direction, seed, tolerances_m),
                                    tolerances_m):
            solution = self._finish(target_m, direction, state, tolerance)
            if solution.success:
                return solution
        return None

    def _iterate(self, target_m, direction, seed, tolerances_m) -> list:
        """
        Damped least squares from ``seed``; where a solve with each tolerance would stop.

        The run goes on until the first (tightest) tolerance's criterion holds or the
        iterations are spent; for each tolerance the state (q, tool position, approach) of
        the first iterate that met its criterion, or the last one (position None: not yet
        computed).

        (One loop on purpose, longer than most functions: it is the inner loop of every IK
        solve, its state lives in local variables, and the comments say where a numpy call
        was written out because its Python overhead cost more than the arithmetic.)
        """
        options = self.options
        dx, dy, dz = (float(c) for c in direction)
        model, data, tool = self.robot.model, self._data, self._tool
        arm_q, arm_v, axis_in_tool = self._arm_q, self._arm_v, self._approach_axis
        eye3, damping = self._identity
        target_m = np.asarray(target_m, dtype=float)
        levels, aim = [0.5 * t for t in tolerances_m], self._aim_rad
        stops = [None] * len(levels)
        task, error = np.empty((6, len(arm_v))), np.empty(6)
        q = self._limit(np.array(seed, dtype=float))
        full = self._template.copy()
        for _ in range(options.max_iterations):
            full[arm_q] = q
            # One call gives the Jacobian and the tool's placement (the same numbers as
            # framesForwardKinematics first; the Python around it is what costs).
            jacobian = pin.computeFrameJacobian(model, data, full, tool,
                                                pin.LOCAL_WORLD_ALIGNED)
            pose = data.oMf[tool]
            position = pose.translation.copy()
            approach = pose.rotation @ axis_in_tool
            position_error = target_m - position
            ax, ay, az = float(approach[0]), float(approach[1]), float(approach[2])
            cosine = min(max(float(approach @ direction), -1.0), 1.0)
            angle = math.acos(cosine)
            if angle <= aim + 1e-9:
                distance = math.sqrt(position_error @ position_error)
                for k, level in enumerate(levels):
                    if stops[k] is None and distance <= level:
                        stops[k] = (q, position, approach)
                if stops[0] is not None:
                    break
            # approach x direction, written out (np.cross costs more than this whole
            # line on 3-vectors)
            axis = np.array([ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx])
            norm = math.sqrt(axis @ axis)
            if angle > aim and norm > 1e-9:
                rotation_error = axis / norm * (angle - aim)
            elif angle > aim:     # opposite: any axis across the approach
                rotation_error = np.cross(approach, [1.0, 0.0, 0.0])
                if np.linalg.norm(rotation_error) < 1e-6:
                    rotation_error = np.cross(approach, [0.0, 1.0, 0.0])
                rotation_error *= angle / np.linalg.norm(rotation_error)
            else:
                rotation_error = np.zeros(3)
            jacobian = jacobian[:, arm_v]
            # The roll about the approach axis is free: drop it from the angular rows.
            free_roll = eye3 - approach[:, None] * approach[None, :]
            task[:3] = jacobian[:3]
            task[3:] = free_roll @ jacobian[3:]
            error[:3], error[3:] = position_error, rotation_error
            step = task.T @ np.linalg.solve(task @ task.T + damping, error)
            largest = abs(step).max()
            if largest > options.max_step_rad:
                step *= options.max_step_rad / largest
            q = self._limit(q + step)
        return [stop if stop is not None else (q, None, None) for stop in stops]

    def _finish(self, target_m, direction, state, tolerance_m: float) -> IkSolution:
        """Check a stopped run: position and cone within the tolerance, no self-collision."""
        q, position, approach = state
        full = self._template.copy()
        full[self._arm_q] = q
        if position is None:
            pin.framesForwardKinematics(self.robot.model, self._data, full)
            pose = self._data.oMf[self._tool]
            position, approach = pose.translation.copy(), pose.rotation @ self._approach_axis
        error_m = float(np.linalg.norm(np.asarray(target_m, dtype=float) - position))
        angle_deg = math.degrees(math.acos(float(np.clip(approach @ direction, -1, 1))))
        reached = error_m <= tolerance_m and angle_deg <= self.options.approach_cone_deg
        collision = bool(reached and pin.computeCollisions(
            self.robot.model, self._data, self.robot.collision_model,
            self._geometry_data, full, True))
        return IkSolution(reached and not collision, q, error_m, angle_deg, collision)
