"""
planner_node's planning process: the planning in a process of its own, started with the node.

In one process with the node, the planning shares the interpreter lock with the service and
action callbacks: a long C call (open3d, pinocchio, coal, numpy) that keeps it holds every
answer back, BUSY ones and cancels too. Here the planning runs in a persistent process
started with the node (the 'spawn' context: DDS has threads, and a fork after rclpy's init
copies their locks held). It loads the robot and the reachability map itself, from the
node's parameters, takes one :class:`~bpo_ros.nodes.planner_worker.PlanningJob` at a time
over a pipe, sends its progress back as it goes and its result (pickled) at the end, and
stops at its next cancel check once the shared stop event is set.

A planning that does not stop within :data:`CANCEL_GRACE_S` of a cancel is not waited
for: its process is ended, the caller answered CANCELLED and a fresh process started;
requests meanwhile are answered BUSY with a message saying so. The module imports no ROS:
it is what the planning process imports.
"""

import ctypes
import ctypes.util
from dataclasses import dataclass
import multiprocessing
import os
import pickle
import signal
import sys
import threading
import time
import traceback

from bpo_ros.core.pipeline import plan, PlannerOptions
import numpy as np

#: A cancelled planning's time to reach its next cancel check before its process is ended
#: and a fresh one started [s] (cancel latency target: 0.5 s, the node's own answer
#: included).
CANCEL_GRACE_S = 0.25
#: Longest the node waits at start for the planning process to load robot and map [s]
#: (about 5 s on a quiet machine; the shared 2-core machine under load is much slower).
START_TIMEOUT_S = 300.0
#: How often the planning process looks whether the node is still there [s].
PARENT_CHECK_S = 0.2


@dataclass
class PlanningJob:
    """One request's planning, as the node prepared it (picklable: sent to the process)."""

    points: np.ndarray
    options: PlannerOptions
    seed: int
    keep_out: list

    def run(self, arm_reach, progress, cancelled):
        """Plan with :func:`bpo_ros.core.pipeline.plan`."""
        return plan(self.points, arm_reach, self.options, seed=self.seed,
                    keep_out=self.keep_out, progress=progress, cancelled=cancelled)


_LIBC = ctypes.CDLL(ctypes.util.find_library('c')) if ctypes.util.find_library('c') else None


def release_freed_memory():
    """
    Hand freed heap pages back to the system after a planning (glibc ``malloc_trim``).

    A planning allocates and frees a few hundred MB of numpy arrays; without this, the
    process's resident size steps up now and then and stays there on a long-running robot.
    """
    if _LIBC is not None and hasattr(_LIBC, 'malloc_trim'):
        _LIBC.malloc_trim(0)


def _leave_with(parent: int):
    """End this process once the node is gone (its pid no longer our parent)."""
    while os.getppid() == parent:
        time.sleep(PARENT_CHECK_S)
    os._exit(0)


def portable(error: BaseException) -> BaseException:
    """Return ``error`` if it survives pickling, else a RuntimeError with its text."""
    try:
        pickle.loads(pickle.dumps(error))
        return error
    except Exception:           # an exception of a C extension without pickle support
        return RuntimeError(f'{type(error).__name__}: {error}')


def load_arm_reach(robot_description: str, reachability_map: str, query_threads: int = 1):
    """
    Load the robot and its reachability map as the node's parameters name them.

    ``query_threads``: the threads each map query shares (:attr:`ArmReach.threads
    <bpo_ros.core.arm_reach.ArmReach.threads>`).

    A plan's compiled kernels are loaded too (:meth:`~bpo_ros.core.arm_reach.ArmReach.warm_up`),
    so that the first request does not wait.
    """
    from bpo_ros.core.config import reachability_map_path
    from bpo_ros.core.reachability import ArmReach, ReachabilityMap
    from bpo_ros.core.robot import load_robot, robot_description_path
    robot = load_robot(robot_description_path(robot_description))
    map_path = reachability_map_path(reachability_map, robot)
    arm_reach = ArmReach(robot, ReachabilityMap.load(map_path, robot), query_threads)
    arm_reach.warm_up()
    return arm_reach, map_path


def serve(connection, stop, robot_description: str, reachability_map: str,
          query_threads: int, parent: int):
    """
    Run the planning process: load robot and map, then plan each job sent, one at a time.

    Messages sent: ``('ready', facts)`` or ``('failed', error)`` once, then per job
    ``('progress', job, stage, info)`` ... and ``('result', job, result)`` or
    ``('error', job, error, trace)``. The process ends when the node closes its end or
    sends anything else (without the interpreter's exit: see below).
    """
    # Ctrl-C in a terminal reaches the whole process group: the node answers its callers
    # and ends this process; a KeyboardInterrupt here would fail the planning instead.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_leave_with, args=(parent,), daemon=True).start()
    # The node starts this process as a daemon (it must not outlive the node), and a
    # daemon may start no process: optimization.workers > 1 (the NSGA-II pool) failed
    # every request with AssertionError. This process ends with the node all the same
    # (_leave_with; the node kills it on close), and it leaves by os._exit, so that no
    # exit handler waits for the pool's processes.
    multiprocessing.current_process().daemon = False
    try:
        _serve(connection, stop, robot_description, reachability_map, query_threads)
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)


def _serve(connection, stop, robot_description: str, reachability_map: str,
           query_threads: int):
    try:
        arm_reach, map_path = load_arm_reach(robot_description, reachability_map,
                                             query_threads)
    except BaseException as error:
        connection.send(('failed', portable(error)))
        return
    reachability = arm_reach.reachability_map
    connection.send(('ready', {'map_path': str(map_path),
                               'content_hash': reachability.content_hash,
                               'configurations': reachability.stored_configurations}))
    while True:
        try:
            message = connection.recv()
        except EOFError:        # the node closed its end
            return
        if message[0] != 'plan':
            return
        _, number, job = message

        def progress(stage, info, number=number):
            connection.send(('progress', number, stage, info))

        try:
            result = job.run(arm_reach, progress, stop.is_set)
            result.problem = None       # the node does not use it: a smaller pickle
            connection.send(('result', number, result))
        except BaseException as error:
            connection.send(('error', number, portable(error), traceback.format_exc()))
        release_freed_memory()
