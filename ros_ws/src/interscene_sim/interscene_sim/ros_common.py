"""Small pieces every InterScene node shares: typed config ↔ ROS parameters, QoS profiles, the Jazzy main idiom.

Config precedence for a field: an explicit command-line option > a ROS parameter (`--ros-args -p`,
`--params-file`) > the dataclass default.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Callable, Sequence, TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.utilities import remove_ros_args

from interscene_core.config import explicit_fields, parse_config, validate_choices
from interscene_core.scene import SceneError

T = TypeVar("T")

LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATE_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# The character state keeps its latest sample for late joiners: a (re)started policy node answers the
# current state at once, which is what restarts a lockstep loop. Depth 1: never replays old steps.
CHARACTER_STATE_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                                 reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)


def config_from_cli(cls: type[T], argv: Sequence[str], prog: str) -> tuple[T, set[str]]:
    """Parse the non-ROS part of argv into `cls`; returns the config and the explicitly given field names."""
    user_args = remove_ros_args(list(argv))[1:]
    return parse_config(cls, user_args, prog=prog), explicit_fields(cls, user_args)


def apply_ros_parameters(node: Node, config: T, explicit: set[str]) -> T:
    """Declare every config field as a ROS parameter and merge overrides; raises ValueError on bad choices."""
    values = {}
    for field in dataclasses.fields(config):
        cli_value = getattr(config, field.name)
        descriptor = ParameterDescriptor(description=field.metadata.get("help", ""))
        declared = node.declare_parameter(field.name, cli_value, descriptor).value
        values[field.name] = cli_value if field.name in explicit else type(cli_value)(declared)
    merged = dataclasses.replace(config, **values)
    validate_choices(merged)
    return merged


def run_node(make_node: Callable[[], Node], argv: Sequence[str] | None = None) -> int:
    """Jazzy main idiom: init → spin (single-threaded) → clean shutdown on Ctrl-C / SIGTERM.

    `make_node` may raise ValueError for bad configuration: it is printed to stderr and the exit code is 2.
    A node's own `close()` (e.g. the recorder finishing its bag) runs before the node is destroyed, and
    its errors fail the process; rclpy's own teardown after a requested shutdown only warns.
    """
    rclpy.init(args=list(sys.argv if argv is None else argv))
    node = None
    executor = SingleThreadedExecutor()
    try:
        try:
            node = make_node()
            executor.add_node(node)
            executor.spin()
        except ValueError as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
        except Exception:
            if node is None or rclpy.ok():
                raise
            # Ctrl-C / SIGTERM shut the context down while a callback was still publishing (rcl then
            # raises "publisher's context is invalid"): that is the requested shutdown, not a failure.
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # also a KeyboardInterrupt that lands while the handler above runs
    finally:
        _tear_down(executor, node)
    return 0


def _tear_down(executor: SingleThreadedExecutor, node: Node | None) -> None:
    """Shut the executor down, close the node (errors raised), destroy it and the context."""
    _after_shutdown(executor.shutdown)
    try:
        close = getattr(node, "close", None) if node is not None else None
        if close is not None:
            close()
    finally:
        if node is not None:
            _after_shutdown(node.destroy_node)
        rclpy.try_shutdown()


def _after_shutdown(teardown_step: Callable[[], object]) -> None:
    """Run a step of rclpy's teardown; once a shutdown was requested (the context no longer valid) its
    error, or a late Ctrl-C, is a warning on stderr instead of a failed exit."""
    try:
        teardown_step()
    except (Exception, KeyboardInterrupt) as error:
        if rclpy.ok():
            raise
        print(f"warning: while shutting down: {error!r}", file=sys.stderr)


def run_scene_node(node_class: type, config_class: type, prog: str, argv: Sequence[str] | None = None) -> int:
    """`main()` of a node built as `node_class(config, explicit)` whose config names a `scene`:
    a scene that cannot be loaded exits with code 2 and the reason on stderr."""
    argv = list(sys.argv if argv is None else argv)
    config, explicit = config_from_cli(config_class, argv, prog=prog)

    def make() -> Node:
        try:
            return node_class(config, explicit)
        except (SceneError, FileNotFoundError, KeyError) as error:
            raise ValueError(f"cannot load scene '{config.scene}': {error}") from error

    return run_node(make, argv)
