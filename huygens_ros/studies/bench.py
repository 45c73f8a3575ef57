"""`huygens-rig bench core|graph|live`: how fast, measured, never asserted in a test.

graph: the full rig (2 clocks, photogate, analyzer) for N periods, timed from the clocks'
start to the analyzer's summary, beside two floors: the bare round trip of two rclpy
processes (each simulated period needs at least one round trip between the clocks), and
the floor of the recorded run's own messages (the same processes sending them with no
logic, `bench_floor`); then the recorded bag played back into the analyzer as fast as
possible.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from huygens_ros.cli import args as cli_args
from huygens_ros.ros.env import DomainLease, ros_defaults

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.executors import Executor

PING, PONG = "/bench/ping", "/bench/pong"


def _pong() -> None:
    import rclpy
    from std_msgs.msg import Float64

    from huygens_ros.nodes.common import make_executor
    from huygens_ros.ros import qos

    rclpy.init()
    node = rclpy.create_node("pong")
    pub = node.create_publisher(Float64, PONG, qos.data_qos())
    node.create_subscription(Float64, PING, pub.publish, qos.data_qos())
    ex = make_executor()
    ex.add_node(node)
    try:
        while rclpy.ok():
            ex.spin_once(timeout_sec=0.1)
    except (Exception, KeyboardInterrupt):  # noqa: BLE001  (ended by the benchmark's SIGINT)
        pass


def round_trip(n: int, env: dict[str, str]) -> float:
    """Seconds per round trip between two rclpy processes (Float64, reliable)."""
    import rclpy
    from std_msgs.msg import Float64

    from huygens_ros.ros import qos

    peer = subprocess.Popen([sys.executable, "-m", "huygens_ros.studies.bench", "_pong"], env=env)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
    try:
        node = rclpy.create_node("ping", context=ctx)
        got: list[float] = []
        pub = node.create_publisher(Float64, PING, qos.data_qos())
        node.create_subscription(Float64, PONG, lambda m: got.append(m.data), qos.data_qos())
        ex = make_executor_for(ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() < 1 or node.count_publishers(PONG) < 1:
            ex.spin_once(timeout_sec=0.01)
            if time.monotonic() > deadline:
                raise RuntimeError("pong never appeared")
        for _ in range(3):  # the first messages pay for matching
            pub.publish(Float64(data=-1.0))
            while not got:
                ex.spin_once(timeout_sec=0.1)
            got.clear()
        t0 = time.perf_counter()
        for k in range(n):
            pub.publish(Float64(data=float(k)))
            while not got:
                ex.spin_once(timeout_sec=0.1)
            got.clear()
        return (time.perf_counter() - t0) / n
    finally:
        peer.send_signal(2)
        peer.wait(timeout=10)
        rclpy.try_shutdown(context=ctx)


def make_executor_for(ctx: Context) -> Executor:
    try:
        # Its defining module: rclpy.experimental re-exports it without declaring so.
        from rclpy.experimental.events_executor import EventsExecutor
    except ImportError:  # an older rclpy: no events executor
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=ctx)
    return EventsExecutor(context=ctx)


def graph(periods: int, *, record: bool, config: str | None,
          per_process: int | None = None) -> dict[str, float]:
    """Run the rig; time from 'running' to the summary, from the nodes' own log stamps.
    Recorded, the floor of its messages is measured too (`floor_seconds`, nan if the floor
    did not finish)."""
    with tempfile.TemporaryDirectory(prefix="huygens-bench-") as tmp:
        cmd = [str(Path(sys.executable).parent / "huygens-rig"), "run", "--periods", str(periods),
               "--summary", f"{tmp}/s.json"]
        if config:
            cmd += ["--config", config]
        if per_process:
            cmd += ["--per-process", str(per_process)]
        if record:
            cmd += ["--record", f"{tmp}/bag"]
        t0 = time.monotonic()
        out = subprocess.run(cmd, capture_output=True, text=True)
        total = time.monotonic() - t0
        if out.returncode != 0:
            raise RuntimeError(f"rig failed ({out.returncode}): {out.stderr[-500:]}")
        stamps = [float(m.group(1)) for m in re.finditer(
            r"\[INFO\] \[(\d+\.\d+)\] \[clock_\d\]: clock_\d running", out.stderr + out.stdout)]
        end = Path(f"{tmp}/s.json").stat().st_mtime
        run = end - min(stamps) if stamps else total
        size = sum(f.stat().st_size for f in Path(f"{tmp}/bag").glob("*")) if record else 0
        summary = json.loads(Path(f"{tmp}/s.json").read_text())
        result = {"periods": periods, "seconds": run, "total_seconds": total,
                  "periods_per_s": periods / run, "bag_bytes": size,
                  "messages": sum(summary.get("messages", {}).values())}
        if record:
            result.update(playback(Path(tmp), summary))
            from huygens_ros.studies.bench_graph import floor_seconds

            result["floor_seconds"] = floor_seconds(Path(tmp) / "bag", Path(tmp),
                                                    per_process=per_process, what="the run")
    return result


def playback(tmp: Path, live: dict[str, Any]) -> dict[str, float]:
    """`play BAG --analyze` of the bag just recorded, as fast as possible, whole command."""
    cmd = [str(Path(sys.executable).parent / "huygens-rig"), "play", str(tmp / "bag"),
           "--analyze", "--summary", str(tmp / "p.json")]
    t0 = time.monotonic()
    out = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.monotonic() - t0
    if out.returncode != 0:
        raise RuntimeError(f"playback failed ({out.returncode}): {out.stderr[-500:]}")
    replayed = json.loads((tmp / "p.json").read_text())
    same = all(replayed.get(k) == v for k, v in live.items() if k != "run")
    return {"play_seconds": seconds, "play_same": float(same)}


def paper_config() -> str | None:
    """The paper's longest run (Fig. 6) as installed, if it is: the case the goals name."""
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory("huygens_ros")) / "config" / "paper_fig6_stop.yaml"
    except Exception:  # noqa: BLE001  (not in the ament index: the launcher's defaults)
        return None
    return str(path) if path.is_file() else None


# Benchmarks that are programs of their own, by name: their modules in studies/.
OWN_OPTIONS = {"core": "bench_core", "faults": "soak", "hosts": "bench_hosts",
               "calibrate": "bench_calibrate", "live": "bench_live"}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] and argv[0] in OWN_OPTIONS:
        # Their options are their own: parsed here, `--periods` would never reach them.
        module = importlib.import_module(f"huygens_ros.studies.{OWN_OPTIONS[argv[0]]}")
        return int(module.main(argv[1:]))
    ap = argparse.ArgumentParser(prog="huygens-rig bench")
    ap.add_argument("what", choices=["graph", *OWN_OPTIONS, "_pong"])
    ap.add_argument("--periods", type=cli_args.integer(1), default=20000)
    ap.add_argument("--round-trips", type=cli_args.integer(1), default=5000)
    ap.add_argument("--config", default=None,
                    help="parameter file (default: the installed paper_fig6_stop.yaml)")
    ap.add_argument("--clocks", type=cli_args.integer(2, 32), nargs="+", default=None,
                    help="many clocks: each N in step and spread, beside its message floor")
    ap.add_argument("--per-process", type=cli_args.integer(1, 32), default=None,
                    help="clocks per process (default: with --clocks all in one, else the "
                    "launcher's auto)")
    ap.add_argument("--wall", choices=["in-step", "spread", "both"], default="both")
    args = ap.parse_args(argv)
    if args.what == "_pong":
        _pong()
        return 0
    ros_defaults()
    if args.clocks:
        from huygens_ros.studies import bench_graph

        walls = list(bench_graph.WALLS) if args.wall == "both" else [args.wall]
        periods = args.periods if "--periods" in argv else 1000
        return bench_graph.main(clocks=args.clocks, per_process=args.per_process,
                                walls=walls, periods=periods, cfg=args.config)
    if args.config is None:
        args.config = paper_config()
    print(f"config: {args.config or 'defaults (identical clocks kicking in step)'}")
    with DomainLease() as lease:
        env = {**os.environ, "ROS_DOMAIN_ID": str(lease.domain_id)}
        rt = round_trip(args.round_trips, env)
    floor = 1.0 / rt
    print(f"floor: round trip between two rclpy processes {rt * 1e6:.0f} us "
          f"-> at most {floor:.0f} periods/s")
    plain = graph(args.periods, record=False, config=args.config, per_process=args.per_process)
    rec = graph(args.periods, record=True, config=args.config, per_process=args.per_process)
    for name, r in (("graph", plain), ("graph+record", rec)):
        print(f"{name}: {r['periods']} periods in {r['seconds']:.2f} s "
              f"({r['periods_per_s']:.0f} periods/s, {r['periods_per_s'] / floor:.2f} of the "
              f"round trip's; 250,000 periods would take {250000 / r['periods_per_s']:.0f} s)")
    message_floor = rec["periods"] / rec["floor_seconds"]
    print(f"message floor: the same processes sending the recorded run's messages, no logic: "
          f"{message_floor:.0f} periods/s; graph+record is "
          f"{rec['periods_per_s'] / message_floor:.2f} of it")
    print(f"recording costs {100 * (1 - rec['periods_per_s'] / plain['periods_per_s']):.1f}% "
          f"of the graph's rate; bag {rec['bag_bytes'] / rec['periods']:.0f} bytes per period")
    rate = rec["periods"] / rec["play_seconds"]
    print(f"playback into the analyzer: {rec['periods']} periods in {rec['play_seconds']:.2f} s "
          f"including ~1.5 s of start-up ({rate:.0f} periods/s); the summary "
          f"{'equals' if rec['play_same'] else 'DIFFERS FROM'} the live one")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
