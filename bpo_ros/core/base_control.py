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
   :data:`REALIGN_HEADING_RAD` (a localisation fix moved the estimate sideways) brakes
   and turns again on the spot.
3. ``turn_to_goal``: turn on the spot to the goal yaw; then ``done`` if the position is
   within tolerance, else the path again (a fix, or a lag measured a little off, moved
   the estimate during the turn).
4. ``done``: at rest within tolerance. A position error beyond three tolerances (the base
   was pushed, a localisation fix moved the estimate) starts over from ``turn_to_path``.

A goal closer than the position tolerance is only turned to.

Command lag: a command may reach the base a while after it was given (transport, a real
base's 50-150 ms, a simulator running faster than the wall clock). Every phase is decided
on the pose predicted for when the next command arrives: the estimate moved on along the
commands still under way (a Smith predictor). The lag is measured on phases that start
with the base at rest: the time between a command and the motion it caused, found by
matching the motion observed since the phase began against the motion commanded since
then (before that, :attr:`DriveOptions.command_lag_s` is assumed); a measurement that saw
more motion than was commanded (a fix, motion still under way) begins again, and one whose
motion has not shown yet bounds the lag from below (up to :data:`MAX_LAG_BOUND_S`), and a
turn that keeps reversing round its target drops the lag for the assumed one and
measures it again (:data:`MAX_TURN_REVERSALS`: a stalled caller's stale estimate can bound
it far above the true one).
``done`` waits until the last moving command has had time to arrive and the base is seen
at rest where it should be. (Without the prediction, with the proportional gains near
the goal, 0.4 s of lag made the base limit-cycle round the goal; bench/base_control_lag.py.)
"""

from collections import deque
from dataclasses import dataclass
import math

from bpo_ros.core.errors import check_number, ConfigurationError, InputError
from bpo_ros.core.floor_pose import arc, checked_floor_pose, limited, wrap_angle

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
#: Motion a phase must have shown before its lag is measured (turns [rad], drives [m]):
#: far enough from its start that estimate noise of a few millimetres or milliradians
#: moves the measurement by tens of milliseconds at most.
LAG_PROBE_RAD = 0.08
LAG_PROBE_M = 0.03
#: A measurement counts only where the commands moved the base at least this share of
#: the speed limit: where they crept (the end of a turn, heading corrections), a 2 %
#: odometry scale error would stretch into a lag of seconds.
LAG_PROBE_SPEED_SHARE = 0.2
#: Longest lag measured [s]; also how far back the commands are kept (a longer lag is
#: taken as this one).
MAX_LAG_S = 2.0
#: Commands kept at most, whatever the control period (bounds the memory at tiny periods).
MAX_KEPT_COMMANDS = 4096
#: ``done`` waits this share of the lag beyond it after the last moving command, for the
#: lag's measurement error.
LAG_SETTLE_MARGIN = 0.5
#: A probe that has seen more motion than its commands asked for, beyond this share (the
#: odometry's scale error) plus this share of the probe's motion (estimate noise), saw a
#: localisation fix or motion still under way, not the lag: it begins again from there.
#: (Taken for lag 0, a 3.5 cm fix toward the goal made every later probe measure 0 again
#: while the true 0.8 s lag kept the base looping round the goal.)
LAG_PROBE_SCALE_MARGIN = 0.05
LAG_PROBE_NOISE_SHARE = 0.25
#: Longest lag a probe's lower bound (the motion has not shown yet) raises the lag to
#: beyond the assumed one [s]: a base that never moves (blocked, odometry frozen) would
#: otherwise raise it to :data:`MAX_LAG_S`, predicting 2 s of motion that never comes.
MAX_LAG_BOUND_S = 1.0
#: A turn whose command has reversed this many times without settling is circling its
#: target on a wrong lag (one raised by a stall of the caller or of the pose estimate,
#: say): the lag goes back to the assumed one and is measured again from there. (At 1 s
#: where 0.1 s was true, the final turn swung +-0.3 rad round the goal yaw until the drive
#: timed out: test_execution_faults on an idle machine.)
MAX_TURN_REVERSALS = 10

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
        self._clock_s = 0.0            # the sum of the updates' dt_s
        self._lag_s = options.command_lag_s
        # (time given, v, w, distance and turn commanded before it), oldest first.
        self._sent = deque(maxlen=MAX_KEPT_COMMANDS)
        self._commanded = (0.0, 0.0)   # distance [m] and turn [rad] commanded so far
        self._moving_until_s = -math.inf   # when the last moving command was given
        self._last_phase = None
        # Per axis (distance, turn): (commanded, pose, lower bound of the lag [s]) where
        # its lag measurement began; (None, None, 0.0) once measured.
        self._probes = [None, None]
        self._axis_moving_until_s = [-math.inf, -math.inf]
        self._reversals = 0            # of the turn command in this turn phase

    @property
    def lag_s(self) -> float:
        """Return the command lag measured last (or the assumed one) [s]."""
        return self._lag_s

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
        control cycle; the lag's bookkeeping is in :meth:`_record_command` and
        :meth:`_start_probe`.)

        :param pose: (x [m], y [m], yaw [rad]) of the base in the goal's frame.
        :param dt_s: time since the previous update [s]; bounds the change of the command.
        :return: (v [m/s], w [rad/s]).
        :raises InputError: a pose that is not three finite numbers, a negative ``dt_s``.
        """
        seen = checked_floor_pose(pose, 'pose')
        if isinstance(dt_s, bool) or not isinstance(dt_s, (int, float)) or \
                not math.isfinite(dt_s) or dt_s < 0.0:
            raise InputError(f'dt_s = {dt_s!r}; expected a finite number >= 0 [s]')
        self._clock_s += dt_s
        self._commanded = (self._commanded[0] + self._command[0] * dt_s,
                           self._commanded[1] + self._command[1] * dt_s)
        self._measure_lag(seen)
        x, y, yaw = self._predicted(seen)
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
            if arrived and abs(self._command[0]) <= options.max_linear_acceleration_mps2 * dt_s:
                self._phase = 'turn_to_goal' if distance <= tolerance else self._start_path(
                    error_x, error_y, yaw)
            elif abs(heading_error) > REALIGN_HEADING_RAD:
                self._phase = self._start_path(error_x, error_y, yaw)
            else:
                v_target, w_target = self._drive(along_m, heading_error)
        settled = False
        if self._phase == 'turn_to_goal':
            settled = abs(yaw_error) <= YAW_SETTLE_SHARE * options.yaw_tolerance_rad
            if not settled:
                w_target = self._turn(yaw_error)

        self._count_reversals(w_target, seen)
        if self._record_command(v_target, w_target, dt_s) and settled:
            # Done only where the prediction stands within tolerance now: the final turn
            # looked at the position only beyond three tolerances, and a lag measured a
            # little off (or changing) left the base up to 1.5 cm from the goal.
            self._phase = 'done' if distance <= tolerance else self._start_path(
                error_x, error_y, yaw)
        self._start_probe(seen)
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

        (The prediction and the lag's measurement read the commands kept.)

        :return: whether the commands given have all had time to arrive (the lag and its
            margin since the last moving one) and this one is at rest too.
        """
        options = self.options
        v = limited(v_target, self._command[0], options.max_linear_acceleration_mps2 * dt_s,
                    options.max_linear_speed_mps)
        w = limited(w_target, self._command[1], options.max_angular_acceleration_radps2 * dt_s,
                    options.max_angular_speed_radps)
        self._command = (v, w)
        resting = v == 0.0 and w == 0.0
        if not resting:
            self._moving_until_s = self._clock_s
        arrived = resting and self._clock_s - self._moving_until_s >= \
            (1.0 + LAG_SETTLE_MARGIN) * self._lag_s
        self._sent.append((self._clock_s, v, w) + self._commanded)
        # The oldest command kept is the one in force MAX_LAG_S ago (the prediction over
        # the longest lag starts inside it): drop one only once its successor is as old.
        while len(self._sent) > 1 and self._sent[1][0] <= self._clock_s - MAX_LAG_S:
            self._sent.popleft()
        return arrived

    def _count_reversals(self, w_target: float, seen) -> None:
        """Measure the lag again where a turn keeps reversing (see MAX_TURN_REVERSALS)."""
        if self._phase not in ('turn_to_path', 'turn_to_goal') or \
                self._phase != self._last_phase:
            self._reversals = 0
        elif w_target * self._command[1] < 0.0:
            self._reversals += 1
            if self._reversals >= MAX_TURN_REVERSALS:
                self._reversals = 0
                self._lag_s = self.options.command_lag_s
                self._probes = [None, (self._commanded[1], seen, 0.0)]

    def _start_probe(self, seen) -> None:
        """
        Begin a lag measurement on the axis of a phase just begun, at rest there.

        At rest as far as the lag tells (motion still under way would be taken for the
        new commands'), judged with the longer of the measured and the assumed lag (one
        measured too short would call the base at rest while it still moves), unless the
        last measurement there still waits for motion (it began at rest).
        """
        if self._phase != self._last_phase and self._phase != 'done':
            axis = 0 if self._phase == 'drive' else 1
            quiet = self._clock_s - self._axis_moving_until_s[axis] > \
                (1.0 + LAG_SETTLE_MARGIN) * max(self._lag_s, self.options.command_lag_s)
            probe = self._probes[axis]
            if probe is None or (probe[0] is None and quiet):
                self._probes[axis] = (self._commanded[axis], seen, 0.0)
        self._last_phase = self._phase
        for axis, value in enumerate(self._command):
            if value != 0.0:
                self._axis_moving_until_s[axis] = self._clock_s

    def _measure_lag(self, seen) -> None:
        """
        Measure the lag once a phase has moved the base far enough.

        The motion since the phase began (its distance in a drive, its yaw in a turn) is
        matched with the motion commanded since then: the lag is how long ago the
        commands had asked for as much. Until then, once they asked for twice the probe's
        motion, the time since they asked for the probe's is a lower bound (the lag is
        never set below it, nor raised by it beyond :data:`MAX_LAG_BOUND_S` or the assumed
        lag). A probe that saw more motion than was asked begins again from there.
        """
        for axis, probe in enumerate(self._probes):
            if probe is None or probe[0] is None:
                continue
            commanded, start, bound_s = probe
            asked = self._commanded[axis] - commanded
            sign = math.copysign(1.0, asked)
            asked *= sign
            # A drive is straight: its distance from the start, whatever the heading the
            # turn before it still changes.
            moved = math.hypot(seen[0] - start[0], seen[1] - start[1]) if axis == 0 else \
                sign * wrap_angle(seen[2] - start[2])
            least = LAG_PROBE_M if axis == 0 else LAG_PROBE_RAD
            if moved < least:
                # Twice as much asked: not a scale error of odometry's.
                if asked > 2.0 * least:
                    bound_s = max(bound_s, min(self._commanded_at(
                        axis, commanded, sign, least, asked)[0],
                        max(MAX_LAG_BOUND_S, self.options.command_lag_s)))
                    self._probes[axis] = (commanded, start, bound_s)
                    self._lag_s = max(self._lag_s, bound_s)
                continue
            if moved > (1.0 + LAG_PROBE_SCALE_MARGIN) * asked + LAG_PROBE_NOISE_SHARE * least:
                # Begin again from here, keeping what the probe has bounded.
                self._probes[axis] = (self._commanded[axis], seen, bound_s)
                continue
            if moved >= asked and sign * self._command[axis] <= 0.0:
                # As much motion as asked, but the commands turned back: it may be the
                # earlier ones' still under way (a lag, not none).
                continue
            lag_s, rate = (0.0, math.inf) if moved >= asked else \
                self._commanded_at(axis, commanded, sign, moved, asked)
            speed_limit = self.options.max_angular_speed_radps if axis else \
                self.options.max_linear_speed_mps
            if rate >= LAG_PROBE_SPEED_SHARE * speed_limit:
                self._probes[axis] = (None, None, 0.0)
                self._lag_s = max(lag_s, bound_s)

    def _commanded_at(self, axis: int, commanded, sign: float, moved: float,
                      asked: float) -> tuple[float, float]:
        """
        Return how long ago the commands since ``commanded`` had asked for ``moved`` [s].

        Also the rate the commands asked for then, along the axis [m/s or rad/s].
        """
        # Back through the commands: when had they asked for `moved`?
        later_s, later_asked = self._clock_s, asked
        for given_s, _, _, distance, turn in reversed(self._sent):
            then = sign * ((distance, turn)[axis] - commanded)
            if then <= moved:
                rate = (later_asked - then) / (later_s - given_s) if later_s > given_s else 0.0
                at_s = given_s + ((moved - then) / rate if rate > 0.0 else 0.0)
                return min(max(self._clock_s - at_s, 0.0), MAX_LAG_S), rate
            later_s, later_asked = given_s, then
        return min(self._clock_s - later_s, MAX_LAG_S), 0.0

    def _predicted(self, seen) -> tuple[float, float, float]:
        """Return the pose ``seen`` moved on by the commands still under way (the lag's)."""
        if self._lag_s <= 0.0:
            return seen
        since_s = self._clock_s - self._lag_s
        until_s, pending = self._clock_s, []
        for given_s, v, w, _, _ in reversed(self._sent):
            if until_s <= since_s:
                break
            step_s = until_s - max(given_s, since_s)
            if step_s > 0.0 and (v != 0.0 or w != 0.0):
                pending.append((v, w, step_s))
            until_s = given_s
        for v, w, step_s in reversed(pending):         # in the order the base follows them
            seen = arc(seen, v, w, step_s)
        return seen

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
