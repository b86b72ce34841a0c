"""The nodes' way out: spin while a condition is pending, then leave the process at once."""

import gc
import os
import signal
import sys
import threading
import time

from bpo_ros.cli.ros_domain import use_fastdds_profile
import rclpy
from rclpy.signals import SignalHandlerOptions


def init_with_stop_signals(args) -> threading.Event:
    """
    Initialise rclpy with our own SIGINT/SIGTERM handlers; return the event they set.

    rclpy's handlers would shut the context down at once: the waiting callers (the running
    goal) could no longer be answered, nor the base commanded to rest. Fast DDS gets the
    project's profile first (use_fastdds_profile).
    """
    use_fastdds_profile()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: stop.set())
    return stop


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
    it after ``rclpy.try_shutdown()``, from a frame that no longer holds the node and its
    executor: the node's files are written atomically when they change, so nothing is
    left to flush but the output streams, and the DDS participant is deleted here.
    """
    # Finalisation skipped, the DDS participant must be deleted here: with it go its Fast
    # DDS shared-memory segment and port (left behind, they piled up in /dev/shm with every
    # exit, and nodes started later on those port numbers got their traffic seconds late or
    # never: test_burst after test_shutdown). The context is finalised once nothing refers
    # to its nodes and executors: the caller's frame holding them has returned, and the
    # collection frees their reference cycles.
    gc.collect()
    try:
        rclpy.utilities.get_default_context().destroy()
    except Exception:           # never initialised, or destroyed already: nothing to free
        pass
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
