"""What the fit compares between data and twin: statistics of the phase difference.

phi_n = 2 pi D_n, D_n the delay of clock 2 behind clock 1 in periods (paired by cycle
number, so phi is unwrapped).  The statistics are the moments of the paper's per-cycle
phase map ``dphi = a + b sin phi + (noise)`` that stay defined in every regime, locked,
slipping, escaping or noise-free, each a plain average over the record:

* drift: (phi_end - phi_start) / cycles (slips and escapes; eps when unlocked);
* <cos phi>, <sin phi>: where the pair spends its time (the locked phase; the lingering
  near opposition of a slipping pair);
* <dphi_m cos phi>, <dphi_m sin phi> / m over m = 16 cycles: how the phase moves
  depending on where it is (the phase response, alpha; the restoring rate);
* the detrended <(dphi_M - M drift)^2>/M at M = 256: diffusion against confinement (a
  locked pair's spread stops growing; a free one's does not).
"""

from __future__ import annotations

import math

import numpy as np

from huygens_ros.lab.calibrate.data import Record

SHORT, LONG = 16, 256
NAMES = ("drift", "cos", "sin", "dcos", "dsin", "diff256")


def phase(rec: Record) -> tuple[np.ndarray, np.ndarray]:
    """(cycles, phi) where both clocks crossed."""
    cycles, d = rec.delay(1)
    return cycles, 2.0 * math.pi * d


def _dense(cycles: np.ndarray, phi: np.ndarray) -> np.ndarray:
    out = np.full(int(cycles[-1]) + 1, np.nan)
    out[cycles] = phi
    return out


def _lagged(dense: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """(phi_n, phi_{n+m} - phi_n) wherever both are present."""
    a, b = dense[:-m], dense[m:]
    ok = ~(np.isnan(a) | np.isnan(b))
    return a[ok], b[ok] - a[ok]


def summaries(rec: Record) -> np.ndarray:
    cycles, phi = phase(rec)
    span = float(cycles[-1] - cycles[0])
    drift = float(phi[-1] - phi[0]) / span
    dense = _dense(cycles, phi)
    p16, d16 = _lagged(dense, SHORT)
    p256, d256 = _lagged(dense, LONG)
    return np.array([
        drift,
        float(np.mean(np.cos(phi))),
        float(np.mean(np.sin(phi))),
        float(np.mean(d16 * np.cos(p16))) / SHORT,
        float(np.mean(d16 * np.sin(p16))) / SHORT,
        float(np.mean((d256 - LONG * drift) ** 2)) / LONG if len(d256) else 0.0,
    ])


def restrict(sim: Record, like: Record) -> Record:
    """The twin's record with only the cycles the data hold (and no more cycles)."""
    times, cycles = [], []
    for k in range(sim.clocks):
        keep = np.isin(sim.cycles[k], like.cycles[k])
        times.append(sim.times[k][keep])
        cycles.append(sim.cycles[k][keep])
    return Record(times=times, cycles=cycles, source=sim.source, measured=False)
