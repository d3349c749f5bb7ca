"""`ros2 run interscene_policies policy --skill <skill>`: one lifecycle node per skill.

configure: builds the skill's controller (loading and checking its checkpoint, if the skill has one);
activate: publishes PD targets (interscene_msgs/PDTargets) answering every CharacterState it receives;
deactivate: stops publishing. With `--autostart` the node configures and activates itself.
A state whose humanoid fingerprint differs from ours is refused (logged, no targets published).
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
from interscene_msgs.msg import CharacterState as CharacterStateMsg
from interscene_msgs.msg import PDTargets
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from interscene_core import graph_names as names
from interscene_core.config import option
from interscene_core.controllers import available_skills, make_controller
from interscene_core.humanoid import humanoid_fingerprint
from interscene_sim.conversions import msg_to_state
from interscene_sim.ros_common import CHARACTER_STATE_QOS, STATE_QOS, apply_ros_parameters, config_from_cli, run_node


@dataclasses.dataclass(frozen=True)
class PolicyConfig:
    """Policy node of InterScene: character state in, PD targets out."""

    skill: str = option("stand", f"skill to run; one of: {', '.join(available_skills())}")
    checkpoint: str = option("", "checkpoint directory of a learned skill (empty = the skill's default)")
    autostart: bool = option(False, "configure and activate at start instead of waiting for lifecycle calls")
    node_name: str = option("", "node name (default: interscene_policy_<skill>)")


class PolicyNode(LifecycleNode):
    def __init__(self, config: PolicyConfig, explicit: set[str] = frozenset(), context=None):
        super().__init__(config.node_name or f"interscene_policy_{config.skill}", context=context)
        self.config = apply_ros_parameters(self, config, explicit)
        self.controller = None
        self.active = False
        self.fingerprint = humanoid_fingerprint()
        self.refused_fingerprint = ""
        self.publisher = None
        self.create_subscription(CharacterStateMsg, names.CHARACTER_STATE, self.on_state, CHARACTER_STATE_QOS)
        if self.config.autostart:
            self.trigger_configure()
            self.trigger_activate()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.controller = make_controller(self.config.skill, self.config.checkpoint or None)
        except (ValueError, OSError) as error:
            self.get_logger().error(f"configure failed: {error}")
            return TransitionCallbackReturn.FAILURE
        self.publisher = self.create_lifecycle_publisher(PDTargets, names.PD_TARGETS, STATE_QOS)
        self.get_logger().info(f"configured skill '{self.config.skill}'")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.controller.reset()
        self.active = True
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.publisher is not None:
            self.destroy_lifecycle_publisher(self.publisher)
        self.publisher, self.controller = None, None
        return TransitionCallbackReturn.SUCCESS

    def on_state(self, msg: CharacterStateMsg) -> None:
        if not self.active or self.controller is None:
            return
        if msg.humanoid_fingerprint != self.fingerprint:
            if msg.humanoid_fingerprint != self.refused_fingerprint:
                self.refused_fingerprint = msg.humanoid_fingerprint
                self.get_logger().error(
                    f"refusing states of a different humanoid (fingerprint {msg.humanoid_fingerprint[:12]}…, "
                    f"expected {self.fingerprint[:12]}…)")
            return
        targets = self.controller.pd_targets(msg_to_state(msg), None)
        out = PDTargets(state_step=msg.step, source=self.config.skill,
                        positions=np.asarray(targets, dtype=np.float64).tolist())
        out.header.stamp = msg.header.stamp
        self.publisher.publish(out)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    config, explicit = config_from_cli(PolicyConfig, argv, prog="ros2 run interscene_policies policy")
    return run_node(lambda: PolicyNode(config, explicit), argv)


if __name__ == "__main__":
    sys.exit(main())
