"""
The lag of a base's commands: measured on the motion they caused, and the pose predicted over it.

A command may reach the base a while after it was given (transport, a real base's 50-150
ms, a simulator running faster than the wall clock). The pose controller
(:mod:`bpo_ros.core.base_control`) decides every phase on the pose predicted for when its
next command arrives: the estimate moved on along the commands still under way (a Smith
predictor). The lag is measured on phases that start with the base at rest: the time
between a command and the motion it caused, found by matching the motion observed since
the phase began against the motion commanded since then (before that, an assumed lag is
taken); a measurement that saw more motion than was commanded (a fix, motion still under
way) begins again, and one whose motion has not shown yet bounds the lag from below (up to
:data:`MAX_LAG_BOUND_S`). A turn that keeps reversing round its target drops the lag for
the assumed one and measures it again (:data:`MAX_TURN_REVERSALS`: a stalled caller's
stale estimate can bound it far above the true one). (Without the prediction, with the
controller's proportional gains near the goal, 0.4 s of lag made the base limit-cycle
round the goal; bench/base_control_lag.py.)
"""

from collections import deque
import math

from bpo_ros.core.floor_pose import arc, wrap_angle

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


class CommandLag:
    """
    The lag of one drive's commands; one call of each kind per control cycle, in order.

    :meth:`advance` (the time since the last cycle), :meth:`measure` (the pose seen),
    :meth:`predicted` (the pose when the next command arrives), :meth:`turning` (in a
    turn), :meth:`record` (the command given), :meth:`phase_began`.
    """

    def __init__(self, assumed_s: float, speed_limits: tuple[float, float]):
        """
        Start from an assumed lag.

        :param assumed_s: the lag taken until the first measurement [s].
        :param speed_limits: the base's (linear [m/s], angular [rad/s]) speed limits.
        """
        self.assumed_s = assumed_s
        self.lag_s = assumed_s          # the lag measured last (or the assumed one) [s]
        self.clock_s = 0.0              # the sum of the cycles' dt_s
        self._speed_limits = speed_limits
        self._command = (0.0, 0.0)      # the last command recorded
        # (time given, v, w, distance and turn commanded before it), oldest first.
        self._sent = deque(maxlen=MAX_KEPT_COMMANDS)
        self._commanded = (0.0, 0.0)    # distance [m] and turn [rad] commanded so far
        self._moving_until_s = -math.inf    # when the last moving command was given
        # Per axis (distance, turn): (commanded, pose, lower bound of the lag [s]) where
        # its lag measurement began; (None, None, 0.0) once measured.
        self._probes = [None, None]
        self._axis_moving_until_s = [-math.inf, -math.inf]
        self._reversals = 0             # of the turn command in this turn

    def advance(self, dt_s: float) -> None:
        """Let ``dt_s`` [s] pass under the last command."""
        self.clock_s += dt_s
        self._commanded = (self._commanded[0] + self._command[0] * dt_s,
                           self._commanded[1] + self._command[1] * dt_s)

    def record(self, v: float, w: float) -> bool:
        """
        Keep the command given (the prediction and the measurement read it).

        :return: whether the commands given have all had time to arrive (the lag and its
            margin since the last moving one) and this one is at rest too.
        """
        self._command = (v, w)
        resting = v == 0.0 and w == 0.0
        if not resting:
            self._moving_until_s = self.clock_s
        arrived = resting and self.clock_s - self._moving_until_s >= \
            (1.0 + LAG_SETTLE_MARGIN) * self.lag_s
        self._sent.append((self.clock_s, v, w) + self._commanded)
        # The oldest command kept is the one in force MAX_LAG_S ago (the prediction over
        # the longest lag starts inside it): drop one only once its successor is as old.
        while len(self._sent) > 1 and self._sent[1][0] <= self.clock_s - MAX_LAG_S:
            self._sent.popleft()
        return arrived

    def turning(self, w_target: float, seen, same_turn: bool) -> None:
        """
        Measure the lag again where a turn keeps reversing (see MAX_TURN_REVERSALS).

        :param w_target: the turn asked for now, before the limits [rad/s].
        :param same_turn: whether the controller is still in the turn of its last update.
        """
        if not same_turn:
            self._reversals = 0
        elif w_target * self._command[1] < 0.0:
            self._reversals += 1
            if self._reversals >= MAX_TURN_REVERSALS:
                self._reversals = 0
                self.lag_s = self.assumed_s
                self._probes = [None, (self._commanded[1], seen, 0.0)]

    def phase_began(self, axis, seen) -> None:
        """
        Begin a lag measurement on the axis of a phase just begun, at rest there.

        Called after each :meth:`record`, with ``axis`` 0 (a drive), 1 (a turn) or None
        (no phase began).

        At rest as far as the lag tells (motion still under way would be taken for the
        new commands'), judged with the longer of the measured and the assumed lag (one
        measured too short would call the base at rest while it still moves), unless the
        last measurement there still waits for motion (it began at rest).
        """
        if axis is not None:
            quiet = self.clock_s - self._axis_moving_until_s[axis] > \
                (1.0 + LAG_SETTLE_MARGIN) * max(self.lag_s, self.assumed_s)
            probe = self._probes[axis]
            if probe is None or (probe[0] is None and quiet):
                self._probes[axis] = (self._commanded[axis], seen, 0.0)
        for axis, value in enumerate(self._command):
            if value != 0.0:
                self._axis_moving_until_s[axis] = self.clock_s

    def measure(self, seen) -> None:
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
                        max(MAX_LAG_BOUND_S, self.assumed_s)))
                    self._probes[axis] = (commanded, start, bound_s)
                    self.lag_s = max(self.lag_s, bound_s)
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
            speed_limit = self._speed_limits[axis]
            if rate >= LAG_PROBE_SPEED_SHARE * speed_limit:
                self._probes[axis] = (None, None, 0.0)
                self.lag_s = max(lag_s, bound_s)

    def _commanded_at(self, axis: int, commanded, sign: float, moved: float,
                      asked: float) -> tuple[float, float]:
        """
        Return how long ago the commands since ``commanded`` had asked for ``moved`` [s].

        Also the rate the commands asked for then, along the axis [m/s or rad/s].
        """
        # Back through the commands: when had they asked for `moved`?
        later_s, later_asked = self.clock_s, asked
        for given_s, _, _, distance, turn in reversed(self._sent):
            then = sign * ((distance, turn)[axis] - commanded)
            if then <= moved:
                rate = (later_asked - then) / (later_s - given_s) if later_s > given_s else 0.0
                at_s = given_s + ((moved - then) / rate if rate > 0.0 else 0.0)
                return min(max(self.clock_s - at_s, 0.0), MAX_LAG_S), rate
            later_s, later_asked = given_s, then
        return min(self.clock_s - later_s, MAX_LAG_S), 0.0

    def predicted(self, seen) -> tuple[float, float, float]:
        """Return the pose ``seen`` moved on by the commands still under way (the lag's)."""
        if self.lag_s <= 0.0:
            return seen
        since_s = self.clock_s - self.lag_s
        until_s, pending = self.clock_s, []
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
