"""`ros_common.run_node`, the nodes' main: a callback that publishes after the context was shut
down (what Ctrl-C does to a node in the middle of a publish) exits 0, and so does an error of
rclpy's teardown after it (a warning); any other callback error, or a node's own `close()`
failing, still fails the process. Run in a child process: run_node owns rclpy's default context."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from graph_harness import rclpy  # noqa: F401 (skips without ROS)

pytestmark = [pytest.mark.ros]

NODE = textwrap.dedent("""
    import sys
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String
    from interscene_sim.ros_common import run_node

    class Publisher(Node):
        def __init__(self):
            super().__init__("run_node_probe")
            self.pub = self.create_publisher(String, "run_node_probe", 10)
            self.create_timer(0.01, self.tick)

        def tick(self):
            if sys.argv[1] == "bug":
                raise RuntimeError("a real bug in a callback")
            rclpy.shutdown()          # as the SIGINT handler does, before this publish
            self.pub.publish(String(data="after shutdown"))

        def close(self):
            if sys.argv[1] == "close_fails":
                raise RuntimeError("the bag could not be finished")

        def destroy_node(self):
            super().destroy_node()
            if sys.argv[1] == "teardown_fails":
                raise RuntimeError("rclpy teardown error")

    sys.exit(run_node(Publisher, ["probe"]))
""")


def run_probe(mode: str, child_env) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", NODE, mode], env=child_env, capture_output=True, text=True,
                          timeout=60)


def test_publishing_into_a_shut_down_context_is_a_clean_exit(child_env):
    result = run_probe("shutdown", child_env)
    assert result.returncode == 0, result.stderr


def test_a_callback_error_while_running_still_fails(child_env):
    result = run_probe("bug", child_env)
    assert result.returncode != 0 and "a real bug in a callback" in result.stderr


def test_an_rclpy_teardown_error_after_shutdown_is_a_warning(child_env):
    result = run_probe("teardown_fails", child_env)
    assert result.returncode == 0, result.stderr
    assert "warning: while shutting down" in result.stderr and "rclpy teardown error" in result.stderr


def test_a_failing_close_after_shutdown_still_fails(child_env):
    result = run_probe("close_fails", child_env)
    assert result.returncode != 0 and "the bag could not be finished" in result.stderr
