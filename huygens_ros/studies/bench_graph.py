"""`huygens-rig bench graph --clocks N ...`: many clocks on one wall, each run beside its
message floor, in one benchmark run.

For each N: the real graph (recorded, so its impacts are checked against the core's bit
for bit and its message pattern read from its bag), then the floor of that pattern
(:mod:`huygens_ros.studies.bench_floor`: the same processes sending the same messages with
no logic).  In step: identical clocks at one place, kicking at one instant (every kick
needs a status).  Spread: the clocks 0.3 m apart on the wall (the knocks take ~47 us
from one to the next) and started at phases spread over the cycle.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from huygens_ros.ros import config
from huygens_ros.ros.env import DomainLease
from huygens_ros.studies import bench_floor
from huygens_ros.studies.exactness import same_as_core

SPACING = 0.3  # m between neighbouring clocks on the spread wall
WALLS = ("in-step", "spread")


@dataclass(frozen=True)
class Result:
    clocks: int
    per_process: int
    wall: str
    periods: int
    seconds: float
    period: float  # s: clock_1's
    floor_seconds: float
    exact: bool

    @property
    def rate(self) -> float:
        return self.periods / self.seconds

    @property
    def real_time(self) -> float:
        """Times faster than the rig itself."""
        return self.rate * self.period

    @property
    def floor_rate(self) -> float:
        return self.periods / self.floor_seconds

    @property
    def ratio(self) -> float:
        return self.rate / self.floor_rate

    def row(self) -> str:
        return (f"| {self.clocks} | {self.per_process} | {self.wall} | {self.rate:.1f} | "
                f"{self.real_time:.0f}x | {self.floor_rate:.1f} | {self.ratio:.2f} | "
                f"{'yes' if self.exact else 'NO'} |")


HEADER = ("| clocks | per process | wall | periods/s | x real time | floor periods/s | "
          "of the floor | impacts = core |\n|---|---|---|---|---|---|---|---|")


def wall_config(path: Path, clocks: int, wall: str) -> Path:
    """A parameter file for `clocks` clocks on an in-step or a spread wall."""
    nodes: dict[str, dict[str, object]] = {}
    if wall == "spread":
        nodes["/**"] = {"positions": [SPACING * k for k in range(clocks)]}
        for k in range(clocks):
            nodes[f"clock_{k + 1}"] = {"initial_phase": 2.0 * math.pi * k / clocks}
    else:
        nodes["/**"] = {"alpha": 7e-4}
    config.write(path, nodes)
    return path


def real_run(tmp: Path, *, clocks: int, per_process: int, periods: int,
             cfg: Path | None) -> tuple[float, Path]:
    """The graph, recorded: seconds from the clocks' start to the summary, and its bag."""
    rig = str(Path(sys.executable).parent / "huygens-rig")
    bag = tmp / "bag"
    cmd = [rig, "run", "--clocks", str(clocks), "--per-process", str(per_process),
           "--periods", str(periods), "--record", str(bag), "--summary", str(tmp / "s.json")]
    if cfg is not None:
        cmd += ["--config", str(cfg)]
    t0 = time.time()
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"rig failed ({out.returncode}): {out.stderr[-800:]}")
    stamps = [float(m.group(1)) for m in re.finditer(
        r"\[INFO\] \[(\d+\.\d+)\] \[clock_\d+\]: clock_\d+ running", out.stderr + out.stdout)]
    end = (tmp / "s.json").stat().st_mtime
    start = min(stamps) if stamps else t0
    return end - start, bag


def measure(*, clocks: int, per_process: int, wall: str, periods: int,
            cfg: Path | None = None) -> Result:
    k = min(per_process, clocks)
    with tempfile.TemporaryDirectory(prefix="huygens-bench-graph-") as d:
        tmp = Path(d)
        if cfg is None:
            cfg = wall_config(tmp / "wall.yaml", clocks, wall)
        seconds, bag = real_run(tmp, clocks=clocks, per_process=k, periods=periods, cfg=cfg)
        exact = same_as_core(bag)
        from huygens_ros.bag.reader import open_bag

        period = bench_floor._period(open_bag(bag).metadata)
        floor = floor_seconds(bag, tmp, per_process=k, what=f"{clocks} clocks ({wall})")
    return Result(clocks, k, wall, periods, seconds, period, floor, exact)


def floor_seconds(bag: Path, tmp: Path, *, per_process: int | None, what: str) -> float:
    """The floor of a recorded run's messages: seconds for the same processes (`per_process`
    clocks each, None: the launcher's auto) to send them with no logic, recording too; nan
    after one line naming `what` if the floor did not finish."""
    from huygens_ros.bag.reader import open_bag
    from huygens_ros.cli.rig import auto_per_process

    info = open_bag(bag).metadata
    clocks = int(info["clocks"])
    k = per_process or auto_per_process(clocks)
    lead = float(info["config"]["analyzer"].get("flow_lead", 100.0))
    hosts = [list(range(i, min(i + k, clocks))) for i in range(0, clocks, k)]
    pattern = bench_floor.pattern_of(bag, hosts=hosts, lead=lead, record=True, tmp=tmp)
    with DomainLease() as lease:
        env = {**os.environ, "ROS_DOMAIN_ID": str(lease.domain_id)}
        try:
            return bench_floor.run_floor(pattern, domain=lease.domain_id, env=env)
        except RuntimeError as e:
            print(f"floor of {what} not measured: {e}", flush=True)
            return math.nan


def main(*, clocks: list[int], per_process: int | None, walls: list[str], periods: int,
         cfg: str | None) -> int:
    print(HEADER, flush=True)
    for n in clocks:
        for wall in walls:
            k = per_process or n
            r = measure(clocks=n, per_process=k, wall=wall, periods=periods,
                        cfg=Path(cfg) if cfg else None)
            print(r.row(), flush=True)
    return 0
