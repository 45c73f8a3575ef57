"""`huygens-rig bench core`: how fast whole runs go, in Python and in the C kernel.

Without --map: one paper pair run of --periods (100,000) periods, best of --repeat, with
the reference and with the kernel.  With --map N: an N x N sweep of the (eps, alpha) plane
around the paper's values, --periods (20,000) each, one fast.simulate per task over a
process pool.  Figures are printed as plain "name: value" lines.

The floor is what exactness cannot avoid: per clock-period the kernel's hk_floor chain
(a kick's sqrt and ns stamp, a knock's sin, cos, atan2 and CPython's hypot), timed alone.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import ctypes
import math
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from huygens_ros.cli import args as cli_args
from huygens_ros.sim import fast, wall
from huygens_ros.sim.params import PAPER_ALPHA, PAPER_OMEGA, PAPER_T0, ClockParams, WallParams

EPS_RANGE = (5e-5, 3e-3)
ALPHA_RANGE = (1e-4, 2e-3)


def pair(eps: float, rho: float = 0.0) -> list[ClockParams]:
    """The paper's pair: clock 2 starts at 0.8 pi."""
    return [
        ClockParams(omega=PAPER_OMEGA + eps, noise=rho),
        ClockParams(omega=PAPER_OMEGA - eps, noise=rho, initial_phase=PAPER_T0),
    ]


def best_of(repeat: int, fn: Callable[[], object]) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


class _LoopTimer(ctypes.CDLL):
    """Stands in for the kernel library (the same handle) and clocks its hk_run calls alone."""

    def __init__(self, lib: ctypes.CDLL) -> None:
        self.lib, self.seconds = lib, 0.0
        super().__init__(lib._name, handle=lib._handle)

    def hk_run(self, *args: object) -> int:
        t0 = time.perf_counter()
        rc = int(self.lib.hk_run(*args))
        self.seconds += time.perf_counter() - t0
        return rc

    def __getattr__(self, name: str) -> Any:
        # The library's other functions as fast configured them (argtypes, restype).
        return getattr(self.lib, name)


def _timed_run(clocks: list[ClockParams], wp: WallParams, periods: int) -> tuple[float, float]:
    """(seconds of fast.simulate, seconds of that inside the C loop)."""
    lib = fast._LIB
    assert lib is not None
    timer = _LoopTimer(lib)
    fast._LIB = timer
    try:
        t0 = time.perf_counter()
        fast.simulate(clocks, wp, periods=periods)
        return time.perf_counter() - t0, timer.seconds
    finally:
        fast._LIB = lib


def floor_ns() -> float:
    """Nanoseconds per clock-period of the libm chain exactness forces (best of 3)."""
    assert fast._LIB is not None
    f = fast._LIB.hk_floor
    f.argtypes, f.restype = [ctypes.c_int64], ctypes.c_double
    n = 200_000
    return best_of(3, lambda: f(n)) / n * 1e9


def _map_task(task: tuple[float, float, int, float]) -> tuple[float, float, float, int]:
    """One map point: (final lag in periods, its spread over the last tenth, seconds, kicks)."""
    eps, alpha, periods, rho = task
    t0 = time.perf_counter()
    run = fast.simulate(pair(eps, rho), WallParams.uniform(2, alpha), periods=periods)
    lag = run.delay_periods
    tail = lag[-max(1, len(lag) // 10) :]
    kicks = len(run.impacts)
    return float(lag[-1]), float(np.ptp(tail)), time.perf_counter() - t0, kicks


def bench_single(periods: int, repeat: int, python: bool) -> None:
    clocks, wp = pair(1.5e-4), WallParams.uniform(2, PAPER_ALPHA)
    print(f"run: 2 clocks, eps 1.5e-4, alpha {PAPER_ALPHA:g}, {periods} periods, best of {repeat}")
    t_c = best_of(repeat, lambda: fast.simulate(clocks, wp, periods=periods))
    if python:
        t_py = best_of(repeat, lambda: wall.simulate(clocks, wp, periods=periods))
        print(f"python: {t_py:.3f} s, {periods / t_py:.0f} periods/s")
    print(f"kernel: {t_c:.4f} s, {periods / t_c:.0f} periods/s")
    if python:
        print(f"speedup: {t_py / t_c:.1f}x")
    timings = [_timed_run(clocks, wp, periods) for _ in range(repeat)]
    total, loop = min(t for t, _ in timings), min(c for _, c in timings)
    kicks = len(fast.simulate(clocks, wp, periods=periods).impacts)
    events = 2 * kicks  # each kick knocks the other clock once
    floor = floor_ns()
    print(f"c loop: {loop:.4f} s of {total:.4f} s (rest: validation, noise, building the Run)")
    print(
        f"events: {events} ({kicks} kicks, {kicks} knocks), {events / loop:.3g} events/s, "
        f"{loop / events * 1e9:.0f} ns/event"
    )
    print(
        f"floor: {floor:.0f} ns per clock-period of libm work, {kicks * floor * 1e-9:.4f} s; "
        f"c loop at {loop / (kicks * floor * 1e-9):.2f}x floor"
    )


def bench_map(n: int, periods: int, workers: int, rho: float) -> None:
    eps = np.linspace(*EPS_RANGE, n)
    alpha = np.linspace(*ALPHA_RANGE, n)
    tasks = [(float(e), float(a), periods, rho) for a in alpha for e in eps]
    print(f"map: {n} x {n} runs of {periods} periods, rho {rho:g}, {workers} workers")
    t0 = time.perf_counter()
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:
        chunk = max(1, len(tasks) // (workers * 16))
        results = list(pool.map(_map_task, tasks, chunksize=chunk))
    wall_s = time.perf_counter() - t0
    busy = sum(r[2] for r in results)
    kicks = sum(r[3] for r in results)
    locked = sum(r[1] < 0.05 for r in results)
    floor = floor_ns()
    print(
        f"time: {wall_s:.2f} s, {len(tasks) / wall_s:.1f} runs/s, "
        f"{len(tasks) * periods / wall_s:.3g} periods/s"
    )
    print(
        f"per run: {busy / len(tasks) * 1e3:.2f} ms in a worker; pool efficiency "
        f"{busy / (wall_s * workers):.2f}"
    )
    print(
        f"floor: {kicks * floor * 1e-9 / workers:.2f} s for {kicks} kicks at {floor:.0f} ns "
        f"on {workers} workers; map at {wall_s / (kicks * floor * 1e-9 / workers):.2f}x floor"
    )
    print(f"locked: {locked} of {len(tasks)} (lag spread < 0.05 periods over the last tenth)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="huygens-rig bench core", description=__doc__)
    count = cli_args.integer(1)
    parser.add_argument("--periods", type=count,
                        help="periods per run (100000; 20000 with --map)")
    parser.add_argument("--repeat", type=count, default=3, help="best of this many (3)")
    parser.add_argument("--map", type=count, metavar="N", help="time an N x N sweep instead")
    parser.add_argument("--workers", type=count, default=os.cpu_count() or 1)
    parser.add_argument("--noise", type=cli_args.number(0.0), default=0.0, metavar="RHO",
                        help="map noise")
    parser.add_argument("--no-python", action="store_true", help="skip the reference's run")
    args = parser.parse_args(argv)
    if not fast.KERNEL_AVAILABLE:
        print("kernel: not built (python setup.py build_ext --inplace)")
        return 1
    if args.map:
        bench_map(args.map, args.periods or 20_000, args.workers, args.noise)
    else:
        bench_single(args.periods or 100_000, args.repeat, not args.no_python)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
