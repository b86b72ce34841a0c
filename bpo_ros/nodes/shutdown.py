"""The nodes' way out: spin while a condition is pending, then leave the process at once."""

import os
import sys
import time


def spin_until(executor, done, timeout_s: float) -> None:
    """Spin ``executor`` until ``done()`` or ``timeout_s`` [s] have passed."""
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)


def exit_now(code: int = 0) -> None:
    """
    End the process without the interpreter's finalisation, once the node is destroyed.

    Finalising open3d, pinocchio and coal took over a second on a loaded machine (a node's
    exit 2.5-2.9 s after SIGINT against a 2 s bound), and a callback thread still inside a
    long computation would hold it without bound (its pool thread is joined there). Call
    it after ``rclpy.try_shutdown()``: the node's files are written atomically when they
    change, so nothing is left to flush but the output streams.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
