"""A recording as the calibration reads it: each clock's crossing times and cycle numbers.

A bag (``run --record`` or ``import``) gives its ``/photogate/crossings``; any file that
``huygens-rig import`` takes is read and cleaned the same way (:mod:`huygens_ros.lab.logs`,
:mod:`huygens_ros.lab.cleaning`), so a missed crossing stays missing and the cycle count
across it keeps the two clocks' pairing true.  Only the stretch in which every clock runs
is kept: a clock stopped by hand ends the calibrated record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from huygens_ros.errors import BagError, HuygensError
from huygens_ros.lab import cleaning, logs
from huygens_ros.lab.synthetic import twin_crossings

MIN_CYCLES = 200  # fewer paired cycles say nothing about the coupling


class CalibrationError(HuygensError):
    """The data or the options cannot be calibrated: the message names the culprit."""


@dataclass
class Record:
    """Crossing times (s) and cycle numbers of clocks 1..N over their common stretch.

    Every clock's cycle n follows clock 1's cycle n by at most one period (0 < D <= 1 at
    the start); the earliest cycle of any clock is 0.
    """

    times: list[np.ndarray]
    cycles: list[np.ndarray]
    source: str
    measured: bool | None = None
    repairs: dict[str, object] = field(default_factory=dict)

    @property
    def clocks(self) -> int:
        return len(self.times)

    @property
    def span(self) -> int:
        """Cycles from the first to the last crossing of clock 1."""
        return int(self.cycles[0][-1] - self.cycles[0][0])

    def mean_period(self, k: int) -> float:
        c, t = self.cycles[k], self.times[k]
        return float((t[-1] - t[0]) / (c[-1] - c[0]))

    def pair_period(self) -> float:
        return float(np.mean([self.mean_period(k) for k in range(self.clocks)]))

    def dense(self, k: int, length: int | None = None) -> np.ndarray:
        """Clock k's times on its cycle grid 0..length-1 (NaN where missing)."""
        n = int(self.cycles[k][-1]) + 1 if length is None else length
        out = np.full(n, np.nan)
        keep = self.cycles[k] < n
        out[self.cycles[k][keep]] = self.times[k][keep]
        return out

    def delay(self, k: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """(cycles, D) of clock k behind clock 1 in periods, where both crossed."""
        common, i1, ik = np.intersect1d(self.cycles[0], self.cycles[k], return_indices=True)
        d = (self.times[k][ik] - self.times[0][i1]) / self.pair_period()
        return common, d


def from_times(times: list[np.ndarray], cycles: list[np.ndarray], *, source: str,
               measured: bool | None = None) -> Record:
    """A Record from cleaned clocks: cut to the common stretch, cycles renumbered."""
    if len(times) < 2:
        raise CalibrationError(f"{source}: holds {len(times)} clock; calibration needs two")
    start = max(float(t[0]) for t in times)
    end = min(float(t[-1]) for t in times)
    cut_t: list[np.ndarray] = []
    cut_c: list[np.ndarray] = []
    for k, (t, c) in enumerate(zip(times, cycles, strict=True)):
        # Each clock keeps what lies in the stretch every clock covers, with one period of
        # slack, so that the earliest crossing of each clock is in.
        period = float(np.median(np.diff(t)[np.diff(c) == 1]))
        keep = (t >= start - period) & (t <= end + period)
        if keep.sum() < MIN_CYCLES:
            raise CalibrationError(f"{source}: clock_{k + 1} has {int(keep.sum())} crossings "
                                   f"while every clock runs; at least {MIN_CYCLES} needed")
        cut_t.append(np.asarray(t[keep], dtype=float))
        cut_c.append(np.asarray(c[keep], dtype=np.int64))
    return _aligned(cut_t, cut_c, source, measured)


def _aligned(times: list[np.ndarray], cycles: list[np.ndarray], source: str,
             measured: bool | None) -> Record:
    ref_t, ref_c = times[0], cycles[0] - cycles[0][0]
    period = float((ref_t[-1] - ref_t[0]) / ref_c[-1])
    out_c = [ref_c]
    for t, c in zip(times[1:], cycles[1:], strict=True):
        c = c - c[0]
        # Clock 1's cycle n0 is the last at or before this clock's first crossing.
        lag = (t[0] - ref_t[0]) / period
        n0 = math.ceil(lag) - 1
        out_c.append(c + n0)
    low = min(int(c[0]) for c in out_c)
    return Record(times=times, cycles=[c - low for c in out_c], source=source,
                  measured=measured)


def _from_clean(clocks: list[cleaning.CleanClock], source: str, measured: bool | None
                ) -> Record:
    if len(clocks) < 2:
        raise CalibrationError(f"{source}: holds {len(clocks)} clock; calibration needs two")
    rec = from_times([np.array(c.times) for c in clocks], [np.array(c.cycles) for c in clocks],
                     source=source, measured=measured)
    rec.repairs = {c.name: c.record() for c in clocks}
    return rec


def _is_bag(path: Path) -> bool:
    return path.is_dir() or path.suffix == ".mcap"


def _bag_record(path: Path) -> Record:
    from huygens_ros.bag.reader import open_bag

    bag = open_bag(path)
    measured = bool(bag.metadata.get("measured", False))
    stamps = twin_crossings(path)
    if len(stamps) < 2:
        raise CalibrationError(f"{path}: has crossings of {len(stamps)} clock(s) on "
                               "/photogate/crossings; calibration needs two")
    times = {k: [s / 1e9 for s in v] for k, v in stamps.items()}
    where = {k: f"{path} (clock_{k})" for k in times}
    return _from_clean(cleaning.clean(times, where=where), str(path), measured)


def load(path: Path) -> Record:
    """The recording at `path`: a bag, or a photogate log as `import` reads it."""
    try:
        if _is_bag(path):
            return _bag_record(path)
        rec = logs.read([path])
        where = {k: str(path) for k in rec.times}
        return _from_clean(cleaning.clean(rec.times, where=where), str(path), True)
    except (BagError, logs.RecordingError) as exc:
        raise CalibrationError(str(exc)) from None
