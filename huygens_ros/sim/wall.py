"""N pendulum clocks on one wall: the exact coupled run, in one process.

Each kick of clock j at time t is stamped with t rounded *up* to the nanosecond (the
resolution of ROS time, so that a std_msgs/Header carries it exactly) and reaches
clock i at ``stamp + delay[i][j]``, where it changes i's velocity by -alpha[i][j].

Order of events, the same here and in the ROS graph (see :mod:`huygens_ros.sim.lockstep`):
each clock takes its own events in order of (time, kicks before impulses, sender
index).  Events of different clocks at one instant commute, because a kick reaches
the others no earlier than its own time.  So the run is one well-defined sequence of
floating-point operations per clock, whatever the process layout: bit-identical.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from huygens_ros.errors import ParameterError
from huygens_ros.sim.params import ClockParams, WallParams
from huygens_ros.sim.pendulum import INF, Pendulum, clock_rng, common_rng


def stamp_ns(t: float) -> int:
    """Kick time rounded up to the nanosecond (never earlier than the kick)."""
    ns = math.ceil(t * 1e9)
    while ns / 1e9 < t:
        ns += 1
    return ns


def arrival_time(stamp: int, delay: float) -> float:
    """When an impact stamped `stamp` (ns) reaches a clock `delay` seconds away."""
    return stamp / 1e9 + delay


def end_time_fallback(clock: ClockParams, periods: int) -> float:
    """End of a run whose first clock stopped before completing `periods`."""
    return periods * clock.period


@dataclass
class Run:
    """What a whole run produced."""

    kicks: list[np.ndarray]  # kick times of each clock (s)
    impacts: list[tuple[int, int]]  # (stamp_ns, clock index) in the order they happened
    phase: np.ndarray  # unwrapped phases of all clocks at clock 0's kicks, shape (n, N)
    end_time: float
    stopped: list[float] = field(default_factory=list)  # stop time of each clock (inf: ran on)

    @property
    def phase_difference(self) -> np.ndarray:
        """phi = Phi_2 - Phi_1 (paper's sign) at clock 1's kicks, for the first pair."""
        phi: np.ndarray = self.phase[:, 1] - self.phase[:, 0]
        return phi

    @property
    def delay_periods(self) -> np.ndarray:
        """How many periods clock 2 lags clock 1: (Phi_1 - Phi_2) / 2pi."""
        return -self.phase_difference / (2.0 * math.pi)


class Wall:
    """The coupled clocks, advanced event by event."""

    def __init__(
        self, clocks: Sequence[ClockParams], wall: WallParams, *, seed: int = 0
    ) -> None:
        if len(clocks) < 2:
            raise ParameterError("clocks", len(clocks), ">= 2")
        if wall.size != len(clocks):
            raise ParameterError("alpha", wall.alpha.shape, f"{len(clocks)} x {len(clocks)}")
        if int(seed) != seed or seed < 0:
            raise ParameterError("seed", seed, "an integer >= 0")
        self.params = list(clocks)
        self.wall = wall
        self.pendulums = [Pendulum(p, rng=clock_rng(seed, i), common=common_rng(seed))
                          for i, p in enumerate(clocks)]
        self.pending: list[list[tuple[float, int, float]]] = [[] for _ in clocks]
        self.next_kick = [p.next_kick_time() for p in self.pendulums]
        self.kick_count = [0] * len(clocks)
        self.stopped = [INF] * len(clocks)
        # Plain floats: numpy scalars would leak into the pendulums' arithmetic.
        self._alpha: list[list[float]] = wall.alpha.tolist()
        self._delay: list[list[float]] = wall.delay.tolist()

    def _next_event(self) -> tuple[float, int, int]:
        """(time, kind, clock) of the earliest event; kind 0 = kick, 1 = impulse."""
        best = (INF, 2, -1)
        for i, k in enumerate(self.next_kick):
            if (k, 0, i) < best:
                best = (k, 0, i)
            q = self.pending[i]
            if q and (q[0][0], 1, i) < best:
                best = (q[0][0], 1, i)
        return best

    def _kick(self, i: int) -> float:
        p = self.pendulums[i]
        t = p.kick()
        self.kick_count[i] += 1
        stamp = stamp_ns(t)
        alpha, delay = self._alpha, self._delay
        for j in range(len(self.pendulums)):
            if j != i and alpha[j][i] != 0.0:
                arrival = arrival_time(stamp, delay[j][i])
                heapq.heappush(self.pending[j], (arrival, i, -alpha[j][i]))
        stop = self.params[i].stop_at_period
        if stop and self.kick_count[i] == stop:
            p.hold() if self.params[i].stop_mode == "hold" else p.run_down()
            self.stopped[i] = t
        self.next_kick[i] = p.next_kick_time()
        return t

    def _impulse(self, i: int) -> None:
        t, _, dv = heapq.heappop(self.pending[i])
        p = self.pendulums[i]
        p.impulse(t, dv)
        self.next_kick[i] = p.next_kick_time()

    def _first_clock_quiet(self) -> bool:
        """Clock 0 will not kick again on its own: stopped, or at rest by friction."""
        return self.stopped[0] < INF or (self.next_kick[0] == INF and not self.pending[0])

    def run(
        self,
        *,
        periods: int | None = None,
        until: float | None = None,
        on_kick: Callable[[int, float], None] | None = None,
    ) -> Run:
        """Run until clock 0 completes `periods` kicks (or until sim time `until`).

        Every event at or before the end time is taken, so the run ends in the same
        state as the ROS graph's.
        """
        if periods is None and until is None:
            raise ParameterError("periods", None, "given (or 'until')")
        if periods is not None and (int(periods) != periods or periods < 1):
            raise ParameterError("periods", periods, "an integer >= 1")
        if until is not None and not (until > 0.0 and math.isfinite(until)):
            raise ParameterError("until", until, "a finite time > 0 s")
        n = len(self.pendulums)
        kicks: list[list[float]] = [[] for _ in range(n)]
        impacts: list[tuple[int, int]] = []
        phases: list[list[float]] = []
        end = until if until is not None else INF
        while True:
            t, kind, i = self._next_event()
            if t > end or t == INF:
                break
            if kind == 1:
                self._impulse(i)
                if i == 0 and periods is not None and end == INF and self._first_clock_quiet():
                    end = end_time_fallback(self.params[0], periods)
                continue
            t = self._kick(i)
            kicks[i].append(t)
            impacts.append((stamp_ns(t), i))
            if on_kick is not None:
                on_kick(i, t)
            if i == 0:
                phases.append([p.phase_at(t) for p in self.pendulums])
                if periods is not None and self.kick_count[0] == periods:
                    end = min(end, t)
            if periods is not None and end == INF and self._first_clock_quiet():
                end = end_time_fallback(self.params[0], periods)
        return Run(
            kicks=[np.array(k) for k in kicks],
            impacts=impacts,
            phase=np.array(phases).reshape(-1, n),
            end_time=end,
            stopped=list(self.stopped),
        )


def simulate(
    clocks: Sequence[ClockParams],
    wall: WallParams,
    *,
    periods: int | None = None,
    until: float | None = None,
    seed: int = 0,
) -> Run:
    """Whole-run convenience: build the wall and run it."""
    return Wall(clocks, wall, seed=seed).run(periods=periods, until=until)
