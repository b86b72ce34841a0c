"""
The command-lag estimate alone, cycle by cycle, against figures worked out by hand.

test_base_control_lag closes the loop through the pose controller and a lagging simulated
base; here each cycle's inputs are chosen, in binary fractions (control periods of 0.25 s,
speeds of 0.125 m/s or 0.5 rad/s) so that the motion seen equals the motion commanded
exactly where a case needs it, and the lag each cycle leaves is the one the docstrings
promise.
"""

from bpo_ros.core.command_lag import CommandLag, MAX_KEPT_COMMANDS, MAX_TURN_REVERSALS
import pytest

DT = 0.25
V = 0.125                 # 0.03125 m a period: past LAG_PROBE_M (0.03 m) in one period
W = 0.5                   # 0.125 rad a period: past LAG_PROBE_RAD (0.08 rad) in one
AT_REST = (0.0, 0.0, 0.0)


def cycle(lag, seen, v=0.0, w=0.0, axis=None, dt=DT):
    """One control cycle in the documented order (without the prediction and the turn)."""
    lag.advance(dt)
    lag.measure(seen)
    arrived = lag.record(v, w)
    lag.phase_began(axis, seen)
    return arrived


def begun(assumed_s=0.5, limits=(1.0, 1.0), axis=0):
    """Make a lag estimate whose first phase, on ``axis``, begins at rest at the origin."""
    lag = CommandLag(assumed_s, limits)
    lag.record(0.0, 0.0)
    lag.phase_began(axis, AT_REST)
    return lag


def test_the_clock_is_the_sum_of_the_cycles():
    lag = CommandLag(0.5, (1.0, 1.0))
    assert lag.clock_s == 0.0
    for _ in range(3):
        lag.advance(DT)
    assert lag.clock_s == 0.75


def test_a_drive_that_follows_its_commands_exactly_is_measured_as_no_lag():
    # 0.125 m/s is an eighth of the speed limit, below the measurement's 20 % share: the
    # measurement is taken only because the motion matched all that was asked.
    lag = begun()
    cycle(lag, AT_REST, v=V)
    cycle(lag, (V * DT, 0.0, 0.0), v=V)
    assert lag.lag_s == 0.0


def test_as_much_motion_as_asked_after_the_commands_stopped_measures_nothing():
    # It may be the motion of the earlier commands still under way.
    lag = begun()
    cycle(lag, AT_REST, v=V)
    cycle(lag, AT_REST)                              # 0.03125 m asked, none shown yet
    cycle(lag, (V * DT, 0.0, 0.0))
    assert lag.lag_s == 0.5


def test_a_little_more_motion_than_asked_is_no_lag_and_much_more_begins_again():
    # Within 5 % + a quarter of the probe's motion of what was asked: no lag.
    lag = begun()
    cycle(lag, AT_REST, v=V)
    cycle(lag, (0.039, 0.0, 0.0), v=V)               # 0.03125 m asked; 0.0403 m allowed
    assert lag.lag_s == 0.0
    # Beyond it (a fix, say), the probe begins again from there: nothing measured.
    lag = begun()
    cycle(lag, AT_REST, v=V)
    cycle(lag, (0.041, 0.0, 0.0), v=V)
    assert lag.lag_s == 0.5


def test_motion_of_exactly_the_probes_is_measured():
    # 0.03 m seen of 0.03125 m asked, at 0.125 m/s from 0.25 s: asked 0.24 s after that,
    # at 0.49 s, so 0.01 s ago.
    lag = begun(limits=(0.5, 1.0))
    cycle(lag, AT_REST, v=V)
    cycle(lag, (0.03, 0.0, 0.0), v=V)
    assert lag.lag_s == pytest.approx(0.01, abs=1e-12)


def test_no_motion_bounds_the_lag_once_twice_the_probes_was_asked():
    # 0.06 m asked in one period at 0.24 m/s (exactly twice LAG_PROBE_M): not more than
    # twice, so no bound yet.
    lag = begun(assumed_s=0.05)
    cycle(lag, AT_REST, v=0.24)
    cycle(lag, AT_REST, v=0.24)
    assert lag.lag_s == 0.05
    # One period more (0.12 m asked): the 0.03 m asked at 0.375 s has not shown at 0.75 s.
    cycle(lag, AT_REST, v=0.24)
    assert lag.lag_s == pytest.approx(0.375, abs=1e-12)


def test_a_motion_that_matches_a_pause_takes_the_shortest_lag_it_allows():
    # The turn commanded 0.125 rad by 0.5 s, paused until 0.75 s, went on: 0.125 rad seen
    # at 1.0 s fits every lag from 0.25 s (the pause's end) to 0.5 s (its start).
    lag = begun(axis=1)
    cycle(lag, AT_REST, w=W)
    cycle(lag, AT_REST, w=0.0)
    cycle(lag, AT_REST, w=W)
    cycle(lag, (0.0, 0.0, W * DT), w=W)
    assert lag.lag_s == pytest.approx(0.25, abs=1e-12)


def test_a_probe_that_begins_again_leaves_the_other_axis_measured():
    # A drive's probe and a turn's, both begun at rest; the turn follows its commands
    # exactly while a fix moves the position 0.1 m (more than the drive asked: its probe
    # begins again). The turn is measured in the same cycle.
    lag = begun()
    cycle(lag, AT_REST, axis=1)
    cycle(lag, AT_REST, w=W)
    cycle(lag, (0.1, 0.0, W * DT), w=W)
    assert lag.lag_s == 0.0


def test_a_drive_that_stopped_leaves_the_turn_measured():
    # The drive's motion matches its commands after they stopped (measures nothing); the
    # turn, still commanded, follows exactly: measured in the same cycle.
    lag = begun()
    cycle(lag, AT_REST, axis=1)
    cycle(lag, AT_REST, v=V, w=W)
    cycle(lag, AT_REST, v=0.0, w=W)
    cycle(lag, (V * DT, 0.0, 2 * W * DT), w=W)
    assert lag.lag_s == 0.0


def test_a_phase_begins_a_new_measurement_only_once_the_last_motion_has_settled():
    # Measured (no lag) by 0.5 s; the drive's last motion was commanded at 0.25 s. With the
    # assumed 0.5 s lag, settled means more than 0.75 s later: not at 1.0 s, so the drive
    # begun then measures nothing, even though it shows a lag of 0.25 s.
    # A speed limit of 0.625 m/s: 0.125 m/s is exactly the measurement's 20 % share.
    def second_drive(begins_at_s):
        lag = begun(limits=(0.625, 1.0))
        cycle(lag, AT_REST, v=V)
        cycle(lag, (V * DT, 0.0, 0.0))               # measured: 0
        assert lag.lag_s == 0.0
        start = (V * DT, 0.0, 0.0)
        while lag.clock_s < begins_at_s - 1.5 * DT:
            cycle(lag, start)
        cycle(lag, start, v=V, axis=0)               # at begins_at_s
        assert lag.clock_s == begins_at_s
        cycle(lag, start, v=V)
        cycle(lag, (2 * V * DT, 0.0, 0.0), v=V)       # one period behind its commands
        return lag.lag_s

    assert second_drive(1.0) == 0.0
    assert second_drive(1.25) == pytest.approx(0.25, abs=1e-12)


def test_the_commands_have_arrived_a_lag_and_a_half_after_the_last_moving_one():
    lag = CommandLag(0.5, (1.0, 1.0))
    assert not lag.record(V, 0.0)
    arrived = []
    for _ in range(4):
        lag.advance(DT)
        arrived.append(lag.record(0.0, 0.0))
    assert arrived == [False, False, True, True]     # at 0.75 s = 1.5 x 0.5 s


def test_a_turn_that_keeps_reversing_goes_back_to_the_assumed_lag():
    lag = CommandLag(0.5, (1.0, 1.0))
    reversals = iter(range(1000))

    def reverse():
        sign = -1.0 if next(reversals) % 2 == 0 else 1.0
        lag.turning(sign, AT_REST, same_turn=True)
        lag.record(0.0, sign * W)

    # Before any command, a turn asked for is no reversal.
    lag.turning(-1.0, AT_REST, same_turn=True)
    lag.record(0.0, W)
    for _ in range(3):
        lag.lag_s = 0.9
        for _ in range(MAX_TURN_REVERSALS - 1):
            reverse()
        assert lag.lag_s == 0.9
        reverse()
        assert lag.lag_s == 0.5
    # A new turn counts from none.
    lag.lag_s = 0.9
    for _ in range(4):
        reverse()
    lag.turning(1.0, AT_REST, same_turn=False)
    for _ in range(MAX_TURN_REVERSALS - 1):
        reverse()
    assert lag.lag_s == 0.9


@pytest.mark.parametrize('v, w', [(1.0, 0.0), (0.0, 1.0), (0.25, 0.0)])
def test_the_prediction_moves_on_along_the_commands_of_the_last_lag(v, w):
    # Commands from 0 s, now 0.5 s, a lag of 0.5 s: all of them are still under way.
    lag = CommandLag(0.5, (1.0, 1.0))
    lag.record(v, w)
    for _ in range(2):
        lag.advance(DT)
        lag.record(v, w)
    assert lag.predicted(AT_REST) == pytest.approx((v * 0.5, 0.0, w * 0.5), abs=1e-12)


def test_at_a_tiny_period_the_commands_kept_are_bounded():
    # 1.5 s of commands every 0.1 ms, a lag of 1 s: only the last MAX_KEPT_COMMANDS are
    # kept, so the prediction covers those (4095 periods) and not the whole second.
    dt = 1e-4
    lag = CommandLag(1.0, (1.0, 1.0))
    for _ in range(15_000):
        lag.advance(dt)
        lag.record(0.5, 0.0)
    x, _, _ = lag.predicted(AT_REST)
    assert x == pytest.approx(0.5 * (MAX_KEPT_COMMANDS - 1) * dt, rel=1e-9)
