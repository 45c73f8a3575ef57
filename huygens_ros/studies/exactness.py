"""Whether a recorded run is the core's: its impacts against `fast.simulate` of the same
parameters, bit for bit (the benchmarks check every run they time)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from huygens_ros.ros import cdr
from huygens_ros.ros.clock_setup import clock_setup
from huygens_ros.sim import fast
from huygens_ros.sim.params import WallParams


def core_impacts(run_info: Mapping[str, Any]) -> dict[str, list[int]]:
    """Each clock's kick stamps (ns) in the core's run of the parameters a run recorded."""
    config = run_info["config"]
    n = int(run_info["clocks"])
    names = [f"clock_{k + 1}" for k in range(n)]
    setups = [clock_setup(config[name], index=k) for k, name in enumerate(names)]
    seeds = {s.seed for s in setups}
    if len(seeds) != 1:
        raise ValueError(f"the core draws every clock's noise from one seed, not {seeds}")
    wall = WallParams(alpha=[s.alpha for s in setups], delay=setups[0].delay)
    run = fast.simulate([s.core for s in setups], wall, periods=int(run_info["periods"]),
                        seed=seeds.pop())
    out: dict[str, list[int]] = {name: [] for name in names}
    for stamp, i in run.impacts:
        out[names[i]].append(stamp)
    return out


def bag_impacts(bag: Path) -> dict[str, list[int]]:
    from huygens_ros.bag.reader import open_bag

    out: dict[str, list[int]] = {}
    for _, _, _, raw in open_bag(bag).messages(["/wall/impacts"]):
        name, stamp = cdr.parse_header(raw)
        out.setdefault(name, []).append(stamp)
    return out


def same_as_core(bag: Path) -> bool:
    from huygens_ros.bag.reader import open_bag

    info = open_bag(bag).metadata
    want = core_impacts(info)
    got = bag_impacts(bag)
    return all(got.get(name, []) == stamps for name, stamps in want.items())
