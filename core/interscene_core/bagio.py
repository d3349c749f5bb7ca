"""Episode bags without ROS: typestore, a crash-safe MCAP writer and readers.

A bag is a rosbag2 directory: ``metadata.yaml`` (rosbag2 metadata version 9) plus one MCAP file
(profile ``ros2``, CDR messages, uncompressed chunks) that embeds every message definition, so
rosbags' AnyReader, mcap-ros2-support and Foxglove decode it without our packages.

Crash safety. rosbags' MCAP writer keeps the open chunk (and the schema/channel records of new
connections) in memory until it passes 1 MiB, writes the summary and footer only at ``close()``
and writes ``metadata.yaml`` only then. :class:`BagWriter` adds :meth:`BagWriter.flush`: it closes
the pending chunk, hands the file buffer to the OS and rewrites ``metadata.yaml`` atomically, so a
process killed by SIGKILL leaves every flushed chunk on disk. Such an MCAP file has no footer;
:mod:`interscene_core.mcap_recovery` (re-exported here: :func:`reindex`, :func:`bag_is_complete`,
:func:`ensure_readable`, :class:`BagIncompleteError`) rebuilds a complete MCAP from its complete
records and rewrites ``metadata.yaml``. The readers here repair an incomplete bag first. The
writer holds an exclusive ``flock`` on its MCAP file, so a live recording is never "recovered".

Times: bag timestamps are int nanoseconds; :class:`CharacterTrack` times are float seconds.
Quaternions are w, x, y, z as in CharacterState.msg.

    python -m interscene_core.bagio reindex|counts <bag>
"""

from __future__ import annotations

import argparse
import fcntl
import logging
import os
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from .graph_names import CHARACTER_STATE, SCENE
# Recovery lives in mcap_recovery; its names stay importable from here (MCAP_MAGIC: re-export only).
from .mcap_recovery import (BAG_VERSION, MCAP_MAGIC, BagIncompleteError, bag_is_complete,  # noqa: F401
                            ensure_readable, reindex, write_metadata_yaml)
from .state import STATE_ARRAY_SHAPES

__all__ = [
    "BagIncompleteError", "BagWriter", "CharacterTrack", "bag_is_complete", "build_typestore",
    "character_track_from_messages", "ensure_readable", "open_bag_reader", "open_bag_writer",
    "read_character_states", "read_scene_description", "register_msg_dirs", "reindex",
    "topic_message_counts",
]

log = logging.getLogger(__name__)


def build_typestore(extra_msg_dirs: Iterable[str | os.PathLike] = ()) -> Typestore:
    """ROS 2 Jazzy types plus the ``.msg`` files of ``extra_msg_dirs`` (see :func:`register_msg_dirs`)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    register_msg_dirs(store, extra_msg_dirs)
    return store


def register_msg_dirs(store: Typestore, msg_dirs: Iterable[str | os.PathLike]) -> None:
    """Register the ``.msg`` files of interface packages into ``store``.

    Each entry is a package's directory (source or ``share/<pkg>``) holding ``msg/``, or that
    ``msg/`` directory itself; ``<pkg>/msg/Name.msg`` becomes type ``<pkg>/msg/Name``. Nested types
    may refer to each other in any order. RIHS01 hashes equal those rosidl generates.
    """
    types: dict = {}
    for entry in map(Path, msg_dirs):
        msg_dir = entry if entry.name == "msg" else entry / "msg"
        files = sorted(msg_dir.glob("*.msg"))
        if not files:
            raise FileNotFoundError(f"no .msg files in {msg_dir}")
        package = msg_dir.parent.name
        for file in files:
            types.update(get_types_from_msg(file.read_text(encoding="utf-8"), f"{package}/msg/{file.stem}"))
    store.register(types)


class _FlushableMcapStorage(McapWriter):
    """rosbags' MCAP storage plus ``flush()`` and an exclusive lock on the file while it is open.

    Relies on McapWriter's internals as of rosbags 0.11.9 (``chunk.msgs``, ``close_chunk()``,
    ``bio``); the SIGKILL tests in tests/ros/test_recorder.py fail if they change.
    """

    def __init__(self, path: Path, compression) -> None:
        super().__init__(path, compression)
        fcntl.flock(self.bio.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)

    def flush(self) -> None:
        """Write the pending chunk (if it holds messages) and its message indexes; pass to the OS."""
        if self.chunk.msgs:
            self.close_chunk()
        self.bio.flush()


class BagWriter(Writer):
    """rosbags' rosbag2 Writer (MCAP, metadata version 9) with :meth:`flush` for crash safety.

    Use as a context manager (also once opened) or call ``open()``/``close()``. ``typestore``
    supplies the message definitions embedded for :meth:`add_topic`.
    """

    STORAGE_PLUGINS = {StoragePlugin.MCAP: _FlushableMcapStorage}

    def __init__(self, path: str | os.PathLike, typestore: Typestore) -> None:
        super().__init__(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self.typestore = typestore
        self._flushed_state: tuple[int, int] | None = None  # (connections, messages) at the last flush

    def __enter__(self) -> BagWriter:
        if self.storage is None:
            self.open()
        return self

    def add_topic(self, topic: str, msgtype: str, offered_qos_profiles: Iterable[Qos] = ()):
        """Register a topic (connection) whose definition comes from the typestore."""
        return self.add_connection(topic, msgtype, typestore=self.typestore,
                                   offered_qos_profiles=list(offered_qos_profiles))

    def flush(self) -> None:
        """Make everything written so far survive a kill: chunk to disk, metadata.yaml current."""
        state = (len(self.connections), sum(self.counts.values()))
        if self.storage is None or state == self._flushed_state:
            return
        self._flushed_state = state
        self.storage.flush()
        topics = [(c.topic, c.msgtype, c.ext.offered_qos_profiles, c.digest, self.counts[c.id])
                  for c in self.connections]
        write_metadata_yaml(self.path, self.storage.path.name, topics,
                            self.min_timestamp, self.max_timestamp)


def open_bag_writer(path: str | os.PathLike, typestore: Typestore) -> BagWriter:
    """Create the bag directory ``path`` (must not exist) and return the opened :class:`BagWriter`."""
    writer = BagWriter(path, typestore)
    writer.open()
    return writer


def open_bag_reader(bag_path: str | os.PathLike) -> AnyReader:
    """An AnyReader (use it as a context manager) on the bag, repaired first if needed.

    Messages are decoded with the definitions embedded in the bag, not with a local typestore.
    """
    path = Path(bag_path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path} is not a bag directory")
    ensure_readable(path)
    return AnyReader([path])


def topic_message_counts(bag_path: str | os.PathLike) -> dict[str, int]:
    """Messages per topic."""
    with open_bag_reader(bag_path) as reader:
        return {name: info.msgcount for name, info in reader.topics.items()}


def _decoded(reader: AnyReader, topic: str):
    """(bag time ns, message) of ``topic``, in bag order."""
    connections = [c for c in reader.connections if c.topic == topic]
    if not connections:
        return  # AnyReader.messages reads every topic when given no connections
    for connection, timestamp, data in reader.messages(connections=connections):
        yield timestamp, reader.deserialize(data, connection.msgtype)


def read_scene_description(bag_path: str | os.PathLike, topic: str = SCENE):
    """The first interscene_msgs/SceneDescription of the bag (a rosbags message object) or None."""
    with open_bag_reader(bag_path) as reader:
        return next((msg for _, msg in _decoded(reader, topic)), None)


_TRACK_FIELDS = tuple(STATE_ARRAY_SHAPES)  # root_pos ... body_ang_vel: CharacterState.msg names


@dataclass(frozen=True, eq=False)
class CharacterTrack:
    """CharacterState messages of a bag as arrays: N messages in bag order, world frame, SI units.

    ``time`` is the header stamp (simulation time since the last reset, s), ``bag_time_ns`` the bag
    timestamp. Array fields are CharacterState.msg's, reshaped as in
    interscene_core.state.STATE_ARRAY_SHAPES; quaternions are w, x, y, z; DoF and bodies in the
    orders of humanoid.DOF_NAMES / BODY_NAMES.
    """

    time: np.ndarray  # (N,) s
    bag_time_ns: np.ndarray  # (N,) int64
    step: np.ndarray  # (N,) int64, control steps since the last reset
    root_pos: np.ndarray  # (N, 3) m
    root_quat: np.ndarray  # (N, 4) w, x, y, z
    root_lin_vel: np.ndarray  # (N, 3) m/s
    root_ang_vel: np.ndarray  # (N, 3) rad/s, world frame
    dof_pos: np.ndarray  # (N, 28) rad
    dof_vel: np.ndarray  # (N, 28) rad/s
    body_pos: np.ndarray  # (N, 15, 3) m
    body_quat: np.ndarray  # (N, 15, 4) w, x, y, z
    body_lin_vel: np.ndarray  # (N, 15, 3) m/s
    body_ang_vel: np.ndarray  # (N, 15, 3) rad/s
    humanoid_fingerprints: tuple[str, ...]  # the distinct fingerprints seen, in order

    def __len__(self) -> int:
        return len(self.time)

    @property
    def qpos(self) -> np.ndarray:
        """(N, 35) MuJoCo character qpos: root position, root quaternion (w, x, y, z), 28 DoF."""
        return np.concatenate((self.root_pos, self.root_quat, self.dof_pos), axis=1)

    def playback_time(self) -> np.ndarray:
        """(N,) s, non-decreasing: ``time`` with each reset (time going back) appended after the
        previous segment, one median control period later."""
        if len(self.time) < 2:
            return self.time.astype(float)
        steps = np.diff(self.time)
        period = float(np.median(steps[steps > 0])) if np.any(steps > 0) else 0.0
        return np.concatenate(([0.0], np.cumsum(np.where(steps >= 0, steps, period)))) + self.time[0]


def character_track_from_messages(stamped_messages) -> CharacterTrack:
    """Build a :class:`CharacterTrack` from (bag time ns, decoded CharacterState) pairs."""
    times, bag_times, steps, fingerprints = [], [], [], []
    values: dict[str, list] = {name: [] for name in _TRACK_FIELDS}
    for bag_time, msg in stamped_messages:
        bag_times.append(bag_time)
        times.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
        steps.append(msg.step)
        if msg.humanoid_fingerprint not in fingerprints:
            fingerprints.append(msg.humanoid_fingerprint)
        for name in _TRACK_FIELDS:
            values[name].append(getattr(msg, name))
    arrays = {name: np.asarray(values[name], dtype=float).reshape(len(times), *STATE_ARRAY_SHAPES[name])
              for name in _TRACK_FIELDS}
    return CharacterTrack(time=np.asarray(times, dtype=float), bag_time_ns=np.asarray(bag_times, dtype=np.int64),
                          step=np.asarray(steps, dtype=np.int64), humanoid_fingerprints=tuple(fingerprints),
                          **arrays)


def read_character_states(bag_path: str | os.PathLike,
                          topic: str = CHARACTER_STATE) -> CharacterTrack:
    """All CharacterState messages of the bag as arrays, in bag (receive) order."""
    with open_bag_reader(bag_path) as reader:
        return character_track_from_messages(_decoded(reader, topic))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m interscene_core.bagio",
                                     description="Repair or summarise episode bags.")
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("reindex", help="repair a bag whose recorder was killed").add_argument("bag")
    commands.add_parser("counts", help="print messages per topic").add_argument("bag")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        if args.command == "reindex":
            info = reindex(args.bag)
            print(f"{args.bag}: {info['message_count']} messages, "
                  f"{len(info['topics_with_message_count'])} topics")
        else:
            for name, count in sorted(topic_message_counts(args.bag).items()):
                print(f"{count:8d}  {name}")
    except (OSError, BagIncompleteError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
