"""Many clocks on one wall: composed (several clock nodes in one process) and alone, the
graph's impacts are the core's, and a crowded start is no stall."""

from __future__ import annotations

import json
import math
from pathlib import Path

from conftest import StartRig, write_config

from huygens_ros.studies.exactness import bag_impacts, core_impacts, same_as_core


def _spread(path: Path, clocks: int) -> Path:
    """Clocks 0.3 m apart (the knocks take ~47 us to the next), started at spread phases."""
    return write_config(path, {"positions": [0.3 * k for k in range(clocks)]},
                        **{f"clock_{k + 1}": {"initial_phase": 2 * math.pi * k / clocks}
                           for k in range(clocks)})


def _exact_run(rigs: StartRig, tmp_path: Path, *args: str, timeout: float) -> str:
    rig = rigs("run", *args, "--record", str(tmp_path / "bag"),
               "--summary", str(tmp_path / "s.json"))
    assert rig.wait(timeout) == 0, rig.text[-3000:]
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["exact"] is True and summary["complete"] is True
    assert " lost " not in rig.text, rig.text[-3000:]
    got = bag_impacts(tmp_path / "bag")
    assert len(got) == int(args[args.index("--clocks") + 1])
    assert same_as_core(tmp_path / "bag")
    return rig.text


def test_sixteen_clocks_in_one_process_equal_the_core(rigs: StartRig, tmp_path: Path) -> None:
    text = _exact_run(rigs, tmp_path, "--clocks", "16", "--per-process", "16",
                      "--periods", "120", timeout=180)
    # One host, every clock its own node: each says it runs, under its own name.
    assert all(f"[clock_{k}]: clock_{k} running" in text for k in range(1, 17))
    assert "[clock_host_1]" in text


def test_eight_spread_clocks_in_two_processes_equal_the_core(
        rigs: StartRig, tmp_path: Path) -> None:
    cfg = _spread(tmp_path / "c.yaml", 8)
    text = _exact_run(rigs, tmp_path, "--config", str(cfg), "--clocks", "8",
                      "--per-process", "4", "--periods", "150", timeout=180)
    assert "[clock_host_1]" in text and "[clock_host_5]" in text


def test_sixteen_lone_clocks_start_without_a_false_loss(
        rigs: StartRig, tmp_path: Path) -> None:
    """18 processes starting at once on two cores: leases lapse while they start, and
    no clock may be declared lost for that (it was, at t = 0.000 s)."""
    _exact_run(rigs, tmp_path, "--clocks", "16", "--periods", "12", timeout=240)


def test_the_exactness_check_can_fail(tmp_path: Path) -> None:
    """What the tests above rely on tells a run from another one."""
    sections: dict[str, dict[str, object]] = {
        "clock_1": {"clocks": 2, "periods": 30}, "clock_2": {"clocks": 2, "periods": 30}}
    info = {"clocks": 2, "periods": 30, "config": sections}
    a = core_impacts(info)
    sections["clock_2"]["omega"] = 4.5
    assert core_impacts(info) != a and len(a["clock_1"]) == 30
