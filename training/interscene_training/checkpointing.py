"""Training checkpoints (resume) and policy export, as safetensors + JSON (nothing is pickled).

Layout of a run directory:

    config.json                     the run's TrainConfig
    checkpoints/iter_<k>/state.*    networks, normalisers, Adam moments, RNG states, counters
    checkpoints/iter_<k>/policy.*   the deployable policy (interscene_core.checkpoint contract)
    checkpoints/latest              name of the newest complete checkpoint folder
    policy.json / .safetensors      copy of the newest deployable policy
    tb/                             TensorBoard events

A checkpoint folder is complete before `latest` is switched to it (atomic rename), so a run killed
at any moment resumes from the previous one. Not saved: the discriminator's replay buffer (it
refills within a few iterations) and the environments' episodes (all restart on resume).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from interscene_core.checkpoint import build_contract, save_policy

STATE_FORMAT = "interscene-train-state"
STATE_VERSION = 1
KEEP_CHECKPOINTS = 2


def _optimizer_tensors(prefix: str, optimizer: torch.optim.Optimizer) -> tuple[dict, dict]:
    state = optimizer.state_dict()
    tensors = {}
    for index, entries in state["state"].items():
        for key, value in entries.items():
            tensors[f"{prefix}.{index}.{key}"] = torch.as_tensor(value).clone()
    return tensors, {"param_groups": state["param_groups"]}


def _load_optimizer(prefix: str, optimizer: torch.optim.Optimizer, tensors: dict, meta: dict,
                    keep_saved_rate: bool = False) -> None:
    state: dict[int, dict] = {}
    for name, value in tensors.items():
        if name.startswith(prefix + "."):
            _, index, key = name.rsplit(".", 2)
            state.setdefault(int(index), {})[key] = value
    learning_rates = [group["lr"] for group in optimizer.param_groups]
    optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
    if keep_saved_rate:  # an adapted rate (ppo.kl_target) continues where it was
        return
    for group, lr in zip(optimizer.param_groups, learning_rates):
        group["lr"] = lr  # the running config's rate: a run started with --init-from may change it


def policy_weights(model) -> tuple[dict[str, np.ndarray], list[tuple[str, str]]]:
    """Actor layers and observation normaliser of an ActorCritic, named as in the contract."""
    weights, names = {}, []
    for k, layer in enumerate(model.actor.layers):
        w, b = f"actor.layers.{k}.weight", f"actor.layers.{k}.bias"
        weights[w] = layer.weight.detach().float().cpu().numpy()
        weights[b] = layer.bias.detach().float().cpu().numpy()
        names.append((w, b))
    weights["obs_norm.mean"] = model.obs_norm.mean.float().cpu().numpy()
    weights["obs_norm.var"] = model.obs_norm.var.float().cpu().numpy()
    return weights, names


def export_policy(path: Path, skill: str, model, training_stats: dict) -> Path:
    """Write the deployable policy of `model` for `skill` to `path` (stem); returns the json path."""
    weights, names = policy_weights(model)
    normalizer = {"mean": "obs_norm.mean", "var": "obs_norm.var", "eps": model.obs_norm.eps,
                  "clip": model.obs_norm.clip}
    contract = build_contract(skill, names, weights, float(model.log_std[0]), normalizer, training_stats)
    return save_policy(path, weights, contract)


def save_training_state(run_dir: Path, trainer) -> Path:
    """Write a complete checkpoint folder, switch `latest` to it, drop older ones; returns it."""
    root = Path(run_dir) / "checkpoints"
    folder = root / f"iter_{trainer.iteration:08d}"
    tmp = root / (folder.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    tensors = {f"model.{k}": v.detach().cpu().clone() for k, v in trainer.model.state_dict().items()}
    meta = {"format": STATE_FORMAT, "format_version": STATE_VERSION, "counters": trainer.counters(),
            "numpy_rng": {"env": trainer.env.rng.bit_generator.state,
                          "learner": trainer.learner.rng.bit_generator.state},
            "task_state": trainer.env.task.curriculum_state()}
    opt_tensors, meta["policy_optimizer"] = _optimizer_tensors("opt.policy", trainer.learner.policy_optimizer)
    tensors.update(opt_tensors)
    if trainer.disc is not None:
        tensors.update({f"disc.{k}": v.detach().cpu().clone() for k, v in trainer.disc.state_dict().items()})
        opt_tensors, meta["disc_optimizer"] = _optimizer_tensors("opt.disc", trainer.learner.disc_optimizer)
        tensors.update(opt_tensors)
    tensors["rng.collector"] = trainer.collector.generator.get_state()
    tensors["rng.learner"] = trainer.learner.generator.get_state()
    save_file({k: v.contiguous() for k, v in tensors.items()}, str(tmp / "state.safetensors"))
    (tmp / "state.json").write_text(json.dumps(meta, indent=1))
    export_policy(tmp / "policy", trainer.config.task, trainer.model, trainer.training_stats())
    shutil.rmtree(folder, ignore_errors=True)
    tmp.rename(folder)
    latest_tmp = root / "latest.tmp"
    latest_tmp.write_text(folder.name)
    latest_tmp.replace(root / "latest")
    for ext in ("json", "safetensors"):
        shutil.copyfile(folder / f"policy.{ext}", Path(run_dir) / f"policy.{ext}.tmp")
        (Path(run_dir) / f"policy.{ext}.tmp").replace(Path(run_dir) / f"policy.{ext}")
    old = sorted(p for p in root.glob("iter_*") if p.is_dir() and not p.name.endswith(".tmp"))
    for stale in old[:-KEEP_CHECKPOINTS]:
        shutil.rmtree(stale, ignore_errors=True)
    return folder


def latest_checkpoint(run_dir: Path) -> Path | None:
    marker = Path(run_dir) / "checkpoints" / "latest"
    if not marker.exists():
        return None
    folder = marker.parent / marker.read_text().strip()
    return folder if (folder / "state.json").exists() else None


def load_training_state(folder: Path, trainer) -> None:
    """Restore everything `save_training_state` wrote into an already built trainer."""
    meta = json.loads((folder / "state.json").read_text())
    if meta.get("format") != STATE_FORMAT or meta.get("format_version") != STATE_VERSION:
        raise ValueError(f"{folder}: not a {STATE_FORMAT} v{STATE_VERSION} checkpoint")
    tensors = load_file(str(folder / "state.safetensors"))
    device = trainer.device

    def sub(prefix):
        return {k[len(prefix):]: v.to(device) for k, v in tensors.items() if k.startswith(prefix)}

    trainer.model.load_state_dict(sub("model."))
    _load_optimizer("policy", trainer.learner.policy_optimizer, sub("opt."), meta["policy_optimizer"],
                    keep_saved_rate=trainer.config.ppo.kl_target > 0)
    if trainer.disc is not None:
        trainer.disc.load_state_dict(sub("disc."))
        _load_optimizer("disc", trainer.learner.disc_optimizer, sub("opt."), meta["disc_optimizer"])
    trainer.collector.generator.set_state(tensors["rng.collector"])
    trainer.learner.generator.set_state(tensors["rng.learner"])
    trainer.env.rng.bit_generator.state = meta["numpy_rng"]["env"]
    trainer.learner.rng.bit_generator.state = meta["numpy_rng"]["learner"]
    trainer.restore_counters(meta["counters"])
    trainer.env.task.restore_curriculum_state(meta.get("task_state", {}))
