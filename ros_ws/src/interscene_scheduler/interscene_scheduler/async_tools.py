"""Awaiting rclpy futures inside coroutine callbacks, with time-outs and without blocking.

rclpy's executors resume a pending coroutine task once per wake-up (any message, timer or
response), so a coroutine that awaits :func:`wait_for` never blocks the executor: other callbacks,
including the response it waits for, run in between. The node that uses these must keep the
executor waking up (the scheduler has a 20 Hz timer) so that time-outs fire without traffic.
Time-outs are wall-clock seconds (service calls are answered in wall time, not simulation time).
"""

from __future__ import annotations

import time
from typing import Callable

from rclpy.task import Future


class _YieldOnce:
    """Give control back to the executor once."""

    def __await__(self):
        yield


async def yield_once() -> None:
    await _YieldOnce()


async def wait_for(future: Future, timeout_s: float, stop: Callable[[], bool] = lambda: False) -> bool:
    """True once ``future`` is done; False after ``timeout_s`` or as soon as ``stop()`` is true."""
    deadline = time.monotonic() + timeout_s
    while not future.done():
        if time.monotonic() >= deadline or stop():
            return False
        await _YieldOnce()
    return True


async def wait_until(predicate: Callable[[], bool], timeout_s: float,
                     stop: Callable[[], bool] = lambda: False) -> bool:
    """True once ``predicate()`` holds; False after ``timeout_s`` or when ``stop()`` is true."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() >= deadline or stop():
            return False
        await _YieldOnce()
    return True


async def call(client, request, timeout_s: float, stop: Callable[[], bool] = lambda: False,
               resend_s: float | None = None):
    """The response of ``client`` to ``request``, or None (not answered within ``timeout_s``).

    With ``resend_s`` (for idempotent requests only) an unanswered request is sent again every
    ``resend_s``: a response is lost when the server has not yet matched this client's response
    reader. An unanswered request is removed from the client, so a late answer is dropped."""
    deadline = time.monotonic() + timeout_s
    while True:
        window = deadline - time.monotonic()
        if resend_s is not None:
            window = min(window, resend_s)
        future = client.call_async(request)
        if await wait_for(future, max(window, 0.0), stop):
            return future.result()
        client.remove_pending_request(future)
        if stop() or time.monotonic() >= deadline:
            return None
