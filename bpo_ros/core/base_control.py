"""
A pose controller for a differential-drive base: turn, drive straight, turn.

:class:`PoseController` takes the base to a goal (x, y, yaw) in the planning frame from
pose estimates (odometry between localisation fixes) and returns twist commands
(v [m/s], w [rad/s]) within speed limits, each one within the acceleration limits of the
controller's own previous command. The phases:

1. ``turn_to_path``: turn on the spot towards the goal, or away from it when driving
   backwards needs less turning in all (``allow_reverse``).
2. ``drive``: the straight segment, with heading correction towards the goal, under a
   deceleration profile ``|v| <= sqrt(2 a d)`` on the distance left along the driving
   line, so the base stops at the goal instead of passing it; it ends there only once the
   base can stop within a period (one held too long at speed brakes and backs up what it
   passed while still in the drive). A heading error beyond
   :data:`REALIGN_HEADING_RAD` (a localisation fix moved the estimate sideways, or the
   base passed the goal) brakes on the line, then turns again on the spot.
3. ``turn_to_goal``: turn on the spot to the goal yaw; then ``done`` if the position is
   within tolerance, else the path again (a fix, or a lag measured a little off, moved
   the estimate during the turn).
4. ``done``: at rest within tolerance. A position error beyond three tolerances (the base
   was pushed, a localisation fix moved the estimate) starts over from ``turn_to_path``.

A goal closer than the position tolerance is only turned to.

Command lag: a command may reach the base a while after it was given. Every phase is
decided on the pose predicted for when the next command arrives, over a lag measured on
the motion the commands caused (:mod:`bpo_ros.core.command_lag`; before the first
measurement, :attr:`DriveOptions.command_lag_s` is assumed). ``done`` waits until the last
moving command has had time to arrive and the base is seen at rest where it should be.
"""

from dataclasses import dataclass
import math

from bpo_ros.core.command_lag import CommandLag, MAX_LAG_S
from bpo_ros.core.errors import check_number, ConfigurationError, InputError
from bpo_ros.core.floor_pose import checked_floor_pose, limited_twist, wrap_angle

#: Heading error below which the straight drive starts [rad]; heading correction takes
#: the rest out while driving.
ALIGNED_HEADING_RAD = 0.05
#: The drive restarts when the position error grows beyond this many tolerances; below
#: it, noise in the estimate is not mistaken for a displacement.
REENTRY_TOLERANCES = 3.0
#: Share of the acceleration limits the deceleration profiles plan with: a sampled
#: profile asks for slightly more than its nominal deceleration, and the margin keeps the
#: acceleration limit from clipping it (which would carry the base past its stop).
PROFILE_MARGIN = 0.8
#: Proportional gains near the target [1/s]: the square-root profiles alone would
#: command a finite speed up to the last millimetre and chatter about the goal.
LINEAR_GAIN_PER_S = 3.0
ANGULAR_GAIN_PER_S = 4.0
HEADING_GAIN_PER_S = 3.0
#: A heading error beyond this while driving (a localisation fix moved the estimate
#: sideways) stops the drive for a turn on the spot, rather than swinging the base round
#: on an arc [rad].
REALIGN_HEADING_RAD = 0.3
#: Within this many position tolerances of the goal the heading is held, not steered at
#: the goal: the bearing of a point a few millimetres away is mostly estimate noise.
STEERING_FREEZE_TOLERANCES = 5.0
#: The drive ends when the distance left along the driving line falls below this share
#: of the position tolerance: stopping well inside it leaves room for estimate noise.
ARRIVAL_SHARE = 0.2
#: The final turn aims this far inside the yaw tolerance, for the same reason.
YAW_SETTLE_SHARE = 0.5

PHASES = ('turn_to_path', 'drive', 'turn_to_goal', 'done')


@dataclass(frozen=True)
class DriveOptions:
    """Limits and tolerances of the base's pose controller."""

    max_linear_speed_mps: float = 0.3
    max_angular_speed_radps: float = 0.8
    max_linear_acceleration_mps2: float = 0.4
    max_angular_acceleration_radps2: float = 1.5
    #: Distance from the goal position counted as arrived [m].
    position_tolerance_m: float = 0.01
    #: Yaw error counted as arrived [rad] (1 degree).
    yaw_tolerance_rad: float = 0.0175
    #: Drive backwards rather than turn round for a goal behind.
    allow_reverse: bool = True
    #: Lag of a command until the base follows it, assumed until the first measurement
    #: of a drive [s] (each phase measures it again).
    command_lag_s: float = 0.0

    def __post_init__(self):
        for name, low, high in (('max_linear_speed_mps', 1e-6, 10.0),
                                ('max_angular_speed_radps', 1e-6, 20.0),
                                ('max_linear_acceleration_mps2', 1e-6, 50.0),
                                ('max_angular_acceleration_radps2', 1e-6, 100.0),
                                ('position_tolerance_m', 1e-6, 1.0),
                                ('yaw_tolerance_rad', 1e-6, 1.0),
                                ('command_lag_s', 0.0, MAX_LAG_S)):
            check_number(name, getattr(self, name), low, high, prefix='drive options: ')
        if not isinstance(self.allow_reverse, bool):
            raise ConfigurationError(f'drive options: allow_reverse = {self.allow_reverse!r}; '
                                     'expected true or false')


def _profile(error: float, deceleration: float, gain: float) -> float:
    """Speed towards a target ``error`` away that can still stop on it, signed like it."""
    magnitude = abs(error)
    return math.copysign(min(math.sqrt(2.0 * deceleration * magnitude), gain * magnitude),
                         error)


class PoseController:
    """
    Take a differential-drive base to one goal pose; one :meth:`update` per control cycle.

    The controller assumes the base starts at rest and that its commands are executed,
    possibly late (the acceleration limits apply to its own previous command, not to a
    measured twist; the lag is measured, see the module's docstring).
    """

    def __init__(self, goal, options: DriveOptions = DriveOptions()):
        """
        Aim at ``goal``.

        :param goal: (x [m], y [m], yaw [rad]) in the frame of the poses given to
            :meth:`update` (the planning frame).
        :raises InputError: a goal that is not three finite numbers.
        """
        if not isinstance(options, DriveOptions):
            raise ConfigurationError(f'options = {options!r}; expected DriveOptions')
        x, y, yaw = checked_floor_pose(goal, 'goal')
        self.goal = (x, y, wrap_angle(yaw))
        self.options = options
        self._phase = None             # chosen at the first update, from the first pose
        self._command = (0.0, 0.0)
        self._direction = 1.0          # +1 forwards, -1 backwards, for this drive
        self._line = (1.0, 0.0)        # unit direction of the driving line
        self._held_heading = None      # heading kept in the last few centimetres
        self._last_phase = None
        self._lag = CommandLag(options.command_lag_s,
                               (options.max_linear_speed_mps, options.max_angular_speed_radps))

    @property
    def lag_s(self) -> float:
        """Return the command lag measured last (or the assumed one) [s]."""
        return self._lag.lag_s

    @property
    def phase(self) -> str:
        """Return the current phase, one of :data:`PHASES` (``turn_to_path`` before any update)."""
        return self._phase or 'turn_to_path'

    @property
    def done(self) -> bool:
        """Return whether the base is within tolerance of the goal and commanded to rest."""
        return self._phase == 'done'

    @property
    def command(self) -> tuple[float, float]:
        """Return the last command: v [m/s], w [rad/s]."""
        return self._command

    def update(self, pose, dt_s: float) -> tuple[float, float]:
        """
        Return the next command for a pose estimate.

        (The phase changes read top to bottom in the order they can happen within one
        control cycle; the lag's bookkeeping is
        :class:`~bpo_ros.core.command_lag.CommandLag`'s.)

        :param pose: (x [m], y [m], yaw [rad]) of the base in the goal's frame.
        :param dt_s: time since the previous update [s]; bounds the change of the command.
        :return: (v [m/s], w [rad/s]).
        :raises InputError: a pose that is not three finite numbers, a negative ``dt_s``.
        """
        seen = checked_floor_pose(pose, 'pose')
        if isinstance(dt_s, bool) or not isinstance(dt_s, (int, float)) or \
                not math.isfinite(dt_s) or dt_s < 0.0:
            raise InputError(f'dt_s = {dt_s!r}; expected a finite number >= 0 [s]')
        self._lag.advance(dt_s)
        self._lag.measure(seen)
        x, y, yaw = self._lag.predicted(seen)
        options = self.options
        goal_x, goal_y, goal_yaw = self.goal
        error_x, error_y = goal_x - x, goal_y - y
        distance = math.hypot(error_x, error_y)
        yaw_error = wrap_angle(goal_yaw - yaw)
        tolerance = options.position_tolerance_m

        self._reenter(distance, yaw_error, error_x, error_y, yaw)
        v_target, w_target = 0.0, 0.0
        if self._phase == 'turn_to_path':
            heading_error = self._heading_error(error_x, error_y, yaw)
            if abs(heading_error) <= ALIGNED_HEADING_RAD:
                self._phase = 'drive'
                self._line = (error_x / distance, error_y / distance)
                self._held_heading = None
            else:
                w_target = self._turn(heading_error)
        if self._phase == 'drive':
            along_m = error_x * self._line[0] + error_y * self._line[1]
            heading_error = self._drive_heading_error(distance, error_x, error_y, yaw)
            # Arrived, and able to stop within this period: a base still fast there (a
            # stalled caller left it a command too long) brakes and backs up first.
            arrived = along_m <= ARRIVAL_SHARE * tolerance
            stoppable = abs(self._command[0]) <= options.max_linear_acceleration_mps2 * dt_s
            realign = abs(heading_error) > REALIGN_HEADING_RAD
            if arrived and stoppable:
                self._phase = 'turn_to_goal' if distance <= tolerance else self._start_path(
                    error_x, error_y, yaw)
            elif realign and stoppable:
                self._phase = self._start_path(error_x, error_y, yaw)
            elif not realign:
                v_target, w_target = self._drive(along_m, heading_error)
            # Else brake on the line first (targets 0): a turn begun at speed would swing
            # the base round on an arc (a stall that carried it past the goal, a fix).
        settled = False
        if self._phase == 'turn_to_goal':
            settled = abs(yaw_error) <= YAW_SETTLE_SHARE * options.yaw_tolerance_rad
            if not settled:
                w_target = self._turn(yaw_error)

        self._lag.turning(w_target, seen, self._phase in ('turn_to_path', 'turn_to_goal') and
                          self._phase == self._last_phase)
        if self._record_command(v_target, w_target, dt_s) and settled:
            # Done only where the prediction stands within tolerance now: the final turn
            # looked at the position only beyond three tolerances, and a lag measured a
            # little off (or changing) left the base up to 1.5 cm from the goal.
            self._phase = 'done' if distance <= tolerance else self._start_path(
                error_x, error_y, yaw)
        began = self._phase != self._last_phase and self._phase != 'done'
        self._lag.phase_began((0 if self._phase == 'drive' else 1) if began else None, seen)
        self._last_phase = self._phase
        return self._command

    def _reenter(self, distance: float, yaw_error: float, error_x: float, error_y: float,
                 yaw: float) -> None:
        """Choose the first phase, or go back one where the pose moved away from the goal."""
        tolerance = self.options.position_tolerance_m
        if self._phase is None:
            self._phase = 'turn_to_goal' if distance <= tolerance else self._start_path(
                error_x, error_y, yaw)
        elif self._phase in ('turn_to_goal', 'done') and \
                distance > REENTRY_TOLERANCES * tolerance:
            self._phase = self._start_path(error_x, error_y, yaw)
        elif self._phase == 'done' and \
                abs(yaw_error) > REENTRY_TOLERANCES * self.options.yaw_tolerance_rad:
            self._phase = 'turn_to_goal'

    def _record_command(self, v_target: float, w_target: float, dt_s: float) -> bool:
        """
        Give the command nearest the targets within the limits; keep it for the lag.

        :return: whether the commands given have all had time to arrive (the lag and its
            margin since the last moving one) and this one is at rest too.
        """
        self._command = limited_twist((v_target, w_target), self._command, self.options, dt_s)
        return self._lag.record(*self._command)

    def _start_path(self, error_x: float, error_y: float, yaw: float) -> str:
        bearing = math.atan2(error_y, error_x)
        goal_yaw = self.goal[2]
        forwards = abs(wrap_angle(bearing - yaw)) + abs(wrap_angle(goal_yaw - bearing))
        backwards = abs(wrap_angle(bearing + math.pi - yaw)) + \
            abs(wrap_angle(goal_yaw - bearing - math.pi))
        self._direction = -1.0 if self.options.allow_reverse and backwards < forwards else 1.0
        return 'turn_to_path'

    def _heading_error(self, error_x: float, error_y: float, yaw: float) -> float:
        bearing = math.atan2(error_y, error_x)
        if self._direction < 0.0:
            bearing += math.pi
        return wrap_angle(bearing - yaw)

    def _turn(self, error_rad: float) -> float:
        options = self.options
        return _profile(error_rad, PROFILE_MARGIN * options.max_angular_acceleration_radps2,
                        ANGULAR_GAIN_PER_S)

    def _drive_heading_error(self, distance_m: float, error_x: float, error_y: float,
                             yaw: float) -> float:
        if distance_m > STEERING_FREEZE_TOLERANCES * self.options.position_tolerance_m:
            return self._heading_error(error_x, error_y, yaw)
        if self._held_heading is None:
            self._held_heading = wrap_angle(yaw + self._heading_error(error_x, error_y, yaw))
        return wrap_angle(self._held_heading - yaw)

    def _drive(self, along_m: float, heading_error: float) -> tuple[float, float]:
        options = self.options
        speed = _profile(along_m, PROFILE_MARGIN * options.max_linear_acceleration_mps2,
                         LINEAR_GAIN_PER_S)
        turn = _profile(heading_error, PROFILE_MARGIN * options.max_angular_acceleration_radps2,
                        HEADING_GAIN_PER_S)
        return self._direction * speed, turn
