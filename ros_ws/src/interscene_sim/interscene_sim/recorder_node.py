"""`ros2 run interscene_sim record`: records topics to a rosbag2 bag (MCAP, metadata version 9).

Messages arrive through raw subscriptions and are written as the CDR bytes the middleware delivered
(no deserialisation). Every message definition is embedded in the bag (from the typestore built of
interscene_msgs' and tf2_msgs' .msg files plus the ROS 2 Jazzy types), so Foxglove,
mcap-ros2-support and rosbags' AnyReader decode the bag without our packages.

Topics: the listed ones, or by default every topic of the graph that has a publisher (the graph
names of interscene_core.graph_names and anything else discovered; /rosout and /parameter_events
only when listed). The graph is re-checked every `discovery_period` s. Each subscription follows its
publishers' QoS: reliable unless one is best-effort, transient local (latched) when all publishers
are, so a recorder that joins late still gets the scene description.

Timestamps: the middleware's receive time (ns since the epoch), or with `--clock-time` the /clock
time (messages that arrive before the first /clock are stamped with it).

Crash safety: every `flush_period` s the pending chunk goes to disk and metadata.yaml is rewritten,
so after SIGKILL the bag keeps everything up to the last flush; readers in interscene_core.bagio
repair such a bag (`python -m interscene_core.bagio reindex BAG`). SIGINT / SIGTERM close it cleanly.
"""

from __future__ import annotations

import dataclasses
import importlib
import sys
import time
from functools import partial

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from interscene_core import graph_names as names
from interscene_core.bagio import build_typestore, open_bag_writer, register_msg_dirs
from interscene_core.config import option

from .ros_common import apply_ros_parameters, config_from_cli, run_node

INTERFACE_PACKAGES = ("interscene_msgs", "tf2_msgs")
INFRASTRUCTURE_TOPICS = ("/rosout", "/parameter_events")
SUBSCRIPTION_DEPTH = 100
MAX_MESSAGES_BEFORE_CLOCK = 10_000


@dataclasses.dataclass(frozen=True)
class RecorderConfig:
    """Episode recorder: topics to a rosbag2 bag (MCAP storage, metadata version 9)."""

    output: str = option("", "bag directory to create (must not exist); empty: "
                             "rosbag2_YYYY_MM_DD-HH_MM_SS in the current directory")
    topics: str = option("", "comma-separated topics to record; empty: all graph topics")
    clock_time: bool = option(False, "stamp messages with /clock (simulation) time, not receive time")
    flush_period: float = option(1.0, "s between flushes to disk: what a SIGKILL may lose at most")
    discovery_period: float = option(0.5, "s between checks of the graph for new topics")


def bag_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile as rosbags stores it in the bag (offered_qos_profiles)."""
    def qos_time(duration) -> QosTime:
        return QosTime(*divmod(duration.nanoseconds, 1_000_000_000))

    return Qos(QosHistory(profile.history.value), profile.depth,
               QosReliability(profile.reliability.value), QosDurability(profile.durability.value),
               qos_time(profile.deadline), qos_time(profile.lifespan),
               QosLiveliness(profile.liveliness.value), qos_time(profile.liveliness_lease_duration),
               profile.avoid_ros_namespace_conventions)


def subscription_qos(publisher_profiles: list[QoSProfile]) -> QoSProfile:
    """A profile compatible with every publisher: best effort / volatile if any publisher is."""
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in publisher_profiles)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publisher_profiles)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SUBSCRIPTION_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def message_class(msgtype: str):
    """The generated Python class of ``pkg/msg/Name`` (ImportError / AttributeError if absent)."""
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


class RecorderNode(Node):
    """Subscribes (raw) to the selected topics as they appear and writes them to the bag."""

    def __init__(self, config: RecorderConfig, explicit: set[str] = frozenset()):
        super().__init__("recorder")
        self.config = apply_ros_parameters(self, config, explicit)
        self.set_parameters([Parameter("use_sim_time", value=self.config.clock_time)])
        if self.config.flush_period <= 0 or self.config.discovery_period <= 0:
            raise ValueError("flush_period and discovery_period must be > 0")
        self.requested = [t.strip() for t in self.config.topics.split(",") if t.strip()]
        try:
            shares = [get_package_share_directory(p) for p in INTERFACE_PACKAGES]
        except PackageNotFoundError as error:
            raise ValueError(f"interface package not found: {error}") from error
        self.typestore = build_typestore(shares)
        path = self.config.output or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
        try:
            self.writer = open_bag_writer(path, self.typestore)
        except Exception as error:  # rosbags raises WriterError / OSError for an existing or bad path
            raise ValueError(f"cannot create bag '{path}': {error}") from error
        self.bag_path = path
        self.subscriptions_by_topic: dict[str, object] = {}
        self.skipped: set[str] = set()
        self.pending_before_clock: list[tuple[object, bytes]] = []
        # Wall-clock timers: with --clock-time the node clock stands still until /clock ticks.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.config.discovery_period, self.discover, clock=steady)
        self.create_timer(self.config.flush_period, self.writer.flush, clock=steady)
        self.get_logger().info(f"recording to {path} "
                               f"({', '.join(self.requested) if self.requested else 'all graph topics'})")
        self.discover()

    def wanted(self, topic: str) -> bool:
        if self.requested:
            return topic in self.requested
        return topic not in INFRASTRUCTURE_TOPICS

    def discover(self) -> None:
        """Subscribe to every wanted topic that has publishers now."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subscriptions_by_topic or topic in self.skipped or not self.wanted(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            if len(types) != 1:
                self.skip(topic, f"it carries several types {types}")
                continue
            self.subscribe(topic, types[0], publishers)

    def skip(self, topic: str, reason: str) -> None:
        self.skipped.add(topic)
        self.get_logger().warning(f"not recording {topic}: {reason}")

    def subscribe(self, topic: str, msgtype: str, publishers) -> None:
        try:
            cls = message_class(msgtype)
            if msgtype not in self.typestore.fielddefs:
                register_msg_dirs(self.typestore, [get_package_share_directory(msgtype.split("/")[0])])
            type_hash = self.typestore.hash_rihs01(msgtype)
        except Exception as error:  # import, lookup or parse failures all mean "cannot embed it"
            self.skip(topic, f"no definition for {msgtype} ({error})")
            return
        offered = {str(p.topic_type_hash) for p in publishers} - {type_hash, "", "INVALID"}
        if offered:
            self.skip(topic, f"publishers offer {msgtype} with hash {offered}, the bag's is {type_hash}")
            return
        profiles = [p.qos_profile for p in publishers]
        qos = subscription_qos(profiles)
        if topic in names.LATCHED_TOPICS and qos.durability != DurabilityPolicy.TRANSIENT_LOCAL:
            self.get_logger().warning(f"{topic} should be latched but a publisher is volatile")
        connection = self.writer.add_topic(topic, msgtype, [bag_qos(p) for p in profiles])
        self.subscriptions_by_topic[topic] = self.create_subscription(
            cls, topic, partial(self.on_message, connection), qos, raw=True)
        self.get_logger().info(f"recording {topic} [{msgtype}] {qos.reliability.name.lower()}, "
                               f"{qos.durability.name.lower()}")

    def on_message(self, connection, data: bytes, info: dict) -> None:
        if not self.config.clock_time:
            stamp = info.get("received_timestamp") or time.time_ns()
            self.writer.write(connection, stamp, data)
            return
        stamp = self.get_clock().now().nanoseconds
        if stamp == 0:
            if len(self.pending_before_clock) < MAX_MESSAGES_BEFORE_CLOCK:
                self.pending_before_clock.append((connection, data))
            return
        for early_connection, early_data in self.pending_before_clock:
            self.writer.write(early_connection, stamp, early_data)
        self.pending_before_clock.clear()
        self.writer.write(connection, stamp, data)

    def close(self) -> None:
        """Close the bag (summary, footer, metadata.yaml); called once on shutdown."""
        if self.pending_before_clock:
            print(f"recorder: dropped {len(self.pending_before_clock)} messages that arrived "
                  "before any /clock", file=sys.stderr)
        self.writer.close()
        total = sum(self.writer.counts.values())
        print(f"recorder: wrote {total} messages on {len(self.writer.connections)} topics to "
              f"{self.bag_path}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    config, explicit = config_from_cli(RecorderConfig, argv, prog="ros2 run interscene_sim record")
    return run_node(lambda: RecorderNode(config, explicit), argv)


if __name__ == "__main__":
    sys.exit(main())
