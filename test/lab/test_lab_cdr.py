"""The import's CDR and topic table agree with rclpy and with the rig's own."""

from __future__ import annotations

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Bool, Float64, Header, String

from huygens_ros.lab import cdr, recording
from huygens_ros.ros import convert, topics


@pytest.mark.parametrize("stamp", [0, 1, 999_999_999, 1_000_000_000, 2_798_698_412_123,
                                   86_400 * 10**9 * 30 + 7])
@pytest.mark.parametrize("frame", ["clock_1", "clock_12", ""])
def test_header_is_what_rclpy_serializes(stamp: int, frame: str) -> None:
    raw = cdr.header(stamp, frame)
    assert raw == serialize_message(convert.crossing_msg(stamp, frame))
    assert cdr.parse_header(raw) == (frame, stamp)


@pytest.mark.parametrize("value", [0.0, 1.4003, -0.48, 1e300, float("inf")])
def test_float64_is_what_rclpy_serializes(value: float) -> None:
    assert cdr.float64(value) == serialize_message(Float64(data=value))


def test_bool_and_string_are_what_rclpy_serializes() -> None:
    for v in (True, False):
        # rclpy pads the byte to four with whatever its buffer held; ours pads with zeros.
        ours, theirs = cdr.boolean(v), serialize_message(Bool(data=v))
        assert len(ours) == len(theirs) and ours[:5] == theirs[:5]
        assert ours[5:] == b"\x00\x00\x00"
        assert deserialize_message(ours, Bool).data is v
    for text in ("", "{}", '{"a": 1.5, "b": "\\u00e9"}', "x" * 1001, "période"):
        assert cdr.string(text) == serialize_message(String(data=text))
    assert cdr.header(5, "x") == serialize_message(Header(frame_id="x",
                                                          stamp=convert.time_msg(5)))


def test_topic_names_types_and_qos_are_the_rigs() -> None:
    names = ["clock_1", "clock_2", "clock_3"]
    graph = topics.graph_topics(names)
    ours = recording.topics_of(names)
    for topic, msgtype in ours.items():
        assert graph[topic] == msgtype, topic
        assert recording.qos(topic) == topics.qos_record(topic, 1.0), topic
    assert recording.CROSSINGS == topics.CROSSINGS
    assert recording.delay_topic("clock_2") == topics.DELAY
    assert recording.delay_topic("clock_3") == topics.delay("clock_3")
    assert recording.period_topic("clock_3") == topics.period("clock_3")


def test_the_lab_package_does_not_import_rclpy() -> None:
    import subprocess
    import sys

    code = ("import sys, huygens_ros.lab.crossings_import, huygens_ros.lab.synthetic; "
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'std_msgs', 'rosgraph_msgs', 'builtin_interfaces')]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
