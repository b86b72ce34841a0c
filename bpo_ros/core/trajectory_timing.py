"""
Time parameterisation: rest-to-rest joint motions, timed within their limits, and sampled.

:func:`toppra_segment` times a motion along a joint spline with TOPP-RA
(:mod:`~bpo_ros.core.topp_ra`) within joint velocity and acceleration limits and the
tool's speed and acceleration along its path; :func:`trapezoid` is the time-optimal
straight joint line (the approach and :func:`joint_move`: lift, stowing).
:func:`sample_segments` concatenates such :class:`Segment` pieces into one
:class:`~bpo_ros.core.trajectory_types.ArmTrajectory`, sampled every period and exactly at
each segment's ends and waypoint instants.
"""

from dataclasses import dataclass
import math

from bpo_ros.core.coverage_path import motion_time_s
from bpo_ros.core.errors import check_number, InputError
from bpo_ros.core.topp_ra import CubicPath, OK, path_speeds, STATUS_TEXT
from bpo_ros.core.trajectory_types import ArmTrajectory
import numpy as np
import pinocchio as pin


@dataclass
class Segment:
    """One rest-to-rest piece of the trajectory, before sampling."""

    #: Local time -> (positions, velocities, accelerations, path parameter).
    evaluate: object
    duration_s: float
    #: Local times that must be samples (waypoint instants).
    marks_s: np.ndarray
    #: Contact length at the segment's start [m]; per-sample growth if ``contact``.
    contact_offset_m: float
    contact: bool


def trapezoid(start: np.ndarray, goal: np.ndarray, velocity_limits: np.ndarray,
              acceleration_limits: np.ndarray) -> Segment:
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

    return Segment(evaluate, duration, np.zeros(0), 0.0, False)


def toppra_segment(knots: np.ndarray, ss: np.ndarray, tool_m: np.ndarray,
                   velocity_limits: np.ndarray, acceleration_limits: np.ndarray,
                   tool_speed_mps: float, tool_acceleration_mps2: float) -> Segment:
    """
    Time-optimal rest-to-rest motion along a joint spline through ``knots`` at ``ss``.

    The tool's path length at the knots (``tool_m``) rides along as one more coordinate
    of the path, limited to the tool's speed and acceleration: TOPP-RA then keeps the
    tool's Cartesian speed as it keeps the joints' limits. Limits are enforced at the grid
    points; a final uniform slow-down covers what the grid misses in between.
    """
    try:
        path = CubicPath(ss, np.column_stack([knots, tool_m]))
    except ValueError as error:
        raise InputError(f'a {len(knots)}-knot segment cannot be timed: {error} (path '
                         f'parameters {np.round(np.asarray(ss, dtype=float), 6).tolist()})') \
            from error
    grid = np.sort(np.concatenate([ss, 0.5 * (ss[1:] + ss[:-1])]))
    velocity = np.append(velocity_limits, tool_speed_mps).astype(float)
    acceleration = np.append(acceleration_limits, tool_acceleration_mps2).astype(float)
    _, first, second = path.derivatives(grid)
    sd, status = path_speeds(grid, first, second, velocity, acceleration)
    if status != OK or not np.all(np.isfinite(sd)):
        raise InputError(f'TOPP-RA found no parameterisation of a {len(knots)}-knot segment '
                         f'({STATUS_TEXT.get(status, status)}); the path may pass a '
                         'singularity')
    motion = _GridMotion(path, grid, np.maximum(sd, 0.0))
    motion = motion.slowed(_slow_down(motion, velocity, acceleration))

    def evaluate(t):
        positions, velocities, accelerations, s, _, _ = motion.evaluate(t)
        return positions, velocities, accelerations, s

    return Segment(evaluate, float(motion.times[-1]), motion.times[::2], 0.0, False)


class _GridMotion:
    """Motion along a path at path speeds ``sd`` on ``grid``, timed."""

    def __init__(self, path, grid: np.ndarray, sd: np.ndarray):
        self.path, self.grid, self.sd = path, grid, sd
        self.step = np.diff(grid)
        mean = np.maximum(0.5 * (sd[1:] + sd[:-1]), 1e-12)
        #: When each grid point is reached [s], and the path acceleration after it.
        self.times = np.concatenate([[0.0], np.cumsum(self.step / mean)])
        self.accel = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * self.step)

    def squared_speed(self, intervals: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Return sd^2 at path parameters ``s`` in grid intervals ``intervals``."""
        # Constant path acceleration within an interval: sd^2 is linear in s there.
        return np.maximum(self.sd[intervals] ** 2 +
                          2.0 * self.accel[intervals] * (s - self.grid[intervals]), 0.0)

    def slowed(self, factor: float) -> '_GridMotion':
        """Return the same motion with every path speed divided by ``factor``."""
        return _GridMotion(self.path, self.grid, self.sd / factor)

    def evaluate(self, t):
        """Return joints, their rates and the tool's path length, speed, acceleration at t."""
        # Constant path acceleration between grid points, as toppra's ParametrizeConstAccel.
        path, grid, sd, accel = self.path, self.grid, self.sd, self.accel
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.times[-1])
        i = np.clip(np.searchsorted(self.times, t, side='right') - 1, 0, len(self.step) - 1)
        dt = t - self.times[i]
        s = np.clip(grid[i] + sd[i] * dt + 0.5 * accel[i] * dt ** 2, grid[i], grid[i + 1])
        s_dot = np.maximum(sd[i] + accel[i] * dt, 0.0)
        positions, first, second = path.derivatives(s)
        return (positions[:, :-1], (first * s_dot[:, None])[:, :-1],
                (second * s_dot[:, None] ** 2 + first * accel[i][:, None])[:, :-1],
                s, first[:, -1] * s_dot, (second[:, -1] * s_dot ** 2 + first[:, -1] * accel[i]))


def _slow_down(motion: _GridMotion, velocity: np.ndarray, acceleration: np.ndarray) -> float:
    """
    Return the uniform slow-down (>= 1) that keeps every limit between grid points too.

    ``velocity``, ``acceleration``: each coordinate's limits, the tool's last.
    Exact, where probing at instants missed peaks (by up to 2 % of a limit): between two
    grid points the path acceleration u is constant, so ``x = sd^2`` is linear in s, and
    on one spline piece a coordinate's acceleration ``q'' x + q' u`` is a quadratic in s,
    largest at an end or at its vertex. Its velocity ``q' sd`` is largest at an end or
    where that acceleration is zero: at a root of the quadratic. Slowing every path speed
    by a factor k divides velocities by k and accelerations by k^2.
    """
    start, width, u = motion.grid[:-1], motion.step, motion.accel
    count, dof = len(width), len(velocity)
    # The acceleration's quadratic in t = (s - start) / width from t = 0, 1/2, 1.
    intervals = np.repeat(np.arange(count), 3)
    s = start[intervals] + np.tile([0.0, 0.5, 1.0], count) * width[intervals]
    x = motion.squared_speed(intervals, s).reshape(count, 3)
    _, first, second = motion.path.derivatives(s)
    first, second = first.reshape(count, 3, dof), second.reshape(count, 3, dof)
    a = second * x[:, :, None] + first * u[:, None, None]                    # (N, 3, d)
    a0, mid, a1 = a[:, 0], a[:, 1], a[:, 2]
    c2 = 2.0 * (a0 - 2.0 * mid + a1)
    c1 = a1 - a0 - c2
    curved = np.abs(c2) > 1e-12 * (np.abs(c1) + np.abs(a0) + 1e-300)
    with np.errstate(divide='ignore', invalid='ignore'):
        vertex = np.where(curved, np.clip(-c1 / (2.0 * c2), 0.0, 1.0), 0.0)
        # Roots of a0 + c1 t + c2 t^2 in [0, 1] (NaN: none); a line's one root.
        root = np.sqrt(c1 * c1 - 4.0 * a0 * c2)
        roots = np.stack([np.where(curved, (-c1 - root) / (2.0 * c2), -a0 / c1),
                          np.where(curved, (-c1 + root) / (2.0 * c2), np.nan)], axis=-1)
    peak_a = np.maximum(np.maximum(np.abs(a0), np.abs(a1)),
                        np.abs(a0 + vertex * (c1 + vertex * c2)))
    over_a = float(np.max(peak_a / acceleration))
    over_v = float(np.max(np.abs(first[:, [0, 2]]) * np.sqrt(x[:, [0, 2], None]) / velocity))
    inside = np.isfinite(roots) & (roots > 0.0) & (roots < 1.0)
    if inside.any():
        rows, coordinate, _ = np.nonzero(inside)
        s = start[rows] + roots[inside] * width[rows]
        rate = motion.path.rates(s, coordinate)
        over_v = max(over_v, float(np.max(np.abs(rate) * np.sqrt(
            motion.squared_speed(rows, s)) / velocity[coordinate])))
    return max(1.0, over_v, math.sqrt(over_a)) * (1.0 + 1e-6)


class ToolKinematics:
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


def line_knots(start: np.ndarray, goal: np.ndarray, step_rad: float) -> np.ndarray:
    """Knots on the straight joint line from start to goal, at most ``step_rad`` apart."""
    pieces = max(1, math.ceil(float(np.max(np.abs(goal - start))) / step_rad))
    return start + np.linspace(0.0, 1.0, pieces + 1)[:, None] * (goal - start)


def sample_segments(joint_names, segments, marks, kept, start_q,
                    period_s: float) -> ArmTrajectory:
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
    segment = trapezoid(start, goal, velocity, acceleration)
    return sample_segments(names, [segment] if segment is not None else [], [],
                           np.zeros(0, np.int64), start, sample_period_s)
