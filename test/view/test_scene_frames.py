"""The scene's frames: drawn only where the exact motion is known, at the exact angle, with
kicks and knocks marked while they flash."""

from __future__ import annotations

import math
import struct

import pytest

from huygens_ros.sim.motion import Arc, state_on
from huygens_ros.sim.params import ClockParams
from huygens_ros.sim.pendulum import Pendulum, clock_rng
from huygens_ros.view.markers import array_stamp
from huygens_ros.view.scene import Geometry, Scene, last_frame, step_ns


def _points(raw: bytes, ns: str) -> list[tuple[float, float, float]]:
    """The points of the marker named `ns` in a serialized array (parsed back with rclpy)."""
    from rclpy.serialization import deserialize_message
    from visualization_msgs.msg import MarkerArray

    msg = deserialize_message(raw, MarkerArray)
    for m in msg.markers:
        if m.ns == ns:
            return [(p.x, p.y, p.z) for p in m.points] if m.action == 0 else []
    raise AssertionError(f"no marker {ns}")


def _geometry() -> Geometry:
    return Geometry.make(2, positions=[0.0], sound_speed=6420.0, rod=0.5, spacing=0.3)


def test_geometry_spreads_unset_positions_and_keeps_given_ones() -> None:
    g = _geometry()
    assert g.xs == (-0.15, 0.15) and g.delays == ((0.0, 0.0), (0.0, 0.0))
    h = Geometry.make(2, positions=[0.0, 0.642], sound_speed=6420.0, rod=0.5, spacing=0.3)
    assert h.xs == (0.0, 0.642) and h.delays[0][1] == pytest.approx(1e-4)
    x, y, _ = g.bob(0, 0.1)
    assert (x, y) == pytest.approx((-0.15 + 0.5 * math.sin(0.1), -0.5 * math.cos(0.1)))


def test_no_frame_before_every_clock_has_motion() -> None:
    s = Scene(_geometry(), fps=20, flash=0.1)
    assert list(s.frames(s.ready_until([False, False]))) == []
    s.add_arcs(0, [(0.0, 1.0, -1e-4, 0.0, 0.2, 4.488)])
    assert list(s.frames(s.ready_until([False, False]))) == []  # clock_2 still unknown
    s.add_arcs(1, [(0.0, 0.5, -1e-4, 0.0, 0.2, 4.488)])
    stamps = [t for t, _ in s.frames(s.ready_until([False, False]))]
    assert stamps == [k * 50_000_000 for k in range(11)]  # up to 0.5 s, both covered


def _lone_arcs(omega: float, kicks: int) -> list[Arc]:
    p = Pendulum(ClockParams(omega=omega), rng=clock_rng(0, 0))
    arcs: list[Arc] = []
    for _ in range(kicks):
        arcs += p.arcs_to(p.next_kick_time())
        p.kick()
    return arcs


def test_frames_follow_the_exact_motion() -> None:
    """Bobs where the core's arcs put them, at every frame, the arcs arriving in pieces."""
    arcs = [_lone_arcs(4.48814, 40), _lone_arcs(4.48784, 40)]
    g = _geometry()
    s = Scene(g, fps=10, flash=0.15)
    frames = []
    for piece in range(4):
        for k, clock_arcs in enumerate(arcs):
            n = len(clock_arcs)
            s.add_arcs(k, clock_arcs[piece * n // 4:(piece + 1) * n // 4])
        frames += list(s.frames(s.ready_until([piece == 3] * 2)))
    end = max(a[-1][1] for a in arcs)
    count = last_frame(end, step_ns(10)) + 1
    assert [t for t, _ in frames] == [k * 100_000_000 for k in range(count)]
    for t_ns, raw in frames:
        t = t_ns / 1e9
        assert array_stamp(raw) == t_ns
        for k, clock_arcs in enumerate(arcs):
            covering = [a for a in clock_arcs if a[0] <= t <= a[1]]
            last = clock_arcs[-1]  # after its motion ends a clock stays where it was
            q = state_on(covering[0], t)[0] if covering else state_on(last, last[1])[0]
            assert _points(raw, "bobs")[k] == pytest.approx(g.bob(k, q), abs=1e-9)


def test_kicks_flash_at_the_bob_and_knocks_at_the_other_pivots() -> None:
    g = Geometry.make(2, positions=[0.0, 0.642], sound_speed=6420.0, rod=0.5, spacing=0.3)
    s = Scene(g, fps=100, flash=0.05)
    for k in range(2):
        s.add_arcs(k, [(0.0, 2.0, -1e-4, 0.0, 0.2, 4.488)])
    s.add_kick(0, 1.0)
    frames = dict(s.frames(1.2))
    assert _points(frames[990_000_000], "kicks") == []
    assert len(_points(frames[1_000_000_000], "kicks")) == 1
    assert _points(frames[1_060_000_000], "kicks") == []
    # The knock reaches clock_2 1e-4 s after the kick: marked at its pivot only.
    assert _points(frames[1_000_000_000], "knocks") == []
    assert _points(frames[1_010_000_000], "knocks") == [g.pivot(1)]


def test_last_frame() -> None:
    assert last_frame(-1.0, 50_000_000) == -1
    assert last_frame(0.0, 50_000_000) == 0
    assert last_frame(140.1003, 50_000_000) == 2802
    assert struct.calcsize("<IiI") == 12
