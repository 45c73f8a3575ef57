"""``huygens-rig calibrate``: a recording -> the twin's parameters, a config and figures.

    huygens-rig calibrate DATA --out DIR [--mu MU --h H | --decay FILE]
    huygens-rig calibrate --decay FILE --out DIR
    huygens-rig calibrate --validate --out DIR [--seeds 20] [--periods 4000]

DATA: a bag (``run --record``, ``import``) or any file ``import`` takes.  Everything is
written into a temporary directory beside DIR and renamed to DIR at the end, so an error
or Ctrl-C leaves no half-written DIR.  Bad data or options: one line, exit code 1 (2 for
bad arguments).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from huygens_ros.cli import args as cli_args
from huygens_ros.errors import HuygensError
from huygens_ros.lab import staging
from huygens_ros.lab.calibrate import decay, figures, output, twin
from huygens_ros.lab.calibrate.calibration import Result, calibrate, report
from huygens_ros.lab.calibrate.data import load
from huygens_ros.lab.calibrate.inference import Mapper, Task, serial
from huygens_ros.lab.calibrate.summaries import restrict
from huygens_ros.sim.params import PAPER_H, PAPER_MU
from huygens_ros.studies import sweep

POSITIVE = cli_args.integer(1)
PROG = "huygens-rig calibrate"
FIGURE_SEED = 7  # the calibrated twin drawn beside the data: one record of its own


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (value > 0.0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number > 0")
    return value


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=(
        "Estimate the twin's parameters (omega, eps, alpha, rho, the gates' timing error, "
        "the common noise) from a recording's crossing times, with 95 % intervals; or mu "
        "and h from a free decay (--decay); or check the method on the twin's own data "
        "(--validate)."))
    ap.add_argument("data", nargs="?", type=Path, metavar="DATA",
                    help="a bag, or a photogate log as `huygens-rig import` reads it")
    ap.add_argument("--out", type=Path, required=True, metavar="DIR",
                    help="directory to create (must not exist, or be empty)")
    ap.add_argument("--mu", type=_positive_float, default=None,
                    help=f"dry friction (default the paper's {PAPER_MU:g})")
    ap.add_argument("--h", type=_positive_float, default=None,
                    help=f"kick (default the paper's {PAPER_H:g})")
    ap.add_argument("--decay", type=Path, default=None, metavar="FILE",
                    help="free decay: CSV cycle,v_max or time,v_max, a bag with a run_down "
                         "clock, or a decay.json; gives mu and h")
    ap.add_argument("--omega", type=_positive_float, default=None,
                    help="omega for a decay CSV by cycle (default the paper's)")
    ap.add_argument("--validate", action="store_true",
                    help="calibrate the twin's own data sets blind; coverage table")
    ap.add_argument("--seeds", type=POSITIVE, default=20, help="--validate: data sets "
                    "per case (default 20)")
    ap.add_argument("--periods", type=POSITIVE, default=4000,
                    help="--validate: periods per data set (default 4000)")
    ap.add_argument("--workers", type=POSITIVE, default=os.cpu_count() or 1,
                    help="processes (default: the CPU count)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run on a Dask cluster ('local' for a LocalCluster)")
    ap.add_argument("--connect-timeout", type=_positive_float, default=sweep.CONNECT_TIMEOUT,
                    help=f"seconds to reach --scheduler (default {sweep.CONNECT_TIMEOUT:g})")
    return ap


class UsageError(HuygensError):
    pass


def _check(args: argparse.Namespace) -> None:
    if args.validate:
        if args.data is not None or args.decay is not None:
            raise UsageError("--validate makes its own data: give no DATA and no --decay")
        return
    if args.data is None and args.decay is None:
        raise UsageError("give DATA to calibrate, --decay FILE, or --validate")
    if args.decay is not None and (args.mu is not None or args.h is not None):
        raise UsageError("--decay gives mu and h: not with --mu or --h")


def runner_mapper(runner: sweep.Runner) -> Mapper:
    def mapper(tasks: Sequence[Task]) -> list[Any]:
        out: dict[int, Any] = dict(runner.unordered(tasks))
        return [out[k] for k in range(len(tasks))]

    return mapper


@contextmanager
def mapper_for(args: argparse.Namespace) -> Iterator[Mapper]:
    if args.scheduler is None and args.workers == 1:
        yield serial
        return
    runner = sweep.make_runner(args.scheduler, workers=args.workers,
                               timeout=args.connect_timeout)
    try:
        yield runner_mapper(runner)
    finally:
        runner.close()


# -- decay ------------------------------------------------------------------------------------
def _decay(args: argparse.Namespace) -> tuple[decay.DecayFit | None, float, float]:
    """(the decay fit if one was made, mu, h)."""
    if args.decay is None:
        return None, args.mu or PAPER_MU, args.h or PAPER_H
    if args.decay.suffix == ".json":
        mu, h = decay.load_decay_json(args.decay)
        return None, mu, h
    kw = {} if args.omega is None else {"omega": args.omega}
    fit = decay.fit(decay.read(args.decay, **kw))
    return fit, fit.mu.value, fit.h.value


def _decay_record(fit: decay.DecayFit, source: Path) -> dict[str, Any]:
    return {**fit.record(), "source": str(source),
            "method": "least-squares line of the peak speed per cycle: slope 4 mu/omega, "
                      "intercept v_f = h^2 omega/(8 mu) + 2 mu/omega"}


# -- calibrate --------------------------------------------------------------------------------
def _header(result: Result) -> Callable[[], str]:
    def text() -> str:
        e = result.estimates
        return (f"# Calibrated by huygens-rig calibrate from {result.data.source}\n"
                f"# eps = {e['eps'].value:.4g} [{e['eps'].lo:.4g}, {e['eps'].hi:.4g}], "
                f"alpha = {e['alpha'].value:.4g} [{e['alpha'].lo:.4g}, {e['alpha'].hi:.4g}], "
                f"rho = {e['rho'].value:.4g} (95 % intervals: calibration.json)\n")

    return text


def _draw(tmp: Path, result: Result) -> None:
    sim = restrict(twin.record(result.case, int(result.data.cycles[0][-1]) + 2,
                               seed=FIGURE_SEED), result.data)
    figures.delay_figure(tmp / "fit_delay.png", result.data, sim)
    figures.periods_figure(tmp / "fit_periods.png", result.data, sim)


def _print(result: Result, out: Path) -> None:
    print(f"{out}: calibrated from {result.data.source} ({result.data.span + 1} cycles, "
          f"{result.fit.simulations} twin records, {result.seconds:.1f} s)")
    for name, e in result.estimates.items():
        print(f"  {name:<18} {e.value:<12.6g} 95 % [{e.lo:.6g}, {e.hi:.6g}]")


def run_calibrate(args: argparse.Namespace) -> None:
    output.check_out(args.out)
    dfit, mu, h = _decay(args)
    data = load(args.data) if args.data is not None else None
    with output.staged(args.out) as tmp:
        if dfit is not None:
            output.write_json(tmp / "decay.json", _decay_record(dfit, args.decay))
        if data is None:
            assert dfit is not None
            print(f"{args.out}: mu = {dfit.mu.value:.6g} {dfit.mu.lo:.6g}..{dfit.mu.hi:.6g}, "
                  f"h = {dfit.h.value:.6g} {dfit.h.lo:.6g}..{dfit.h.hi:.6g}")
            return
        with mapper_for(args) as mapper:
            result = calibrate(data, mu=mu, h=h, mapper=mapper)
        fixed = {"mu": mu, "h": h,
                 "from": str(args.decay) if args.decay is not None else
                 ("given" if args.mu or args.h else "the paper's values")}
        doc = report(result, fixed=fixed)
        common = result.noise_common
        doc["config_has_noise_common"] = common > 0.0 and output.knows_common_noise()
        output.write_config(tmp / "config.yaml", result.case, noise_common=common,
                            header=_header(result))
        output.write_json(tmp / "calibration.json", doc)
        _draw(tmp, result)
    _print(result, args.out)


def main(argv: Sequence[str] | None = None) -> int:
    args = cli_args.parse(parser(), argv)
    if isinstance(args, int):
        return args

    def work() -> None:
        _check(args)
        if args.validate:
            from huygens_ros.lab.calibrate import validate

            validate.run(args)
        else:
            run_calibrate(args)

    code, _ = staging.run_command(PROG, work, interrupted="nothing written",
                                  usage=(UsageError,))
    return code


if __name__ == "__main__":
    sys.exit(main())
