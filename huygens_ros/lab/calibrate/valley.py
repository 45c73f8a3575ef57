"""The 95 % region followed along its valley, beyond the zoom's last box.

Where the statistics fix a combination of eps and alpha better than each (a lock: its
phase is a curve in (eps, alpha)), the region is a long thin valley, and the zoom's last
box, sized on the valley's width, holds only a piece of its length: the projection of
that piece on an axis is too short.  So the region is walked, a profile with the other
parameter re-optimised: from the estimate along the valley's axis (the least-curved
direction of d in the statistics' quadratic model, Gauss-Newton), each step a row of
points across the valley, the least d of the row the next step's start (so the walk
follows a curved valley), until no point of a row passes the test.  Each point is judged
as the grid's are (same seeds, same covariance, same critical value).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from huygens_ros.lab.calibrate.inference import (
    ALPHA_MAX,
    MEAN_SEEDS,
    Metric,
    Stage,
    _Fitter,
    _seeds,
    distance,
)

STEPS = 6  # rows per direction at most
ACROSS = (-2.0, -1.0, 0.0, 1.0, 2.0)  # a row's points, in the valley's modelled half-widths


@dataclass
class Point:
    eps: float
    alpha: float
    passes: bool
    half: tuple[float, float]  # half the step that reached it, per axis: its cell
    omega: float  # the omega that gives the twin of this point the data's mean period


def _axes(stage: Stage, metric: Metric, best: tuple[float, float], threshold: float
          ) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The valley's axis and its normal (in eps, alpha) and the model's half-length along
    each: where d would rise by the critical value."""
    assert stage.model is not None
    j = stage.model.jacobian(*best)
    h = j.T @ np.linalg.pinv(metric.cov, rcond=1e-10) @ j / (1.0 + 1.0 / MEAN_SEEDS)
    # In box units, so that eps and alpha weigh alike in the eigenvectors.
    scale = np.array(stage.model.half)
    hs = h * np.outer(scale, scale)
    lam, vec = np.linalg.eigh(hs)
    lam = np.maximum(lam, 1e-12 * max(float(lam.max()), 1e-300))
    along, across = vec[:, 0] * scale, vec[:, 1] * scale
    return (along, across, float(np.sqrt(threshold / lam[0])),
            float(np.sqrt(threshold / lam[1])))


def _limits(first: Stage) -> tuple[float, float, float, float]:
    """The walk stays within the first stage's box in eps and [0, ALPHA_MAX] in alpha."""
    return float(first.eps[0]), float(first.eps[-1]), 0.0, ALPHA_MAX


def walk(fitter: _Fitter, stages: list[Stage], metric: Metric, best: tuple[float, float],
         data_period: float) -> list[Point]:
    final = stages[-1]
    if final.model is None:
        return []
    threshold = metric.threshold
    along, across, length, width = _axes(final, metric, best, threshold)
    lim = _limits(stages[0])
    observed = fitter.problem.observed
    omega = fitter.problem.base.omega
    points: list[Point] = []
    for sign in (-1.0, 1.0):
        pos = np.array(best)
        direction = sign * along
        step = 0.5 * length
        for _ in range(STEPS):
            centre = pos + step * direction
            row = [centre + o * width * across for o in ACROSS]
            row = [p for p in row if lim[0] <= p[0] <= lim[1] and lim[2] <= p[1] <= lim[3]]
            if not row:
                break
            sims = fitter.run_points([(float(p[0]), float(p[1])) for p in row],
                                     _seeds(MEAN_SEEDS, 0))
            d = distance(sims, observed, metric.cov, records=MEAN_SEEDS)
            d_own = distance(sims, observed, metric.cov, records=MEAN_SEEDS, own_spread=True)
            ok = np.minimum(d, d_own) <= threshold
            moved = step * direction
            half = (0.5 * max(abs(float(moved[0])), width * abs(float(across[0]))),
                    0.5 * max(abs(float(moved[1])), width * abs(float(across[1]))))
            periods = sims[..., -1].mean(axis=-1)
            points += [Point(float(p[0]), float(p[1]), bool(k), half,
                             omega * float(t) / data_period)
                       for p, k, t in zip(row, ok, periods, strict=True)]
            if not ok.any():
                break
            nxt = row[int(np.argmin(d))]
            turned = nxt - pos
            norm = float(np.hypot(*(turned / np.array(final.model.half))))
            if norm > 0:  # follow the valley where it bends
                direction = turned / norm * float(np.hypot(*(direction / np.array(
                    final.model.half))))
            pos = nxt
            step *= 1.5  # a long valley is crossed in few rows; its end found to a step
    return points
