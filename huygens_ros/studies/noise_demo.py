"""The paper's Fig. 4 with our phase noise: delay plateaus, escapes and jump sizes.

Noise form (implemented in :mod:`huygens_ros.sim.pendulum`): once per own cycle, at phase pi,
each clock's phase is rotated by N(0, (rho/sqrt 2)^2) rad, so Phi_2 - Phi_1 receives
N(0, rho^2) rad per cycle - the paper's "noise acting directly on the phase" with its
rho = 0.093 read as rad per cycle (0.0148 periods per cycle).

Plateaus are read from the delay d_n = (Phi_1 - Phi_2)/2pi the way the rig's data were:
a running mean over 1000 periods (the paper averaged up to 1000 periods), then a level
tracker with hysteresis: the level is the integer k of the nearest k + 1/2 ("plateaus
near half-integers") and it changes only when the mean comes within 1/4 period of
another one.  A plateau is a stay of at least 2000 periods (47 min at 1.4 s); a jump is
the level change between consecutive plateaus; an escape is any level change.

Run: ``python -m huygens_ros.studies.noise_demo [--periods N] [--seeds S...] [--eps E...]
[--out D]``

With ``--common C...`` it measures instead what the rig's Fig. 5 shows: the correlation of
the two clocks' running periods while locked, for each wall noise ``noise_common`` C (rad
per cycle) on top of each clock's own rho.  Each run's kick times, with the rig's 1 ms
timing error (``--jitter``), go through the analyzer's own core
(:class:`huygens_ros.lab.analysis.Analyzer`, window 1000) as photogate crossings: the
correlation is the summary's ``coupled.correlation``, the one a recording's gets.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import TypedDict

import numpy as np

from huygens_ros.lab.analysis import Analyzer
from huygens_ros.sim.fast import simulate
from huygens_ros.sim.params import (
    PAPER_ALPHA,
    PAPER_OMEGA,
    PAPER_RHO,
    PAPER_T0,
    ClockParams,
    WallParams,
)
from huygens_ros.studies.lockmap import pair_run, run_tasks

WINDOW = 1000
MIN_PLATEAU = 2000
OFFSET = 0.5
HYSTERESIS = 0.25


@dataclass(frozen=True)
class Levels:
    """What the level tracker found in one delay record."""

    plateaus: list[tuple[int, int, int]]  # (first period, last period + 1, level k)
    jumps: list[int]  # level differences between consecutive plateaus
    escapes_forward: int  # level changes towards larger delay (the fast clock gains)
    escapes_back: int


def smooth(delay: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Running mean; element i averages periods i .. i + window - 1."""
    if len(delay) < window:
        return np.array([float(np.mean(delay))])
    c = np.cumsum(np.concatenate([[0.0], delay]))
    mean: np.ndarray = (c[window:] - c[:-window]) / window
    return mean


def track_levels(mean: np.ndarray, offset: float = OFFSET) -> np.ndarray:
    """Level k per sample: nearest k + offset, kept until within HYSTERESIS of another."""
    nearest = np.round(mean - offset)
    close = np.abs(mean - offset - nearest) < HYSTERESIS
    close[0] = True  # start on the nearest level
    last = np.maximum.accumulate(np.where(close, np.arange(len(mean)), 0))
    return nearest[last].astype(int)


def levels(delay: np.ndarray, *, window: int = WINDOW, min_plateau: int = MIN_PLATEAU) -> Levels:
    track = track_levels(smooth(delay, window))
    change = np.flatnonzero(np.diff(track)) + 1
    bounds = np.concatenate([[0], change, [len(track)]])
    # Sample i of the running mean is centred on period i + window/2.
    segs = [(int(a) + window // 2, int(b) + window // 2, int(track[a]))
            for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    plateaus: list[tuple[int, int, int]] = []
    for seg in segs:
        if seg[1] - seg[0] < min_plateau:
            continue
        if plateaus and plateaus[-1][2] == seg[2]:
            # Back on the same level after a short excursion: one plateau, not two.
            plateaus[-1] = (plateaus[-1][0], seg[1], seg[2])
        else:
            plateaus.append(seg)
    steps = np.diff(track)
    return Levels(
        plateaus=plateaus,
        jumps=[b[2] - a[2] for a, b in zip(plateaus[:-1], plateaus[1:], strict=True)],
        escapes_forward=int(np.sum(steps[steps > 0])),
        escapes_back=int(-np.sum(steps[steps < 0])),
    )


class Case(TypedDict):
    """One run's level statistics, as :func:`case` returns them."""

    eps: float
    seed: int
    periods: int
    alpha: float
    rho: float
    plateaus: int
    jumps: Counter[int]  # jump size -> how many
    forward: int
    back: int
    net: float
    jitter: float
    delay: np.ndarray | None  # the delay record, kept for seed 0 only (for the figure)


def case(eps: float, periods: int, seed: int, alpha: float, rho: float) -> Case:
    """One noisy run of the paper's pair and its level statistics (a top-level task)."""
    delay = pair_run(eps, alpha, periods, rho, seed).delay_periods
    lv = levels(delay)
    frac = delay - OFFSET - np.round(delay - OFFSET)
    return {
        "eps": eps, "seed": seed, "periods": periods, "alpha": alpha, "rho": rho,
        "plateaus": len(lv.plateaus), "jumps": Counter(lv.jumps),
        "forward": lv.escapes_forward, "back": lv.escapes_back,
        "net": float(delay[-1] - delay[0]), "jitter": float(np.std(frac)),
        "delay": delay if seed == 0 else None,
    }


class Correlation(TypedDict):
    """One run's locked-period statistics, as :func:`correlation_case` returns them."""

    common: float
    eps: float
    seed: int
    correlation: float | None
    locked_fraction: float | None
    plateaus: int
    period_std: float | None  # of the pair's mean running period while locked (s)


def correlation_case(common: float, eps: float, periods: int, seed: int, alpha: float,
                     rho: float, jitter: float) -> Correlation:
    """The paper's pair with wall noise `common`: the analyzer's correlation while locked."""
    clocks = [ClockParams(omega=PAPER_OMEGA + eps, noise=rho, noise_common=common),
              ClockParams(omega=PAPER_OMEGA - eps, initial_phase=PAPER_T0, noise=rho,
                          noise_common=common)]
    run = simulate(clocks, WallParams.uniform(2, alpha), periods=periods, seed=seed)
    gate = np.random.default_rng([seed, 0x6A7E])
    names = ["clock_1", "clock_2"]
    crossings = sorted(
        (float(t), k) for k, kicks in enumerate(run.kicks)
        for t in kicks + jitter * gate.standard_normal(len(kicks)))
    analysis = Analyzer(names, window=WINDOW)
    for t, k in crossings:
        analysis.add_crossing(names[k], t)
    pair = analysis.summary()["pairs"]["clock_2"]
    return {"common": common, "eps": eps, "seed": seed,
            "correlation": pair["coupled"]["correlation"],
            "locked_fraction": pair["locked_fraction"], "plateaus": len(pair["plateaus"]),
            "period_std": pair["coupled"]["period_std"]}


def correlation_table(results: Sequence[Correlation]) -> list[str]:
    """Markdown rows: per (eps, common), the median and range of r over the seeds."""
    lines = ["| eps | noise_common (rad/cycle) | r while locked: median | min .. max | "
             "locked fraction | pair period std while locked (us) |",
             "|---|---|---|---|---|---|"]
    for key in dict.fromkeys((r["eps"], r["common"]) for r in results):
        rs = [r for r in results if (r["eps"], r["common"]) == key]
        cs = [r["correlation"] for r in rs if r["correlation"] is not None]
        fr = [r["locked_fraction"] for r in rs if r["locked_fraction"] is not None]
        sd = [r["period_std"] for r in rs if r["period_std"] is not None]
        med = f"{np.median(cs):.3f}" if cs else "-"
        rng = f"{min(cs):.3f} .. {max(cs):.3f}" if cs else "-"
        lines.append(f"| {key[0]:g} | {key[1]:g} | {med} | {rng} | "
                     f"{np.mean(fr) if fr else float('nan'):.2f} | "
                     f"{1e6 * np.median(sd) if sd else float('nan'):.1f} |")
    return lines


def correlations(args: argparse.Namespace) -> int:
    tasks = [(correlation_case, (c, e, args.periods, s, args.alpha, args.rho, args.jitter))
             for e in args.eps for c in args.common for s in args.seeds]
    with ProcessPoolExecutor(max_workers=args.workers or os.cpu_count()) as pool:
        results = run_tasks(pool, tasks)
    for r in results:
        c = r["correlation"]
        print(f"eps {r['eps']:<8.3g} common {r['common']:<6g} seed {r['seed']:>3}  r = "
              f"{'-' if c is None else f'{c:+.3f}'}  locked {r['locked_fraction'] or 0:.2f}  "
              f"plateaus {r['plateaus']}")
    print(f"\n{args.periods} periods per run, alpha = {args.alpha:g}, rho = {args.rho:g}, "
          f"gate error {args.jitter:g} s, seeds {' '.join(map(str, args.seeds))}:")
    print("\n".join(correlation_table(results)))
    return 0


def plot(path: str, results: Sequence[Case]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [r for r in results if r["delay"] is not None]
    fig, axes = plt.subplots(len(shown), 1, figsize=(9, 2.6 * len(shown)), squeeze=False)
    for ax, r in zip(axes[:, 0], shown, strict=True):
        d = np.asarray(r["delay"])
        ax.plot(d, lw=0.2, color="0.6", label="per period")
        m = smooth(d)
        ax.plot(np.arange(len(m)) + WINDOW // 2, m, "k", lw=0.8, label=f"{WINDOW}-period mean")
        ax.set_title(f"eps = {r['eps']:g}, alpha = {r['alpha']:g}, rho = {r['rho']:g}, "
                     f"seed 0: {r['plateaus']} plateaus", fontsize=9)
        ax.set_ylabel("delay (periods)")
        ax.legend(fontsize=7, loc="upper left")
    axes[-1, 0].set_xlabel("period of clock 1")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m huygens_ros.studies.noise_demo")
    p.add_argument("--eps", type=float, nargs="+", default=[1.5e-4, 3e-3])
    p.add_argument("--alpha", type=float, default=PAPER_ALPHA)
    p.add_argument("--rho", type=float, default=PAPER_RHO)
    p.add_argument("--periods", type=int, default=200_000)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--out", default="out/noise")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--common", type=float, nargs="+", default=None, metavar="C",
                   help="measure the locked periods' correlation for these noise_common")
    p.add_argument("--jitter", type=float, default=1e-3,
                   help="gate timing error (s) of the crossings in --common mode")
    args = p.parse_args(argv)
    if args.common is not None:
        if any(c < 0.0 for c in args.common) or args.jitter < 0.0 or args.periods < 2 * WINDOW:
            p.error(f"need --common >= 0, --jitter >= 0 and --periods >= {2 * WINDOW}")
        return correlations(args)
    if args.periods < 2 * MIN_PLATEAU or args.rho < 0.0 or any(s < 0 for s in args.seeds):
        p.error(f"need --periods >= {2 * MIN_PLATEAU}, --rho >= 0 and seeds >= 0")
    tasks = [(case, (e, args.periods, s, args.alpha, args.rho)) for e in args.eps
             for s in args.seeds]
    with ProcessPoolExecutor(max_workers=args.workers or os.cpu_count()) as pool:
        results = run_tasks(pool, tasks)
    print(f"{'eps':<9}  {'seed':>4}  {'plateaus':>8}  {'jumps (size:count)':<34}  "
          f"{'escapes fwd/back':>16}  {'net':>6}  jitter")
    for r in results:
        sizes = " ".join(f"{k:+d}:{v}" for k, v in sorted(r["jumps"].items())) or "-"
        esc = f"{r['forward']}/{r['back']}"
        print(f"{r['eps']:<9.3g}  {r['seed']:>4}  {r['plateaus']:>8}  {sizes:<34}  "
              f"{esc:>16}  {r['net']:>6.1f}  {r['jitter']:.3f}")
    if len(args.seeds) > 1:
        print(f"\ntotals over seeds {' '.join(map(str, args.seeds))}:")
        for e in args.eps:
            rs = [r for r in results if r["eps"] == e]
            jumps = sum((r["jumps"] for r in rs), Counter())
            big = sum(v for k, v in jumps.items() if abs(k) > 2)
            small = " ".join(f"{k:+d}:{jumps[k]}" for k in (-2, -1, 1, 2) if jumps[k])
            print(f"eps {e:<9.3g} plateaus {sum(r['plateaus'] for r in rs):>4}  jumps {small}"
                  f" |size|>2:{big}  escapes {sum(r['forward'] for r in rs)}/"
                  f"{sum(r['back'] for r in rs)}  net {np.mean([r['net'] for r in rs]):.1f}"
                  f"  jitter {np.mean([r['jitter'] for r in rs]):.3f}")
    os.makedirs(args.out, exist_ok=True)
    png = os.path.join(args.out, "noise_delay.png")
    plot(png, results)
    print(f"wrote {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

