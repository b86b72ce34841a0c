"""
The base's pose controller when its commands reach the base late.

The plant here is an ideal unicycle that follows each command ``lag`` seconds after it was
given (integrated in exact arcs of 10 ms, written out here: no code shared with the
controller). The checks are on the unicycle's true poses after the controller is done
and the commands still under way have all arrived: at rest, within tolerance, done for
good, never past the goal along the driving line, within a time bound.
"""

from dataclasses import dataclass
import math

from bpo_ros.core.base_control import DriveOptions, PoseController
from bpo_ros.core.errors import ConfigurationError
import numpy as np
import pytest

# The ideal unicycle both controller tests drive (an oracle sharing no code with the core).
from .test_base_control import angle_difference, unicycle_step

GOAL = (0.7, -0.3, 0.4)
PERIOD_S = 0.05
SUBSTEP_S = 0.01
#: How long the controller must stay done, the base at rest, to count as settled [s].
HOLD_S = 3.0


@dataclass
class LaggedRun:
    """True poses (every 10 ms), when the controller was done for good, the controller."""

    poses: np.ndarray
    done_at_s: float | None
    done_pose: tuple | None          # the true pose then
    at_rest: bool
    controller: PoseController
    estimate_offset: tuple = (0.0, 0.0, 0.0)   # estimate - true pose at the end
    lags: tuple = ()                           # (time [s], controller.lag_s) per update


def drive_lagged(start, lag_s, goal=GOAL, options=DriveOptions(), limit_s=60.0,
                 noise=(0.0, 0.0), seed=0, scale_errors=(0.0, 0.0), step=None):
    """
    Run controller and lagged unicycle until done for HOLD_S (or time is up).

    :param lag_s: the lag [s], or a function of the time a command is given returning it.
    :param scale_errors: the estimate is odometry that takes the unicycle's distances and
        turns this much (relative) too long; the poses returned are the odometry's then.
    :param step: (time [s], (dx [m], dy [m], dyaw [rad])): from then on the estimate is
        off by this much (a localisation fix); the run's ``estimate_offset``.
    """
    lag_at = lag_s if callable(lag_s) else (lambda _: lag_s)
    offset = (0.0, 0.0, 0.0)
    rng = np.random.default_rng(seed)
    controller = PoseController(goal, options)
    pose = tuple(start)
    poses = [pose]
    given = [(-math.inf, 0.0, 0.0)]            # (arrives at [s], v, w), in order
    t_s, done_since_s, done_pose, lags = 0.0, None, None, []
    substeps = round(PERIOD_S / SUBSTEP_S)
    for tick in range(round(limit_s / SUBSTEP_S)):
        if tick % substeps == 0:
            if step is not None and t_s >= step[0] - 1e-9:
                offset = step[1]
            estimate = (pose[0] + offset[0] + rng.normal(0.0, noise[0]),
                        pose[1] + offset[1] + rng.normal(0.0, noise[0]),
                        pose[2] + offset[2] + rng.normal(0.0, noise[1]))
            command = controller.update(estimate, PERIOD_S)
            lags.append((t_s, controller.lag_s))
            given.append((t_s + lag_at(t_s), *command))
            if controller.done:
                if done_since_s is None:
                    done_since_s, done_pose = t_s, pose
                if t_s - done_since_s >= HOLD_S:
                    break
            else:
                done_since_s = None
        _, v, w = [g for g in given if g[0] <= t_s + 1e-9][-1]
        pose = unicycle_step(pose, v * (1.0 + scale_errors[0]),
                             w * (1.0 + scale_errors[1]), SUBSTEP_S)
        poses.append(pose)
        t_s += SUBSTEP_S
    finished = done_since_s is not None and t_s - done_since_s >= HOLD_S
    arrived = [g for g in given if g[0] <= t_s + 1e-9][-1]
    return LaggedRun(np.array(poses), done_since_s if finished else None, done_pose,
                     arrived[1:] == (0.0, 0.0), controller, offset, tuple(lags))


def starts(radii_m=(0.05, 0.4, 2.0), positions=4, headings=3):
    out = []
    for radius in radii_m:
        for a in np.linspace(0.3, 0.3 + 2.0 * math.pi, positions, endpoint=False):
            for yaw in np.linspace(-math.pi, math.pi, headings, endpoint=False):
                out.append((GOAL[0] + radius * math.cos(a), GOAL[1] + radius * math.sin(a),
                            GOAL[2] + yaw + 0.2))
    return out


def time_bound_s(start, lag_s, options=DriveOptions()):
    """Turn, drive, turn at full speed with time to speed up and stop, + 3 s, + 6 lags."""
    distance = math.hypot(GOAL[0] - start[0], GOAL[1] - start[1])
    return distance / options.max_linear_speed_mps + \
        2.0 * math.pi / options.max_angular_speed_radps + \
        2.0 * options.max_linear_speed_mps / options.max_linear_acceleration_mps2 + \
        4.0 * options.max_angular_speed_radps / options.max_angular_acceleration_radps2 + \
        3.0 + 6.0 * lag_s


@pytest.mark.parametrize('lag_s', [0.2, 0.4, 0.8])
@pytest.mark.parametrize('start', starts(), ids=lambda s: '%.2f,%.2f,%.2f' % s)
def test_a_lagged_base_settles_within_tolerance(start, lag_s):
    """0.4 s of lag made the controller limit-cycle round the goal (issue 10)."""
    options = DriveOptions()
    run = drive_lagged(start, lag_s)
    assert run.done_at_s is not None and run.done_at_s < time_bound_s(start, lag_s)
    assert run.at_rest
    end = run.poses[-1]
    # Done when the commands under way have arrived: the base stood still from then on.
    assert math.hypot(end[0] - run.done_pose[0], end[1] - run.done_pose[1]) <= 1e-3
    assert abs(angle_difference(end[2], run.done_pose[2])) <= 1e-3
    assert math.hypot(end[0] - GOAL[0], end[1] - GOAL[1]) <= options.position_tolerance_m
    assert abs(angle_difference(end[2], GOAL[2])) <= options.yaw_tolerance_rad
    # The commands under way carried it no farther than the goal (a counter stands there).
    line = np.array(GOAL[:2]) - start[:2]
    line /= np.linalg.norm(line)
    assert ((run.poses[:, :2] - GOAL[:2]) @ line).max() <= options.position_tolerance_m
    # The lag it measured.
    assert abs(run.controller.lag_s - lag_s) <= 0.1


@pytest.mark.parametrize('lag_s', [0.2, 0.4])
@pytest.mark.parametrize('seed', range(4))
def test_a_lagged_base_settles_with_a_noisy_estimate(lag_s, seed):
    """Estimate noise 5 mm, 0.003 rad: done in bounded time, close to the goal really."""
    start = starts(radii_m=(1.0,))[seed]
    run = drive_lagged(start, lag_s, noise=(0.005, 0.003), seed=seed)
    assert run.done_at_s is not None and run.done_at_s < time_bound_s(start, lag_s)
    end = run.poses[-1]
    assert math.hypot(end[0] - GOAL[0], end[1] - GOAL[1]) <= 0.01 + 3 * 0.005
    assert abs(angle_difference(end[2], GOAL[2])) <= 0.0175 + 3 * 0.003


@pytest.mark.parametrize('yaw_offset_rad', [0.15, -0.3, 1.5])
def test_a_turn_with_a_known_lag_does_not_overshoot(yaw_offset_rad):
    """Told the lag, even the first turn (before any measurement) stops on the goal yaw."""
    lag_s = 0.4
    options = DriveOptions(command_lag_s=lag_s)
    start = (GOAL[0], GOAL[1], GOAL[2] + yaw_offset_rad)
    run = drive_lagged(start, lag_s, options=options)
    assert run.done_at_s is not None
    turned = np.unwrap(run.poses[:, 2]) - start[2]
    assert np.max(np.abs(turned)) <= abs(yaw_offset_rad) + options.yaw_tolerance_rad
    assert abs(angle_difference(run.poses[-1, 2], GOAL[2])) <= options.yaw_tolerance_rad


def test_no_lag_is_measured_as_none():
    run = drive_lagged((GOAL[0] - 1.0, GOAL[1] + 0.5, 2.0), 0.0)
    assert run.done_at_s is not None and run.controller.lag_s <= 1e-9


def test_the_assumed_lag_is_checked():
    with pytest.raises(ConfigurationError, match='command_lag_s'):
        DriveOptions(command_lag_s=-0.1)
    with pytest.raises(ConfigurationError, match='command_lag_s'):
        DriveOptions(command_lag_s=5.0)
    assert PoseController(GOAL, DriveOptions(command_lag_s=0.3)).lag_s == 0.3


@pytest.mark.parametrize('lag_s', [0.0, 0.4])
@pytest.mark.parametrize('scale_errors', [(0.01, 0.02), (-0.01, -0.02)])
def test_odometry_scale_errors_are_not_taken_for_lag(lag_s, scale_errors):
    """
    Odometry 1 % / 2 % off: the lag measured is the lag.

    (Matched where the commands crept, at a turn's end or in heading corrections, the 2 %
    stretched into tenths of a second.)
    """
    c, s = math.cos(GOAL[2]), math.sin(GOAL[2])
    # Also backwards to a goal behind, after a turn too short to measure the lag on (it
    # stops 0.05 rad short): the turning left to measure it on is heading corrections.
    behind = [(GOAL[0] + 0.6 * c, GOAL[1] + 0.6 * s, GOAL[2] + yaw)
              for yaw in (0.09, -0.1, 0.12)]
    for start in starts(radii_m=(0.6,), positions=3, headings=3) + behind:
        run = drive_lagged(start, lag_s, scale_errors=scale_errors)
        assert run.done_at_s is not None and run.done_at_s < time_bound_s(start, lag_s)
        assert abs(run.controller.lag_s - lag_s) <= (0.06 if lag_s else 0.01), start
        end = run.poses[-1]
        assert math.hypot(end[0] - GOAL[0], end[1] - GOAL[1]) <= 0.01


@pytest.mark.parametrize('yaw_offset_rad', [0.3, -0.3])
def test_a_short_first_turn_with_an_unknown_lag_overshoots_little(yaw_offset_rad):
    """
    0.8 s of lag, not known: a short first turn stops within 0.1 rad of the goal yaw.

    The turn's commands are over before its motion shows; that it has not shown after the
    commands asked for it bounds the lag from below (0.5 rad past the goal without it).
    """
    start = (GOAL[0], GOAL[1], GOAL[2] + yaw_offset_rad)
    run = drive_lagged(start, 0.8)
    assert run.done_at_s is not None
    turned = np.unwrap(run.poses[:, 2]) - start[2]
    assert np.max(np.abs(turned)) <= abs(yaw_offset_rad) + 0.1


@pytest.mark.parametrize('left_m', [0.10, 0.11, 0.12])
def test_a_stall_that_carries_the_base_onto_the_goal_at_speed_is_braked_and_undone(left_m):
    """
    A stalled caller: one command at full speed lasts 0.4 s, ``left_m`` from the goal.

    The base still moves fast when it reaches the goal; the drive brakes (and backs up
    what it passed) before it ends, instead of leaving the braking to the final turn,
    which would not look at the position until it is 3 tolerances off.
    """
    options = DriveOptions()
    controller = PoseController(GOAL, options)
    pose = (GOAL[0] - 1.0, GOAL[1], 0.0)
    stalled, step_s, last = False, PERIOD_S, (0.0, 0.0)
    for _ in range(3000):
        was = controller.phase
        v, w = controller.update(pose, step_s)
        # The drive ends only where the base can stop within a period.
        if was == 'drive' and controller.phase != 'drive':
            assert abs(last[0]) <= options.max_linear_acceleration_mps2 * step_s + 1e-12, \
                (last, controller.phase)
        last = (v, w)
        if controller.done:
            break
        step_s = PERIOD_S
        if not stalled and controller.phase == 'drive' and \
                math.hypot(GOAL[0] - pose[0], GOAL[1] - pose[1]) < left_m:
            step_s, stalled = 0.4, True            # this command lasts this long
        pose = unicycle_step(pose, v, w, step_s)
    assert stalled and controller.done
    assert math.hypot(pose[0] - GOAL[0], pose[1] - GOAL[1]) <= options.position_tolerance_m


def estimate_error_m(run, goal=GOAL):
    """Distance of the controller's own estimate from the goal at the end of a run [m]."""
    x, y = run.poses[-1, 0] + run.estimate_offset[0], run.poses[-1, 1] + run.estimate_offset[1]
    return math.hypot(x - goal[0], y - goal[1])


def facing_the_goal(distance_m, bearing_rad):
    """Return a start ``distance_m`` short of the goal, heading at it along ``bearing_rad``."""
    return (GOAL[0] - distance_m * math.cos(bearing_rad),
            GOAL[1] - distance_m * math.sin(bearing_rad), bearing_rad)


def step_towards_the_goal(start, step_m, at_s=0.3):
    """Return ``drive_lagged``'s ``step``: the estimate moved ``step_m`` towards the goal."""
    bearing = math.atan2(GOAL[1] - start[1], GOAL[0] - start[0])
    return at_s, (step_m * math.cos(bearing), step_m * math.sin(bearing), 0.0)


@pytest.mark.parametrize('lag_s', [0.4, 0.8])
@pytest.mark.parametrize('bearing_rad', [0.0, 2.5])
def test_done_only_within_tolerance_after_a_fix_during_the_lag_probe(lag_s, bearing_rad):
    """
    A 1 cm fix towards the goal while the drive measures the lag: done within tolerance.

    The lag came out a little short; the final turn looked at the position only beyond
    three tolerances and was done 11-15 mm from the goal by the controller's own estimate.
    """
    start = facing_the_goal(1.0, bearing_rad)
    run = drive_lagged(start, lag_s, step=step_towards_the_goal(start, 0.01))
    assert run.done_at_s is not None and run.done_at_s < time_bound_s(start, lag_s)
    assert run.at_rest
    assert estimate_error_m(run) <= DriveOptions().position_tolerance_m


@pytest.mark.parametrize('start', starts(radii_m=(0.4,)),
                         ids=lambda s: '%.2f,%.2f,%.2f' % s)
def test_done_only_within_tolerance_when_the_lag_grows_mid_drive(start):
    """
    The lag grows from 0.1 to 0.4 s 2 s into the run (was done up to 24 mm off).

    The time bound allows one more path (a full turn in all): the lag measured before it
    grew may leave the base off by more than the tolerance after the final turn.
    """
    run = drive_lagged(start, lambda given_s: 0.1 if given_s < 2.0 else 0.4)
    bound_s = time_bound_s(start, 0.4) + 2.0 * math.pi / DriveOptions().max_angular_speed_radps
    assert run.done_at_s is not None and run.done_at_s < bound_s
    assert run.at_rest
    assert estimate_error_m(run) <= DriveOptions().position_tolerance_m


@pytest.mark.parametrize('distance_m', [0.5, 1.0])
def test_a_fix_seen_as_more_motion_than_commanded_is_not_taken_for_no_lag(distance_m):
    """
    0.8 s of lag, a 3.5 cm fix forwards 0.3 s into the drive: the lag is still measured.

    The probe saw more motion than its commands asked for and took it for lag 0; with lag
    0 every later probe began while motion was still under way and measured 0 again: the
    base looped round the goal, not done after 60 s.
    """
    start = facing_the_goal(distance_m, 0.0)
    run = drive_lagged(start, 0.8, step=step_towards_the_goal(start, 0.035))
    assert run.done_at_s is not None and run.done_at_s < time_bound_s(start, 0.8)
    assert estimate_error_m(run) <= DriveOptions().position_tolerance_m
    assert abs(run.controller.lag_s - 0.8) <= 0.1


@pytest.mark.parametrize('step_m, at_s', [(0.02, 1.2), (0.05, 1.0), (0.1, 1.0)])
def test_a_measurement_never_falls_below_the_bound_its_probe_reached(step_m, at_s):
    """
    0.8 s of lag, a fix forwards just as the motion shows: the lag does not fall.

    Until the drive's motion showed, its probe bounded the lag from below (rising towards
    0.8 s); the fix made the motion seen larger, matched with commands given earlier: a
    lag shorter than the bound already known.
    """
    start = facing_the_goal(1.0, 0.0)
    run = drive_lagged(start, 0.8, step=step_towards_the_goal(start, step_m, at_s))
    assert run.done_at_s is not None
    first_drive = [lag_s for t_s, lag_s in run.lags if t_s <= 2.5]
    assert max(first_drive) >= 0.5                 # the bound rose ...
    assert all(b >= a for a, b in zip(first_drive, first_drive[1:]))   # ... and held


@pytest.mark.parametrize('dt_s', [0.03, 0.05, 0.07])
def test_the_prediction_over_the_longest_lag_keeps_the_command_in_force_then(dt_s):
    """
    Told a 2 s lag: the pose predicted is the estimate moved on by 2 s of the commands.

    (The commands given over the last 2 s, as the test sums them; pruning dropped the one
    still in force 2 s ago: one period short, 0.585 m for 0.6.)
    """
    controller = PoseController((10.0, 0.0, 0.0), DriveOptions(command_lag_s=2.0))
    given, clock_s = [], 0.0
    rng = np.random.default_rng(1)
    for _ in range(round(6.0 / dt_s)):
        step_s = dt_s * rng.uniform(0.9, 1.1)
        clock_s += step_s
        if given:
            given[-1][1] = clock_s               # the previous command held until now
        given.append([clock_s, None, controller.update((0.0, 0.0, 0.0), step_s)[0]])
    expected = sum(v * max(0.0, min(until_s, clock_s) - max(from_s, clock_s - 2.0))
                   for from_s, until_s, v in given[:-1])
    assert expected == pytest.approx(0.6, abs=1e-6)     # at full speed throughout
    predicted = controller._lag.predicted((0.0, 0.0, 0.0))
    assert predicted[0] == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize('assumed_s', [0.0, 1.5])
def test_a_base_that_never_moves_is_not_taken_for_one_two_seconds_late(assumed_s):
    """
    A blocked base (the estimate frozen): the lag is bounded below, but not up to 2 s.

    (With 2 s, the controller predicted 0.6 m of motion that never came and waited 3 s
    before it was done.)
    """
    controller = PoseController((GOAL[0] + 1.0, GOAL[1], 0.0),
                                DriveOptions(command_lag_s=assumed_s))
    lags = []
    for _ in range(200):
        controller.update((GOAL[0], GOAL[1], 0.0), PERIOD_S)
        lags.append(controller.lag_s)
    assert max(lags) <= max(1.0, assumed_s) + 1e-9
    assert lags[-1] >= 0.5                      # the bound still holds the lag up


def test_a_goal_reached_already_is_done_at_once_whatever_the_lag_assumed():
    """Nothing was commanded: nothing is under way to wait for (was done after 0.7 s)."""
    controller = PoseController(GOAL, DriveOptions(command_lag_s=0.5))
    assert controller.update(GOAL, PERIOD_S) == (0.0, 0.0)
    assert controller.done


def drive_with_stalls(start, goal, seed, lag_s=0.15, stall_share=0.04, limit_s=60.0):
    """
    Run controller and lagged unicycle with the caller stalling now and then.

    A stall (``stall_share`` of the updates) holds the next update back 0.5-1.3 s while the
    base goes on with the last command, and the two updates after it still see the pose
    from before it: the process that stalled had not yet read the odometry that came
    meanwhile (what the execution node's trace showed at 10 x sim time on an idle machine).

    :return: whether the controller was done for HOLD_S, and the lag it ended with.
    """
    rng = np.random.default_rng(seed)
    controller = PoseController(goal)
    pose, t_s = tuple(start), 0.0
    given = [(-math.inf, 0.0, 0.0)]             # (arrives at [s], v, w), in order
    next_s, last_s, stale, stale_pose, done_since_s = 0.0, -PERIOD_S, 0, pose, None
    while t_s < limit_s:
        if t_s >= next_s - 1e-9:
            estimate = stale_pose if stale else pose
            stale = max(stale - 1, 0)
            command = controller.update(estimate, t_s - last_s)
            last_s = t_s
            given.append((t_s + lag_s, *command))
            next_s = t_s + PERIOD_S * rng.uniform(0.9, 1.1)
            if rng.uniform() < stall_share:
                stale, stale_pose = 2, pose
                next_s += rng.uniform(0.5, 1.3)
            if not controller.done:
                done_since_s = None
            elif done_since_s is None:
                done_since_s = t_s
            elif t_s - done_since_s >= HOLD_S:
                return True, controller.lag_s
        _, v, w = [g for g in given if g[0] <= t_s + 1e-9][-1]
        pose = unicycle_step(pose, v, w, SUBSTEP_S)
        t_s += SUBSTEP_S
    return False, controller.lag_s


@pytest.mark.parametrize('seed', range(10))
@pytest.mark.parametrize('start, goal', [
    ((0.0, 0.0, 0.0), GOAL), ((0.0, 0.0, 0.0), (0.05, 0.02, 0.1)),
    ((0.0, 0.0, 0.0), (0.0, 0.0, -2.5)), ((0.0, 0.0, 0.0), (-0.6, 0.05, 0.0)),
    ((GOAL[0] - 0.01, GOAL[1] - 0.01, -0.4), GOAL)], ids=['medium', 'short', 'turn',
                                                          'reverse', 'final turn'])
def test_stalls_with_a_stale_estimate_do_not_leave_the_base_circling(start, goal, seed):
    """
    A lag raised by a stall is measured again once a turn keeps reversing.

    (Before, a stall's stale estimate bounded the lag at 1 s where 0.15 s was true; the
    bound stuck, and the final turn swung round the goal yaw until the drive timed out:
    5 of these 50 runs, and test_execution_faults' "placement 0 not reached".)
    """
    settled, lag_s = drive_with_stalls(start, goal, seed)
    assert settled, f'never settled; lag {lag_s:.2f} s'
