"""`huygens-rig bench calibrate`: one calibration of a twin-made record, against its floor.

The record: the paper's case (``--eps``, alpha = 7e-4, ``--rho``), 1 ms gate error,
1.5 % missed crossings, ``--periods`` long, made by the reference core and read back as a
lab log.  The floor, measured in the same run: one twin record of that length (kernel,
crossings, statistics) times the number of records the fit made, over the workers.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from huygens_ros.lab.calibrate import inference, validate
from huygens_ros.lab.calibrate.calibration import calibrate
from huygens_ros.lab.calibrate.cli import runner_mapper
from huygens_ros.lab.calibrate.data import load
from huygens_ros.studies import sweep

FLOOR_REPEATS = 10


def _cpu() -> float:
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def one_record_seconds(problem: inference.Problem) -> float:
    """The best of FLOOR_REPEATS: one twin record of the data's length, made and summarised."""
    cycles = list(problem.data.cycles)
    case = asdict(problem.base)
    best = float("inf")
    for k in range(FLOOR_REPEATS):
        t = time.perf_counter()
        inference.point_task(case, cycles, problem.periods, [inference.SEED_BASE + k])
        best = min(best, time.perf_counter() - t)
    return best


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="huygens-rig bench calibrate")
    ap.add_argument("--periods", type=int, default=20000)
    ap.add_argument("--eps", type=float, default=1.5e-4)
    ap.add_argument("--rho", type=float, default=0.093)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    truth = validate.truth_of(args.eps, args.rho)
    with tempfile.TemporaryDirectory(prefix="huygens-bench-") as tmp:
        log = Path(tmp) / "log.csv"
        validate.dirty_log(truth, args.periods, args.seed, log)
        data = load(log)
    print(f"record: eps {args.eps:g}, alpha 7e-4, rho {args.rho:g}, 1 ms gate error, "
          f"{data.span + 1} cycles; {args.workers} workers")
    probe = inference.Problem(data, validate.truth_of(args.eps, args.rho))
    before = one_record_seconds(probe)
    runner = sweep.PoolRunner(workers=args.workers)
    cpu0, t0 = _cpu(), time.perf_counter()
    try:
        r = calibrate(data, mu=truth.mu, h=truth.h, mapper=runner_mapper(runner))
        wall = time.perf_counter() - t0
    finally:
        runner.close()  # the workers' CPU counts once they are reaped
    cpu = _cpu() - cpu0
    # The machine's other load moves both; the better of a measure before and after.
    one = min(before, one_record_seconds(probe))
    floor = one * r.fit.simulations / args.workers
    print(f"calibration: {wall:.1f} s wall, {cpu:.1f} s CPU, {r.fit.simulations} twin records, "
          f"{len(r.fit.stages)} grid stages")
    print(f"floor: one record {one * 1e3:.1f} ms x {r.fit.simulations} / {args.workers} workers "
          f"= {floor:.1f} s; the calibration took {wall / floor:.2f} x the floor")
    for name, e in r.estimates.items():
        print(f"  {name:<18} {e.value:<12.6g} 95 % [{e.lo:.6g}, {e.hi:.6g}]")
    return 0
