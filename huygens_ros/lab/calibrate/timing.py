"""The gates' timing error, the phase noise and the common noise, from the periods alone.

A clock's measured period is ``p_n = T_n + e_{n+1} - e_n``: ``T_n`` its true period and
``e_n`` the board's error at crossing n (independent, std sigma).  The phase noise turns
each swing by an independent N(0, rho^2/2) (the twin's rule, docs/PHYSICS.md), which
changes ``T_n`` by -delta_n/omega; a common disturbance ``noise_common`` (std c, one draw
per cycle number, felt by every clock) adds the same -c_n/omega to every clock's period.
The coupling moves the periods too, but slowly (hundreds of cycles), so it adds nearly the
same amount to the autocovariances at lags 0, 1 and 2.  With ``g_l`` the autocovariance
at lag l and ``x_l`` the cross-covariance of two clocks' periods at lag l:

    sigma^2 = g_2 - g_1                     (white error, smooth terms cancel)
    var T   = g_0 + 2 g_1 - 3 g_2           = (rho^2/2 + c^2) / omega^2
    c^2     = omega^2 (sum_{|l|<=2} x_l - 5 x_far)

Intervals are from batch means (batches of 200 cycles, far longer than any correlation
that matters here; shorter in a record of fewer than 2000) through the delta method,
clipped at zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from huygens_ros.lab.calibrate.data import Record

BATCH = 200  # cycles per batch of the batch-means errors
MIN_BATCH = 20
Z95 = 1.959963984540054
_FAR = 8  # the cross-covariance this far apart holds only the slow, smooth part


@dataclass(frozen=True)
class Estimate:
    value: float
    lo: float
    hi: float

    def record(self) -> dict[str, object]:
        return {"value": self.value, "ci95": [self.lo, self.hi]}


def periods(rec: Record, k: int) -> np.ndarray:
    """Clock k's single periods on its cycle grid (NaN where a crossing is missing)."""
    t = rec.dense(k)
    return np.diff(t)


def _products(x: np.ndarray, y: np.ndarray, lag: int) -> np.ndarray:
    """x_n * y_{n+lag} with both present (lag may be negative), x and y centred."""
    if lag < 0:
        return _products(y, x, -lag)
    n = min(len(x), len(y) - lag)
    return np.asarray(x[:n] * y[lag:lag + n])


def _batched(values: list[np.ndarray], weights: list[float]) -> tuple[float, float]:
    """Mean of sum_i w_i * values_i (each a per-cycle product series) and its std error."""
    n = min(len(v) for v in values)
    combo = np.zeros(n)
    for v, w in zip(values, weights, strict=True):
        combo += w * v[:n]
    ok = ~np.isnan(combo)
    mean = float(np.mean(combo[ok]))
    size = max(MIN_BATCH, min(BATCH, n // 10))  # at least ten batches of a short record
    nb = max(2, n // size)
    means = []
    for b in range(nb):
        part = combo[b * size:(b + 1) * size]
        part = part[~np.isnan(part)]
        if len(part):
            means.append(float(np.mean(part)))
    return mean, float(np.std(means, ddof=1) / math.sqrt(len(means)))


def _centred(p: np.ndarray) -> np.ndarray:
    return np.asarray(p - np.nanmean(p))


def _sqrt_estimate(var: float, se: float) -> Estimate:
    """sqrt of a variance estimate and its interval, the interval clipped at zero."""
    lo, hi = var - Z95 * se, var + Z95 * se
    return Estimate(math.sqrt(max(var, 0.0)), math.sqrt(max(lo, 0.0)), math.sqrt(max(hi, 0.0)))


def gate_error(rec: Record) -> Estimate:
    """sigma (s) of the gates' timing error, taken alike for every gate."""
    return _sqrt_estimate(*_batched(*_gate_series(rec)))


def period_variance(rec: Record) -> tuple[float, float]:
    """var T_n (s^2) averaged over the clocks, and its std error."""
    series, weights = [], []
    for k in range(rec.clocks):
        x = _centred(periods(rec, k))
        series += [_products(x, x, 0), _products(x, x, 1), _products(x, x, 2)]
        weights += [1.0 / rec.clocks, 2.0 / rec.clocks, -3.0 / rec.clocks]
    return _batched(series, weights)


def common_variance(rec: Record) -> tuple[float, float]:
    """c^2/omega^2 (s^2): what every pair of clocks' periods share, and its std error."""
    series, weights = [], []
    pairs = [(i, j) for i in range(rec.clocks) for j in range(i + 1, rec.clocks)]
    for i, j in pairs:
        x, y = _centred(periods(rec, i)), _centred(periods(rec, j))
        for lag in range(-2, 3):
            series.append(_products(x, y, lag))
            weights.append(1.0 / len(pairs))
        for lag in (-_FAR, _FAR):
            series.append(_products(x, y, lag))
            weights.append(-2.5 / len(pairs))
    return _batched(series, weights)


@dataclass(frozen=True)
class Noise:
    gate: Estimate  # s
    rho: Estimate  # rad per cycle
    common: Estimate  # rad per cycle

    def record(self) -> dict[str, object]:
        return {"timing_uncertainty": self.gate.record(), "rho": self.rho.record(),
                "noise_common": self.common.record()}


def noise(rec: Record, omega: float) -> Noise:
    """The three noise strengths, omega converting period variance to phase variance."""
    w2 = omega * omega
    vt, vt_se = period_variance(rec)
    vc, vc_se = common_variance(rec)
    common = _sqrt_estimate(w2 * vc, w2 * vc_se)
    # rho^2/2 = omega^2 var T - c^2; the two estimates' errors add (a bound: they correlate).
    rho = _sqrt_estimate(2.0 * (w2 * vt - max(w2 * vc, 0.0)),
                         2.0 * w2 * math.hypot(vt_se, vc_se))
    return Noise(gate=gate_error(rec), rho=rho, common=common)


# -- through the twin ---------------------------------------------------------------------------
CORRECTION_RECORDS = 24


def _made_with(n: Noise) -> np.ndarray:
    """What the twin's records were made with: sigma^2, rho^2, and no common noise (the
    twin cannot make it; its records give the estimator's reading of none)."""
    return np.array([n.gate.value**2, n.rho.value**2, 0.0])


def _signed_squares(rec: Record, omega: float) -> np.ndarray:
    """The three variance estimates before clipping at zero (sigma^2, rho^2, c^2)."""
    w2 = omega * omega
    g, _ = _batched(*_gate_series(rec))
    vt, _ = period_variance(rec)
    vc, _ = common_variance(rec)
    return np.array([g, 2.0 * (w2 * vt - max(w2 * vc, 0.0)), w2 * vc])


def corrected(data: Record, omega: float, twins: list[Record], used: Noise) -> Noise:
    """The moments corrected by the twin: what the same estimator gives on the twin's
    records at the calibrated case, against what those records were made with.

    The coupling turns part of each cycle's noise into the next cycle's period (the knock
    lands at a phase the noise just moved), which the lag combinations above do not
    cancel: the gate error and rho read off a coupled, noisy pair are biased, by an
    amount only the model knows.  The twin's records give that bias and the estimator's
    spread (a parametric bootstrap), and the interval is taken from that spread.
    """
    raw = _signed_squares(data, omega)
    sims = np.array([_signed_squares(t, omega) for t in twins])
    bias = sims.mean(axis=0) - _made_with(used)
    spread = sims.std(axis=0, ddof=1)
    est = raw - bias
    out = [_sqrt_estimate(float(e), float(s)) for e, s in zip(est, spread, strict=True)]
    return Noise(gate=out[0], rho=out[1], common=out[2])


def _gate_series(rec: Record) -> tuple[list[np.ndarray], list[float]]:
    series, weights = [], []
    for k in range(rec.clocks):
        x = _centred(periods(rec, k))
        series += [_products(x, x, 2), _products(x, x, 1)]
        weights += [1.0 / rec.clocks, -1.0 / rec.clocks]
    return series, weights
