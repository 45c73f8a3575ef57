"""Running sums the analysis keeps: mergeable stretches of paired samples, period streams.

Sums are kept relative to a shift (a stretch's first delay, a pair's first period) so
that sums of squares do not cancel catastrophically.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["PeriodStats", "Sums", "json_num", "spread"]


def json_num(x: float | None) -> float | None:
    """JSON has no inf or NaN: undefined numbers are None."""
    if x is None or not math.isfinite(x):
        return None
    return float(x)


def spread(n: int, s: float, ss: float) -> float | None:
    """Standard deviation of n values from their sum s and sum of squares ss."""
    if n < 2:
        return None
    return math.sqrt(max(ss / n - (s / n) ** 2, 0.0))


class Sums:
    """Sums over a stretch of paired samples (a block, a plateau, all free time).

    Delays: n, sd, sdd relative to d0 (the stretch's first delay); smin/smax of the
    smoothed delay; inc/ninc the sum and count of delay increments (drift).
    Periods (only where both running periods span a whole window): np samples, sx/sy and
    sxx/syy/sxy of the two clocks' periods relative to the pair's p0; tmin/tmax of the
    pair's mean period.  k0/t0 and k1/t1: the stretch's first and last pair index and time.
    """

    __slots__ = (
        "n", "d0", "sd", "sdd", "smin", "smax", "inc", "ninc", "np", "sx", "sy", "sxx",
        "syy", "sxy", "tmin", "tmax", "k0", "t0", "k1", "t1",
    )

    def __init__(self) -> None:
        self.n = 0
        self.d0 = self.sd = self.sdd = 0.0
        self.smin, self.smax = math.inf, -math.inf
        self.inc = 0.0
        self.ninc = 0
        self.np = 0
        self.sx = self.sy = self.sxx = self.syy = self.sxy = 0.0
        self.tmin, self.tmax = math.inf, -math.inf
        self.k0 = self.k1 = -1
        self.t0 = self.t1 = math.nan

    def add_delay(self, d: float, smoothed: float, k: int, t: float,
                  previous: float | None) -> None:
        """The delay d (smoothed: `smoothed`) of pair index k at t; `previous` delay."""
        if self.n == 0:
            self.d0, self.k0, self.t0 = d, k, t
        x = d - self.d0
        self.n += 1
        self.sd += x
        self.sdd += x * x
        if smoothed < self.smin:
            self.smin = smoothed
        if smoothed > self.smax:
            self.smax = smoothed
        self.k1, self.t1 = k, t
        if previous is not None:
            self.inc += d - previous
            self.ninc += 1

    def add_periods(self, x: float, y: float, mean: float) -> None:
        """Both clocks' periods (relative to the pair's p0) and their mean (absolute)."""
        self.np += 1
        self.sx += x
        self.sy += y
        self.sxx += x * x
        self.syy += y * y
        self.sxy += x * y
        if mean < self.tmin:
            self.tmin = mean
        if mean > self.tmax:
            self.tmax = mean

    def merge(self, b: Sums) -> None:
        if b.n == 0:
            return
        if self.n == 0:
            for name in Sums.__slots__:
                setattr(self, name, getattr(b, name))
            return
        dd = b.d0 - self.d0
        self.sdd += b.sdd + 2.0 * dd * b.sd + b.n * dd * dd
        self.sd += b.sd + b.n * dd
        self.n += b.n
        self.smin = min(self.smin, b.smin)
        self.smax = max(self.smax, b.smax)
        self.inc += b.inc
        self.ninc += b.ninc
        self.np += b.np
        self.sx += b.sx
        self.sy += b.sy
        self.sxx += b.sxx
        self.syy += b.syy
        self.sxy += b.sxy
        self.tmin = min(self.tmin, b.tmin)
        self.tmax = max(self.tmax, b.tmax)
        if b.k0 < self.k0:
            self.k0, self.t0 = b.k0, b.t0
        if b.k1 > self.k1:
            self.k1, self.t1 = b.k1, b.t1

    def copy(self) -> Sums:
        a = Sums()
        a.merge(self)
        return a

    def mean_delay(self) -> float:
        return self.d0 + self.sd / self.n


class PeriodStats:
    """Mean and spread of a stream of periods, summed relative to a fixed shift."""

    __slots__ = ("n", "s", "ss", "shift")

    def __init__(self, shift: float) -> None:
        self.n = 0
        self.s = self.ss = 0.0
        self.shift = shift

    def add(self, period: float) -> None:
        x = period - self.shift
        self.n += 1
        self.s += x
        self.ss += x * x

    def report(self) -> dict[str, Any]:
        mean = self.shift + self.s / self.n if self.n else None
        return {"n": self.n, "mean": json_num(mean),
                "std": json_num(spread(self.n, self.s, self.ss))}
