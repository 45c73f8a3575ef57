"""BagWriter: what it writes must read back, identically, with rosbags and with mcap."""

from __future__ import annotations

import array
import dataclasses
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import ConnectionExtRosbag2
from rosgraph_msgs.msg import Clock
from std_msgs.msg import (
    Bool,
    Float64,
    Float64MultiArray,
    Header,
    Int64,
    Int64MultiArray,
    MultiArrayDimension,
    String,
)

from huygens_ros.bag import BagWriter, open_bag, schemas
from huygens_ros.bag.repair import repair
from huygens_ros.bag.writer import PACKAGE_VERSION_KEY
from huygens_ros.errors import BagError

REPO = Path(__file__).resolve().parents[2]
SEC = 1_000_000_000
PERIOD_NS = 1_400_000_000  # about the paper's clock period

# One message to write: topic, type, log time, the rclpy message.
Msg = tuple[str, str, int, Any]
# A recorded bag, the messages written into it and their serialized bytes.
Recorded = tuple[Path, list[Msg], list[bytes]]


def plain(obj: Any) -> Any:
    """A message from rclpy, rosbags or mcap_ros2 as nested plain Python values."""
    if hasattr(obj, "get_fields_and_field_types"):  # rclpy
        return {k: plain(getattr(obj, k)) for k in obj.get_fields_and_field_types()}
    if dataclasses.is_dataclass(obj):  # rosbags
        return {
            f.name: plain(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if not f.name.startswith("__")
        }
    if hasattr(obj, "__slots__") and not isinstance(obj, (str, bytes)):  # mcap_ros2
        return {k: plain(getattr(obj, k)) for k in obj.__slots__}
    if isinstance(obj, (list, tuple, array.array, np.ndarray)):
        return [plain(x) for x in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def synthetic(periods: int, *, clocks: int = 2) -> list[Msg]:
    """The graph's traffic for `periods` simulated periods: every topic and type."""
    out: list[Msg] = []
    for k in range(periods):
        t = k * PERIOD_NS
        for c in range(1, clocks + 1):
            name = f"clock_{c}"
            kick = t + c * 1_000_003
            h = Header(frame_id=name)
            h.stamp.sec, h.stamp.nanosec = divmod(kick, SEC)
            out.append(("/wall/impacts", "std_msgs/msg/Header", kick, h))
            lock = Int64MultiArray(data=[k, c, -(2**40) + k, 7])
            out.append((f"/{name}/lockstep", "std_msgs/msg/Int64MultiArray", kick, lock))
            arcs = [float(t + j) / SEC + 0.1 * c for j in range(30)]
            motion = Float64MultiArray(data=arcs)
            motion.layout.dim.append(MultiArrayDimension(label="arc", size=5, stride=6))
            out.append((f"/{name}/motion", "std_msgs/msg/Float64MultiArray", kick + 1, motion))
            cross = Header(frame_id=name)
            cross.stamp.sec, cross.stamp.nanosec = divmod(kick + 350_000_000, SEC)
            out.append(("/photogate/crossings", "std_msgs/msg/Header", kick + 350_000_000, cross))
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(t, SEC)
        out.append(("/clock", "rosgraph_msgs/msg/Clock", t, clock))
        # The analyzer lags the wall: its log times are monotone per topic only.
        ta = max(0, t - PERIOD_NS // 2)
        out.append(("/analyzer/delay", "std_msgs/msg/Float64", ta, Float64(data=0.5 - 1e-3 * k)))
        for c in range(1, clocks + 1):
            out.append(
                (
                    f"/analyzer/clock_{c}/period",
                    "std_msgs/msg/Float64",
                    ta,
                    Float64(data=1.4 + 1e-4 * c),
                )
            )
        if k % 10 == 9:
            out.append(("/analyzer/locked", "std_msgs/msg/Bool", ta, Bool(data=k % 20 == 19)))
            out.append(("/analyzer/ack", "std_msgs/msg/Int64", ta, Int64(data=-k)))
    out.append(("/analyzer/summary", "std_msgs/msg/String", out[-1][2], String(data='{"k": 1}')))
    return out


def record(path: Path, msgs: list[Msg], **options: Any) -> list[bytes]:
    raws: list[bytes] = []
    with BagWriter(path, metadata={"seed": 7, "config": {"eps": 1e-3}}, **options) as w:
        for topic, msgtype, t, msg in msgs:
            w.add_topic(topic, msgtype)
            raw = serialize_message(msg)
            raws.append(raw)
            w.write(topic, t, raw)
    return raws


def by_topic(items: list[tuple[str, int, Any]]) -> dict[str, list[tuple[int, Any]]]:
    out: dict[str, list[tuple[int, Any]]] = {}
    for topic, t, value in items:
        out.setdefault(topic, []).append((t, value))
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Recorded:
    path = tmp_path_factory.mktemp("bags") / "run"
    msgs = synthetic(40)
    raws = record(path, msgs)
    return path, msgs, raws


def test_every_message_reads_back_with_rosbags(recorded: Recorded) -> None:
    path, msgs, raws = recorded
    expected = by_topic(
        [(tp, t, (raw, plain(m))) for (tp, _, t, m), raw in zip(msgs, raws, strict=True)]
    )
    got: list[tuple[str, int, Any]] = []
    with AnyReader([path]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, t, raw in reader.messages():
            got.append((conn.topic, t, (raw, plain(reader.deserialize(raw, conn.msgtype)))))
    assert counts == {tp: len(v) for tp, v in expected.items()}
    assert types == {tp: mt for tp, mt, _, _ in msgs}
    # Per topic, order and content are exactly what was written.
    assert by_topic(got) == expected
    assert [t for _, t, _ in got] == sorted(t for _, t, _ in got)


def test_every_message_reads_back_with_mcap_ros2(recorded: Recorded) -> None:
    path, msgs, raws = recorded
    expected = by_topic(
        [(tp, t, (raw, plain(m))) for (tp, _, t, m), raw in zip(msgs, raws, strict=True)]
    )
    got: list[tuple[str, int, Any]] = []
    (mcap_file,) = path.glob("*.mcap")
    with open(mcap_file, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        stats = summary.statistics
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            assert schema is not None and schema.encoding == "ros2msg"
            assert channel.message_encoding == "cdr"
            got.append((channel.topic, message.log_time, (message.data, plain(decoded))))
    assert stats.message_count == len(msgs)
    assert by_topic(got) == expected


def test_our_reader_agrees(recorded: Recorded) -> None:
    path, msgs, raws = recorded
    bag = open_bag(path)
    assert {tp: info.count for tp, info in bag.topics.items()} == {
        tp: n for tp, n in _counts(msgs).items()
    }
    got = [(tp, t, raw) for tp, _, t, raw in bag.messages()]
    assert sorted(got, key=lambda x: (x[0], x[1])) == sorted(
        ((tp, t, raw) for (tp, _, t, _), raw in zip(msgs, raws, strict=True)),
        key=lambda x: (x[0], x[1]),
    )
    assert bag.metadata["seed"] == 7 and bag.metadata["config"] == {"eps": 1e-3}
    assert bag.metadata[PACKAGE_VERSION_KEY]
    header = next(raw for tp, mt, _, raw in bag.messages(["/wall/impacts"]))
    assert bag.deserialize("std_msgs/msg/Header", header).frame_id == "clock_1"


def _counts(msgs: list[Msg]) -> dict[str, int]:
    out: dict[str, int] = {}
    for topic, *_ in msgs:
        out[topic] = out.get(topic, 0) + 1
    return out


def test_metadata_yaml_is_rosbag2_v9(recorded: Recorded) -> None:
    path, msgs, _ = recorded
    doc = yaml.safe_load((path / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["run_0.mcap"]
    assert (path / "run_0.mcap").is_file()
    times = [t for _, _, t, _ in msgs]
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert info["duration"]["nanoseconds"] == max(times) - min(times)
    assert info["message_count"] == len(msgs)
    assert info["files"][0]["message_count"] == len(msgs)
    assert info["ros_distro"]
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    topics = {e["topic_metadata"]["name"]: e for e in info["topics_with_message_count"]}
    assert {k: e["message_count"] for k, e in topics.items()} == _counts(msgs)
    header = topics["/wall/impacts"]["topic_metadata"]
    assert header["type"] == "std_msgs/msg/Header"
    assert header["serialization_format"] == "cdr"
    assert header["type_description_hash"].startswith("RIHS01_")
    qos = header["offered_qos_profiles"]
    assert isinstance(qos, list) and qos[0]["reliability"] == "reliable"
    assert qos[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert info["custom_data"]["seed"] == "7"
    assert yaml.safe_load(info["custom_data"]["config"]) == {"eps": 1e-3}


def test_mcap_records_are_what_rosbag2_writes(recorded: Recorded) -> None:
    path, _, _ = recorded
    with open(path / "run_0.mcap", "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        records = {m.name: m.metadata for m in reader.iter_metadata()}
    assert summary is not None and summary.statistics is not None
    schemas_by_name = {s.name: s for s in summary.schemas.values()}
    header = schemas_by_name["std_msgs/msg/Header"]
    assert header.encoding == "ros2msg"
    text = header.data.decode()
    assert text == schemas.message_definition("std_msgs/msg/Header")
    assert "\n" + "=" * 80 + "\nMSG: builtin_interfaces/Time\n" in text
    assert "string frame_id" in text and "int32 sec" in text
    for channel in summary.channels.values():
        qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert qos[0]["history"] == "keep_last"
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
    info = yaml.safe_load(records["rosbag2"]["serialized_metadata"])
    assert info["message_count"] == summary.statistics.message_count
    assert info["custom_data"]["seed"] == "7"
    assert records["huygens_ros"]["seed"] == "7"


def test_qos_profiles_are_recorded_and_read_back(tmp_path: Path) -> None:
    offered = [{"reliability": "best_effort", "depth": 5, "durability": "transient_local"}]
    with BagWriter(tmp_path / "q", metadata={}) as w:
        w.add_topic("/analyzer/delay", "std_msgs/msg/Float64", qos=offered)
        w.write("/analyzer/delay", 5, serialize_message(Float64(data=1.0)))
    bag = open_bag(tmp_path / "q")
    (profile,) = bag.topics["/analyzer/delay"].qos
    assert profile["reliability"] == "best_effort" and profile["depth"] == 5
    assert profile["durability"] == "transient_local" and profile["liveliness"] == "automatic"
    with AnyReader([tmp_path / "q"]) as reader:
        (conn,) = reader.connections
        assert isinstance(conn.ext, ConnectionExtRosbag2)
        (qos,) = conn.ext.offered_qos_profiles
        assert qos.reliability.name == "BEST_EFFORT" and qos.depth == 5
        assert len(list(reader.messages())) == 1


def test_qos_from_rclpy_profile() -> None:
    from rclpy.qos import qos_profile_sensor_data

    profile = schemas.qos_from_profile(qos_profile_sensor_data)
    assert profile["reliability"] == "best_effort" and profile["depth"] == 5


def test_chunks_close_every_simulated_second(tmp_path: Path) -> None:
    msgs = synthetic(30)  # 42 s of simulated time, a few kB: far below chunk_size
    record(tmp_path / "c", msgs, flush_every_ns=SEC)
    with open(tmp_path / "c" / "c_0.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    chunks = summary.chunk_indexes
    # The rule, on the high-water mark of log time: a new chunk once 1 s has passed.
    expected, began, high = 0, None, -1
    for _, _, t, _ in msgs:
        high = max(high, t)
        if began is None or high - began >= SEC:
            expected, began = expected + 1, high
    assert expected >= 30
    assert len(chunks) == expected
    for index in chunks:
        # The analyzer's lag puts older stamps in a chunk; the wall's own span stays < 1 s.
        assert index.message_end_time - index.message_start_time < SEC + PERIOD_NS


def test_chunk_size_bounds_chunks(tmp_path: Path) -> None:
    record(tmp_path / "s", synthetic(50), chunk_size=4096, flush_every_ns=10**15)
    with open(tmp_path / "s" / "s_0.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    chunks = summary.chunk_indexes
    assert len(chunks) > 5
    assert max(c.uncompressed_size for c in chunks) < 4096 + 1024


def test_what_is_on_disk_mid_run_lags_by_less_than_the_window(tmp_path: Path) -> None:
    """Snapshot the file mid-run (as a SIGKILL would leave it) and recover the snapshot."""
    msgs = sorted(synthetic(20), key=lambda m: m[2])
    path = tmp_path / "live"
    w = BagWriter(path, metadata={}, flush_every_ns=SEC)
    for topic, msgtype, _, _ in msgs:
        w.add_topic(topic, msgtype)
    snapshots = 0
    for i, (topic, _, t, msg) in enumerate(msgs):
        w.write(topic, t, serialize_message(msg))
        if i % 97 == 96:
            snap = tmp_path / f"snap{snapshots}"
            shutil.copytree(path, snap)
            report = repair(snap)
            assert report["messages"] <= i + 1
            # Everything logged more than the window before the newest message survived.
            lost = [m for m in msgs[: i + 1] if m[2] < t - SEC]
            assert report["messages"] >= len(lost)
            assert report["end_ns"] >= t - SEC - PERIOD_NS
            snapshots += 1
    w.close()
    assert snapshots >= 2


def test_lz4_and_uncompressed_bags_read_back(tmp_path: Path) -> None:
    msgs = synthetic(5)
    for compression in ("lz4", "none"):
        raws = record(tmp_path / compression, msgs, compression=compression)
        with AnyReader([tmp_path / compression]) as reader:
            assert sorted(raw for _, _, raw in reader.messages()) == sorted(raws)


def test_refuses_to_overwrite_a_non_empty_directory(tmp_path: Path) -> None:
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "keep.txt").write_text("x")
    with pytest.raises(BagError, match=r"old.*not empty"):
        BagWriter(tmp_path / "old", metadata={})
    assert (tmp_path / "old" / "keep.txt").read_text() == "x"
    (tmp_path / "file").write_text("x")
    with pytest.raises(BagError, match="not a directory"):
        BagWriter(tmp_path / "file", metadata={})
    (tmp_path / "empty").mkdir()
    BagWriter(tmp_path / "empty", metadata={}).close()
    assert open_bag(tmp_path / "empty").message_count == 0


def test_metadata_yaml_exists_while_writing(tmp_path: Path) -> None:
    w = BagWriter(tmp_path / "p", metadata={"seed": 1})
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    info = yaml.safe_load((tmp_path / "p" / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    assert [e["topic_metadata"]["name"] for e in info["topics_with_message_count"]] == ["/clock"]
    w.close()


@pytest.mark.parametrize(
    ("call", "pattern"),
    [
        (lambda w: w.add_topic("/img", "sensor_msgs/msg/Image"), "unknown message type"),
        (lambda w: w.add_topic("/x", "std_msgs/msg/NoSuchType"), "unknown message type"),
        (lambda w: w.add_topic("relative", "std_msgs/msg/Bool"), "absolute"),
        (lambda w: w.add_topic("/b", "std_msgs/msg/Bool", qos=[{"depht": 1}]), "unknown QoS"),
        (lambda w: w.add_topic("/b", "std_msgs/msg/Bool", qos=[{"history": "x"}]), "history"),
        (lambda w: w.write("/nope", 0, b""), "not added"),
        (lambda w: w.write("/clock", -1, b""), "outside"),
        (lambda w: w.write("/clock", 1.5, b""), "not an integer"),
        (lambda w: w.add_topic("/clock", "std_msgs/msg/Bool"), "already added"),
    ],
)
def test_misuse_is_a_bag_error(tmp_path: Path, call: Any, pattern: str) -> None:
    with BagWriter(tmp_path / "m", metadata={}) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")  # identical again: fine
        with pytest.raises(BagError, match=pattern):
            call(w)


def test_bad_options_and_closed_writer(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="compression"):
        BagWriter(tmp_path / "a", metadata={}, compression="gzip")  # type: ignore[arg-type]
    with pytest.raises(BagError, match="flush_every_ns"):
        BagWriter(tmp_path / "b", metadata={}, flush_every_ns=0)
    with pytest.raises(BagError, match="JSON"):
        BagWriter(tmp_path / "c", metadata={"f": object()})
    w = BagWriter(tmp_path / "d", metadata={})
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    w.close()
    w.close()
    with pytest.raises(BagError, match="closed"):
        w.write("/clock", 0, b"")


_MEMORY_SCRIPT = textwrap.dedent(
    """
    import resource, sys
    from huygens_ros.bag import BagWriter

    def rss_mb():
        # Peak RSS of this process image.  ru_maxrss would do, but Linux carries the
        # parent's (pytest's, larger) peak into it across fork and exec.
        try:
            with open("/proc/self/status") as status:
                for line in status:
                    if line.startswith("VmHWM:"):
                        return int(line.split()[1]) / 1024
        except OSError:
            pass
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    n = int(sys.argv[2])
    small = [bytes([0, 1, 0, 0]) + i.to_bytes(4, "little") * 5 for i in range(251)]
    big = [bytes([0, 1, 0, 0]) + bytes([i % 251]) * 996 for i in range(7)]
    with BagWriter(sys.argv[1], metadata={}) as w:
        for t in range(12):
            w.add_topic(f"/t{t}", "std_msgs/msg/String")
        written = 0
        for i in range(n):
            if i == 20_000:
                before = rss_mb()
            data = big[i % 7] if i % 4 == 0 else small[i % 251]
            w.write(f"/t{i % 12}", i * 100_000, data)
            written += len(data)
        after = rss_mb()
    print(before, after, written / 2**20, w.chunk_count)
    """
)


def test_writing_keeps_memory_bounded(tmp_path: Path) -> None:
    n = 300_000
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = subprocess.run(
        [sys.executable, "-c", _MEMORY_SCRIPT, str(tmp_path / "mem"), str(n)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=True,
    ).stdout.split()
    before, after, written_mb, chunks = (float(x) for x in out)
    assert written_mb > 60  # far more than the bound below: holding it would fail
    assert chunks > 30
    assert after - before < 12, f"RSS grew {after - before:.1f} MB writing {written_mb:.0f} MB"
    assert open_bag(tmp_path / "mem").message_count == n
