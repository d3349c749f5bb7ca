"""The ROS-free scheduler: text instructions, expansion into executable steps, per-step rules.

Hand-derived values use the living_room scene: chair_1 stands at (1.6, 2.4) facing -y, its bounding
box's front face at y = 2.17, its approach point (1.6, 1.57), its sit target (1.6, 2.38, 0.55).
"""

import dataclasses
import math
import pathlib
import re

import numpy as np
import pytest

from interscene_core.humanoid import BODY_NAMES, NUM_BODIES, NUM_DOF
from interscene_core.planning import time_path
from interscene_core.scene import load_scene, scene_path
from interscene_core.scheduling import (ACTION_RULES, CONTINUE, FELL, REPLAN, RETRY_GETUP_BELOW, RETRY_RETREAT,
                                        STALLED, SUCCEEDED, TIMED_OUT, ExecStep, InstructionError, Seat, Step,
                                        StepRules, codes, evaluate, expand, getup_again, parse_text_instruction,
                                        policy_silence_reason, resume_after_fall, retry_interaction, seat_after,
                                        skill_for, standing_point, start_progress)
from interscene_core.scheduling.skills import (ALL_SKILLS, SKILL_OF_ACTION, checkpoint_dir,
                                               deployable_skills, has_checkpoint)
from interscene_core.standing_targets import LYING_HEAD_CLEARANCE, UPRIGHT_HEAD_HEIGHT
from interscene_core.state import CharacterState

REPO = pathlib.Path(__file__).resolve().parents[2]
ACTION_FILE = REPO / "ros_ws/src/interscene_msgs/action/ExecuteInstruction.action"
DT = 1.0 / 30.0


@pytest.fixture(scope="module")
def living():
    return load_scene(scene_path("living_room")).object_infos


@pytest.fixture(scope="module")
def office():
    return load_scene(scene_path("office")).object_infos


def state_at(root, t: float = 0.0, head_height: float = 1.34, root_vel=(0.0, 0.0, 0.0)) -> CharacterState:
    """A standing-like state: root at ``root`` (3,) moving at ``root_vel`` (3,) m/s, other bodies 0.5 m
    up, feet on the floor."""
    root = np.asarray(root, dtype=float)
    body_pos = np.tile(root, (NUM_BODIES, 1))
    body_pos[:, 2] = 0.5
    body_pos[0] = root
    body_pos[BODY_NAMES.index("head"), 2] = head_height
    for foot in ("right_foot", "left_foot"):
        body_pos[BODY_NAMES.index(foot), 2] = 0.05
    quat = np.tile([1.0, 0, 0, 0], (NUM_BODIES, 1))
    zeros3 = np.zeros((NUM_BODIES, 3))
    return CharacterState(t, int(round(t * 30)), root, np.array([1.0, 0, 0, 0]), np.asarray(root_vel, dtype=float),
                          np.zeros(3),
                          np.zeros(NUM_DOF), np.zeros(NUM_DOF), body_pos, quat, zeros3, zeros3.copy())


def run_rules(step, positions, t0=0.0, rules=StepRules(), head=lambda t: 1.34):
    """Evaluate ``step`` on one state per control step at ``positions`` (callable t -> root xyz)
    with the head at ``head(t)`` m until a verdict other than CONTINUE or 60 s; returns (decision,
    sim time)."""
    progress = start_progress(step, t0)
    t = t0
    while t < t0 + 60.0:
        t += DT
        decision = evaluate(step, progress, state_at(positions(t), t, head(t)), t, rules)
        progress = decision.progress
        if decision.verdict != CONTINUE:
            return decision, t
    return decision, t


def summary(exec_steps):
    return [(s.action, s.skill, s.object_name, s.inserted, s.source_index) for s in exec_steps]


# --- error codes -----------------------------------------------------------------------------------
def test_codes_are_the_action_file_codes():
    declared = dict(re.findall(r"^uint16 (\w+) = (\d+)$", ACTION_FILE.read_text(), flags=re.M))
    assert declared, "no constants found in the .action file"
    for name, value in declared.items():
        assert getattr(codes, name) == int(value), name
    assert set(codes.SCHEDULER_ERROR_NAMES.values()) == set(declared)
    assert codes.error_name(304) == "GOAL_OCCUPIED" and codes.error_name(codes.FELL) == "FELL"


# --- text instructions -----------------------------------------------------------------------------
@pytest.mark.parametrize("text, expected", [
    ("sit on chair_1, then lie on the first sofa", ["sit chair_1", "lie sofa_1"]),
    ("walk to 2.0 1.5 and wait 3 s", ["walk_to 2 1.5", "wait 3"]),
    ("get up", ["getup"]),
    ("wait 2; wait 1", ["wait 2", "wait 1"]),
    ("sit chair_1; getup chair_1; walk_to -0.5 -1.5", ["sit chair_1", "getup chair_1", "walk_to -0.5 -1.5"]),
    ("walk to (1.5, -0.5)", ["walk_to 1.5 -0.5"]),
    ("First sit on the 2nd chair. Then stand up, and finally rest on sofa_2",
     ["sit chair_2", "getup", "lie sofa_2"]),
    ("go to chair 1", ["walk_to 1.6 1.57"]),
    ("sit down on the last stool, then get up from stool_2", ["sit stool_2", "getup stool_2"]),
    ("wait", ["wait 5"]),
    ("walk to 0.5 .25", ["walk_to 0.5 0.25"]),
])
def test_text_is_parsed_into_steps(living, text, expected):
    assert [str(s) for s in parse_text_instruction(text, living)] == expected


def test_a_category_resolves_to_its_unique_object(office):
    assert parse_text_instruction("lie on the sofa, then get up", office) == [Step("lie", "sofa_1"),
                                                                            Step("getup")]
    assert parse_text_instruction("sit on the couch", office) == [Step("sit", "sofa_1")]


@pytest.mark.parametrize("text, code, clause, words", [
    ("dance wildly", codes.UNKNOWN_ACTION, 0, ["'dance wildly'", "unknown action 'dance'"]),
    ("sit on chair_1, then fly to the moon", codes.UNKNOWN_ACTION, 1, ["'fly to the moon'"]),
    ("sit on the lamp", codes.UNKNOWN_OBJECT, 0, ["'the lamp'", "sofa_1"]),
    ("sit on the chair", codes.UNKNOWN_OBJECT, 0, ["ambiguous", "chair_1, chair_2"]),
    ("sit on the third chair", codes.UNKNOWN_OBJECT, 0, ["only 2 chair"]),
    ("wait 1, sit", codes.MALFORMED_INSTRUCTION, 1, ["needs an object"]),
    ("walk to 1", codes.MALFORMED_INSTRUCTION, 0, ["two numbers"]),
    ("wait -3 s", codes.MALFORMED_INSTRUCTION, 0, ["> 0 s"]),
    ("   ", codes.MALFORMED_INSTRUCTION, None, ["empty"]),
])
def test_text_errors_name_what_cannot_be_parsed(living, text, code, clause, words):
    with pytest.raises(InstructionError) as caught:
        parse_text_instruction(text, living)
    assert caught.value.code == code and caught.value.step_index == clause
    for word in words:
        assert word in str(caught.value)


# --- expansion -------------------------------------------------------------------------------------
def test_paper_instruction_gets_follow_steps_and_getup_targets(living):
    steps = [Step("sit", "chair_1"), Step("getup", "chair_1"), Step("sit", "sofa_1")]
    out = expand(steps, living)
    assert summary(out) == [("follow", "follow", "chair_1", True, 0), ("sit", "sit", "chair_1", False, 0),
                            ("getup", "getup", "chair_1", False, 1), ("follow", "follow", "sofa_1", True, 2),
                            ("sit", "sit", "sofa_1", False, 2)]
    np.testing.assert_allclose(out[0].goal_xy, [1.6, 1.57], atol=1e-9)
    np.testing.assert_allclose(out[1].target, [1.6, 2.38, 0.55], atol=1e-9)
    # Standing point: 0.25 m in front of the front face (y = 2.17), at the standing root height.
    np.testing.assert_allclose(out[2].target, [1.6, 2.17 - 0.25, 0.89], atol=1e-9)
    np.testing.assert_allclose(out[3].goal_xy, living["sofa_1"].approach_point)
    assert all(s.path is None for s in out)


def test_getup_point_keeps_the_side_of_the_seat(living):
    sofa = living["sofa_1"]                                      # faces -y, front face at y = 2.05
    point = standing_point(sofa, np.array([-1.9, 2.4, 0.5]))     # the left end of the sofa
    np.testing.assert_allclose(point, [-1.9, 2.05 - 0.25, 0.89], atol=1e-9)


def test_sitting_elsewhere_first_gets_up_and_lying_uses_its_own_getup(living):
    out = expand([Step("sit", "chair_1"), Step("lie", "sofa_2"), Step("getup")], living)
    assert summary(out) == [("follow", "follow", "chair_1", True, 0), ("sit", "sit", "chair_1", False, 0),
                            ("getup", "getup", "chair_1", True, 1), ("follow", "follow", "sofa_2", True, 1),
                            ("sit", "sit", "sofa_2", True, 1),  # lying down starts from sitting
                            ("lie", "lie", "sofa_2", False, 1), ("getup", "getup_lying", "sofa_2", False, 2)]
    assert seat_after(out) is None and seat_after(out[:5]) == Seat("sofa_2", "sit")
    assert seat_after(out[:6]) == Seat("sofa_2", "lie")
    np.testing.assert_allclose(out[4].target, living["sofa_2"].sit_target)
    # already sitting on the sofa: no getup, no follow, no second sit
    out = expand([Step("sit", "sofa_2"), Step("lie", "sofa_2")], living)
    assert summary(out) == [("follow", "follow", "sofa_2", True, 0), ("sit", "sit", "sofa_2", False, 0),
                            ("lie", "lie", "sofa_2", False, 1)]


def test_a_lie_on_a_bed_aims_at_its_sit_target_and_on_a_sofa_in_front_of_its_lie_target(living):
    bedroom = load_scene(scene_path("bedroom_suite")).object_infos
    bed = bedroom["bed_1"]
    assert np.linalg.norm(bed.lie_target[:2] - bed.sit_target[:2]) > 0.5  # the mattress middle, the foot end
    out = expand([Step("lie", "bed_1"), Step("getup")], bedroom)
    assert [s.action for s in out] == ["follow", "sit", "lie", "getup"]
    np.testing.assert_allclose(out[1].target, bed.sit_target)
    np.testing.assert_allclose(out[2].target, bed.sit_target)  # lies back from where it sat
    np.testing.assert_allclose(out[3].target, standing_point(bed, bed.sit_target))
    sofa = living["sofa_2"]
    lie_on_sofa = expand([Step("lie", "sofa_2"), Step("getup")], living)
    np.testing.assert_allclose(lie_on_sofa[2].target, sofa.lie_target + 0.10 * np.append(sofa.facing, 0.0))
    # the get-up leaves where it lay: level with the lie target sideways, in front of the sofa
    np.testing.assert_allclose(lie_on_sofa[3].target, standing_point(sofa, sofa.lie_target))


def test_waits_use_stand_or_hold_the_posture(living):
    out = expand([Step("wait", duration_s=2.0), Step("sit", "chair_1"), Step("wait")], living)
    assert [(s.action, s.skill, s.duration_s) for s in out] == [
        ("wait", "stand", 2.0), ("follow", "follow", None), ("sit", "sit", None), ("wait", "sit", 5.0)]
    np.testing.assert_allclose(out[-1].target, living["chair_1"].sit_target)
    assert seat_after(out[-1:], Seat("chair_1", "sit")) == Seat("chair_1", "sit")


def test_a_walk_to_the_approach_point_makes_the_inserted_follow_unneeded(living):
    approach = tuple(living["chair_1"].approach_point)
    out = expand([Step("walk_to", point=approach), Step("sit", "chair_1")], living)
    assert [(s.action, s.inserted) for s in out] == [("follow", False), ("sit", False)]
    user_path = expand([Step("follow", waypoints=((0.0, 0.0), (1.0, 0.5)))], living, Seat("chair_1", "sit"))
    assert [(s.action, s.inserted) for s in user_path] == [("getup", True), ("follow", False)]
    np.testing.assert_allclose(user_path[1].waypoints, [[0.0, 0.0], [1.0, 0.5]])


@pytest.mark.parametrize("steps, seat, code, index, words", [
    ([Step("getup")], None, codes.MALFORMED_INSTRUCTION, 0, ["standing"]),
    ([Step("sit", "chair_1"), Step("getup", "chair_2")], None, codes.MALFORMED_INSTRUCTION, 1, ["on 'chair_1'"]),
    ([Step("getup", "chair_9")], Seat("chair_1", "sit"), codes.UNKNOWN_OBJECT, 0, ["chair_9"]),
    ([Step("sit", "coffee_table")], None, codes.ACTION_NOT_AFFORDED, 0, ["table", "'sit'"]),
    ([Step("lie", "chair_1")], None, codes.ACTION_NOT_AFFORDED, 0, ["affords: sit"]),
    ([Step("sit", "no_such_chair")], None, codes.UNKNOWN_OBJECT, 0, ["no_such_chair"]),
    ([Step("wait", duration_s=1.0), Step("dance")], None, codes.UNKNOWN_ACTION, 1, ["'dance'"]),
    ([Step("walk_to", point=(math.nan, 1.0))], None, codes.MALFORMED_INSTRUCTION, 0, ["finite"]),
    ([Step("follow")], None, codes.MALFORMED_INSTRUCTION, 0, ["waypoint"]),
    ([Step("follow", waypoints=((0, 0), (1, math.inf)))], None, codes.MALFORMED_INSTRUCTION, 0, ["waypoint 1"]),
    ([Step("wait", duration_s=-1.0)], None, codes.MALFORMED_INSTRUCTION, 0, ["positive"]),
    ([Step("wait", duration_s=math.nan)], None, codes.MALFORMED_INSTRUCTION, 0, ["positive"]),
    ([], None, codes.MALFORMED_INSTRUCTION, None, ["no steps"]),
])
def test_expansion_errors_have_codes_and_reasons(living, steps, seat, code, index, words):
    with pytest.raises(InstructionError) as caught:
        expand(steps, living, seat)
    assert caught.value.code == code and caught.value.step_index == index
    for word in words:
        assert word in str(caught.value)


def test_a_fall_inserts_a_recovery_and_resumes_from_a_standing_character(living):
    steps = [Step("sit", "chair_1"), Step("getup"), Step("sit", "stool_1")]
    out = expand(steps, living)
    fell_while_sitting = resume_after_fall(steps, living, out, 1, (1.5, 2.0))
    assert summary(fell_while_sitting)[:3] == summary(out)[:2] + [("recover", "getup_floor", None, True, 0)]
    np.testing.assert_allclose(fell_while_sitting[2].target, [1.5, 2.0, 0.89])
    assert summary(fell_while_sitting)[3:] == [
        ("follow", "follow", "chair_1", True, 0), ("sit", "sit", "chair_1", False, 0),
        ("getup", "getup", "chair_1", False, 1), ("follow", "follow", "stool_1", True, 2),
        ("sit", "sit", "stool_1", False, 2)]
    fell_while_getting_up = resume_after_fall(steps, living, out, 2, (1.6, 2.0))
    assert summary(fell_while_getting_up)[3:] == [("recover", "getup_floor", None, True, 1),
                                                  ("follow", "follow", "stool_1", True, 2),
                                                  ("sit", "sit", "stool_1", False, 2)]


# --- skills ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("action", sorted(ACTION_RULES))
def test_every_executable_action_has_a_rule_and_a_skill(action):
    seat = Seat("chair_1", "sit") if action == "getup" else None
    assert skill_for(action, seat) in ALL_SKILLS
    assert set(SKILL_OF_ACTION) == set(ACTION_RULES)


def test_checkpoints_are_found_by_skill_folder(tmp_path):
    assert deployable_skills(tmp_path) == ("stand", "tuck")
    folder = checkpoint_dir("sit", tmp_path)
    folder.mkdir()
    (folder / "policy.json").write_text("{}")
    assert not has_checkpoint("sit", tmp_path)
    (folder / "policy.safetensors").write_bytes(b"")
    assert has_checkpoint("sit", tmp_path) and deployable_skills(tmp_path) == ("stand", "tuck", "sit")


# --- per-step rules --------------------------------------------------------------------------------
def sit_step(living):
    return expand([Step("sit", "chair_1")], living)[1]


def test_completion_needs_the_dwell_inside_the_success_radius(living):
    step = sit_step(living)
    target = step.target
    # Outside (0.3 m) until t = 2 s, inside (0.15 m) from then on: done 1 s after entering.
    decision, t = run_rules(step, lambda t: target + ([0, 0.3, 0] if t < 2.0 else [0, 0.15, 0]))
    assert decision.verdict == SUCCEEDED and decision.code == codes.NONE
    assert t == pytest.approx(3.0, abs=1.5 * DT)
    assert decision.distance == pytest.approx(0.15)


def test_leaving_the_radius_restarts_the_dwell(living):
    step = sit_step(living)
    target = step.target
    # Inside for 0.8 s, out for 0.2 s, back in: the dwell starts again at t = 1.0 s.
    def root(t):
        return target + ([0, 0.1, 0] if t < 0.8 or t >= 1.0 else [0, 0.5, 0])
    decision, t = run_rules(step, root)
    assert decision.verdict == SUCCEEDED and t == pytest.approx(2.0, abs=1.5 * DT)


NO_STALL = StepRules(stall_s=0.0)


def test_a_step_that_never_arrives_times_out_with_its_closest_distance(living):
    step = sit_step(living)
    decision, t = run_rules(step, lambda t: step.target + [0.0, 0.5, 0.0], rules=NO_STALL)
    assert decision.verdict == TIMED_OUT and decision.code == codes.STEP_TIMEOUT
    assert t == pytest.approx(20.0, abs=1.5 * DT)
    assert "closest 0.50 m" in decision.reason and "20.0 s" in decision.reason


def test_a_sit_without_progress_stalls(living):
    step = sit_step(living)
    # 0.5 m away and still: stalled 8 s after the first state (t = DT), which sets the first mark.
    decision, t = run_rules(step, lambda t: step.target + [0.0, 0.5, 0.0])
    assert decision.verdict == STALLED and decision.code == codes.STEP_TIMEOUT
    assert t == pytest.approx(8.0 + 2 * DT, abs=0.5 * DT)
    assert "stalled: not 5 cm closer" in decision.reason and "in 8 s" in decision.reason
    assert "closest 0.50 m" in decision.reason
    # Creeping 1 cm/s from 1.0 m: the mark moves every 5 s (at 0.95, 0.90, ...): never stalled;
    # it reaches 0.2 m only after 80 s, so the time limit ends it at 20 s.
    decision, t = run_rules(step, lambda t: step.target + [0.0, 1.0 - 0.01 * t, 0.0])
    assert decision.verdict == TIMED_OUT and t == pytest.approx(20.0, abs=1.5 * DT)
    # 4 cm in 6 s is not progress: the mark set at the start (0.60 m) is never beaten by 5 cm.
    decision, t = run_rules(step, lambda t: step.target + [0.0, 0.6 - 0.04 * min(t, 6.0) / 6.0, 0.0])
    assert decision.verdict == STALLED and t == pytest.approx(8.0 + 2 * DT, abs=0.5 * DT)
    # Inside the radius but not yet for the dwell: not stalled; with stall_s 0 never.
    decision, t = run_rules(step, lambda t: step.target + [0.0, 0.5 if t < 6.5 else 0.15, 0.0],
                            rules=StepRules(stall_s=7.0))
    assert decision.verdict == SUCCEEDED and t == pytest.approx(7.5, abs=1.5 * DT)
    lie = expand([Step("lie", "sofa_1")], living, Seat("sofa_1", "sit"))[0]
    decision, t = run_rules(lie, lambda t: lie.target + [0.0, 0.5, 0.0])
    assert lie.action == "lie" and decision.verdict == TIMED_OUT  # only sits stall


def test_a_stalled_sit_is_retried_from_beyond_its_approach_point(living):
    steps = [Step("sit", "chair_1"), Step("getup")]
    out = expand(steps, living)
    retried = retry_interaction(out, 1, living["chair_1"], root_height=0.85)  # standing (crouched a little)
    assert summary(retried) == summary(out)[:2] + [
        ("follow", "follow", "chair_1", True, 0), ("follow", "follow", "chair_1", True, 0),
        ("sit", "sit", "chair_1", True, 0)] + summary(out)[2:]
    # chair_1 faces -y with its approach point at (1.6, 1.57): the retreat is 0.8 m further out.
    assert RETRY_RETREAT == 0.8
    np.testing.assert_allclose(retried[2].goal_xy, [1.6, 1.57 - 0.8], atol=0.01)
    np.testing.assert_allclose(retried[3].goal_xy, [1.6, 1.57], atol=0.01)
    assert retried[2].skippable and not retried[3].skippable
    np.testing.assert_allclose(retried[4].target, out[1].target)
    assert seat_after(retried) == seat_after(out)
    # Stalled low (root under 0.69 m: on the seat off its target): it gets up before the retreat.
    assert RETRY_GETUP_BELOW == pytest.approx(0.69)
    seated = retry_interaction(out, 1, living["chair_1"], root_height=0.6)
    assert summary(seated)[2] == ("getup", "getup", "chair_1", True, 0)
    np.testing.assert_allclose(seated[2].target, standing_point(living["chair_1"], living["chair_1"].sit_target))
    assert summary(seated)[3:] == summary(retried)[2:]


def test_a_getup_is_engaged_again_after_its_tuck(living):
    out = expand([Step("sit", "chair_1"), Step("getup"), Step("walk_to", point=(0.0, -1.0))], living,
                 tuck_before_getup=True)
    assert [s.action for s in out] == ["follow", "sit", "tuck", "getup", "follow"]
    getup = out[3]
    # after the failed get-up (index 3): its tuck and a copy of it, marked inserted, then the rest
    again = getup_again(out, 4, getup, tuck_before_getup=True)
    assert summary(again) == summary(out)[:4] + [("tuck", "tuck", "chair_1", True, 1),
                                                  ("getup", "getup", "chair_1", True, 1)] + summary(out)[4:]
    np.testing.assert_allclose(again[5].target, getup.target)
    # before a follow (index 4) that would start from the seat; no tuck where the scheduler tucks none
    assert summary(getup_again(out, 4, getup)) == summary(out)[:4] + [("getup", "getup", "chair_1", True, 1)] \
        + summary(out)[4:]
    # from lying: the getup_lying skill, never a tuck
    lying = expand([Step("getup")], living, Seat("sofa_1", "lie"), tuck_before_getup=True)
    assert summary(getup_again(lying, 1, lying[0], tuck_before_getup=True)) == [
        ("getup", "getup_lying", "sofa_1", False, 0), ("getup", "getup_lying", "sofa_1", True, 0)]
    # a follow interrupted by sitting back down (index 4): the tuck, the get-up, the follow again, unplanned
    planned = dataclasses.replace(out[4], path=time_path(np.array([[0.0, 0.0], [1.0, 0.0]]), 1.0))
    resumed = getup_again(out[:4] + [planned], 5, getup, tuck_before_getup=True, then=planned)
    assert [(s.action, s.inserted) for s in resumed[4:]] == [("follow", False), ("tuck", True), ("getup", True),
                                                             ("follow", True)]
    assert resumed[7].path is None and np.allclose(resumed[7].goal_xy, out[4].goal_xy)
    with pytest.raises(ValueError, match="needs a getup step"):
        getup_again(out, 1, out[0])


def test_a_fall_is_detected_except_while_recovering(living):
    step = sit_step(living)
    fallen = state_at(step.target, 1.0, head_height=0.2)
    decision = evaluate(step, start_progress(step, 0.0), fallen, 1.0)
    assert decision.verdict == FELL and decision.code == codes.FELL and "head at 0.20 m" in decision.reason
    recover = ExecStep("recover", "getup_floor", -1, True, target=np.array([0.0, 0.0, 0.89]))
    lying = state_at([0.0, 0.0, 0.15], 1.0, head_height=0.2)
    assert evaluate(recover, start_progress(recover, 0.0), lying, 1.0).verdict == CONTINUE
    decision, t = run_rules(recover, lambda t: [0.3, 0.0, 0.15 if t < 2.0 else 0.85])
    assert decision.verdict == SUCCEEDED and t == pytest.approx(3.0, abs=1.5 * DT)


def test_a_getup_counts_only_upright(living):
    """The root at the get-up target with the head at 0.95 m (arched against the backrest) is not
    standing: the step times out saying so; the head at 1.25 m from t = 4 s succeeds at 5 s."""
    getup = expand([Step("getup", "chair_1")], living, Seat("chair_1", "sit"))[0]
    at_target = lambda t: getup.target + [0.0, 0.05, 0.0]  # noqa: E731
    decision, t = run_rules(getup, at_target, head=lambda t: 0.95)
    assert decision.verdict == TIMED_OUT and t == pytest.approx(15.0, abs=1.5 * DT)
    assert "not upright" in decision.reason and f"{UPRIGHT_HEAD_HEIGHT:.2f} m" in decision.reason
    decision, t = run_rules(getup, at_target, head=lambda t: 0.95 if t < 4.0 else 1.25)
    assert decision.verdict == SUCCEEDED and t == pytest.approx(5.0, abs=1.5 * DT)
    sit = sit_step(living)  # sitting needs no upright head
    decision, t = run_rules(sit, lambda t: sit.target, head=lambda t: 0.9)
    assert decision.verdict == SUCCEEDED and t == pytest.approx(1.0, abs=1.5 * DT)


def test_a_lie_counts_only_lying(living):
    """Sitting on the sofa's edge at the lie target (head 0.7 m above it) is not lying: the step
    times out saying so; the head 0.05 m above the target from t = 3 s succeeds at 4 s."""
    lie = expand([Step("lie", "sofa_1")], living)[2]  # follow, sit, lie
    assert lie.action == "lie"
    at_target = lambda t: lie.target + [0.0, 0.05, 0.0]  # noqa: E731
    decision, t = run_rules(lie, at_target, head=lambda t: lie.target[2] + 0.7)
    assert decision.verdict == TIMED_OUT and t == pytest.approx(20.0, abs=1.5 * DT)
    assert "not lying" in decision.reason and f"{LYING_HEAD_CLEARANCE:.2f} m" in decision.reason
    decision, t = run_rules(lie, at_target, head=lambda t: lie.target[2] + (0.7 if t < 3.0 else 0.05))
    assert decision.verdict == SUCCEEDED and t == pytest.approx(4.0, abs=1.5 * DT)


def test_a_wait_succeeds_after_its_duration():
    wait = ExecStep("wait", "stand", 0, duration_s=2.5)
    decision, t = run_rules(wait, lambda t: [0.0, 0.0, 0.88])
    assert decision.verdict == SUCCEEDED and t == pytest.approx(2.5, abs=1.5 * DT)


def straight_follow(length=3.0, speed=1.0):
    path = time_path(np.array([[0.0, 0.0], [length, 0.0]]), speed=speed, dt=0.1)
    return ExecStep("follow", "follow", 0, goal_xy=np.array([length, 0.0])).with_path(path)


def test_a_tracked_path_completes_at_its_end():
    step = straight_follow()                                      # 3 s at 1 m/s
    decision, t = run_rules(step, lambda t: [min(t, 3.0) - 0.1, 0.05, 0.88])
    assert decision.verdict == SUCCEEDED
    # Within the 0.3 m arrival radius once 3.1 - t <= sqrt(0.3^2 - 0.05^2) = 0.2958, i.e. from
    # t = 2.804 s, then 0.3 s of dwell.
    assert t == pytest.approx(3.104, abs=1.5 * DT)
    assert "within 0.3 m" in decision.reason


def test_follow_arrives_within_its_own_radius(living):
    """0.25 m from the end completes a follow step (arrival radius 0.3 m) but not a sit step (0.2 m)."""
    step = straight_follow()
    decision, _ = run_rules(step, lambda t: [min(t, 3.0) - 0.25, 0.0, 0.88])
    assert decision.verdict == SUCCEEDED
    decision, _ = run_rules(step, lambda t: [min(t, 3.0) - 0.25, 0.0, 0.88], rules=StepRules(arrival_radius=0.2))
    assert decision.verdict == TIMED_OUT
    sit = sit_step(living)
    decision, _ = run_rules(sit, lambda t: sit.target + [0.0, 0.25, 0.0], rules=NO_STALL)
    assert decision.verdict == TIMED_OUT


def test_follow_arrives_only_once_the_root_has_slowed_down():
    """Inside the radius a root faster than arrival_speed (0.3 m/s) has not arrived yet: the sit or
    lie after the follow step is trained to start near rest."""
    step = straight_follow()

    def verdict_at(t, speed, rules=StepRules()):
        progress = start_progress(step, 0.0)
        for k in range(int(round(t / DT))):
            now = (k + 1) * DT
            decision = evaluate(step, progress, state_at([2.9, 0.0, 0.88], now, root_vel=(0.0, speed, 0.0)), now, rules)
            progress = decision.progress
        return decision.verdict

    assert verdict_at(3.0, 0.31) == CONTINUE              # walking through the end at 0.31 m/s
    assert verdict_at(0.5, 0.29) == SUCCEEDED             # 0.29 m/s: arrived after the 0.3 s dwell
    assert verdict_at(0.5, 1.0, StepRules(arrival_speed=0.0)) == SUCCEEDED  # 0: no speed bound


def test_drifting_from_the_timed_path_asks_for_a_replan():
    step = straight_follow()
    # The character does not move: the due position runs away at 1 m/s; the 0.6 m drift is reached
    # at 0.6 s but a new path gets min_replan_interval_s = 1 s first.
    decision, t = run_rules(step, lambda t: [0.0, 0.0, 0.88])
    assert decision.verdict == REPLAN and t == pytest.approx(1.0, abs=1.5 * DT)
    assert "root 1.00 m from its timed path (> 0.6 m)" in decision.reason
    # After a re-plan at t = 5 s (the path starts again there), the same root is on time.
    progress = decision.progress.replanned(5.0)
    assert progress.replans == 1
    assert evaluate(step, progress, state_at([0.0, 0.0, 0.88], 5.2), 5.2).verdict == CONTINUE


def test_follow_time_limit_scales_with_the_path():
    step = straight_follow(length=2.0, speed=0.5)                 # 4 s path: limit 2 x 4 + 10 s
    rules = StepRules(drift_radius=100.0)
    decision, t = run_rules(step, lambda t: [0.0, 1.0, 0.88], rules=rules)
    assert decision.verdict == TIMED_OUT and t == pytest.approx(18.0, abs=1.5 * DT)


def test_policy_silence():
    # Activated at 10 s: a first target may take policy_start_s = 8 s (discovery of a new publisher).
    assert policy_silence_reason("sit", None, 10.0, 17.9) == ""
    assert "8.10 s of simulation time since it was activated" in policy_silence_reason("sit", None, 10.0, 18.1)
    # Once it publishes, 0.5 s of silence counts as lost.
    assert policy_silence_reason("sit", 12.0, 10.0, 12.4) == ""
    assert "0.70 s of simulation time since its last one" in policy_silence_reason("sit", 12.0, 10.0, 12.7)
    # Targets from before the activation do not count.
    assert policy_silence_reason("sit", 3.0, 10.0, 17.0) == ""
    assert policy_silence_reason("sit", 3.0, 10.0, 18.2) != ""
