"""
The simulated robot's physics, without ROS: base, joint controllers, localisation.

What ``sim_robot`` integrates and reports, in pieces a test can check against closed
forms:

- :class:`DiffDriveSim`: a differential-drive base. Commands are followed within speed
  and acceleration limits; each step moves the true pose along the exact arc of its
  (constant) twist. Odometry integrates the wheels' motion with scale errors (wheel radius,
  track width), so it drifts from the truth as a real one does.
- :class:`JointTrajectoryFollower`: one joint_trajectory_controller (arm or lift):
  accepts or rejects a trajectory by that controller's rules and interpolates it (cubic
  Hermite with velocities, linear without) within position and velocity limits.
- :class:`LocalisationModel`: AMCL-like fixes: the true pose plus a constant bias and
  Gaussian noise, with the covariance the fix claims, and a jump for fault injection.

Poses are (x [m], y [m], yaw [rad]); times are simulated seconds.
"""

from dataclasses import dataclass
import math

from bpo_ros.core.errors import check_number, ConfigurationError, InputError
from bpo_ros.core.floor_pose import arc, checked_floor_pose, limited_twist, wrap_angle
import numpy as np

#: The joint_trajectory_controller's bound on a last point's velocity (a C++ float's
#: epsilon): anything faster is a trajectory that would not end at rest.
FLOAT_EPSILON = float(np.finfo(np.float32).eps)


@dataclass(frozen=True)
class BaseLimits:
    """
    What the simulated base can do (its motor controller's limits).

    The same four names as the pose controller's limits
    (:class:`~bpo_ros.core.base_control.DriveOptions`), not the same thing: those are what
    the controller plans within, set below these (0.3 m/s against 0.5 by default).
    """

    max_linear_speed_mps: float = 0.5
    max_angular_speed_radps: float = 1.5
    max_linear_acceleration_mps2: float = 1.0
    max_angular_acceleration_radps2: float = 3.0

    def __post_init__(self):
        for name in ('max_linear_speed_mps', 'max_angular_speed_radps',
                     'max_linear_acceleration_mps2', 'max_angular_acceleration_radps2'):
            check_number(name, getattr(self, name), 1e-6, 1e3, prefix='base limits: ')


class DiffDriveSim:
    """
    A differential-drive base: true pose in the planning frame, odometry in ``odom``.

    Odometry starts at (0, 0, 0), the initial true pose, and integrates the wheels'
    motion as measured: distance scaled by ``1 + linear_scale_error`` (a wheel radius
    error), turning by ``1 + angular_scale_error`` (a track width error).
    """

    def __init__(self, initial_pose=(0.0, 0.0, 0.0), limits: BaseLimits = BaseLimits(),
                 linear_scale_error: float = 0.0, angular_scale_error: float = 0.0):
        """
        Place the base at rest.

        :param initial_pose: true (x [m], y [m], yaw [rad]) in the planning frame.
        :param linear_scale_error: odometry's relative error in distance (0.01 = 1 %).
        :param angular_scale_error: odometry's relative error in turning.
        """
        check_number('linear_scale_error', linear_scale_error, -0.5, 0.5)
        check_number('angular_scale_error', angular_scale_error, -0.5, 0.5)
        self.limits = limits
        self.linear_scale_error = float(linear_scale_error)
        self.angular_scale_error = float(angular_scale_error)
        self._pose = checked_floor_pose(initial_pose, 'initial_pose')
        self._pose = self._pose[:2] + (wrap_angle(self._pose[2]),)
        self._odometry_pose = (0.0, 0.0, 0.0)
        self._twist = (0.0, 0.0)

    @property
    def pose(self) -> tuple[float, float, float]:
        """Return the true pose in the planning frame: x [m], y [m], yaw [rad]."""
        return self._pose

    @property
    def twist(self) -> tuple[float, float]:
        """Return the true twist: v [m/s], w [rad/s]."""
        return self._twist

    @property
    def odometry_pose(self) -> tuple[float, float, float]:
        """Return the pose integrated by odometry, in ``odom``: (x [m], y [m], yaw [rad])."""
        return self._odometry_pose

    @property
    def odometry_twist(self) -> tuple[float, float]:
        """Return the twist odometry measures: v [m/s], w [rad/s]."""
        return (self._twist[0] * (1.0 + self.linear_scale_error),
                self._twist[1] * (1.0 + self.angular_scale_error))

    def step(self, v_cmd_mps: float, w_cmd_radps: float, dt_s: float) -> None:
        """
        Follow a command for ``dt_s``: reach towards it within the limits, then move.

        The twist reached is held over the step, so the motion is an exact arc.
        """
        if not (math.isfinite(v_cmd_mps) and math.isfinite(w_cmd_radps)):
            raise InputError(f'command ({v_cmd_mps!r}, {w_cmd_radps!r}); expected finite')
        if not math.isfinite(dt_s) or dt_s < 0.0:
            raise InputError(f'dt_s = {dt_s!r}; expected a finite number >= 0 [s]')
        self._twist = limited_twist((v_cmd_mps, w_cmd_radps), self._twist, self.limits, dt_s)
        v, w = self._twist
        self._pose = arc(self._pose, v, w, dt_s)
        self._odometry_pose = arc(self._odometry_pose, *self.odometry_twist, dt_s)


class JointTrajectoryFollower:
    """
    One joint_trajectory_controller: its joints, their limits, the trajectory it follows.

    Set :attr:`stalled` to make the joints stop moving while trajectories are still
    accepted (fault injection: a blocked arm or lift).
    """

    def __init__(self, joint_names, lower_limits, upper_limits, velocity_limits,
                 initial_positions=None):
        """
        Hold the joints at rest.

        :param joint_names: the controller's joints, in its own order.
        :param lower_limits: position limits [rad or m], one per joint (also ``upper_limits``).
        :param velocity_limits: [rad/s or m/s], one per joint, > 0.
        :param initial_positions: default: the middle of each range, clamped into it.
        """
        self.joint_names = tuple(joint_names)
        n = len(self.joint_names)
        if n == 0 or len(set(self.joint_names)) != n:
            raise ConfigurationError(f'joint_names = {joint_names!r}; expected distinct names')
        self.lower_limits = self._vector(lower_limits, 'lower_limits')
        self.upper_limits = self._vector(upper_limits, 'upper_limits')
        self.velocity_limits = self._vector(velocity_limits, 'velocity_limits')
        if np.any(self.lower_limits > self.upper_limits) or np.any(self.velocity_limits <= 0):
            raise ConfigurationError(
                f'limits of {self.joint_names}: lower {self.lower_limits.tolist()}, upper '
                f'{self.upper_limits.tolist()}, velocity {self.velocity_limits.tolist()}; '
                'expected lower <= upper and velocity > 0')
        if initial_positions is None:
            initial = 0.5 * (self.lower_limits + self.upper_limits)
        else:
            initial = self._vector(initial_positions, 'initial_positions')
            outside = (initial < self.lower_limits) | (initial > self.upper_limits)
            if np.any(outside):
                raise ConfigurationError(
                    f'initial_positions {initial.tolist()} of {self.joint_names}: outside the '
                    f'limits at {[j for j, o in zip(self.joint_names, outside) if o]}')
        self._index = {name: i for i, name in enumerate(self.joint_names)}
        self._positions = initial.copy()
        self._velocities = np.zeros(n)
        self._time_s = None
        self._knots = None           # (times_s, positions, velocities or None)
        self.stalled = False

    def _vector(self, values, what: str) -> np.ndarray:
        array = np.asarray(values, dtype=float).reshape(-1)
        if array.shape != (len(self.joint_names),) or not np.all(np.isfinite(array)):
            raise ConfigurationError(f'{what} = {values!r}; expected {len(self.joint_names)} '
                                     'finite numbers')
        return array

    @property
    def positions(self) -> np.ndarray:
        """Return the joint positions, in :attr:`joint_names` order [rad or m]."""
        return self._positions.copy()

    @property
    def velocities(self) -> np.ndarray:
        """Return the joint velocities over the last step [rad/s or m/s]."""
        return self._velocities.copy()

    @property
    def active(self) -> bool:
        """Return whether a trajectory is being followed (not over, or not reached yet)."""
        return self._knots is not None

    def accept(self, joint_names, times_from_start_s, positions, velocities=None,
               now_s: float = 0.0, start_s: float | None = None) -> tuple[bool, str]:
        """
        Take a new trajectory, or refuse it as joint_trajectory_controller would.

        Refused (the running trajectory goes on): no joints or no points, duplicate,
        unknown or missing joints, a point of the wrong size or not finite,
        ``time_from_start`` negative or not strictly increasing, a last point with a
        velocity above float epsilon, an end that is already past. An accepted trajectory
        replaces the running one and starts from the joints' state at ``now_s``.
        (Longer than most functions on purpose: the rules read in the controller's order,
        each a few lines over the same parsed arrays.)

        :param joint_names: the trajectory's joint order (any order of the controller's).
        :param times_from_start_s: one per point [s].
        :param positions: (points, joints) [rad or m].
        :param velocities: (points, joints), or None for positions only (linear
            interpolation).
        :param now_s: the current time [s].
        :param start_s: when time_from_start counts from [s]; None = ``now_s``. Points
            already past are skipped: the joints go from where they are to the next one.
        :return: (accepted, reason); the reason is empty when accepted.
        """
        names = list(joint_names)
        times = np.asarray(times_from_start_s, dtype=float).reshape(-1)
        if not names or times.size == 0:
            return False, 'empty trajectory: it has no joint names or no points'
        if len(set(names)) != len(names):
            return False, f'joint names repeat: {names}'
        unknown = [name for name in names if name not in self._index]
        if unknown:
            return False, (f'unknown joints {unknown}; this controller has '
                           f'{list(self.joint_names)}')
        missing = [name for name in self.joint_names if name not in names]
        if missing:
            return False, f'joints missing from the trajectory: {missing}'
        try:
            points = np.asarray(positions, dtype=float)
            rates = None if velocities is None else np.asarray(velocities, dtype=float)
        except (TypeError, ValueError):
            return False, 'positions or velocities are not numbers'
        shape = (times.size, len(names))
        if points.shape != shape or (rates is not None and rates.shape != shape):
            return False, (f'{times.size} points of {len(names)} joints expected; positions '
                           f'have shape {points.shape}' +
                           ('' if rates is None else f', velocities {rates.shape}'))
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(points)) and
                (rates is None or np.all(np.isfinite(rates)))):
            return False, 'a time, position or velocity is not finite'
        if times[0] < 0.0:
            return False, f'time_from_start of the first point is {times[0]} s; expected >= 0'
        steps = np.diff(times)
        if np.any(steps <= 0.0):
            i = int(np.argmax(steps <= 0.0))
            return False, (f'time_from_start of points {i} and {i + 1} is not strictly '
                           f'increasing ({times[i]} s, {times[i + 1]} s)')
        if rates is not None and np.any(np.abs(rates[-1]) > FLOAT_EPSILON):
            return False, (f'the last point has velocities {rates[-1].tolist()}; expected '
                           'zero (the trajectory must end at rest)')
        start = now_s if start_s is None else float(start_s)
        if start + times[-1] < now_s:
            return False, (f'the trajectory ended at {start + times[-1]:.3f} s, before now '
                           f'({now_s:.3f} s)')

        order = [names.index(name) for name in self.joint_names]
        points = points[:, order]
        rates = None if rates is None else rates[:, order]
        if self._time_s is None:
            self._time_s = now_s
        knot_times = start + times
        future = knot_times > now_s
        if not np.any(future):         # its end is now: go straight to the last point
            future[-1] = True
        begin = max(now_s, start)
        if knot_times[future][0] > begin:
            # Leave from the state at the start: hold until then, the current position.
            knot_times = np.concatenate([[begin], knot_times[future]])
            points = np.vstack([self._positions, points[future]])
            if rates is not None:
                first = self._velocities if begin == now_s else np.zeros(len(order))
                rates = np.vstack([first, rates[future]])
        else:
            knot_times, points = knot_times[future], points[future]
            rates = None if rates is None else rates[future]
        self._knots = (knot_times, points, rates)
        return True, ''

    def sample(self, t_s: float) -> np.ndarray:
        """
        Return the positions the running trajectory asks for at ``t_s`` (unlimited).

        Until its start the joints hold where they were; after its end, at its last
        point. Without a trajectory: the current positions.
        """
        if self._knots is None:
            return self._positions.copy()
        times, points, rates = self._knots
        if t_s <= times[0]:
            return points[0].copy()
        if t_s >= times[-1]:
            return points[-1].copy()
        i = int(np.searchsorted(times, t_s, side='right')) - 1
        h = times[i + 1] - times[i]
        s = (t_s - times[i]) / h
        if rates is None:
            return (1.0 - s) * points[i] + s * points[i + 1]
        h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
        h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
        return h00 * points[i] + h10 * h * rates[i] + h01 * points[i + 1] + \
            h11 * h * rates[i + 1]

    def step(self, now_s: float) -> None:
        """Move the joints to ``now_s``: towards the trajectory, within limits."""
        if self._time_s is None:
            self._time_s = now_s
            return
        dt_s = now_s - self._time_s
        if dt_s <= 0.0:
            return
        self._time_s = now_s
        previous = self._positions
        if self.stalled or self._knots is None:
            self._velocities = np.zeros(len(self.joint_names))
            return
        target = self.sample(now_s)
        reach = self.velocity_limits * dt_s
        moved = previous + np.clip(target - previous, -reach, reach)
        moved = np.clip(moved, self.lower_limits, self.upper_limits)
        self._velocities = (moved - previous) / dt_s
        self._positions = moved
        last = np.clip(self._knots[1][-1], self.lower_limits, self.upper_limits)
        if now_s >= self._knots[0][-1] and np.allclose(moved, last, rtol=0.0, atol=1e-9):
            self._knots = None


@dataclass(frozen=True)
class LocalisationFix:
    """One localisation fix: pose in the planning frame and the covariance it claims."""

    pose: tuple[float, float, float]
    #: 6 x 6, row-major (x, y, z, roll, pitch, yaw), as geometry_msgs/PoseWithCovariance.
    covariance: tuple[float, ...]


class LocalisationModel:
    """
    Fixes like AMCL's: truth + constant bias + Gaussian noise, claiming the noise's variance.

    :attr:`jump_m` (fault injection) moves every fix that far along the planning frame's
    x axis, and the claimed covariance does not know it.
    """

    def __init__(self, sigma_xy_m: float = 0.02, sigma_yaw_rad: float = 0.035,
                 bias=(0.0, 0.0, 0.0), seed: int = 0):
        """
        Draw noise from ``np.random.default_rng(seed)``.

        :param bias: (dx [m], dy [m], dyaw [rad]) in the planning frame.
        """
        check_number('sigma_xy_m', sigma_xy_m, 0.0, 10.0)
        check_number('sigma_yaw_rad', sigma_yaw_rad, 0.0, math.pi)
        self.sigma_xy_m = float(sigma_xy_m)
        self.sigma_yaw_rad = float(sigma_yaw_rad)
        try:
            self.bias = tuple(float(b) for b in bias)
        except (TypeError, ValueError):
            self.bias = ()
        if len(self.bias) != 3 or not all(math.isfinite(b) for b in self.bias):
            raise ConfigurationError(f'bias = {bias!r}; expected [dx m, dy m, dyaw rad]')
        self.jump_m = 0.0
        self._rng = np.random.default_rng(seed)

    def fix(self, true_pose) -> LocalisationFix:
        """Return a fix of the base at ``true_pose`` (x [m], y [m], yaw [rad])."""
        x, y, yaw = checked_floor_pose(true_pose, 'true_pose')
        noise_x, noise_y = self._rng.normal(0.0, self.sigma_xy_m, 2)
        noise_yaw = self._rng.normal(0.0, self.sigma_yaw_rad)
        pose = (x + self.bias[0] + noise_x + self.jump_m, y + self.bias[1] + noise_y,
                wrap_angle(yaw + self.bias[2] + noise_yaw))
        covariance = [0.0] * 36
        covariance[0] = covariance[7] = self.sigma_xy_m ** 2
        covariance[35] = self.sigma_yaw_rad ** 2
        return LocalisationFix(pose, tuple(covariance))
