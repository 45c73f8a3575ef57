"""`huygens-rig bench live`: what serving the graph to a viewer costs the run.

The same run (Fig. 6 case unless --config) without a live view, with one nobody watches,
with a viewer on the shipped layout's topics, and with a viewer on every topic, taking
turns; each timed as `bench graph` times it (from the clocks' start to the summary), and
its CPU time counted (all its processes and the viewer's: a figure other work on the
machine leaves alone, unlike the rate).
The viewer is a Foxglove WebSocket client (huygens_ros/live/viewer.py) in a process of its
own at niceness 10 (as the scene), as a person's viewer yields to the run.
"""

from __future__ import annotations

import argparse
import json
import re
import resource
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from huygens_ros.cli import args as cli_args

# What the shipped layout (layouts/huygens.json) shows, and the time it needs.
LAYOUT_TOPICS = {"/analyzer/delay", "/analyzer/clock_1/period", "/analyzer/clock_2/period",
                 "/analyzer/locked", "/analyzer/summary", "/scene/markers", "/clock"}
# name: (live view, the viewer's topics: None all, False no viewer)
CASES: dict[str, tuple[bool, list[str] | None | bool]] = {
    "none": (False, False), "live, unwatched": (True, False),
    "live, layout's topics": (True, sorted(LAYOUT_TOPICS)), "live, every topic": (True, None),
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


VIEWER_NICE = 10  # as the scene: a person's viewer yields to the run


def _viewer(port: int, wanted: list[str] | None) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "huygens_ros.live.viewer", f"ws://127.0.0.1:{port}",
           "--nice", str(VIEWER_NICE)]
    if wanted is not None:
        cmd += ["--topics", *wanted]
    return subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def run_once(periods: int, config: str | None, wanted: list[str] | None | bool,
             live: bool) -> dict[str, float]:
    """One run; `wanted`: the viewer's topics (None: all; False: no viewer)."""
    with tempfile.TemporaryDirectory(prefix="huygens-bench-live-") as tmp:
        cmd = [str(Path(sys.executable).parent / "huygens-rig"), "run", "--periods",
               str(periods), "--summary", f"{tmp}/s.json"]
        if config:
            cmd += ["--config", config]
        port = free_port()
        if live:
            cmd += ["--live", str(port)]
        cpu0 = _children_cpu()
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        viewer = _viewer(port, wanted) if wanted is not False else None  # type: ignore[arg-type]
        out, err = proc.communicate()
        total = time.monotonic() - t0
        received, viewer_cpu = 0, 0.0
        if viewer is not None:
            got = json.loads(viewer.communicate("")[0])
            received, viewer_cpu = sum(got["counts"].values()), got["cpu"]
        cpu = _children_cpu() - cpu0
        if proc.returncode != 0:
            raise RuntimeError(f"rig failed ({proc.returncode}): {err[-500:]}")
        stamps = [float(m.group(1)) for m in re.finditer(
            r"\[INFO\] \[(\d+\.\d+)\] \[clock_\d\]: clock_\d running", err + out)]
        end = Path(f"{tmp}/s.json").stat().st_mtime
        run = end - min(stamps) if stamps else total
        return {"seconds": run, "periods_per_s": periods / run, "received": received,
                "cpu_ms_per_period": 1e3 * (cpu - viewer_cpu) / periods,
                "viewer_ms_per_period": 1e3 * viewer_cpu / periods}


def _children_cpu() -> float:
    """CPU seconds of every process this one has reaped: the rig's nodes (reaped by the
    launcher, which this process reaps) and the viewer; what other work on the machine
    does not change, unlike a rate."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main(argv: list[str] | None = None) -> int:
    from huygens_ros.studies.bench import paper_config

    ap = argparse.ArgumentParser(prog="huygens-rig bench live", description=__doc__)
    ap.add_argument("--periods", type=cli_args.integer(1), default=5000)
    ap.add_argument("--rounds", type=cli_args.integer(1), default=2)
    ap.add_argument("--config", default=None)
    args = ap.parse_args(argv)
    config = args.config or paper_config()
    print(f"config: {config or 'defaults'}; {args.periods} periods, {args.rounds} rounds, "
          "cases taking turns")
    results: dict[str, list[dict[str, float]]] = {name: [] for name in CASES}
    for _ in range(args.rounds):
        for name, (live, wanted) in CASES.items():
            results[name].append(run_once(args.periods, config, wanted, live))
    floor = max(r["periods_per_s"] for r in results["none"])
    cpu_floor = min(r["cpu_ms_per_period"] for r in results["none"])
    print("rig CPU: every process of the run, the live view's included (in the analyzer's "
          "process); the viewer's apart")
    print(f"{'case':24} {'best periods/s':>15} {'vs none':>8} {'rig CPU ms/per.':>16} "
          f"{'vs none':>8} {'viewer ms/per.':>15} {'viewer got':>11}")
    for name, rs in results.items():
        best = max(rs, key=lambda r: r["periods_per_s"])
        cpu = min(r["cpu_ms_per_period"] for r in rs)
        seen = min(r["viewer_ms_per_period"] for r in rs)
        print(f"{name:24} {best['periods_per_s']:15.0f} {best['periods_per_s'] / floor:8.3f} "
              f"{cpu:16.3f} {cpu / cpu_floor:8.3f} {seen:15.3f} {int(best['received']):11d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
