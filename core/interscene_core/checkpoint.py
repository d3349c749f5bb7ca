"""Deployable policy checkpoints: safetensors weights + a JSON contract, loaded without training code.

A policy is two sibling files, ``<stem>.safetensors`` (float32 tensors) and ``<stem>.json`` (the
contract). Nothing is ever unpickled. The contract records:

* ``format`` / ``format_version`` and the ``skill`` ("sit", ...);
* ``humanoid``: `humanoid.humanoid_fingerprint()` and version of the model it was trained on;
* ``joint_order`` (DOF_NAMES: action i drives that hinge) and ``body_order`` (BODY_NAMES);
* ``control``: physics timestep (s), substeps, control rate (Hz);
* ``pd``: the position actuators' kp / kd and the action -> PD target offset / scale (rad);
* ``observation``: frame ("heading", see features.py) and layout, a list of {name, size} slices;
* ``normalizer``: tensor names of the observation mean / variance, eps and clip;
* ``network``: an MLP (ReLU) as a list of layers {weight, bias, shape [out, in]}, the action
  size and the (fixed) log-std of the Gaussian it was trained with;
* ``weights_sha256`` of the safetensors file, and free-form ``training`` statistics.

`load_policy` refuses a checkpoint whose format, skill layout, humanoid, joint order, PD gains,
control rates or tensor shapes differ from this build, with a message that lists every difference.
Inference (`Policy.action_mean`) is plain numpy: normalise, clip, MLP, deterministic mean action.
"""

from __future__ import annotations

import hashlib
import json
import pathlib
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from safetensors.numpy import load_file, save_file

from .actions import PD_OFFSET, PD_SCALE, action_to_pd_target
from .features import Layout, layout_size, layout_to_json, observation_layout
from .humanoid import (BODY_NAMES, DOF_NAMES, HUMANOID_VERSION, KD, KP, NUM_DOF, PhysicsConfig,
                       humanoid_fingerprint)

FORMAT = "interscene-policy"
FORMAT_VERSION = 1


class PolicyMismatchError(ValueError):
    """The checkpoint does not fit this build; the message lists what differs."""


def policy_paths(path: str | pathlib.Path) -> tuple[pathlib.Path, pathlib.Path]:
    """(policy JSON, safetensors) of a policy given as either file, their stem, or a folder holding policy.*."""
    path = pathlib.Path(path)
    if path.is_dir():
        path = path / "policy"
    if path.suffix in (".json", ".safetensors"):
        path = path.with_suffix("")
    return path.with_suffix(".json"), path.with_suffix(".safetensors")


def _sha256(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def build_contract(skill: str, layer_names: list[tuple[str, str]], weights: Mapping[str, np.ndarray],
                   log_std: float, normalizer: Mapping[str, Any],
                   training: Mapping[str, Any] | None = None,
                   physics: PhysicsConfig = PhysicsConfig()) -> dict:
    """The contract of an MLP policy for `skill` on this build's humanoid.

    `layer_names`: (weight name, bias name) per linear layer, input to output; `normalizer`:
    {"mean": name, "var": name, "eps": float, "clip": float}.
    """
    layout = observation_layout(skill)
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "skill": skill,
        "humanoid": {"fingerprint": humanoid_fingerprint(), "version": HUMANOID_VERSION},
        "joint_order": list(DOF_NAMES),
        "body_order": list(BODY_NAMES),
        "control": {"timestep": physics.timestep, "substeps": physics.substeps,
                    "control_hz": physics.control_hz},
        "pd": {"kp": KP.tolist(), "kd": KD.tolist(), "action_offset": PD_OFFSET.tolist(),
               "action_scale": PD_SCALE.tolist()},
        "observation": {"frame": "heading", "size": layout_size(layout),
                        "layout": layout_to_json(layout)},
        "normalizer": dict(normalizer),
        "network": {
            "type": "mlp", "activation": "relu", "action_size": NUM_DOF, "log_std": float(log_std),
            "output": "action mean in [-1, 1] per joint_order entry (clipped when applied)",
            "layers": [{"weight": w, "bias": b, "shape": list(np.shape(weights[w]))}
                       for w, b in layer_names],
        },
        "training": dict(training or {}),
    }


def save_policy(path: str | pathlib.Path, weights: Mapping[str, np.ndarray], contract: dict) -> pathlib.Path:
    """Write ``<stem>.safetensors`` then ``<stem>.json`` (with the weights' sha256); returns the
    json path. Each file is written to a temporary name and renamed, so readers never see half."""
    json_path, tensor_path = policy_paths(path)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in weights.items()}
    tmp = tensor_path.with_name(tensor_path.name + ".tmp")
    save_file(arrays, str(tmp), metadata={"format": FORMAT, "skill": contract["skill"]})
    tmp.replace(tensor_path)
    contract = dict(contract, weights_sha256=_sha256(tensor_path))
    tmp = json_path.with_name(json_path.name + ".tmp")
    tmp.write_text(json.dumps(contract, indent=1))
    tmp.replace(json_path)
    return json_path


def contract_differences(contract: dict, weights: Mapping[str, np.ndarray] | None = None,
                         physics: PhysicsConfig = PhysicsConfig()) -> list[str]:
    """Every way `contract` (and its `weights`) differs from what this build expects."""
    problems = []
    if contract.get("format") != FORMAT or contract.get("format_version") != FORMAT_VERSION:
        return [f"format {contract.get('format')!r} v{contract.get('format_version')} "
                f"(this build reads {FORMAT!r} v{FORMAT_VERSION})"]
    skill = contract.get("skill")
    try:
        expected_layout: Layout = observation_layout(skill)
        if contract["observation"]["layout"] != layout_to_json(expected_layout):
            problems.append(f"observation layout for '{skill}': checkpoint "
                            f"{_layout_text(contract['observation']['layout'])}, this build "
                            f"{_layout_text(layout_to_json(expected_layout))}")
    except ValueError as error:
        problems.append(str(error))
    fingerprint = contract["humanoid"]["fingerprint"]
    if fingerprint != humanoid_fingerprint():
        problems.append(f"humanoid model: checkpoint {contract['humanoid']['version']} "
                        f"{fingerprint[:12]}..., this build {HUMANOID_VERSION} "
                        f"{humanoid_fingerprint()[:12]}...")
    problems += _list_difference("joint order", contract["joint_order"], list(DOF_NAMES))
    problems += _list_difference("body order", contract["body_order"], list(BODY_NAMES))
    for key, ours in (("kp", KP), ("kd", KD), ("action_offset", PD_OFFSET), ("action_scale", PD_SCALE)):
        theirs = np.asarray(contract["pd"][key], dtype=float)
        if theirs.shape != ours.shape or not np.allclose(theirs, ours, rtol=1e-9, atol=1e-12):
            bad = [DOF_NAMES[i] for i in np.flatnonzero(~np.isclose(theirs, ours))] \
                if theirs.shape == ours.shape else ["(size)"]
            problems.append(f"PD {key} differs for {', '.join(bad)}")
    ours_control = {"timestep": physics.timestep, "substeps": physics.substeps,
                    "control_hz": physics.control_hz}
    for key, value in ours_control.items():
        if not np.isclose(contract["control"][key], value):
            problems.append(f"control {key}: checkpoint {contract['control'][key]}, this build {value}")
    if weights is not None:
        problems += _weight_differences(contract, weights)
    return problems


def _layout_text(layout: list[dict]) -> str:
    return "[" + ", ".join(f"{s['name']}:{s['size']}" for s in layout) + "]"


def _list_difference(what: str, theirs: list, ours: list) -> list[str]:
    if theirs == ours:
        return []
    for i, (a, b) in enumerate(zip(theirs, ours)):
        if a != b:
            return [f"{what} differs at index {i}: checkpoint {a!r}, this build {b!r}"]
    return [f"{what}: checkpoint has {len(theirs)} entries, this build {len(ours)}"]


def _weight_differences(contract: dict, weights: Mapping[str, np.ndarray]) -> list[str]:
    problems = []
    network, norm = contract["network"], contract["normalizer"]
    obs_size = contract["observation"]["size"]
    expected_in = obs_size
    for k, layer in enumerate(network["layers"]):
        for key in ("weight", "bias"):
            if layer[key] not in weights:
                problems.append(f"layer {k}: tensor '{layer[key]}' missing")
        if problems:
            continue
        w, b = weights[layer["weight"]], weights[layer["bias"]]
        if list(w.shape) != layer["shape"] or w.shape[1] != expected_in or b.shape != (w.shape[0],):
            problems.append(f"layer {k}: weight {tuple(w.shape)} / bias {tuple(b.shape)}, "
                            f"declared {tuple(layer['shape'])} with input {expected_in}")
        expected_in = w.shape[0]
    if not problems and expected_in != network["action_size"]:
        problems.append(f"network output {expected_in}, action size {network['action_size']}")
    if network["action_size"] != NUM_DOF:
        problems.append(f"action size {network['action_size']}, this humanoid has {NUM_DOF} DoF")
    for key in ("mean", "var"):
        name = norm.get(key)
        if name not in weights or weights[name].shape != (obs_size,):
            problems.append(f"normalizer {key} '{name}' missing or not of size {obs_size}")
    return problems


@dataclass(frozen=True, eq=False)
class Policy:
    """A loaded policy: numpy inference, batch-1 or batched (float32 inside)."""

    contract: dict
    layers: tuple[tuple[np.ndarray, np.ndarray], ...]  # (W^T (in, out), b (out,)) per layer
    obs_mean: np.ndarray
    obs_inv_std: np.ndarray
    obs_clip: float

    @property
    def skill(self) -> str:
        return self.contract["skill"]

    @property
    def obs_size(self) -> int:
        return int(self.contract["observation"]["size"])

    def action_mean(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions (..., 28) for observations (..., obs_size) built by features.py."""
        x = np.asarray(obs, dtype=np.float32)
        if x.shape[-1] != self.obs_size:
            raise ValueError(f"observation has {x.shape[-1]} features, policy expects {self.obs_size}")
        x = np.clip((x - self.obs_mean) * self.obs_inv_std, -self.obs_clip, self.obs_clip)
        for weight_t, bias in self.layers[:-1]:
            x = np.maximum(x @ weight_t + bias, 0.0)
        weight_t, bias = self.layers[-1]
        return x @ weight_t + bias

    def pd_targets(self, obs: np.ndarray) -> np.ndarray:
        """PD targets (..., 28) in rad (actions clipped to +-1, then actions.action_to_pd_target)."""
        return action_to_pd_target(self.action_mean(obs))


def read_contract(path: str | pathlib.Path) -> dict:
    json_path, _ = policy_paths(path)
    return json.loads(json_path.read_text())


def load_policy(path: str | pathlib.Path, skill: str | None = None) -> Policy:
    """Load ``<stem>.json`` + ``<stem>.safetensors`` (path: either file, the stem, or a folder
    holding ``policy.*``). Raises PolicyMismatchError listing every difference from this build
    (and from `skill`, if given); FileNotFoundError if a file is missing."""
    json_path, tensor_path = policy_paths(path)
    contract = json.loads(json_path.read_text())
    problems = []
    if skill is not None and contract.get("skill") != skill:
        problems.append(f"skill: checkpoint '{contract.get('skill')}', expected '{skill}'")
    if contract.get("weights_sha256") not in (None, _sha256(tensor_path)):
        problems.append(f"{tensor_path.name} does not match the sha256 recorded in {json_path.name}")
    weights = load_file(str(tensor_path))
    problems += contract_differences(contract, weights)
    if problems:
        listing = "\n  - ".join(problems)
        raise PolicyMismatchError(f"{json_path}: cannot use this policy here:\n  - {listing}")
    norm = contract["normalizer"]
    layers = tuple((np.ascontiguousarray(weights[l["weight"]].T, dtype=np.float32),
                    weights[l["bias"]].astype(np.float32)) for l in contract["network"]["layers"])
    mean = weights[norm["mean"]].astype(np.float32)
    inv_std = (1.0 / np.sqrt(weights[norm["var"]].astype(np.float64) + norm["eps"])).astype(np.float32)
    return Policy(contract, layers, mean, inv_std, float(norm["clip"]))
