"""Many clocks on one wall: composed (several clock nodes in one process) and alone, the
graph's impacts are the core's, and a crowded start is no stall; every clock in one
process (one sub-wall) records what the clocks each in their own process record."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from conftest import PAIR, StartRig, write_config

from huygens_ros.bag.reader import open_bag
from huygens_ros.ros import cdr, topics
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
    _exact_run(rigs, tmp_path, "--clocks", "16", "--per-process", "1", "--periods", "12",
               timeout=240)


def test_the_exactness_check_can_fail(tmp_path: Path) -> None:
    """What the tests above rely on tells a run from another one."""
    sections: dict[str, dict[str, object]] = {
        "clock_1": {"clocks": 2, "periods": 30}, "clock_2": {"clocks": 2, "periods": 30}}
    info = {"clocks": 2, "periods": 30, "config": sections}
    a = core_impacts(info)
    sections["clock_2"]["omega"] = 4.5
    assert core_impacts(info) != a and len(a["clock_1"]) == 30


# -- every clock in one process: the same run as each in its own ------------------------------
def _recorded(bag: Path, clocks: int) -> dict[str, list[bytes]]:
    """What the clocks and the photogate published, per writer and in its order: each
    clock's impacts and motion, the gate's crossings of each clock (how the writers'
    messages interleave is DDS's, not the run's)."""
    out: dict[str, list[bytes]] = {}
    names = [f"clock_{k + 1}" for k in range(clocks)]
    wanted = [topics.IMPACTS, topics.CROSSINGS, *(topics.motion(n) for n in names)]
    for topic, _, _, raw in open_bag(bag).messages(wanted):
        key = topic
        if topic in (topics.IMPACTS, topics.CROSSINGS):
            key = f"{topic} {cdr.parse_header(raw)[0]}"
        out.setdefault(key, []).append(raw)
    return out


def _run(rigs: StartRig, out: Path, args: list[str], per_process: int) -> tuple[
        dict[str, list[bytes]], dict[str, Any]]:
    out.mkdir()
    rig = rigs("run", *args, "--per-process", str(per_process), "--record", str(out / "bag"),
               "--summary", str(out / "s.json"))
    assert rig.wait(240) == 0, rig.text[-3000:]
    assert " lost " not in rig.text, rig.text[-3000:]
    assert same_as_core(out / "bag")
    summary = json.loads((out / "s.json").read_text())
    assert summary["exact"] is True and summary["complete"] is True
    return _recorded(out / "bag", int(args[args.index("--clocks") + 1])), summary


def _noisy(path: Path, clocks: int) -> Path:
    return write_config(path, {"positions": [0.3 * k for k in range(clocks)], "seed": 4,
                               "noise": 0.093, "noise_common": 0.2},
                        **{f"clock_{k + 1}": {"omega": 4.48799 + 2e-4 * (k - 1),
                                              "initial_phase": 2.1 * k} for k in range(clocks)})


def _stop(path: Path, clocks: int, who: int, mode: str) -> Path:
    """The paper's Fig. 6 pair (config/paper_fig6_stop.yaml) with the stop brought early."""
    pair: dict[str, dict[str, Any]] = {
        "clock_1": {"omega": 4.48809, "initial_phase": 0.0},
        "clock_2": {"omega": 4.48789, "initial_phase": 2.5132741228718345}}
    pair[f"clock_{who}"] |= {"stop_at_period": 40, "stop_mode": mode}
    return write_config(path, {**PAIR, "noise": 0.093, "seed": 6}, **pair)


CASES = {
    "in step, 3": (3, 60, None),
    "spread, 8": (8, 30, _spread),
    "noisy, common noise, spread, 3": (3, 80, _noisy),
    "Fig. 6, clock 2 held": (2, 90, lambda p, n: _stop(p, n, 2, "hold")),
    "Fig. 6, clock 1 runs down": (2, 90, lambda p, n: _stop(p, n, 1, "run_down")),
}


@pytest.mark.parametrize("case", list(CASES))
def test_one_process_for_every_clock_records_the_run_of_one_each(
        rigs: StartRig, tmp_path: Path, case: str) -> None:
    clocks, periods, config = CASES[case]
    args = ["--clocks", str(clocks), "--periods", str(periods)]
    if config is not None:
        args += ["--config", str(config(tmp_path / "c.yaml", clocks))]
    alone, alone_summary = _run(rigs, tmp_path / "alone", args, 1)
    together, together_summary = _run(rigs, tmp_path / "together", args, clocks)
    assert sorted(together) == sorted(alone)
    assert len(alone) == 2 * clocks + clocks  # impacts, motion, crossings of each
    for key, messages in alone.items():
        assert together[key] == messages, key
    # After a stop the next clock keeps /clock from when the stop's word reaches it, which
    # among lone processes is a matter of timing (see lockstep's leads_at): a tick may be
    # skipped there, never in one process.
    ticks = together_summary["messages"].pop("/clock"), alone_summary["messages"].pop("/clock")
    assert ticks[0] == periods and ticks[1] in (periods, periods - 1)
    assert together_summary == alone_summary
