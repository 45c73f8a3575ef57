"""The twin's record of a case: crossing times as its photogate would stamp them.

:class:`Case` is what the calibration estimates.  :func:`record` runs the C kernel
(:func:`huygens_ros.sim.fast.simulate`, bit-identical to the reference) and turns each
kick into the gate crossing that follows it: after the kick at q = -mu/omega^2 the swing
rises with the velocity v it was kicked to and passes the gate at q = 0 a phase
asin(mu/(omega v)) later (0.4-0.6 ms at the paper's values).  The kernel does not hand
out v, so :func:`record` takes the limit cycle's v_f: the gate's lag then moves by less
than 0.2 ms between a free and a pumped swing, slowly and alike in both clocks, and the
summaries the fit uses (differences of crossing times) do not see it.
:func:`exact_record` takes each kick's own velocity from the reference core and is what the
validation's data are made with.  The board's error is drawn as the photogate node draws
it (one stream per gate, normal, std ``gate``) and the stamp rounded to the nanosecond.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from huygens_ros.lab.calibrate.data import Record, from_times
from huygens_ros.sim import fast
from huygens_ros.sim.params import PAPER_H, PAPER_MU, PAPER_OMEGA, ClockParams, WallParams
from huygens_ros.sim.wall import Wall

_GATE_STREAM = 0x6A7E  # the photogate node's: one stream per gate from (seed, clock, this)


@dataclass(frozen=True)
class Case:
    """Two clocks on one wall: omega +- eps, coupling alpha, phase noise rho, gate error."""

    omega: float = PAPER_OMEGA
    eps: float = 0.0
    alpha: float = 0.0
    rho: float = 0.0
    gate: float = 0.0  # s, std of each gate's timing error
    mu: float = PAPER_MU
    h: float = PAPER_H
    phase2: float = 0.0  # clock 2's initial phase (rad); clock 1 starts just after a kick

    def clocks(self) -> tuple[ClockParams, ClockParams]:
        return (ClockParams(omega=self.omega + self.eps, mu=self.mu, h=self.h, noise=self.rho),
                ClockParams(omega=self.omega - self.eps, mu=self.mu, h=self.h, noise=self.rho,
                            initial_phase=self.phase2))

    def wall(self) -> WallParams:
        return WallParams.uniform(2, self.alpha)

    def with_(self, **changes: float) -> Case:
        return replace(self, **changes)


def gate_lag(clock: ClockParams, v: float) -> float:
    """Time from a kick to the gate crossing at q = 0, for a swing kicked to velocity v."""
    return math.asin(min(1.0, clock.mu / (clock.omega * v))) / clock.omega


def _stamped(case: Case, crossings: list[np.ndarray], seed: int) -> list[np.ndarray]:
    out = []
    for k, t in enumerate(crossings):
        if case.gate > 0.0:
            rng = np.random.default_rng([seed, k, _GATE_STREAM])
            t = t + case.gate * rng.standard_normal(len(t))
        # As the photogate node stamps: to the nanosecond, never before 0.
        out.append(np.maximum(np.round(t * 1e9), 0.0) / 1e9)
    return out


def _first(clock: ClockParams) -> list[float]:
    """The crossing before the first kick: a clock that starts past its kick point but short
    of the gate (clock 1 at phase 0) crosses it at once, on the swing it starts with."""
    v = clock.v_f if clock.amplitude is None else clock.amplitude
    phase = clock.initial_phase % (2.0 * math.pi)
    lag = gate_lag(clock, v) * clock.omega
    return [(lag - phase) / clock.omega] if phase < lag else []


def _as_record(case: Case, crossings: list[np.ndarray], seed: int, source: str) -> Record:
    crossings = [np.concatenate([_first(c), t]) for c, t in zip(case.clocks(), crossings,
                                                                  strict=True)]
    times = _stamped(case, crossings, seed)
    cycles = [np.arange(len(t), dtype=np.int64) for t in times]
    return from_times(times, cycles, source=source, measured=False)


def kicks(case: Case, periods: int, seed: int) -> list[np.ndarray]:
    run = fast.simulate(case.clocks(), case.wall(), periods=periods, seed=seed)
    return [np.asarray(k, dtype=float) for k in run.kicks]


def record(case: Case, periods: int, *, seed: int) -> Record:
    """The twin's crossings over clock 1's first `periods` periods (C kernel)."""
    ks = kicks(case, periods, seed)
    lagged = [k + gate_lag(c, c.v_f) for k, c in zip(ks, case.clocks(), strict=True)]
    return _as_record(case, lagged, seed, "twin")


def exact_record(case: Case, periods: int, *, seed: int) -> Record:
    """As :func:`record`, each crossing from its own kick's velocity (reference core)."""
    clocks = case.clocks()
    wall = Wall(clocks, case.wall(), seed=seed)
    out: list[list[float]] = [[], []]

    def on_kick(i: int, t: float) -> None:
        # Right after the kick the swing rises from the kick point with velocity R.
        out[i].append(t + gate_lag(clocks[i], wall.pendulums[i].R))

    wall.run(periods=periods, on_kick=on_kick)
    return _as_record(case, [np.array(x) for x in out], seed, "twin (reference core)")


def start_phase(data: Record) -> float:
    """Clock 2's initial phase that starts the twin where the data start: D_0 in (0, 1]."""
    d0 = float(data.delay(1)[1][0])
    frac = d0 - math.ceil(d0) + 1.0  # in (0, 1]
    return float((2.0 * math.pi * (1.0 - frac)) % (2.0 * math.pi))
