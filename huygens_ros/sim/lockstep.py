"""The lockstep protocol that lets N clock processes run the exact coupled model.

Each clock owns one pendulum and takes its own events in the order the whole-run core
uses (:mod:`huygens_ros.sim.wall`).  It may take an event at time e only when no knock it
has not yet heard can reach it before e.  Every clock publishes a status after each
batch of work:

    promise  a lower bound (ns, rounded up) on its next kick, given all it has heard:
             min(next kick, earliest knock queued but not yet applied); NEVER if none
    kicks    how many impacts it has published
    seen     how many impacts it has heard from each clock

Clock i trusts clock j's promise only if j has heard every impact that i has heard
(j.seen >= i.seen) and i has every impact j published (i.seen[j] == j.kicks).  Then
no unheard knock from j can reach i before promise_j + delay[i][j].  In a snapshot in
which all statuses agree, the earliest pending event of the whole wall is always safe
for its clock, so the graph never deadlocks.  Ties follow the core's order: kicks
before knocks, knocks by sender index.  Propagation delays must obey the triangle
inequality (they are travel times along the wall).

Most kicks need no status at all: an impact is itself a promise.  Between two kicks a
free pendulum turns its phase through 2pi at rate omega, less the noise rotation at pi
(capped at pi/2), so after a kick at t_j clock j cannot kick again before
t_j + lookahead_j unless a knock reaches it first, and every knock that could is either
an impact clock i has heard or one that would itself reach i in time (triangle
inequality).  Clock i thus bounds j's next kick from the impacts alone.  With the clocks
apart by more than a quarter period (a locked pair is near half a period) that bound
already lets each take its next kick, so a status is sent only when a peer probably
waits for it, when the clock's state changes, or when it has waited `quiet` wall time
with nothing arriving (which keeps every blocked snapshot moving, as above).

A clock that stops or finishes says so (it will never kick again) and drops out of the
others' checks; a clock whose process is known dead is dropped (:mod:`huygens_ros.ros.peers`
says when: a liveliness lapse alone only makes it suspect, and it is waited for).
This module is pure: the node only moves these values to and from messages.
"""

from __future__ import annotations

import heapq
import math
import struct
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from operator import ge

from huygens_ros.errors import ParameterError
from huygens_ros.sim.motion import Arc
from huygens_ros.sim.params import ClockParams
from huygens_ros.sim.pendulum import INF, NOISE_CAP, TWO_PI, Pendulum, clock_rng, common_rng
from huygens_ros.sim.wall import arrival_time, stamp_ns

NEVER = -1
NO_END = -1
STATUS_HEAD = 8  # index, promise, kicks, state, end bits, motion, time, lookahead; seen[N]
# Kick times are floats carried as ns; bounds keep this much in hand for their rounding.
_MARGIN_NS = 1000
_RECENT = 8  # impacts remembered per clock for the implicit promises


class ClockState(IntEnum):
    """A clock's state as its status carries it (the integers are the wire's)."""

    RUNNING = 0
    STOPPED = 1  # reached stop_at_period: it never kicks again, its simulation runs on
    DONE = 2  # its run is over: nothing more will come from it


def float_bits(x: float) -> int:
    bits: int = struct.unpack("<q", struct.pack("<d", x))[0]
    return bits


def bits_float(b: int) -> float:
    x: float = struct.unpack("<d", struct.pack("<q", b))[0]
    return x


@dataclass(frozen=True, slots=True)
class Status:
    index: int
    promise: int
    kicks: int
    state: ClockState
    end_bits: int
    motion: int
    time: int  # ns: where the clock's own simulation stands
    seen: tuple[int, ...]
    lookahead: int = 0  # ns: no two kicks of a free swing come closer (0: no promise)

    def encode(self) -> list[int]:
        return [self.index, self.promise, self.kicks, int(self.state), self.end_bits,
                self.motion, self.time, self.lookahead, *self.seen]

    @classmethod
    def decode(cls, data: Sequence[int], n: int) -> Status:
        if len(data) != STATUS_HEAD + n:
            raise ValueError(
                f"lockstep status has {len(data)} numbers, expected {STATUS_HEAD + n}")
        d = [int(x) for x in data]
        return cls(d[0], d[1], d[2], clock_state(d[3]), d[4], d[5], d[6],
                   tuple(d[STATUS_HEAD:]), d[7])

    @property
    def end(self) -> float | None:
        return None if self.end_bits == NO_END else bits_float(self.end_bits)


def clock_state(value: int) -> ClockState:
    """The state a status's number names; ValueError for a number no clock sends."""
    try:
        return ClockState(value)
    except ValueError:
        states = ", ".join(f"{s.value} ({s.name.lower()})" for s in ClockState)
        raise ValueError(f"state {value} is not one of {states}") from None


@dataclass(frozen=True, slots=True)
class Kick:
    stamp: int  # ns
    t: float
    leader: bool  # this clock keeps /clock


def check_delays(delay: Sequence[Sequence[float]]) -> None:
    """Lockstep's promises assume no knock can take a shortcut through a third clock."""
    n = len(delay)
    for i in range(n):
        for j in range(n):
            for k in range(n):
                if delay[i][j] > delay[i][k] + delay[k][j] + 1e-15:
                    raise ParameterError(
                        "delay", [list(r) for r in delay],
                        f"a travel time: delay[{i}][{j}] <= delay[{i}][{k}] + delay[{k}][{j}]",
                    )


class ClockProcess:
    """One clock's side of the protocol: feed it what arrives, ask it what to send."""

    def __init__(
        self,
        index: int,
        n: int,
        params: ClockParams,
        *,
        alpha: Sequence[float],
        delay: Sequence[float],
        seed: int = 0,
        periods: int = 0,
        reference_period: float = 0.0,
        motion: bool = True,
        motion_every: int = 1,
        wall_delay: Sequence[Sequence[float]] | None = None,
    ) -> None:
        if not 0 <= index < n:
            raise ParameterError("index", index, f"0 <= index < {n}")
        self.i, self.n, self.params = index, n, params
        self.alpha = [float(a) for a in alpha]  # alpha[j]: j's kick changes my velocity by -a
        self.delay = [float(d) for d in delay]  # delay[j]: travel time from j to me
        self.pendulum = Pendulum(params, rng=clock_rng(seed, index), common=common_rng(seed))
        self.periods = int(periods)
        self.reference_period = float(reference_period)
        self.pending: list[tuple[float, int, float]] = []
        self.seen = [0] * n
        self.last_kick = [-INF] * n  # stamp of the latest impact heard from each clock
        self.status: list[Status | None] = [None] * n
        self.gone = [False] * n
        self.state = ClockState.RUNNING
        self.end: float | None = None
        self.motion_count = 0
        self._arcs: list[Arc] | None = [] if motion else None
        self.motion_every = int(motion_every)  # kicks per motion message
        self._unsent_kicks = 0
        self._dirty = True
        self.horizon = INF  # flow control / pacing: events later than this wait
        # Implicit promises need every travel time (wall_delay[a][b]: from b to a); without
        # them a status follows every step, as the explicit protocol alone requires.
        self.wall_delay = None if wall_delay is None else [
            [float(d) for d in row] for row in wall_delay]
        free = (TWO_PI - NOISE_CAP if self.pendulum.noisy else TWO_PI) / params.omega
        self.lookahead = max(0, math.floor(free * 1e9) - _MARGIN_NS)
        self.recent: list[deque[int]] = [deque(maxlen=_RECENT) for _ in range(n)]
        self.forgotten = [-1] * n  # latest stamp pushed out of recent[k]
        self._urgent = True  # a state change the peers must hear at once
        self._last_promise = NEVER
        # Peers in this process (composition) are handed every status in process, so none
        # of them is a reason to send one on the wire.
        self.local = [False] * n
        self._version = 0  # counts what changes the bounds (see _changed)
        self._cached = -1
        self._bounds: list[float | None] = []
        self._least_bound: float | None = None
        self._end_floor: float | None = None
        self._implicits: list[float | None] = []
        self._limit: float | None = None
        # Whose word the last step stopped for (-1: none, or only the horizon or the run's
        # end), and at which event: a host of several clocks steps this one again when
        # that clock moves, or when a knock comes before that event.
        self.waiting_on = -1
        self.waiting_at = INF

    # -- what arrives ----------------------------------------------------------------------
    def on_impact(self, sender: int, stamp: int) -> None:
        if sender == self.i or self.gone[sender]:
            return
        self._changed()
        self.seen[sender] += 1
        self.last_kick[sender] = stamp / 1e9
        self._remember(sender, stamp)
        if self.alpha[sender] != 0.0:
            heapq.heappush(
                self.pending,
                (arrival_time(stamp, self.delay[sender]), sender, -self.alpha[sender]),
            )
        self._dirty = True

    def on_status(self, status: Status) -> None:
        if status.index == self.i or self.gone[status.index]:
            return
        self._changed_word(status.index)
        self.status[status.index] = status
        if status.index == 0 and status.end is not None and self.end is None:
            self.end = status.end
            self._dirty = True

    def on_lost(self, sender: int) -> None:
        """A peer is dead (see peers): run on without it, as the rig's clock 1 did.

        Its impacts from then on are not heard, so if it was not dead after all the run is
        no longer the exact model's; the node must say so."""
        if sender == self.i or self.gone[sender]:
            return
        self._changed()
        self.gone[sender] = True
        if sender == 0 and self.end is None and self.periods:
            self.end = self.periods * self.reference_period
        self._dirty = True

    # -- readiness -------------------------------------------------------------------------
    @property
    def ready(self) -> bool:
        """All peers have spoken once (or are gone): the run can start."""
        pairs = zip(self.status, self.gone, strict=True)
        return all(s is not None or g for j, (s, g) in enumerate(pairs) if j != self.i)

    @property
    def done(self) -> bool:
        return self.state == ClockState.DONE

    def leads_at(self, t: float) -> bool:
        """Whether this clock's kick at t ticks /clock.

        The lowest-numbered clock that has not stopped keeps /clock; when it stops (or
        dies) the next one takes over, from after the last tick it could have sent, so
        /clock never goes back.  A clock that merely finished the run hands nothing over.
        """
        if self.state != ClockState.RUNNING:
            return False
        floor = -INF
        for j in range(self.i):
            s = self.status[j]
            if not (self.gone[j] or (s is not None and s.state == ClockState.STOPPED)):
                return False
            if s is not None and self.seen[j] < s.kicks:
                return False  # its last ticks are still on their way
            floor = max(floor, self.last_kick[j])
        return t > floor

    def _remember(self, k: int, stamp: int) -> None:
        r = self.recent[k]
        if len(r) == r.maxlen:
            self.forgotten[k] = r[0]
        r.append(stamp)

    # -- safety ----------------------------------------------------------------------------
    def _next_kick_floor(self, j: int) -> float:
        """A lower bound on j's next kick from the impacts heard alone (-inf: none).

        After its last kick t_j, j turns freely for at least lookahead_j unless a knock
        arrives; a knock from an impact I have heard is taken into account here, and one
        from an impact I have not heard would itself reach me in time to be waited for.
        """
        if self.wall_delay is None:
            return -INF
        s = self.status[j]
        r = self.recent[j]
        if s is None or s.lookahead <= 0 or not r:
            return -INF
        tj = r[-1]
        floor = (tj + s.lookahead) / 1e9
        after = (tj - 1) / 1e9  # the kick itself came at most 1 ns before its stamp
        return _knocks_first(floor, after, self.wall_delay[j], self.recent, self.forgotten, j)

    def _implicit(self, j: int) -> float:
        """Earliest arrival here of j's next kick, from the impacts alone."""
        floor = self._next_kick_floor(j)
        return floor if floor == -INF else floor + self.delay[j]

    def _bound(self, j: int) -> float:
        """Earliest time an impact from j that I have not heard could reach me."""
        if self.gone[j]:
            return INF
        s = self.status[j]
        if s is None or self.seen[j] != s.kicks:
            return -INF
        if s.state != ClockState.RUNNING:
            return INF
        seen, mine = s.seen, self.seen
        # j's own count is s.kicks, checked above: every other count at least mine.
        if not (all(map(ge, seen[:j], mine[:j])) and all(map(ge, seen[j + 1:], mine[j + 1:]))):
            return -INF
        return INF if s.promise == NEVER else arrival_time(s.promise, self.delay[j])

    # What the checks below draw from is only what has arrived and my own kicks: between
    # two of those (every `_changed`) the bounds are the same, so they are drawn once.
    def _changed(self) -> None:
        self._version += 1

    def _changed_word(self, j: int) -> None:
        """Only j's status changed: only what is drawn from it is drawn again."""
        if self._cached != self._version:
            return  # everything is drawn again anyway
        self._bounds[j] = None
        self._implicits[j] = None  # its lookahead
        self._least_bound = self._end_floor = None
        if j == 0:
            self._limit = None

    def _refresh(self) -> None:
        if self._cached == self._version:
            return
        self._cached = self._version
        self._bounds = [None] * self.n
        self._implicits = [None] * self.n
        self._limit = None
        self._least_bound = None
        self._end_floor = None

    def _least(self) -> float:
        """The earliest of the peers' words: an event before it needs no more checks."""
        if self._least_bound is None:
            self._least_bound = min(
                (self._bound_now(j) for j in range(self.n) if j != self.i), default=INF)
        return self._least_bound

    def _least_end(self) -> float:
        """The earliest arrival at clock 0 by the others' words (see _before_the_end)."""
        if self._end_floor is None:
            delay, to_0 = self.delay, self.wall_delay[0] if self.wall_delay is not None else None
            self._end_floor = min(
                (self._bound_now(m) - delay[m] + (to_0[m] if to_0 is not None else 0.0)
                 for m in range(1, self.n) if m != self.i), default=INF)
        return self._end_floor

    def _bound_now(self, j: int) -> float:
        got = self._bounds[j]
        if got is None:
            got = self._bounds[j] = self._bound(j)
        return got

    def _implicit_now(self, j: int) -> float:
        got = self._implicits[j]
        if got is None:
            got = self._implicits[j] = self._implicit(j)
        return got

    def _safe(self, t: float, kick: bool, sender: int) -> bool:
        self._refresh()
        if self.end is None and self.periods and self.i != 0 and not self.gone[0]:
            # The run may end at clock 0's next kick; with delays its word of that comes
            # late, so never go past it undelayed.
            if not self._before_the_end(t):
                return False
        if t < self._least():
            return True  # every peer's word is later than t
        # Every clock counts, coupled to me or not: it can knock one that knocks me.
        for j in range(self.n):
            if j != self.i:
                b = self._bound_now(j)
                if b < t or (b == t and not kick and j < sender):
                    if self._implicit_now(j) <= t:
                        self.waiting_on = j
                        return False
        return True

    def _end_limit(self) -> float:
        """Clock 0's next kick comes no earlier than this, by its word or its impacts."""
        if self._limit is not None:
            return self._limit
        s0 = self.status[0]
        limit = -INF
        if s0 is None:
            self._limit = limit
            return limit
        if s0.promise != NEVER and all(map(ge, s0.seen[1:], self.seen[1:])):
            limit = s0.promise / 1e9
        if self.seen[0] < self.periods and self.reference_period > 0.0:
            # Its last kick ends the run, and so may a stop (at periods * reference).
            limit = max(limit, min(self._next_kick_floor(0),
                                   self.periods * self.reference_period))
        self._limit = limit
        return limit

    def _before_the_end(self, t: float) -> bool:
        """Whether clock 0's next kick (which may end the run) surely comes at t or later.

        Its promise counts only if it had heard every impact I have; the bound from the
        impacts covers those I have heard; an impact of a third clock I have not heard
        cannot reach clock 0 before that clock's next kick plus its travel to clock 0.
        """
        if self.status[0] is None or t > self._end_limit():
            self.waiting_on = 0
            return False
        if t <= self._least_end():
            return True  # every clock's word alone is late enough
        for m in range(1, self.n):
            if m == self.i:
                continue
            to_0 = self.wall_delay[0][m] if self.wall_delay is not None else 0.0
            b = self._bound_now(m)
            if b - self.delay[m] + to_0 >= t:
                continue  # its word alone is late enough (the impacts can only add)
            arrival = max(b, self._implicit_now(m))  # of its next kick, here
            if arrival - self.delay[m] + to_0 < t:
                self.waiting_on = m
                return False
        return True

    def _promise(self) -> int:
        if self.state != ClockState.RUNNING:
            return NEVER
        k = self.pendulum.next_kick_time()
        if self.pending and self.pending[0][0] < k:
            # A knock changes velocity, not position: no kick can come at its very instant,
            # so the bound is strictly later.  Equal bounds would make clocks knocked at
            # one instant wait on each other for ever.
            return stamp_ns(self.pending[0][0]) + 1
        return NEVER if k == INF else stamp_ns(k)

    # -- the work --------------------------------------------------------------------------
    def step(self, *, quiet: bool = False) -> tuple[list[Kick], list[list[Arc]], Status | None]:
        """Take every event that is safe now.

        Returns the kicks to publish (in order), the motion messages, and a status if one
        is due (None otherwise).  `quiet`: nothing has arrived for a while, so send the
        status if anything changed since the last one, needed or not.
        """
        kicks: list[Kick] = []
        motion: list[list[Arc]] = []
        moved = False
        self.waiting_on = -1
        while self.state != ClockState.DONE:
            t, is_kick, sender = self.next_event()
            end = self.end
            if end is not None and t > end:
                # The core takes every event at or before the end: a knock not yet heard
                # may still land by then (on a stopped clock too).
                if not self._safe(end, False, self.n):
                    self.waiting_at = end
                    break
                self._finish(end, motion)
                break
            if t == INF or t > self.horizon:
                break
            if not self._safe(t, is_kick, sender):
                self.waiting_at = t
                break
            self.take(t, is_kick, kicks, motion)
            moved = True
        return kicks, motion, self.status_due(kicks, moved, quiet=quiet)

    def next_event(self) -> tuple[float, bool, int]:
        """(time, whether a kick, sender of the knock or -1) of my earliest event: kicks
        before knocks at one instant, knocks by sender (the core's order)."""
        k = self.pendulum.next_kick_time() if self.state == ClockState.RUNNING else INF
        if self.pending:
            tau, sender = self.pending[0][0], self.pending[0][1]
            if tau < k:
                return tau, False, sender
        return k, True, -1

    def take(self, t: float, is_kick: bool, kicks: list[Kick], motion: list[list[Arc]]) -> None:
        """Take my earliest event (at t), appending what it sends to `kicks` and `motion`;
        whether it is safe is the caller's to know."""
        p = self.pendulum
        if is_kick:
            self._record(t)
            p.kick()
            kicks.append(Kick(stamp_ns(t), t, self.leads_at(t)))
            self._remember(self.i, kicks[-1].stamp)
            self._after_kick(t)
            self._changed()
            self._unsent_kicks += 1
            if self._unsent_kicks >= self.motion_every or self.state != ClockState.RUNNING:
                self._flush(motion)
        else:
            _, _, dv = heapq.heappop(self.pending)
            self._record(t)
            p.impulse(t, dv)
            if self.state != ClockState.RUNNING:
                self._flush(motion)
        if self.i == 0 and self.periods and self.end is None and self._quiet():
            # At rest by friction with nothing on its way: the core ends the run so too.
            self.end = self.periods * self.reference_period
            self._urgent = True
        self._dirty = True

    def finish(self, motion: list[list[Arc]]) -> None:
        """The run's end has come (no event of mine is left at or before it)."""
        assert self.end is not None
        self._finish(self.end, motion)

    def status_due(self, kicks: list[Kick], moved: bool, *, quiet: bool) -> Status | None:
        """The status to send after a step that sent `kicks` (and `moved`, took any event),
        or None if none is due (see step)."""
        if not (self._dirty and (quiet or self._status_due(kicks, moved))):
            return None
        status = self.make_status()
        self._dirty = self._urgent = False
        self._last_promise = status.promise
        return status

    def _status_due(self, kicks: list[Kick], moved: bool) -> bool:
        if self._urgent:
            return True
        if self.wall_delay is None:  # explicit protocol only: every change is news
            return bool(kicks or moved) or not self.status_in_flight()
        promise = self._promise()
        if promise == self._last_promise:
            return False
        mine = self._next_kick_floor_mine()
        if promise != NEVER and promise / 1e9 <= mine:
            return False  # the impacts already say as much
        # A peer waits on me if its next kick (about one of my periods after its last)
        # lies beyond what my impacts promise it; a tenth of a period in hand.
        slack = 0.1 * self.params.period
        for j in range(self.n):
            s = self.status[j]
            if (j == self.i or self.gone[j] or self.local[j] or s is None
                    or s.state != ClockState.RUNNING):
                continue
            if not self.recent[j] or self.recent[j][-1] / 1e9 + self.params.period + slack \
                    >= mine + self.delay[j]:
                return True
        return False

    def _next_kick_floor_mine(self) -> float:
        """What my peers can work out about my next kick from my impacts (as above)."""
        r = self.recent[self.i]
        if not r:
            return -INF
        tj = r[-1]
        return _knocks_first((tj + self.lookahead) / 1e9, (tj - 1) / 1e9, self.delay,
                             self.recent, self.forgotten, self.i)

    def status_in_flight(self) -> bool:
        """A peer's impact came before its status: that status is on its way, and my
        answer can wait for it (it saves a status message per kick)."""
        return any(not self.gone[j] and s is not None and self.seen[j] > s.kicks
                   for j, s in enumerate(self.status))

    def _quiet(self) -> bool:
        return self.pendulum.next_kick_time() == INF and not self.pending

    def _after_kick(self, t: float) -> None:
        self.seen[self.i] += 1
        n_kicks = self.seen[self.i]
        stop = self.params.stop_at_period
        if stop and n_kicks == stop:
            (self.pendulum.hold if self.params.stop_mode == "hold" else self.pendulum.run_down)()
            self.state = ClockState.STOPPED
            self._urgent = True
            if self.i == 0 and self.periods and n_kicks < self.periods:
                self.end = self.periods * self.reference_period
        if self.i == 0 and self.periods and n_kicks == self.periods and self.end is None:
            self.end = t
            self._urgent = True

    def _record(self, t: float) -> None:
        if self._arcs is not None:
            self._arcs.extend(self.pendulum.arcs_to(t))

    def _flush(self, motion: list[list[Arc]]) -> None:
        self._unsent_kicks = 0
        if self._arcs:
            motion.append(self._arcs)
            self.motion_count += 1
            self._arcs = []

    def _finish(self, end: float, motion: list[list[Arc]]) -> None:
        if end > self.pendulum.t:
            self._record(end)
        self._flush(motion)
        self.state = ClockState.DONE
        self._dirty = self._urgent = True

    def make_status(self) -> Status:
        end_bits = NO_END if self.end is None or self.i != 0 else float_bits(self.end)
        look = self.lookahead if self.wall_delay is not None else 0
        return Status(self.i, self._promise(), self.seen[self.i], self.state, end_bits,
                      self.motion_count, stamp_ns(self.pendulum.t), tuple(self.seen), look)



def _knocks_first(floor: float, after: float, delay: Sequence[float],
                  recent: Sequence[deque[int]], forgotten: Sequence[int], j: int) -> float:
    """`floor`, or earlier if a remembered impact reaches clock j at or after `after`.

    delay[k]: travel time from k to j.  The earliest such knock is the one that counts;
    -inf if it may have been forgotten.
    """
    for k, r in enumerate(recent):
        if k == j or not r:
            continue
        d = delay[k]
        first = INF
        for stamp in reversed(r):  # newest first: the impacts that matter are the latest
            a = stamp / 1e9 + d
            if a < after:
                break
            first = a
        else:
            if forgotten[k] >= 0 and forgotten[k] / 1e9 + d >= after:
                return -INF  # the knock that bounds it is no longer remembered
        if first - _MARGIN_NS / 1e9 < floor:
            floor = first - _MARGIN_NS / 1e9
    return floor
