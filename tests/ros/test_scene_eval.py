"""The scene evaluation (`ros2 run interscene_scheduler evaluate`): its pure parts (trial seeds,
start-pose perturbations, work assignment, the success table) without ROS, and a tiny evaluation
end to end as a subprocess (two workers, each with its own ROS domain and graph)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

eval_trials = pytest.importorskip("interscene_scheduler.eval_trials", reason="needs the built ROS 2 workspace")
eval_report = pytest.importorskip("interscene_scheduler.eval_report", reason="needs the built ROS 2 workspace")

from interscene_core.rotations import heading_angle  # noqa: E402
from interscene_core.scene import Pose2D, SceneError  # noqa: E402

Perturbation, TrialSpec, next_trial, trial_seed = (eval_trials.Perturbation, eval_trials.TrialSpec,
                                                   eval_trials.next_trial, eval_trials.trial_seed)


# --- pure parts -----------------------------------------------------------------------------------
def test_trial_seeds_are_stable_and_distinct():
    assert trial_seed(1, "living_room", 3) == trial_seed(1, "living_room", 3)
    seeds = {trial_seed(s, scene, i) for s in (1, 2) for scene in ("living_room", "office") for i in range(20)}
    assert len(seeds) == 80 and all(0 <= s < 2 ** 63 for s in seeds)


def test_perturbation_is_seeded_bounded_and_applied_to_the_start_pose():
    offsets = [Perturbation.from_seed(trial_seed(1, "office", i)) for i in range(200)]
    assert offsets[7] == Perturbation.from_seed(trial_seed(1, "office", 7))
    assert len({(p.dx, p.dy, p.dyaw_deg) for p in offsets}) == 200
    dx, dy, dyaw = (np.array([getattr(p, k) for p in offsets]) for k in ("dx", "dy", "dyaw_deg"))
    assert np.abs(dx).max() <= 0.15 and np.abs(dy).max() <= 0.15 and np.abs(dyaw).max() <= 15.0
    assert dx.std() > 0.05 and dyaw.std() > 5.0  # spread over the range, not stuck near 0
    start = Pose2D(1.0, -1.0, 90.0)
    p = Perturbation(0.1, -0.05, -10.0)
    qpos = p.start_qpos(start)
    assert qpos.shape == (35,) and np.allclose(qpos[:2], (1.1, -1.05)) and np.allclose(qpos[7:], 0.0)
    assert math.isclose(float(heading_angle(qpos[3:7])), math.radians(80.0), abs_tol=1e-9)
    assert p.to_json() == {"dx_m": 0.1, "dy_m": -0.05, "dyaw_deg": -10.0}


def test_trials_on_furniture_start_varied_on_the_object_from_the_scene_or_the_option():
    from interscene_core.scene import compile_scene, load_scene, scene_path, with_start_on

    scene_eval = pytest.importorskip("interscene_scheduler.scene_eval")
    config = scene_eval.EvalConfig(scenes="living_room,office", plan="get up", trials=2, start_on="chair_1")
    trials, scenes = scene_eval.build_trials(config)
    assert {t.start_on for t in trials} == {"chair_1:sit"} and scenes["office"]["start_on"] == "chair_1:sit"
    assert trials[0].to_command(60.0)["start_on"] == "chair_1:sit"
    assert scenes["living_room"]["plans"]["inline"]["steps"] == ["getup"]  # user steps; the scheduler expands
    standing, _ = scene_eval.build_trials(scene_eval.EvalConfig(scenes="office", plans="plan_0", trials=1))
    assert standing[0].start_on == ""
    text = scene_eval.start_text({"a": {"start_on": ""}, "b": {"start_on": "sofa_1:lie"}})
    assert "standing at the scene's start pose moved by up to ±0.15 m" in text and "(a)" in text
    assert "on furniture (b on sofa_1:lie): one of the 4 best-fitting posture templates" in text
    with pytest.raises(SceneError, match=r"--start-on: 'coffee_table' \(table\) affords neither.*NOT_AFFORDED"):
        scene_eval.build_trials(scene_eval.EvalConfig(scenes="living_room", plan="wait 1", start_on="coffee_table"))

    compiled = compile_scene(with_start_on(load_scene(scene_path("living_room")), "sofa_1:lie"))
    qpos, variation = eval_trials.furniture_start(compiled, trial_seed(1, "living_room", 0))
    again, _ = eval_trials.furniture_start(compiled, trial_seed(1, "living_room", 0))
    other, _ = eval_trials.furniture_start(compiled, trial_seed(1, "living_room", 1))
    np.testing.assert_array_equal(qpos, again)
    assert not np.array_equal(qpos, other) and variation["start_on"] == "sofa_1:lie"
    assert abs(variation["dx_m"]) <= 0.03 and abs(variation["dyaw_deg"]) <= 10.0
    assert np.linalg.norm(qpos[0:3] - compiled.objects["sofa_1"].lie_target) < 0.3


def test_next_trial_keeps_a_worker_on_its_scene_then_balances():
    def trials(scene, n):
        return [TrialSpec(scene, f"{scene}.yaml", "p", "p", i, i) for i in range(n)]

    pending = trials("a", 2) + trials("b", 4) + trials("c", 3)
    assert next_trial(pending, "a", []).scene == "a"
    assert next_trial(pending, None, ["b"]).scene == "c"  # b: 4 per 2 workers < c: 3 per 1
    assert next_trial(pending, None, []).scene == "b"
    assert len(pending) == 6 and next_trial([], "a", []) is None


def step(action, success, not_run=False, error="NONE", reason=""):
    return {"action": action, "success": success, "not_run": not_run, "error_name": error, "reason": reason}


def trial(scene, plan, success, steps, error="NONE", msg="", wall=1.0, sim=2.0):
    return {"scene": scene, "plan": plan, "success": success, "steps": steps, "error_name": error,
            "error_msg": msg, "wall_s": wall, "sim_s": sim}


def test_aggregation_and_table_from_hand_made_trials():
    lost = "follow to (1.23, -0.50) for chair_1: no policy node for skill 'follow' is running"
    trials = [
        trial("room", "p0", True, [step("follow", True), step("sit", True)]),
        trial("room", "p0", False, [step("follow", True), step("sit", False, error="STEP_TIMEOUT",
                                                                 reason="sit on chair_1: not reached in 20.0 s")]),
        trial("room", "p0", False, [step("follow", False, error="POLICY_UNAVAILABLE", reason=lost),
                                    step("sit", False, not_run=True)]),
        trial("room", "p0", False, [step("follow", False, error="POLICY_UNAVAILABLE",
                                         reason=lost.replace("1.23, -0.50", "1.31, -0.42")),
                                    step("sit", False, not_run=True)]),
        trial("room", "wait", True, [step("wait", True)], wall=0.5, sim=1.0),
        trial("hall", "p1", False, [], error="UNKNOWN", msg="evaluation: worker 1 did not answer within 390 s"),
    ]
    rows = eval_report.aggregate(trials, order=[("room", "wait"), ("room", "p0"), ("hall", "p1")])
    assert [(r.scene, r.plan, r.trials, r.successes) for r in rows] == [
        ("room", "wait", 1, 1), ("room", "p0", 4, 1), ("hall", "p1", 1, 0)]
    p0 = rows[1]
    assert p0.success_rate == 0.25 and p0.steps == {"follow": [2, 4], "sit": [1, 2]}
    assert p0.failures.most_common() == [
        ("follow: POLICY_UNAVAILABLE: follow to (#, #) for chair_1: no policy node for skill 'follow' is running", 2),
        ("sit: STEP_TIMEOUT: sit on chair_1: not reached in # s", 1)]
    assert rows[2].failures.most_common() == [("UNKNOWN: evaluation: worker 1 did not answer within 390 s", 1)]
    summary = eval_report.overall(rows)
    assert summary["mean_success"] == round((1.0 + 0.25 + 0.0) / 3, 4) and summary["min_success"] == 0.0
    assert summary["min_plan"] == "hall/p1" and summary["trials"] == 6
    assert p0.to_json()["mean_wall_s"] == 1.0 and rows[0].to_json()["mean_sim_s"] == 1.0

    table = eval_report.render_table(rows, ["# Title"])
    lines = table.splitlines()
    assert lines[0] == "# Title" and "| scene | plan | trials | plan success | follow | sit | wait |" in table
    row = next(line for line in lines if line.startswith("| room | p0 |"))
    assert "| 4 | 25 % (1/4) | 2/4 | 1/2 | – |" in row
    assert "2× follow: POLICY_UNAVAILABLE" in row and "1× sit: STEP_TIMEOUT" in row
    assert "| **all** | 3 plans | 6 | 33 % (2/6) | 2/4 | 1/2 | 1/1 |" in table
    assert "mean 42 %, min 0 % (hall/p1)" in table


# --- the scheduler between trials -----------------------------------------------------------------
@pytest.mark.ros
def test_scheduler_takes_the_character_to_stand_after_a_reset_while_idle():
    from graph_harness import InProcessGraph

    from interscene_core.humanoid import humanoid_fingerprint
    from interscene_core.scene import compile_scene, load_scene, scene_path
    from interscene_core.scheduling import Seat
    from interscene_core.simulator import Simulator
    from interscene_scheduler.scheduler_node import SchedulerConfig, SchedulerNode
    from interscene_sim.conversions import state_to_msg

    sim = Simulator(compile_scene(load_scene(scene_path("living_room"))).model)
    start = state_to_msg(sim.state(), humanoid_fingerprint())
    for _ in range(3):
        sim.step_control()
    later = state_to_msg(sim.state(), humanoid_fingerprint())
    graph = InProcessGraph()
    node = SchedulerNode(SchedulerConfig(scene="living_room"), {"scene"}, context=graph.context)
    try:
        node._on_state(later)
        node.seat, node._target_times["sit"] = Seat("chair_1", "sit"), later.header.stamp.nanosec * 1e-9
        node._on_state(later)  # no reset: nothing forgotten
        assert node.seat is not None and node._target_times
        node._on_state(start)  # time went back while idle: standing, old target stamps dropped
        assert node.seat is None and not node._target_times
        assert node.status_msg(None).sim_resets == 0
        node.seat = Seat("chair_1", "sit")
        again = state_to_msg(sim.state(), humanoid_fingerprint())
        again.header.stamp, again.step, again.resets = start.header.stamp, start.step, 1
        node._on_state(again)  # a reset from step 0 to step 0: only the simulator's reset count shows it
        assert node.seat is None and node.status_msg(None).sim_resets == 1
        node._on_state(later)
        node.seat, node.current = Seat("chair_1", "sit"), object()  # an instruction runs: it handles the reset
        node._on_state(start)
        assert node.seat == Seat("chair_1", "sit")
    finally:
        node.current = None
        node.destroy_node()
        graph.close()


# --- end to end -----------------------------------------------------------------------------------
def evaluate(args, env, timeout=120):
    return subprocess.run(["ros2", "run", "interscene_scheduler", "evaluate", *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.ros
@pytest.mark.slow
def test_evaluate_runs_trials_in_two_workers_and_writes_results_and_table(child_env, tmp_path):
    out = tmp_path / "eval"
    result = evaluate(["--scenes", "living_room", "--plans", "stand_still,plan_0", "--trials", "2",
                       "--workers", "2", "--out", str(out), "--policies-dir", str(tmp_path / "no_policies")],
                      child_env)
    assert result.returncode == 0, result.stdout + result.stderr
    results = json.loads((out / "results.json").read_text())
    trials = results["trials"]
    assert len(trials) == 4 and results["skills"] == {
        "stand": {"checkpoint": None, "controller": "standing pose under PD (no checkpoint)"},
        "tuck": {"checkpoint": None, "controller": "scripted knee bend under PD (no checkpoint)"}}
    assert sorted((t["plan"], t["trial_index"]) for t in trials) == [
        ("plan_0", 0), ("plan_0", 1), ("stand_still", 0), ("stand_still", 1)]
    assert len(results["git"]["commit"] or "0" * 40) == 40 and results["config"]["trials"] == 2
    domains = {w["domain_id"] for w in results["workers"]}
    assert len(domains) == 2 and str(os.environ["ROS_DOMAIN_ID"]) not in map(str, domains)
    for t in trials:  # the trial seed fixes the start pose, the same for every plan of the scene
        expected = Perturbation.from_seed(eval_trials.trial_seed(1, "living_room", t["trial_index"]))
        assert t["perturbation"] == expected.to_json() and t["trial_seed"] == trial_seed(1, "living_room",
                                                                                          t["trial_index"])
    waits = [t for t in trials if t["plan"] == "stand_still"]
    assert all(t["success"] and [s["action"] for s in t["steps"]] == ["wait"] for t in waits)
    assert all(abs(t["end_root"][2] - 0.88) < 0.05 for t in waits), "the character should still stand"
    for t in (t for t in trials if t["plan"] == "plan_0"):
        first, rest = t["steps"][0], t["steps"][1:]
        assert (first["action"], first["success"], first["error_name"]) == ("follow", False, "POLICY_UNAVAILABLE")
        assert "no policy node for skill 'follow'" in first["reason"]
        assert rest and all(s["not_run"] for s in rest) and t["error_name"] == "POLICY_UNAVAILABLE"
    rows = {r["plan"]: r for r in results["rows"]}
    assert rows["stand_still"]["success_rate"] == 1.0 and rows["plan_0"]["success_rate"] == 0.0
    assert results["overall"]["mean_success"] == 0.5 and results["overall"]["min_success"] == 0.0

    table = (out / "table.md").read_text()
    assert "| living_room | stand_still | 2 | 100 % (2/2) |" in table
    assert "| living_room | plan_0 | 2 | 0 % (0/2) | 0/2 |" in table
    assert "2× follow: POLICY_UNAVAILABLE: follow to (#, #) for chair_1: no policy node for skill 'follow'" in table
    assert "mean 50 %, min 0 % (living_room/plan_0)" in table and table.strip() in result.stdout


@pytest.mark.ros
@pytest.mark.slow
def test_evaluate_starts_seated_trials_on_the_chair(child_env, tmp_path):
    """--start-on: the graph starts the character on chair_1 and every trial resets it there, in
    its own varied posture. The scheduler knows it is seated: waiting there is the sit policy's
    job, and with no checkpoints that step reports the missing sit policy."""
    from interscene_core.scene import load_scene, scene_path

    out = tmp_path / "eval"
    result = evaluate(["--scenes", "living_room", "--plan", "wait 1", "--start-on", "chair_1", "--trials", "2",
                       "--workers", "1", "--out", str(out), "--policies-dir", str(tmp_path / "no_policies")],
                      child_env)
    assert result.returncode == 0, result.stdout + result.stderr
    results = json.loads((out / "results.json").read_text())
    target = np.asarray(load_scene(scene_path("living_room")).object_infos["chair_1"].sit_target)
    trials = results["trials"]
    assert len(trials) == 2 and not any(t["success"] for t in trials)
    for t in trials:
        assert [(s["action"], s["error_name"]) for s in t["steps"]] == [("wait", "POLICY_UNAVAILABLE")]
        assert "wait 1 s (sit): no policy node for skill 'sit'" in t["steps"][0]["reason"]
    assert [t["perturbation"]["start_on"] for t in trials] == ["chair_1:sit"] * 2
    assert trials[0]["perturbation"] != trials[1]["perturbation"]
    for t in trials:
        assert np.linalg.norm(np.array([t["start_pose"]["x"], t["start_pose"]["y"]]) - target[:2]) < 0.25
        assert np.linalg.norm(np.asarray(t["end_root"]) - target) < 0.2, "the character should be on the chair"
    assert results["scenes"]["living_room"]["start_on"] == "chair_1:sit"
    assert "on furniture (living_room on chair_1:sit)" in (out / "table.md").read_text()


@pytest.mark.ros
def test_evaluate_rejects_unknown_scenes_and_plans(child_env, tmp_path):
    for args, text in ((["--scenes", "living_room,no_such_room"], "no bundled scene 'no_such_room'"),
                       (["--scenes", "office", "--plans", "stand_still"], "scene 'office' has no plan 'stand_still'"),
                       (["--plan", "sit on the lamp"], "UNKNOWN_OBJECT"),
                       (["--scenes", "office", "--plan", "wait 1", "--start-on", "lamp"], "unknown object 'lamp'"),
                       (["--scenes", "office", "--arrival-speed", "-0.1"], "--arrival-speed must be >= 0 m/s")):
        result = evaluate([*args, "--out", str(tmp_path / "eval")], child_env, timeout=60)
        assert result.returncode == 2 and text in result.stderr, result.stdout + result.stderr
    assert not (tmp_path / "eval").exists()


@pytest.mark.ros
def test_evaluate_exits_3_with_the_log_tail_when_a_graph_does_not_come_up(child_env, tmp_path):
    fake = tmp_path / "bin" / "ros2"  # a `ros2` that starts no node, only for the worker's graph
    fake.parent.mkdir()
    fake.write_text('#!/bin/sh\necho "fake ros2: cannot start $*" >&2\nexit 1\n')
    fake.chmod(0o755)
    env = dict(child_env, PATH=f"{fake.parent}{os.pathsep}{child_env['PATH']}")
    result = subprocess.run([sys.executable, "-m", "interscene_scheduler.scene_eval", "--scenes", "office", "--plan",
                             "wait 1", "--trials", "1", "--workers", "1", "--out", str(tmp_path / "eval")],
                            env=env, capture_output=True, text=True, timeout=90)
    assert result.returncode == 3, result.stdout + result.stderr
    assert "could not bring up the graph of scene 'office'" in result.stderr
    assert "node(s) exited during start-up" in result.stderr and "fake ros2: cannot start run" in result.stderr
    assert json.loads((tmp_path / "eval" / "results.json").read_text())["aborted"]["scene"] == "office"


def test_a_step_counts_as_not_run_only_with_the_runners_not_run_reason():
    from interscene_core.scheduling import codes
    from interscene_scheduler.step_runner import StepResult

    def result(success, code, reason):
        return StepResult("follow", "(0.00, -1.00)", success, 1.0, code, reason, float("nan"))

    assert result(False, codes.NONE, "not run: an earlier step failed").not_run
    assert result(False, codes.NONE, "not run (skipped): planning follow to (0.00, -1.00) failed").not_run
    interrupted = "follow to (0.00, -1.00): interrupted: the root under 0.69 m (0.52 m) for 0.5 s after getup"
    assert not result(False, codes.NONE, interrupted).not_run
    assert not result(False, codes.STEP_TIMEOUT, "not done after 20.0 s").not_run
    assert not result(True, codes.NONE, "within 0.3 m").not_run
