"""Episode recorder and bag I/O: clean stop, SIGKILL recovery, embedded definitions, bad input.

Multi-process tests run `ros2 run interscene_sim record` beside tests/ros/helpers/state_publisher.py
(message i: step i, stamp i/30 s, root x 0.01 i, dof 0.001 i). The writer / reindex / render CLI
tests at the end need no ROS graph: they write bags in-process and cut MCAP files at chosen offsets.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy", reason="needs the ROS 2 environment (source env.sh)")
from ament_index_python.packages import get_package_share_directory  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

from interscene_core import graph_names as names  # noqa: E402
from interscene_core.bagio import (BagIncompleteError, bag_is_complete, build_typestore,  # noqa: E402
                                   open_bag_writer, read_character_states, read_scene_description,
                                   reindex, topic_message_counts)
from interscene_core.scene import compile_scene, load_scene, scene_path  # noqa: E402
from interscene_sim import render_cli  # noqa: E402

HELPER = Path(__file__).parent / "helpers" / "state_publisher.py"
REPO = Path(__file__).resolve().parents[2]
RATE_HZ = 30.0


def record_command(bag: Path, *options: str) -> list[str]:
    return ["ros2", "run", "interscene_sim", "record", "--output", str(bag), *options]


def publisher_command(count: int, *options: str) -> list[str]:
    return [sys.executable, str(HELPER), "--count", str(count), "--rate", str(RATE_HZ), *options]


def bag_metadata(bag: Path) -> dict:
    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def flushed_count(bag: Path, topic: str) -> int:
    """Messages of ``topic`` that metadata.yaml says are on disk (0 before the first flush)."""
    try:
        topics = bag_metadata(bag)["topics_with_message_count"]
    except FileNotFoundError:
        return 0
    return sum(t["message_count"] for t in topics if t["topic_metadata"]["name"] == topic)


def decode_with_mcap_ros2(bag: Path) -> dict[str, list]:
    """Decode every message with mcap-ros2-support from the schemas embedded in the MCAP file."""
    decoded: dict[str, list] = {}
    (mcap_file,) = bag.glob("*.mcap")
    with mcap_file.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, _, message in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg"
            decoded.setdefault(channel.topic, []).append(message)
    return decoded


def check_states(track, count: int) -> None:
    steps = np.arange(count)
    np.testing.assert_array_equal(track.step, steps)
    np.testing.assert_allclose(track.time, steps / RATE_HZ, atol=1e-9)
    np.testing.assert_allclose(track.root_pos[:, 0], 0.01 * steps)
    np.testing.assert_allclose(track.root_quat, np.tile([1.0, 0.0, 0.0, 0.0], (count, 1)))
    np.testing.assert_allclose(track.dof_pos, np.repeat(0.001 * steps[:, None], 28, axis=1))
    assert track.qpos.shape == (count, 35)
    assert track.humanoid_fingerprints == ("test-fingerprint",)


def test_sigint_gives_a_complete_bag_that_decodes_from_its_embedded_definitions(tmp_path, spawn):
    bag = tmp_path / "episode"
    count = 45
    recorder = spawn("recorder", record_command(bag, "--flush-period", "0.5"))
    publisher = spawn("publisher", publisher_command(count))
    assert publisher.wait_for_output(f"done {count}", timeout_s=40), publisher.output() + recorder.output()
    deadline = time.monotonic() + 5
    while flushed_count(bag, names.CHARACTER_STATE) < count and time.monotonic() < deadline:
        time.sleep(0.1)
    assert recorder.stop() == 0, recorder.output()
    assert f"wrote {2 * count + 1} messages on 3 topics" in recorder.output()

    assert bag_is_complete(bag)
    metadata = bag_metadata(bag)
    assert metadata["version"] == 9 and metadata["storage_identifier"] == "mcap"
    assert topic_message_counts(bag) == {names.CHARACTER_STATE: count, names.TF: count, names.SCENE: 1}
    check_states(read_character_states(bag), count)

    scene = read_scene_description(bag)
    expected = compile_scene(load_scene(scene_path("living_room")))
    assert scene.name == "living_room" and scene.source_file == "living_room"
    assert [o.name for o in scene.objects] == list(expected.objects)
    chair = next(o for o in scene.objects if o.name == "chair_1")
    np.testing.assert_allclose([chair.pose.x, chair.pose.y], expected.objects["chair_1"].position[:2])

    decoded = decode_with_mcap_ros2(bag)
    assert [m.step for m in decoded[names.CHARACTER_STATE]] == list(range(count))
    assert decoded[names.SCENE][0].objects[0].name == scene.objects[0].name
    assert len(decoded[names.SCENE][0].objects[0].bbox_corners) == 8
    assert decoded[names.TF][-1].transforms[0].child_frame_id == "pelvis"

    share = {"interscene_msgs": Path(get_package_share_directory("interscene_msgs")),
             "tf2_msgs": Path(get_package_share_directory("tf2_msgs"))}
    for topic in metadata["topics_with_message_count"]:
        package, _, name = topic["topic_metadata"]["type"].split("/")
        rosidl = json.loads((share[package] / "msg" / f"{name}.json").read_text())
        assert topic["topic_metadata"]["type_description_hash"] == rosidl["type_hashes"][0]["hash_string"]


def test_sigkill_keeps_everything_up_to_the_last_flush(tmp_path, spawn):
    bag = tmp_path / "killed"
    publisher = spawn("publisher", publisher_command(0))  # first: the recorder joins the latched scene late
    assert publisher.wait_for_output("ready", timeout_s=30), publisher.output()
    recorder = spawn("recorder", record_command(bag, "--flush-period", "0.3"))
    deadline = time.monotonic() + 40
    while flushed_count(bag, names.CHARACTER_STATE) < 30 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert flushed_count(bag, names.CHARACTER_STATE) >= 30, recorder.output()
    with pytest.raises(BagIncompleteError, match="being written"):
        reindex(bag)
    flushed = {topic["topic_metadata"]["name"]: topic["message_count"]
               for topic in bag_metadata(bag)["topics_with_message_count"]}
    recorder.signal_group(signal.SIGKILL)
    assert recorder.popen.wait(timeout=10) == -signal.SIGKILL
    publisher.stop()

    assert not bag_is_complete(bag)
    track = read_character_states(bag)  # repairs the bag first
    assert bag_is_complete(bag)
    assert len(track) >= flushed[names.CHARACTER_STATE]
    check_states(track, len(track))
    counts = topic_message_counts(bag)
    assert all(counts[topic] >= n for topic, n in flushed.items()), (counts, flushed)
    assert counts[names.SCENE] == 1
    with AnyReader([bag]) as reader:
        assert reader.message_count == sum(counts.values())
    assert len(decode_with_mcap_ros2(bag)[names.CHARACTER_STATE]) == len(track)


def test_clock_time_stamps_messages_with_simulation_time(tmp_path, spawn):
    bag = tmp_path / "sim_time"
    count = 30
    recorder = spawn("recorder", record_command(bag, "--clock-time", "--topics",
                                                f"{names.CHARACTER_STATE},{names.SCENE},{names.TF}"))
    # Publishers appear only after the recorder's first look at the graph, and /clock only after it
    # subscribes: its discovery must run on wall time, not on the stopped simulation clock.
    assert recorder.wait_for_output("recording to", timeout_s=30), recorder.output()
    publisher = spawn("publisher", publisher_command(count, "--clock"))
    assert publisher.wait_for_output(f"done {count}", timeout_s=40), publisher.output() + recorder.output()
    deadline = time.monotonic() + 5
    while flushed_count(bag, names.CHARACTER_STATE) < count and time.monotonic() < deadline:
        time.sleep(0.1)
    assert recorder.stop() == 0, recorder.output()
    assert topic_message_counts(bag) == {names.CHARACTER_STATE: count, names.SCENE: 1, names.TF: count}
    track = read_character_states(bag)
    # Each message gets the /clock time current when the recorder takes it: the clock message
    # published just before it, give or take the order the executor serves the two subscriptions
    # (time 0 counts as "no clock yet"); a busy machine can queue a few states behind newer clocks.
    lag_s = track.bag_time_ns * 1e-9 - track.step / RATE_HZ
    assert abs(np.median(lag_s)) <= 1.0 / RATE_HZ + 1e-6, lag_s.round(4).tolist()
    assert np.abs(lag_s).max() < 0.5, lag_s.round(4).tolist()  # receive time would be ~1.8e9 s off
    assert np.all(np.diff(track.bag_time_ns) >= 0)


def test_existing_output_is_refused(tmp_path, spawn):
    bag = tmp_path / "exists"
    bag.mkdir()
    recorder = spawn("recorder", record_command(bag))
    assert recorder.popen.wait(timeout=30) == 2
    assert "cannot create bag" in recorder.output() and "exists" in recorder.output()


@pytest.fixture(scope="module")
def typestore():
    return build_typestore([REPO / "ros_ws/src/interscene_msgs", REPO / "third_party/tf2_msgs"])


STATE_TYPE = "interscene_msgs/msg/CharacterState"
SCENE_TYPE = "interscene_msgs/msg/SceneDescription"


def header(typestore, seconds: float):
    nanoseconds = round(seconds * 1e9)
    stamp = typestore.types["builtin_interfaces/msg/Time"](sec=nanoseconds // 10**9, nanosec=nanoseconds % 10**9)
    return typestore.types["std_msgs/msg/Header"](stamp=stamp, frame_id="world")


def state_cdr(typestore, i: int) -> bytes:
    """CharacterState i (standing at the living room's start, root x + 0.01 i) as CDR bytes."""
    zeros = np.zeros
    msg = typestore.types[STATE_TYPE](
        header=header(typestore, i / RATE_HZ), step=i, resets=0, humanoid_fingerprint="f",
        root_pos=np.array([0.01 * i, -1.0, 0.9]), root_quat=np.array([1.0, 0.0, 0.0, 0.0]),
        root_lin_vel=zeros(3), root_ang_vel=zeros(3), dof_pos=zeros(28), dof_vel=zeros(28), body_pos=zeros(45),
        body_quat=np.tile([1.0, 0.0, 0.0, 0.0], 15), body_lin_vel=zeros(45), body_ang_vel=zeros(45))
    return typestore.serialize_cdr(msg, STATE_TYPE)


def scene_cdr(typestore, name: str, source_file: str) -> bytes:
    """A SceneDescription without objects."""
    msg = typestore.types[SCENE_TYPE](
        header=header(typestore, 0.0), name=name, source_file=source_file, room_size_x=1.0, room_size_y=1.0,
        objects=[], character_start=typestore.types["geometry_msgs/msg/Pose2D"](x=0.0, y=0.0, theta=0.0),
        start_on_object="", start_on_posture="", plan_names=[])
    return typestore.serialize_cdr(msg, SCENE_TYPE)


def write_states(typestore, bag: Path, flush_after: list[int], total: int) -> int:
    """Write ``total`` CharacterState messages, flushing after the counts in ``flush_after``;
    returns the file size at the last flush. Leaves the writer unclosed, as a killed recorder."""
    writer = open_bag_writer(bag, typestore)
    connection = writer.add_topic(names.CHARACTER_STATE, STATE_TYPE)
    size_at_flush = 0
    for i in range(total):
        writer.write(connection, 1_000 + i, state_cdr(typestore, i))
        if i + 1 in flush_after:
            writer.flush()
            size_at_flush = os.path.getsize(bag / f"{bag.name}.mcap")
    writer.storage.bio.close()  # as a kill would: no summary, no footer; releases the lock
    return size_at_flush


# The second flush appends a chunk of 10 messages (~22 kB) and its 175-byte message index record.
@pytest.mark.parametrize(("cut_bytes", "expected"), [(0, 20), (1, 20), (100, 20), (2000, 10), (10_000, 10)])
def test_reindex_recovers_the_complete_chunks_of_a_cut_file(tmp_path, typestore, cut_bytes, expected):
    bag = tmp_path / "cut"
    flushed_size = write_states(typestore, bag, flush_after=[10, 20], total=25)
    os.truncate(bag / "cut.mcap", flushed_size - cut_bytes)
    assert bag_metadata(bag)["message_count"] == 20
    info = reindex(bag)
    assert info["message_count"] == expected
    assert topic_message_counts(bag) == {names.CHARACTER_STATE: expected}
    np.testing.assert_array_equal(read_character_states(bag).step, np.arange(expected))


def test_reindex_of_a_complete_bag_only_rebuilds_its_metadata(tmp_path, typestore):
    bag = tmp_path / "whole"
    with open_bag_writer(bag, typestore) as writer:
        writer.write(writer.add_topic(names.SCENE, SCENE_TYPE), 5, scene_cdr(typestore, "s", "f"))
    before = (bag / "whole.mcap").read_bytes()
    (bag / "metadata.yaml").unlink()
    assert not bag_is_complete(bag)
    assert reindex(bag)["message_count"] == 1
    assert (bag / "whole.mcap").read_bytes() == before
    assert read_scene_description(bag).source_file == "f"


def write_episode(typestore, bag: Path, states: int, scene: bool = True) -> None:
    with open_bag_writer(bag, typestore) as writer:
        if scene:
            writer.write(writer.add_topic(names.SCENE, SCENE_TYPE), 1, scene_cdr(typestore, "living_room", "gone.yaml"))
        connection = writer.add_topic(names.CHARACTER_STATE, STATE_TYPE)
        for i in range(states):
            writer.write(connection, 2 + i, state_cdr(typestore, i))


def test_render_cli_renders_the_recorded_scene(tmp_path, typestore, capsys):
    bag = tmp_path / "episode"
    write_episode(typestore, bag, states=12)
    out = tmp_path / "out"
    assert render_cli.main([str(bag), "--size", "64x48", "--no-shadows", "--out-dir", str(out)]) == 0
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(out / "episode_follow.mp4"))
    assert frames == 12  # states 0 ... 11/30 s at 30 fps
    assert (out / "episode_topdown.png").stat().st_size > 10_000
    errors = capsys.readouterr().err
    assert "recorded objects differ" in errors  # the bag's scene has no objects; living_room has nine


@pytest.mark.parametrize(("setup", "arguments", "message"), [
    ("none", [], "not a bag directory"),
    ("no scene", [], "no /interscene/scene message"),
    ("no states", ["--scene", "living_room"], "no /interscene/character_state messages"),
    ("episode", ["--scene", "no_such_scene"], "neither a file nor a bundled scene"),
    ("episode", ["--camera", "ceiling"], "no camera 'ceiling'"),
])
def test_render_cli_explains_bad_input(tmp_path, typestore, capsys, setup, arguments, message):
    bag = tmp_path / "bag"
    if setup != "none":
        write_episode(typestore, bag, states=0 if setup == "no states" else 3, scene=setup != "no scene")
    assert render_cli.main([str(bag), "--out-dir", str(tmp_path), *arguments]) == 1
    assert message in capsys.readouterr().err


def test_playback_time_plays_resets_back_to_back(tmp_path, typestore):
    bag = tmp_path / "reset"
    with open_bag_writer(bag, typestore) as writer:
        connection = writer.add_topic(names.CHARACTER_STATE, STATE_TYPE)
        for bag_time, step in enumerate([0, 1, 2, 3, 0, 1]):  # the simulator was reset after step 3
            writer.write(connection, bag_time, state_cdr(typestore, step))
    track = read_character_states(bag)
    np.testing.assert_array_equal(track.step, [0, 1, 2, 3, 0, 1])
    np.testing.assert_allclose(track.playback_time(), np.arange(6) / RATE_HZ)
