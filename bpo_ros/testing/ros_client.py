"""
A client node spun in a thread of its own, whose action requests never lose their answer.

rclpy 7.1's ActionClient sends a goal, cancel or result request and only then files the
request's sequence number (``send_goal_async``, ``_cancel_goal_async``,
``_get_result_async``; no lock). An answer the spinning thread takes in between is
dropped ("Ignoring unexpected goal response") and the request's future never completes.
(The service Client files its request under a lock it also takes to match the answer: it
is safe.) Here the spinning thread spins while holding a lock, and every action request
is sent while holding that lock, so no answer can be taken before its request is filed.

A sender does not wait out the spinning thread's 50 ms wait: it wakes the executor, whose
wait condition (a sender is waiting) then ends the wait, and the thread lets the sender go
first before it spins again.

Entities are destroyed between two spins too: rclpy 7.1's executor calls
``add_to_wait_set`` on every waitable of the node even where entering it raised
InvalidHandle, so a subscription destroyed by another thread while the spinning thread
builds its wait set raised there (its QoS-event handlers are waitables) and ended the
spinning thread; every later request then waited out its deadline (CI, stop 27: three
reliability cases "no answer within 60 s" after a late subscriber was destroyed).
"""

from contextlib import contextmanager
import copy
import threading
import time

import rclpy
from rclpy.action import ActionClient
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_services_default, QoSProfile


def caller_qos(depth: int = 64) -> QoSProfile:
    """Return rclpy's default services QoS with reply depth ``depth``."""
    qos = copy.copy(qos_profile_services_default)
    qos.depth = depth
    return qos


#: QoS of a service client that is one of many callers of a service at once. Fast DDS
#: delivers each answer of a service to every client's reply reader (the rmw keeps the
#: caller's own on take), and a reader keeps its last ``depth`` untaken: with the default
#: 10, a caller whose answer came early in a burst lost it to ten others before it took it
#: (bench/service_burst.py, 20 participants of one client: 1-7 of 19 BUSY answers lost per
#: burst at depth 10, none at 64).
CALLER_QOS = caller_qos()

#: Longest the spinning thread waits for work before it looks at its stop flag [s].
SPIN_PERIOD_S = 0.05


class _HeldNode(Node):
    """A node whose entities are destroyed holding its :class:`SpinningClient`'s spin."""

    def __init__(self, name: str, context, holding_spin):
        super().__init__(name, context=context)
        self._holding_spin = holding_spin

    def destroy_publisher(self, publisher):
        with self._holding_spin():
            return super().destroy_publisher(publisher)

    def destroy_subscription(self, subscription):
        with self._holding_spin():
            return super().destroy_subscription(subscription)

    def destroy_client(self, client):
        with self._holding_spin():
            return super().destroy_client(client)

    def destroy_service(self, service):
        with self._holding_spin():
            return super().destroy_service(service)

    def destroy_timer(self, timer):
        with self._holding_spin():
            return super().destroy_timer(timer)

    def destroy_guard_condition(self, guard):
        with self._holding_spin():
            return super().destroy_guard_condition(guard)


class SpinningClient:
    """
    A node of its own context, spun in a background thread; waits with deadlines.

    ``holding_spin()`` runs a block between two spins; :meth:`action_client` makes action
    clients that send every request so.
    """

    def __init__(self, name: str):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        # Re-entrant: a callback run by the spinning thread (which holds it) may send.
        self._spin_lock = threading.RLock()
        self._turn = threading.Condition()
        self._senders = 0
        self.executor = SingleThreadedExecutor(context=self.context)
        self.node = _HeldNode(name, self.context, self.holding_spin)
        self.executor.add_node(self.node)
        #: What ended the spinning thread other than close(), if anything did.
        self.spin_error = None
        # One object for the executor's wait condition: rclpy keeps its generator of ready
        # callbacks across spins only while the arguments are equal (a new one each spin
        # left answers of a burst of 20 service calls untaken: no answer within 90 s).
        self._sender_waiting = lambda: self._senders > 0
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            while not self._stopping.is_set() and rclpy.ok(context=self.context):
                with self._turn:
                    # Senders first: the thread would otherwise take the lock back at once.
                    while self._senders and not self._stopping.is_set():
                        self._turn.wait(timeout=SPIN_PERIOD_S)
                with self._spin_lock:
                    # spin_once with a wait condition (rclpy 7.1's SingleThreadedExecutor;
                    # spin_once_until_future_complete takes a future, made anew each time).
                    self.executor._spin_once_impl(SPIN_PERIOD_S, self._sender_waiting)
        except ExternalShutdownException:
            pass      # close() shut the context down
        except BaseException as error:
            self.spin_error = error
            raise

    @contextmanager
    def holding_spin(self):
        """Run the block while the spinning thread is held between two spins."""
        with self._turn:
            self._senders += 1
        self.executor.wake()          # the wait ends, its condition being true now
        try:
            with self._spin_lock:
                yield
        finally:
            with self._turn:
                self._senders -= 1
                self._turn.notify_all()

    def action_client(self, action_type, action_name: str, **kwargs) -> 'LockedActionClient':
        """Make an action client of this node whose requests are sent holding the spin."""
        return LockedActionClient(self, action_type, action_name, **kwargs)

    def wait(self, future, timeout: float, what: str):
        """
        Return the future's result once done.

        :raises TimeoutError: not done within ``timeout`` [s] (the message names ``what``).
        :raises RuntimeError: the spinning thread ended, so no answer can come.
        """
        deadline = time.monotonic() + timeout
        while not future.done():
            if not self._thread.is_alive():
                raise RuntimeError(f'no answer to {what}: the client stopped spinning '
                                   f'({self.spin_error!r})')
            if time.monotonic() > deadline:
                raise TimeoutError(f'no answer to {what} within {timeout} s')
            time.sleep(0.01)
        return future.result()

    def close(self):
        """Stop spinning, then destroy the node and shut its context down."""
        # Stop spinning before anything is destroyed: a wait set made on a context being
        # shut down raises in the spinning thread.
        self._stopping.set()
        self._thread.join(timeout=5)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


class LockedActionClient(ActionClient):
    """
    An ActionClient of a :class:`SpinningClient` that files each request before any answer.

    Goal handles send their cancel and result requests through ``_cancel_goal_async`` and
    ``_get_result_async`` (rclpy 7.1), so ``handle.cancel_goal_async()`` is covered too.
    """

    def __init__(self, client: SpinningClient, action_type, action_name: str, **kwargs):
        super().__init__(client.node, action_type, action_name, **kwargs)
        self._holding_spin = client.holding_spin

    def send_goal_async(self, goal, feedback_callback=None, goal_uuid=None):
        with self._holding_spin():
            return super().send_goal_async(goal, feedback_callback, goal_uuid)

    def _cancel_goal_async(self, goal_handle):
        with self._holding_spin():
            return super()._cancel_goal_async(goal_handle)

    def _get_result_async(self, goal_handle):
        with self._holding_spin():
            return super()._get_result_async(goal_handle)

    def destroy(self):
        # Not while the spinning thread waits on this client's handle.
        with self._holding_spin():
            super().destroy()
