"""eps and alpha by simulation: the twin's phase statistics matched on a zooming grid.

For a candidate (eps, alpha), with omega, rho and the gate error at their estimates, the
twin (C kernel) makes ``MEAN_SEEDS`` records of the data's length from the data's start,
restricted to the cycles the data hold; their mean statistics (:mod:`.summaries`) are
compared with the data's:

    d = r' C^-1 r / (1 + 1/MEAN_SEEDS),   r = mean(twin) - data, scaled

C the statistics' covariance from ``COV_SEEDS`` records at the current best point (the
estimate is the grid point of least d: simulated method of moments with its optimal
weight).  The same seeds at every point (common random numbers) keep d smooth in the
parameters.  The 95 % region is a Monte Carlo test inverted: a point is in when d, or d
with the point's own spread (a locked pair's statistics scatter far less than a slipping
pair's), is under the 95 % quantile of d for data sets of the best point (its
``COV_SEEDS`` records against their mean), and never under Hotelling's T^2 quantile for a
covariance estimated from ``COV_SEEDS`` records (:func:`hotelling_95`).  An interval is
the region's projection: conservative, and never narrower than the data support.  The
grid starts wide and zooms: each stage spans the cells with d under ``ZOOM`` thresholds
(one cell more on each side), until the region stops shrinking.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from huygens_ros.lab.calibrate import summaries
from huygens_ros.lab.calibrate.data import Record
from huygens_ros.lab.calibrate.twin import Case, record

MEAN_SEEDS = 8
COV_SEEDS = 32
GRID = 7
ZOOM = 2.0  # the next grid spans every cell with d under this many thresholds
SHRINK = 2.0  # a grid that no point fits: the next is this much smaller, on the model's best
SURROGATE = 301
FLOOR = 2e-3
MAX_STAGES = 14
SEED_BASE = 1_000_000  # the fit's own seeds: never a data set's
ALPHA_MAX = 2.0e-3  # above ~2.26e-3 the knocks outrun friction (amplitude runaway)
EPS_MIN_RANGE = 4.0e-3

Task = tuple[Callable[..., Any], tuple[object, ...]]
Mapper = Callable[[Sequence[Task]], list[Any]]


def serial(tasks: Sequence[Task]) -> list[Any]:
    return [fn(*args) for fn, args in tasks]


def point_task(case: dict[str, float], cycles: list[np.ndarray], periods: int,
               seeds: list[int]) -> list[list[float]]:
    """Statistics (and the pair's mean period, last) of the twin at one case, per seed."""
    like = Record(times=[c.astype(float) for c in cycles], cycles=cycles, source="data")
    out = []
    for seed in seeds:
        sim = summaries.restrict(record(Case(**case), periods, seed=seed), like)
        out.append([*summaries.summaries(sim).tolist(), sim.pair_period()])
    return out


@dataclass
class Problem:
    """The data's statistics and what the twin is run with besides eps and alpha."""

    data: Record
    base: Case
    observed: np.ndarray = field(init=False)
    periods: int = field(init=False)

    def __post_init__(self) -> None:
        self.observed = summaries.summaries(self.data)
        self.periods = int(self.data.cycles[0][-1]) + 2

    def tasks(self, points: Sequence[tuple[float, float]], seeds: list[int]) -> list[Task]:
        cycles = [np.asarray(c) for c in self.data.cycles]
        return [(point_task, (asdict(self.base.with_(eps=e, alpha=a)), cycles, self.periods,
                              seeds)) for e, a in points]


@dataclass
class Stage:
    eps: np.ndarray  # grid axes
    alpha: np.ndarray
    d: np.ndarray  # (eps, alpha): d under the best point's covariance (the estimate)
    d_own: np.ndarray  # d with each point's own spread
    threshold: float  # the 95 % region: d or d_own under it
    period: np.ndarray  # the twin's mean pair period at each point
    omega: float = 0.0  # the omega the stage's records were made with
    model: Surrogate | None = None  # the statistics' quadratic model over the box

    @property
    def fits(self) -> bool:
        """Some point of the grid passes the test: the twin can make data like these."""
        return bool(min(self.d.min(), self.d_own.min()) <= self.threshold)

    @property
    def region(self) -> np.ndarray:
        if self.fits:
            return np.asarray((self.d <= self.threshold) | (self.d_own <= self.threshold))
        # No point passes (the twin misses something, or the grid is still too coarse):
        # every point within a threshold of the best, rather than a region of one cell.
        return np.asarray(self.d <= self.d.min() + self.threshold)


@dataclass
class Fit:
    eps: float
    alpha: float
    omega: float
    stages: list[Stage]
    metric: Metric
    cov_sims: np.ndarray  # (COV_SEEDS, statistics + period) at the best point
    simulations: int
    # Points tested beyond the grids' regions (valley.walk along the valley, edges.extend
    # by each point's own covariance): valley.Point, those that pass widen the intervals.
    valley: list[Any] = field(default_factory=list)

    @property
    def final(self) -> Stage:
        return self.stages[-1]


def _seeds(n: int, offset: int) -> list[int]:
    return [SEED_BASE + offset + i for i in range(n)]


def _floor(observed: np.ndarray) -> np.ndarray:
    # The resolution asked of a statistic, however little the twin's records scatter
    # (noise-free data): 0.2 % of it.  Finer than any noisy record resolves, coarse
    # enough that the valley of good fits is a few cells wide, not a crack between them.
    return np.asarray(FLOOR * np.abs(observed) + 1e-6)


@dataclass
class Metric:
    """The statistics' covariance at the best point, and the null distribution of d there."""

    cov: np.ndarray
    threshold: float  # d a data set of the best point stays under 95 % of the time

    @classmethod
    def at(cls, sims: np.ndarray, observed: np.ndarray) -> Metric:
        stats = sims[:, : len(observed)]
        cov = np.cov(stats, rowvar=False) + np.diag(_floor(observed) ** 2)
        null = distance(stats[:, None, :], stats.mean(axis=0), cov, records=0)
        k = len(observed)
        return cls(cov, max(float(np.quantile(null, 0.95)), hotelling_95(k, len(stats))))


def _beta_cdf(x: float, a: float, b: float) -> float:
    """The regularized incomplete beta function I_x(a, b) (a >= 1/2), by quadrature in
    s = sqrt(t / x), which keeps the integrand finite at t = 0."""
    s = np.linspace(0.0, 1.0, 20001)[1:]
    t = x * s * s
    logb = math.lgamma(a) + math.lgamma(b) - math.lgamma(a + b)
    f = np.exp((a - 1) * np.log(t) + (b - 1) * np.log1p(-t) - logb) * 2.0 * x * s
    f = np.concatenate([[2.0 * math.sqrt(x) * math.exp(-logb) if a == 0.5 else 0.0], f])
    return float(np.sum(0.5 * (f[1:] + f[:-1])) / 20000.0)


def hotelling_95(k: int, n: int) -> float:
    """The 95 % quantile of d for Gaussian statistics whose covariance is estimated from n
    records (independent of the data and of the point's mean): Hotelling's T^2 with n - 1
    degrees of freedom, k(n-1)/(n-k) F(k, n-k).  The chi-squared quantile would treat the
    32 records' covariance as exact; with 6 statistics it is 12.6 against 17.7."""
    a, b = 0.5 * k, 0.5 * (n - k)
    lo, hi = 0.0, 1.0
    for _ in range(60):  # bisection on the beta variable x = k F / (k F + n - k)
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _beta_cdf(mid, a, b) < 0.95 else (lo, mid)
    x = 0.5 * (lo + hi)
    f = x / (1.0 - x) * (n - k) / k
    return k * (n - 1) / (n - k) * f


def distance(sims: np.ndarray, observed: np.ndarray, cov: np.ndarray, *, records: int,
             own_spread: bool = False) -> np.ndarray:
    """d of the observed statistics from the mean of each point's records.

    sims: (..., records, statistics).  With `own_spread`, each statistic is scaled by the
    point's own records' std (the correlation stays the best point's): a point whose
    statistics scatter more is judged by its own scatter.  `records` > 0 discounts the
    Monte Carlo error of a mean of that many records.
    """
    stats = sims[..., : len(observed)]
    mean = stats.mean(axis=-2)
    sd0 = np.sqrt(np.diag(cov))
    corr = cov / np.outer(sd0, sd0)
    if own_spread:
        n = stats.shape[-2]
        sd = np.hypot(stats.std(axis=-2, ddof=1), _floor(observed))
        # A std from n records underestimates the spread's inverse square by (n-1)/(n-3).
        scale = sd * math.sqrt((n - 1) / max(n - 3, 1))
    else:
        scale = sd0
    inv = np.linalg.pinv(corr, rcond=1e-10)
    r = (mean - observed) / scale
    d = np.einsum("...i,ij,...j->...", r, inv, r)
    return np.asarray(d / (1.0 + 1.0 / records) if records else d)


def _axis(lo: float, hi: float) -> np.ndarray:
    return np.linspace(lo, hi, GRID)


def _box_of(stage: Stage, keep: np.ndarray) -> tuple[float, float, float, float]:
    ie, ia = np.nonzero(keep)
    de = stage.eps[1] - stage.eps[0]
    da = stage.alpha[1] - stage.alpha[0]
    return (stage.eps[ie.min()] - de, stage.eps[ie.max()] + de,
            max(0.0, stage.alpha[ia.min()] - da), stage.alpha[ia.max()] + da)


def initial_box(problem: Problem) -> tuple[float, float, float, float]:
    """Wide enough for any lock or slip of these clocks; eps from the drift as a start."""
    drift = abs(problem.observed[0])
    e = max(EPS_MIN_RANGE, 3.0 * drift * problem.base.omega / (4.0 * math.pi))
    return -e, e, 0.0, ALPHA_MAX


class _Fitter:
    def __init__(self, problem: Problem, mapper: Mapper) -> None:
        self.problem = problem
        self.mapper = mapper
        self.simulations = 0

    def run_points(self, points: list[tuple[float, float]], seeds: list[int]) -> np.ndarray:
        results = self.mapper(self.problem.tasks(points, seeds))
        self.simulations += len(points) * len(seeds)
        return np.array(results, dtype=float)  # (points, seeds, statistics + 1)

    def at(self, eps: float, alpha: float) -> np.ndarray:
        return np.asarray(self.run_points([(eps, alpha)], _seeds(COV_SEEDS, 1000))[0])

    def stage(self, box: tuple[float, float, float, float]) -> tuple[Stage, np.ndarray]:
        eps, alpha = _axis(box[0], box[1]), _axis(box[2], box[3])
        points = [(float(e), float(a)) for e in eps for a in alpha]
        sims = self.run_points(points, _seeds(MEAN_SEEDS, 0))
        sims = sims.reshape(GRID, GRID, MEAN_SEEDS, -1)
        empty = np.empty((GRID, GRID))
        return Stage(eps, alpha, empty, empty, 0.0, sims[..., -1].mean(axis=-1),
                     self.problem.base.omega), sims

    def refine_omega(self, sims: np.ndarray) -> None:
        """omega that gives the twin the data's mean period (the kernel, not a formula)."""
        p = self.problem
        ratio = float(np.mean(sims[:, -1])) / p.data.pair_period()
        p.base = p.base.with_(omega=p.base.omega * ratio)


def _quadratic_terms(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=-1)


@dataclass
class Surrogate:
    """d of a quadratic model of each statistic over a stage's box, on a fine grid
    reaching half a box beyond it (u, v in [-1.5, 1.5] box half-widths)."""

    eps: np.ndarray  # (SURROGATE, SURROGATE)
    alpha: np.ndarray
    d: np.ndarray
    inside: np.ndarray  # within the stage's own box
    coef: np.ndarray  # (6 terms, statistics): the model in box units u, v
    centre: tuple[float, float]  # the box's centre (eps, alpha)
    half: tuple[float, float]  # the box's half-widths

    def jacobian(self, eps: float, alpha: float) -> np.ndarray:
        """d statistics / d (eps, alpha) of the model at a point: (statistics, 2)."""
        u = (eps - self.centre[0]) / self.half[0]
        v = (alpha - self.centre[1]) / self.half[1]
        du = np.array([0.0, 1.0, 0.0, 2.0 * u, v, 0.0]) @ self.coef / self.half[0]
        dv = np.array([0.0, 0.0, 1.0, 0.0, u, 2.0 * v]) @ self.coef / self.half[1]
        return np.stack([du, dv], axis=-1)

    def best(self) -> tuple[float, float, bool]:
        i, j = np.unravel_index(int(np.argmin(self.d)), self.d.shape)
        return float(self.eps[i, j]), float(self.alpha[i, j]), bool(self.inside[i, j])


def surrogate(stage: Stage, sims: np.ndarray, observed: np.ndarray,
              metric: Metric) -> Surrogate:
    """Noise-free data pin the statistics so tightly that the valley of good fits is far
    thinner than a cell; the statistics themselves are still smooth in (eps, alpha), and
    their model finds the valley between the grid points."""
    ce, he = 0.5 * (stage.eps[-1] + stage.eps[0]), 0.5 * (stage.eps[-1] - stage.eps[0])
    ca, ha = 0.5 * (stage.alpha[-1] + stage.alpha[0]), 0.5 * (stage.alpha[-1] - stage.alpha[0])
    u, v = np.meshgrid((stage.eps - ce) / he, (stage.alpha - ca) / ha, indexing="ij")
    means = sims[..., : len(observed)].mean(axis=-2).reshape(-1, len(observed))
    x = _quadratic_terms(u.ravel(), v.ravel())
    coef, *_ = np.linalg.lstsq(x, means, rcond=None)
    fine = np.linspace(-1.5, 1.5, SURROGATE)
    fu, fv = np.meshgrid(fine, fine, indexing="ij")
    alpha = ca + ha * fv
    model = _quadratic_terms(fu, fv) @ coef
    scale = np.sqrt(np.diag(metric.cov))
    r = (model - observed) / scale
    inv = np.linalg.pinv(metric.cov / np.outer(scale, scale), rcond=1e-10)
    d = np.einsum("...i,ij,...j->...", r, inv, r) / (1.0 + 1.0 / MEAN_SEEDS)
    d[alpha < 0.0] = np.inf
    inside = (np.abs(fu) <= 1.0) & (np.abs(fv) <= 1.0)
    return Surrogate(ce + he * fu, alpha, np.asarray(d), inside, coef, (ce, ca), (he, ha))


def _recentred(box: tuple[float, float, float, float], centre: tuple[float, float, bool]
               ) -> tuple[float, float, float, float]:
    """A box on the model's best: smaller if that lies inside the old box, else only moved
    (a trust region: the model is trusted only where it was fitted)."""
    shrink = SHRINK if centre[2] else 1.0
    he, ha = (box[1] - box[0]) / (2.0 * shrink), (box[3] - box[2]) / (2.0 * shrink)
    return (centre[0] - he, centre[0] + he, max(0.0, centre[1] - ha),
            max(0.0, centre[1] - ha) + 2.0 * ha)


def _judge(stage: Stage, sims: np.ndarray, metric: Metric, observed: np.ndarray) -> None:
    stage.d = distance(sims, observed, metric.cov, records=MEAN_SEEDS)
    stage.d_own = distance(sims, observed, metric.cov, records=MEAN_SEEDS, own_spread=True)
    stage.threshold = metric.threshold
    stage.model = surrogate(stage, sims, observed, metric)


def fit(problem: Problem, *, mapper: Mapper = serial) -> Fit:
    f = _Fitter(problem, mapper)
    box = initial_box(problem)
    stages: list[Stage] = []
    best = (0.0, 0.5 * ALPHA_MAX)
    cov_sims = f.at(*best)
    for k in range(MAX_STAGES):
        stage, sims = f.stage(box)
        _judge(stage, sims, Metric.at(cov_sims, problem.observed), problem.observed)
        i, j = np.unravel_index(int(np.argmin(stage.d)), stage.d.shape)
        best = (float(stage.eps[i]), float(stage.alpha[j]))
        cov_sims = f.at(*best)
        if k == 0:
            f.refine_omega(cov_sims)
        metric = Metric.at(cov_sims, problem.observed)
        _judge(stage, sims, metric, problem.observed)
        stages.append(stage)
        i, j = np.unravel_index(int(np.argmin(stage.d)), stage.d.shape)
        best = (float(stage.eps[i]), float(stage.alpha[j]))
        if stage.fits:
            keep = np.minimum(stage.d, stage.d_own) <= ZOOM * stage.threshold
            keep[i, j] = True
            new = _box_of(stage, keep)
        else:
            # No cell fits: zoom on where the statistics' model says the fits are.
            assert stage.model is not None
            new = _recentred(box, stage.model.best())
        shrink = ((new[1] - new[0]) * (new[3] - new[2])) / ((box[1] - box[0]) * (box[3] - box[2]))
        if k >= 2 and shrink > 0.5 and stage.d.min() <= stage.threshold:
            break
        box = new
    last = stages[-1]
    if last.model is not None:
        e, a, inside = last.model.best()
        if inside and float(last.model.d.min()) < float(last.d.min()):
            best = (e, a)  # between the grid's points, where the model puts the least d
            cov_sims = f.at(*best)
    f.refine_omega(cov_sims)
    return Fit(eps=best[0], alpha=best[1], omega=problem.base.omega, stages=stages,
               metric=metric, cov_sims=cov_sims, simulations=f.simulations)
