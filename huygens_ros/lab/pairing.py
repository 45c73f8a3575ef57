"""Each clock's crossings and running period, and the pairing of clock_1's k-th crossing
with another clock's k-th.

A clock's running period at crossing k is ``P_k = (t_k - t_{k-w}) / w`` with
``w = min(window, k)``.  A crossing much closer than a period to the last is a double
trigger and is dropped; one much later means missed beams, filled in with evenly spaced
crossings so that pair indices stay true.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, Literal, TypedDict

from huygens_ros.lab.plateaus import Plateaus
from huygens_ros.lab.sums import PeriodStats, json_num

__all__ = ["ClockTrack", "Pair", "Segment", "StopHow", "StopRecord"]

# A crossing this far from the running period is a double trigger or a missed beam.
_SPURIOUS = 0.5
_MISSED = 1.5

StopHow = Literal["stopped", "lost"]


class StopRecord(TypedDict):
    clock: str
    t: float
    periods: int
    crossings: int
    impacts: int
    last_crossing_t: float | None
    how: StopHow
    detected_by: Literal["node", "analyzer"]
    # Every clock running on: its segment indices (before, after) this stop.
    segments: dict[str, tuple[int, int]]


class Segment:
    """A clock's period statistics between two stops of other clocks."""

    __slots__ = ("k_start", "t_start", "running", "interval")

    def __init__(self, k_start: int, t_start: float, shift: float) -> None:
        self.k_start = k_start  # first crossing index that belongs to this segment
        self.t_start = t_start
        self.running = PeriodStats(shift)  # running averages whose window lies in the segment
        self.interval = PeriodStats(shift)  # single measured periods inside the segment

    def report(self) -> dict[str, Any]:
        return {
            "from_t": json_num(self.t_start),
            "running_period": self.running.report(),
            "single_period": self.interval.report(),
        }


class ClockTrack:
    """One clock's crossings (measured and filled in), impacts and running period."""

    __slots__ = (
        "name", "window", "ring", "k", "last_t", "period", "full", "measured",
        "interpolated", "spurious", "impacts", "last_impact", "last_seen", "first_t",
        "stop", "ignored", "pairs", "partners", "segments", "seg", "prev_real",
    )

    def __init__(self, name: str, window: int) -> None:
        self.name = name
        self.window = window
        self.ring = [0.0] * (window + 1)
        self.k = -1  # index of the last crossing (measured or interpolated)
        self.last_t = -math.inf
        self.period: float | None = None
        self.full = False  # the running period spans a whole window
        self.measured = 0
        self.interpolated = 0
        self.spurious = 0
        self.impacts = 0
        self.last_impact = -math.inf
        self.last_seen = -math.inf
        self.first_t = math.nan
        self.stop: StopRecord | None = None
        self.ignored = 0
        self.pairs: list[Pair] = []
        self.partners: list[ClockTrack] = []
        self.segments: list[Segment] = []
        self.seg: Segment | None = None
        self.prev_real = False

    def filled_in(self, t: float) -> list[float] | None:
        """The crossings missed before a measured one at t, or None if t is a double
        trigger (counted here)."""
        p = self.period
        if self.k >= 2 and p is not None:  # judged against an average of >= 2 periods
            dt = t - self.last_t
            if dt < _SPURIOUS * p:
                self.spurious += 1
                return None
            if dt > _MISSED * p:
                gap = round(dt / p)
                t0 = self.last_t
                self.interpolated += gap - 1
                return [t0 + dt * i / gap for i in range(1, gap)]
        elif t == self.last_t:
            self.spurious += 1
            return None
        return []

    def cross(self, t: float, real: bool) -> float | None:
        """The next crossing, at t (`real`: measured, not filled in); its running period."""
        k = self.k + 1
        self.k = k
        ring = self.ring
        w = self.window
        if k == 0:
            self.first_t = t
            self.seg = Segment(0, t, 0.0)
            self.segments.append(self.seg)
            period = None
            full = False
        else:
            if k > w:
                period = (t - ring[(k - w) % len(ring)]) / w
                full = True
            else:
                period = (t - ring[0]) / k
                full = k == w
            self._segment_stats(k, t, period, full, real)
        ring[k % len(ring)] = t
        self.prev_real = real
        self.last_t = t
        self.period = period
        self.full = full
        return period

    def _segment_stats(self, k: int, t: float, period: float, full: bool, real: bool) -> None:
        seg = self.seg
        assert seg is not None  # made at crossing 0
        if k == 1:
            seg.running.shift = seg.interval.shift = period
        if real and self.prev_real and k - 1 >= seg.k_start:
            seg.interval.add(t - self.last_t)
        if full and k - self.window >= seg.k_start:
            seg.running.add(period)

    def new_segment(self, t: float) -> tuple[int, int] | None:
        """Another clock stopped at t: a running clock's statistics start a new stretch.
        Returns (before, after) segment indices, None if it has none or is stopped."""
        if self.stop is not None or self.seg is None:
            return None
        before = len(self.segments) - 1
        shift = self.period if self.period is not None else 0.0
        self.seg = Segment(self.k + 1, t, shift)
        self.segments.append(self.seg)
        return before, before + 1


# An unpaired crossing: (t, running period, whether it spans a whole window).
_Unpaired = tuple[float, float | None, bool]
# A paired sample: pair index k; (t, running period, full) of the reference and the other.
Sample = tuple[int, float, float, bool, float, float, bool]


class Pair:
    """clock_1 (`ref`) and `other`: their k-th crossings paired, the delay, the lock."""

    __slots__ = (
        "name", "ref", "other", "q_ref", "q_oth", "active", "n", "k", "t", "d", "first_d",
        "p0", "lock", "stop",
    )

    def __init__(self, ref: ClockTrack, other: ClockTrack, lock: Plateaus) -> None:
        self.name = other.name
        self.ref = ref
        self.other = other
        self.q_ref: deque[_Unpaired] = deque()  # crossings of either side not yet paired
        self.q_oth: deque[_Unpaired] = deque()
        self.active = True
        self.n = 0  # delays computed
        self.k = -1
        self.t = math.nan
        self.d = math.nan
        self.first_d = math.nan
        self.p0: float | None = None  # the first mean period, the shift of period sums
        self.lock = lock
        self.stop: StopRecord | None = None

    def match(self, c: ClockTrack) -> Sample | None:
        """c (ref or other) just crossed: the sample it completes, if any."""
        mine, theirs = (self.q_ref, self.q_oth) if c is self.ref else (self.q_oth, self.q_ref)
        if not theirs:
            mine.append((c.last_t, c.period, c.full))
            return None
        t2, p2, f2 = theirs.popleft()
        p = c.period
        if p is None or p2 is None:
            return None
        if c is self.ref:
            return c.k, c.last_t, p, c.full, t2, p2, f2
        return c.k, t2, p2, f2, c.last_t, p, c.full

    def add(self, sample: Sample) -> tuple[float, bool | None]:
        """The delay of a paired sample (periods), and the lock state if it changed:

        ``D_k = (t_j,k - t_1,k) / T_k``, ``T_k = (P_1,k + P_j,k) / 2``.
        """
        k, t1, p1, f1, t2, p2, f2 = sample
        tm = 0.5 * (p1 + p2)
        d = (t2 - t1) / tm
        if self.p0 is None:
            self.first_d = d
            self.p0 = tm
        self.n += 1
        self.k, self.t, self.d = k, t1, d
        p0 = self.p0
        periods = (p1 - p0, p2 - p0, tm) if f1 and f2 else None
        return d, self.lock.add(k, t1, d, periods)

    def end(self, stop: StopRecord) -> bool:
        """One of the two stopped; returns whether that ended a plateau."""
        self.active = False
        self.stop = stop
        self.q_ref.clear()
        self.q_oth.clear()
        return self.lock.stop()
