"""The rig as a picture: the wall, each pendulum's rod and bob at its exact angle, its
kicks and the knocks it receives, frame by frame in simulated time (pure).

A frame at time t is drawn once every clock's exact motion covers t (or the clock is
done), so every frame is a function of the run alone: the same seed draws the same
frames, live or from a bag.  Coordinates (m) in the plane of the swing, as the viewers'
top-down view shows it: x along the wall, y up; pendulum i hangs from (x_i, 0, 0) and its
bob is at (x_i + L sin q, -L cos q, 0), q its angle.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from huygens_ros.sim.motion import Arc, state_on
from huygens_ros.view import markers
from huygens_ros.view.markers import Color, Marker, Point

FRAME_ID = "wall"
# A clock's own colour, in order (bobs); the kick flash and the knock mark are shared.
PALETTE: tuple[Color, ...] = (
    (0.12, 0.47, 0.71, 1.0), (1.0, 0.50, 0.05, 1.0), (0.17, 0.63, 0.17, 1.0),
    (0.84, 0.15, 0.16, 1.0), (0.58, 0.40, 0.74, 1.0), (0.55, 0.34, 0.29, 1.0),
)
WALL_COLOR: Color = (0.45, 0.45, 0.48, 1.0)
ROD_COLOR: Color = (0.15, 0.15, 0.15, 1.0)
KICK_COLOR: Color = (1.0, 0.85, 0.0, 0.55)
KNOCK_COLOR: Color = (0.85, 0.0, 0.55, 0.9)
BOB = 0.06  # m: bob diameter
ROD = 0.008  # m: rod width
WALL = 0.04  # m: the beam the pendulums hang from


def clock_color(k: int) -> Color:
    return PALETTE[k % len(PALETTE)]


@dataclass(frozen=True)
class Geometry:
    """Where the pendulums hang and how long knocks take between them."""

    xs: tuple[float, ...]  # m: pivots along the wall
    rod: float  # m: pivot to bob centre
    delays: tuple[tuple[float, ...], ...]  # s: delays[i][j], a knock from j reaching i

    @classmethod
    def make(cls, clocks: int, *, positions: Sequence[float], sound_speed: float,
             rod: float, spacing: float) -> Geometry:
        """Positions as the clocks have them ([0.0] or all equal: `spacing` apart, centred,
        and the knocks instantaneous as they then are)."""
        given = list(positions) if len(positions) == clocks else [0.0] * clocks
        same = max(given) - min(given) == 0.0
        delays = tuple(tuple(abs(a - b) / sound_speed for b in given) for a in given)
        if same:
            given = [(k - (clocks - 1) / 2) * spacing for k in range(clocks)]
        return cls(tuple(given), rod, delays)

    def pivot(self, k: int) -> Point:
        return (self.xs[k], 0.0, 0.0)

    def bob(self, k: int, q: float) -> Point:
        return (self.xs[k] + self.rod * math.sin(q), -self.rod * math.cos(q), 0.0)


def step_ns(fps: float) -> int:
    """Simulated ns between frames."""
    return max(1, round(1e9 / fps))


def last_frame(end: float, step: int) -> int:
    """Index of the last frame a run whose motion ends at `end` (s) draws (-1: none)."""
    return math.floor(end * 1e9 / step) if end >= 0 else -1


class Clock:
    """One clock's exact arcs as they arrive, and its recent kicks."""

    def __init__(self) -> None:
        self.arcs: deque[Arc] = deque()
        self.end = -math.inf  # s: the motion received reaches this (none yet)
        self.kicks: deque[float] = deque()
        self.q = 0.0  # the angle last drawn (a clock whose motion has ended stays there)

    def add_arcs(self, arcs: Sequence[Arc]) -> None:
        for arc in arcs:
            if arc[1] > arc[0]:
                self.arcs.append(arc)
        if arcs:
            self.end = max(self.end, arcs[-1][1])

    def angle(self, t: float) -> float:
        while len(self.arcs) > 1 and self.arcs[0][1] <= t:
            self.arcs.popleft()
        if self.arcs and self.arcs[0][0] <= t:
            self.q = state_on(self.arcs[0], min(t, self.arcs[0][1]))[0]
        return self.q


class Scene:
    """Frames of the rig, in order, as far as the clocks' motion allows."""

    def __init__(self, geometry: Geometry, *, fps: float, flash: float) -> None:
        self.geometry = geometry
        self.n = len(geometry.xs)
        self.clocks = [Clock() for _ in range(self.n)]
        self.step = step_ns(fps)
        self.flash = flash
        self.next = 0  # index of the next frame to draw
        self._reach = flash + max((d for row in geometry.delays for d in row), default=0.0)
        span = max(geometry.xs) - min(geometry.xs)
        self._wall = Marker("wall", 0, markers.CUBE,
                            position=((max(geometry.xs) + min(geometry.xs)) / 2, WALL / 2, 0.0),
                            scale=(span + 4 * BOB, WALL, 0.02), color=WALL_COLOR)

    def add_arcs(self, k: int, arcs: Sequence[Arc]) -> None:
        self.clocks[k].add_arcs(arcs)

    def add_kick(self, k: int, t: float) -> None:
        self.clocks[k].kicks.append(t)

    def ready_until(self, done: Sequence[bool]) -> float:
        """Sim time (s) up to which every frame can be drawn: what the motion of every clock
        not yet done covers; when all are done, where the latest motion ends."""
        going = [c.end for c, d in zip(self.clocks, done, strict=True) if not d]
        return min(going) if going else max(c.end for c in self.clocks)

    def frames(self, until: float, limit: int | None = None) -> Iterator[tuple[int, bytes]]:
        """(stamp ns, serialized MarkerArray) of each frame not yet drawn up to `until`."""
        last = last_frame(until, self.step)
        drawn = 0
        while self.next <= last and (limit is None or drawn < limit):
            t_ns = self.next * self.step
            yield t_ns, self.frame(t_ns)
            self.next += 1
            drawn += 1

    def frame(self, t_ns: int) -> bytes:
        t = t_ns / 1e9
        g = self.geometry
        qs = [c.angle(t) for c in self.clocks]
        bobs = [g.bob(k, q) for k, q in enumerate(qs)]
        rods = [p for k in range(self.n) for p in (g.pivot(k), bobs[k])]
        kicked = [bobs[k] for k in range(self.n) if self._kicked(k, t)]
        knocked = [g.pivot(i) for i in range(self.n) if self._knocked(i, t)]
        out = [
            self._wall,
            Marker("rods", 0, markers.LINE_LIST, scale=(ROD, 0.0, 0.0), color=ROD_COLOR,
                   points=rods),
            Marker("bobs", 0, markers.SPHERE_LIST, scale=(BOB, BOB, BOB), color=PALETTE[0],
                   points=bobs, colors=[clock_color(k) for k in range(self.n)]),
            _marks("kicks", kicked, 2.2 * BOB, KICK_COLOR),
            _marks("knocks", knocked, 1.2 * BOB, KNOCK_COLOR),
        ]
        self._forget(t)
        return markers.marker_array(t_ns, FRAME_ID, out)

    def _kicked(self, k: int, t: float) -> bool:
        return _flashing(self.clocks[k].kicks, t - self.flash, t)

    def _knocked(self, i: int, t: float) -> bool:
        d = self.geometry.delays[i]
        return any(_flashing(c.kicks, t - self.flash - d[j], t - d[j])
                   for j, c in enumerate(self.clocks) if j != i)

    def _forget(self, t: float) -> None:
        for c in self.clocks:
            while c.kicks and c.kicks[0] < t - self._reach:
                c.kicks.popleft()


def _flashing(kicks: deque[float], after: float, until: float) -> bool:
    """A kick in (after, until]: kicks come in time order, older ones are forgotten, so
    only the first few are looked at however many are queued ahead of the picture."""
    for s in kicks:
        if s > until:
            return False
        if s > after:
            return True
    return False


def _marks(ns: str, points: list[Point], size: float, color: Color) -> Marker:
    """Flashes at `points`; none: the marker is deleted, so nothing stale stays drawn."""
    return Marker(ns, 0, markers.SPHERE_LIST, scale=(size, size, size), color=color,
                  points=points, action=markers.ADD if points else markers.DELETE)
