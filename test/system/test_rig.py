"""The rig through real DDS: locking, agreement with the core, determinism, isolation."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from conftest import PAIR, T0, Observer, StartRig, pair_config, wait_for, write_config
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64

from huygens_ros.bag.reader import open_bag
from huygens_ros.ros import cdr
from huygens_ros.sim.params import ClockParams, WallParams
from huygens_ros.sim.wall import simulate


def core_impacts(eps: float, periods: int, *, noise: float = 0.0, seed: int = 1,
                 clock_2: dict[str, Any] | None = None,
                 noise_common: float = 0.0) -> dict[str, list[int]]:
    clocks = [ClockParams(omega=4.48799 + eps, noise=noise, noise_common=noise_common),
              ClockParams(omega=4.48799 - eps, initial_phase=T0, noise=noise,
                          noise_common=noise_common, **(clock_2 or {}))]
    run = simulate(clocks, WallParams.uniform(2, 7e-4), periods=periods, seed=seed)
    return {f"clock_{k + 1}": [s for s, i in run.impacts if i == k] for k in range(2)}


def bag_impacts(bag: Path) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {"clock_1": [], "clock_2": []}
    for _, _, _, raw in open_bag(bag).messages(["/wall/impacts"]):
        name, stamp = cdr.parse_header(raw)
        out[name].append(stamp)
    return out


def test_paper_case_locks_and_matches_the_core(rigs: StartRig, tmp_path: Path) -> None:
    cfg = pair_config(tmp_path / "c.yaml", 1.5e-4)
    periods = 1500
    # Paced (200x real time, ~10 s) so the observer has joined long before the end; the
    # pace changes no number (the graph is in lockstep whatever the timing).
    rig = rigs("run", "--config", str(cfg), "--periods", str(periods), "--rate", "200",
               "--record", str(tmp_path / "bag"), "--summary", str(tmp_path / "s.json"))
    obs = Observer(rig.announced_domain())
    delays = obs.listen("/analyzer/delay", Float64)
    try:
        # While it runs: both clocks knock, in simulated time order per clock.
        wait_for(lambda: obs.count("clock_1") > 100 and obs.count("clock_2") > 100, 60,
                 "impacts from both clocks")
        # The analyzer publishes its per-period outputs once someone listens.
        wait_for(lambda: len(delays) > 50, 60, "delays from the analyzer")
        stamps = [s for c, s in obs.impacts if c == "clock_1"]
        assert stamps == sorted(stamps)
        assert rig.wait(120) == 0, rig.text[-2000:]
    finally:
        obs.close()
    summary = json.loads((tmp_path / "s.json").read_text())
    pair = summary["pairs"]["clock_2"]
    assert pair["locked"] is True
    # The graph's impacts are the core's, bit for bit (same floats, same order).
    got, want = bag_impacts(tmp_path / "bag"), core_impacts(1.5e-4, periods)
    assert got == want
    # What the listener heard is a stretch of what was recorded, nothing skipped.
    recorded = [deserialize_message(raw, Float64).data for _, _, _, raw in
                open_bag(tmp_path / "bag").messages(["/analyzer/delay"])]
    start = recorded.index(delays[0])
    assert recorded[start : start + len(delays)] == delays
    # The locked delay agrees with the exact prediction to the photogate's resolution.
    pred = pair["predictions"]["locked_delay_exact"]
    assert abs(pred["measured_minus_predicted"]) < 0.02, pred
    # Its settled tail leaves out the approach (1500 periods are ~7 e-folds of it).
    assert abs(pred["settled_minus_predicted"]) < min(1e-3, abs(
        pred["measured_minus_predicted"]) / 10), pred


def test_common_noise_through_the_graph_equals_the_core(rigs: StartRig, tmp_path: Path) -> None:
    """Each clock process draws the wall's common stream itself: the graph's impacts are
    still the core's, and differ from the same run without it."""
    cfg = write_config(tmp_path / "c.yaml", {**PAIR, "noise": 0.093, "noise_common": 0.2,
                                              "seed": 3},
                       clock_1={"omega": 4.48799 + 1.5e-4},
                       clock_2={"omega": 4.48799 - 1.5e-4, "initial_phase": T0})
    rig = rigs("run", "--config", str(cfg), "--periods", "800", "--record", str(tmp_path / "b"))
    assert rig.wait(180) == 0, rig.text[-2000:]
    got = bag_impacts(tmp_path / "b")
    assert got == core_impacts(1.5e-4, 800, noise=0.093, noise_common=0.2, seed=3)
    assert got != core_impacts(1.5e-4, 800, noise=0.093, seed=3)


def test_unlocked_case_slips(rigs: StartRig, tmp_path: Path) -> None:
    cfg = pair_config(tmp_path / "c.yaml", 3e-3)
    rig = rigs("run", "--config", str(cfg), "--periods", "2500",
               "--summary", str(tmp_path / "s.json"))
    assert rig.wait(120) == 0, rig.text[-2000:]
    pair = json.loads((tmp_path / "s.json").read_text())["pairs"]["clock_2"]
    assert pair["ever_locked"] is False
    # It keeps slipping forward: more than one whole period gained over the run.
    assert pair["last_delay"] - pair["first_delay"] > 1.0


def test_two_runs_at_once_are_deterministic_and_isolated(rigs: StartRig, tmp_path: Path) -> None:
    """Same seed, noise on, two runs side by side: each hears only itself, and both give
    the core's impacts exactly.  Had they shared a domain, each would have doubled."""
    runs = []
    for name in ("a", "b"):
        cfg = pair_config(tmp_path / f"{name}.yaml", 1.5e-4, noise=0.093, seed=7, timing=1e-3)
        runs.append(rigs("run", "--config", str(cfg), "--periods", "800",
                         "--record", str(tmp_path / name)))
    for r in runs:
        assert r.wait(180) == 0, r.text[-2000:]
    assert runs[0].domain != runs[1].domain
    a, b = bag_impacts(tmp_path / "a"), bag_impacts(tmp_path / "b")
    assert a == b == core_impacts(1.5e-4, 800, noise=0.093, seed=7)
    crossings = [[cdr.parse_header(raw)
                  for *_, raw in open_bag(tmp_path / n).messages(["/photogate/crossings"])]
                 for n in ("a", "b")]
    assert crossings[0] == crossings[1] and len(crossings[0]) > 1500
    # Another seed is another run.
    assert core_impacts(1.5e-4, 800, noise=0.093, seed=8) != a


def test_sim_time_reaches_use_sim_time_nodes(rigs: StartRig, tmp_path: Path) -> None:
    cfg = pair_config(tmp_path / "c.yaml", 1.5e-4)
    rig = rigs("run", "--config", str(cfg), "--periods", "0", "--rate", "50")
    obs = Observer(rig.announced_domain(), use_sim_time=True)
    try:
        # At 50x real time a use_sim_time node's clock runs on simulated seconds.
        wait_for(lambda: obs.node.get_clock().now().nanoseconds > 20e9, 30,
                 "the observer's sim clock to pass 20 s")
        now = obs.node.get_clock().now().nanoseconds / 1e9
        assert now < 60 * 60  # simulated time from 0, not the epoch
    finally:
        obs.close()
    rig.proc.send_signal(2)
    assert rig.wait(30) == 130
