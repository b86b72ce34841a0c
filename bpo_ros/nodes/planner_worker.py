"""
planner_node's planning worker: one planning at a time, in a thread of its own.

The service and action callbacks only wait for the planning thread (:meth:`PlanningWorker.
run`), so a request that arrives meanwhile is refused at once with BUSY
(:meth:`PlanningWorker.refusal`), however many arrive together. A shutdown
(:meth:`PlanningWorker.begin_shutdown`) cancels the planning: it stops at its next cancel
check, and a caller waits for it at most :data:`SHUTDOWN_GRACE_S` before it is answered
CANCELLED (the thread, a daemon, is abandoned then).
"""

import contextlib
import ctypes
import ctypes.util
import threading
import traceback

from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.nodes.planner_requests import Codes, error_code

#: After SIGINT/SIGTERM, how long the planning may take to notice the cancel [s].
SHUTDOWN_GRACE_S = 0.5


class PlanningWorker:
    """The busy flag, the waiting callers, the planning thread and the shutdown flag."""

    def __init__(self, logger):
        self._logger = logger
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
        _release_freed_memory()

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


_LIBC = ctypes.CDLL(ctypes.util.find_library('c')) if ctypes.util.find_library('c') else None


def _release_freed_memory():
    """
    Hand freed heap pages back to the system after a planning (glibc ``malloc_trim``).

    A planning allocates and frees a few hundred MB of numpy arrays; without this, the
    node's resident size steps up now and then and stays there on a long-running robot.
    """
    if _LIBC is not None and hasattr(_LIBC, 'malloc_trim'):
        _LIBC.malloc_trim(0)
