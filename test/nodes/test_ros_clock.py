"""execution_node's clock: the first /clock may come late; a clock that stops is a fault."""

import time

from bpo_ros.core.errors import JointStatesTimeout
from bpo_ros.nodes.execution_interfaces import FIRST_CLOCK_TIMEOUT_S, RosClock
import pytest


class _Stamp:
    def __init__(self, seconds):
        self.nanoseconds = int(seconds * 1e9)


class ClockNode:
    """A node whose sim clock reads 0 until ``starts_after_s`` of wall time, then runs."""

    def __init__(self, starts_after_s):
        self._start = time.monotonic() + starts_after_s

    def get_clock(self):
        return self

    def now(self):
        since = time.monotonic() - self._start
        return _Stamp(0.0 if since < 0.0 else 1.0 + since)


def test_a_first_clock_later_than_the_stall_timeout_is_waited_for():
    # 2.5 s: beyond the 2 s stall timeout, within FIRST_CLOCK_TIMEOUT_S.
    assert FIRST_CLOCK_TIMEOUT_S > 2.5
    RosClock(ClockNode(2.5), stall_timeout_s=2.0).wait_running()


@pytest.mark.slow
def test_a_clock_that_never_starts_is_a_fault_naming_the_wait():
    started = time.monotonic()
    with pytest.raises(JointStatesTimeout, match=f'within {FIRST_CLOCK_TIMEOUT_S} s'):
        RosClock(ClockNode(1e9), stall_timeout_s=0.1).wait_running()
    assert FIRST_CLOCK_TIMEOUT_S <= time.monotonic() - started < FIRST_CLOCK_TIMEOUT_S + 2.0
