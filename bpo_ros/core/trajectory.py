"""
From tool waypoints to a joint trajectory the arm's controller can follow.

:func:`solve_path_ik` solves every waypoint of a :class:`~bpo_ros.core.coverage_path.
CoveragePath` with :class:`~bpo_ros.core.inverse_kinematics.DiscIk` at the base pose
actually reached: a strip starts from the map's configuration of its disc and continues
from the previous waypoint's solution, and a waypoint whose solution would jump is
dropped, so no kept strip jumps. :func:`build_arm_trajectory` turns the solutions into
one trajectory: a joint-space approach, then for each strip a straight descent along the
normal, the sweep, a straight retract, and a joint-space transfer to the next strip, each
segment time-parameterised with TOPP-RA (toppra) within the URDF's velocity limits, an
acceleration limit, and, from the first descent to the last retract, the tool's speed and
acceleration along its path (the time model of :func:`~bpo_ros.core.coverage_path.
cleaning_time_s`). :func:`joint_move` is the plain point-to-point move (lift, stowing).
"""

from dataclasses import dataclass
import functools
import logging
import math

from bpo_ros.core.coverage_path import CoveragePath, CoveragePathOptions, motion_time_s
from bpo_ros.core.coverage_path import plan_coverage_path
from bpo_ros.core.errors import check_number, InputError
from bpo_ros.core.inverse_kinematics import DiscIk, IkOptions
from bpo_ros.core.reachability import world_T_base
import numpy as np
import pinocchio as pin
import toppra
import toppra.algorithm
import toppra.constraint

# toppra logs each parameterisation at INFO and a failure as a warning; the failure is
# raised here with more context.
logging.getLogger('toppra').setLevel(logging.ERROR)


@dataclass(frozen=True)
class TrajectoryOptions:
    """IK and timing of coverage trajectories."""

    #: Tool speed along contact strips and transfers [m/s] (the robot's
    #: arm_cartesian_speed_mps).
    cartesian_speed_mps: float = 0.1
    #: Acceleration limit of every arm joint [rad/s^2] (URDFs carry none).
    max_joint_acceleration_radps2: float = 2.0
    #: Share of the URDF velocity limits used [-].
    velocity_scale: float = 1.0
    #: Larger change of any joint between neighbouring waypoints counts as a jump [rad].
    max_joint_step_rad: float = 0.35
    #: Spacing of the output samples [s].
    sample_period_s: float = 0.05
    #: IK acceptance: largest tool position error [m].
    position_tolerance_m: float = 0.005
    #: IK acceptance: largest angle between the tool's approach and -normal [deg].
    approach_cone_deg: float = 20.0

    def __post_init__(self):
        check_number('cartesian_speed_mps', self.cartesian_speed_mps, 1e-3, 5.0)
        check_number('max_joint_acceleration_radps2', self.max_joint_acceleration_radps2,
                     1e-3, 100.0)
        check_number('velocity_scale', self.velocity_scale, 1e-3, 1.0)
        check_number('max_joint_step_rad', self.max_joint_step_rad, 1e-3, math.pi)
        check_number('sample_period_s', self.sample_period_s, 1e-3, 1.0)
        check_number('position_tolerance_m', self.position_tolerance_m, 1e-4, 0.1)
        check_number('approach_cone_deg', self.approach_cone_deg, 0.1, 90.0)


@dataclass(frozen=True)
class PathSolution:
    """Arm joints for each waypoint of a coverage path."""

    #: (W, n) arm joint values per waypoint [rad]; NaN rows where not reachable.
    q: np.ndarray
    #: (W,) bool: the waypoint has a solution that continues its strip without a jump.
    reachable: np.ndarray


@dataclass(frozen=True)
class ArmTrajectory:
    """A sampled joint trajectory, at rest at both ends, with its coverage bookkeeping."""

    joint_names: tuple[str, ...]
    #: (T,) sample times from the start [s]: 0 first, strictly increasing.
    times_s: np.ndarray
    #: (T, n) joint positions [rad or m], velocities, accelerations.
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    #: (T,) contact (cleaning) path length swept when sample t is reached [m].
    contact_length_m: np.ndarray
    #: (K,) indices into the coverage path of the waypoints the trajectory passes through.
    waypoint_indices: np.ndarray
    #: (K,) when each of them is reached [s].
    waypoint_times_s: np.ndarray
    #: When the tool reaches the first and leaves the last contact waypoint [s].
    cleaning_start_s: float
    cleaning_end_s: float

    @property
    def duration_s(self) -> float:
        """Time from the first sample to the last [s]."""
        return float(self.times_s[-1] - self.times_s[0])

    def position_at(self, t_s) -> np.ndarray:
        """
        Return the positions at time(s) ``t_s`` [s], linearly interpolated.

        Before the start and after the end the first and last positions hold.

        :returns: (n,) for a scalar time, (N, n) for N times.
        """
        times = np.asarray(t_s, dtype=float)
        flat = np.atleast_1d(times)
        positions = np.column_stack([np.interp(flat, self.times_s, column)
                                     for column in self.positions.T])
        return positions[0] if times.ndim == 0 else positions


class _Ik:
    """
    DiscIk at one base pose and lift, with targets in the planning frame.

    Solutions are polished to a fifth of the tolerance (the solver stops at half of what
    it is asked), so that the tool's path between waypoints is smooth; where that fails,
    the tolerance itself is accepted.
    """

    def __init__(self, robot, base_pose, lift_m: float, options: TrajectoryOptions):
        pose = np.asarray(base_pose, dtype=float).reshape(-1)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise InputError(f'base_pose = {base_pose!r}; expected finite (x, y, yaw)')
        self.base_T_world = np.linalg.inv(world_T_base(pose)[0])
        tolerance, cone = options.position_tolerance_m, options.approach_cone_deg
        self._solver = DiscIk(robot, lift_m, IkOptions(position_tolerance_m=0.2 * tolerance,
                                                       approach_cone_deg=cone))
        self._tolerances = (0.2 * tolerance, tolerance)
        self.low, self.high = robot.arm_joint_limits[:, 0], robot.arm_joint_limits[:, 1]
        # Revolute joints with a turn or more of travel: the same pose a turn apart.
        revolute = np.array([robot.model.joints[robot.model.getJointId(j)].shortname()
                             .startswith('JointModelR') for j in robot.arm_joints])
        self.wraps = revolute & (self.high - self.low >= 2.0 * math.pi - 1e-9)

    def to_base(self, positions: np.ndarray, normals: np.ndarray):
        rotation, offset = self.base_T_world[:3, :3], self.base_T_world[:3, 3]
        return positions @ rotation.T + offset, -(normals @ rotation.T)

    def solve(self, target: np.ndarray, direction: np.ndarray, seed: np.ndarray):
        """Return arm joints for a target (base frame) from one seed, or None; turns near it."""
        # Fine first, else the tolerance itself: one run of the solver answers both.
        solution = self._solver.solve_tiers(target, direction, seed, self._tolerances)
        return None if solution is None else self.nearest_turn(solution.arm_q, seed)

    def strip_turns(self, q_strip: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """Shift a strip's freely turning joints by whole turns to start near ``reference``."""
        turns = np.round((reference - q_strip[0]) / (2.0 * math.pi))
        shifted = q_strip + 2.0 * math.pi * turns
        inside = np.all((shifted >= self.low - 1e-9) & (shifted <= self.high + 1e-9), axis=0)
        return np.where(self.wraps & inside, shifted, q_strip)

    def nearest_turn(self, q: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """Shift joints that turn freely by whole turns towards ``reference``, within limits."""
        turns = np.round((reference - q) / (2.0 * math.pi))
        shifted = q + 2.0 * math.pi * turns
        inside = (shifted >= self.low - 1e-9) & (shifted <= self.high + 1e-9)
        return np.where(self.wraps & inside, shifted, q)


def solve_path_ik(robot, base_pose, lift_m: float, path: CoveragePath, seeds: np.ndarray,
                  options: TrajectoryOptions = TrajectoryOptions()) -> PathSolution:
    """
    Solve the IK of every waypoint of ``path`` at a base pose and lift.

    The waypoints of a strip are solved in order, each seeded from the previous one's
    solution and then from its own seed ``seeds[w]``; a solution that differs from the
    previous waypoint's by more than ``max_joint_step_rad`` in any joint is not taken.
    Where neither seed gives one, the waypoint is dropped (``reachable`` False) and the
    strip goes on after it as a new run: a kept run never jumps.

    A run (the first waypoint of a strip, or the one after a dropped waypoint) starts from
    ``seeds[w]`` or from the last solution before it, whichever carries the run further,
    ties to the one nearer the last solution: the map's seeds of neighbouring strips may
    lie on other branches of the arm (shoulder, elbow, wrist), and each change of branch
    costs a long joint-space transfer. For the same reason the whole path is solved again
    from up to three strip seeds on other branches, unless the first solution reaches
    every waypoint without changing branch; the most waypoints, then the least joint
    change between runs, win. On the washbasin this avoided a shoulder flip that took
    25 s of a 100 s sweep.

    :param base_pose: x [m], y [m], yaw [rad] of base_link in the planning frame.
    :param lift_m: lift position [m].
    :param seeds: (W, n) per-waypoint seed, e.g. the map's configuration of the
        waypoint's disc; NaN rows: no seed of its own.
    """
    count, dof = len(path), len(robot.arm_joints)
    seeds = np.asarray(seeds, dtype=float)
    if seeds.shape != (count, dof):
        raise InputError(f'seeds has shape {seeds.shape}; expected ({count}, {dof}): one '
                         'arm configuration per waypoint')
    ik = _Ik(robot, base_pose, lift_m, options)
    targets, directions = ik.to_base(path.positions, path.normals)
    own_seed = np.all(np.isfinite(seeds), axis=1)

    # A run depends only on where it starts, where its strip ends and its first seed: the
    # branches below solve the same runs from the same map seeds again (half the IK work
    # of a sweep on the washbasin), so each is solved once.
    runs: dict[tuple[int, int, bytes], list[np.ndarray]] = {}

    def run_from(first: int, stop: int, start_seed: np.ndarray) -> list[np.ndarray]:
        """Solutions of waypoints first, first + 1, ... up to the first that fails."""
        key = (first, stop, np.asarray(start_seed, dtype=float).tobytes())
        if key not in runs:
            runs[key] = _run_from(first, stop, start_seed)
        return runs[key]

    def _run_from(first: int, stop: int, start_seed: np.ndarray) -> list[np.ndarray]:
        solution = ik.solve(targets[first], directions[first], start_seed)
        if solution is None:
            return []
        run = [solution]
        for w in range(first + 1, stop):
            previous, solution = run[-1], None
            for seed in [previous] + ([seeds[w]] if own_seed[w] else []):
                candidate = ik.solve(targets[w], directions[w], seed)
                if candidate is not None:
                    candidate = ik.nearest_turn(candidate, previous)
                    if np.max(np.abs(candidate - previous)) <= options.max_joint_step_rad:
                        solution = candidate
                        break
            if solution is None:
                break
            run.append(solution)
        return run

    def solve_all(branch: np.ndarray | None):
        """Solve every run, the first one also from ``branch``; return q and the jumps [rad]."""
        q = np.full((count, dof), np.nan)
        last, jumps = branch, []
        for strip in path.strip_slices():
            w = strip.start
            while w < strip.stop:
                best, best_key = [], None
                for start_seed in ([seeds[w]] if own_seed[w] else []) + \
                        ([last] if last is not None else []):
                    run = run_from(w, strip.stop, start_seed)
                    if not run:
                        continue
                    jump = 0.0 if last is None else \
                        float(np.max(np.abs(ik.nearest_turn(run[0], last) - last)))
                    key = (-len(run), jump)
                    if best_key is None or key < best_key:
                        best, best_key = run, key
                if best:
                    q[w:w + len(best)] = best
                    if w > 0 and np.isfinite(q[:w]).any():
                        jumps.append(best_key[1])
                    last = best[-1]
                # The waypoint after a run failed: dropped, so that the run ends there.
                w += len(best) + 1
        return q, np.array(jumps)

    # One branch of the arm throughout is best where it reaches everything: the path is
    # solved from its first waypoint's seed, and again from the first few seeds of other
    # strips that lie on other branches (until one reaches every waypoint without changing
    # branch); the most waypoints, then the least jumping, win.
    firsts = np.flatnonzero(path.strip_starts & own_seed)
    branches = [None]
    for w in firsts[1:]:
        if len(branches) > _BRANCHES:
            break
        if all(np.max(np.abs(ik.nearest_turn(seeds[w], other) - other)) > _BRANCH_CHANGE_RAD
               for other in [seeds[firsts[0]]] + branches[1:]):
            branches.append(seeds[w])
    q, best_key = None, None
    for branch in branches:
        candidate, jumps = solve_all(branch)
        reached = int(np.all(np.isfinite(candidate), axis=1).sum())
        key = (-reached, float(jumps.sum()))
        if best_key is None or key < best_key:
            q, best_key = candidate, key
        if reached == count and np.all(jumps <= _BRANCH_CHANGE_RAD):
            break
    return PathSolution(q, np.all(np.isfinite(q), axis=1))


@dataclass
class _Segment:
    """One rest-to-rest piece of the trajectory, before sampling."""

    #: Local time -> (positions, velocities, accelerations, path parameter).
    evaluate: object
    duration_s: float
    #: Local times that must be samples (waypoint instants).
    marks_s: np.ndarray
    #: Contact length at the segment's start [m]; per-sample growth if ``contact``.
    contact_offset_m: float
    contact: bool


def _trapezoid(start: np.ndarray, goal: np.ndarray, velocity_limits: np.ndarray,
               acceleration_limits: np.ndarray) -> _Segment:
    """Move along the straight joint line from rest to rest, time-optimal within box limits."""
    delta = goal - start
    moving = np.abs(delta) > 1e-12
    if not moving.any():
        return None
    speed = float(np.min(velocity_limits[moving] / np.abs(delta[moving])))
    acceleration = float(np.min(acceleration_limits[moving] / np.abs(delta[moving])))
    duration = float(motion_time_s(1.0, speed, acceleration))
    ramp_s = min(speed / acceleration, 0.5 * duration)
    peak = acceleration * ramp_s

    def evaluate(t):
        t = np.clip(t, 0.0, duration)
        rising, falling = t < ramp_s, t > duration - ramp_s
        late = duration - t
        s = np.where(rising, 0.5 * acceleration * t ** 2,
                     np.where(falling, 1.0 - 0.5 * acceleration * late ** 2,
                              0.5 * acceleration * ramp_s ** 2 + peak * (t - ramp_s)))
        sd = np.where(rising, acceleration * t, np.where(falling, acceleration * late, peak))
        sdd = np.where(rising, acceleration, np.where(falling, -acceleration, 0.0))
        return (start + s[:, None] * delta, sd[:, None] * delta, sdd[:, None] * delta, s)

    return _Segment(evaluate, duration, np.zeros(0), 0.0, False)


@functools.lru_cache(maxsize=16)
def _constraints(velocity: tuple, acceleration: tuple) -> list:
    """
    Return toppra's joint velocity and acceleration constraints for these limits.

    Made once per set of limits: building them formats every limit into a description
    string, which cost as much as solving the segment (a sweep has 40 segments or more);
    the constraints hold no state of a path.
    """
    velocity, acceleration = np.array(velocity), np.array(acceleration)
    return [
        toppra.constraint.JointVelocityConstraint(np.column_stack([-velocity, velocity])),
        toppra.constraint.JointAccelerationConstraint(
            np.column_stack([-acceleration, acceleration]),
            discretization_scheme=toppra.constraint.DiscretizationType.Interpolation)]


def _toppra_segment(knots: np.ndarray, ss: np.ndarray, tool_m: np.ndarray,
                    velocity_limits: np.ndarray, acceleration_limits: np.ndarray,
                    tool_speed_mps: float, tool_acceleration_mps2: float) -> _Segment:
    """
    Time-optimal rest-to-rest motion along a joint spline through ``knots`` at ``ss``.

    The tool's path length at the knots (``tool_m``) rides along as one more coordinate
    of the path, limited to the tool's speed and acceleration: TOPP-RA then keeps the
    tool's Cartesian speed as it keeps the joints' limits. Limits are enforced at the grid
    points; a final uniform slow-down covers what the grid misses in between.
    """
    path = toppra.SplineInterpolator(ss, np.column_stack([knots, tool_m]))
    grid = np.sort(np.concatenate([ss, 0.5 * (ss[1:] + ss[:-1])]))
    velocity = np.append(velocity_limits, tool_speed_mps)
    acceleration = np.append(acceleration_limits, tool_acceleration_mps2)
    constraints = _constraints(tuple(velocity.tolist()), tuple(acceleration.tolist()))
    solver = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid,
                                     solver_wrapper='seidel')
    _, sd, _ = solver.compute_parameterization(0.0, 0.0)
    if sd is None or not np.all(np.isfinite(sd)):
        raise InputError(f'toppra found no parameterisation of a {len(knots)}-knot segment '
                         f'({solver.problem_data.return_code}); the path may pass a '
                         'singularity')
    sd = np.maximum(np.asarray(sd, dtype=float), 0.0)
    step = np.diff(grid)

    def timing(sd):
        mean = np.maximum(0.5 * (sd[1:] + sd[:-1]), 1e-12)
        return np.concatenate([[0.0], np.cumsum(step / mean)]), \
            (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * step)

    def evaluate_with(sd, times, t):
        # Constant path acceleration between grid points, as toppra's ParametrizeConstAccel.
        t = np.clip(np.asarray(t, dtype=float), 0.0, times[-1])
        times_sd, accel = times, timing(sd)[1]
        i = np.clip(np.searchsorted(times_sd, t, side='right') - 1, 0, len(step) - 1)
        dt = t - times_sd[i]
        s = np.clip(grid[i] + sd[i] * dt + 0.5 * accel[i] * dt ** 2, grid[i], grid[i + 1])
        s_dot = np.maximum(sd[i] + accel[i] * dt, 0.0)
        first, second = path(s, 1), path(s, 2)
        return (path(s)[:, :-1], (first * s_dot[:, None])[:, :-1],
                (second * s_dot[:, None] ** 2 + first * accel[i][:, None])[:, :-1],
                s, first[:, -1] * s_dot, (second[:, -1] * s_dot ** 2 + first[:, -1] * accel[i]))

    times, _ = timing(sd)
    # Eight checks per grid interval: worst velocity and acceleration against the limits.
    probe = (times[:-1, None] + np.linspace(0.0, 1.0, 9)[None, :] * np.diff(times)[:, None])
    _, v, a, _, tool_v, tool_a = evaluate_with(sd, times, probe.ravel())
    over_v = max(float(np.max(np.abs(v) / velocity_limits)), float(np.max(np.abs(tool_v))) /
                 tool_speed_mps)
    over_a = max(float(np.max(np.abs(a) / acceleration_limits)),
                 float(np.max(np.abs(tool_a))) / tool_acceleration_mps2)
    slow = max(1.0, over_v, math.sqrt(over_a)) * (1.0 + 1e-6)
    sd = sd / slow
    times, _ = timing(sd)
    knot_times = times[::2]

    def evaluate(t):
        positions, velocities, accelerations, s, _, _ = evaluate_with(sd, times, t)
        return positions, velocities, accelerations, s

    segment = _Segment(evaluate, float(times[-1]), knot_times, 0.0, False)
    return segment


class _Kinematics:
    """Tool positions of arm configurations (one pinocchio data, reused)."""

    def __init__(self, robot, lift_m: float):
        self.robot, self.lift_m = robot, float(lift_m)
        self._data = robot.model.createData()
        self._tool = robot.model.getFrameId(robot.tool_link)

    def tool_positions(self, q: np.ndarray) -> np.ndarray:
        out = np.zeros((len(q), 3))
        for row, arm_q in enumerate(q):
            pin.framesForwardKinematics(self.robot.model, self._data,
                                        self.robot.configuration(arm_q, self.lift_m))
            out[row] = self._data.oMf[self._tool].translation
        return out

    def tool_length(self, q: np.ndarray) -> np.ndarray:
        """Cumulative chord length of the tool through configurations ``q`` [m]."""
        points = self.tool_positions(q)
        chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(chords)])


def _line_knots(start: np.ndarray, goal: np.ndarray, step_rad: float) -> np.ndarray:
    """Knots on the straight joint line from start to goal, at most ``step_rad`` apart."""
    pieces = max(1, math.ceil(float(np.max(np.abs(goal - start))) / step_rad))
    return start + np.linspace(0.0, 1.0, pieces + 1)[:, None] * (goal - start)


def _hover(ik: _Ik, position, normal, q_contact, height_m: float, step_m: float,
           max_step_rad: float) -> list[np.ndarray]:
    """
    IK along the normal from a contact waypoint up to ``height_m`` above it.

    :returns: configurations from just above the contact to the top (each seeded from the
        one below); it stops early where IK fails or would jump.
    """
    pieces = max(1, math.ceil(height_m / step_m - 1e-9)) if height_m > 0 else 0
    out, previous = [], q_contact
    for k in range(1, pieces + 1):
        target, direction = ik.to_base((position + normal * height_m * k / pieces)[None],
                                       normal[None])
        q = ik.solve(target[0], direction[0], previous)
        if q is None or np.max(np.abs(q - previous)) > max_step_rad:
            break
        out.append(q)
        previous = q
    return out


#: Other branches of the arm tried for a whole path (besides its first waypoint's seed),
#: and the joint change [rad] that counts as a change of branch.
_BRANCHES = 3
_BRANCH_CHANGE_RAD = 1.0
#: Knot spacing of the straight moves along the normal [m] and of joint-space moves [rad].
_HOVER_STEP_M = 0.01
_JOINT_KNOT_RAD = 0.05


def build_arm_trajectory(robot, base_pose, lift_m: float, path: CoveragePath,
                         solution: PathSolution, start_q: np.ndarray,
                         options: TrajectoryOptions = TrajectoryOptions()) -> ArmTrajectory:
    """
    Build the arm trajectory that sweeps the reachable part of ``path``.

    From ``start_q``: a joint-space approach to ``path.options.transfer_clearance_m``
    above the first kept waypoint, a straight descent along the normal, the sweep of the
    strip, a straight retract, a joint-space transfer above the next strip, ... and a
    retract after the last strip. Waypoints ``solution`` could not reach split their
    strips. Each segment starts and ends at rest and is time-parameterised with toppra
    within the URDF's velocity limits (times ``velocity_scale``) and
    ``max_joint_acceleration_radps2``; from the first descent to the last retract also
    within ``cartesian_speed_mps`` and ``path.options.acceleration_mps2`` along the tool's
    path. The segments are sampled every ``sample_period_s``, each segment's ends and each
    waypoint's instant exactly.

    :param start_q: (n,) the arm's joints now [rad].
    :raises InputError: no waypoint is reachable, or inputs of the wrong shape.
    """
    dof = len(robot.arm_joints)
    start_q = np.asarray(start_q, dtype=float).reshape(-1)
    if start_q.shape != (dof,) or not np.all(np.isfinite(start_q)):
        raise InputError(f'start_q = {start_q.tolist()}; expected {dof} finite joint values')
    reachable = np.asarray(solution.reachable, dtype=bool)
    if reachable.shape != (len(path),) or solution.q.shape != (len(path), dof):
        raise InputError(f'solution for {reachable.shape} waypoints, joints '
                         f'{solution.q.shape}; the path has {len(path)} waypoints')
    kept = np.flatnonzero(reachable)
    if not len(kept):
        raise InputError(f'no waypoint of the {len(path)}-waypoint path is reachable from '
                         f'base pose {np.round(np.asarray(base_pose, float), 3).tolist()} '
                         f'at lift {lift_m} m')
    swept = path.subset(reachable)
    q_kept = solution.q[kept]
    ik = _Ik(robot, base_pose, lift_m, options)
    kinematics = _Kinematics(robot, lift_m)
    velocity_limits = robot.arm_joint_velocity_limits * options.velocity_scale
    acceleration_limits = np.full(dof, options.max_joint_acceleration_radps2)
    tool_speed, tool_acceleration = options.cartesian_speed_mps, path.options.acceleration_mps2
    clearance = path.options.transfer_clearance_m

    def tool_move(knots, ss=None):
        if ss is None:
            ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(knots, axis=0),
                                                                 axis=1))])
        if ss[-1] < 1e-12:
            return None
        return _toppra_segment(knots, ss, kinematics.tool_length(knots), velocity_limits,
                               acceleration_limits, tool_speed, tool_acceleration)

    segments, marks = [], []        # marks: (segment, local time, kept waypoint index)
    contact = 0.0

    def add(segment, sweeping=False):
        if segment is not None:
            segment.contact_offset_m, segment.contact = contact, sweeping
            segments.append(segment)
        return segment

    here = start_q
    lengths = swept.segment_lengths
    for number, strip in enumerate(swept.strip_slices()):
        rows = np.arange(strip.start, strip.stop)
        q_strip = ik.strip_turns(q_kept[rows], here)
        first, last = rows[0], rows[-1]
        above_in = _hover(ik, swept.positions[first], swept.normals[first], q_strip[0],
                          clearance, _HOVER_STEP_M, options.max_joint_step_rad)
        above_out = _hover(ik, swept.positions[last], swept.normals[last], q_strip[-1],
                           clearance, _HOVER_STEP_M, options.max_joint_step_rad)
        top_in = above_in[-1] if above_in else q_strip[0]
        if number == 0:
            add(_trapezoid(here, top_in, velocity_limits, acceleration_limits))
        else:
            add(tool_move(_line_knots(here, top_in, _JOINT_KNOT_RAD)))
        if above_in:
            add(tool_move(np.vstack([above_in[::-1], q_strip[:1]])))
        if len(rows) > 1:
            ss = np.cumsum(lengths[rows])
            sweep = add(tool_move(q_strip, ss), sweeping=True)
            marks += [(len(segments) - 1, t, w) for t, w in zip(sweep.marks_s, rows)]
            contact += float(ss[-1])
        else:
            marks.append((len(segments) - 1, segments[-1].duration_s, first) if segments
                         else (-1, 0.0, first))
        if above_out:
            add(tool_move(np.vstack([q_strip[-1:], above_out])))
        here = above_out[-1] if above_out else q_strip[-1]
    return _sample(tuple(robot.arm_joints), segments, marks, kept, start_q,
                   options.sample_period_s)


def _sample(joint_names, segments, marks, kept, start_q, period_s: float) -> ArmTrajectory:
    """Concatenate rest-to-rest segments and sample them (ends and marks exactly)."""
    offsets = np.concatenate([[0.0], np.cumsum([s.duration_s for s in segments])])
    times, positions, velocities, accelerations, contact = [], [], [], [], []
    for number, segment in enumerate(segments):
        own = np.array([t for j, t, _ in marks if j == number])
        local = _sample_times(segment.duration_s, own, period_s)
        if number:
            local = local[1:]       # the previous segment's end, at rest at the same place
        q, qd, qdd, s = segment.evaluate(local)
        qd[local >= segment.duration_s] = 0.0
        qdd[local >= segment.duration_s] = 0.0
        times.append(offsets[number] + local)
        positions.append(q)
        velocities.append(qd)
        accelerations.append(qdd)
        contact.append(segment.contact_offset_m + (s if segment.contact else np.zeros(len(s))))
    if not segments:
        # Already above the only waypoint: hold there.
        times = [np.array([0.0, period_s])]
        positions = [np.stack([start_q, start_q])]
        velocities = accelerations = [np.zeros((2, len(start_q)))]
        contact = [np.zeros(2)]
    times = np.concatenate(times)
    velocities = np.concatenate(velocities)
    accelerations = np.concatenate(accelerations)
    velocities[0] = velocities[-1] = 0.0
    accelerations[0] = accelerations[-1] = 0.0
    contact = np.concatenate(contact)
    waypoint_times = np.array([offsets[j] + t if j >= 0 else 0.0 for j, t, _ in marks])
    indices = kept[np.array([w for _, _, w in marks], dtype=np.int64)]
    start_s, end_s = (float(waypoint_times[0]), float(waypoint_times[-1])) if len(marks) \
        else (0.0, 0.0)
    return ArmTrajectory(joint_names, times, np.concatenate(positions), velocities,
                         accelerations, contact, indices, waypoint_times, start_s, end_s)


def _sample_times(duration_s: float, marks_s: np.ndarray, period_s: float) -> np.ndarray:
    """
    Sample a segment: every period, and its end and marks exactly.

    Regular samples closer than a tenth of the period to an exact one are left out.
    """
    required = np.unique(np.concatenate([[0.0, duration_s], marks_s]))
    regular = np.arange(period_s, duration_s, period_s)
    distance = np.min(np.abs(regular[:, None] - required[None, :]), axis=1) \
        if len(regular) else np.zeros(0)
    return np.union1d(required, regular[distance >= 0.1 * period_s])


def joint_move(joint_names, start, goal, velocity_limits, acceleration_limits,
               sample_period_s: float) -> ArmTrajectory:
    """
    Move the joints in a straight line from ``start`` to ``goal``, at rest at both ends.

    Time-optimal within the per-joint velocity and acceleration limits, all joints
    synchronised (trapezoidal profile along the line). No contact, no waypoints.

    :raises InputError: mismatched lengths, non-finite values, limits <= 0.
    """
    names = tuple(joint_names)
    start = np.asarray(start, dtype=float).reshape(-1)
    goal = np.asarray(goal, dtype=float).reshape(-1)
    velocity = np.asarray(velocity_limits, dtype=float).reshape(-1)
    acceleration = np.asarray(acceleration_limits, dtype=float).reshape(-1)
    for name, values in (('start', start), ('goal', goal), ('velocity_limits', velocity),
                         ('acceleration_limits', acceleration)):
        if values.shape != (len(names),) or not np.all(np.isfinite(values)):
            raise InputError(f'{name} = {values.tolist()}; expected {len(names)} finite '
                             f'values for {list(names)}')
    if np.any(velocity <= 0) or np.any(acceleration <= 0):
        raise InputError(f'limits must be > 0: velocity {velocity.tolist()}, acceleration '
                         f'{acceleration.tolist()}')
    check_number('sample_period_s', sample_period_s, 1e-3, 10.0)
    segment = _trapezoid(start, goal, velocity, acceleration)
    return _sample(names, [segment] if segment is not None else [], [], np.zeros(0, np.int64),
                   start, sample_period_s)


def split_at_rest(trajectory: ArmTrajectory, longest_s: float) -> list[ArmTrajectory]:
    """
    Cut a trajectory where it is at rest into pieces of at most ``longest_s`` where possible.

    A controller is better sent a long sweep piece by piece: a message of thousands of
    points takes long to serialise (the controller would start it late), and each piece
    starts and ends at rest, so sending the next one when the last has finished changes
    nothing but a pause. Each piece's times start at 0; waypoint times and the cleaning
    interval are its own; ``contact_length_m`` stays cumulative over the whole trajectory.
    A stretch longer than ``longest_s`` without rest stays whole.
    """
    times = trajectory.times_s
    at_rest = np.flatnonzero(np.all(trajectory.velocities == 0.0, axis=1))
    if times[-1] <= longest_s or len(at_rest) < 2 or at_rest[-1] != len(times) - 1:
        return [trajectory]
    cuts, previous = [0], 0
    for index in at_rest[1:]:
        if times[index] - times[cuts[-1]] > longest_s:
            cuts.append(previous if previous > cuts[-1] else index)
        previous = index
    if cuts[-1] != len(times) - 1:
        cuts.append(len(times) - 1)
    pieces = []
    for first, last in zip(cuts[:-1], cuts[1:]):
        offset = times[first]
        window = slice(first, last + 1)
        inside = (trajectory.waypoint_times_s >= offset - 1e-9) & \
            (trajectory.waypoint_times_s <= times[last] + 1e-9)
        # A waypoint on a cut belongs to the piece that reaches it.
        if pieces:
            inside &= trajectory.waypoint_times_s > offset + 1e-9
        start_s = min(max(trajectory.cleaning_start_s - offset, 0.0), times[last] - offset)
        end_s = min(max(trajectory.cleaning_end_s - offset, 0.0), times[last] - offset)
        pieces.append(ArmTrajectory(
            joint_names=trajectory.joint_names, times_s=times[window] - offset,
            positions=trajectory.positions[window], velocities=trajectory.velocities[window],
            accelerations=trajectory.accelerations[window],
            contact_length_m=trajectory.contact_length_m[window],
            waypoint_indices=trajectory.waypoint_indices[inside],
            waypoint_times_s=trajectory.waypoint_times_s[inside] - offset,
            cleaning_start_s=start_s, cleaning_end_s=end_s))
    return pieces


@dataclass(frozen=True)
class Sweep:
    """What a placement's arm sweeps: the path, its IK and its timed trajectory."""

    #: The coverage path over the discs the map reaches from the base pose.
    path: CoveragePath
    solution: PathSolution
    trajectory: ArmTrajectory


def plan_sweep(robot, reachability_map, centres, normals, radius_m: float, base_pose,
               lift_m: float, disc_indices, path_options: CoveragePathOptions,
               options: TrajectoryOptions, start_q=None, seed_poses=()) -> Sweep | None:
    """
    Plan the sweep of a placement's discs from a base pose: map, coverage path, IK, timing.

    The planner times its chosen plan with this and the execution replans with it at the
    pose actually reached, so planned and executed sweeps are the same computation.

    :param base_pose: x [m], y [m], yaw [rad] of base_link in the planning frame.
    :param disc_indices: the discs to sweep (indices into ``centres``).
    :param start_q: the arm's joints before the sweep [rad]; None = already over the
        first waypoint (no approach).
    :param seed_poses: other base poses whose map configurations seed the IK too (the
        execution passes the planned pose): a few centimetres move the map's seeds onto
        another branch of the arm, and near a singularity one branch sweeps twice as slowly
        as another. The sweep that reaches the most waypoints, then the fastest, is kept.
    :returns: None when the map reaches none of the discs or IK none of the waypoints.
    """
    discs = np.asarray(disc_indices, dtype=np.int64)
    if not len(discs):
        return None
    pose = np.asarray(base_pose, dtype=float)

    def map_seeds(at_pose) -> dict:
        answer = reachability_map.query(robot, np.asarray(at_pose, float)[None],
                                        centres[discs], normals[discs], lift_m)
        reachable = answer.reachable[0]
        if not reachable.any():
            return {}
        seeds = reachability_map.joint_configurations(answer.config_index[0, reachable],
                                                      answer.first_joint_rad[0, reachable])
        return dict(zip(discs[reachable].tolist(), seeds))

    seed_of = map_seeds(pose)
    if not seed_of:
        return None
    path = plan_coverage_path(centres, normals, radius_m, discs, path_options)
    usable = np.array([int(d) in seed_of for d in path.discs], dtype=bool)
    if not usable.any():
        return None
    path = path.subset(usable)
    best, best_key = None, None
    for seeds in [seed_of] + [{**seed_of, **map_seeds(other)} for other in seed_poses]:
        solution = solve_path_ik(robot, pose, lift_m, path,
                                 np.array([seeds[int(d)] for d in path.discs]), options)
        if not solution.reachable.any():
            continue
        first_q = solution.q[np.flatnonzero(solution.reachable)[0]]
        trajectory = build_arm_trajectory(robot, pose, lift_m, path, solution,
                                          first_q if start_q is None else start_q, options)
        key = (-int(solution.reachable.sum()),
               trajectory.cleaning_end_s - trajectory.cleaning_start_s)
        if best_key is None or key < best_key:
            best, best_key = Sweep(path=path, solution=solution, trajectory=trajectory), key
    return best
