"""`ros2 run interscene_scheduler plan`: run a scene's plan end to end and leave a bag and a video.

Brings up the simulator, the policy node and the recorder as processes, executes the plan's steps while
watching the character, stops the recorder, renders the bag to MP4 + a top-down PNG, prints a per-step
summary and exits 0 only when every step succeeded. Everything goes to `<out-root>/<timestamp>/` with a
`latest` link beside it.

Skills available so far: `wait N` (hold the standing pose for N s of simulation time). A step whose skill
has no controller yet fails with that reason, and the remaining steps are reported as not run.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from datetime import datetime
from pathlib import Path

import rclpy

from interscene_core.config import option, parse_config
from interscene_core.scene import SceneError, check_plan, load_scene, parse_plan_step, resolve_scene_file

from .episode_monitor import EpisodeMonitor
from .processes import ManagedProcess, ProcessGroup, ros2_run
from .step_runner import StepResult, run_steps

STARTUP_TIMEOUT_S = 30.0


@dataclasses.dataclass(frozen=True)
class PlanConfig:
    """Run a scene's plan end to end: simulator, policies and recorder as processes; bag + video out."""

    scene: str = option("living_room", "bundled scene name or scene YAML file")
    plan: str = option("stand_still", "plan name from the scene file, or inline steps separated by ';'")
    out_root: str = option("runs", "folder for episode folders (<out-root>/<timestamp>, <out-root>/latest)")
    mode: str = option("realtime", "simulator mode", choices=("realtime", "lockstep"))
    video: bool = option(True, "render the bag to MP4 and a top-down PNG after the run")
    video_size: str = option("854x480", "video size WxH in pixels")


def resolve_plan(config: PlanConfig):
    scene_file = resolve_scene_file(config.scene)
    scene = load_scene(scene_file)
    if config.plan in scene.plans:
        return scene_file, scene, config.plan, list(scene.plans[config.plan])
    if any(c.isspace() for c in config.plan.strip()):
        texts = [t.strip() for t in config.plan.split(";") if t.strip()]
        try:
            steps = [parse_plan_step(t) for t in texts]
            check_plan(scene, steps)
        except ValueError as error:  # PlanError is a ValueError
            raise SceneError("command line", "--plan", str(error)) from error
        return scene_file, scene, "inline", steps
    known = ", ".join(scene.plans) or "none"
    raise SceneError("command line", "--plan", f"scene '{scene.name}' has no plan '{config.plan}' (plans: {known})")


def make_episode_dir(out_root: str) -> Path:
    root = Path(out_root)
    episode = root / datetime.now().strftime("%Y%m%d-%H%M%S")
    suffix = 1
    while episode.exists():
        episode = root / (datetime.now().strftime("%Y%m%d-%H%M%S") + f"-{suffix}")
        suffix += 1
    episode.mkdir(parents=True)
    latest = root / "latest"
    if latest.is_symlink() or latest.exists():
        latest.unlink()
    latest.symlink_to(episode.name)
    return episode


def start_graph(config: PlanConfig, scene_file: str, episode: Path) -> ProcessGroup:
    logs = episode / "logs"
    group = ProcessGroup()
    group.start(ManagedProcess("record", ros2_run("interscene_sim", "record", "--output", str(episode / "bag")),
                               logs / "record.log"))
    group.start(ManagedProcess("policy_stand", ros2_run("interscene_policies", "policy", "--skill", "stand",
                                                        "--autostart"), logs / "policy_stand.log"))
    group.start(ManagedProcess("sim", ros2_run("interscene_sim", "sim", "--scene", scene_file,
                                               "--mode", config.mode, "--start-paused"), logs / "sim.log"))
    return group


def bring_up(monitor: EpisodeMonitor, group: ProcessGroup) -> str:
    """Wait until the simulator has matched the policy, the recorder and this monitor on its state topic
    (and the recorder on the other streams) and the policy's PD targets, then unpause it."""
    def ready() -> bool:
        return monitor.graph_matched(state_subscribers=3, target_publishers=1)

    if not monitor.spin_until(lambda: ready() or group.dead(), STARTUP_TIMEOUT_S):
        return f"the graph did not come up within {STARTUP_TIMEOUT_S:.0f} s"
    if group.dead():
        return f"node(s) exited during start-up: {', '.join(p.name for p in group.dead())}"
    problem = monitor.set_paused(False)
    if problem:
        return problem
    if not monitor.spin_until(lambda: monitor.states_received > 0, STARTUP_TIMEOUT_S):
        return "no character state after resuming the simulator"
    return ""


def render(episode: Path, scene_file: str, size: str) -> list[Path]:
    process = ManagedProcess("render", ros2_run("interscene_sim", "render", str(episode / "bag"), "--scene",
                                                scene_file, "--out-dir", str(episode), "--size", size),
                             episode / "logs" / "render.log").start()
    code = process.process.wait()
    if code != 0:
        print(f"render failed (exit {code}):\n{process.log_tail()}", file=sys.stderr)
        return []
    return sorted(list(episode.glob("*.mp4")) + list(episode.glob("*.png")))


def print_summary(results: list[StepResult]) -> None:
    print("step  action   target        result     time(s)  reason")
    for i, result in enumerate(results):
        verdict = "ok" if result.success else ("not run" if result.not_run else "FAILED")
        print(f"{i:>4}  {result.step.action:<8} {result.target_text:<13} {verdict:<10} "
              f"{result.duration_s:>7.2f}  {result.reason}")


def run(config: PlanConfig) -> int:
    try:
        scene_file, scene, plan_name, steps = resolve_plan(config)
    except (SceneError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    episode = make_episode_dir(config.out_root)
    print(f"scene '{scene.name}', plan '{plan_name}' ({len(steps)} steps), mode {config.mode} → {episode}")
    group = start_graph(config, scene_file, episode)
    rclpy.init(args=[])
    monitor = EpisodeMonitor()
    results: list[StepResult] = []
    try:
        # The simulator starts paused; it runs once the policy, the recorder and this monitor listen,
        # so the bag holds the episode from its first step.
        problem = bring_up(monitor, group)
        if problem:
            print(f"error: {problem}", file=sys.stderr)
            for process in group.dead():
                print(f"--- {process.name} log:\n{process.log_tail()}", file=sys.stderr)
            return 3
        results = run_steps(monitor, steps, group)
    finally:
        monitor.close()
        rclpy.try_shutdown()
        exit_codes = group.stop_all()
    print_summary(results)
    outputs = render(episode, scene_file, config.video_size) if config.video else []
    succeeded = bool(results) and all(r.success for r in results)
    summary = {"scene": scene.name, "scene_file": scene_file, "plan": plan_name, "mode": config.mode,
               "succeeded": succeeded, "steps": [r.to_json() for r in results],
               "process_exit_codes": exit_codes, "bag": str(episode / "bag"),
               "outputs": [str(p) for p in outputs]}
    (episode / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"bag:     {episode / 'bag'}")
    for path in outputs:
        print(f"{'video:' if path.suffix == '.mp4' else 'picture:':<9}{path}")
    print(f"summary: {episode / 'summary.json'}")
    return 0 if succeeded else 1


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    config = parse_config(PlanConfig, args, prog="ros2 run interscene_scheduler plan")
    started = time.monotonic()
    code = run(config)
    print(f"done in {time.monotonic() - started:.1f} s, exit {code}")
    return code


if __name__ == "__main__":
    sys.exit(main())
