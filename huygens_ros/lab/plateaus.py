"""Lock detection for one pair of clocks: when the delay sits on a plateau, and escapes.

Over the last ``lock_window`` paired periods the smoothed delay must stay in a band of
half-width ``tol`` and show no significant steady trend; the window is judged in
``BLOCKS`` blocks.  A plateau ends (an escape) when the smoothed delay leaves its mean by
more than ``xtol``.  Its start is backdated to the first period of the window that
proved it; its end is the last period whose delay was within ``tol``.
"""

from __future__ import annotations

import math
from collections import deque
from typing import TypedDict

from huygens_ros.lab.sums import Sums, spread

__all__ = ["BLOCKS", "JumpRecord", "PlateauRecord", "Plateaus"]

# Lock entry is judged on blocks: cheaper than per-sample min/max deques, and five block
# means give the trend test below.
BLOCKS = 5
# A window's trend (delay change between its first and last block) counts as drift only
# if it is both material and significant against the scatter of the block means: a
# noisy plateau wanders by ~0.1 period without drifting, a slow free pair drifts smoothly.
_TREND_FLOOR = 0.02  # periods per lock window
_TREND_T = 4.0  # |t| of the block-mean slope (3 degrees of freedom)


class PlateauRecord(TypedDict):
    start_t: float
    start_period: int
    end_t: float
    end_period: int
    periods: int
    mean_delay: float
    std_delay: float | None
    ended_by: str | None  # "escape", "stop", None (still on it)


class JumpRecord(TypedDict):
    """From one plateau to the next: `size` whole periods (`delta` exactly)."""

    t: float
    period: int
    size: int
    delta: float
    transition_periods: int


class Plateaus:
    """One pair's lock state, fed its delays in pair-index order.

    Its stretches: `block` (being filled), `pending` (full blocks of the window being
    judged), `plat` (the current plateau), `free` and `coupled` (all time off and on
    plateaus).  A block is judged once full; every sample lands in exactly one stretch.
    """

    __slots__ = (
        "block_size", "tol", "xtol", "sring", "si", "sn", "ssum", "dprev", "block",
        "pending", "free", "coupled", "plat", "locked", "last_in", "plateaus", "jumps",
        "escapes",
    )

    def __init__(self, *, smooth: int, block_size: int, tol: float, xtol: float) -> None:
        self.block_size = block_size
        self.tol = tol
        self.xtol = xtol
        self.sring = [0.0] * smooth
        self.si = 0
        self.sn = 0
        self.ssum = 0.0
        self.dprev: float | None = None
        self.block = Sums()
        self.pending: deque[Sums] = deque()
        self.free = Sums()
        self.coupled = Sums()
        self.plat = Sums()
        self.locked = False
        self.last_in = (-1, math.nan)
        self.plateaus: list[PlateauRecord] = []
        self.jumps: list[JumpRecord] = []
        self.escapes = 0

    def add(self, k: int, t: float, d: float, periods: tuple[float, float, float] | None,
            ) -> bool | None:
        """Delay d at pair index k, time t; `periods` (ref, other, mean) relative to the
        pair's first mean period, where both span a whole window.  Returns the new lock
        state if it changed, else None."""
        s = self._smoothed(d)
        b = self.block
        b.add_delay(d, s, k, t, self.dprev)
        self.dprev = d
        if periods is not None:
            b.add_periods(*periods)
        if self.locked:
            return self._on_plateau(k, t, d, s)
        if b.n >= self.block_size:
            return self._judge_block()
        return None

    def _smoothed(self, d: float) -> float:
        # A running mean over a ring; its sum is re-added exactly once per turn so that
        # rounding cannot creep.
        ring = self.sring
        i = self.si
        m = len(ring)
        if self.sn < m:
            self.sn += 1
            self.ssum += d
        else:
            self.ssum += d - ring[i]
        ring[i] = d
        i += 1
        if i == m:
            i = 0
            self.ssum = math.fsum(ring)
        self.si = i
        return self.ssum / self.sn

    def _on_plateau(self, k: int, t: float, d: float, s: float) -> bool | None:
        pl, b = self.plat, self.block
        c = (pl.sd + pl.n * pl.d0 + b.sd + b.n * b.d0) / (pl.n + b.n)
        if abs(d - c) <= self.tol:
            self.last_in = (k, t)
        if abs(s - c) > self.xtol:
            self.escapes += 1
            self._unlock("escape")
            return False
        if b.n >= self.block_size:
            pl.merge(b)
            self.coupled.merge(b)
            self.block = Sums()
        return None

    def _judge_block(self) -> bool | None:
        pend = self.pending
        pend.append(self.block)
        self.block = Sums()
        if len(pend) == BLOCKS:
            if self._is_plateau(pend):
                self._lock()
                return True
            self.free.merge(pend.popleft())
        return None

    def _is_plateau(self, blocks: deque[Sums]) -> bool:
        lo = min(b.smin for b in blocks)
        hi = max(b.smax for b in blocks)
        if hi - lo > 2.0 * self.tol:
            return False
        means = [b.mean_delay() for b in blocks]
        n = len(means)
        xm = 0.5 * (n - 1)
        sxx = sum((i - xm) ** 2 for i in range(n))
        ym = sum(means) / n
        slope = sum((i - xm) * (y - ym) for i, y in enumerate(means)) / sxx
        if abs(slope) * (n - 1) <= _TREND_FLOOR:
            return True
        res = sum((y - ym - slope * (i - xm)) ** 2 for i, y in enumerate(means))
        se = math.sqrt(res / (n - 2) / sxx)
        return se > 0.0 and abs(slope) / se <= _TREND_T

    def _lock(self) -> None:
        pl = Sums()
        for b in self.pending:
            pl.merge(b)
        self.pending.clear()
        self.coupled.merge(pl)
        self.plat = pl
        self.locked = True
        self.last_in = (pl.k1, pl.t1)
        if self.plateaus:
            prev = self.plateaus[-1]
            delta = pl.mean_delay() - prev["mean_delay"]
            self.jumps.append({
                "t": prev["end_t"],
                "period": prev["end_period"],
                "size": round(delta),
                "delta": delta,
                "transition_periods": pl.k0 - prev["end_period"],
            })

    def _unlock(self, why: str) -> None:
        pl = self.plat
        b = self.block
        pl.merge(b)
        self.coupled.merge(b)
        self.block = Sums()
        self.locked = False
        self.plateaus.append(plateau_record(pl, self.last_in, why))
        self.plat = Sums()

    def stop(self) -> bool:
        """The pair stops updating; returns whether that ended a plateau."""
        if not self.locked:
            return False
        self._unlock("stop")
        return True

    def so_far(self, k: int, t: float) -> tuple[Sums, Sums, list[PlateauRecord]]:
        """(free, coupled, plateaus) with the open stretches merged in, the last pair
        index k at t ending an open plateau; read-only (merged into copies)."""
        free = self.free.copy()
        for b in self.pending:
            free.merge(b)
        coupled = self.coupled.copy()
        plateaus = list(self.plateaus)
        if self.locked:
            coupled.merge(self.block)
            pl = self.plat.copy()
            pl.merge(self.block)
            plateaus.append(plateau_record(pl, (k, t), None))
        else:
            free.merge(self.block)
        return free, coupled, plateaus


def plateau_record(pl: Sums, last_in: tuple[int, float], ended_by: str | None,
                   ) -> PlateauRecord:
    mean = pl.mean_delay()
    return {
        "start_t": pl.t0,
        "start_period": pl.k0,
        "end_t": last_in[1],
        "end_period": last_in[0],
        "periods": last_in[0] - pl.k0 + 1,
        "mean_delay": mean,
        "std_delay": spread(pl.n, pl.sd, pl.sdd),
        "ended_by": ended_by,
    }
