"""The scene's MarkerArray bytes, written without rclpy, against rclpy's serialization."""

from __future__ import annotations

import pytest

from huygens_ros.view import markers
from huygens_ros.view.markers import Marker


def _rclpy_message(stamp_ns: int, frame_id: str, ms: list[Marker]) -> object:
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker as RosMarker
    from visualization_msgs.msg import MarkerArray

    out = MarkerArray()
    for m in ms:
        r = RosMarker()
        r.header.stamp.sec, r.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        r.header.frame_id = frame_id
        r.ns, r.id, r.type, r.action = m.ns, m.id, m.type, m.action
        r.pose.position.x, r.pose.position.y, r.pose.position.z = m.position
        r.pose.orientation.w = 1.0
        r.scale.x, r.scale.y, r.scale.z = m.scale
        r.color = ColorRGBA(r=m.color[0], g=m.color[1], b=m.color[2], a=m.color[3])
        r.points = [Point(x=p[0], y=p[1], z=p[2]) for p in m.points]
        r.colors = [ColorRGBA(r=c[0], g=c[1], b=c[2], a=c[3]) for c in m.colors]
        out.markers.append(r)
    return out


CASES = [
    [],
    [Marker("wall", 0, markers.CUBE, position=(0.1, 0.02, 0.0), scale=(0.5, 0.04, 0.02),
            color=(0.5, 0.5, 0.5, 1.0))],
    [Marker("rods", 3, markers.LINE_LIST, scale=(0.008, 0, 0),
            points=[(0.0, 0.0, 0.0), (0.01, -0.48, 0.0), (0.3, 0.0, 0.0), (0.29, -0.48, 0.0)]),
     Marker("bobs", 0, markers.SPHERE_LIST, scale=(0.06, 0.06, 0.06),
            points=[(0.01, -0.48, 0.0), (0.29, -0.48, 0.0)],
            colors=[(0.1, 0.4, 0.7, 1.0), (1.0, 0.5, 0.05, 1.0)]),
     Marker("kicks", 0, markers.SPHERE_LIST, action=markers.DELETE)],
]


@pytest.mark.parametrize("ms", CASES, ids=["empty", "one", "several"])
@pytest.mark.parametrize("stamp", [0, 1_234_567_891, 140_100_000_000])
def test_marker_array_bytes_are_rclpys(ms: list[Marker], stamp: int) -> None:
    """rclpy reads them back as the message they describe, and writes that message in as
    many bytes (equal but for alignment padding, which Fast-CDR leaves unwritten)."""
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import MarkerArray

    ours = markers.marker_array(stamp, "wall", ms)
    theirs = serialize_message(_rclpy_message(stamp, "wall", ms))
    # Through the wire both ways: colours are float32 there.
    assert deserialize_message(ours, MarkerArray) == deserialize_message(theirs, MarkerArray)
    assert len(theirs) == len(ours)


def test_array_stamp_reads_the_first_marker() -> None:
    raw = markers.marker_array(140_050_000_000, "wall", CASES[2])
    assert markers.array_stamp(raw) == 140_050_000_000
    assert markers.array_stamp(markers.marker_array(5, "wall", [])) is None
