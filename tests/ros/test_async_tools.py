"""`async_tools.call` driven by hand (no executor): an answer, a lost answer that is sent again,
and a request that is never answered."""

from __future__ import annotations

import pytest

from graph_harness import rclpy  # noqa: F401 (skips without ROS)

from rclpy.task import Future  # noqa: E402

from interscene_scheduler.async_tools import call  # noqa: E402

pytestmark = [pytest.mark.ros]


class FakeClient:
    """Answers the request numbers in ``answered`` at once; the others never."""

    def __init__(self, answered: set[int]):
        self.answered, self.sent, self.removed = answered, [], []

    def call_async(self, request):
        future = Future()
        self.sent.append(request)
        if len(self.sent) in self.answered:
            future.set_result(f"answer to #{len(self.sent)}")
        return future

    def remove_pending_request(self, future):
        self.removed.append(future)


def run(coroutine):
    """Resume the coroutine until it returns (each resume stands for one executor wake-up)."""
    while True:
        try:
            coroutine.send(None)
        except StopIteration as done:
            return done.value


def test_an_answered_request_is_sent_once():
    client = FakeClient(answered={1})
    assert run(call(client, "req", timeout_s=1.0, resend_s=0.05)) == "answer to #1"
    assert client.sent == ["req"] and client.removed == []


def test_a_lost_answer_is_asked_for_again_after_resend_s():
    client = FakeClient(answered={3})
    assert run(call(client, "req", timeout_s=2.0, resend_s=0.05)) == "answer to #3"
    assert client.sent == ["req"] * 3 and len(client.removed) == 2


def test_without_resend_an_unanswered_request_times_out_once():
    client = FakeClient(answered={2})
    assert run(call(client, "req", timeout_s=0.1)) is None
    assert len(client.sent) == 1 and len(client.removed) == 1


def test_stop_ends_the_wait_without_sending_again():
    client = FakeClient(answered=set())
    assert run(call(client, "req", timeout_s=5.0, stop=lambda: True, resend_s=0.05)) is None
    assert len(client.sent) == 1
