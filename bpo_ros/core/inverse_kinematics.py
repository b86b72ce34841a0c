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
    Rigid transforms as their (3, 4) rows, multiplied out element by element: numba's
    4 x 4 matrix products and per-joint arrays cost most of an iteration.
    """
    count = len(q)
    pose, joint = np.empty((3, 4)), np.empty((3, 4))
    origins, turned = np.empty((count, 3)), np.empty((count, 3))
    for i in range(3):
        for j in range(4):
            pose[i, j] = base_T_mount[i, j]
    for k in range(count):
        _compose(pose, placements[k], joint)         # the joint's frame at q = 0
        x, y, z = axes[k, 0], axes[k, 1], axes[k, 2]
        for i in range(3):
            origins[k, i] = joint[i, 3]
            turned[k, i] = joint[i, 0] * x + joint[i, 1] * y + joint[i, 2] * z
        if revolute[k]:
            # Rodrigues: I + sin K + (1 - cos) K^2 = cos I + sin K + (1 - cos) axis axis^T.
            cosine, sine = math.cos(q[k]), math.sin(q[k])
            versine = 1.0 - cosine
            r00, r01, r02 = (cosine + versine * x * x, versine * x * y - sine * z,
                             versine * x * z + sine * y)
            r10, r11, r12 = (versine * y * x + sine * z, cosine + versine * y * y,
                             versine * y * z - sine * x)
            r20, r21, r22 = (versine * z * x - sine * y, versine * z * y + sine * x,
                             cosine + versine * z * z)
            for i in range(3):
                a0, a1, a2 = joint[i, 0], joint[i, 1], joint[i, 2]
                pose[i, 0] = a0 * r00 + a1 * r10 + a2 * r20
                pose[i, 1] = a0 * r01 + a1 * r11 + a2 * r21
                pose[i, 2] = a0 * r02 + a1 * r12 + a2 * r22
                pose[i, 3] = joint[i, 3]
        else:
            for i in range(3):
                for j in range(3):
                    pose[i, j] = joint[i, j]
                pose[i, 3] = joint[i, 3] + q[k] * turned[k, i]
    point, approach = np.empty(3), np.empty(3)
    for i in range(3):
        point[i] = pose[i, 0] * last_T_tool[0, 3] + pose[i, 1] * last_T_tool[1, 3] + \
            pose[i, 2] * last_T_tool[2, 3] + pose[i, 3]
    for i in range(3):
        total = 0.0
        for j in range(3):
            tool_ij = pose[i, 0] * last_T_tool[0, j] + pose[i, 1] * last_T_tool[1, j] + \
                pose[i, 2] * last_T_tool[2, j]
            total += tool_ij * approach_axis[j]
        approach[i] = total
    for k in range(count):
        ax, ay, az = turned[k, 0], turned[k, 1], turned[k, 2]
        if revolute[k]:
            lx, ly, lz = point[0] - origins[k, 0], point[1] - origins[k, 1], \
                point[2] - origins[k, 2]
            jacobian[0, k] = ay * lz - az * ly
            jacobian[1, k] = az * lx - ax * lz
            jacobian[2, k] = ax * ly - ay * lx
            jacobian[3, k], jacobian[4, k], jacobian[5, k] = ax, ay, az
        else:
            jacobian[0, k], jacobian[1, k], jacobian[2, k] = ax, ay, az
            jacobian[3, k] = jacobian[4, k] = jacobian[5, k] = 0.0
    return point, approach


@numba.njit(nogil=True, cache=True, inline='always')
def _compose(a, b, out):
    """Set ``out`` (3, 4): the rigid transform ``a`` (3, 4 rows) times ``b`` (4 x 4)."""
    for i in range(3):
        for j in range(4):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]
        out[i, 3] += a[i, 3]


@numba.njit(nogil=True, cache=True, inline='always')
def _damped_step(task, error, damping, normal, factor, solved):
    """
    Return ``task^T (task task^T + damping I)^-1 error``, by Cholesky of the 6 x 6 matrix.

    The matrix is symmetric positive definite (damping > 0); ``normal``, ``factor`` (6, 6)
    and ``solved`` (6,) are scratch space. Element by element: numba's small matrix
    products and LAPACK's solve cost more than the arithmetic.
    """
    count = task.shape[1]
    for i in range(6):
        for j in range(i + 1):
            total = 0.0
            for k in range(count):
                total += task[i, k] * task[j, k]
            normal[i, j] = total + (damping if i == j else 0.0)
    for i in range(6):
        for j in range(i + 1):
            total = normal[i, j]
            for k in range(j):
                total -= factor[i, k] * factor[j, k]
            if i == j:
                factor[i, i] = math.sqrt(total)
            else:
                factor[i, j] = total / factor[j, j]
    for i in range(6):                               # forward: L z = error
        total = error[i]
        for k in range(i):
            total -= factor[i, k] * solved[k]
        solved[i] = total / factor[i, i]
    for i in range(5, -1, -1):                       # back: L^T y = z
        total = solved[i]
        for k in range(i + 1, 6):
            total -= factor[k, i] * solved[k]
        solved[i] = total / factor[i, i]
    step = np.empty(count)
    for k in range(count):
        total = 0.0
        for i in range(6):
            total += task[i, k] * solved[i]
        step[k] = total
    return step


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
    error, solved = np.empty(6), np.empty(6)
    normal, factor = np.empty((6, 6)), np.empty((6, 6))
    for _ in range(max_iterations):
        position, approach = _tool_and_jacobian(placements, axes, revolute, last_T_tool,
                                                approach_axis, base_T_mount, q, jacobian)
        ex, ey, ez = target[0] - position[0], target[1] - position[1], \
            target[2] - position[2]
        ax, ay, az = approach[0], approach[1], approach[2]
        dx, dy, dz = direction[0], direction[1], direction[2]
        cosine = min(max(ax * dx + ay * dy + az * dz, -1.0), 1.0)
        angle = math.acos(cosine)
        if angle <= aim + 1e-9:
            distance = math.sqrt(ex * ex + ey * ey + ez * ez)
            for k in range(len(levels)):
                if not stopped[k] and distance <= levels[k]:
                    stopped[k] = True
                    stopped_q[k] = q
                    stopped_tool[k, 0] = position
                    stopped_tool[k, 1] = approach
            if stopped[0]:
                break
        rx, ry, rz = ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx
        norm = math.sqrt(rx * rx + ry * ry + rz * rz)
        if angle > aim and norm > 1e-9:
            scale = (angle - aim) / norm
        elif angle > aim:     # opposite: any axis across the approach
            rx, ry, rz = 0.0, az, -ay                                # approach x (1, 0, 0)
            if math.sqrt(rx * rx + ry * ry + rz * rz) < 1e-6:
                rx, ry, rz = -az, 0.0, ax                            # approach x (0, 1, 0)
            scale = angle / math.sqrt(rx * rx + ry * ry + rz * rz)
        else:
            scale = 0.0
        error[0], error[1], error[2] = ex, ey, ez
        error[3], error[4], error[5] = rx * scale, ry * scale, rz * scale
        # The roll about the approach axis is free: drop it from the angular rows.
        for k in range(count):
            task[0, k], task[1, k], task[2, k] = jacobian[0, k], jacobian[1, k], jacobian[2, k]
            along = ax * jacobian[3, k] + ay * jacobian[4, k] + az * jacobian[5, k]
            task[3, k] = jacobian[3, k] - ax * along
            task[4, k] = jacobian[4, k] - ay * along
            task[5, k] = jacobian[5, k] - az * along
        step = _damped_step(task, error, damping, normal, factor, solved)
        largest = 0.0
        for k in range(count):
            largest = max(largest, abs(step[k]))
        if largest > max_step:
            step *= max_step / largest
        q = q + step
        _limited(q, low, high, wraps)
    last_q[:] = q
