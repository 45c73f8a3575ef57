"""Every clock of a run in one process, stepped as one exact wall.

A host that holds every clock (composition, nodes/clock_host.py) needs no protocol among
them: it takes their events in the core's order (:mod:`huygens_ros.sim.wall`: the
earliest of all kicks and knocks; at one instant kicks before knocks, then by clock
index), each through its own :class:`~huygens_ros.sim.lockstep.ClockProcess`, so each
clock's pendulum, impacts, motion and status are what they are when it runs alone.  A
clock's kick is handed to the others at once; a change of state (a stop, the run's end)
is handed to them as its status would be.  What the lockstep checks cost per event (every
peer's word) is not paid here.  :mod:`huygens_ros.sim.subwall_c` takes the same steps in C.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import dataclass, field

from huygens_ros.errors import ParameterError
from huygens_ros.sim.lockstep import ClockProcess, ClockState, Kick, Status
from huygens_ros.sim.motion import Arc
from huygens_ros.sim.pendulum import INF

_Key = tuple[float, int, int]  # (time, 0 kick / 1 knock, clock): the core's order


@dataclass
class Sent:
    """What one clock sends after a step of the sub-wall, in its own order."""

    kicks: list[Kick] = field(default_factory=list)
    motion: list[list[Arc]] = field(default_factory=list)
    status: Status | None = None
    moved: bool = False


class SubWall:
    """The clocks' processes (all of the run's, indexed 0..N-1), driven in one order."""

    def __init__(self, procs: Sequence[ClockProcess]) -> None:
        n = len(procs)
        if sorted(p.i for p in procs) != list(range(n)) or any(p.n != n for p in procs):
            raise ParameterError("sub-wall clocks", [p.i for p in procs],
                                 f"every clock of the run, 0..{procs[0].n - 1 if procs else 0}")
        self.procs = sorted(procs, key=lambda p: p.i)
        self.n = n
        # alpha[j][i] != 0: i's kick moves j (the others only count it).
        self._moves = [[j for j in range(n) if j != i and self.procs[j].alpha[i] != 0.0]
                       for i in range(n)]
        self._others = [[j for j in range(n) if j != i] for i in range(n)]
        self._key: list[_Key | None] = [None] * n
        self._heap: list[_Key] = []
        for p in self.procs:
            self._hand_state(p)  # what each has said at the start (who keeps /clock)
        for i in range(n):
            self._requeue(i)

    def _requeue(self, i: int) -> None:
        """Clock i's earliest event may have changed: queue it (stale entries are skipped)."""
        p = self.procs[i]
        if p.done:
            self._key[i] = None
            return
        t, is_kick, _ = p.next_event()
        key = (t, 0 if is_kick else 1, i)
        if key != self._key[i]:
            self._key[i] = key
            heapq.heappush(self._heap, key)

    def _earliest(self) -> _Key | None:
        heap, keys = self._heap, self._key
        while heap:
            key = heap[0]
            if keys[key[2]] == key:
                return key
            heapq.heappop(heap)
        return None

    @property
    def done(self) -> bool:
        return all(p.done for p in self.procs)

    def blocked_at(self) -> float:
        """Sim time of the next event (inf: none before the run's end is known)."""
        key = self._earliest()
        return INF if key is None else key[0]

    def step(self, *, horizon: float, kicks: int, quiet: bool = False) -> list[Sent]:
        """Take events in order while they come no later than `horizon` (flow control,
        pacing), until `kicks` kicks have been taken; then each clock's status if due
        (`quiet` as for a lone clock's step).  Returns what each clock sends, by index."""
        out = [Sent() for _ in range(self.n)]
        self.take_events(out, horizon=horizon, kicks=kicks)
        self.statuses(out, quiet=quiet)
        return out

    def take_events(self, out: list[Sent], *, horizon: float, kicks: int) -> None:
        """step's events, appended to `out` (a step another stepping began goes on here)."""
        procs = self.procs
        taken = 0
        while taken < kicks:
            key = self._earliest()
            if key is None:
                break
            t, kind, i = key
            end = procs[0].end
            if end is not None and t > end:
                self._finish_all(out)
                break
            if t == INF or t > horizon:
                break
            p = procs[i]
            sent = out[i]
            before = (p.state, p.end)
            n_kicks = len(sent.kicks)
            p.take(t, kind == 0, sent.kicks, sent.motion)
            sent.moved = True
            if len(sent.kicks) > n_kicks:
                taken += 1
                self._hand_kick(i, sent.kicks[-1].stamp)
            if (p.state, p.end) != before:
                self._hand_state(p)
            self._requeue(i)

    def statuses(self, out: list[Sent], *, quiet: bool) -> None:
        """step's statuses, due after the events in `out`."""
        for p, sent in zip(self.procs, out, strict=True):
            sent.status = p.status_due(sent.kicks, sent.moved, quiet=quiet)

    def requeue_all(self) -> None:
        """The clocks' states were set from outside (the compiled sub-wall): queue afresh."""
        self._key = [None] * self.n
        self._heap.clear()
        for i in range(self.n):
            self._requeue(i)

    def _hand_kick(self, i: int, stamp: int) -> None:
        procs, keys = self.procs, self._key
        for j in self._others[i]:
            procs[j].on_impact(i, stamp)
        for j in self._moves[i]:
            # The knock is j's earliest event only if it comes before j's queued one (a
            # kick at the same instant comes first): nothing else of j has changed.
            key = keys[j]
            if key is not None:
                tau = procs[j].pending[0][0]
                if tau < key[0]:
                    keys[j] = key = (tau, 1, j)
                    heapq.heappush(self._heap, key)

    def _hand_state(self, p: ClockProcess) -> None:
        """A stop or the run's end, handed over as the clock's status would carry it."""
        status = p.make_status()
        for j in self._others[p.i]:
            self.procs[j].on_status(status)

    def _finish_all(self, out: list[Sent]) -> None:
        for p, sent in zip(self.procs, out, strict=True):
            if p.state != ClockState.DONE:
                p.finish(sent.motion)
                sent.moved = True
            self._key[p.i] = None
        self._heap.clear()
