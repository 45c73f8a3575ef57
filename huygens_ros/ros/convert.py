"""Core values <-> ROS messages: the only place that knows the message layouts.

Times are integer nanoseconds of simulated time (ROS time resolution).  The hot paths
of the analyzer read stamps straight from the CDR bytes, so the parsers for the two
Header topics live here too, tested against rclpy's own serializer.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

from builtin_interfaces.msg import Time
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

from huygens_ros.sim.lockstep import STATUS_HEAD, Status
from huygens_ros.sim.motion import ARC_FIELDS, Arc, flatten, unflatten
from huygens_ros.sim.wall import stamp_ns as ns_ceil  # noqa: F401  (re-exported: sim time -> ROS time)

NS = 1_000_000_000
ARC_LABEL = "t0,t1,centre,q0,v0,omega"


def time_msg(ns: int) -> Time:
    return Time(sec=ns // NS, nanosec=ns % NS)


def ns_of(stamp: Time) -> int:
    return stamp.sec * NS + stamp.nanosec


def impact_msg(stamp: int, clock: str) -> Header:
    """An escapement kick: stamp = its simulated time, frame_id = the clock's node name."""
    return Header(stamp=time_msg(stamp), frame_id=clock)


def crossing_msg(stamp: int, clock: str) -> Header:
    """A beam crossing as the acquisition board timestamps it."""
    return Header(stamp=time_msg(stamp), frame_id=clock)


def header_from(msg: Header) -> tuple[str, int]:
    return msg.frame_id, ns_of(msg.stamp)


def parse_header_cdr(raw: bytes) -> tuple[str, int]:
    """(frame_id, stamp ns) from a serialized std_msgs/Header, without rclpy."""
    # 4-byte encapsulation, int32 sec, uint32 nanosec, uint32 length, chars, NUL.
    sec, nsec, n = struct.unpack_from("<iII", raw, 4)
    return raw[16 : 16 + n - 1].decode(), sec * NS + nsec


def parse_clock_cdr(raw: bytes) -> int:
    """The time (ns) in a serialized rosgraph_msgs/Clock, without rclpy (45 us there)."""
    if len(raw) < 12:
        raise ValueError(f"clock message of {len(raw)} bytes is too short")
    sec, nsec = struct.unpack_from("<iI", raw, 4)
    return sec * NS + nsec


def parse_status_cdr(raw: bytes, n: int) -> Status:
    """A serialized lockstep status without rclpy: its numbers end the CDR buffer."""
    k = STATUS_HEAD + n
    # encapsulation, empty layout (dim count, data_offset), then the data's length
    if len(raw) < 8 * k + 16 or struct.unpack_from("<I", raw, 12)[0] != k:
        raise ValueError(f"lockstep status of {len(raw)} bytes does not hold {k} numbers")
    return Status.decode(struct.unpack_from(f"<{k}q", raw, len(raw) - 8 * k), n)


def parse_motion_end_cdr(raw: bytes) -> float:
    """t1 of the last arc of a serialized motion message (never empty: a clock sends
    motion only when it has moved); the arcs' numbers end the CDR buffer."""
    return struct.unpack_from("<d", raw, len(raw) - 8 * (ARC_FIELDS - 1))[0]


def status_msg(status: Status) -> Int64MultiArray:
    return Int64MultiArray(data=status.encode())


def status_from(msg: Int64MultiArray, n: int) -> Status:
    return Status.decode(msg.data, n)


def motion_msg(arcs: Sequence[Arc]) -> Float64MultiArray:
    """A clock's exact motion since its last message: rows of t0, t1, centre, q0, v0, omega."""
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label="arcs", size=len(arcs), stride=len(arcs) * ARC_FIELDS),
        MultiArrayDimension(label=ARC_LABEL, size=ARC_FIELDS, stride=ARC_FIELDS),
    ]
    msg.data = flatten(arcs)
    return msg


def motion_from(msg: Float64MultiArray) -> list[Arc]:
    return unflatten(list(msg.data))


def clock_msg(ns: int) -> Clock:
    return Clock(clock=time_msg(ns))


def float_msg(value: float) -> Float64:
    return Float64(data=float(value))


def bool_msg(value: bool) -> Bool:
    return Bool(data=bool(value))


def int_msg(value: int) -> Int64:
    return Int64(data=int(value))


def string_msg(text: str) -> String:
    return String(data=text)


def ns_round(t: float) -> int:
    """A measured time (board timestamp) to the nearest nanosecond."""
    return int(round(t * NS))
