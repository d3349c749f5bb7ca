"""`ros_common.run_node`, the nodes' main: a callback that publishes after the context was shut
down (what Ctrl-C does to a node in the middle of a publish) exits 0; any other callback error
still fails the process. Run in a child process: run_node owns rclpy's default context."""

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
            if sys.argv[1] == "shutdown":
                rclpy.shutdown()          # as the SIGINT handler does, before this publish
                self.pub.publish(String(data="after shutdown"))
            else:
                raise RuntimeError("a real bug in a callback")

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
