"""Episode bags without ROS: typestore, a crash-safe MCAP writer, readers and crash recovery.

A bag is a rosbag2 directory: ``metadata.yaml`` (rosbag2 metadata version 9) plus one MCAP file
(profile ``ros2``, CDR messages, uncompressed chunks) that embeds every message definition, so
rosbags' AnyReader, mcap-ros2-support and Foxglove decode it without our packages.

Crash safety. rosbags' MCAP writer keeps the open chunk (and the schema/channel records of new
connections) in memory until it passes 1 MiB, writes the summary and footer only at ``close()``
and writes ``metadata.yaml`` only then. :class:`BagWriter` adds :meth:`BagWriter.flush`: it closes
the pending chunk, hands the file buffer to the OS and rewrites ``metadata.yaml`` atomically, so a
process killed by SIGKILL leaves every flushed chunk on disk. Such an MCAP file has no footer;
:func:`reindex` rebuilds a complete MCAP from its complete records and rewrites ``metadata.yaml``.
The readers here call it (through :func:`ensure_readable`) when a bag is incomplete. The writer
holds an exclusive ``flock`` on its MCAP file, so a live recording is never "recovered".

Times: bag timestamps are int nanoseconds; :class:`CharacterTrack` times are float seconds.
Quaternions are w, x, y, z as in CharacterState.msg.
"""

from __future__ import annotations

import argparse
import fcntl
import io
import logging
import os
import struct
import sys
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Header, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapFileWriter
import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

from .graph_names import CHARACTER_STATE, SCENE
from .state import STATE_ARRAY_SHAPES

__all__ = [
    "BagIncompleteError", "BagWriter", "CharacterTrack", "bag_is_complete", "build_typestore",
    "character_track_from_messages", "ensure_readable", "open_bag_reader", "open_bag_writer",
    "read_character_states", "read_scene_description", "register_msg_dirs", "reindex",
    "topic_message_counts",
]

log = logging.getLogger(__name__)

BAG_VERSION = 9
MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_FOOTER = 0x02
_FOOTER_RECORD = 29  # opcode, length, summary start, summary offset start, summary CRC
_RECORD_PREFIX = 9  # opcode (1 byte) + record length (uint64)


class BagIncompleteError(RuntimeError):
    """A bag lacks its index and cannot be repaired (now: a recorder still writes it; or ever)."""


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
        _write_metadata_yaml(self.path, self.storage.path.name, topics,
                             self.min_timestamp, self.max_timestamp)


def open_bag_writer(path: str | os.PathLike, typestore: Typestore) -> BagWriter:
    """Create the bag directory ``path`` (must not exist) and return the opened :class:`BagWriter`."""
    writer = BagWriter(path, typestore)
    writer.open()
    return writer


def _bag_info(file_name: str, topics, start_ns: int, end_ns: int) -> dict:
    """``rosbag2_bagfile_information`` (version 9); topics: (name, type, qos list, hash, count)."""
    count = sum(t[4] for t in topics)
    start, duration = (start_ns, max(0, end_ns - start_ns)) if count else (0, 0)
    return {
        "version": BAG_VERSION, "storage_identifier": "mcap", "relative_file_paths": [file_name],
        "duration": {"nanoseconds": duration}, "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": dump_qos_v9(list(qos)),
                                "type_description_hash": type_hash},
             "message_count": n}
            for name, msgtype, qos, type_hash, n in topics],
        "compression_format": "", "compression_mode": "",
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": None, "ros_distro": "rosbags",
    }


def _yaml_text(data: dict) -> str:
    yaml, stream = YAML(typ="safe"), io.StringIO()
    yaml.default_flow_style = False
    yaml.dump(data, stream)
    return stream.getvalue()


def _write_metadata_yaml(bag: Path, file_name: str, topics, start_ns: int, end_ns: int) -> dict:
    info = _bag_info(file_name, topics, start_ns, end_ns)
    tmp = bag / "metadata.yaml.tmp"
    tmp.write_text(_yaml_text({"rosbag2_bagfile_information": info}), encoding="utf-8")
    tmp.replace(bag / "metadata.yaml")
    return info


def _mcap_file(bag: Path) -> Path:
    files = sorted(bag.glob("*.mcap"))
    if len(files) != 1:
        raise BagIncompleteError(f"{bag}: expected one .mcap file, found {len(files)}")
    return files[0]


def _mcap_has_footer(file) -> bool:
    """Whether an open MCAP file ends with a Footer record and the closing magic."""
    size = os.fstat(file.fileno()).st_size
    if size < len(MCAP_MAGIC) + _FOOTER_RECORD + len(MCAP_MAGIC):
        return False
    file.seek(size - _FOOTER_RECORD - len(MCAP_MAGIC))
    tail = file.read()
    return tail[0] == _OP_FOOTER and tail[-len(MCAP_MAGIC):] == MCAP_MAGIC


def bag_is_complete(bag_path: str | os.PathLike) -> bool:
    """Whether the bag has ``metadata.yaml`` and its MCAP file ends with a footer."""
    bag = Path(bag_path)
    with _mcap_file(bag).open("rb") as file:
        return (bag / "metadata.yaml").is_file() and _mcap_has_footer(file)


def _complete_prefix_length(file) -> int:
    """Bytes of the leading magic + whole records: stops before a record cut off by a crash."""
    size = os.fstat(file.fileno()).st_size
    position = len(MCAP_MAGIC)
    while position + _RECORD_PREFIX <= size:
        file.seek(position)
        prefix = file.read(_RECORD_PREFIX)
        end = position + _RECORD_PREFIX + int.from_bytes(prefix[1:], "little")
        if end > size:
            break
        position = end
    return position


class _BoundedReader(io.RawIOBase):
    """The first ``limit`` bytes of an open binary file, from its start."""

    def __init__(self, file, limit: int) -> None:
        file.seek(0)
        self._file, self._left = file, limit

    def readable(self) -> bool:
        return True

    def readinto(self, buffer) -> int:
        data = self._file.read(min(len(buffer), self._left))
        buffer[:len(data)] = data
        self._left -= len(data)
        return len(data)


def _schema_hash(schema: Schema) -> str:
    """RIHS01 of a ``ros2msg`` schema, computed from the embedded definition text."""
    if schema.encoding != "ros2msg":
        return ""
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(schema.data.decode(), schema.name))
    return store.hash_rihs01(schema.name)


def reindex(bag_path: str | os.PathLike) -> dict:
    """Repair a bag whose recorder died: a complete MCAP (summary, footer) and a new metadata.yaml.

    Keeps every message of the complete chunks; the record a crash cut off is dropped. A bag whose
    MCAP is complete only gets its metadata.yaml rebuilt. The repaired MCAP is written beside the
    original and renamed over it, so an interruption loses nothing. Returns the new
    ``rosbag2_bagfile_information``. Raises BagIncompleteError while a writer holds the bag's lock.
    """
    bag = Path(bag_path)
    mcap = _mcap_file(bag)
    with mcap.open("rb") as source:
        try:
            fcntl.flock(source.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise BagIncompleteError(f"{bag} is being written by another process") from None
        try:
            topics, start, end = _repair_mcap(bag, mcap, source)
        except (McapError, struct.error, ValueError) as error:
            raise BagIncompleteError(f"{mcap} cannot be read: {error}") from error
    return _write_metadata_yaml(bag, mcap.name, topics, start, end)


def _repair_mcap(bag: Path, mcap: Path, source) -> tuple[list, int, int]:
    """Scan the open MCAP file ``source``; rewrite it complete if it has no footer."""
    size = os.fstat(source.fileno()).st_size
    if _mcap_has_footer(source):
        return _scan_records(StreamReader(_BoundedReader(source, size)), None)
    kept = _complete_prefix_length(source)
    tmp = mcap.with_name(mcap.name + ".reindex")
    with tmp.open("wb") as target:
        writer = McapFileWriter(target, compression=CompressionType.NONE)
        topics, start, end = _scan_records(StreamReader(_BoundedReader(source, kept)), writer)
        info = _bag_info(mcap.name, topics, start, end)
        writer.add_metadata("rosbag2", {"serialized_metadata": _yaml_text(info).strip()})
        writer.finish()
    tmp.replace(mcap)
    log.warning("%s: recovered %d messages of an unfinished recording (%d of %d bytes kept)",
                bag, sum(t[4] for t in topics), kept, size)
    return topics, start, end


def _scan_records(reader: StreamReader, writer: McapFileWriter | None) -> tuple[list, int, int]:
    """Read schemas, channels and messages (copied to ``writer`` unless None).

    Returns topic summaries (name, type, qos list, RIHS01, count) and the first/last log time (ns).
    """
    schemas: dict[int, tuple[Schema, int]] = {}  # file id -> (record, id in writer)
    channels: dict[int, tuple[Channel, int]] = {}
    counts: Counter = Counter()
    start, end = 2**63 - 1, 0
    try:
        for record in reader.records:
            if isinstance(record, Header):
                if record.profile != "ros2":
                    raise BagIncompleteError(f"MCAP profile is {record.profile!r}, not 'ros2'")
                if writer is not None:
                    writer.start(profile="ros2", library=f"{record.library} + interscene_core.bagio reindex")
            elif isinstance(record, Schema) and record.id not in schemas:
                new_id = writer.register_schema(record.name, record.encoding, record.data) if writer else 0
                schemas[record.id] = (record, new_id)
            elif isinstance(record, Channel) and record.id not in channels and record.schema_id in schemas:
                new_id = writer.register_channel(record.topic, record.message_encoding,
                                                 schemas[record.schema_id][1], record.metadata) if writer else 0
                channels[record.id] = (record, new_id)
            elif isinstance(record, Message) and record.channel_id in channels:
                counts[record.channel_id] += 1
                start, end = min(start, record.log_time), max(end, record.log_time)
                if writer is not None:
                    writer.add_message(channels[record.channel_id][1], record.log_time, record.data,
                                       record.publish_time, record.sequence)
    except EndOfFile:
        pass  # a complete prefix without footer: the recording was cut off
    topics = []
    for channel_id, (channel, _) in channels.items():
        schema = schemas[channel.schema_id][0]
        qos = parse_qos(channel.metadata.get("offered_qos_profiles", ""))
        topics.append((channel.topic, schema.name, qos, _schema_hash(schema), counts[channel_id]))
    return topics, start, end


def ensure_readable(bag_path: str | os.PathLike) -> bool:
    """Reindex the bag if its recording was cut off; True if it had to be repaired."""
    if bag_is_complete(bag_path):
        return False
    reindex(bag_path)
    return True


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
