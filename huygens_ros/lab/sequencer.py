"""Hands the analysis its inputs in simulated-time order, whatever order DDS kept.

Crossings come from the photogate and stops from the clocks, on different topics; a
stop must fall between the same two crossings live and in playback, or the summaries
would differ.  The photogate's status says how far it has processed every clock (its
mark) and how many crossings of each clock it has sent by then: once those have all
arrived, nothing stamped at or before the mark is still on its way.

The photogate's mark alone cannot place a stop: it learns of the stop from the clock's
status on its own subscription, and the gate's status may overtake the clock's status on
the way to the analyzer (different writers: DDS orders neither across the other).  So,
with `watch_stops`, nothing later than what the clock itself has shown is released: a
clock that kicked at t, or said it was running at t, has not stopped before t.  Once it
has stopped, finished or been lost, it holds nothing back.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterator, Sequence

CROSSING, STOP = 0, 1


class Sequencer:
    def __init__(self, n: int, *, gated: bool = True, watch_stops: bool = False) -> None:
        self.gated = gated
        # Per clock: the latest time it is known to have been running (inf: settled).
        self.running_at = [-math.inf if watch_stops else math.inf] * n
        self.received = [0] * n
        self.sent: list[int] | None = None  # crossings the photogate had sent per clock
        self.mark = -math.inf
        self.done = False
        self._short = 0  # clocks with fewer crossings in than the photogate had sent
        self._heap: list[tuple[float, int, int, int, str]] = []
        self._seq = 0

    def crossing(self, clock: int, t: float) -> None:
        self.received[clock] += 1
        sent = self.sent
        if sent is not None and clock < len(sent) and self.received[clock] == sent[clock]:
            self._short -= 1
        self._push(t, CROSSING, clock, "")

    def stop(self, clock: int, t: float, how: str) -> None:
        self._push(t, STOP, clock, how)

    def running(self, clock: int, t: float) -> None:
        """`clock` was still running at `t` (it kicked then, or said so)."""
        if t > self.running_at[clock]:
            self.running_at[clock] = t

    def settled(self, clock: int) -> None:
        """No stop of `clock` is still to come: it stopped, finished or was lost."""
        self.running_at[clock] = math.inf

    def gate(self, mark: float, sent: Sequence[int], *, done: bool) -> None:
        self.mark, self.sent, self.done = mark, list(sent), done
        self._short = sum(1 for r, c in zip(self.received, self.sent, strict=False) if r < c)

    def _push(self, t: float, kind: int, clock: int, how: str) -> None:
        # Ties: crossings before stops, then by clock; seq keeps the rest stable.
        self._seq += 1
        heapq.heappush(self._heap, (t, kind, clock, self._seq, how))

    def ready(self) -> Iterator[tuple[float, int, int, str]]:
        """(t, kind, clock, how) of every input that can no longer be overtaken."""
        # Called on every input: the cheap refusals first (nothing held, the earliest held
        # past the gate's mark, a crossing the gate sent still on its way).
        if not self._heap:
            return
        if not self.gated:
            limit = math.inf
        else:
            if self.sent is None or self._short or (
                    not self.done and self._heap[0][0] > self.mark):
                return
            limit = min(math.inf if self.done else self.mark, *self.running_at)
        while self._heap and self._heap[0][0] <= limit:
            t, kind, clock, _, how = heapq.heappop(self._heap)
            yield t, kind, clock, how

    @property
    def pending(self) -> int:
        return len(self._heap)
