"""
planner_node's planning worker: one planning at a time, in a process or a thread of its own.

The service and action callbacks only wait for the planning (:meth:`PlanningWorker.plan`),
so a request that arrives meanwhile is refused at once with BUSY
(:meth:`PlanningWorker.refusal`), however many arrive together. The planning runs in a
persistent process (:class:`ProcessPlanningWorker`, parameter ``planning_worker:
process``, :mod:`~bpo_ros.nodes.planner_process`) or in a thread of the node's process
(:class:`PlanningWorker`, ``thread``; it shares the interpreter lock with the callbacks).
A shutdown (:meth:`PlanningWorker.begin_shutdown`) cancels the planning: it stops at its
next cancel check, and a caller waits for it at most :data:`SHUTDOWN_GRACE_S` before it is
answered CANCELLED (the thread, a daemon, is abandoned then; the process ended).
"""

import contextlib
import multiprocessing
import os
import threading
import time
import traceback

from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.nodes.planner_process import CANCEL_GRACE_S, release_freed_memory, serve
from bpo_ros.nodes.planner_process import START_TIMEOUT_S
from bpo_ros.nodes.planner_requests import Codes, error_code

#: After SIGINT/SIGTERM, how long the planning may take to notice the cancel [s].
SHUTDOWN_GRACE_S = 0.5
#: How often a waiting caller looks at the cancel and the pipe [s].
POLL_S = 0.01


class PlanningWorker:
    """The busy flag, the waiting callers, the planning thread and the shutdown flag."""

    def __init__(self, logger, arm_reach=None):
        """Plan in threads with ``arm_reach`` (the robot and map the node loaded)."""
        self._logger = logger
        self.arm_reach = arm_reach
        self._busy = threading.Lock()
        self.stopping = threading.Event()
        self._waiting = 0
        self._waiting_lock = threading.Lock()
        self._planning_thread = None

    @contextlib.contextmanager
    def caller(self):
        """Count a service call or goal as waiting while inside the block."""
        with self._waiting_lock:
            self._waiting += 1
        try:
            yield
        finally:
            with self._waiting_lock:
                self._waiting -= 1

    def waiting_callers(self) -> int:
        """Service calls and goals being worked on now."""
        with self._waiting_lock:
            return self._waiting

    def refusal(self, response) -> bool:
        """
        Answer at once when shutting down or busy; True if answered.

        Otherwise the caller holds the worker and must :meth:`release` it when done.
        """
        if self.stopping.is_set():
            response.error_code = Codes.CANCELLED
            response.error_msg = 'planner_node is shutting down'
            return True
        if not self._busy.acquire(blocking=False):
            response.error_code = Codes.BUSY
            response.error_msg = 'another planning is running; try again when it is done'
            return True
        return False

    def release(self):
        """Let the next request plan; hand the planning's freed memory back."""
        self._busy.release()
        release_freed_memory()

    def plan(self, prepare, progress=None, cancelled=None):
        """
        Plan ``prepare()``'s :class:`PlanningJob` and wait for it (or for shutdown).

        ``progress(stage, info)`` is passed the planning's progress; ``cancelled()`` true
        stops it. :returns: (result, None) or (None, the exception).
        """
        return self.run(lambda report, stop: prepare().run(self.arm_reach, report, stop),
                        progress, cancelled)

    def close(self):
        """End what the worker started (a thread ends with the process)."""

    def run(self, compute, progress=None, cancelled=None):
        """
        Run ``compute(report, stop)`` in a thread of its own and wait for it, or for shutdown.

        ``stop()`` is true once the node shuts down or ``cancelled()`` says so; ``report``
        passes progress on until the node shuts down.

        :returns: (result, None) or (None, the exception).
        """
        outcome = {}
        done = threading.Event()

        def stop():
            return self.stopping.is_set() or (cancelled is not None and cancelled())

        def report(stage, info):
            if progress is not None and not self.stopping.is_set():
                progress(stage, info)

        def work():
            try:
                outcome['result'] = compute(report, stop)
            except BaseException as error:   # handed to the waiting callback, which names it
                outcome['error'] = error
                outcome['trace'] = traceback.format_exc()
            finally:
                done.set()

        self._planning_thread = threading.Thread(target=work, name='planning', daemon=True)
        self._planning_thread.start()
        while not done.wait(0.05):
            if self.stopping.is_set() and not done.wait(SHUTDOWN_GRACE_S):
                return None, PlanningCancelled('planner_node is shutting down; the planning '
                                               'was cancelled')
        if 'error' in outcome:
            if error_code(outcome['error']) == Codes.INTERNAL_ERROR:
                self._logger.error(f'planning failed: {outcome["trace"]}')
            return None, outcome['error']
        return outcome['result'], None

    def begin_shutdown(self):
        """Cancel the planning; waiting callers are answered CANCELLED, new ones too."""
        self.stopping.set()

    def planning_alive(self) -> bool:
        """Tell whether a planning thread is still running (it ignored the cancel)."""
        thread = self._planning_thread
        return thread is not None and thread.is_alive()


class ProcessPlanningWorker(PlanningWorker):
    """
    A :class:`PlanningWorker` whose planning runs in a persistent process of its own.

    The process (:func:`~bpo_ros.nodes.planner_process.serve`) loads the robot and map
    itself; :attr:`facts` holds what it reported (map path, content hash, configurations).
    """

    def __init__(self, logger, robot_description: str, reachability_map: str,
                 query_threads: int = 1):
        """
        Start the planning process and wait until it has loaded robot and map.

        :param query_threads: threads each map query shares (:func:`load_arm_reach`).

        :raises BpoError: the process could not load them (the node cannot start).
        """
        super().__init__(logger)
        self._context = multiprocessing.get_context('spawn')   # never fork after rclpy init
        self._stop = self._context.Event()
        self._sources = (robot_description, reachability_map, query_threads)
        self._process = self._connection = None
        self._ready = False
        self._jobs = 0
        self._start()
        self.facts = self._wait_ready(START_TIMEOUT_S)

    def _start(self):
        node_end, process_end = self._context.Pipe()
        self._process = self._context.Process(
            target=serve, args=(process_end, self._stop, *self._sources, os.getpid()),
            name='planning', daemon=True)
        self._process.start()
        process_end.close()
        self._connection, self._ready = node_end, False

    def _wait_ready(self, timeout_s: float) -> dict:
        """Read the process's first message; its facts, or raise what it failed on."""
        if not self._connection.poll(timeout_s):
            raise RuntimeError(f'the planning process did not load robot and map within '
                               f'{timeout_s:.0f} s')
        try:
            kind, payload = self._connection.recv()
        except EOFError:
            self._process.join(timeout=1.0)
            raise RuntimeError(f'the planning process ended while loading robot and map '
                               f'(exit code {self._process.exitcode})') from None
        if kind == 'failed':
            raise payload
        self._ready = True
        return payload

    def _restart(self, why: str):
        """End the planning process and start a fresh one (it loads in the background)."""
        old = self._process
        if old.is_alive():
            old.kill()
        self._connection.close()
        self._connection, self._ready = None, False
        if self.stopping.is_set():      # shutting down: no fresh process
            return
        self._logger.warning(f'planning process restarted: {why}')
        self._stop.clear()

        def start():
            old.join(timeout=5.0)       # its memory handed back before a second copy loads
            self._start()
        # The caller is answered now, not after the old process is reaped (0.1-0.2 s for
        # its 500 MB on the loaded machine) and the new one spawned; refusals say BUSY
        # until the new pipe is there.
        threading.Thread(target=start, name='planning_restart', daemon=True).start()

    def _end_process(self):
        if self._process is not None and self._process.is_alive():
            self._process.kill()
            self._process.join(timeout=2.0)
        if self._connection is not None:
            self._connection.close()

    def refusal(self, response) -> bool:
        """Answer at once when shutting down, busy or restarting; True if answered."""
        if super().refusal(response):
            return True
        # Holding the worker now: no other caller reads the pipe meanwhile.
        try:
            if not self._ready and self._connection is not None and \
                    self._connection.poll(0):
                self._wait_ready(0)
        except BaseException as error:      # the fresh process failed to load: again
            self._restart(f'the fresh process failed to load robot and map: {error}')
        if not self._ready:
            response.error_code = Codes.BUSY
            response.error_msg = ('the planning process is restarting (a cancelled planning '
                                  'did not stop in time); try again in a few seconds')
            self._busy.release()
            return True
        return False

    def plan(self, prepare, progress=None, cancelled=None):
        """Send ``prepare()``'s job to the planning process and wait for its answer."""
        try:
            job = prepare()
        except BaseException as error:      # the request itself: its cloud, its options
            return None, error
        self._jobs += 1
        number = self._jobs
        self._stop.clear()
        try:
            self._connection.send(('plan', number, job))
        except (OSError, ValueError) as error:      # the process died since its last job
            self._restart(f'the job could not be sent: {error}')
            return None, RuntimeError(f'the planning process was gone ({error}); it is '
                                      'restarting')
        stopped_at = None
        while True:
            if stopped_at is None and (self.stopping.is_set() or
                                       (cancelled is not None and cancelled())):
                self._stop.set()
                stopped_at = time.monotonic()
            grace = SHUTDOWN_GRACE_S if self.stopping.is_set() else CANCEL_GRACE_S
            if stopped_at is not None and time.monotonic() - stopped_at > grace:
                self._restart(f'the planning did not stop within {grace} s of the cancel')
                return None, PlanningCancelled(
                    f'planning cancelled (its process was ended: no cancel check within '
                    f'{grace} s)')
            try:
                if not self._connection.poll(POLL_S):
                    if not self._process.is_alive():
                        code = self._process.exitcode
                        self._restart(f'the planning process died (exit code {code})')
                        return None, RuntimeError(f'the planning process died (exit code '
                                                  f'{code})')
                    continue
                message = self._connection.recv()
            except (EOFError, OSError) as error:
                self._restart(f'its pipe broke: {error}')
                return None, RuntimeError(f"the planning process's pipe broke: {error}")
            kind, answered = message[0], message[1]
            if answered != number:
                continue                    # a message of an earlier, abandoned job
            if kind == 'progress':
                if progress is not None and not self.stopping.is_set():
                    progress(message[2], message[3])
            elif kind == 'result':
                return message[2], None
            else:
                error, trace = message[2], message[3]
                if error_code(error) == Codes.INTERNAL_ERROR:
                    self._logger.error(f'planning failed: {trace}')
                return None, error

    def release(self):
        """Let the next request plan (the process hands its own memory back)."""
        self._busy.release()

    def planning_alive(self) -> bool:
        """Tell whether a planning is still running (stopped or not, the process ends)."""
        return False

    def close(self):
        """End the planning process."""
        self._end_process()
