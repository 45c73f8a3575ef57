"""open_bag: validation (one-line BagError per bad bag) and reading in log-time order."""

from __future__ import annotations

import os
import shutil
import struct
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import Float64, Header, String

from huygens_ros.bag import BagWriter, deserialize, open_bag
from huygens_ros.errors import BagError

SEC = 1_000_000_000


def f64(x: float) -> bytes:
    return serialize_message(Float64(data=x))


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small bag: two topics interleaved, one of them lagging (monotone per topic only)."""
    path = tmp_path_factory.mktemp("good") / "bag"
    with BagWriter(path, metadata={"seed": 3, "config": {"n": 2}}, flush_every_ns=SEC) as w:
        w.add_topic("/analyzer/delay", "std_msgs/msg/Float64")
        w.add_topic("/wall/impacts", "std_msgs/msg/Header")
        for k in range(50):
            t = k * 300_000_000
            w.write("/wall/impacts", t, serialize_message(Header(frame_id=f"c{k}")))
            if k >= 3:
                w.write("/analyzer/delay", t - 800_000_000, f64(k / 10))
    return path


def copy(good: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "bag"
    shutil.copytree(good, dst)
    return dst


def bag_error(path: Path | str) -> str:
    with pytest.raises(BagError) as info:
        open_bag(path)
    text = str(info.value)
    assert "\n" not in text and "Traceback" not in text
    return text


def test_topics_metadata_and_times(good: Path) -> None:
    bag = open_bag(good)
    assert set(bag.topics) == {"/analyzer/delay", "/wall/impacts"}
    delay = bag.topics["/analyzer/delay"]
    assert delay.msgtype == "std_msgs/msg/Float64" and delay.count == 47
    assert delay.qos[0]["reliability"] == "reliable"
    assert bag.topics["/wall/impacts"].count == 50
    assert bag.message_count == 97
    assert bag.metadata["seed"] == 3 and bag.metadata["config"] == {"n": 2}
    assert bag.start_ns == 0 and bag.end_ns == 49 * 300_000_000
    assert bag.duration_ns == bag.end_ns


def test_messages_in_log_time_order_with_filters(good: Path) -> None:
    bag = open_bag(good)
    times = [t for _, _, t, _ in bag.messages()]
    assert len(times) == 97 and times == sorted(times)
    delays = list(bag.messages(["/analyzer/delay"], start_ns=2 * SEC))
    assert {tp for tp, *_ in delays} == {"/analyzer/delay"}
    assert all(t >= 2 * SEC for _, _, t, _ in delays)
    first = delays[0]
    assert first[1] == "std_msgs/msg/Float64"
    assert deserialize(first[1], first[3]).data == 1.0  # k = 10, the first at >= 2 s
    assert [tp for tp, *_ in bag.messages("/wall/impacts")].count("/wall/impacts") == 50
    with pytest.raises(BagError, match="no topic '/nope'"):
        list(bag.messages(["/nope"]))


def test_a_bare_mcap_file_opens(good: Path) -> None:
    bag = open_bag(good / "bag_0.mcap")
    assert bag.message_count == 97 and bag.metadata["seed"] == 3


def test_reads_a_bag_written_by_rosbags(tmp_path: Path) -> None:
    """A foreign rosbag2 MCAP bag (no huygens_ros record): custom_data is the metadata."""
    store = get_typestore(Stores.ROS2_KILTED)
    path = tmp_path / "foreign"
    with RosbagsWriter(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.set_custom_data("seed", "11")
        conn = w.add_connection("/analyzer/summary", "std_msgs/msg/String", typestore=store)
        w.write(conn, 5, serialize_message(String(data='{"ok": true}')))
    bag = open_bag(path)
    assert bag.metadata == {"seed": "11"}
    ((topic, msgtype, t, raw),) = list(bag.messages())
    assert (topic, msgtype, t) == ("/analyzer/summary", "std_msgs/msg/String", 5)
    assert deserialize(msgtype, raw).data == '{"ok": true}'


def test_missing_path(tmp_path: Path) -> None:
    assert "does not exist" in bag_error(tmp_path / "nothing")


def test_not_a_bag(tmp_path: Path) -> None:
    (tmp_path / "dir").mkdir()
    (tmp_path / "dir" / "notes.txt").write_text("hello")
    assert "not a rosbag2 directory" in bag_error(tmp_path / "dir")
    assert "nor a .mcap file" in bag_error(tmp_path / "dir" / "notes.txt")


@pytest.mark.parametrize(
    "text",
    ["rosbag2_bagfile_information: [unclosed", "just a string", "other_key: {}", ""],
)
def test_metadata_yaml_unreadable(good: Path, tmp_path: Path, text: str) -> None:
    bag = copy(good, tmp_path)
    (bag / "metadata.yaml").write_text(text)
    assert "metadata.yaml unreadable" in bag_error(bag)


def test_metadata_yaml_of_another_storage_or_file(good: Path, tmp_path: Path) -> None:
    bag = copy(good, tmp_path)
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    info["storage_identifier"] = "sqlite3"
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc))
    assert "storage 'sqlite3'" in bag_error(bag)
    info["storage_identifier"] = "mcap"
    info["relative_file_paths"] = ["elsewhere_0.mcap"]
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc))
    assert "elsewhere_0.mcap" in bag_error(bag)


@pytest.mark.parametrize("keep", [0.0, 0.3, 0.9, 0.999])
def test_truncated_mcap_says_repair(good: Path, tmp_path: Path, keep: float) -> None:
    bag = copy(good, tmp_path)
    mcap = bag / "bag_0.mcap"
    os.truncate(mcap, int(mcap.stat().st_size * keep) or 8)
    assert bag_error(bag).endswith(f"truncated; run `huygens-rig repair {bag}`")


def test_garbage_mcap(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"PK\x03\x04" + bytes(200))
    assert "not an MCAP file" in bag_error(junk)
    junk.write_bytes(b"")
    assert "empty" in bag_error(junk)


def _chunk_offsets(mcap: Path) -> list[tuple[int, int]]:
    with open(mcap, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


def test_corrupt_chunk_is_reported_when_read(good: Path, tmp_path: Path) -> None:
    bag = copy(good, tmp_path)
    mcap = bag / "bag_0.mcap"
    start, length = _chunk_offsets(mcap)[2]
    data = bytearray(mcap.read_bytes())
    for i in range(start + length - 20, start + length - 4):
        data[i] ^= 0xFF
    mcap.write_bytes(bytes(data))
    reader = open_bag(bag)  # the summary is intact
    with pytest.raises(BagError, match=r"MCAP corrupt after .*repair") as info:
        list(reader.messages())
    assert "\n" not in str(info.value)


def test_corrupt_summary(good: Path, tmp_path: Path) -> None:
    bag = copy(good, tmp_path)
    mcap = bag / "bag_0.mcap"
    pristine = mcap.read_bytes()
    footer = len(pristine) - 8 - 29
    (summary_start,) = struct.unpack_from("<Q", pristine, footer + 9)
    # A flipped byte inside the summary (the schemas' repeat) fails the footer's CRC.
    data = bytearray(pristine)
    data[summary_start + 20] ^= 0x01
    mcap.write_bytes(bytes(data))
    assert "summary CRC mismatch" in bag_error(bag)
    # A footer pointing the summary past the end of the file.
    data = bytearray(pristine)
    data[footer + 9 : footer + 17] = struct.pack("<Q", len(data) * 2)
    mcap.write_bytes(bytes(data))
    assert "corrupt" in bag_error(bag)


def _foreign_mcap(path: Path, *, profile: str, schema: str) -> None:
    with open(path, "wb") as fh:
        writer = McapWriter(fh)
        writer.start(profile=profile, library="test")
        sid = writer.register_schema(schema, "ros2msg", b"uint32 height\nuint32 width\n")
        cid = writer.register_channel("/image", "cdr", sid)
        writer.add_message(cid, log_time=1, data=b"\x00\x01\x00\x00" + bytes(8), publish_time=1)
        writer.finish()


def test_unknown_message_type(tmp_path: Path) -> None:
    _foreign_mcap(tmp_path / "img.mcap", profile="ros2", schema="sensor_msgs/msg/Image")
    text = bag_error(tmp_path / "img.mcap")
    assert "unknown message type 'sensor_msgs/msg/Image'" in text and "/image" in text


def test_not_a_ros2_mcap(tmp_path: Path) -> None:
    _foreign_mcap(tmp_path / "other.mcap", profile="", schema="std_msgs/msg/Float64")
    assert "profile" in bag_error(tmp_path / "other.mcap")


def test_deserialize_rejects_garbage() -> None:
    with pytest.raises(BagError, match="cannot deserialize"):
        deserialize("std_msgs/msg/String", b"\x00\x01\x00\x00\xff\xff\xff\x7f")
    with pytest.raises(BagError, match="unknown message type"):
        deserialize("sensor_msgs/msg/Image", b"")


@pytest.fixture(scope="module")
def wide(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Eight topics at different rates, equal stamps across topics, chunks of ~0.5 s."""
    path = tmp_path_factory.mktemp("wide") / "bag"
    with BagWriter(path, metadata={}, flush_every_ns=SEC // 2) as w:
        for j in range(8):
            w.add_topic(f"/t{j}", "std_msgs/msg/Float64")
        for k in range(400):
            for j in range(8):
                if k % (j + 1) == 0:
                    w.write(f"/t{j}", k * 10_000_000, f64(k * 10 + j))
    return path


def test_filtered_reads_match_the_full_read(wide: Path) -> None:
    bag = open_bag(wide)
    everything = list(bag.messages())
    # Equal stamps keep the order they were written in (topic t0 first, then t1, ...).
    assert [(t, tp) for tp, _, t, _ in everything] == sorted((t, tp) for tp, _, t, _ in everything)
    for topics in (["/t0"], ["/t3"], ["/t1", "/t7"], [f"/t{j}" for j in range(6)]):
        for start in (None, 1_234_567_890):
            got = list(bag.messages(topics, start_ns=start))
            want = [m for m in everything if m[0] in topics and (start is None or m[2] >= start)]
            assert got == want


def test_a_corrupt_message_index_is_reported(wide: Path, tmp_path: Path) -> None:
    bag = copy(wide, tmp_path)
    mcap = bag / "bag_0.mcap"
    with open(mcap, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    chunk = summary.chunk_indexes[3]
    data = bytearray(mcap.read_bytes())
    # The first entry of /t7's index in chunk 3: point it into the middle of a record.
    entry = chunk.message_index_offsets[8] + 15 + 8
    data[entry : entry + 8] = struct.pack("<Q", 5)
    mcap.write_bytes(bytes(data))
    reader = open_bag(bag)
    assert len(list(reader.messages(["/t0"]))) == 400  # /t0 is read by scanning
    with pytest.raises(BagError, match="MCAP corrupt after"):
        list(reader.messages(["/t7"]))
