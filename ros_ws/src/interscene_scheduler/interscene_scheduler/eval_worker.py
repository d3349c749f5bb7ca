"""A scene-evaluation worker: one graph per scene (gated lockstep), its trials one after another.

Started by scene_eval as ``python -m interscene_scheduler.eval_worker`` with its own
ROS_DOMAIN_ID. Commands arrive as JSON lines on stdin (``{"cmd": "trial", ...}`` from
eval_trials.TrialSpec.to_command, ``{"cmd": "quit"}``); answers go out as JSON lines on the
original stdout: ``{"event": "started", "pgids"}`` once a graph's processes are started (the
parent kills those process groups should the worker die), ``{"event": "graph", ...}`` once it is
up, ``{"event": "bringup_failed", "reason", "log_tail"}`` (then the worker exits 3) and
``{"event": "result", "trial": {...}}``.
Everything else (the scheduler's feedback, rclpy) goes to stderr, which the parent logs.

A trial: pause the simulator, reset it to the scene's start pose moved by the trial's
perturbation (or, for a graph that starts the character on furniture, to the trial's varied
seated or lying posture there: eval_trials.furniture_start), wait until the scheduler reports it
has taken the reset in (SchedulerStatus.sim_resets), send the plan as an ExecuteInstruction goal,
wait until the scheduler executes the first step (its policy is switched on while the simulator is
paused), resume the simulator, wait for the result (cancelled after the trial's wall time-out),
pause. The simulator is gated (`interscene_core.step_gate`): it takes each step only when the
scheduler grants it, so the wall-clock time of switches and plans does not change a trial, and the
same seed repeats a trial step for step. A graph that failed a
trial's protocol (a service did not answer, a goal was not cancelled in time) is restarted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from interscene_msgs.msg import SchedulerStatus
from interscene_msgs.srv import ResetSim

from interscene_core import graph_names as names
from interscene_core.rotations import heading_angle
from interscene_core.scene import compile_scene
from interscene_core.scheduling import codes, error_name

from .episode_monitor import EpisodeMonitor
from .eval_trials import Perturbation, furniture_start
from .graph_bringup import GraphSpec, start_graph, wait_graph
from .instruction_messages import instruction_from_steps
from .plan_cli import load_scene_starting, resolve_scene_plan
from .processes import ProcessGroup
from .step_runner import FeedbackPrinter, InstructionClient

SERVICE_TIMEOUT_S = 10.0
ENGAGE_TIMEOUT_S = 60.0


class Worker:
    def __init__(self, args: argparse.Namespace, emit):
        self.args, self.emit = args, emit
        self.skills = tuple(args.skills.split(","))
        self.monitor = EpisodeMonitor()
        self.client = InstructionClient(self.monitor)
        self.reset_client = self.monitor.create_client(ResetSim, names.SIM_RESET)
        self.group: ProcessGroup | None = None
        self.spec: GraphSpec | None = None
        self.graph_scene = None  # (scene file, start_on) of the running graph
        self.broken = False
        self.active_skills: set[str] = set()
        self.plans: dict[tuple[str, str, str], tuple] = {}
        self.compiled: dict[tuple[str, str], object] = {}  # (scene file, start_on) -> CompiledScene
        self.graphs = 0
        self.failed_bring_up = False

    # --- the graph ------------------------------------------------------------------------------
    def stop_graph(self) -> None:
        if self.group is not None:
            self.group.stop_all()
        self.group, self.graph_scene, self.broken = None, None, False

    def bring_up(self, scene: str, scene_file: str, start_on: str = "") -> str:
        self.stop_graph()
        self.graphs += 1
        domain = os.environ.get("ROS_DOMAIN_ID", "0")
        logs = (Path(self.args.out) / "logs" / f"worker{self.args.worker_id}"
                / f"domain{domain}_{self.graphs:02d}_{scene}")
        bag = logs / "bag" if self.args.record else None
        self.spec = GraphSpec(scene_file, self.skills, mode="lockstep", gated=True, seed=self.args.seed,
                              policies_dir=self.args.policies_dir, bag=bag,
                              scheduler_args=("--discovery-timeout", str(self.args.discovery_timeout),
                                              "--max-retries", str(self.args.max_retries),
                                              "--max-getup-retries", str(self.args.max_getup_retries),
                                              "--arrival-speed", str(self.args.arrival_speed),
                                              "--tuck-before-getup" if self.args.tuck_before_getup else "--no-tuck-before-getup"),
                              start_on=start_on)
        started = time.monotonic()
        self.group = start_graph(self.spec, logs)
        self.emit({"event": "started", "pgids": [p.process.pid for p in self.group.processes]})
        self.monitor.sim_status, self.monitor.state = None, None
        self.active_skills = set()
        problem = wait_graph(self.monitor, self.client, self.group, self.spec, target_publishers=0)
        if problem:
            tails = "\n".join(f"--- {p.name} ({'exited ' + str(p.returncode()) if not p.running() else 'running'}):"
                              f"\n{p.log_tail()}" for p in (self.group.dead() or self.group.processes))
            self.emit({"event": "bringup_failed", "scene": scene, "reason": problem, "log_tail": tails})
            self.failed_bring_up = True
            return problem
        self.graph_scene = (scene_file, start_on)
        self.emit({"event": "graph", "scene": scene, "bringup_s": round(time.monotonic() - started, 2),
                   "logs": str(logs)})
        return ""

    # --- services -------------------------------------------------------------------------------
    def reset(self, qpos) -> str:
        if not self.reset_client.wait_for_service(timeout_sec=SERVICE_TIMEOUT_S):
            return f"the reset service {names.SIM_RESET} is not available"
        request = ResetSim.Request(to_scene_start=False, qpos=list(map(float, qpos)))
        answer = self.monitor.call(self.reset_client, request, SERVICE_TIMEOUT_S)
        if answer is None:
            return "the reset service did not answer"
        return "" if answer.success else answer.message

    # --- one trial ------------------------------------------------------------------------------
    def resolve(self, scene_file: str, plan_text: str, start_on: str):
        key = (scene_file, plan_text, start_on)
        if key not in self.plans:
            self.plans[key] = resolve_scene_plan(scene_file, plan_text, start_on=start_on)
        return self.plans[key]

    def start_state(self, cmd: dict, scene) -> tuple[np.ndarray, dict, float]:
        """The trial's start qpos (35,), its perturbation as JSON and the start yaw (deg)."""
        if not cmd.get("start_on"):
            perturbation = Perturbation.from_seed(cmd["trial_seed"])
            return (perturbation.start_qpos(scene.character), perturbation.to_json(),
                    scene.character.yaw_deg + perturbation.dyaw_deg)
        key = (cmd["scene_file"], cmd["start_on"])
        if key not in self.compiled:
            self.compiled[key] = compile_scene(load_scene_starting(*key)[1])
        qpos, variation = furniture_start(self.compiled[key], cmd["trial_seed"])
        return qpos, variation, math.degrees(heading_angle(qpos[3:7]))

    def run_trial(self, cmd: dict) -> dict:
        start_on = cmd.get("start_on", "")
        _, scene, plan_name, steps = self.resolve(cmd["scene_file"], cmd["plan_text"], start_on)
        qpos, perturbation, start_yaw = self.start_state(cmd, scene)  # build_trials checked the start fits
        instruction_id = f"{cmd['scene']}/{cmd['plan']}/{cmd['trial_index']}"
        instruction = instruction_from_steps(steps, instruction_id, cmd["plan_text"] if plan_name == "inline" else "")
        record = {"scene": cmd["scene"], "plan": cmd["plan"], "trial_index": cmd["trial_index"],
                  "trial_seed": cmd["trial_seed"], "perturbation": perturbation,
                  "start_pose": {"x": round(float(qpos[0]), 4), "y": round(float(qpos[1]), 4),
                                 "yaw_deg": round(float(start_yaw), 3)},
                  "worker": self.args.worker_id, "timed_out": False}
        printer = FeedbackPrinter(stream=sys.stderr)
        self.client.printer = printer
        print(f"== trial {instruction_id} (seed {cmd['trial_seed']})", file=sys.stderr, flush=True)
        started = time.monotonic()
        timeout = float(cmd["timeout_s"])
        problem = self.monitor.set_paused(True)
        resets_before = self.monitor.state_resets
        problem = problem or self.reset(qpos)
        if not problem:
            # The plan must be expanded and planned from the reset state: the scheduler takes the
            # reset in (its seat, its latest root position) before the goal arrives.
            if not self.monitor.scheduler_saw_reset(resets_before):
                print("the scheduler did not report the reset within 2 s; sending the plan anyway",
                      file=sys.stderr, flush=True)
            problem = self.client.send(instruction)
        if not problem:
            def engaged() -> bool:
                latest = printer.latest
                return self.client.done() or (latest is not None and latest.state == SchedulerStatus.STATE_EXECUTING)
            if not self.monitor.spin_until(engaged, min(timeout, ENGAGE_TIMEOUT_S)):
                problem = "the scheduler did not start the first step in time"
        if not problem and not self.client.done():
            self.active_skills.add(printer.latest.active_skill)
            # The policy of the first step was just configured: its publisher must be matched first.
            # The gated simulator has not moved since the reset: the scheduler grants step 0 only now.
            self.monitor.spin_until(lambda: self.monitor.graph_matched(0, len(self.active_skills), 0), 5.0)
            problem = self.monitor.set_paused(False)
        outcome = None
        if not problem:
            outcome = self.client.wait_result(max(1.0, timeout - (time.monotonic() - started)))
        paused, end = self.monitor.pause_and_read()  # the gated simulator stood still since the result
        record["wall_s"] = round(time.monotonic() - started, 3)
        record["end_root"] = [round(float(v), 4) for v in end.root_pos] if end is not None else None
        if problem or outcome is None:
            self.client.cancel()
            self.broken = True
            record.update(success=False, error_code=codes.UNKNOWN, error_name=error_name(codes.UNKNOWN),
                          error_msg=f"evaluation: {problem}", steps=[], sim_s=0.0)
            return record
        no_result = outcome.error_msg.startswith("no result within")
        if no_result or paused:
            self.broken = True  # the scheduler may still be busy with the cancelled goal
        record["timed_out"] = no_result or outcome.error_code == codes.CANCELED  # only the time-out cancels
        message = outcome.error_msg
        if record["timed_out"]:
            message = f"trial wall time-out ({timeout:g} s): {message}"
        record.update(success=outcome.success, error_code=outcome.error_code, error_name=error_name(outcome.error_code),
                      error_msg=message, steps=[s.to_json() for s in outcome.steps],
                      sim_s=round(sum(s.duration_s for s in outcome.steps), 3))
        return record

    def handle(self, cmd: dict) -> bool:
        """Run one command; False once the worker should exit."""
        if cmd.get("cmd") != "trial":
            return False
        start_on = cmd.get("start_on", "")
        if self.graph_scene != (cmd["scene_file"], start_on) or self.broken:
            if self.bring_up(cmd["scene"], cmd["scene_file"], start_on):
                return False
        self.emit({"event": "result", "trial": self.run_trial(cmd)})
        return True

    def close(self) -> None:
        self.client.destroy()
        self.monitor.close()
        self.stop_graph()


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m interscene_scheduler.eval_worker")
    parser.add_argument("--worker-id", type=int, required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--skills", default="stand")
    parser.add_argument("--policies-dir", default="policies")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--discovery-timeout", type=float, default=3.0)
    parser.add_argument("--max-retries", type=int, default=1)
    parser.add_argument("--max-getup-retries", type=int, default=2)
    parser.add_argument("--arrival-speed", type=float, default=0.3)
    parser.add_argument("--record", action="store_true")
    parser.add_argument("--tuck-before-getup", action=argparse.BooleanOptionalAction, default=True)
    args = parser.parse_args(argv)
    protocol = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # stray prints must not corrupt the protocol

    def emit(event: dict) -> None:
        protocol.write(json.dumps(event) + "\n")
        protocol.flush()

    signal.signal(signal.SIGTERM, _raise_interrupt)
    rclpy.init(args=[])
    worker = Worker(args, emit)
    code = 0
    try:
        for line in sys.stdin:
            if line.strip() and not worker.handle(json.loads(line)):
                code = 3 if worker.failed_bring_up else 0
                break
    except KeyboardInterrupt:
        code = 130
    finally:
        worker.close()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
