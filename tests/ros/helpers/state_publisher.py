"""Test publisher: a latched SceneDescription, then CharacterState + /tf at a fixed rate.

Message ``i`` (0-based) carries step = i, header stamp = i / rate s, root_pos = (0.01 i, 0, 0.9),
root_quat = (1, 0, 0, 0) (w, x, y, z) and dof_pos[k] = 0.001 i, so a reader can check every field
it decodes; with ``--clock`` a /clock message of time i / rate s precedes message i. Publishing
starts once a subscriber has matched the CharacterState and /tf topics; after ``--count`` messages
(0 = no limit) it prints "done N" and idles (the scene stays latched) until SIGINT / SIGTERM.

Usage: python state_publisher.py [--count N] [--rate HZ] [--scene living_room] [--clock]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import rclpy
from geometry_msgs.msg import TransformStamped
from interscene_msgs.msg import CharacterState
from interscene_msgs.msg import SceneDescription
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from tf2_msgs.msg import TFMessage

from interscene_core import graph_names as names
from interscene_core.humanoid import NUM_BODIES, NUM_DOF
from interscene_core.scene import compile_scene, load_scene, scene_path
from interscene_sim.conversions import sim_time_msg
from interscene_sim.ros_common import LATCHED_QOS, STATE_QOS
from interscene_sim.scene_messages import scene_description_msg

FINGERPRINT = "test-fingerprint"


def state_message(i: int, rate: float) -> CharacterState:
    msg = CharacterState()
    msg.header.stamp = sim_time_msg(i / rate)
    msg.header.frame_id = names.WORLD_FRAME
    msg.step = i
    msg.humanoid_fingerprint = FINGERPRINT
    msg.root_pos = np.array([0.01 * i, 0.0, 0.9])
    msg.root_quat = np.array([1.0, 0.0, 0.0, 0.0])
    msg.dof_pos = np.full(NUM_DOF, 0.001 * i)
    body_quat = np.zeros((NUM_BODIES, 4))
    body_quat[:, 0] = 1.0
    msg.body_quat = body_quat.ravel()
    return msg


def tf_message(i: int, rate: float) -> TFMessage:
    transform = TransformStamped()
    transform.header.stamp = sim_time_msg(i / rate)
    transform.header.frame_id = names.WORLD_FRAME
    transform.child_frame_id = "pelvis"
    transform.transform.translation.x = 0.01 * i
    transform.transform.rotation.w = 1.0
    return TFMessage(transforms=[transform])


class StatePublisher(Node):
    def __init__(self, count: int, rate: float, scene: SceneDescription, clock: bool):
        super().__init__("test_state_publisher")
        self.count, self.rate, self.published = count, rate, 0
        self.clock_pub = self.create_publisher(Clock, names.CLOCK, STATE_QOS) if clock else None
        self.scene_pub = self.create_publisher(SceneDescription, names.SCENE, LATCHED_QOS)
        self.state_pub = self.create_publisher(CharacterState, names.CHARACTER_STATE, STATE_QOS)
        self.tf_pub = self.create_publisher(TFMessage, names.TF, STATE_QOS)
        self.scene_pub.publish(scene)
        self.create_timer(1.0 / rate, self.tick)

    def tick(self) -> None:
        if self.state_pub.get_subscription_count() == 0 or self.tf_pub.get_subscription_count() == 0:
            return
        if self.count and self.published >= self.count:
            return
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=sim_time_msg(self.published / self.rate)))
        self.state_pub.publish(state_message(self.published, self.rate))
        self.tf_pub.publish(tf_message(self.published, self.rate))
        self.published += 1
        if self.published == self.count:
            print(f"done {self.published}", flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=0, help="messages to publish; 0 = no limit")
    parser.add_argument("--rate", type=float, default=30.0, help="Hz")
    parser.add_argument("--scene", default="living_room", help="bundled scene for the SceneDescription")
    parser.add_argument("--clock", action="store_true", help="publish /clock (simulation time) too")
    args = parser.parse_args()
    scene = scene_description_msg(compile_scene(load_scene(scene_path(args.scene))))
    scene.source_file = args.scene
    rclpy.init()
    node = StatePublisher(args.count, args.rate, scene, args.clock)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print("ready", flush=True)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
