"""The sub-wall's clocks as the kernel's arrays (``_kernel.c``, hk_sub_*), both ways.

In a sub-wall every clock hears every kick at once, so what each has heard of clock j (its
count, its recent stamps, its last kick, the status it last handed over) is one value for
all of them: the kernel keeps it once, and :func:`unsupported` checks that it is so.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from huygens_ros.sim.lockstep import _RECENT, ClockProcess, ClockState, Status
from huygens_ros.sim.motion import Arc

PD, PI, HS = 7, 16, 7  # the kernel's SW_PD, SW_PI, SW_HS: fields per clock
# The kernel's stamps are int64 ns: with every event before 8e9 s (it checks), a promise
# (the next kick, at most about a period on, or a knock's arrival) stays inside them.
MAX_SPAN = 1e8  # s: the longest period and delay it takes
STATES = list(ClockState)


def arcs_of(flat: Sequence[float]) -> list[Arc]:
    """Arcs from their fields end to end."""
    it = iter(flat)
    return list(zip(it, it, it, it, it, it, strict=False))  # whole arcs: 6 fields each


def unsupported(procs: Sequence[ClockProcess]) -> str | None:
    """Why the kernel cannot step these clocks (their lockstep state as SubWall leaves
    it), or None if it can."""
    n = len(procs)
    for p in procs:
        if not all(p.local[j] for j in range(n) if j != p.i):
            # Its status rule would weigh its peers elsewhere (ClockProcess._status_due).
            return f"clock {p.i} has peers in other processes"
        if any(p.gone):
            return f"clock {p.i} ran on without a peer"
        if p.pendulum.trace is not None:
            return f"clock {p.i} traces its pendulum"  # every event's state, in Python
        if p.params.period > MAX_SPAN or max(p.delay) > MAX_SPAN:
            return f"clock {p.i}'s period or delays exceed {MAX_SPAN:g} s"
        if p.status[p.i] is not None or any(p.status[j] is None for j in range(n) if j != p.i):
            return f"clock {p.i} has not had every other clock's state"
    first, second = procs[0], procs[1]
    for p in procs:
        if (p.seen != first.seen or [list(r) for r in p.recent] != [list(r) for r in first.recent]
                or p.forgotten != first.forgotten):
            return f"clock {p.i} has not heard what clock 0 has"
        for j in range(n):
            other = first if j != 0 else second
            if j != p.i and (p.last_kick[j] != other.last_kick[j]
                             or p.status[j] != other.status[j]):
                return f"clock {p.i} has not heard clock {j} as the others have"
    return None


@dataclass
class Arrays:
    """The kernel's state layout (hk_sub_set / hk_sub_get)."""

    pd: np.ndarray  # n x PD
    pi: np.ndarray  # n x PI
    recent: np.ndarray  # n x _RECENT
    hs: np.ndarray  # n x HS
    hs_seen: np.ndarray  # n x n
    heap_n: np.ndarray
    heaps: np.ndarray  # (t, sender, dv) per knock
    acc_n: np.ndarray
    arcs: np.ndarray  # 6 per arc

    @classmethod
    def empty(cls, n: int, heap_n: np.ndarray, acc_n: np.ndarray) -> Arrays:
        return cls(np.zeros((n, PD)), np.zeros((n, PI), dtype=np.int64),
                   np.zeros((n, _RECENT), dtype=np.int64), np.zeros((n, HS), dtype=np.int64),
                   np.zeros((n, n), dtype=np.int64), heap_n, np.zeros(3 * int(heap_n.sum())),
                   acc_n, np.zeros(6 * int(acc_n.sum())))


def constants(procs: Sequence[ClockProcess]) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                      np.ndarray]:
    """(cd, ci, alpha, delay) for hk_sub_new."""
    cd = np.array([[q.omega, q.mu, q.h, q.c, q.loss, q.sigma, q.sigma_c]
                   for q in (p.pendulum for p in procs)])
    ci = np.array([[p.params.stop_at_period, int(p.params.stop_mode == "run_down"),
                    int(p._arcs is not None), p.motion_every, int(p.wall_delay is None),
                    p.make_status().lookahead] for p in procs], dtype=np.int64)
    # [receiver][sender], as the core's WallParams.
    alpha = np.array([p.alpha for p in procs], dtype=float)
    delay = np.array([p.delay for p in procs], dtype=float)
    return cd, ci, alpha, delay


def _handed(procs: Sequence[ClockProcess], j: int) -> Status:
    s = procs[1 if j == 0 else 0].status[j]
    assert s is not None  # unsupported() says so
    return s


def arrays_of(procs: Sequence[ClockProcess]) -> Arrays:
    """The clocks' state, for hk_sub_set."""
    n = len(procs)
    first = procs[0]
    heap_n = np.array([len(p.pending) for p in procs], dtype=np.int64)
    acc_n = np.array([len(p._arcs or ()) for p in procs], dtype=np.int64)
    a = Arrays.empty(n, heap_n, acc_n)
    for i, p in enumerate(procs):
        q = p.pendulum
        lk = procs[1 if i == 0 else 0].last_kick[i]
        a.pd[i] = [q.t, q.theta, q.R, q.q_rest, q.noise, 0.0 if p.end is None else p.end, lk]
        a.pi[i] = [q.cycles, q.resting, q.held, q.driven, q._draw_i, q._cdraw_i, int(p.state),
                   p.end is not None, p.motion_count, p._unsent_kicks, p._dirty, p._urgent,
                   p._last_promise, first.seen[i], first.forgotten[i], len(first.recent[i])]
        a.recent[i, :len(first.recent[i])] = list(first.recent[i])
        s = _handed(procs, i)
        a.hs[i] = [s.promise, s.kicks, int(s.state), s.end_bits, s.motion, s.time, s.lookahead]
        a.hs_seen[i] = s.seen
    a.heaps[:] = [x for p in procs for e in p.pending for x in e]
    a.arcs[:] = [x for p in procs for arc in (p._arcs or ()) for x in arc]
    return a


def apply(a: Arrays, procs: Sequence[ClockProcess]) -> None:
    """Set the clocks' state from the kernel's (hk_sub_get), as SubWall would have left it."""
    n = len(procs)
    pd, pi = a.pd.tolist(), a.pi.tolist()
    rec = a.recent.tolist()
    recent = [rec[k][:pi[k][15]] for k in range(n)]
    forgotten = [pi[k][14] for k in range(n)]
    seen = [pi[k][13] for k in range(n)]
    handed = [Status(j, h[0], h[1], STATES[h[2]], h[3], h[4], h[5], tuple(sn), h[6])
              for j, (h, sn) in enumerate(zip(a.hs.tolist(), a.hs_seen.tolist(), strict=True))]
    heaps, arcs = a.heaps.tolist(), a.arcs.tolist()
    kpos = apos = 0
    for i, p in enumerate(procs):
        d, g = pd[i], pi[i]
        q = p.pendulum
        q.t, q.theta, q.R, q.q_rest, q.noise = d[:5]
        q.cycles, q.resting, q.held, q.driven = g[0], bool(g[1]), bool(g[2]), bool(g[3])
        q._draw_i, q._cdraw_i = g[4], g[5]
        p.state, p.end = STATES[g[6]], d[5] if g[7] else None
        p.motion_count, p._unsent_kicks = g[8], g[9]
        p._dirty, p._urgent, p._last_promise = bool(g[10]), bool(g[11]), g[12]
        k = int(a.heap_n[i])
        p.pending = [(heaps[m], int(heaps[m + 1]), heaps[m + 2])
                     for m in range(kpos, kpos + 3 * k, 3)]
        kpos += 3 * k
        k = 6 * int(a.acc_n[i])
        if p._arcs is not None:
            p._arcs = arcs_of(arcs[apos:apos + k])
        apos += k
        p.seen = list(seen)
        p.recent = [deque(r, maxlen=_RECENT) for r in recent]
        p.forgotten = list(forgotten)
        for j in range(n):
            if j != i:
                p.last_kick[j] = pd[j][6]
                p.status[j] = handed[j]
        p._changed()  # every bound it had drawn is drawn again

