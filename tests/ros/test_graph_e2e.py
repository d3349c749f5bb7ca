"""Multi-process: the simulator node in real time with the stand policy and the recorder, read back from the bag;
and the `plan` command end to end through the scheduler (bag, video, summary, exit code, --attach)."""

from __future__ import annotations

import json
import pathlib
import subprocess
import time

import numpy as np
import pytest

from graph_harness import InProcessGraph, wait_until  # noqa: F401 (skips without ROS)

from interscene_msgs.msg import CharacterState  # noqa: E402
from rclpy.node import Node  # noqa: E402

from interscene_core import graph_names as names  # noqa: E402
from interscene_core.bagio import open_bag_reader, read_character_states, topic_message_counts  # noqa: E402
from interscene_core.scene import load_scene, scene_path  # noqa: E402
from interscene_core.scheduling import standing_point  # noqa: E402
from interscene_core.standing_targets import feet_standing_points  # noqa: E402
from interscene_sim.ros_common import STATE_QOS  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
REPO = pathlib.Path(__file__).resolve().parents[2]


class RateProbe(Node):
    def __init__(self, context):
        super().__init__("rate_probe", context=context)
        self.arrivals: list[float] = []
        self.heights: list[float] = []
        self.create_subscription(CharacterState, names.CHARACTER_STATE, self.on_state, STATE_QOS)

    def on_state(self, msg: CharacterState) -> None:
        self.arrivals.append(time.monotonic())
        self.heights.append(float(msg.root_pos[2]))


def test_realtime_state_rate_and_recorded_bag(spawn, tmp_path):
    bag = tmp_path / "bag"
    recorder = spawn("record", ["ros2", "run", "interscene_sim", "record", "--output", str(bag)])
    spawn("policy", ["ros2", "run", "interscene_policies", "policy", "--skill", "stand", "--autostart"])
    spawn("sim", ["ros2", "run", "interscene_sim", "sim", "--scene", "living_room", "--mode", "realtime"])
    graph = InProcessGraph()
    try:
        probe = graph.add(RateProbe(graph.context))
        assert wait_until(lambda: len(probe.arrivals) > 5, 30.0), "no character state within 30 s"
        time.sleep(1.0)  # past start-up transients of discovery
        start = len(probe.arrivals)
        time.sleep(5.0)
        window = probe.arrivals[start:]
    finally:
        graph.close()
    rate = (len(window) - 1) / (window[-1] - window[0])
    # Paced by the wall clock: near 30 Hz, never free-running. How close it keeps to 30 Hz on a loaded
    # machine is a benchmark figure (bench/bench_sim_node.py), not a test threshold.
    assert 24.0 <= rate <= 31.5, f"state rate {rate:.2f} Hz over 5 s"
    assert max(probe.heights) - min(probe.heights) < 0.05, "standing root height moved more than 5 cm"
    assert recorder.stop() == 0, recorder.output()

    counts = topic_message_counts(bag)
    for topic in (names.CHARACTER_STATE, names.JOINT_STATES, names.TF, names.CLOCK, names.PD_TARGETS,
                  names.SIM_STATUS, names.SCENE, names.SCENE_MARKERS):
        assert counts.get(topic, 0) > 0, f"{topic} missing from the bag: {counts}"
    assert counts[names.SCENE] == 1 and counts[names.SCENE_MARKERS] == 1
    track = read_character_states(bag)
    assert len(track) == counts[names.CHARACTER_STATE] >= 150
    assert np.all(np.diff(track.time) > 0), "simulation stamps must increase"


def test_plan_command_runs_a_short_plan_end_to_end(child_env, tmp_path):
    result = subprocess.run(
        ["ros2", "run", "interscene_scheduler", "plan", "--scene", "living_room", "--plan", "wait 2; wait 1",
         "--out-root", str(tmp_path), "--video-size", "320x240"],
        env=child_env, capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    episode = (tmp_path / "latest").resolve()
    summary = json.loads((episode / "summary.json").read_text())
    assert summary["succeeded"] and [s["success"] for s in summary["steps"]] == [True, True]
    assert all(code == 0 for code in summary["process_exit_codes"].values()), \
        f"{summary['process_exit_codes']}\n{result.stderr}"
    assert "bag:" in result.stdout and str(episode / "bag") in result.stdout
    videos = list(episode.glob("*.mp4"))
    assert videos and list(episode.glob("*.png")), list(episode.iterdir())
    assert topic_message_counts(episode / "bag")[names.CHARACTER_STATE] >= 90  # 3 s at 30 Hz


def test_plan_command_fails_with_a_reason_for_a_skill_without_policy(child_env, tmp_path):
    result = subprocess.run(
        ["ros2", "run", "interscene_scheduler", "plan", "--plan", "wait 1, then sit on chair_1 and get up",
         "--out-root", str(tmp_path), "--no-video", "--policies-dir", str(tmp_path / "no_policies")],
        env=child_env, capture_output=True, text=True, timeout=240)
    assert result.returncode == 1, result.stdout + result.stderr
    summary = json.loads(((tmp_path / "latest").resolve() / "summary.json").read_text())
    assert summary["skills"] == ["stand", "tuck"]
    outcome = [(s["action"], s["target"], s["success"], s["not_run"]) for s in summary["steps"]]
    # The scheduler inserts the walk to chair_1's approach point; nothing can follow a path yet.
    assert outcome == [("wait", "1 s", True, False), ("follow", "chair_1", False, False),
                       ("sit", "chair_1", False, True), ("tuck", "chair_1", False, True),
                       ("getup", "chair_1", False, True)]
    assert summary["steps"][1]["error_name"] == "POLICY_UNAVAILABLE"
    assert "no policy node for skill 'follow'" in summary["steps"][1]["reason"]
    assert summary["error_name"] == "POLICY_UNAVAILABLE" and not summary["succeeded"]
    assert "[2/5] planning" in result.stdout and "POLICY_UNAVAILABLE" in result.stdout


def test_plan_command_rejects_an_unknown_object_before_starting_anything(child_env, tmp_path):
    for plan, name in (("sit no_such_chair", "no_such_chair"), ("sit on the lamp, then get up", "'the lamp'")):
        result = subprocess.run(["ros2", "run", "interscene_scheduler", "plan", "--plan", plan,
                                 "--out-root", str(tmp_path)], env=child_env, capture_output=True, text=True,
                                timeout=60)
        assert result.returncode == 2
        assert name in result.stderr and "--plan" in result.stderr
        assert "UNKNOWN_OBJECT" in result.stderr
    for start_on, words in (("coffee_table", "ACTION_NOT_AFFORDED"), ("lamp_9", "UNKNOWN_OBJECT"),
                            ("chair_1", "cannot get up from 'sofa_1'")):
        result = subprocess.run(["ros2", "run", "interscene_scheduler", "plan", "--start-on", start_on, "--plan",
                                 "getup sofa_1", "--out-root", str(tmp_path)], env=child_env, capture_output=True,
                                text=True, timeout=60)
        assert result.returncode == 2 and words in result.stderr, result.stderr
    assert not (tmp_path / "latest").exists()


def test_plan_command_starts_seated_and_runs_the_getup_policy(child_env, tmp_path):
    """--start-on: the simulator starts the character seated on stool_2 (the bag's first state sits
    on its sit target), the scheduler expands "get up" from there (a tuck step, then getup) and runs the learned getup node,
    whose goal stands above the feet of the state the step started from (on stool_2 the template's
    feet are far out: 0.3 m from the fixed point in front of the stool). Whether this checkpoint
    stands up is the evaluation's business: the step must end with a verdict (after a fall, the
    recovery step that the scheduler inserts)."""
    policies = tmp_path / "policies"
    policies.mkdir()
    (policies / "getup").symlink_to(REPO / "policies" / "getup")
    result = subprocess.run(
        ["ros2", "run", "interscene_scheduler", "plan", "--start-on", "stool_2", "--plan", "get up",
         "--mode", "lockstep", "--no-video", "--policies-dir", str(policies), "--out-root", str(tmp_path)],
        env=child_env, capture_output=True, text=True, timeout=240)
    assert result.returncode in (0, 1), result.stdout + result.stderr
    assert "starting stool_2:sit" in result.stdout
    summary = json.loads(((tmp_path / "latest").resolve() / "summary.json").read_text())
    assert summary["start_on"] == "stool_2:sit" and summary["skills"] == ["stand", "tuck", "getup"]
    tuck, step, *after = summary["steps"]  # the scheduler tucks before a get-up from sitting
    assert (tuck["action"], tuck["target"], tuck["success"]) == ("tuck", "stool_2", True), tuck
    assert (step["action"], step["target"], step["not_run"]) == ("getup", "stool_2", False)
    assert step["success"] or step["error_name"] in ("STEP_TIMEOUT", "FELL"), step
    # a fall inserts a recovery, which fails here: no getup_floor checkpoint in this policies folder;
    # a time-out, the tuck and the get-up again (up to the scheduler's two get-up retries)
    actions = [s["action"] for s in after]
    if step["error_name"] == "FELL":
        assert actions == ["recover"], after
    elif step["error_name"] == "STEP_TIMEOUT":
        assert actions[:2] == ["tuck", "getup"] and len(actions) <= 5, after
    else:
        assert actions == [], after
    bag = (tmp_path / "latest").resolve() / "bag"
    track = read_character_states(bag)
    stool = load_scene(scene_path("living_room")).object_infos["stool_2"]
    assert np.linalg.norm(track.root_pos[0] - stool.sit_target) < 0.2
    # the getup goal stands above the feet of the state the step started from
    with open_bag_reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic == names.POLICY_GOAL]
        goals = [reader.deserialize(data, c.msgtype) for c, _, data in reader.messages(connections=connections)]
    goal = next(g for g in goals if g.skill == "getup")
    stamp = goal.header.stamp.sec + 1e-9 * goal.header.stamp.nanosec
    state = int(np.searchsorted(track.time, stamp + 1e-6)) - 1
    expected = feet_standing_points(track.body_pos[state][None], stool.bbox_corners[None], stool.facing[None],
                                    stool.position[None])[0]
    np.testing.assert_allclose([goal.target.x, goal.target.y, goal.target.z], expected, atol=0.01)
    assert np.linalg.norm(expected - standing_point(stool, stool.sit_target)) > 0.2


def test_plan_command_attaches_to_a_running_graph(spawn, child_env, tmp_path):
    spawn("sim", ["ros2", "run", "interscene_sim", "sim", "--scene", "living_room"])
    spawn("scheduler", ["ros2", "run", "interscene_scheduler", "scheduler"])
    spawn("policy", ["ros2", "run", "interscene_policies", "policy", "--skill", "stand"])
    result = subprocess.run(["ros2", "run", "interscene_scheduler", "plan", "--attach", "--plan", "wait 1",
                             "--out-root", str(tmp_path)], env=child_env, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads(((tmp_path / "latest").resolve() / "summary.json").read_text())
    assert summary["attach"] and summary["bag"] is None and summary["process_exit_codes"] == {}
    assert [(s["action"], s["success"]) for s in summary["steps"]] == [("wait", True)]
