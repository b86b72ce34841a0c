"""
Inverse kinematics for a tool pressed onto a disc: position plus approach within a cone.

The reachability map answers from samples; this is the check it is measured against (and
the plan's verification): the tool's frame Jacobian (the arm's serial chain, the same
numbers as pinocchio's, tested) in a damped least-squares iteration on the tool point and
the approach axis only (the roll about the approach axis is free), joint limits kept, the
result checked for self-collision with coal (pinocchio). The iteration is compiled
(numba): pinocchio's Jacobian called from Python cost 100-200 us an iteration, most of
the plan's sweep timing.
"""

from dataclasses import dataclass
import math

from bpo_ros.core.kinematics import arm_chain
from bpo_ros.core.robot import Robot
import numba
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
        # The arm as a serial chain on its mount at this lift: what the compiled iteration
        # evaluates (pinocchio's frame Jacobian from Python cost 100-200 us an iteration).
        self._chain = arm_chain(robot)
        self._base_T_mount = np.ascontiguousarray(robot.base_T_mount(self.lift_m))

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
        computed). The iteration is compiled (:func:`_damped_least_squares`).
        """
        options = self.options
        levels = np.array([0.5 * t for t in tolerances_m], dtype=float)
        stopped_q = np.empty((len(levels), len(self._low)))
        stopped_tool = np.empty((len(levels), 2, 3))
        stopped = np.zeros(len(levels), dtype=bool)
        last_q = np.empty(len(self._low))
        chain = self._chain
        _damped_least_squares(
            chain.placements, chain.axes, chain.revolute, chain.last_T_tool,
            self._approach_axis, self._base_T_mount, np.asarray(target_m, dtype=float),
            np.asarray(direction, dtype=float), np.asarray(seed, dtype=float), self._low,
            self._high, self._wraps, levels, self._aim_rad, options.max_iterations,
            options.damping, options.max_step_rad, stopped_q, stopped_tool, stopped, last_q)
        return [(stopped_q[k], stopped_tool[k, 0], stopped_tool[k, 1]) if stopped[k]
                else (last_q, None, None) for k in range(len(levels))]

    def _finish(self, target_m, direction, state, tolerance_m: float) -> IkSolution:
        """Check a stopped run: position and cone within the tolerance, no self-collision."""
        q, position, approach = state
        full = self._template.copy()
        full[self._arm_q] = q
        if position is None:
            pin.framesForwardKinematics(self.robot.model, self._data, full)
            pose = self._data.oMf[self._tool]
            position, approach = pose.translation.copy(), pose.rotation @ self._approach_axis
        # math on floats, not numpy on scalars (thousands of solves a sweep); the same values:
        # numpy's norm of a vector is the root of its dot product.
        offset = np.asarray(target_m, dtype=float) - position
        error_m = math.sqrt(float(offset.dot(offset)))
        angle_deg = math.degrees(math.acos(min(max(float(approach @ direction), -1.0), 1.0)))
        reached = error_m <= tolerance_m and angle_deg <= self.options.approach_cone_deg
        collision = bool(reached and pin.computeCollisions(
            self.robot.model, self._data, self.robot.collision_model,
            self._geometry_data, full, True))
        return IkSolution(reached and not collision, q, error_m, angle_deg, collision)


# --- the compiled iteration ---------------------------------------------------------------

@numba.njit(nogil=True, cache=True)
def _limited(q, low, high, wraps):
    """Joint values ``q`` within their limits: turned by whole turns where they wrap, clipped."""
    for k in range(len(q)):
        if q[k] < low[k] or q[k] > high[k]:
            if wraps[k]:
                q[k] = low[k] + (q[k] - low[k]) % (2.0 * math.pi)
            q[k] = min(max(q[k], low[k]), high[k])


@numba.njit(nogil=True, cache=True)
def _tool_and_jacobian(placements, axes, revolute, last_T_tool, approach_axis, base_T_mount,
                       q, jacobian):
    """
    Return the tool point and approach in base_link; set ``jacobian`` (6, n) there.

    The tool point's frame Jacobian with world-aligned axes (pinocchio's
    LOCAL_WORLD_ALIGNED): linear rows the tool point's velocity, angular rows the frame's.
    """
    count = len(q)
    pose = base_T_mount.copy()
    origins, turned = np.empty((count, 3)), np.empty((count, 3))
    motion = np.empty((4, 4))
    for k in range(count):
        pose = pose @ placements[k]
        x, y, z = axes[k, 0], axes[k, 1], axes[k, 2]
        for i in range(3):
            origins[k, i] = pose[i, 3]
            turned[k, i] = pose[i, 0] * x + pose[i, 1] * y + pose[i, 2] * z
        motion[:] = np.eye(4)
        if revolute[k]:
            # Rodrigues: I + sin K + (1 - cos) K^2, K the axis' cross-product matrix.
            sine, versine = math.sin(q[k]), 1.0 - math.cos(q[k])
            cross = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
            motion[:3, :3] += sine * cross + versine * (cross @ cross)
        else:
            motion[0, 3], motion[1, 3], motion[2, 3] = q[k] * x, q[k] * y, q[k] * z
        pose = pose @ motion
    tool = pose @ last_T_tool
    point = np.array([tool[0, 3], tool[1, 3], tool[2, 3]])
    approach = np.empty(3)
    for i in range(3):
        approach[i] = tool[i, 0] * approach_axis[0] + tool[i, 1] * approach_axis[1] + \
            tool[i, 2] * approach_axis[2]
    for k in range(count):
        a = turned[k]
        lever = point - origins[k]
        if revolute[k]:
            jacobian[0, k] = a[1] * lever[2] - a[2] * lever[1]
            jacobian[1, k] = a[2] * lever[0] - a[0] * lever[2]
            jacobian[2, k] = a[0] * lever[1] - a[1] * lever[0]
            jacobian[3:, k] = a
        else:
            jacobian[:3, k] = a
            jacobian[3:, k] = 0.0
    return point, approach


@numba.njit(nogil=True, cache=True)
def _damped_least_squares(placements, axes, revolute, last_T_tool, approach_axis,
                          base_T_mount, target, direction, seed, low, high, wraps, levels,
                          aim, max_iterations, damping, max_step, stopped_q, stopped_tool,
                          stopped, last_q):
    """
    Iterate damped least squares on the tool point and the approach axis from ``seed``.

    The roll about the approach axis is free (dropped from the angular rows); the approach
    is pulled only to ``aim`` [rad] inside the cone. Where the approach is within ``aim``
    and the tool within ``levels[k]`` [m] of the target, iterate k's state is kept in
    ``stopped_q[k]``, ``stopped_tool[k]`` (position, approach), ``stopped[k]``; the run
    stops once ``levels[0]`` (the tightest) is met. ``last_q``: the last iterate.
    """
    count = len(seed)
    q = seed.copy()
    _limited(q, low, high, wraps)
    jacobian, task = np.empty((6, count)), np.empty((6, count))
    error = np.empty(6)
    for _ in range(max_iterations):
        position, approach = _tool_and_jacobian(placements, axes, revolute, last_T_tool,
                                                approach_axis, base_T_mount, q, jacobian)
        position_error = target - position
        cosine = min(max(approach @ direction, -1.0), 1.0)
        angle = math.acos(cosine)
        if angle <= aim + 1e-9:
            distance = math.sqrt(position_error @ position_error)
            for k in range(len(levels)):
                if not stopped[k] and distance <= levels[k]:
                    stopped[k] = True
                    stopped_q[k] = q
                    stopped_tool[k, 0] = position
                    stopped_tool[k, 1] = approach
            if stopped[0]:
                break
        ax, ay, az = approach[0], approach[1], approach[2]
        dx, dy, dz = direction[0], direction[1], direction[2]
        axis = np.array([ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx])
        norm = math.sqrt(axis @ axis)
        if angle > aim and norm > 1e-9:
            rotation_error = axis / norm * (angle - aim)
        elif angle > aim:     # opposite: any axis across the approach
            rotation_error = np.array([0.0, az, -ay])               # approach x (1, 0, 0)
            if math.sqrt(rotation_error @ rotation_error) < 1e-6:
                rotation_error = np.array([-az, 0.0, ax])           # approach x (0, 1, 0)
            rotation_error *= angle / math.sqrt(rotation_error @ rotation_error)
        else:
            rotation_error = np.zeros(3)
        # The roll about the approach axis is free: drop it from the angular rows.
        free_roll = np.eye(3) - np.outer(approach, approach)
        task[:3] = jacobian[:3]
        task[3:] = free_roll @ jacobian[3:]
        error[:3], error[3:] = position_error, rotation_error
        step = task.T @ np.linalg.solve(task @ task.T + damping * np.eye(6), error)
        largest = np.abs(step).max()
        if largest > max_step:
            step *= max_step / largest
        q = q + step
        _limited(q, low, high, wraps)
    last_q[:] = q
