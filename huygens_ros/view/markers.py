"""visualization_msgs/MarkerArray as CDR bytes, written directly (pure, no rclpy).

The scene sends one array per frame, tens of thousands in a run: building rclpy
messages field by field would cost the scene node more than the drawing.  The layout is
ROS 2's (XCDR1, little endian, the Kilted Marker with its texture and mesh fields);
test/view/test_markers.py checks the bytes against rclpy's own serialization.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass, field

Point = tuple[float, float, float]
Color = tuple[float, float, float, float]

CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST, SPHERE_LIST = 1, 2, 3, 4, 5, 7
ADD, DELETE = 0, 2
_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little endian
_IDENTITY = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Marker:
    """The fields of a Marker this package sets; the rest stay at their defaults."""

    ns: str
    id: int
    type: int
    position: Point = (0.0, 0.0, 0.0)
    scale: Point = (1.0, 1.0, 1.0)
    color: Color = (1.0, 1.0, 1.0, 1.0)
    points: Sequence[Point] = field(default_factory=tuple)
    colors: Sequence[Color] = field(default_factory=tuple)
    action: int = ADD


class _Cdr:
    """Appends CDR fields, each aligned to its size from the end of the encapsulation."""

    def __init__(self) -> None:
        self.buf = bytearray(_ENCAPSULATION)

    def _align(self, n: int) -> None:
        pad = (-(len(self.buf) - 4)) % n
        self.buf += b"\x00" * pad

    def u32(self, value: int) -> None:
        self._align(4)
        self.buf += struct.pack("<I", value)

    def i32(self, value: int) -> None:
        self._align(4)
        self.buf += struct.pack("<i", value)

    def f64s(self, *values: float) -> None:
        self._align(8)
        self.buf += struct.pack(f"<{len(values)}d", *values)

    def f32s(self, *values: float) -> None:
        self._align(4)
        self.buf += struct.pack(f"<{len(values)}f", *values)

    def boolean(self, value: bool) -> None:
        self.buf.append(1 if value else 0)

    def string(self, text: str) -> None:
        data = text.encode()
        self.u32(len(data) + 1)
        self.buf += data + b"\x00"

    def header(self, stamp_ns: int, frame_id: str) -> None:
        self.i32(stamp_ns // 1_000_000_000)
        self.u32(stamp_ns % 1_000_000_000)
        self.string(frame_id)


def marker_array(stamp_ns: int, frame_id: str, markers: Sequence[Marker]) -> bytes:
    """One serialized MarkerArray: every marker stamped `stamp_ns` in `frame_id`."""
    w = _Cdr()
    w.u32(len(markers))
    for m in markers:
        w.header(stamp_ns, frame_id)
        w.string(m.ns)
        w.i32(m.id)
        w.i32(m.type)
        w.i32(m.action)
        w.f64s(*m.position, *_IDENTITY)
        w.f64s(*m.scale)
        w.f32s(*m.color)
        w.i32(0)  # lifetime: for ever (each frame replaces the last)
        w.u32(0)
        w.boolean(False)  # frame_locked
        w.u32(len(m.points))
        for p in m.points:
            w.f64s(*p)
        w.u32(len(m.colors))
        for c in m.colors:
            w.f32s(*c)
        w.string("")  # texture_resource
        w.header(0, "")  # texture: an empty CompressedImage
        w.string("")
        w.u32(0)
        w.u32(0)  # uv_coordinates
        w.string("")  # text
        w.string("")  # mesh_resource
        w.string("")  # mesh_file.filename
        w.u32(0)  # mesh_file.data
        w.boolean(False)  # mesh_use_embedded_materials
    return bytes(w.buf)


def array_stamp(raw: bytes) -> int | None:
    """The stamp (ns) of a serialized MarkerArray's first marker; None if it has none."""
    if len(raw) < 16:
        return None
    count, sec, nsec = struct.unpack_from("<IiI", raw, 4)
    return None if count == 0 else sec * 1_000_000_000 + nsec
