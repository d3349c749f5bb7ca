"""The trainer and the command line: ``python -m interscene_training train|eval|bench|export``.

    train  --run-dir runs/sit [--section.field value ...]   (resumes if runs/sit has a checkpoint)
    eval   --policy runs/sit/policy.json [--trials 256]     (the paper's sit protocol, test objects)
    bench  [--env.num-envs 256 --env.num-threads 2 --sweep]  (env overhead vs bare mj_step, steps/s)
    export --run-dir runs/sit --out path/to/policy           (deployable policy of the newest checkpoint)

Environments always step on CPU worker threads; `--device cuda` puts the learner (and the batched
policy inference of the rollout) on the GPU. Seeds fix numpy, torch and every environment.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import time
from pathlib import Path

import torch

from interscene_core.features import DISCRIMINATOR_FRAME_SIZE
from interscene_core.actions import STANDING_POSE_TARGETS, pd_target_to_action
from interscene_core.humanoid import NUM_DOF

from . import checkpointing, tasks, transfer
from .config import (INIT_FROM_MAY_CHANGE, INIT_FROM_MUST_MATCH, RESUME_OVERRIDABLE, TrainConfig, add_config_arguments,
                     apply_overrides, config_from_dict, config_to_dict, flatten, hidden_sizes,
                     overrides_from_args, upgrade_saved_config)
from .demos import load_demos, pose_demos, standing_clip
from .env import TaskEnv
from .learner import Learner
from .networks import ActorCritic, Discriminator
from .rollout import RolloutCollector
from .validation import Validator, check_validation_config
from .vec_env import route_mujoco_warnings_to_logging

log = logging.getLogger("interscene_training")


def resolve_device(name: str) -> torch.device:
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise SystemExit("--device cuda: this torch build sees no CUDA device")
    return device


def build_demos(config: TrainConfig):
    """Motion-clip demos, or (for the reach task only) kinematic standing poses; None without AMP.

    A task's config section may choose its own clip kinds (`demo_kinds`, replacing
    `--amp.demo-kinds`) and add the kinematic standing clip (`standing_demo`); a task registered
    without object context gets demos without object state."""
    if config.ppo.style_weight <= 0 and not config.motions:
        return None
    section = getattr(config, config.task, None)
    kinds_text = getattr(section, "demo_kinds", "") or config.amp.demo_kinds
    kinds = tuple(k.strip() for k in kinds_text.split(",") if k.strip())
    extra = (standing_clip(),) if getattr(section, "standing_demo", False) else ()
    conditioning = config.amp.object_conditioning and tasks.has_object_context(config.task)
    dt = 1.0 / 30.0
    demos = load_demos(config.motions, kinds, config.env.disc_frames, dt,
                       conditioning, extra) if config.motions else None
    if demos is None and config.ppo.style_weight > 0:
        if config.task != "reach":
            raise SystemExit(f"no motion clips in '{config.motions}': run `python -m "
                             "interscene_core.motion.prepare` or pass --ppo.style-weight 0")
        demos = pose_demos(config.env.disc_frames, dt)
    return demos


def _source_checkpoint(option: str, source_run: Path, config: TrainConfig, shaping, what: str) -> Path:
    """The latest checkpoint of the run `source_run` named by `option`, after checking that the
    `shaping` fields of its config equal this run's (SystemExit naming those that differ)."""
    latest = checkpointing.latest_checkpoint(source_run)
    if latest is None:
        raise SystemExit(f"{option} {source_run}: no checkpoint there")
    source = flatten(config_from_dict(TrainConfig, upgrade_saved_config(
        json.loads((source_run / "config.json").read_text()))))
    current = flatten(config)
    differ = sorted(k for k in current if k in shaping and source.get(k) != current[k])
    if differ:
        raise SystemExit(f"{option} {source_run}: its {what} differ in {', '.join(differ)}")
    changed = source_changes(source, current)
    if changed:  # options are this run's own, not inherited: say which ones differ from the source's
        log.warning("%s %s: this run's settings differ from the source run's in %s", option, source_run,
                    ", ".join(f"{k} {source[k]!r} -> {current[k]!r}" for k in changed))
    return latest


def source_changes(source: dict, current: dict) -> list[str]:
    """Flattened config keys whose values differ between a source run and this one (run wiring such
    as init_from / transfer_from and options the source did not have left out)."""
    wiring = {"init_from", "transfer_from", "actor_from"}
    return sorted(k for k in current if k in source and k not in wiring and source[k] != current[k])


def initial_checkpoint(config: TrainConfig) -> Path:
    """The latest checkpoint of `config.init_from`: same task, networks and observations."""
    shaping = {k for k in flatten(config) if (k in INIT_FROM_MUST_MATCH or k.startswith("net."))
               and k not in INIT_FROM_MAY_CHANGE}
    return _source_checkpoint("--init-from", Path(config.init_from), config, shaping,
                              "networks or observations")


def transfer_checkpoint(config: TrainConfig) -> Path:
    """The latest checkpoint of `config.transfer_from`: same hidden sizes and stacked frames."""
    return _source_checkpoint("--transfer-from", Path(config.transfer_from), config,
                              {"net.actor", "net.critic", "net.discriminator", "env.disc_frames"}, "networks")


class Trainer:
    """Owns env, networks, learner and counters of one run (see module docstring)."""

    def __init__(self, config: TrainConfig, run_dir: Path | None = None):
        self.config, self.run_dir = config, None if run_dir is None else Path(run_dir)
        sources = [name for name, value in (("--init-from", config.init_from), ("--transfer-from",
                   config.transfer_from), ("--actor-from", config.actor_from)) if value]
        if len(sources) > 1:
            raise SystemExit(f"{' and '.join(sources)} exclude each other")
        check_validation_config(config.validation)
        # the run's own checkpoint, else (checked before anything is built) the --init-from source's
        latest = None if self.run_dir is None else checkpointing.latest_checkpoint(self.run_dir)
        if self.run_dir is not None and latest is None and config.init_from:
            latest = initial_checkpoint(config)
        transfer_source = None
        if self.run_dir is not None and latest is None and config.transfer_from:
            transfer_source = transfer_checkpoint(config)
        actor_export = None  # refused before anything is built when it cannot be used
        if self.run_dir is not None and latest is None and config.actor_from:
            actor_export = transfer.read_policy_export(config.actor_from)
        torch.manual_seed(config.seed)
        torch.set_num_threads(config.torch_threads)
        self.device = resolve_device(config.device)
        self.demos = build_demos(config)
        task = tasks.make_task(config.task, config, config.env.num_envs, "train", self.demos)
        self.env = TaskEnv(task, config.env, seed=config.seed)
        net = config.net
        initial_action = pd_target_to_action(STANDING_POSE_TARGETS) if net.standing_init else None
        self.model = ActorCritic(self.env.obs_size, NUM_DOF, hidden_sizes(net.actor),
                                 hidden_sizes(net.critic), net.log_std, initial_action).to(self.device)
        self.disc = None
        if config.ppo.style_weight > 0:
            context = self.env.context_size if self.demos.with_object else 0
            self.disc = Discriminator(DISCRIMINATOR_FRAME_SIZE, self.env.frames, context,
                                      hidden_sizes(net.discriminator)).to(self.device)
        self.learner = Learner(config, self.model, self.disc, self.demos, self.device, config.seed + 2)
        self.collector = RolloutCollector(self.env, self.model, config.ppo.horizon, self.device,
                                          config.seed + 1)
        self.iteration, self.env_steps, self.wall_seconds = 0, 0, 0.0
        self.cpu_seconds = 0.0  # process CPU time (all threads) spent in iterations
        self.last_stats: dict[str, float] = {}
        self._writer = None
        self.validator = None if self.run_dir is None else Validator(config, self.run_dir)
        self._shared_statistics = None  # a transfer's normaliser statistics, put back after the warm-up
        self.transferred_from: dict | None = None  # transfer.source_record of the transfer source
        if transfer_source is not None:
            self._shared_statistics = transfer.apply_transfer(transfer_source, self)
        elif actor_export is not None:
            transfer_source = config.actor_from
            self._shared_statistics = transfer.apply_policy_export(actor_export, config.actor_from, self)
        if transfer_source is not None:
            self.transferred_from = self._shared_statistics.source
            log.info("transferred from %s (task %s, %d env steps)", transfer_source,
                     self.transferred_from["task"], self.transferred_from["env_steps"])
        if self.run_dir is not None:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            (self.run_dir / "config.json").write_text(json.dumps(config_to_dict(config), indent=1))
            if latest is not None:
                checkpointing.load_training_state(latest, self)
                self.model.log_std.fill_(net.log_std)  # the exploration noise is this run's (--init-from may change it)
                log.info("resumed from %s (iteration %d, %d env steps)", latest, self.iteration,
                         self.env_steps)

    # -- counters -------------------------------------------------------------------------------

    def counters(self) -> dict:
        return {"iteration": self.iteration, "env_steps": self.env_steps,
                "wall_seconds": self.wall_seconds, "cpu_seconds": self.cpu_seconds,
                "minibatch_count": self.learner.minibatch_count,
                "transferred_from": self.transferred_from}

    def restore_counters(self, counters: dict) -> None:
        self.iteration, self.env_steps = counters["iteration"], counters["env_steps"]
        self.wall_seconds = counters["wall_seconds"]
        self.cpu_seconds = counters.get("cpu_seconds", 0.0)  # absent in older checkpoints
        self.learner.minibatch_count = counters["minibatch_count"]
        self.transferred_from = counters.get("transferred_from")

    def training_stats(self) -> dict:
        return {"iterations": self.iteration, "env_steps": self.env_steps,
                "wall_hours": round(self.wall_seconds / 3600, 3),
                "cpu_hours": round(self.cpu_seconds / 3600, 5), "seed": self.config.seed,
                **({"transferred_from": self.transferred_from} if self.transferred_from else {}),
                "last": {k: round(v, 5) for k, v in self.last_stats.items()},
                "config": flatten(self.config)}

    # -- loop -----------------------------------------------------------------------------------

    def writer(self):
        if self._writer is None and self.run_dir is not None:
            from torch.utils.tensorboard import SummaryWriter

            # scalars are logged against env steps: a resumed run hides only what came after its checkpoint
            self._writer = SummaryWriter(str(self.run_dir / "tb"), purge_step=self.env_steps + 1)
        return self._writer

    def iterate(self) -> dict[str, float]:
        """One rollout + one learning update; returns the logged statistics."""
        if self.iteration == 0 and self.env_steps == 0:
            self.learner.warm_up(self.collector.collect())
            if self._shared_statistics is not None:
                transfer.restore_shared_statistics(self, self._shared_statistics)
        start, cpu_start = time.perf_counter(), time.process_time()
        rollout = self.collector.collect()
        collected = time.perf_counter()
        stats = self.learner.update(rollout, freeze_actor=self.iteration < self.config.ppo.actor_freeze_iterations)
        done = time.perf_counter()
        self.iteration += 1
        self.env_steps += rollout.num_samples
        self.wall_seconds += done - start
        self.cpu_seconds += time.process_time() - cpu_start
        episodes = self.collector.stats.summary()
        stats.update(episodes)
        stats.update(self.env.task.observe_episodes(episodes))
        stats["perf/env_steps_per_s"] = rollout.num_samples / (done - start)
        stats["perf/rollout_s"] = collected - start
        stats["perf/learn_s"] = done - collected
        self.last_stats = stats
        writer = self.writer()
        if writer is not None and self.iteration % self.config.log_every == 0:
            for k, v in stats.items():
                writer.add_scalar(k, v, self.env_steps)
        return stats

    def _validate(self, folder: Path) -> None:
        """Validation of the checkpoint just written, when due (validation.py); its time is not
        counted in the run's wall or CPU hours."""
        if self.validator is not None:
            self.validator.after_checkpoint(folder, self.iteration, self.env_steps, self.writer())

    def train(self, progress: bool = True) -> dict[str, float]:
        """Iterate until a limit (max_env_steps / max_minutes) or SIGTERM/SIGINT; checkpoints every
        `checkpoint_minutes` and at the end, validating those that `--validation.every` asks for (not
        the last one after an error or SIGTERM/SIGINT)."""
        from tqdm import tqdm

        cfg = self.config
        stop = {"now": False}

        def request_stop(signum, frame):  # noqa: ARG001 (signal handler signature)
            stop["now"] = True

        previous = {s: signal.signal(s, request_stop) for s in (signal.SIGTERM, signal.SIGINT)}
        completed = False
        began, last_checkpoint = time.monotonic(), time.monotonic()
        bar = tqdm(total=cfg.max_env_steps or None, initial=self.env_steps, unit="step",
                   disable=not progress, smoothing=0.05, dynamic_ncols=True)
        try:
            while not stop["now"]:
                if cfg.max_env_steps and self.env_steps >= cfg.max_env_steps:
                    break
                if cfg.max_minutes and time.monotonic() - began >= 60 * cfg.max_minutes:
                    break
                before = self.env_steps
                stats = self.iterate()
                bar.update(self.env_steps - before)
                summary = {k.split("/")[-1]: f"{stats[k]:.3g}" for k in (
                    "episode/success", "episode/finished", "episode/task_return", "episode/length",
                    "reward/style", "perf/env_steps_per_s") if k in stats}
                bar.set_postfix(summary)
                if not progress and self.iteration % (10 * cfg.log_every) == 0:
                    log.info("iteration %d, %d env steps: %s", self.iteration, self.env_steps,
                             ", ".join(f"{k} {v}" for k, v in summary.items()))
                due = time.monotonic() - last_checkpoint >= 60 * cfg.checkpoint_minutes
                if self.run_dir is not None and due:
                    self._validate(checkpointing.save_training_state(self.run_dir, self))
                    last_checkpoint = time.monotonic()
            completed = not stop["now"]  # a signal asks to stop soon: no validation then
        finally:
            bar.close()
            for s, handler in previous.items():
                signal.signal(s, handler)
            if self.run_dir is not None and self.iteration > 0:
                folder = checkpointing.save_training_state(self.run_dir, self)
                if completed:  # not after an error or a signal: the checkpoint is what matters then
                    self._validate(folder)
            if self._writer is not None:
                self._writer.close()
            self.env.close()
        return self.last_stats


def load_run_config(run_dir: Path, overrides: dict) -> TrainConfig:
    """The saved config of `run_dir` (if any) with allowed overrides, else defaults + overrides."""
    saved = run_dir / "config.json"
    if not saved.exists():
        return apply_overrides(TrainConfig(), overrides)
    config = config_from_dict(TrainConfig, upgrade_saved_config(json.loads(saved.read_text())))
    current = flatten(config)
    refused = sorted(k for k, v in overrides.items() if k not in RESUME_OVERRIDABLE and current.get(k) != v)
    if refused:
        raise SystemExit(f"{run_dir} holds a run with another configuration; these options cannot "
                         f"change on resume: {', '.join(refused)} (use a new --run-dir)")
    return apply_overrides(config, overrides)


def _train_command(argv) -> None:
    parser = argparse.ArgumentParser(prog="python -m interscene_training train",
                                     description="Train a policy (resumes from the run directory).")
    parser.add_argument("--run-dir", dest="run_dir", required=True, help="where checkpoints and logs go")
    parser.add_argument("--no-progress", dest="no_progress", action="store_true", help="no tqdm bar")
    add_config_arguments(parser, TrainConfig)
    args = parser.parse_args(argv)
    config = load_run_config(Path(args.run_dir), overrides_from_args(args))
    stats = Trainer(config, Path(args.run_dir)).train(progress=not args.no_progress)
    print(json.dumps({k: round(v, 4) for k, v in stats.items()}, indent=1))


def _export_command(argv) -> None:
    parser = argparse.ArgumentParser(prog="python -m interscene_training export")
    parser.add_argument("--run-dir", required=True)
    parser.add_argument("--out", required=True, help="output stem: writes <out>.json + <out>.safetensors")
    args = parser.parse_args(argv)
    folder = checkpointing.latest_checkpoint(Path(args.run_dir))
    if folder is None:
        raise SystemExit(f"{args.run_dir} has no checkpoint")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for ext in ("json", "safetensors"):
        (out.parent / f"{out.name}.{ext}").write_bytes((folder / f"policy.{ext}").read_bytes())
    print(f"exported {folder.name} -> {out}.json / {out}.safetensors")


def main(argv=None) -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    route_mujoco_warnings_to_logging()
    argv = list(sys.argv[1:] if argv is None else argv)
    from .bench import bench_command
    from .curves import curves_command
    from .evaluate import eval_command
    from .posture_export import export_postures_command
    from .seated_merge import merge_seated_command
    from .seated_report import seated_report_command
    from .seated_sampling import sample_seated_command
    from .seated_tuck import tuck_seated_command
    from .snapshot import snapshot_command

    commands = {"train": _train_command, "eval": eval_command, "bench": bench_command,
                "export": _export_command, "curves": curves_command,
                "sample-seated": sample_seated_command, "export-postures": export_postures_command,
                "seated-report": seated_report_command, "tuck-seated": tuck_seated_command,
                "merge-seated": merge_seated_command,
                "snapshot": snapshot_command}
    if not argv or argv[0] not in commands:
        raise SystemExit(f"usage: python -m interscene_training {{{'|'.join(commands)}}} [options] "
                         "(each takes --help)")
    commands[argv[0]](argv[1:])


if __name__ == "__main__":
    main()

