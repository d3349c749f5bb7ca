"""`ros2 run interscene_policies policy --skill <skill>`: one lifecycle node per skill.

Node name ``interscene_policy_<skill>`` (graph_names.policy_node_name); the scheduler drives it
through ``/<node>/change_state`` and ``/<node>/get_state``.

configure: builds the skill's controller; a learned skill loads its checkpoint (``--checkpoint``,
default ``policies/<skill>``) and refuses one whose contract does not fit this build (skill,
humanoid, joint order, PD gains, control rates, tensor shapes: checkpoint.load_policy lists every
difference in the log) -> the transition fails and the node stays unconfigured.
activate: publishes PD targets (interscene_msgs/PDTargets) answering every CharacterState it receives;
deactivate: stops publishing and forgets its goal. With `--autostart` it configures and activates itself.

Goals: the node keeps the newest interscene_msgs/PolicyGoal on POLICY_GOAL whose ``skill`` is its
own, and turns it into a controllers.Goal (world frame, m, s): ``target`` (3,), ``object_name``,
``path_xy`` (N, 2) and ``path_dt`` (s) of a followed path, ``extra["path_times"]`` (N,) time offsets
(s) and ``extra["path_start_time"]`` (sim s); the target object's ``extra["bbox_corners"]`` (8, 3)
and ``extra["facing"]`` (2,) come from the latched SceneDescription on SCENE. A learned skill
without a goal publishes nothing (and says so in its log): the simulator holds the last pose.
A state whose humanoid fingerprint differs from ours is refused (logged, no targets published).
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
from interscene_msgs.msg import CharacterState as CharacterStateMsg
from interscene_msgs.msg import PDTargets, PolicyGoal, SceneDescription
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from interscene_core import graph_names as names
from interscene_core import learned_controllers
from interscene_core.config import option
from interscene_core.controllers import Goal, available_skills, make_controller
from interscene_core.humanoid import humanoid_fingerprint
from interscene_core.scheduling.skills import CHECKPOINT_FREE_SKILLS, checkpoint_dir
from interscene_sim.conversions import msg_to_state, time_msg_seconds
from interscene_sim.ros_common import (CHARACTER_STATE_QOS, LATCHED_QOS, STATE_QOS, apply_ros_parameters,
                                       config_from_cli, run_node)

POLICY_GOAL_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""POLICY_GOAL (publisher and subscribers): a (re)started node receives the newest goals."""
LOG_THROTTLE_S = 2.0


@dataclasses.dataclass(frozen=True)
class PolicyConfig:
    """Policy node of InterScene: character state (+ goal) in, PD targets out."""

    skill: str = option("stand", f"skill to run; one of: {', '.join(available_skills())}")
    checkpoint: str = option("", "checkpoint of a learned skill (folder or stem; empty = policies/<skill>)")
    autostart: bool = option(False, "configure and activate at start instead of waiting for lifecycle calls")
    node_name: str = option("", "node name (default: interscene_policy_<skill>)")


def scene_objects(msg: SceneDescription) -> dict[str, dict[str, np.ndarray]]:
    """Object name -> {"bbox_corners" (8, 3), "facing" (2,), "position" (2,), "yaw" ()} (world, m, rad)."""
    return {obj.name: {"bbox_corners": np.array([[p.x, p.y, p.z] for p in obj.bbox_corners]),
                       "facing": np.array([obj.facing.x, obj.facing.y]),
                       "position": np.array([obj.pose.x, obj.pose.y]), "yaw": np.array(obj.pose.theta)}
            for obj in msg.objects}


def goal_from_msg(msg: PolicyGoal, objects: dict[str, dict[str, np.ndarray]]) -> Goal:
    """A PolicyGoal -> controllers.Goal (see module docstring); object fields only when the scene
    knows the object."""
    extra: dict = {"instruction_id": msg.instruction_id, "step_index": int(msg.step_index)}
    extra.update(objects.get(msg.object_name, {}))
    path_xy, path_dt = None, None
    if msg.path.poses:
        path_xy = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.path.poses])
        times = np.array([time_msg_seconds(p.header.stamp) for p in msg.path.poses])
        extra["path_times"], extra["path_start_time"] = times, float(msg.path_start_time)
        path_dt = float(np.median(np.diff(times))) if len(times) > 1 else None
    target = np.array([msg.target.x, msg.target.y, msg.target.z]) if msg.has_target else None
    return Goal(target=target, object_name=msg.object_name or None, path_xy=path_xy, path_dt=path_dt, extra=extra)


class PolicyNode(LifecycleNode):
    def __init__(self, config: PolicyConfig, explicit: set[str] = frozenset(), context=None):
        super().__init__(config.node_name or names.policy_node_name(config.skill), context=context)
        self.config = apply_ros_parameters(self, config, explicit)
        self.skill = self.config.skill
        self.needs_goal = self.skill in learned_controllers.GOAL_BUILDERS
        self.controller = None
        self.active = False
        self.goal: Goal | None = None
        self.goal_msg: PolicyGoal | None = None
        self.latest_state: CharacterStateMsg | None = None
        self.objects: dict[str, dict[str, np.ndarray]] = {}
        self.fingerprint = humanoid_fingerprint()
        self.refused_fingerprint = ""
        self.publisher = None
        self.create_subscription(CharacterStateMsg, names.CHARACTER_STATE, self.on_state, CHARACTER_STATE_QOS)
        self.create_subscription(PolicyGoal, names.POLICY_GOAL, self.on_goal, POLICY_GOAL_QOS)
        self.create_subscription(SceneDescription, names.SCENE, self.on_scene, LATCHED_QOS)
        if self.config.autostart:
            self.trigger_configure()
            self.trigger_activate()

    def checkpoint_path(self) -> str | None:
        if self.skill in CHECKPOINT_FREE_SKILLS:
            return self.config.checkpoint or None
        return self.config.checkpoint or str(checkpoint_dir(self.skill))

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.controller = make_controller(self.skill, self.checkpoint_path())
        except (ValueError, OSError) as error:  # PolicyMismatchError is a ValueError listing the differences
            self.get_logger().error(f"configure failed for skill '{self.skill}': {error}")
            return TransitionCallbackReturn.FAILURE
        self.publisher = self.create_lifecycle_publisher(PDTargets, names.PD_TARGETS, STATE_QOS)
        source = f" from {self.checkpoint_path()}" if self.checkpoint_path() else ""
        self.get_logger().info(f"configured skill '{self.skill}'{source}")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.controller.reset()
        self.active = True
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.goal, self.goal_msg = None, None
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.publisher is not None:
            self.destroy_lifecycle_publisher(self.publisher)
        self.publisher, self.controller = None, None
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self) -> None:
        """Also release the lifecycle state machine: rclpy's LifecycleNode leaves it holding the node,
        which then stays in the graph (its lifecycle services too) until garbage collection."""
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()

    def on_goal(self, msg: PolicyGoal) -> None:
        if msg.skill != self.skill:
            return
        self.goal_msg = msg
        self.goal = goal_from_msg(msg, self.objects)
        if self.controller is not None:
            self.controller.reset()
        if self.active and self.latest_state is not None:
            # Answer the newest state again with the new goal: whether the state or the goal was
            # read first must not decide which goal drives that state's step (gated lockstep).
            self.answer(self.latest_state)

    def on_scene(self, msg: SceneDescription) -> None:
        self.objects = scene_objects(msg)
        if self.goal_msg is not None:
            self.goal = goal_from_msg(self.goal_msg, self.objects)
            if self.active and self.latest_state is not None:
                self.answer(self.latest_state)  # a goal that named an object only now complete

    def on_state(self, msg: CharacterStateMsg) -> None:
        self.latest_state = msg
        if self.active:
            self.answer(msg)

    def answer(self, msg: CharacterStateMsg) -> None:
        """Publish PD targets for the state `msg` with the current goal (tagged with its goal_id)."""
        if self.controller is None:
            return
        if msg.humanoid_fingerprint != self.fingerprint:
            if msg.humanoid_fingerprint != self.refused_fingerprint:
                self.refused_fingerprint = msg.humanoid_fingerprint
                self.get_logger().error(
                    f"refusing states of a different humanoid (fingerprint {msg.humanoid_fingerprint[:12]}…, "
                    f"expected {self.fingerprint[:12]}…)")
            return
        if self.needs_goal and self.goal is None:
            self.get_logger().warning(f"skill '{self.skill}' has no goal yet (none on {names.POLICY_GOAL}): "
                                      "publishing no PD targets", throttle_duration_sec=LOG_THROTTLE_S)
            return
        try:
            targets = self.controller.pd_targets(msg_to_state(msg), self.goal)
        except ValueError as error:
            self.get_logger().error(f"skill '{self.skill}': no PD targets for step {msg.step}: {error}",
                                    throttle_duration_sec=LOG_THROTTLE_S)
            return
        out = PDTargets(state_step=msg.step, source=self.skill,
                        goal_id=self.goal_msg.goal_id if self.goal_msg is not None else 0,
                        positions=np.asarray(targets, dtype=np.float64).tolist())
        out.header.stamp = msg.header.stamp
        self.publisher.publish(out)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    config, explicit = config_from_cli(PolicyConfig, argv, prog="ros2 run interscene_policies policy")
    return run_node(lambda: PolicyNode(config, explicit), argv)


if __name__ == "__main__":
    sys.exit(main())
