"""Fixtures that start real nodes in their own processes and a client node to talk to them."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from bpo_ros.cli.ros_domain import die_with_parent
import pytest
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

ROOT = Path(__file__).resolve().parents[2]


class NodeProcess:
    """A node started as a user would: its entry point, a parameter file, its own process."""

    def __init__(self, module: str, params_files: list[Path], log: Path):
        arguments = [sys.executable, '-m', module, '--ros-args']
        for path in params_files:
            arguments += ['--params-file', str(path)]
        self.log = log
        self._stream = open(log, 'w')
        self.process = subprocess.Popen(arguments, stdout=self._stream, stderr=subprocess.STDOUT,
                                        env=dict(os.environ, PYTHONUNBUFFERED='1'),
                                        preexec_fn=die_with_parent)

    def output(self) -> str:
        return self.log.read_text()

    def stop(self) -> int:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._stream.close()
        return self.process.returncode


class Client:
    """A client node spun in a background thread; calls wait with deadlines."""

    def __init__(self, name: str):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            while not self._stopping.is_set() and rclpy.ok(context=self.context):
                self.executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass      # close() shut the context down

    def wait(self, future, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while not future.done():
            assert time.monotonic() < deadline, f'no answer to {what} within {timeout} s'
            time.sleep(0.01)
        return future.result()

    def close(self):
        # Stop spinning before anything is destroyed: a wait set made on a context being
        # shut down raises in the spinning thread.
        self._stopping.set()
        self._thread.join(timeout=5)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def client_factory():
    clients = []

    def make(name):
        clients.append(Client(name))
        return clients[-1]
    yield make
    for client in clients:
        client.close()
