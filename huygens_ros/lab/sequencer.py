"""Hands the analysis its inputs in simulated-time order, whatever order DDS kept.

Crossings come from the photogate and stops from the clocks, on different topics; a
stop must fall between the same two crossings live and in playback, or the summaries
would differ.  The photogate's status says how far it has processed every clock (its
mark) and how many crossings of each clock it has sent by then: once those have all
arrived, nothing stamped at or before the mark is still on its way.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterator, Sequence

CROSSING, STOP = 0, 1


class Sequencer:
    def __init__(self, n: int, *, gated: bool = True) -> None:
        self.gated = gated
        self.received = [0] * n
        self.sent: list[int] | None = None  # crossings the photogate had sent per clock
        self.mark = -math.inf
        self.done = False
        self._heap: list[tuple[float, int, int, int, str]] = []
        self._seq = 0

    def crossing(self, clock: int, t: float) -> None:
        self.received[clock] += 1
        self._push(t, CROSSING, clock, "")

    def stop(self, clock: int, t: float, how: str) -> None:
        self._push(t, STOP, clock, how)

    def gate(self, mark: float, sent: Sequence[int], *, done: bool) -> None:
        self.mark, self.sent, self.done = mark, list(sent), done

    def _push(self, t: float, kind: int, clock: int, how: str) -> None:
        # Ties: crossings before stops, then by clock; seq keeps the rest stable.
        self._seq += 1
        heapq.heappush(self._heap, (t, kind, clock, self._seq, how))

    def _complete(self) -> bool:
        if self.sent is None:
            return False
        return all(r >= s for r, s in zip(self.received, self.sent, strict=False))

    def ready(self) -> Iterator[tuple[float, int, int, str]]:
        """(t, kind, clock, how) of every input that can no longer be overtaken."""
        if not self.gated:
            limit = math.inf
        elif self._complete():
            limit = math.inf if self.done else self.mark
        else:
            return
        while self._heap and self._heap[0][0] <= limit:
            t, kind, clock, _, how = heapq.heappop(self._heap)
            yield t, kind, clock, how

    @property
    def pending(self) -> int:
        return len(self._heap)
