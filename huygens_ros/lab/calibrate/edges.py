"""The region's edges tested again, each point with its own covariance.

The grid's test judges every point by the covariance of the statistics at the best point
(and, as a cheap second look, by its own 8 records' spread with the best point's
correlations).  Under phase noise that covariance belongs to one regime: a best point
far on the other side of zero (a pair that slips or locks the other way) has statistics
that scatter and correlate unlike those of a pair locking as the data's clocks do, and a
point like the truth is rejected for the best point's shape of scatter, not for the data.
So beyond each side of a grid's region, column by column outwards (the other parameter
re-optimised: the column's points of least d), each point gets its own test: the mean of
its 8 grid records against a covariance from 32 more records of that point (independent
seeds), under Hotelling's T^2 critical value, exact for Gaussian statistics.  The
region grows by every point that passes; a side stops at the first column none passes.
"""

from __future__ import annotations

import numpy as np

from huygens_ros.lab.calibrate.inference import (
    COV_SEEDS,
    MEAN_SEEDS,
    Stage,
    _Fitter,
    _floor,
    _seeds,
    distance,
    hotelling_95,
)
from huygens_ros.lab.calibrate.valley import Point

PER_COLUMN = 2  # a column's candidates: its points of least d


def own_test(fitter: _Fitter, points: list[tuple[float, float]]) -> tuple[np.ndarray,
                                                                          np.ndarray]:
    """(passes, mean pair period) per point, each judged by its own covariance."""
    observed = fitter.problem.observed
    k = len(observed)
    means = fitter.run_points(points, _seeds(MEAN_SEEDS, 0))
    covs = fitter.run_points(points, _seeds(COV_SEEDS, 1000))
    threshold = hotelling_95(k, COV_SEEDS)
    passes = []
    for m, c in zip(means, covs, strict=True):
        cov = np.cov(c[:, :k], rowvar=False) + np.diag(_floor(observed) ** 2)
        passes.append(float(distance(m[None], observed, cov, records=MEAN_SEEDS)[0])
                      <= threshold)
    return np.array(passes), means[..., -1].mean(axis=-1)


def _candidates(stage: Stage, axis: int, k: int) -> list[tuple[float, float]]:
    d = np.minimum(stage.d, stage.d_own)
    line = d[k, :] if axis == 0 else d[:, k]
    best = np.argsort(line)[:PER_COLUMN]
    if axis == 0:
        return [(float(stage.eps[k]), float(stage.alpha[j])) for j in best]
    return [(float(stage.eps[j]), float(stage.alpha[k])) for j in best]


def extend(fitter: _Fitter, stage: Stage, data_period: float) -> list[Point]:
    region = stage.region
    half = (0.5 * float(stage.eps[1] - stage.eps[0]),
            0.5 * float(stage.alpha[1] - stage.alpha[0]))
    omega = fitter.problem.base.omega
    out: list[Point] = []
    for axis in (0, 1):
        inside = np.nonzero(region.any(axis=1 - axis))[0]
        if not len(inside):
            continue
        size = region.shape[axis]
        for start, step in ((int(inside.min()) - 1, -1), (int(inside.max()) + 1, 1)):
            k = start
            while 0 <= k < size:
                points = _candidates(stage, axis, k)
                passes, periods = own_test(fitter, points)
                out += [Point(e, a, bool(p), half, omega * float(t) / data_period)
                        for (e, a), p, t in zip(points, passes, periods, strict=True)]
                if not passes.any():
                    break
                k += step
    return out
