"""``huygens-rig lockmap``: where the paper's pair locks, swept over alpha and eps.

Each cell of the grid is one independent run of the exact core (the paper's pair:
mu = 2.54e-3, h = 0.032, omega = 4.48799, clock 2 starting at phase 0.8*pi), classified
from the delay d_n = (Phi_1 - Phi_2)/2pi (periods) sampled at clock 1's kicks:

- tail: the last quarter of the run.
- drift: mean of d over the last 5 % of the run minus its mean over the 5 % where the
  tail starts (means, so that phase noise averages out).
- locked: |drift| < 0.05 periods without noise, < 0.5 periods (half a slip) with noise.
  A noise-free pair that slips moves by at least a period per ~1/rate periods; it escapes
  the 0.05 test only within a fraction of a percent of the locking boundary.
- locked phase: circular mean of Phi_2 - Phi_1 over the tail, in [0, 2pi).
- time to lock: the first period after which d stays within 0.01 periods (noise: the
  1000-period running mean within 0.25 periods) of its mean over the last 5 %.

The cells are independent top-level functions with plain arguments: they run on a
process pool, or on a Dask cluster with --scheduler (:mod:`huygens_ros.studies.sweep`),
with the same results bit for bit.  Each finished cell is journaled in
``lockmap.partial.jsonl`` in --out, so the same command after an interrupt resumes.
Output: ``lockmap.csv`` (rows in grid order, whatever order the cells finished in) and
``lockmap.png`` in --out, with the paper's first-order bound and the exact map's bound
(:func:`huygens_ros.sim.theory.eps_max_exact`) overlaid.  --bench runs the map on the
pool and on a LocalCluster of as many workers, back to back, and compares.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import math
import os
import resource
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, as_completed
from typing import NoReturn, TypeVar

import numpy as np

from huygens_ros import __version__
from huygens_ros.cli import args as cli_args
from huygens_ros.errors import HuygensError
from huygens_ros.sim import theory
from huygens_ros.sim.fast import simulate
from huygens_ros.sim.params import (
    PAPER_H,
    PAPER_MU,
    PAPER_OMEGA,
    PAPER_T0,
    ClockParams,
    WallParams,
)
from huygens_ros.sim.wall import Run
from huygens_ros.studies import sweep

TAIL = 0.25
END = 0.05
LOCK_TOL = 0.05
LOCK_TOL_NOISY = 0.5
SETTLE_TOL = 0.01
SETTLE_TOL_NOISY = 0.25
SMOOTH = 1000
JOURNAL = "lockmap.partial.jsonl"

FIELDS = (
    "alpha", "eps", "noise", "seed", "periods", "locked", "drift_periods", "phase",
    "time_to_lock", "phase_first_order", "phase_exact", "locks_first_order", "locks_exact",
)


def pair_run(
    eps: float, alpha: float, periods: int, noise: float = 0.0, seed: int = 0
) -> Run:
    """One run of the paper's pair (clock 1 fast by eps, clock 2 at 0.8*pi)."""
    clocks = (
        ClockParams(omega=PAPER_OMEGA + eps, noise=noise),
        ClockParams(omega=PAPER_OMEGA - eps, initial_phase=PAPER_T0, noise=noise),
    )
    return simulate(clocks, WallParams.uniform(2, alpha), periods=periods, seed=seed)


def classify(delay: np.ndarray, phase: np.ndarray, noisy: bool) -> dict[str, float | bool]:
    """locked, drift, locked phase and time to lock of one run (see the module docstring)."""
    n = len(delay)
    k = max(1, int(END * n))
    start = n - max(k, int(TAIL * n))
    plateau = float(np.mean(delay[-k:]))
    drift = plateau - float(np.mean(delay[start : start + k]))
    locked = abs(drift) < (LOCK_TOL_NOISY if noisy else LOCK_TOL)
    tail = phase[start:]
    mean_phase = math.atan2(float(np.mean(np.sin(tail))), float(np.mean(np.cos(tail))))
    settle = -1
    if locked:
        if noisy and n > SMOOTH:
            track = np.convolve(delay, np.ones(SMOOTH) / SMOOTH, mode="valid")
            off = SMOOTH - 1  # a window's mean belongs to its last period
            tol = SETTLE_TOL_NOISY
        else:
            track, off, tol = delay, 0, SETTLE_TOL
        out = np.flatnonzero(np.abs(track - plateau) >= tol)
        settle = 0 if len(out) == 0 else int(out[-1]) + 1 + off
    return {
        "locked": bool(locked),
        "drift_periods": drift,
        "phase": mean_phase % (2.0 * math.pi),
        "time_to_lock": settle,
    }


def cell(alpha: float, eps: float, periods: int, noise: float, seed: int) -> dict[str, object]:
    """One grid cell: run, classify, and the two predictions for it.  A top-level task."""
    run = pair_run(eps, alpha, periods, noise, seed)
    row: dict[str, object] = {
        "alpha": alpha, "eps": eps, "noise": noise, "seed": seed, "periods": periods
    }
    row.update(classify(run.delay_periods, run.phase_difference, noise > 0.0))
    first = theory.fixed_points(eps, alpha)[0]
    exact = theory.locked_phase_exact(eps, alpha)
    row.update(
        phase_first_order=math.nan if first is None else first,
        phase_exact=math.nan if exact is None else exact,
        locks_first_order=theory.locking_condition(eps, alpha),
        locks_exact=exact is not None,
    )
    return row


def boundary(alpha: float) -> tuple[float, float]:
    """(alpha, eps_max of the exact map) - a top-level task for the overlay curve."""
    return alpha, theory.eps_max_exact(alpha, PAPER_MU, PAPER_H, PAPER_OMEGA)


# -- the command ----------------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


_positive_int = cli_args.integer(1)
_number = cli_args.number()
_seconds = cli_args.number(0.1)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="huygens-rig lockmap",
        description="Sweep coupling alpha and detuning eps of the paper's pair; "
        "classify each run as locked or slipping.",
    )
    p.add_argument("--alpha", nargs=3, metavar=("MIN", "MAX", "N"), default=None,
                   help="coupling grid (default 5e-5 1.2e-3 12)")
    p.add_argument("--eps", nargs=3, metavar=("MIN", "MAX", "N"), default=None,
                   help="detuning grid, rad/s (default 0 3e-3 12)")
    p.add_argument("--periods", type=_positive_int, default=20000,
                   help="periods of clock 1 per cell (default 20000, at least 100)")
    p.add_argument("--noise", type=_number, nargs="+", default=[0.0], metavar="RHO",
                   help="phase noise rho, rad per cycle (one or more values; default 0)")
    p.add_argument("--seed", type=int, nargs="+", default=[0], help="noise seeds (default 0)")
    p.add_argument("--out", default="out/lockmap", help="output directory")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="processes of the pool or of --scheduler local "
                   "(default: os.cpu_count())")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the cells on the Dask cluster at ADDRESS (e.g. "
                   "tcp://host:8786), or 'local' for a LocalCluster on this machine")
    p.add_argument("--connect-timeout", type=_seconds, default=sweep.CONNECT_TIMEOUT,
                   metavar="S", help="give up on an unreachable --scheduler after S seconds "
                   f"(default {sweep.CONNECT_TIMEOUT:g})")
    p.add_argument("--bench", type=_positive_int, nargs="?", const=1, default=None,
                   metavar="ROUNDS",
                   help="run the map on the pool and on a LocalCluster of --workers "
                   "workers, back to back, ROUNDS times (default 1; no journal); print the "
                   "times and the ratio of the best of each")
    return p


def _grid(parser: argparse.ArgumentParser, name: str, spec: Sequence[str] | None,
          default: tuple[float, float, int]) -> np.ndarray:
    if spec is None:
        lo, hi, n = default
    else:
        try:
            lo, hi, n = _number(spec[0]), _number(spec[1]), _positive_int(spec[2])
        except argparse.ArgumentTypeError as exc:
            parser.error(f"--{name}: {exc}")
    if hi < lo:
        parser.error(f"--{name}: MAX {hi!r} is below MIN {lo!r}")
    return np.linspace(lo, hi, n) if n > 1 else np.array([lo])


_T = TypeVar("_T")


def run_tasks(
    executor: Executor,
    tasks: Sequence[tuple[Callable[..., _T], tuple[object, ...]]],
    on_done: Callable[[int], None] | None = None,
) -> list[_T]:
    """Submit independent tasks, gather results in submission order, report progress."""
    futures = {executor.submit(fn, *args): k for k, (fn, args) in enumerate(tasks)}
    results: dict[int, _T] = {}
    for done, fut in enumerate(as_completed(futures), start=1):
        results[futures[fut]] = fut.result()
        if on_done is not None:
            on_done(done)
    return [results[k] for k in range(len(futures))]


def write_csv(path: str, rows: Sequence[dict[str, object]]) -> None:
    """The rows as CSV, written beside `path` and renamed onto it (never half a file)."""
    tmp = f"{path}.tmp"
    with open(tmp, "w", newline="") as fh:
        fh.write(_csv_text(rows))
    os.replace(tmp, path)


def _fmt(value: object) -> object:
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, float):
        return f"{value:.10g}"
    return value


def plot(
    path: str, rows: Sequence[dict[str, object]], curve: Sequence[tuple[float, float]]
) -> None:
    """Lock map with both bounds, and measured locked phase against both predictions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 5))
    a = np.array([r["alpha"] for r in rows], dtype=float)
    e = np.array([r["eps"] for r in rows], dtype=float)
    lk = np.array([r["locked"] for r in rows], dtype=bool)
    ph = np.array([r["phase"] for r in rows], dtype=float)
    size = float(np.clip(4000.0 / len(rows), 6.0, 40.0))
    sc = ax.scatter(a[lk], e[lk], c=ph[lk], cmap="viridis", vmin=0.0, vmax=2 * math.pi,
                    marker="s", s=size, label="locked (colour: phase)")
    ax.scatter(a[~lk], e[~lk], marker="x", c="0.5", s=size, label="slipping")
    fig.colorbar(sc, ax=ax, label="locked phase Phi_2 - Phi_1 (rad)")
    span = np.linspace(min(0.0, a.min()), a.max(), 200)
    first = np.array([theory.eps_max_first_order(x) for x in span])
    ax.plot(span, first, "r--", label="paper: eps = 4 alpha mu/(pi h^2)")
    if e.min() < 0.0:
        ax.plot(span, -first, "r--")
    if curve:
        ca, ce = np.array(curve).T
        ax.plot(ca, ce, "k-", label="exact map: eps_max(alpha)")
        if e.min() < 0.0:
            ax.plot(ca, -ce, "k-")
    ax.set_xlabel("alpha")
    ax.set_ylabel("eps (rad/s)")
    ax.set_title(f"lock map, {rows[0]['periods']} periods per cell")
    ax.legend(fontsize=8, loc="upper left")

    pf = np.array([r["phase_first_order"] for r in rows], dtype=float)
    pe = np.array([r["phase_exact"] for r in rows], dtype=float)
    m = lk & np.isfinite(pe)
    bx.plot(pe[m], ph[m], "ko", ms=4, label="exact map")
    m1 = lk & np.isfinite(pf)
    bx.plot(pf[m1], ph[m1], "r^", ms=4, mfc="none", label="paper, first order")
    lo = np.nanmin(np.concatenate([ph[lk], pe[m], pf[m1]])) if lk.any() else 0.0
    hi = np.nanmax(np.concatenate([ph[lk], pe[m], pf[m1]])) if lk.any() else 2 * math.pi
    bx.plot([lo, hi], [lo, hi], "0.7", lw=0.8)
    bx.set_xlabel("predicted locked phase (rad)")
    bx.set_ylabel("measured locked phase (rad)")
    bx.set_title("locked cells")
    bx.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


_CellTask = tuple[Callable[..., dict[str, object]], tuple[object, ...]]


def _check(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.periods < 100:
        parser.error(f"--periods: must be >= 100 to have a tail to judge: {args.periods}")
    if any(rho < 0.0 for rho in args.noise):
        parser.error(f"--noise: rho must be >= 0: {args.noise}")
    if any(s < 0 for s in args.seed):
        parser.error(f"--seed: must be >= 0: {args.seed}")
    if args.scheduler is not None and args.scheduler != "local" and args.workers is not None:
        parser.error("--workers: sets the pool's or --scheduler local's processes; "
                     f"the cluster at {args.scheduler} has its own")
    if args.bench is not None and args.scheduler is not None:
        parser.error("--bench: compares the pool with a LocalCluster itself; "
                     "leave out --scheduler")


def _sweep_header(args: argparse.Namespace, alphas: np.ndarray, epss: np.ndarray,
                  cells: int) -> dict[str, object]:
    """What makes two sweeps the same: a journal with another header is not resumed."""
    return {
        "sweep": "huygens-rig lockmap", "version": __version__, "cells": cells,
        "alpha": [float(a) for a in alphas], "eps": [float(e) for e in epss],
        "periods": int(args.periods), "noise": [float(r) for r in args.noise],
        "seed": [int(s) for s in args.seed],
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    alphas = _grid(parser, "alpha", args.alpha, (5e-5, 1.2e-3, 12))
    epss = _grid(parser, "eps", args.eps, (0.0, 3e-3, 12))
    _check(parser, args)
    if np.any(np.abs(epss) >= PAPER_OMEGA):
        parser.error(f"--eps: |eps| must be below omega = {PAPER_OMEGA}")
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as exc:
        parser.error(f"--out: {exc}")
    tasks: list[_CellTask] = [
        (cell, (float(a), float(e), int(args.periods), float(rho), int(s)))
        for rho in args.noise for s in args.seed for e in epss for a in alphas
    ]
    curve_alphas = np.unique(np.linspace(max(alphas.min(), 0.0), alphas.max(), 16))
    curve_tasks = [(boundary, (float(a),)) for a in curve_alphas if a > 0.0]
    workers = args.workers or os.cpu_count() or 1
    try:
        if args.bench is not None:
            rows, curve = _bench(tasks, curve_tasks, workers=workers, rounds=args.bench)
        else:
            header = _sweep_header(args, alphas, epss, len(tasks))
            rows, curve = _journaled(args, tasks, curve_tasks, header, workers=workers)
    except HuygensError as exc:
        sys.stderr.write(f"{parser.prog}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        return 130
    csv_path = os.path.join(args.out, "lockmap.csv")
    png_path = os.path.join(args.out, "lockmap.png")
    write_csv(csv_path, rows)
    tmp_png = os.path.join(args.out, "lockmap.tmp.png")
    plot(tmp_png, rows, curve)
    os.replace(tmp_png, png_path)
    if args.bench is None:
        with contextlib.suppress(FileNotFoundError):
            os.remove(os.path.join(args.out, JOURNAL))
    locked = sum(bool(r["locked"]) for r in rows)
    print(f"{len(rows)} cells, {locked} locked; wrote {csv_path} and {png_path}")
    return 0


def _journaled(
    args: argparse.Namespace, tasks: Sequence[_CellTask], curve_tasks: Sequence[sweep.Task],
    header: dict[str, object], *, workers: int,
) -> tuple[list[dict[str, object]], list[tuple[float, float]]]:
    """The sweep, resumed from --out's journal if it holds some of this sweep's cells."""
    path = os.path.join(args.out, JOURNAL)
    journal, done = sweep.Journal.open(path, header, cells=len(tasks))
    try:
        if done:
            sys.stderr.write(f"lockmap: resuming: {len(done)} of {len(tasks)} cells "
                             f"already in {path}\n")
        runner = sweep.make_runner(args.scheduler, workers=workers,
                                   timeout=args.connect_timeout)
        try:
            # The overlay curve first, uncounted: a few seconds of theory, then the cells.
            return sweep.run_sweep(
                runner, tasks, journal=journal, done=done, side=curve_tasks,
                on_done=sweep.Progress("lockmap", len(tasks), start=len(done)),
            )
        finally:
            runner.close()
    except KeyboardInterrupt:
        kept = journal.kept(cells=len(tasks))
        sys.stderr.write(f"\nlockmap: interrupted: {kept} of {len(tasks)} cells kept "
                         f"in {path}; the same command resumes\n")
        raise
    finally:
        journal.close()


def _bench(
    tasks: Sequence[_CellTask], curve_tasks: Sequence[sweep.Task], *, workers: int,
    rounds: int,
) -> tuple[list[dict[str, object]], list[tuple[float, float]]]:
    """The same map on the pool, then on a LocalCluster of as many workers, `rounds` times.

    Alternating rounds and the best of each make the ratio fair on a machine whose other
    load comes and goes; each round starts its own pool and cluster.
    """
    makers: dict[str, Callable[[], sweep.Runner]] = {
        "pool": lambda: sweep.PoolRunner(workers=workers),
        "cluster": lambda: sweep.local_cluster(workers=workers),
    }
    best: dict[str, tuple[float, float, float]] = {}
    texts: dict[str, str] = {}
    rows: list[dict[str, object]] = []
    curve: list[tuple[float, float]] = []
    for _ in range(rounds):
        for name, make in makers.items():
            started, cpu = time.perf_counter(), _cpu_seconds()
            runner = make()
            ready = time.perf_counter()
            try:
                rows, curve = sweep.run_sweep(runner, tasks, side=curve_tasks,
                                              on_done=sweep.Progress("lockmap", len(tasks)))
            finally:
                runner.close()
            ended = time.perf_counter()
            own, total = (now - then for now, then in zip(_cpu_seconds(), cpu, strict=True))
            # CPU seconds, unlike wall time, hardly depend on what else the machine runs:
            # this process's (the pool's bookkeeping, or the LocalCluster's scheduler,
            # nannies and client) and with its ended workers'.
            print(f"{runner.label}: {ended - started:.1f} s (start-up {ready - started:.1f} s, "
                  f"cells {ended - ready:.1f} s); CPU {total:.1f} s, {own:.1f} s of it in "
                  "this process", flush=True)
            overall, cells, used = best.get(name, (math.inf, math.inf, math.inf))
            best[name] = (min(overall, ended - started), min(cells, ended - ready),
                          min(used, total))
            texts.setdefault(name, _csv_text(rows))
            if texts[name] != texts["pool"]:
                raise HuygensError("the pool's and the LocalCluster's lock maps differ")
    ratios = [c / p for c, p in zip(best["cluster"], best["pool"], strict=True)]
    print(f"LocalCluster / pool, best of {rounds}: wall {ratios[0]:.3f} overall, "
          f"{ratios[1]:.3f} cells only; CPU {ratios[2]:.3f}; CSVs identical", flush=True)
    return rows, curve


def _cpu_seconds() -> tuple[float, float]:
    """(this process's CPU, that plus its ended and reaped children's), in seconds."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    mine = own.ru_utime + own.ru_stime
    return mine, mine + children.ru_utime + children.ru_stime


def _csv_text(rows: Sequence[dict[str, object]]) -> str:
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=FIELDS)
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _fmt(row[k]) for k in FIELDS})
    return out.getvalue()


if __name__ == "__main__":
    sys.exit(main())
