"""What the lab computed from the photogates, as a pure, incremental core (no ROS).

Inputs, per clock: the times the pendulum crosses the photogate in the +q direction (one
per period) and the escapement impact times.  Outputs, as they become known: each clock's
running-average period, the delay between clock_1 and every other clock in period units,
and lock-state changes.  :meth:`Analyzer.summary` gives the whole run's findings.

Definitions (docs/ANALYSIS.md explains the choices):

* Crossings of a clock are numbered k = 0, 1, ... from the first one seen.  Its running
  period at crossing k is ``P_k = (t_k - t_{k-w}) / w`` with ``w = min(window, k)``,
  i.e. the mean of the last w periods (the paper's running averages).
* Delay of clock j on clock_1 at pair index k (k >= 1)::

      D_k = (t_j,k - t_1,k) / T_k,   T_k = (P_1,k + P_j,k) / 2

  Pairing by index counts whole cycles, so D is unwrapped: it grows without bound when
  clock_1 runs away and sits near a half-integer when locked in phase opposition.
  D_k ~ (Phi_1 - Phi_2) / 2pi, the simulation's ``Run.delay_periods``.
* Plateau (locked): over the last ``lock_window`` paired periods the smoothed delay stays in
  a band of half-width ``lock_tolerance`` and shows no significant steady trend.  It ends
  (an escape) when the smoothed delay leaves the plateau's mean by more than
  ``exit_tolerance``.  Its start is backdated to the first period of the window that
  proved it; its end is the last period whose delay was within ``lock_tolerance``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

__all__ = ["Analyzer", "Output", "OutputKind", "PREDICTION_KINDS"]

# Lock entry is judged on blocks: cheaper than per-sample min/max deques, and five block
# means give the trend test below.
_BLOCKS = 5
# A window's trend (delay change between its first and last block) counts as drift only
# if it is both material and significant against the scatter of the block means: a
# noisy plateau wanders by ~0.1 period without drifting, a slow free pair drifts smoothly.
_TREND_FLOOR = 0.02  # periods per lock window
_TREND_T = 4.0  # |t| of the block-mean slope (3 degrees of freedom)
# A crossing this far from the running period is a double trigger or a missed beam.
_SPURIOUS = 0.5
_MISSED = 1.5
# Below this spread (s) a correlation of periods is rounding noise, not a measurement.
_CORR_FLOOR = 1e-10

PREDICTION_KINDS = ("locked_delay", "drift_rate", "coupled_period", "correlation",
                    "locked_fraction")
STOP_HOWS = ("stopped", "lost")
OutputKind = Literal["period", "delay", "locked"]


@dataclass(frozen=True, slots=True)
class Output:
    """One message for the node to publish.

    kind "period": clock's running-average period (s) at its crossing time t.
    kind "delay": delay of `clock` on clock_1 (periods) at clock_1's crossing time t.
    kind "locked": lock state of the pair (clock_1, `clock`) changed to `value` at t.
    """

    kind: OutputKind
    clock: str | None
    t: float
    value: float | bool


def _num(x: float | None) -> float | None:
    """JSON has no inf or NaN: undefined numbers are None."""
    if x is None or not math.isfinite(x):
        return None
    return float(x)


def _std(n: int, s: float, ss: float) -> float | None:
    if n < 2:
        return None
    return math.sqrt(max(ss / n - (s / n) ** 2, 0.0))


class _Acc:
    """Mergeable sums over a stretch of paired samples (a block, a plateau, all free time).

    Delays are summed relative to d0 (the stretch's first delay) and periods relative to
    the pair's p0, so that sums of squares do not cancel catastrophically.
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

    def merge(self, b: _Acc) -> None:
        if b.n == 0:
            return
        if self.n == 0:
            for name in _Acc.__slots__:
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

    def copy(self) -> _Acc:
        a = _Acc()
        a.merge(self)
        return a

    def mean_delay(self) -> float:
        return self.d0 + self.sd / self.n


class _Stats:
    """Mean and spread of a stream of periods, summed relative to a fixed shift."""

    __slots__ = ("n", "s", "ss", "shift")

    def __init__(self, shift: float) -> None:
        self.n = 0
        self.s = self.ss = 0.0
        self.shift = shift

    def report(self) -> dict:
        mean = self.shift + self.s / self.n if self.n else None
        return {"n": self.n, "mean": _num(mean), "std": _num(_std(self.n, self.s, self.ss))}


class _Segment:
    """A clock's period statistics between two stops of other clocks."""

    __slots__ = ("k_start", "t_start", "running", "interval")

    def __init__(self, k_start: int, t_start: float, shift: float) -> None:
        self.k_start = k_start  # first crossing index that belongs to this segment
        self.t_start = t_start
        self.running = _Stats(shift)  # running averages whose window lies in the segment
        self.interval = _Stats(shift)  # single measured periods inside the segment

    def report(self) -> dict:
        return {
            "from_t": _num(self.t_start),
            "running_period": self.running.report(),
            "single_period": self.interval.report(),
        }


class _Clock:
    __slots__ = (
        "name", "ring", "k", "last_t", "period", "full", "measured", "interpolated",
        "spurious", "impacts", "last_impact", "last_seen", "first_t", "stop", "ignored",
        "pairs", "partners", "segments", "seg", "prev_real",
    )

    def __init__(self, name: str, window: int) -> None:
        self.name = name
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
        self.stop: dict | None = None
        self.ignored = 0
        self.pairs: list[_Pair] = []
        self.partners: list[_Clock] = []
        self.segments: list[_Segment] = []
        self.seg: _Segment | None = None
        self.prev_real = False


class _Pair:
    __slots__ = (
        "name", "ref", "other", "q_ref", "q_oth", "active", "n", "k", "t", "d", "first_d",
        "dprev", "p0", "sring", "si", "sn", "ssum", "block", "pending", "free", "coupled",
        "plat", "locked", "last_in", "plateaus", "jumps", "stop", "escapes",
    )

    def __init__(self, ref: _Clock, other: _Clock, smooth: int) -> None:
        self.name = other.name
        self.ref = ref
        self.other = other
        self.q_ref: deque = deque()  # unpaired crossings (t, period, full) of either side
        self.q_oth: deque = deque()
        self.active = True
        self.n = 0  # delays computed
        self.k = -1
        self.t = math.nan
        self.d = math.nan
        self.first_d = math.nan
        self.dprev: float | None = None
        self.p0: float | None = None
        self.sring = [0.0] * smooth
        self.si = 0
        self.sn = 0
        self.ssum = 0.0
        self.block = _Acc()
        self.pending: deque[_Acc] = deque()
        self.free = _Acc()
        self.coupled = _Acc()
        self.plat = _Acc()
        self.locked = False
        self.last_in = (-1, math.nan)
        self.plateaus: list[dict] = []
        self.jumps: list[dict] = []
        self.stop: dict | None = None
        self.escapes = 0


class Analyzer:
    """Incremental analysis of photogate crossings of clocks on one wall.

    clocks: names; the first is clock_1, the reference of every delay.
    window: running-average length for periods (the paper's up to 1000).
    lock_window: periods a plateau must last before it counts (rounded up to a multiple
        of 5, the blocks it is judged on).
    lock_tolerance: half-width (periods) of a plateau's band, 0 < tol < 0.5.
    predictions: theory values to compare with; a key starting with one of PREDICTION_KINDS
        (e.g. "locked_delay_paper", in periods) gets measured minus predicted in the summary;
        other keys and None values are carried through with nothing measured.
    smooth: delays are smoothed by a running mean of this many periods for lock detection
        only (the published delay is raw).
    exit_tolerance: a plateau ends when the smoothed delay is this far (periods) from its
        mean; wider than lock_tolerance so that noise inside a plateau does not end it.
    lost_after: a clock silent (no crossing, no impact) for this many of its periods while
        a partner runs on is declared lost (None: only the node says so).
    """

    def __init__(
        self,
        clocks: Sequence[str],
        *,
        window: int = 1000,
        lock_window: int = 1000,
        lock_tolerance: float = 0.3,
        predictions: Mapping[str, float] | None = None,
        smooth: int = 100,
        exit_tolerance: float | None = 0.45,
        lost_after: float | None = 100.0,
    ) -> None:
        names = list(clocks)
        if len(names) < 2 or len(set(names)) != len(names):
            raise ValueError(f"clocks must be >= 2 distinct names, got {names!r}")
        if not all(isinstance(c, str) and c for c in names):
            raise ValueError(f"clock names must be non-empty strings, got {names!r}")
        for name, v, lo in (("window", window, 1), ("lock_window", lock_window, _BLOCKS),
                            ("smooth", smooth, 1)):
            if not isinstance(v, int) or isinstance(v, bool) or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        tol = float(lock_tolerance)
        if not 0.0 < tol < 0.5:
            raise ValueError(f"lock_tolerance must be in (0, 0.5) periods, got {tol!r}")
        xtol = tol if exit_tolerance is None else float(exit_tolerance)
        if not tol <= xtol < 0.5:
            raise ValueError(f"exit_tolerance must be in [lock_tolerance, 0.5), got {xtol!r}")
        if lost_after is not None and not (float(lost_after) > 1.0 and
                                           math.isfinite(lost_after)):
            raise ValueError(f"lost_after must be a finite number > 1 or None, got "
                             f"{lost_after!r}")
        preds: dict[str, float | None] = {}
        for key, value in (predictions or {}).items():
            if not isinstance(key, str):
                raise ValueError(f"prediction names must be strings, got {key!r}")
            if value is not None and (isinstance(value, bool) or
                                      not isinstance(value, int | float)):
                raise ValueError(f"prediction {key!r} must be a number or None, got {value!r}")
            # Theory may have no value (no lock predicted): keep the key, compare nothing.
            preds[key] = float(value) if value is not None and math.isfinite(value) else None
        self.window = window
        self.block_size = -(-lock_window // _BLOCKS)
        self.lock_window = self.block_size * _BLOCKS
        self.tol = tol
        self.xtol = xtol
        self.smooth = smooth
        self.lost_after = None if lost_after is None else float(lost_after)
        self.predictions = preds
        self._clocks = {n: _Clock(n, window) for n in names}
        self._order = [self._clocks[n] for n in names]
        ref = self._order[0]
        self._pairs = [_Pair(ref, c, smooth) for c in self._order[1:]]
        for p in self._pairs:
            ref.pairs.append(p)
            p.other.pairs.append(p)
            ref.partners.append(p.other)
            p.other.partners.append(ref)
        self._stops: list[dict] = []

    @property
    def last_delay(self) -> float | None:
        """The latest delay of clock_2 on clock_1 (periods), None before the first one."""
        pr = self._pairs[0]
        return pr.d if pr.n else None

    # -- input --------------------------------------------------------------------------
    def _get(self, clock: str) -> _Clock:
        c = self._clocks.get(clock)
        if c is None:
            raise ValueError(f"unknown clock {clock!r}; expected one of "
                             f"{', '.join(self._clocks)}")
        return c

    def add_crossing(self, clock: str, t: float) -> list[Output]:
        """A +q photogate crossing of `clock` at sim time t (s); returns what to publish."""
        c = self._clocks.get(clock)
        if c is None:
            self._get(clock)
        t = float(t)
        if t - t != 0.0:
            raise ValueError(f"crossing time of {clock!r} must be finite, got {t!r}")
        if t < c.last_t:
            raise ValueError(f"crossing time of {clock!r} went backwards: {t!r} < {c.last_t!r}")
        if c.stop is not None:
            c.ignored += 1  # late or stray: the clock is out of the analysis
            return []
        out: list[Output] = []
        if t > c.last_seen:
            c.last_seen = t
        p = c.period
        if c.k >= 2:  # judged against an average of >= 2 periods, not one odd first one
            dt = t - c.last_t
            if dt < _SPURIOUS * p:
                c.spurious += 1
                return out
            if dt > _MISSED * p:
                # Missed beams: fill in evenly spaced crossings so pair indices stay true.
                gap = round(dt / p)
                t0 = c.last_t
                for i in range(1, gap):
                    self._crossing(c, t0 + dt * i / gap, out, False)
                c.interpolated += gap - 1
        elif t == c.last_t:
            c.spurious += 1
            return out
        c.measured += 1
        self._crossing(c, t, out, True)
        if self.lost_after is not None:
            for q in c.partners:
                if q.stop is None and q.period is not None and (
                        t - q.last_seen > self.lost_after * q.period):
                    self._stop_clock(q, q.last_seen, "lost", "analyzer", out)
        return out

    def _crossing(self, c: _Clock, t: float, out: list[Output], real: bool) -> None:
        k = c.k + 1
        c.k = k
        ring = c.ring
        size = len(ring)
        w = self.window
        prev = c.last_t
        if k == 0:
            c.first_t = t
            c.seg = _Segment(0, t, 0.0)
            c.segments.append(c.seg)
            period = None
            full = False
        else:
            if k > w:
                period = (t - ring[(k - w) % size]) / w
                full = True
            else:
                period = (t - ring[0]) / k
                full = k == w
            seg = c.seg
            if k == 1:
                seg.running.shift = seg.interval.shift = period
            if real and c.prev_real and k - 1 >= seg.k_start:
                x = t - prev - seg.interval.shift
                st = seg.interval
                st.n += 1
                st.s += x
                st.ss += x * x
            if full and k - w >= seg.k_start:
                x = period - seg.running.shift
                st = seg.running
                st.n += 1
                st.s += x
                st.ss += x * x
            if real:
                out.append(Output("period", c.name, t, period))
        ring[k % size] = t
        c.prev_real = real
        c.last_t = t
        c.period = period
        c.full = full
        for pr in c.pairs:
            if not pr.active:
                continue
            if c is pr.ref:
                mine, theirs = pr.q_ref, pr.q_oth
            else:
                mine, theirs = pr.q_oth, pr.q_ref
            if theirs:
                t2, p2, f2 = theirs.popleft()
                if period is None or p2 is None:
                    continue
                if c is pr.ref:
                    self._pair_sample(pr, k, t, period, full, t2, p2, f2, out)
                else:
                    self._pair_sample(pr, k, t2, p2, f2, t, period, full, out)
            else:
                mine.append((t, period, full))

    def _pair_sample(self, pr: _Pair, k: int, t1: float, p1: float, f1: bool, t2: float,
                     p2: float, f2: bool, out: list[Output]) -> None:
        tm = 0.5 * (p1 + p2)
        d = (t2 - t1) / tm
        out.append(Output("delay", pr.name, t1, d))
        if pr.n == 0:
            pr.first_d = d
            pr.p0 = tm
        pr.n += 1
        pr.k, pr.t, pr.d = k, t1, d
        # Smoothing ring; its sum is re-added exactly once per turn so rounding cannot creep.
        ring = pr.sring
        i = pr.si
        m = len(ring)
        if pr.sn < m:
            pr.sn += 1
            pr.ssum += d
        else:
            pr.ssum += d - ring[i]
        ring[i] = d
        i += 1
        if i == m:
            i = 0
            pr.ssum = math.fsum(ring)
        pr.si = i
        s = pr.ssum / pr.sn
        b = pr.block
        if b.n == 0:
            b.d0, b.k0, b.t0 = d, k, t1
        x = d - b.d0
        b.n += 1
        b.sd += x
        b.sdd += x * x
        if s < b.smin:
            b.smin = s
        if s > b.smax:
            b.smax = s
        b.k1, b.t1 = k, t1
        if pr.dprev is not None:
            b.inc += d - pr.dprev
            b.ninc += 1
        pr.dprev = d
        if f1 and f2:
            p0 = pr.p0
            x = p1 - p0
            y = p2 - p0
            b.np += 1
            b.sx += x
            b.sy += y
            b.sxx += x * x
            b.syy += y * y
            b.sxy += x * y
            if tm < b.tmin:
                b.tmin = tm
            if tm > b.tmax:
                b.tmax = tm
        if pr.locked:
            pl = pr.plat
            c = (pl.sd + pl.n * pl.d0 + b.sd + b.n * b.d0) / (pl.n + b.n)
            if abs(d - c) <= self.tol:
                pr.last_in = (k, t1)
            if abs(s - c) > self.xtol:
                pr.escapes += 1
                self._unlock(pr, out, t1, "escape")
            elif b.n >= self.block_size:
                pl.merge(b)
                pr.coupled.merge(b)
                pr.block = _Acc()
        elif b.n >= self.block_size:
            pend = pr.pending
            pend.append(b)
            pr.block = _Acc()
            if len(pend) == _BLOCKS:
                if self._is_plateau(pend):
                    self._lock(pr, out, t1)
                else:
                    pr.free.merge(pend.popleft())

    def _is_plateau(self, blocks: deque[_Acc]) -> bool:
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

    def _lock(self, pr: _Pair, out: list[Output], t: float) -> None:
        pl = _Acc()
        for b in pr.pending:
            pl.merge(b)
        pr.pending.clear()
        pr.coupled.merge(pl)
        pr.plat = pl
        pr.locked = True
        pr.last_in = (pl.k1, pl.t1)
        if pr.plateaus:
            prev = pr.plateaus[-1]
            delta = pl.mean_delay() - prev["mean_delay"]
            pr.jumps.append({
                "t": prev["end_t"],
                "period": prev["end_period"],
                "size": round(delta),
                "delta": delta,
                "transition_periods": pl.k0 - prev["end_period"],
            })
        out.append(Output("locked", pr.name, t, True))

    def _unlock(self, pr: _Pair, out: list[Output], t: float, why: str) -> None:
        pl = pr.plat
        b = pr.block
        pl.merge(b)
        pr.coupled.merge(b)
        pr.block = _Acc()
        pr.locked = False
        pr.plateaus.append(self._plateau_record(pl, pr.last_in, why))
        pr.plat = _Acc()
        out.append(Output("locked", pr.name, t, False))

    @staticmethod
    def _plateau_record(pl: _Acc, last_in: tuple[int, float], ended_by: str | None) -> dict:
        mean = pl.mean_delay()
        return {
            "start_t": pl.t0,
            "start_period": pl.k0,
            "end_t": last_in[1],
            "end_period": last_in[0],
            "periods": last_in[0] - pl.k0 + 1,
            "mean_delay": mean,
            "std_delay": _std(pl.n, pl.sd, pl.sdd),
            "ended_by": ended_by,
        }

    def add_impact(self, clock: str, t: float) -> None:
        """An escapement kick of `clock` at sim time t: counts periods, shows it is alive."""
        c = self._get(clock)
        t = float(t)
        if t - t != 0.0:
            raise ValueError(f"impact time of {clock!r} must be finite, got {t!r}")
        if t < c.last_impact:
            raise ValueError(
                f"impact time of {clock!r} went backwards: {t!r} < {c.last_impact!r}")
        if c.stop is not None and t > c.stop["t"]:
            c.ignored += 1
            return
        c.impacts += 1
        c.last_impact = t
        if t > c.last_seen:
            c.last_seen = t

    def clock_stopped(self, clock: str, t: float, *, how: str) -> list[Output]:
        """`clock` stopped at t: "stopped" (announced) or "lost" (its process died).

        Its pairs stop updating.  Returns the lock-state changes this causes.
        """
        c = self._get(clock)
        if how not in STOP_HOWS:
            raise ValueError(f"how must be one of {', '.join(STOP_HOWS)}, got {how!r}")
        t = float(t)
        if t - t != 0.0:
            raise ValueError(f"stop time of {clock!r} must be finite, got {t!r}")
        # A stop may be announced after crossings stamped later than it (another topic, or a
        # run-down pendulum still swinging): accepted, since what was published stays.
        out: list[Output] = []
        if c.stop is not None:
            if c.stop["detected_by"] == "analyzer":
                # The node knows better than a silence: keep its word on how and when.
                c.stop.update(t=t, how=how, detected_by="node")
            return out
        self._stop_clock(c, t, how, "node", out)
        return out

    def _stop_clock(self, c: _Clock, t: float, how: str, by: str, out: list[Output]) -> None:
        rec = {
            "clock": c.name,
            "t": t,
            "periods": c.impacts if c.impacts else c.k + 1,
            "crossings": c.k + 1,
            "impacts": c.impacts,
            "last_crossing_t": c.last_t if c.k >= 0 else None,
            "how": how,
            "detected_by": by,
            "segments": {},
        }
        c.stop = rec
        self._stops.append(rec)
        for pr in c.pairs:
            if not pr.active:
                continue
            pr.active = False
            pr.stop = rec
            pr.q_ref.clear()
            pr.q_oth.clear()
            if pr.locked:
                self._unlock(pr, out, t, "stop")
        # Every clock still running starts a new stretch of period statistics here.
        for q in self._order:
            if q.stop is None and q.seg is not None:
                before = len(q.segments) - 1
                shift = q.period if q.period is not None else 0.0
                q.seg = _Segment(q.k + 1, t, shift)
                q.segments.append(q.seg)
                rec["segments"][q.name] = (before, before + 1)

    # -- output -------------------------------------------------------------------------
    def summary(self) -> dict:
        """Findings so far; JSON-serialisable and a pure function of the inputs."""
        return {
            "settings": {
                "clocks": [c.name for c in self._order],
                "window": self.window,
                "lock_window": self.lock_window,
                "lock_tolerance": self.tol,
                "exit_tolerance": self.xtol,
                "smooth": self.smooth,
                "lost_after": self.lost_after,
            },
            "clocks": {c.name: self._clock_summary(c) for c in self._order},
            "pairs": {pr.name: self._pair_summary(pr) for pr in self._pairs},
            "stops": [self._stop_summary(s) for s in self._stops],
        }

    def _clock_summary(self, c: _Clock) -> dict:
        return {
            "crossings": c.measured,
            "interpolated": c.interpolated,
            "spurious": c.spurious,
            "impacts": c.impacts,
            "ignored_after_stop": c.ignored,
            "first_crossing_t": _num(c.first_t),
            "last_crossing_t": _num(c.last_t),
            "period": _num(c.period),
            "period_window": min(self.window, max(c.k, 0)),
            "segments": [sg.report() for sg in c.segments],
            "stopped": c.stop is not None,
        }

    def _stop_summary(self, rec: dict) -> dict:
        remaining = {}
        for name, (i, j) in rec["segments"].items():
            q = self._clocks[name]
            before, after = q.segments[i], q.segments[j]
            sb = before.running.report()["std"]
            sa = after.running.report()["std"]
            remaining[name] = {
                "before": before.report(),
                "after": after.report(),
                "running_std_ratio": _num(sb / sa) if sb is not None and sa else None,
            }
        out = {k: v for k, v in rec.items() if k != "segments"}
        out["t"] = _num(out["t"])
        out["last_crossing_t"] = _num(out["last_crossing_t"])
        out["remaining"] = remaining
        return out

    def _pair_summary(self, pr: _Pair) -> dict:
        # Read-only: open stretches are merged into copies.
        free = pr.free.copy()
        for b in pr.pending:
            free.merge(b)
        coupled = pr.coupled.copy()
        plateaus = list(pr.plateaus)
        if pr.locked:
            coupled.merge(pr.block)
            pl = pr.plat.copy()
            pl.merge(pr.block)
            plateaus.append(self._plateau_record(pl, (pr.k, pr.t), None))
        else:
            free.merge(pr.block)
        locked_periods = sum(p["periods"] for p in plateaus)
        fraction = locked_periods / pr.n if pr.n else None
        sizes: dict[str, int] = {}
        for j in pr.jumps:
            key = str(j["size"])
            sizes[key] = sizes.get(key, 0) + 1
        drift = free.inc / free.ninc if free.ninc else None
        coupled_rep = self._coupled_report(coupled, pr.p0)
        measured = {
            "locked_delay": None,
            "drift_rate": drift,
            "coupled_period": coupled_rep["period_mean"],
            "correlation": coupled_rep["correlation"],
            "locked_fraction": fraction,
        }
        comparisons = {}
        for key, pred in self.predictions.items():
            kind = next((k for k in PREDICTION_KINDS if key.startswith(k)), None)
            if kind is None:
                value = None
            elif kind == "locked_delay":
                value = self._locked_delay_near(plateaus, pred) if pred is not None else None
            else:
                value = measured[kind]
            diff = value - pred if value is not None and pred is not None else None
            comparisons[key] = {
                "predicted": pred,
                "measured": _num(value),
                "measured_minus_predicted": _num(diff),
            }
        return {
            "reference": pr.ref.name,
            "other": pr.other.name,
            "delays": pr.n,
            "first_delay": _num(pr.first_d),
            "last_delay": _num(pr.d),
            "last_t": _num(pr.t),
            "locked": pr.locked,
            "ever_locked": bool(plateaus),
            "locked_fraction": _num(measured["locked_fraction"]),
            "locked_periods": locked_periods,
            "plateaus": [self._clean(p) for p in plateaus],
            "plateau_phase": self._plateau_phase(plateaus),
            "escapes": pr.escapes,
            "jumps": [self._clean(j) for j in pr.jumps],
            "jump_sizes": dict(sorted(sizes.items(), key=lambda kv: int(kv[0]))),
            "coupled": coupled_rep,
            "free": self._free_report(free, pr),
            "drift_rate": _num(drift),
            "drift_s_per_day": _num(drift * 86400.0) if drift is not None else None,
            "predictions": comparisons,
            "stopped": pr.stop["clock"] if pr.stop else None,
        }

    @staticmethod
    def _clean(rec: dict) -> dict:
        return {k: (_num(v) if isinstance(v, float) else v) for k, v in rec.items()}

    @staticmethod
    def _plateau_phase(plateaus: list[dict]) -> dict:
        # Real plateaus sit a whole number of periods apart (the same locked state); the
        # resultant length says how well they agree (1: all alike, ~0: scattered, e.g. a
        # noisy free pair whose random walk happened to pause).
        w = c = s = 0.0
        for p in plateaus:
            a = 2.0 * math.pi * p["mean_delay"]
            w += p["periods"]
            c += p["periods"] * math.cos(a)
            s += p["periods"] * math.sin(a)
        if w <= 0.0:
            return {"delay_mod1": None, "coherence": None}
        # In [-1, 0): phase opposition reads as the paper's "-0.48", not "+0.52".
        frac = math.atan2(s, c) / (2.0 * math.pi)
        if frac >= 0.0:
            frac -= 1.0
        return {"delay_mod1": _num(frac), "coherence": _num(math.hypot(c, s) / w)}

    @staticmethod
    def _locked_delay_near(plateaus: list[dict], pred: float) -> float | None:
        # Plateaus a whole number of periods apart are the same locked state: compare each
        # with the prediction's branch, weighted by how long it lasted.
        w = s = 0.0
        for p in plateaus:
            diff = p["mean_delay"] - pred
            diff -= math.floor(diff + 0.5)
            w += p["periods"]
            s += p["periods"] * diff
        return pred + s / w if w else None

    @staticmethod
    def _coupled_report(a: _Acc, p0: float | None) -> dict:
        n = a.np
        rep = {"samples": n, "period_mean": None, "period_std": None, "period_range": None,
               "correlation": None, "period_std_ref": None, "period_std_other": None}
        if n == 0 or p0 is None:
            return rep
        # Pair mean period (P1 + P2) / 2 from the sums of P1, P2 and their products.
        sm = 0.5 * (a.sx + a.sy)
        ssm = 0.25 * (a.sxx + 2.0 * a.sxy + a.syy)
        sx = _std(n, a.sx, a.sxx)
        sy = _std(n, a.sy, a.syy)
        rep["period_mean"] = _num(p0 + sm / n)
        rep["period_std"] = _num(_std(n, sm, ssm))
        rep["period_range"] = _num(a.tmax - a.tmin)
        rep["period_std_ref"] = _num(sx)
        rep["period_std_other"] = _num(sy)
        if sx is not None and sy is not None and sx > _CORR_FLOOR and sy > _CORR_FLOOR:
            cov = a.sxy / n - (a.sx / n) * (a.sy / n)
            rep["correlation"] = _num(max(-1.0, min(1.0, cov / (sx * sy))))
        return rep

    @staticmethod
    def _free_report(a: _Acc, pr: _Pair) -> dict:
        n = a.np
        rep = {"samples": n, "periods": a.n, "period_ref": None, "period_other": None,
               "period_difference": None}
        if n and pr.p0 is not None:
            p1 = pr.p0 + a.sx / n
            p2 = pr.p0 + a.sy / n
            rep.update(period_ref=_num(p1), period_other=_num(p2),
                       period_difference=_num(p2 - p1))
        return rep
