"""Crash recovery of episode bags: MCAP footer detection, reindex and repair, metadata.yaml.

A bag is a rosbag2 directory: ``metadata.yaml`` (rosbag2 metadata version 9) plus one MCAP file
(profile ``ros2``). A recorder killed by SIGKILL after :meth:`bagio.BagWriter.flush` leaves an
MCAP file of complete records (chunks, schemas, channels), perhaps one cut-off record, and no
summary or footer. :func:`bag_is_complete` tells such a bag from a closed one (footer record and
closing magic at the end of the file); :func:`reindex` copies the complete records into a new,
complete MCAP (summary, footer), renames it over the original and rewrites ``metadata.yaml``;
:func:`ensure_readable` does that only when needed (the readers in :mod:`interscene_core.bagio`
call it). A live recording holds an exclusive ``flock`` on its MCAP file and is never "recovered".

``metadata.yaml`` is written here for both the recovery and the writer's flush
(:func:`write_metadata_yaml`: temporary file, then an atomic rename).

Times: bag timestamps are int nanoseconds. Entry point: ``python -m interscene_core.bagio reindex``.
"""

from __future__ import annotations

import fcntl
import io
import logging
import os
import struct
from collections import Counter
from pathlib import Path

from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Header, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapFileWriter
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ruamel.yaml import YAML

__all__ = ["BAG_VERSION", "MCAP_MAGIC", "BagIncompleteError", "bag_info", "bag_is_complete", "ensure_readable",
           "reindex", "write_metadata_yaml"]

log = logging.getLogger(__name__)

BAG_VERSION = 9
MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_FOOTER = 0x02
_FOOTER_RECORD = 29  # opcode, length, summary start, summary offset start, summary CRC
_RECORD_PREFIX = 9  # opcode (1 byte) + record length (uint64)


class BagIncompleteError(RuntimeError):
    """A bag lacks its index and cannot be repaired (now: a recorder still writes it; or ever)."""


def bag_info(file_name: str, topics, start_ns: int, end_ns: int) -> dict:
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


def write_metadata_yaml(bag: Path, file_name: str, topics, start_ns: int, end_ns: int) -> dict:
    """Write ``<bag>/metadata.yaml`` atomically (temporary file, rename); returns the information.

    ``topics``: (name, type, qos list, RIHS01 hash, message count); times: bag ns.
    """
    info = bag_info(file_name, topics, start_ns, end_ns)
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
    return write_metadata_yaml(bag, mcap.name, topics, start, end)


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
        info = bag_info(mcap.name, topics, start, end)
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
