"""Intervals from the fit's grid: the 95 % region's projections, and omega's range.

eps's and alpha's intervals are the projections of the 95 % region (:mod:`.inference`)
on each axis, widened by half a grid cell on each side (the grid cannot say more), or of
the region of the statistics' quadratic model inside the box where that reaches further
(a thin diagonal valley of good fits that the grid's points straddle).  Where
the region touches the edge of the final grid, the previous, wider stage decides that
side: an interval is never cut short by the zoom.  Points found passing beyond the
grids (:mod:`.valley` along the region's valley, :mod:`.edges` each by its own
covariance) widen the intervals by half the step that reached them.  omega's interval
holds every omega that makes the twin's mean period the data's at a point of the region,
widened by the scatter of the mean period among the twin's records (every stage's
region: the coarse ones keep it honest where the zoom went too far).
"""

from __future__ import annotations

import math

import numpy as np

from huygens_ros.lab.calibrate.inference import Fit, Stage
from huygens_ros.lab.calibrate.timing import Z95, Estimate


def _model_interval(stage: Stage, axis: int) -> tuple[float, float, bool, bool] | None:
    """The same from the statistics' model inside the box (a valley thinner than a cell)."""
    m = stage.model
    if m is None:
        return None
    ok = m.inside & (m.d <= stage.threshold)
    if not ok.any():
        return None
    values = (m.eps if axis == 0 else m.alpha)[ok]
    box = (m.eps if axis == 0 else m.alpha)[m.inside]
    step = (box.max() - box.min()) / 200.0
    lo, hi = float(values.min()), float(values.max())
    return lo, hi, lo <= box.min() + step, hi >= box.max() - step


def _interval(stage: Stage, axis: int) -> tuple[float, float, bool, bool]:
    """(lo, hi, lo at the grid's edge, hi at the grid's edge): the grid's region and the
    model's, whichever reaches further."""
    lo, hi, lo_edge, hi_edge = _grid_interval(stage, axis)
    model = _model_interval(stage, axis)
    if model is not None:
        if model[0] < lo:
            lo, lo_edge = model[0], model[2]
        if model[1] > hi:
            hi, hi_edge = model[1], model[3]
    return lo, hi, lo_edge, hi_edge


def _grid_interval(stage: Stage, axis: int) -> tuple[float, float, bool, bool]:
    """(lo, hi, lo at the grid's edge, hi at the grid's edge)."""
    values = stage.eps if axis == 0 else stage.alpha
    inside = np.nonzero(stage.region.any(axis=1 - axis))[0]
    if not len(inside):  # nothing passes: the best point alone, a cell wide
        best = stage.d.min(axis=1 - axis)
        inside = np.array([int(np.argmin(best))])
    half = 0.5 * (values[1] - values[0])
    i, j = int(inside.min()), int(inside.max())
    return (float(values[i] - half), float(values[j] + half), i == 0,
            j == len(values) - 1)


def profile_interval(fit: Fit, axis: int, *, low: float = -math.inf) -> Estimate:
    """eps (axis 0) or alpha (axis 1): the estimate and its 95 % interval."""
    value = fit.eps if axis == 0 else fit.alpha
    lo, hi, lo_edge, hi_edge = _interval(fit.final, axis)
    for stage in reversed(fit.stages[:-1]):
        if not (lo_edge or hi_edge):
            break
        wlo, whi, wlo_edge, whi_edge = _interval(stage, axis)
        if lo_edge:
            lo, lo_edge = min(lo, wlo), wlo_edge
        if hi_edge:
            hi, hi_edge = max(hi, whi), whi_edge
    for p in fit.valley:  # the region beyond the last box, along its valley
        if p.passes:
            at = p.eps if axis == 0 else p.alpha
            lo, hi = min(lo, at - p.half[axis]), max(hi, at + p.half[axis])
    return Estimate(value, max(min(lo, value), low), max(hi, value))


def omega_interval(fit: Fit, data_period: float) -> Estimate:
    omegas = []
    for st in fit.stages:
        region = st.region if st.region.any() else st.d == st.d.min()
        # The omega that gives the twin of each point the data's mean period.
        omegas.append(st.omega * st.period[region] / data_period)
    omegas.append(np.array([p.omega for p in fit.valley if p.passes]))
    every = np.concatenate(omegas)
    spread = float(np.std(fit.cov_sims[:, -1], ddof=1)) / data_period * fit.omega
    return Estimate(fit.omega, min(float(every.min()), fit.omega) - Z95 * spread,
                    max(float(every.max()), fit.omega) + Z95 * spread)
