"""Policy checkpoints: export -> load round trip (numpy = torch), refusals, the learned sit controller."""

import json

import mujoco
import numpy as np
import pytest
import torch

from interscene_core import checkpoint as ckpt
from interscene_core.actions import action_to_pd_target
from interscene_core import humanoid as h
from interscene_core.controllers import Goal, make_controller
from interscene_core.scene.furniture import build_chair, place_furniture
from interscene_core.state import character_state_from_mjdata
from interscene_training.checkpointing import export_policy
from interscene_training.networks import ActorCritic


@pytest.fixture
def model():
    torch.manual_seed(0)
    net = ActorCritic(252, 28, (32, 16), (8,), log_std=-2.9)
    net.obs_norm.update(torch.randn(500, 252, dtype=torch.float64) * 2 + 1)
    with torch.no_grad():
        net.actor.output_layer.weight.normal_(0, 0.3)
    return net


@pytest.fixture
def exported(model, tmp_path):
    return export_policy(tmp_path / "policy", "sit", model, {"env_steps": 123})


def test_numpy_inference_equals_torch(model, exported):
    policy = ckpt.load_policy(exported)
    obs = np.random.default_rng(0).normal(0, 3, (5, 252)).astype(np.float32)
    expected = model.action_mean(torch.from_numpy(obs)).detach().numpy()
    np.testing.assert_allclose(policy.action_mean(obs), expected, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(policy.action_mean(obs[0]), expected[0], rtol=1e-4, atol=1e-5)
    assert policy.skill == "sit" and policy.contract["training"]["env_steps"] == 123
    for path in (exported.with_suffix(".safetensors"), exported.with_suffix(""), exported.parent):
        assert ckpt.load_policy(path).obs_size == 252


def rewrite(path, change):
    contract = json.loads(path.read_text())
    change(contract)
    path.write_text(json.dumps(contract))


@pytest.mark.parametrize("change, message", [
    (lambda c: c["joint_order"].reverse(), "joint order differs at index 0"),
    (lambda c: c["humanoid"].update(fingerprint="0" * 64), "humanoid model"),
    (lambda c: c["observation"]["layout"][1].update(size=41), "observation layout"),
    (lambda c: c["pd"]["kp"].__setitem__(3, 1.0), "PD kp differs for neck_x"),
    (lambda c: c["control"].update(control_hz=60.0), "control control_hz"),
    (lambda c: c["network"]["layers"][0].update(shape=[33, 252]), "layer 0"),
    (lambda c: c.update(format_version=99), "format"),
])
def test_mismatches_are_refused_with_what_differs(exported, change, message):
    rewrite(exported, change)
    with pytest.raises(ckpt.PolicyMismatchError, match=message):
        ckpt.load_policy(exported)


def test_every_difference_is_listed(exported):
    def two_changes(c):
        c["joint_order"][0], c["humanoid"]["fingerprint"] = "tail", "f" * 64
    rewrite(exported, two_changes)
    with pytest.raises(ckpt.PolicyMismatchError) as error:
        ckpt.load_policy(exported)
    assert "joint order" in str(error.value) and "humanoid model" in str(error.value)


def test_wrong_skill_and_tampered_weights_are_refused(exported):
    with pytest.raises(ckpt.PolicyMismatchError, match="expected 'getup'"):
        ckpt.load_policy(exported, skill="getup")
    weights = exported.with_suffix(".safetensors")
    data = bytearray(weights.read_bytes())
    data[-1] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(ckpt.PolicyMismatchError, match="sha256"):
        ckpt.load_policy(exported)


def test_learned_sit_controller_drives_the_simulator(model, exported):
    import interscene_core.learned_controllers  # noqa: F401  (registers "sit")

    controller = make_controller("sit", str(exported))
    mj_model = h.build_humanoid_model()
    data = mujoco.MjData(mj_model)
    mujoco.mj_forward(mj_model, data)
    state = character_state_from_mjdata(mj_model, data, 0)
    geometry = build_chair(0.45, 0.48, 0.46, 0.45)
    chair = place_furniture("chair", "chair", "primitive", geometry, 2.0, 0.0, np.pi)
    targets = controller.pd_targets(state, Goal(target=chair.sit_target, extra={"object": chair}))
    same = controller.pd_targets(state, Goal(target=chair.sit_target, extra={
        "bbox_corners": chair.bbox_corners, "facing": chair.facing}))
    assert targets.shape == (28,) and np.isfinite(targets).all()
    np.testing.assert_array_equal(targets, same)
    obs = controller.observation(state, Goal(target=chair.sit_target, extra={"object": chair}))
    expected = model.action_mean(torch.from_numpy(obs.astype(np.float32))).detach().numpy()
    np.testing.assert_allclose(targets, action_to_pd_target(expected), rtol=1e-4, atol=1e-5)
    with pytest.raises(ValueError, match="bbox_corners"):
        controller.pd_targets(state, Goal(target=chair.sit_target))
    with pytest.raises(ValueError, match="checkpoint"):
        make_controller("sit", None)
