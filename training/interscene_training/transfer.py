"""Start a run of one task from the networks of another task's run (``--transfer-from``).

Every policy observation begins with the same 223-dim character state and every discriminator
input with the same stacked frames; only the task goal (and the discriminator's object state)
differ between tasks. A transfer therefore copies, from the source run's latest checkpoint:

* the actor's and critic's hidden and output layers as they are, and of their first layer the
  input columns of every observation slice that source and target share (same name and size,
  e.g. the whole character state); columns of slices new to the target start at zero, so the
  transferred policy first acts as the source did, ignoring the new goal until it learns to use it;
* the discriminator likewise (the stacked frames shared, object state columns only where both have
  it) and its frame normaliser;
* the observation normaliser's statistics of the shared slices, with the source's sample count
  (so they move as slowly as they would have in the source run). The statistics of new slices come
  from the warm-up rollout of the new run (`restore_shared_statistics`, called after it).

Not copied: optimiser moments, the value normaliser, RNG states and counters (the run counts its
own env steps; `source_record` goes into the training statistics). Hidden sizes and the
discriminator's frame count must match; the exploration noise is the new run's.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch
from safetensors.torch import load_file

from interscene_core.features import (DISCRIMINATOR_FRAME_SIZE, OBJECT_STATE_LAYOUT, POLICY_CHARACTER_LAYOUT,
                                      layout_size)

Blocks = list[tuple[str, int]]
"""An input layout as (slice name, size) pairs, in input order."""


def shared_columns(source: Blocks, target: Blocks) -> tuple[list[int], list[int]]:
    """(target columns, source columns) of the slices both layouts hold with the same name and
    size, column by column in target order."""
    offsets, at = {}, 0
    for name, size in source:
        offsets[(name, size)] = at
        at += size
    target_cols, source_cols, at = [], [], 0
    for name, size in target:
        if (name, size) in offsets:
            start = offsets[(name, size)]
            target_cols.extend(range(at, at + size))
            source_cols.extend(range(start, start + size))
        at += size
    return target_cols, source_cols


def remap_input_weight(weight: torch.Tensor, source: Blocks, target: Blocks) -> torch.Tensor:
    """First-layer weight (out, source inputs) -> (out, target inputs): shared slices copied, the
    columns of the target's other slices zero."""
    if weight.shape[1] != sum(size for _, size in source):
        raise ValueError(f"weight has {weight.shape[1]} inputs, the source layout {sum(s for _, s in source)}")
    out = torch.zeros((weight.shape[0], sum(size for _, size in target)), dtype=weight.dtype)
    target_cols, source_cols = shared_columns(source, target)
    out[:, target_cols] = weight[:, source_cols]
    return out


@dataclass
class SharedStatistics:
    """What `restore_shared_statistics` puts back after the warm-up: per normaliser, the target
    columns and the source's mean and variance there."""

    obs_columns: list[int]
    obs_mean: torch.Tensor
    obs_var: torch.Tensor
    obs_count: float
    frame_mean: torch.Tensor | None
    frame_var: torch.Tensor | None
    frame_count: float
    source: dict  # `source_record` of the source checkpoint


def _copy_mlp(prefix: str, tensors: dict, mlp, source: Blocks, target: Blocks,
              option: str = "--transfer-from") -> None:
    with torch.no_grad():
        for k, layer in enumerate(mlp.layers):
            weight, bias = tensors[f"{prefix}.layers.{k}.weight"], tensors[f"{prefix}.layers.{k}.bias"]
            if k == 0:
                weight = remap_input_weight(weight, source, target)
            if weight.shape != layer.weight.shape:
                raise SystemExit(f"{option}: {prefix} layer {k} is {tuple(weight.shape)} there, "
                                 f"{tuple(layer.weight.shape)} here (hidden sizes must match)")
            layer.weight.copy_(weight)
            layer.bias.copy_(bias)


def _discriminator_blocks(frames: int, context_size: int) -> Blocks:
    blocks = [("stacked_frames", frames * DISCRIMINATOR_FRAME_SIZE)]
    if context_size:
        if context_size != layout_size(OBJECT_STATE_LAYOUT):
            raise SystemExit(f"--transfer-from: unknown discriminator context of size {context_size}")
        blocks += [(s.name, s.size) for s in OBJECT_STATE_LAYOUT]
    return blocks


def source_record(folder: Path, task: str | None, counters: dict) -> dict:
    """What a transferred run records of its source checkpoint `folder`: run directory name,
    checkpoint, task, env steps, CPU-hours, and the source's own transfer source if it had one
    (so the compute behind a chain of transfers stays on record)."""
    record = {"run": folder.parent.parent.name, "checkpoint": folder.name, "task": task,
              "env_steps": counters["env_steps"],
              "cpu_hours": round(counters.get("cpu_seconds", 0.0) / 3600, 5)}
    if counters.get("transferred_from"):
        record["transferred_from"] = counters["transferred_from"]
    return record


def apply_transfer(folder: Path, trainer) -> SharedStatistics:
    """Load the transferable parts of checkpoint `folder` into a freshly built `trainer`."""
    folder = Path(folder)
    tensors = load_file(str(folder / "state.safetensors"))
    contract = json.loads((folder / "policy.json").read_text())
    meta = json.loads((folder / "state.json").read_text())
    source_obs = [(entry["name"], int(entry["size"])) for entry in contract["observation"]["layout"]]
    target_obs = [(s.name, s.size) for s in POLICY_CHARACTER_LAYOUT + trainer.env.task.goal_layout]
    model = trainer.model
    _copy_mlp("model.actor", tensors, model.actor, source_obs, target_obs)
    _copy_mlp("model.critic", tensors, model.critic, source_obs, target_obs)
    obs_cols, src_cols = shared_columns(source_obs, target_obs)
    stats = SharedStatistics(obs_cols, tensors["model.obs_norm.mean"][src_cols].clone(),
                             tensors["model.obs_norm.var"][src_cols].clone(),
                             float(tensors["model.obs_norm.count"]), None, None, 0.0,
                             source_record(folder, contract.get("skill"), meta["counters"]))
    disc = trainer.disc
    if disc is not None and "disc.mlp.layers.0.weight" in tensors:
        source_inputs = tensors["disc.mlp.layers.0.weight"].shape[1]
        stacked = disc.frames * DISCRIMINATOR_FRAME_SIZE
        if source_inputs < stacked or tensors["disc.frame_norm.mean"].numel() != DISCRIMINATOR_FRAME_SIZE:
            raise SystemExit("--transfer-from: the source discriminator stacks other frames "
                             "(env.disc_frames must match)")
        _copy_mlp("disc.mlp", tensors, disc.mlp, _discriminator_blocks(disc.frames, source_inputs - stacked),
                  _discriminator_blocks(disc.frames, disc.context_size))
        stats.frame_mean = tensors["disc.frame_norm.mean"].clone()
        stats.frame_var = tensors["disc.frame_norm.var"].clone()
        stats.frame_count = float(tensors["disc.frame_norm.count"])
    # The warm-up rollout normalises with the source's statistics; the counts stay 0, so the
    # warm-up's update sets every column from the new task's data (then restore_shared_statistics).
    _put_statistics(trainer, stats, with_counts=False)
    return stats


def restore_shared_statistics(trainer, stats: SharedStatistics) -> None:
    """Put the source's normaliser statistics and sample counts back on the shared columns (after
    a warm-up, which set every column from the new task's rollout)."""
    _put_statistics(trainer, stats, with_counts=True)


def _put_statistics(trainer, stats: SharedStatistics, with_counts: bool) -> None:
    norm = trainer.model.obs_norm
    with torch.no_grad():
        norm.mean[stats.obs_columns] = stats.obs_mean.to(norm.mean)
        norm.var[stats.obs_columns] = stats.obs_var.to(norm.var)
        if with_counts:
            norm.count.fill_(max(float(norm.count), stats.obs_count))
        if trainer.disc is not None and stats.frame_mean is not None:
            frame = trainer.disc.frame_norm
            frame.mean.copy_(stats.frame_mean)
            frame.var.copy_(stats.frame_var)
            if with_counts:
                frame.count.fill_(max(float(frame.count), stats.frame_count))


def read_policy_export(path: str | Path):
    """The exported policy at `path` (`load_policy`); SystemExit saying why it cannot be used."""
    from interscene_core.checkpoint import PolicyMismatchError, load_policy

    try:
        return load_policy(path)
    except (PolicyMismatchError, FileNotFoundError) as error:
        raise SystemExit(f"--actor-from: {error}") from None


def apply_policy_export(policy, path: str | Path, trainer) -> SharedStatistics:
    """Load an exported policy (`--actor-from`: policy.json + policy.safetensors, which
    `read_policy_export` refuses when built for another humanoid) into a freshly built `trainer`: the actor with its first layer remapped by observation slice as
    a transfer does, and the observation statistics of the shared slices with the source's env
    steps as their sample count. The critic, the value normaliser and the discriminator are the new
    run's own (an export holds none of them): `ppo.actor_freeze_iterations` lets the critic learn
    the imported policy's values before PPO moves it. `policy`: the export as
    `read_policy_export(path)` loaded it."""
    from interscene_core.checkpoint import policy_paths

    contract = policy.contract
    tensors = load_file(str(policy_paths(path)[1]))
    layers = contract["network"]["layers"]
    mlp = trainer.model.actor
    if len(layers) != len(mlp.layers):
        raise SystemExit(f"--actor-from: the exported actor has {len(layers)} layers, this run's {len(mlp.layers)}")
    named = {}
    for k, layer in enumerate(layers):
        named[f"actor.layers.{k}.weight"], named[f"actor.layers.{k}.bias"] = tensors[layer["weight"]], tensors[layer["bias"]]
    source_obs = [(entry["name"], int(entry["size"])) for entry in contract["observation"]["layout"]]
    target_obs = [(s.name, s.size) for s in POLICY_CHARACTER_LAYOUT + trainer.env.task.goal_layout]
    _copy_mlp("actor", named, mlp, source_obs, target_obs, "--actor-from")
    obs_cols, src_cols = shared_columns(source_obs, target_obs)
    norm = contract["normalizer"]
    training = contract.get("training", {})
    record = {"policy": str(path), "weights_sha256": contract.get("weights_sha256", "")[:12],
              "task": contract.get("skill"), "env_steps": int(training.get("env_steps", 0)),
              "cpu_hours": float(training.get("cpu_hours", 0.0))}
    if training.get("transferred_from"):
        record["transferred_from"] = training["transferred_from"]
    stats = SharedStatistics(obs_cols, tensors[norm["mean"]][src_cols].clone(), tensors[norm["var"]][src_cols].clone(),
                             float(record["env_steps"]), None, None, 0.0, record)
    _put_statistics(trainer, stats, with_counts=False)
    return stats
