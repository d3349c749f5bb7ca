"""`ros2 run interscene_scheduler plan`: run a plan end to end through the scheduler; bag + video out.

Brings up, as processes in their own sessions: the recorder, the planner, one policy node per skill
that can run (stand always; a learned skill only when ``<policies-dir>/<skill>/policy.json`` exists),
the scheduler and the simulator (started paused). It sends the plan as an ExecuteInstruction goal,
unpauses the simulator once it reports matched endpoints (every policy node, the recorder, the
scheduler and this command on its state; a PD-target publisher), prints the scheduler's feedback,
stops everything, renders the bag to MP4 + a top-down PNG, prints a per-step table (the expanded
steps: follow steps inserted, a recover step after a fall) and writes summary.json. Everything goes
to ``<out-root>/<timestamp>/`` with a ``latest`` link beside it.

``--plan``: a plan name of the scene file, or inline text ("sit on chair_1, then get up") or
';'-separated steps ("wait 2; walk_to 1 0"). It is checked against the scene before anything
starts. ``--attach``: use a running graph (send the goal and wait; start, pause and record
nothing; summary.json only). ``--seed``: the planner's RNG seed (reproducible paths).
``--start-on OBJECT[:sit|lie]``: the character starts (and resets) seated or lying on that object,
placed from a posture template (interscene_core.posture_starts), and the plan is checked and
expanded from there.

Exit status: 0 when every step succeeded, 1 when a step failed, 2 for a bad plan or option,
3 when the graph did not come up.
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
from interscene_core.scene import Scene, SceneError, StartOnError, load_scene, resolve_scene_file, with_start_on
from interscene_core.scheduling import (InstructionError, Seat, Step, codes, deployable_skills, error_name, expand,
                                        parse_text_instruction)

from .episode_monitor import EpisodeMonitor
from .graph_bringup import STARTUP_TIMEOUT_S, GraphSpec, bring_up, start_graph
from .instruction_messages import instruction_from_steps
from .processes import ManagedProcess, ProcessGroup, ros2_run
from .step_runner import InstructionClient, InstructionOutcome, StepResult


START_ON_CODES = {"unknown_object": codes.UNKNOWN_OBJECT, "not_afforded": codes.ACTION_NOT_AFFORDED,
                  "unknown_posture": codes.MALFORMED_INSTRUCTION}


@dataclasses.dataclass(frozen=True)
class PlanConfig:
    """Run a scene's plan end to end through the scheduler: simulator, planner, policies, recorder."""

    scene: str = option("living_room", "bundled scene name or scene YAML file")
    plan: str = option("demo", "plan name from the scene file, or inline text / ';'-separated steps")
    out_root: str = option("runs", "folder for episode folders (<out-root>/<timestamp>, <out-root>/latest)")
    mode: str = option("realtime", "simulator mode", choices=("realtime", "lockstep"))
    gated: bool = option(True, "lockstep: the scheduler grants every simulator step, so a run repeats exactly")
    video: bool = option(True, "render the bag to MP4 and a top-down PNG after the run")
    video_size: str = option("854x480", "video size WxH in pixels")
    attach: bool = option(False, "use a running graph: send the goal and wait; start nothing")
    seed: int = option(1, "planner RNG seed (> 0: reproducible paths; 0: unseeded)")
    policies_dir: str = option("policies", "folder of learned policies (<dir>/<skill>/policy.json)")
    timeout: float = option(900.0, "wall s for the whole instruction before it is cancelled")
    start_on: str = option("", "start seated or lying on an object, OBJECT[:sit|lie] (default: the scene's "
                               "start_on, or standing); e.g. --start-on chair_1 --plan 'get up'")


def resolve_plan(config: PlanConfig) -> tuple[str, Scene, str, list[Step]]:
    """(scene file, scene, plan name, user steps); SceneError naming --plan for a plan that cannot run."""
    return resolve_scene_plan(config.scene, config.plan, start_on=config.start_on)


def load_scene_starting(scene_arg: str, start_on: str = "") -> tuple[str, Scene]:
    """(scene file, scene) of a bundled scene name or scene file with the character starting where
    ``start_on`` (OBJECT[:sit|lie]; "" = the scene's start) puts it; SceneError naming --start-on
    with the scheduler's error name for a start that cannot be (KeyError / FileNotFoundError for a
    bad scene)."""
    scene_file = resolve_scene_file(scene_arg)
    try:
        return scene_file, with_start_on(load_scene(scene_file), start_on)
    except StartOnError as error:
        raise SceneError("command line", "--start-on",
                         f"{error.reason} [{error_name(START_ON_CODES[error.kind])}]") from error


def resolve_scene_plan(scene_arg: str, plan: str, option_name: str = "--plan",
                       start_on: str = "") -> tuple[str, Scene, str, list[Step]]:
    """(scene file, scene, plan name or "inline", user steps) of a bundled scene name or scene
    file and a plan name of that scene, inline text or ';'-separated steps, for a character that
    starts where ``start_on`` (OBJECT[:sit|lie]; "" = the scene's start) puts it; SceneError naming
    ``option_name`` (or --start-on) for a plan that cannot run (KeyError / FileNotFoundError for a
    bad scene)."""
    scene_file, scene = load_scene_starting(scene_arg, start_on)
    seat = None if scene.start_on is None else Seat(scene.start_on.object_name, scene.start_on.posture)
    if plan in scene.plans:
        name, steps = plan, [Step.from_plan_step(s) for s in scene.plans[plan]]
    else:
        try:
            name, steps = "inline", parse_text_instruction(plan, scene.object_infos)
        except InstructionError as error:
            if not any(c.isspace() for c in plan.strip()):
                known = ", ".join(scene.plans) or "none"
                raise SceneError("command line", option_name, f"scene '{scene.name}' has no plan "
                                 f"'{plan}' (plans: {known})") from error
            raise SceneError("command line", option_name, f"{error} [{error_name(error.code)}]") from error
    try:
        expand(steps, scene.object_infos, seat)
    except InstructionError as error:
        raise SceneError("command line", option_name, f"{error} [{error_name(error.code)}]") from error
    return scene_file, scene, name, steps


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


def graph_spec(config: PlanConfig, scene_file: str, episode: Path, skills: tuple[str, ...]) -> GraphSpec:
    gated = config.gated and config.mode == "lockstep"
    return GraphSpec(scene_file, tuple(skills), mode=config.mode, gated=gated, seed=config.seed,
                     policies_dir=config.policies_dir, bag=episode / "bag", start_on=config.start_on)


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
    print("step  action   target          result     time(s)  reason")
    for i, result in enumerate(results):
        verdict = "ok" if result.success else ("not run" if result.not_run else "FAILED")
        print(f"{i:>4}  {result.action:<8} {result.target_text:<15} {verdict:<10} "
              f"{result.duration_s:>7.2f}  {result.reason}")


def execute(config: PlanConfig, instruction, skills, scene_file: str,
            episode: Path) -> tuple[InstructionOutcome | None, dict, str]:
    """Run the instruction (starting the graph unless --attach); (outcome, exit codes, problem)."""
    spec = graph_spec(config, scene_file, episode, skills)
    group = ProcessGroup() if config.attach else start_graph(spec, episode / "logs")
    rclpy.init(args=[])
    monitor = EpisodeMonitor()
    client = InstructionClient(monitor)
    outcome, problem = None, ""
    try:
        if config.attach:
            problem = "" if client.wait_for_server(STARTUP_TIMEOUT_S) else "no scheduler is running"
            problem = problem or client.send(instruction)
        else:
            problem = bring_up(monitor, client, group, spec, instruction)
        if not problem:
            outcome = client.wait_result(config.timeout)
    except KeyboardInterrupt:
        client.cancel()
        problem = "interrupted"
    finally:
        client.destroy()
        monitor.close()
        rclpy.try_shutdown()
        exit_codes = group.stop_all()
    if problem:
        for process in group.dead():
            print(f"--- {process.name} log:\n{process.log_tail()}", file=sys.stderr)
    else:
        report_unclean_exits(group, exit_codes)
    return outcome, exit_codes, problem


def report_unclean_exits(group: ProcessGroup, exit_codes: dict) -> None:
    """A node that did not exit with 0 when the graph was stopped: its code and log tail on stderr."""
    for process in group.processes:
        code = exit_codes.get(process.name)
        if code not in (0, None):
            print(f"warning: node '{process.name}' exited with {code} at shutdown; its log "
                  f"({process.log_path}) ends:\n{process.log_tail()}", file=sys.stderr)


def run(config: PlanConfig) -> int:
    try:
        scene_file, scene, plan_name, steps = resolve_plan(config)
    except (SceneError, FileNotFoundError, KeyError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    skills = () if config.attach else deployable_skills(config.policies_dir)
    episode = make_episode_dir(config.out_root)
    where = ("attached to the running graph" if config.attach
             else f"mode {config.mode}, policies: {', '.join(skills)}")
    start = f", starting {scene.start_on}" if scene.start_on else ""
    print(f"scene '{scene.name}', plan '{plan_name}' ({len(steps)} steps){start}, {where} → {episode}")
    instruction = instruction_from_steps(steps, f"{plan_name}_{datetime.now():%H%M%S}",
                                         config.plan if plan_name == "inline" else "")
    outcome, exit_codes, problem = execute(config, instruction, skills, scene_file, episode)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 3
    print_summary(outcome.steps)
    if not outcome.success:
        print(f"failed [{error_name(outcome.error_code)}]: {outcome.error_msg}")
    outputs = render(episode, scene_file, config.video_size) if config.video and not config.attach else []
    summary = {"scene": scene.name, "scene_file": scene_file, "plan": plan_name, "mode": config.mode,
               "gated": config.gated and config.mode == "lockstep",
               "start_on": None if scene.start_on is None else str(scene.start_on),
               "attach": config.attach, "seed": config.seed, "skills": list(skills),
               "succeeded": outcome.success, "error_code": outcome.error_code,
               "error_name": error_name(outcome.error_code), "error_msg": outcome.error_msg,
               "steps": [r.to_json() for r in outcome.steps], "process_exit_codes": exit_codes,
               "bag": None if config.attach else str(episode / "bag"), "outputs": [str(p) for p in outputs]}
    (episode / "summary.json").write_text(json.dumps(summary, indent=2))
    if not config.attach:
        print(f"bag:     {episode / 'bag'}")
    for path in outputs:
        print(f"{'video:' if path.suffix == '.mp4' else 'picture:':<9}{path}")
    print(f"summary: {episode / 'summary.json'}")
    return 0 if outcome.success else 1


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
