"""`huygens-rig`: run the rig, play a bag back, look at it, map where clocks lock."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

from huygens_ros import __version__, cli_args, config, theory
from huygens_ros.errors import HuygensError
from huygens_ros.params import ClockParams
from huygens_ros.processes import Processes
from huygens_ros.ros_env import DomainLease, ros_defaults

PLAY_LEAD = 500.0  # s of simulated time the player may run ahead of the analyzer's ack

class UsageError(HuygensError):
    """Bad command-line arguments (exit code 2)."""


_count = cli_args.integer(0)
_rate = cli_args.number(0.0, " (0 = as fast as possible)")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID (default: a free one, held for the run)")
    p.add_argument("--rate", type=_rate, default=0.0,
                   help="simulated/real time: 0 = as fast as possible, 1 = the rig's pace")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="huygens-rig", description=__doc__)
    ap.add_argument("--version", action="version", version=f"huygens_ros {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="start the clocks, photogate and analyzer")
    run.add_argument("--config", type=Path, help="ROS 2 parameter file (sections per node)")
    run.add_argument("--clocks", type=_count, default=2)
    run.add_argument("--periods", type=_count, default=1000,
                     help="stop after clock_1 completes N periods (0 = until Ctrl-C)")
    run.add_argument("--record", type=Path, help="record an MCAP bag into this new directory")
    run.add_argument("--seed", type=_count, default=None, help="override every seed")
    run.add_argument("--summary", type=Path, help="also write the analyzer's summary here")
    _common(run)
    play = sub.add_parser("play", help="play a bag back (like `ros2 bag play`)")
    play.add_argument("bag", type=Path)
    play.add_argument("--analyze", action="store_true", help="run the analyzer on the playback")
    play.add_argument("--start-offset", type=float, default=0.0, help="skip this many sim s")
    play.add_argument("--topics", nargs="+", default=None, help="only these topics")
    play.add_argument("--loop", action="store_true")
    play.add_argument("--summary", type=Path)
    _common(play)
    for name, help_ in (("report", "print a bag's summary and draw its figures"),
                        ("repair", "recover a bag whose recorder was killed"),
                        ("lockmap", "sweep alpha and eps: where do the clocks lock?"),
                        ("bench", "benchmarks: `bench core` and `bench graph`")):
        s = sub.add_parser(name, help=help_, add_help=False)
        s.add_argument("rest", nargs=argparse.REMAINDER)
    return ap


# -- run ------------------------------------------------------------------------------------
def plan(args: argparse.Namespace) -> tuple[dict[str, dict[str, object]], dict]:
    """Each node's parameters for this run, and the run's description for the bag."""
    if args.clocks < 2:
        raise UsageError(f"--clocks {args.clocks}: must be >= 2")
    cfg = config.load(args.config, args.clocks)
    names = [f"clock_{k + 1}" for k in range(args.clocks)]
    clocks = {n: config.node_params(cfg, n) for n in names}
    if args.seed is not None:
        for values in clocks.values():
            values["seed"] = args.seed
    cores = {n: config.clock_params(v) for n, v in clocks.items()}
    reference = cores[names[0]].period
    nodes: dict[str, dict[str, object]] = {}
    for n, values in clocks.items():
        nodes[n] = {
            **_typed(values, config.CLOCK_PARAMS), "clocks": args.clocks,
            "periods": args.periods, "reference_period": reference, "rate": args.rate,
            "with_photogate": True, "with_analyzer": True,
        }
    gate = config.node_params(cfg, "photogate")
    if args.seed is not None:
        gate["seed"] = args.seed
    nodes["photogate"] = {**_typed(gate, config.PHOTOGATE_PARAMS), "clocks": args.clocks,
                          "with_analyzer": True}
    analyzer = _typed(config.node_params(cfg, "analyzer"), config.ANALYZER_PARAMS)
    run_info = {
        "huygens_ros_version": __version__, "clocks": args.clocks, "periods": args.periods,
        "config": {**nodes, "analyzer": analyzer},
        "config_file": str(args.config) if args.config else None,
        "predictions": predictions(cores[names[0]], cores[names[1]], clocks[names[0]]),
    }
    nodes["analyzer"] = {
        **analyzer, "clocks": args.clocks, "record": str(args.record or ""),
        "summary_file": str(args.summary or ""), "with_photogate": True,
        "run_info": json.dumps(run_info, sort_keys=True),
        "predictions": json.dumps(run_info["predictions"]),
    }
    return nodes, run_info


def _typed(values: dict[str, object], known: dict[str, type]) -> dict[str, object]:
    # ROS refuses an int where a double was declared: 4 must travel as 4.0.
    return {k: float(v) if known.get(k) is float and isinstance(v, int) else v
            for k, v in values.items()}


def predictions(c1: ClockParams, c2: ClockParams, values: dict[str, object]) -> dict[str, float]:
    """Theory for the first pair, for the analyzer to set beside what it measures.

    Delays are (Phi_1 - Phi_2) / 2pi = -phi / 2pi, taken in (-1, 0].
    """
    omega = 0.5 * (c1.omega + c2.omega)
    eps = 0.5 * (c1.omega - c2.omega)
    alpha = float(values.get("alpha", 7e-4))  # type: ignore[arg-type]
    out: dict[str, float] = {}
    phi_paper = theory.fixed_points(eps, alpha, c1.mu, c1.h)[0]
    if phi_paper is not None:
        out["locked_delay_paper"] = -phi_paper / (2.0 * math.pi)
    try:
        phi_exact = theory.locked_phase_exact(eps, alpha, c1.mu, c1.h, omega)
    except HuygensError:
        phi_exact = None
    if phi_exact is not None:
        out["locked_delay_exact"] = -phi_exact / (2.0 * math.pi)
    return out


def launch(nodes: dict[str, dict[str, object]], *, domain: int | None, order: list[str],
           exes: dict[str, str], watch: str, quiet: bool = False,
           env: dict[str, dict[str, str]] | None = None) -> int:
    """Start the nodes (in `order`), wait for `watch` to finish, stop the rest cleanly."""
    lease = DomainLease(domain)
    common = ros_defaults(dict(os.environ))
    common["ROS_DOMAIN_ID"] = str(lease.domain_id)
    procs = Processes(common)
    interrupted = False

    def on_signal(signum: int, _frame: object) -> None:
        nonlocal interrupted
        interrupted = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    with tempfile.TemporaryDirectory(prefix="huygens-run-") as tmp:
        params = Path(tmp) / "params.yaml"
        config.write(params, nodes)
        if not quiet:
            print(f"huygens-rig: ROS_DOMAIN_ID={lease.domain_id} (loopback only unless "
                  "ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise)", file=sys.stderr)
        try:
            for name in order:
                # Clocks wait on each other every kick; the consumers only need throughput
                # (flow control bounds their lag), so they yield the cores to the clocks.
                procs.start(exes[name], name, params, nice=0 if exes[name] == "clock" else 5,
                            env=(env or {}).get(name))
            code = _supervise(procs, watch, lambda: interrupted)
            if not interrupted and code == 0:
                # The others finish on their own after a run; after a failure (a bad
                # parameter) they would only wait for the one that is gone.
                procs.wait_all(timeout=10.0)
        finally:
            procs.stop()
            for s, h in old.items():
                signal.signal(s, h)
            lease.release()
    failed = procs.failures()
    if interrupted:
        print("huygens-rig: interrupted; every node stopped", file=sys.stderr)
    if failed:
        print(f"huygens-rig: node failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 130 if interrupted else code


def _supervise(procs: Processes, watch: str, interrupted) -> int:  # noqa: ANN001
    """Wait for `watch` to exit; a node that fails first ends the run."""
    target = next(n for n in procs.nodes if n.name == watch)
    while True:
        if interrupted():
            return 130
        if target.code is not None:
            return target.code
        time.sleep(0.05)


def cmd_run(args: argparse.Namespace) -> int:
    nodes, _ = plan(args)
    if args.record is not None and args.record.exists() and any(args.record.iterdir()):
        raise UsageError(f"--record {args.record}: directory exists and is not empty")
    names = [n for n in nodes if n.startswith("clock_")]
    exes = {n: "clock" for n in names} | {"photogate": "photogate", "analyzer": "analyzer"}
    return launch(nodes, domain=args.domain_id, order=["analyzer", "photogate", *names],
                  exes=exes, watch="analyzer")


# -- play -----------------------------------------------------------------------------------
def cmd_play(args: argparse.Namespace) -> int:
    from huygens_ros.bag.reader import open_bag

    bag = open_bag(args.bag)
    info = bag.metadata
    clocks = int(info.get("clocks", 2)) if isinstance(info, dict) else 2
    nodes: dict[str, dict[str, object]] = {
        "player": {"bag": str(args.bag), "rate": args.rate, "start_offset": args.start_offset,
                   "topics": args.topics or [""], "loop": args.loop,
                   "with_analyzer": args.analyze},
    }
    order = ["player"]
    exes = {"player": "player"}
    if args.analyze:
        if args.loop:
            raise UsageError("--analyze and --loop: a looping playback never ends")
        recorded = info.get("config", {}).get("analyzer", {})
        nodes["analyzer"] = {
            **_typed(dict(recorded), config.ANALYZER_PARAMS),
            "clocks": clocks, "record": "", "summary_file": str(args.summary or ""),
            "with_photogate": True, "photogate_paces": False,
            "run_info": json.dumps(info, sort_keys=True),
            "predictions": json.dumps(info.get("predictions", {})),
            "expect_counts": json.dumps(_played_counts(bag, args)),
        }
        order = ["analyzer", "player"]
        exes["analyzer"] = "analyzer"
        # A longer leash than live: the player pauses less often for the analyzer's ack.
        # At most lead * 5/4 of simulated time is in flight, ~900 messages a topic (the
        # history keeps 2000), so nothing can be dropped.
        for name in ("analyzer", "player"):
            nodes[name]["flow_lead"] = PLAY_LEAD
    env = {}
    if "RMW_FASTRTPS_PUBLICATION_MODE" not in os.environ:
        # The player needs throughput, not latency: asynchronous sends (measured: 2870
        # against 2540 periods/s into the analyzer) unless the user chose a mode.
        env["player"] = {"RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS"}
    return launch(nodes, domain=args.domain_id, order=order, exes=exes,
                  watch="analyzer" if args.analyze else "player", env=env)


def _played_counts(bag, args: argparse.Namespace) -> dict[str, int]:  # noqa: ANN001
    """How many messages of each topic the player will send the analyzer.

    The analyzer ends when it has them all: the statuses say when the clocks finished,
    but nothing else says how many /clock ticks are still on their way.
    """
    names = [t for t in (args.topics or list(bag.topics)) if not t.startswith("/analyzer/")]
    if not args.start_offset:
        return {t: bag.topics[t].count for t in names if t in bag.topics}
    start = (bag.start_ns or 0) + int(args.start_offset * 1e9)
    counts = dict.fromkeys(names, 0)
    for topic, _type, _t, _raw in bag.messages(names, start_ns=start):
        counts[topic] += 1
    return counts


def cmd_repair(argv: list[str]) -> int:
    """Like `ros2 bag reindex`: rebuild a killed recorder's bag from what reached the disk."""
    from huygens_ros.bag.repair import repair

    ap = argparse.ArgumentParser(prog="huygens-rig repair", description=cmd_repair.__doc__)
    ap.add_argument("bag", type=Path)
    args = ap.parse_args(argv)
    report = repair(args.bag)
    print(json.dumps(report, indent=2, default=str))
    return 0


def _delegate(command: str, rest: list[str]) -> int:
    if command == "report":
        from huygens_ros import report

        return report.main(rest)
    if command == "repair":
        return cmd_repair(rest)
    if command == "lockmap":
        from huygens_ros import lockmap

        return lockmap.main(rest)
    from huygens_ros import bench

    return bench.main(rest)


DELEGATED = ("report", "repair", "lockmap", "bench")


def main(argv: list[str] | None = None) -> int:
    ros_defaults()
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in DELEGATED:
        # Their own parsers take every option, so argparse must not look at them here.
        try:
            return _delegate(argv[0], argv[1:])
        except HuygensError as e:
            print(f"huygens-rig {argv[0]}: error: {e}", file=sys.stderr)
            return 1
    args = parser().parse_args(argv)
    try:
        if args.command == "run":
            return cmd_run(args)
        if args.command == "play":
            return cmd_play(args)
        return _delegate(args.command, args.rest)
    except UsageError as e:
        print(f"huygens-rig: error: {e}", file=sys.stderr)
        return 2
    except HuygensError as e:
        print(f"huygens-rig: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
