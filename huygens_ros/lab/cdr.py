"""The few CDR layouts an imported bag holds, packed without rclpy.

Little-endian CDR with the 4-byte encapsulation header, byte for byte what
``rclpy.serialization.serialize_message`` gives (test/lab/test_cdr.py checks it).
"""

from __future__ import annotations

import struct

NS = 1_000_000_000
_ENCAPSULATION = b"\x00\x01\x00\x00"
_HEADER_HEAD = struct.Struct("<iII")  # stamp.sec, stamp.nanosec, frame_id length (with NUL)


def _string_body(text: str) -> bytes:
    data = text.encode("utf-8")
    return struct.pack("<I", len(data) + 1) + data + b"\x00"


def header(stamp_ns: int, frame_id: str) -> bytes:
    """std_msgs/msg/Header."""
    sec, nsec = divmod(stamp_ns, NS)
    data = frame_id.encode("utf-8")
    return _ENCAPSULATION + _HEADER_HEAD.pack(sec, nsec, len(data) + 1) + data + b"\x00"


def parse_header(raw: bytes) -> tuple[str, int]:
    """(frame_id, stamp ns) of a serialized std_msgs/msg/Header."""
    sec, nsec, n = _HEADER_HEAD.unpack_from(raw, 4)
    return raw[16 : 16 + n - 1].decode("utf-8"), sec * NS + nsec


def float64(value: float) -> bytes:
    """std_msgs/msg/Float64."""
    return _ENCAPSULATION + struct.pack("<d", value)


def boolean(value: bool) -> bytes:
    """std_msgs/msg/Bool (rclpy pads its one byte to four)."""
    return _ENCAPSULATION + (b"\x01" if value else b"\x00") + b"\x00\x00\x00"


def string(text: str) -> bytes:
    """std_msgs/msg/String."""
    return _ENCAPSULATION + _string_body(text)
