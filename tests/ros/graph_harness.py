"""Helpers for ROS tests: an isolated context + executor spun in a thread, and waiting on conditions."""

from __future__ import annotations

import threading
import time

import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 environment (source env.sh)")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402


class InProcessGraph:
    """One rclpy Context + SingleThreadedExecutor in a background thread; add nodes, then `close()`."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.02)

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.executor.shutdown()
        for node in reversed(self.nodes):
            node.destroy_node()
        rclpy.shutdown(context=self.context)


def wait_until(predicate, timeout_s: float = 5.0, poll_s: float = 0.01) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())


def in_spin_thread(node, function, *args, timeout_s: float = 5.0, **kwargs):
    """``function(*args, **kwargs)`` called on the thread that spins ``node``, its return value.

    rclpy's ActionClient registers a request's future only after the request went out, and without
    a lock: a response that the spin thread takes in between is dropped ("Ignoring unexpected goal
    response"), and the future never completes. Sending goals and result requests from the spin
    thread closes that window."""
    task = node.executor.create_task(function, *args, **kwargs)
    assert wait_until(task.done, timeout_s), f"{getattr(function, '__name__', function)} did not run in the spin thread"
    return task.result()


def call_service(node, client, request, timeout_s: float = 5.0):
    assert client.wait_for_service(timeout_sec=timeout_s), f"service {client.srv_name} not available"
    future = client.call_async(request)
    assert wait_until(future.done, timeout_s), f"service {client.srv_name} did not answer"
    return future.result()
