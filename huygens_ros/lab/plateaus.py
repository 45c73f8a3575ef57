"""Lock detection for one pair of clocks: when the delay sits on a plateau, and escapes.

Over the last ``lock_window`` paired periods the smoothed delay must stay in a band of
half-width ``tol`` and show no significant steady trend; the window is judged in
``BLOCKS`` blocks.  A plateau ends (an escape) when the smoothed delay leaves its mean by
more than ``xtol``.  Its start is backdated to the first period of the window that
proved it; its end is the last period whose delay was within ``tol``.

A plateau's *settled* tail is where the approach to the lock has decayed: it starts at the
first block whose mean lies within ``settle`` of the lock's level, the median block mean of
the plateau's later half, with ``settle = max(SETTLE_FLOOR, SETTLE_SIGMAS * s)`` and ``s``
the scatter of one block's mean, read robustly from successive differences of the later
half's block means (a decayed approach barely moves them, noise does).  Noise-free it is
where the approach is below 1e-5 periods; under the paper's noise, nearly all the plateau.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from typing import NamedTuple, TypedDict

from huygens_ros.lab.sums import Sums, spread

__all__ = ["BLOCKS", "JumpRecord", "PlateauRecord", "Plateaus", "settled_start"]

# Lock entry is judged on blocks: cheaper than per-sample min/max deques, and five block
# means give the trend test below.
BLOCKS = 5
# A window's trend (delay change between its first and last block) counts as drift only
# if it is both material and significant against the scatter of the block means: a
# noisy plateau wanders by ~0.1 period without drifting, a slow free pair drifts smoothly.
_TREND_FLOOR = 0.02  # periods per lock window
_TREND_T = 4.0  # |t| of the block-mean slope (3 degrees of freedom)
# The settled tail: an approach below this (periods) is settled even in exact data, whose
# delays carry only the nanosecond stamping of the crossings.
SETTLE_FLOOR = 1e-5
SETTLE_SIGMAS = 3.0  # block-mean scatters from the level that a settled block may lie
# MAD of a difference of two block means -> sd of one block mean (normal noise).
_MAD_TO_SD = 1.0 / (0.6745 * math.sqrt(2.0))


class PlateauRecord(TypedDict):
    start_t: float
    start_period: int
    end_t: float
    end_period: int
    periods: int
    mean_delay: float
    std_delay: float | None
    ended_by: str | None  # "escape", "stop", None (still on it)
    # The settled tail (module docstring): from its first period to end_period.
    settled_start_t: float
    settled_start_period: int
    settled_periods: int
    settled_mean_delay: float


class Block(NamedTuple):
    """One block of a plateau: its delays' count, sum relative to the plateau's first
    delay, and where it starts."""

    n: int
    sd: float
    k0: int
    t0: float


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
        "escapes", "blocks",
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
        self.blocks: list[Block] = []  # the current plateau's, in order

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
            self._keep_block(b)
            pl.merge(b)
            self.coupled.merge(b)
            self.block = Sums()
        return None

    def _block(self, b: Sums) -> Block:
        # Relative to the plateau's first delay, as the plateau's own sums are.
        d0 = self.plat.d0 if self.plat.n else b.d0
        return Block(b.n, b.sd + b.n * (b.d0 - d0), b.k0, b.t0)

    def _keep_block(self, b: Sums) -> None:
        self.blocks.append(self._block(b))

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
        self.plat = pl
        self.blocks = []
        for b in self.pending:
            self._keep_block(b)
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
        if b.n:
            self._keep_block(b)
        pl.merge(b)
        self.coupled.merge(b)
        self.block = Sums()
        self.locked = False
        self.plateaus.append(plateau_record(pl, self.blocks, self.last_in, why))
        self.plat = Sums()
        self.blocks = []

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
            b = self.block
            blocks = [*self.blocks, self._block(b)] if b.n else list(self.blocks)
            pl = self.plat.copy()
            pl.merge(b)
            plateaus.append(plateau_record(pl, blocks, (k, t), None))
        else:
            free.merge(self.block)
        return free, coupled, plateaus


def settled_start(blocks: list[Block]) -> int:
    """Index of the first block of the settled tail (module docstring)."""
    means = [b.sd / b.n for b in blocks]
    # The lock's level and the scatter of a block's mean, from the plateau's later half:
    # medians, so that the way out of an escape at its end counts for nothing.
    later = means[len(means) // 2:]
    level = statistics.median(later)
    steps = [abs(b - a) for a, b in zip(later, later[1:], strict=False)]
    scatter = statistics.median(steps) * _MAD_TO_SD if steps else 0.0
    settle = max(SETTLE_FLOOR, SETTLE_SIGMAS * scatter)
    last = len(means) - 1
    return next(j for j, m in enumerate(means) if abs(m - level) <= settle or j == last)


def plateau_record(pl: Sums, blocks: list[Block], last_in: tuple[int, float],
                   ended_by: str | None) -> PlateauRecord:
    mean = pl.mean_delay()
    # What came after the plateau's end (the way out of an escape) is no part of its lock.
    blocks = [b for b in blocks if b.k0 <= last_in[0]]
    first = blocks[settled_start(blocks)] if blocks else Block(pl.n, pl.sd, pl.k0, pl.t0)
    tail = [b for b in blocks if b.k0 >= first.k0] or [first]
    settled_mean = pl.d0 + sum(b.sd for b in tail) / sum(b.n for b in tail)
    return {
        "start_t": pl.t0,
        "start_period": pl.k0,
        "end_t": last_in[1],
        "end_period": last_in[0],
        "periods": last_in[0] - pl.k0 + 1,
        "mean_delay": mean,
        "std_delay": spread(pl.n, pl.sd, pl.sdd),
        "ended_by": ended_by,
        "settled_start_t": first.t0,
        "settled_start_period": first.k0,
        "settled_periods": last_in[0] - first.k0 + 1,
        "settled_mean_delay": settled_mean,
    }
