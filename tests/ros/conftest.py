"""Fixtures for multi-process ROS tests: child processes in their own session, stopped like Ctrl-C.

The ROS domain id is reserved once per test session by tests/conftest.py (domain_coordinator) and
inherited by every child, together with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest


class ChildProcess:
    """A child started with ``start_new_session=True``; stdout and stderr go to ``log_path``."""

    def __init__(self, command: list[str], log_path: Path, env: dict[str, str]):
        self.command, self.log_path = command, log_path
        self._log = log_path.open("w")
        self.popen = subprocess.Popen(command, stdout=self._log, stderr=subprocess.STDOUT, env=env,
                                      start_new_session=True)

    def output(self) -> str:
        return self.log_path.read_text()

    def wait_for_output(self, text: str, timeout_s: float) -> bool:
        """Whether ``text`` appears in the output within ``timeout_s`` (False if the child exits)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if text in self.output():
                return True
            if self.popen.poll() is not None:
                return text in self.output()
            time.sleep(0.05)
        return False

    def signal_group(self, signum: int) -> None:
        try:
            os.killpg(self.popen.pid, signum)
        except ProcessLookupError:
            pass

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGINT to the whole group (as Ctrl-C does), then SIGKILL if it does not exit in time."""
        if self.popen.poll() is None:
            self.signal_group(signal.SIGINT)
            try:
                self.popen.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.signal_group(signal.SIGKILL)
                self.popen.wait()
        self._log.close()
        return self.popen.returncode


@pytest.fixture
def child_env() -> dict[str, str]:
    """The environment for ROS children: this session's domain id, loopback discovery only."""
    if shutil.which("ros2") is None:
        pytest.skip("needs the ROS 2 environment (source env.sh)")
    env = dict(os.environ)
    assert env.get("ROS_DOMAIN_ID"), "tests/conftest.py should have reserved a ROS domain id"
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def spawn(tmp_path, child_env):
    """``spawn(name, command)`` starts a :class:`ChildProcess`; all are stopped at teardown."""
    children: list[ChildProcess] = []

    def start(name: str, command: list[str]) -> ChildProcess:
        child = ChildProcess(command, tmp_path / f"{name}.log", child_env)
        children.append(child)
        return child

    yield start
    for child in reversed(children):
        child.stop()
