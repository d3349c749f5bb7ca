"""The plan command's report of nodes that did not exit cleanly when the graph was stopped."""

from __future__ import annotations

import pytest

from graph_harness import rclpy  # noqa: F401 (skips without ROS)

from interscene_scheduler.plan_cli import report_unclean_exits  # noqa: E402
from interscene_scheduler.processes import ManagedProcess, ProcessGroup, wait_for  # noqa: E402

pytestmark = [pytest.mark.ros]


def test_a_node_that_exits_with_an_error_is_reported_with_its_log_tail(tmp_path, capsys):
    group = ProcessGroup()
    failing = group.start(ManagedProcess("sim", ["sh", "-c", "echo 'Traceback: boom'; exit 3"],
                                         tmp_path / "sim.log"))
    clean = group.start(ManagedProcess("planner", ["sh", "-c", "echo fine"], tmp_path / "planner.log"))
    assert wait_for(lambda: not failing.running() and not clean.running(), 10.0)
    codes = group.stop_all()
    assert codes == {"planner": 0, "sim": 3}

    report_unclean_exits(group, codes)
    err = capsys.readouterr().err
    assert "node 'sim' exited with 3" in err and "Traceback: boom" in err and str(tmp_path / "sim.log") in err
    assert "planner" not in err and "fine" not in err


def test_clean_exits_and_nodes_never_started_print_nothing(tmp_path, capsys):
    group = ProcessGroup()
    clean = group.start(ManagedProcess("record", ["true"], tmp_path / "record.log"))
    assert wait_for(lambda: not clean.running(), 10.0)
    report_unclean_exits(group, {"record": 0, "sim": None})
    assert capsys.readouterr().err == ""
