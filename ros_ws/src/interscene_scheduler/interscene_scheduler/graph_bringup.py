"""Bringing up the node graph of an episode as processes: simulator, planner, policies, scheduler
(and the recorder when a bag is wanted). Shared by the `plan` command and the scene evaluation.

Every node runs through ``ros2 run`` in its own session, its output in ``<logs>/<name>.log``. The
simulator starts paused; the caller unpauses it once the graph is matched (see ``bring_up``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from interscene_core.graph_names import policy_node_name
from interscene_core.scheduling import checkpoint_dir
from interscene_core.scheduling.skills import CHECKPOINT_FREE_SKILLS

from .episode_monitor import EpisodeMonitor
from .processes import ManagedProcess, ProcessGroup, ros2_run
from .step_runner import InstructionClient

STARTUP_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class GraphSpec:
    """What to start: ``skills`` get one policy node each (stand and tuck need no checkpoint; a learned
    skill loads ``<policies_dir>/<skill>``); ``bag``: record every topic there (None: no recorder);
    ``scheduler_args``: extra options of the scheduler node."""

    scene_file: str
    skills: tuple[str, ...]
    mode: str = "realtime"
    seed: int = 1
    policies_dir: str = "policies"
    bag: Path | None = None
    scheduler_args: tuple[str, ...] = ()
    start_on: str = ""  # OBJECT[:sit|lie]: the simulator (and scheduler) start the character there
    gated: bool = False  # lockstep only: the scheduler grants every step (a trial repeats exactly)

    @property
    def state_subscribers(self) -> int:
        """Subscriptions the simulator's state must have matched: every policy node, the scheduler,
        the caller's EpisodeMonitor and the recorder if any."""
        return len(self.skills) + 2 + (self.bag is not None)

    @property
    def stream_subscribers(self) -> int:
        """Subscriptions /joint_states, /tf and /clock must each have matched (only the recorder)."""
        return 1 if self.bag is not None else 0


def start_graph(spec: GraphSpec, logs: Path) -> ProcessGroup:
    """Start the graph's processes (recorder first, the paused simulator last)."""
    group = ProcessGroup()

    def start(name: str, package: str, executable: str, *args: str) -> None:
        group.start(ManagedProcess(name, ros2_run(package, executable, *args), logs / f"{name}.log"))

    if spec.bag is not None:
        start("record", "interscene_sim", "record", "--output", str(spec.bag))
    start("planner", "interscene_scheduler", "planner", "--scene", spec.scene_file, "--seed", str(spec.seed))
    for skill in spec.skills:
        checkpoint = () if skill in CHECKPOINT_FREE_SKILLS else ("--checkpoint", str(checkpoint_dir(skill, spec.policies_dir)))
        start(f"policy_{skill}", "interscene_policies", "policy", "--skill", skill, *checkpoint)
    start_on = ("--start-on", spec.start_on) if spec.start_on else ()
    start("scheduler", "interscene_scheduler", "scheduler", "--scene", spec.scene_file, *start_on,
          *spec.scheduler_args)
    gated = ("--gated",) if spec.gated else ()
    start("sim", "interscene_sim", "sim", "--scene", spec.scene_file, "--mode", spec.mode, "--start-paused",
          *gated, *start_on)
    return group


def graph_matched(monitor: EpisodeMonitor, spec: GraphSpec, target_publishers: int) -> bool:
    return monitor.graph_matched(state_subscribers=spec.state_subscribers, target_publishers=target_publishers,
                                 stream_subscribers=spec.stream_subscribers)


def policy_services_visible(monitor: EpisodeMonitor, spec: GraphSpec) -> bool:
    """Whether this process has discovered every policy node's lifecycle get_state service."""
    services = {name for name, _ in monitor.get_service_names_and_types()}
    return all(f"/{policy_node_name(skill)}/get_state" in services for skill in spec.skills)


def wait_graph(monitor: EpisodeMonitor, client: InstructionClient, group: ProcessGroup, spec: GraphSpec,
               target_publishers: int, timeout_s: float = STARTUP_TIMEOUT_S) -> str:
    """Wait until the scheduler's action server is up, the simulator has matched the graph's
    subscriptions (and ``target_publishers`` PD-target publishers) and every policy node's
    lifecycle services are discovered; "" or the reason."""
    def dead() -> str:
        return f"node(s) exited during start-up: {', '.join(p.name for p in group.dead())}" if group.dead() else ""

    if not monitor.spin_until(lambda: client.client.server_is_ready() or group.dead(), timeout_s):
        return f"the scheduler's action server did not come up within {timeout_s:.0f} s"
    if dead():
        return dead()
    if not monitor.spin_until(lambda: graph_matched(monitor, spec, target_publishers) or group.dead(), timeout_s):
        return f"the graph did not come up within {timeout_s:.0f} s"
    if not monitor.spin_until(lambda: policy_services_visible(monitor, spec) or group.dead(), timeout_s):
        return f"the policy nodes' lifecycle services did not appear within {timeout_s:.0f} s"
    return dead()


def bring_up(monitor: EpisodeMonitor, client: InstructionClient, group: ProcessGroup, spec: GraphSpec,
             instruction) -> str:
    """Send the goal to the scheduler while the simulator is paused, then unpause it once the
    simulator has matched every policy node, the recorder, the scheduler and this monitor on its
    state topic (and the recorder on the other streams) and a PD-target publisher (the scheduler
    configures the first step's policy, which creates it). "" or the reason."""
    if not client.wait_for_server(STARTUP_TIMEOUT_S):
        return f"the scheduler's action server did not come up within {STARTUP_TIMEOUT_S:.0f} s"
    problem = client.send(instruction)
    if problem:
        return problem
    ready = lambda: graph_matched(monitor, spec, target_publishers=1)  # noqa: E731
    if not monitor.spin_until(lambda: ready() or client.done() or group.dead(), STARTUP_TIMEOUT_S):
        return f"the graph did not come up within {STARTUP_TIMEOUT_S:.0f} s"
    if group.dead():
        return f"node(s) exited during start-up: {', '.join(p.name for p in group.dead())}"
    if client.done():
        return ""  # the instruction ended before it needed the simulator (e.g. no policy for step 0)
    return monitor.set_paused(False)
