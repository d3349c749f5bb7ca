"""`ros2 run interscene_sim sim`: the MuJoCo simulator node. The simulator owns time.

Loads a scene, steps physics at 120 Hz (4 substeps per 30 Hz control step), applies the latest valid PD
targets, and publishes per control step: CharacterState, /joint_states, /tf, /clock; latched: the scene
description and scene markers; SimStatus at 2 Hz and on every change.

Modes: `realtime` (a wall-clock timer steps the physics at 30 Hz) and `lockstep` (one control step per
PD target that answers the latest published state, as fast as the graph goes; if none arrives within
`lockstep_timeout` of wall time, the simulator steps anyway holding the last valid targets).
`gated` lockstep also waits for the scheduler's StepGrant of each step and takes the granted skill's
targets only (`interscene_core.step_gate`): the world stands still while the scheduler plans or
switches policies, so a trial repeats exactly.
Safety: targets are clamped to joint ranges; NaN / wrong-size / stale targets are rejected with a reason;
with no valid target for `target_timeout` s of simulation time it holds the last valid pose under damped
PD and reports `holding` on the status topic.
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np
from interscene_msgs.msg import CharacterState as CharacterStateMsg
from interscene_msgs.msg import PDTargets, SceneDescription, SimStatus, StepGrant
from interscene_msgs.srv import ResetSim, StepSim
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from interscene_core import graph_names as names
from interscene_core.actions import validate_pd_targets
from interscene_core.config import option
from interscene_core.humanoid import BODY_NAMES, humanoid_fingerprint
from interscene_core.scene import compile_scene, load_scene, resolve_scene_file, with_start_on
from interscene_core.simulator import Simulator
from interscene_core.step_gate import StepGate

from .conversions import body_tf_msg, joint_state_msg, sim_time_msg, state_to_msg
from .ros_common import CHARACTER_STATE_QOS, LATCHED_QOS, STATE_QOS, apply_ros_parameters, run_scene_node
from .scene_messages import scene_description_msg, scene_markers_msg

MAX_CATCH_UP_STEPS = 3


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """MuJoCo simulator node of InterScene."""

    scene: str = option("living_room", "bundled scene name or path to a scene YAML file")
    start_on: str = option("", "start (and reset) seated or lying on an object, OBJECT[:sit|lie], instead of "
                               "the scene's own start (its start_on, or standing)")
    mode: str = option("realtime", "realtime: 30 Hz wall clock; lockstep: one step per PD target",
                       choices=("realtime", "lockstep"))
    target_timeout: float = option(0.05, "simulation s without a valid PD target before the sim reports holding "
                                         "the last valid pose")
    lockstep_timeout: float = option(0.5, "lockstep: wall s without an answering target before stepping anyway")
    gated: bool = option(False, "lockstep only: also wait for the scheduler's grant of each step "
                                "(interscene_msgs/StepGrant), so that a trial repeats exactly")
    start_paused: bool = option(False, "start paused (advance with the step service)")
    status_rate: float = option(2.0, "Hz of the periodic SimStatus")


class SimNode(Node):
    def __init__(self, config: SimConfig, explicit: set[str] = frozenset(), context=None):
        super().__init__("interscene_sim", context=context)
        self.config = apply_ros_parameters(self, config, explicit)
        scene_file = resolve_scene_file(self.config.scene)
        scene = with_start_on(load_scene(scene_file), self.config.start_on)
        self.compiled = compile_scene(scene)
        self.sim = Simulator(self.compiled.model)
        self.fingerprint = humanoid_fingerprint()
        self.parent_index = _body_parent_index(self.compiled.model)
        self.control_dt = 1.0 / self.sim.physics.control_hz
        self.lockstep = self.config.mode == "lockstep"
        if self.config.gated and not self.lockstep:
            raise ValueError("--gated needs --mode lockstep (a realtime simulator follows the wall clock)")
        self.gate = StepGate() if self.config.gated else None
        self.grant_wall = 0.0
        self.resets = 0
        self.paused = self.config.start_paused
        self.last_target_sim_time = 0.0
        self.last_target_wall = time.monotonic()
        self.accepted = 0
        self.rejected = 0
        self.last_rejection = ""
        self.received_any = False
        self.status_state = ""

        self.pub_state = self.create_publisher(CharacterStateMsg, names.CHARACTER_STATE, CHARACTER_STATE_QOS)
        self.pub_joints = self.create_publisher(JointState, names.JOINT_STATES, STATE_QOS)
        self.pub_tf = self.create_publisher(TFMessage, names.TF, STATE_QOS)
        self.pub_clock = self.create_publisher(Clock, names.CLOCK, STATE_QOS)
        self.pub_status = self.create_publisher(SimStatus, names.SIM_STATUS, STATE_QOS)
        self.pub_scene = self.create_publisher(SceneDescription, names.SCENE, LATCHED_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, names.SCENE_MARKERS, LATCHED_QOS)
        self.sub_targets = self.create_subscription(PDTargets, names.PD_TARGETS, self.on_targets, STATE_QOS)
        self.create_subscription(StepGrant, names.SIM_STEP_GRANT, self.on_grant, STATE_QOS)
        self.create_service(ResetSim, names.SIM_RESET, self.on_reset)
        self.create_service(SetBool, names.SIM_PAUSE, self.on_pause)
        self.create_service(StepSim, names.SIM_STEP, self.on_step)

        scene_msg = scene_description_msg(self.compiled)
        scene_msg.source_file = scene_file
        self.pub_scene.publish(scene_msg)
        self.pub_markers.publish(scene_markers_msg(self.compiled))
        self.create_timer(1.0 / self.config.status_rate, self.publish_status)
        if self.lockstep:
            self.create_timer(self.config.lockstep_timeout, self.on_lockstep_watchdog)
        else:
            self.wall_start = time.monotonic()
            self.sim_time_at_start = self.sim.time
            self.create_timer(self.control_dt, self.on_realtime_tick)
        self.publish_state()
        self.get_logger().info(
            f"scene '{self.compiled.scene.name}' ({scene_file}), mode {self.config.mode}"
            f"{' (gated)' if self.gate else ''}, "
            f"{'starting ' + str(scene.start_on) + ', ' if scene.start_on else ''}"
            f"{'paused' if self.paused else 'running'}")

    # --- stepping -------------------------------------------------------------------------------
    def advance(self, steps: int = 1) -> None:
        for _ in range(steps):
            self.sim.step_control()
            reason = self.sim.reset_if_diverged()
            if reason:
                self.new_timeline()
                self.get_logger().error(f"simulation diverged ({reason}); reset to the scene start")
            self.publish_state()
        self.update_status()

    def on_realtime_tick(self) -> None:
        if self.paused:
            return
        behind = (time.monotonic() - self.wall_start) - (self.sim.time - self.sim_time_at_start)
        steps = int(np.clip(np.floor(behind / self.control_dt), 1, MAX_CATCH_UP_STEPS))
        if behind > MAX_CATCH_UP_STEPS * self.control_dt:  # too far behind: give up catching up
            self.wall_start = time.monotonic() - (self.sim.time - self.sim_time_at_start)
        self.advance(steps)

    def on_lockstep_watchdog(self) -> None:
        if self.gate is not None:
            if (not self.paused and self.gate.granted_step == self.sim.step_count
                    and time.monotonic() - self.grant_wall > self.config.lockstep_timeout):
                self.get_logger().warning(f"'{self.gate.granted_skill}' did not answer step {self.sim.step_count} "
                                          f"within {self.config.lockstep_timeout:g} s: holding its targets",
                                          throttle_duration_sec=1.0)
                self.take_gated_step(timed_out=True)
            return
        if not self.paused and time.monotonic() - self.last_target_wall > self.config.lockstep_timeout:
            self.last_target_wall = time.monotonic()
            self.advance(1)

    def new_timeline(self) -> None:
        """After any reset (service or divergence): count it (CharacterState.resets) and start the
        gate over, so the first step holds."""
        self.resets += 1
        if self.gate is not None:
            self.gate.reset()

    def take_gated_step(self, timed_out: bool = False) -> None:
        """Gated lockstep: take the step if the grant and its skill's answer allow it."""
        if self.paused:
            return
        go, targets = self.gate.next_step(self.sim.step_count, timed_out)
        if not go:
            return
        if targets is not None:
            self.sim.set_pd_targets(targets)
        self.gate.stepped()
        self.advance(1)

    # --- inputs ---------------------------------------------------------------------------------
    def on_grant(self, msg: StepGrant) -> None:
        if self.gate is None:
            return
        repeated = self.gate.granted_step == int(msg.step)
        if self.gate.grant(int(msg.step), msg.skill, self.sim.step_count, int(msg.goal_id)):
            if not repeated:  # the watchdog counts from the first grant of a step, not its repeats
                self.grant_wall = time.monotonic()
            self.take_gated_step()

    def on_targets(self, msg: PDTargets) -> None:
        if self.lockstep and msg.state_step + 1 == self.sim.step_count and msg.goal_id:
            return  # a policy's second answer to the previous state, after a new goal: not needed any more
        if self.lockstep and msg.state_step != self.sim.step_count:
            self.reject(f"stale targets for step {msg.state_step} (current step {self.sim.step_count})")
            return
        ok, clamped, reason = validate_pd_targets(np.asarray(msg.positions, dtype=np.float64))
        if not ok:
            self.reject(f"from '{msg.source}': {reason}")
            return
        self.accepted += 1
        self.received_any = True
        self.last_target_sim_time = self.sim.time
        self.last_target_wall = time.monotonic()
        if self.gate is not None:
            self.gate.offer(int(msg.state_step), msg.source, clamped, int(msg.goal_id))
            self.take_gated_step()
            return
        self.sim.set_pd_targets(clamped)
        if self.lockstep and not self.paused:
            self.advance(1)
        else:
            self.update_status()

    def reject(self, reason: str) -> None:
        self.rejected += 1
        new_reason = reason != self.last_rejection
        self.last_rejection = reason
        self.get_logger().warning(f"PD targets rejected: {reason}", throttle_duration_sec=1.0)
        self.update_status(force=new_reason)

    def on_reset(self, request: ResetSim.Request, response: ResetSim.Response) -> ResetSim.Response:
        try:
            if request.to_scene_start:
                self.sim.reset(reason="reset service: scene start")
            else:
                qvel = np.asarray(request.qvel) if len(request.qvel) else None
                self.sim.reset(np.asarray(request.qpos), qvel, reason="reset service: given state")
        except ValueError as error:
            response.success, response.message = False, f"reset refused: {error}"
            return response
        if not self.lockstep:
            self.wall_start, self.sim_time_at_start = time.monotonic(), self.sim.time
        self.new_timeline()
        self.last_target_sim_time = self.sim.time
        self.publish_state()
        self.update_status(force=True)
        response.success, response.message = True, "reset done"
        return response

    def on_pause(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self.paused = bool(request.data)
        if not self.paused and not self.lockstep:
            self.wall_start, self.sim_time_at_start = time.monotonic(), self.sim.time
        self.update_status(force=True)
        response.success, response.message = True, "paused" if self.paused else "running"
        if not self.paused and self.gate is not None:
            self.grant_wall = time.monotonic()
            self.take_gated_step()  # a grant that came while paused
        return response

    def on_step(self, request: StepSim.Request, response: StepSim.Response) -> StepSim.Response:
        if not self.paused:
            response.success, response.message = False, "step needs a paused simulation (use the pause service)"
        elif request.steps < 1:
            response.success, response.message = False, "steps must be >= 1"
        else:
            self.advance(int(request.steps))
            response.success, response.message = True, f"stepped {request.steps}"
        response.sim_time, response.step = self.sim.time, self.sim.step_count
        return response

    # --- outputs --------------------------------------------------------------------------------
    def publish_state(self) -> None:
        state = self.sim.state()
        self.pub_clock.publish(Clock(clock=sim_time_msg(state.time)))
        state_msg = state_to_msg(state, self.fingerprint)
        state_msg.resets = self.resets
        self.pub_state.publish(state_msg)
        efforts = self.sim.data.actuator_force[self.sim.index.actuator_ids]
        self.pub_joints.publish(joint_state_msg(state, efforts))
        self.pub_tf.publish(body_tf_msg(state, self.parent_index))

    def current_state_and_message(self) -> tuple[str, str]:
        if self.paused:
            return SimStatus.STATE_PAUSED, "paused"
        since = self.sim.time - self.last_target_sim_time
        if not self.received_any:
            return SimStatus.STATE_HOLDING, "holding the start pose: no PD target received yet"
        if since > self.config.target_timeout:
            return SimStatus.STATE_HOLDING, f"holding the last valid pose: no valid PD target for {since:.2f} s"
        waiting = self.gate.waiting_for(self.sim.step_count) if self.gate is not None else ""
        return SimStatus.STATE_RUNNING, f"running (gated lockstep: {waiting})" if waiting else "running"

    def update_status(self, force: bool = False) -> None:
        state, _ = self.current_state_and_message()
        if force or state != self.status_state:
            self.publish_status()

    def publish_status(self) -> None:
        state, message = self.current_state_and_message()
        if state == SimStatus.STATE_HOLDING and self.status_state == SimStatus.STATE_RUNNING:
            self.get_logger().warning(message)
        self.status_state = state
        msg = SimStatus(state=state, mode=self.config.mode, gated=self.gate is not None, sim_time=self.sim.time,
                        step=self.sim.step_count, message=message,
                        seconds_since_target=self.sim.time - self.last_target_sim_time,
                        targets_accepted=self.accepted, targets_rejected=self.rejected,
                        last_rejection=self.last_rejection,
                        state_subscribers=self.pub_state.get_subscription_count(),
                        stream_subscribers=min(p.get_subscription_count()
                                               for p in (self.pub_joints, self.pub_tf, self.pub_clock)),
                        target_publishers=self.sub_targets.get_publisher_count())
        msg.header.stamp = sim_time_msg(self.sim.time)
        self.pub_status.publish(msg)


def _body_parent_index(model) -> np.ndarray:
    """BODY_NAMES index of each body's parent body; -1 for the pelvis (its parent is the world)."""
    ids = [model.body(name).id for name in BODY_NAMES]
    position = {body_id: i for i, body_id in enumerate(ids)}
    return np.array([position.get(int(model.body_parentid[b]), -1) for b in ids])


def main(argv: list[str] | None = None) -> int:
    return run_scene_node(SimNode, SimConfig, "ros2 run interscene_sim sim", argv)


if __name__ == "__main__":
    sys.exit(main())
