"""The tuck before a get-up from sitting: PD targets by hand, the controller, the scheduler's rule and
expansion."""

import numpy as np
import pytest

from interscene_core.controllers import make_controller
from interscene_core.humanoid import HEAD_BODY_ID, NUM_BODIES, NUM_DOF
from interscene_core.scene import load_scene, scene_path
from interscene_core.scheduling import Seat, StepRules, expand, resume_after_fall, retry_interaction
from interscene_core.scheduling.machine import CONTINUE, FELL, SUCCEEDED, evaluate, start_progress
from interscene_core.scheduling.steps import ExecStep, Step
from interscene_core.seated_tuck import (ANKLE_PITCH_DOFS, KNEE_DOFS, TUCK_ANKLE_PITCH, TUCK_KNEE, TUCK_RAMP_SECONDS,
                                         TUCK_SECONDS, needs_tuck, tuck_end_targets, tuck_pd_targets)
from interscene_core.state import CharacterState

START = np.linspace(-0.5, 0.5, NUM_DOF)
OTHERS = [k for k in range(NUM_DOF) if k not in KNEE_DOFS + ANKLE_PITCH_DOFS]


def test_the_knees_and_ankles_ramp_linearly_and_nothing_else_moves():
    assert KNEE_DOFS == (17, 24) and ANKLE_PITCH_DOFS == (19, 26)  # right_knee, left_knee, *_ankle_y
    np.testing.assert_allclose(tuck_pd_targets(START, 0.0), START)
    half = tuck_pd_targets(START, 0.5 * TUCK_RAMP_SECONDS)
    np.testing.assert_allclose(half[list(KNEE_DOFS)], 0.5 * (START[list(KNEE_DOFS)] + TUCK_KNEE))
    np.testing.assert_allclose(half[list(ANKLE_PITCH_DOFS)], 0.5 * (START[list(ANKLE_PITCH_DOFS)] + TUCK_ANKLE_PITCH))
    for elapsed in (TUCK_RAMP_SECONDS, TUCK_SECONDS, 10.0):
        np.testing.assert_allclose(tuck_pd_targets(START, elapsed), tuck_end_targets(START))
    end = tuck_end_targets(START)
    assert end[17] == end[24] == TUCK_KNEE and end[19] == end[26] == TUCK_ANKLE_PITCH
    np.testing.assert_array_equal(end[OTHERS], START[OTHERS])


def test_a_high_seat_holds_the_start_pose_and_batches_choose_per_row():
    assert needs_tuck(0.45) and not needs_tuck(0.6) and not needs_tuck(0.75)
    assert needs_tuck(0.65, below=0.7) and not needs_tuck(0.65)
    np.testing.assert_array_equal(tuck_pd_targets(START, 1.2, tuck=False), START)
    batch = tuck_pd_targets(np.stack([START, START]), np.array([2.0, 2.0]), needs_tuck(np.array([0.45, 0.72])))
    np.testing.assert_allclose(batch[0], tuck_end_targets(START))
    np.testing.assert_array_equal(batch[1], START)


def seated_state(time, root_height=0.45, head_height=1.1):
    body_pos = np.zeros((NUM_BODIES, 3))
    body_pos[:, 2] = 0.5
    body_pos[HEAD_BODY_ID, 2] = head_height
    return CharacterState(time=time, step=0, root_pos=np.array([0.0, 0.0, root_height]),
                          root_quat=np.array([1.0, 0, 0, 0]), root_lin_vel=np.zeros(3), root_ang_vel=np.zeros(3),
                          dof_pos=START.copy(), dof_vel=np.zeros(NUM_DOF), body_pos=body_pos,
                          body_quat=np.tile([1.0, 0, 0, 0], (NUM_BODIES, 1)), body_lin_vel=np.zeros((NUM_BODIES, 3)),
                          body_ang_vel=np.zeros((NUM_BODIES, 3)))


def test_the_controller_starts_from_its_first_state_and_forgets_it_on_reset():
    controller = make_controller("tuck")
    assert controller.skill == "tuck"
    np.testing.assert_allclose(controller.pd_targets(seated_state(3.0), None), START)
    later = seated_state(3.0 + 0.5 * TUCK_RAMP_SECONDS)
    later.dof_pos[:] = 0.0  # the start pose is the first state's, not the current one
    np.testing.assert_allclose(controller.pd_targets(later, None), tuck_pd_targets(START, 0.5 * TUCK_RAMP_SECONDS))
    controller.reset()
    np.testing.assert_allclose(controller.pd_targets(seated_state(9.0, root_height=0.7), None), START)
    np.testing.assert_allclose(controller.pd_targets(seated_state(12.0, root_height=0.7), None), START)
    with pytest.raises(ValueError, match="no checkpoint"):
        make_controller("tuck", "policies/getup")


def test_the_tuck_step_runs_its_duration_and_fails_on_a_fall():
    step = ExecStep("tuck", "tuck", 0, True, object_name="chair_1", duration_s=TUCK_SECONDS)
    progress = start_progress(step, 2.0)
    assert evaluate(step, progress, seated_state(2.0 + TUCK_SECONDS - 0.1), 2.0 + TUCK_SECONDS - 0.1).verdict == CONTINUE
    assert evaluate(step, progress, seated_state(2.0 + TUCK_SECONDS), 2.0 + TUCK_SECONDS).verdict == SUCCEEDED
    assert evaluate(step, progress, seated_state(2.5, head_height=0.2), 2.5).verdict == FELL


def test_the_tuck_step_ends_at_once_for_a_perched_character():
    """The root height at the step's first evaluation decides, as the controller's first state does."""
    step = ExecStep("tuck", "tuck", 0, True, object_name="chair_1", duration_s=TUCK_SECONDS)
    perched = evaluate(step, start_progress(step, 2.0), seated_state(2.0, root_height=0.64), 2.0)
    assert perched.verdict == SUCCEEDED
    assert perched.reason == "tuck chair_1: not needed (seated root 0.64 m, at least 0.6 m)"
    low = evaluate(step, start_progress(step, 2.0), seated_state(2.0, root_height=0.59), 2.0)
    assert low.verdict == CONTINUE and low.progress.start_root_height == 0.59
    assert evaluate(step, low.progress, seated_state(2.5, root_height=0.7), 2.5).verdict == CONTINUE


@pytest.fixture(scope="module")
def living():
    return load_scene(scene_path("living_room")).object_infos


def test_expansion_tucks_before_a_getup_from_sitting_only_when_asked(living):
    seated = Seat("chair_1", "sit")
    assert [s.action for s in expand([Step("getup")], living, seated)] == ["getup"]  # off by default
    out = expand([Step("getup")], living, seated, tuck_before_getup=True)
    assert [(s.action, s.skill, s.inserted) for s in out] == [("tuck", "tuck", True), ("getup", "getup", False)]
    assert out[0].duration_s == TUCK_SECONDS and out[0].target is None and out[0].describe() == "tuck chair_1"
    lying = expand([Step("getup")], living, Seat("sofa_2", "lie"), tuck_before_getup=True)
    assert [s.action for s in lying] == ["getup"]
    # an inserted get-up (sitting elsewhere first), the get-up before a retried sit, and the
    # re-expanded tail after a fall tuck too
    steps = [Step("sit", "chair_1"), Step("sit", "stool_1"), Step("getup")]
    out = expand(steps, living, tuck_before_getup=True)
    assert [s.action for s in out] == ["follow", "sit", "tuck", "getup", "follow", "sit", "tuck", "getup"]
    retried = retry_interaction(out, 1, living["chair_1"], root_height=0.5, tuck_before_getup=True)
    assert [s.action for s in retried[2:4]] == ["tuck", "getup"]
    assert [s.action for s in retry_interaction(out, 1, living["chair_1"], root_height=0.5)[2:3]] == ["getup"]
    resumed = resume_after_fall(steps, living, out, 5, (0.0, 0.0), tuck_before_getup=True)
    assert [s.action for s in resumed[6:]] == ["recover", "follow", "sit", "tuck", "getup"]
    assert StepRules().tuck_before_getup is True  # the committed get-up policy rises from tucked states
