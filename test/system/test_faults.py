"""What goes wrong: a clock stopped, a clock killed, bad input, Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

from conftest import BIN, Observer, StartRig, env, pair_config, wait_for, write_config

from huygens_ros.bag.reader import open_bag
from huygens_ros.ros.env import DomainLease


def test_stopped_clock_lets_the_other_run_on(rigs: StartRig, tmp_path: Path) -> None:
    cfg = pair_config(tmp_path / "c.yaml", 1.5e-4,
                      clock_2={"stop_at_period": 300, "stop_mode": "hold"})
    rig = rigs("run", "--config", str(cfg), "--periods", "900",
               "--summary", str(tmp_path / "s.json"), "--record", str(tmp_path / "bag"))
    assert rig.wait(120) == 0, rig.text[-2000:]
    summary = json.loads((tmp_path / "s.json").read_text())
    (stop,) = summary["stops"]
    assert stop["clock"] == "clock_2" and stop["how"] == "stopped"
    counts = {"clock_1": 0, "clock_2": 0}
    from huygens_ros.ros import cdr

    for *_, raw in open_bag(tmp_path / "bag").messages(["/wall/impacts"]):
        counts[cdr.parse_header(raw)[0]] += 1
    assert counts == {"clock_1": 900, "clock_2": 300}


def test_killed_clock_ends_the_run_naming_it(rigs: StartRig, tmp_path: Path) -> None:
    """The launcher ends a run whose node died (the survivors would otherwise run on free
    and the summary would mix two experiments); what was measured is still reported."""
    cfg = pair_config(tmp_path / "c.yaml", 1.5e-4)
    rig = rigs("run", "--config", str(cfg), "--periods", "0", "--rate", "40",
               "--summary", str(tmp_path / "s.json"))
    obs = Observer(rig.announced_domain())
    try:
        wait_for(lambda: obs.count("clock_2") >= 20, 60, "clock_2 knocking")
        pids = rig.children()
        os.kill(pids["clock_2"], signal.SIGKILL)
        code = rig.wait(30)
    finally:
        obs.close()
    assert code == 1
    assert "huygens-rig: node failed: clock_2 (signal 9); every node stopped" in rig.lines
    assert json.loads((tmp_path / "s.json").read_text())["complete"] is False
    for pid in pids.values():
        status = Path(f"/proc/{pid}/status")
        assert not status.exists() or "zombie" in status.read_text()


def test_bad_parameter_in_config_names_it(tmp_path: Path) -> None:
    cfg = write_config(tmp_path / "c.yaml", {"mu": -1.0})
    t0 = time.monotonic()
    r = subprocess.run([str(BIN / "huygens-rig"), "run", "--config", str(cfg)],
                       capture_output=True, text=True, env=env(), timeout=60)
    assert r.returncode != 0
    lines = [ln for ln in r.stderr.splitlines() if "error" in ln]
    assert len(lines) == 1 and "'clock_1.mu'" in lines[0] and ">= 0" in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert time.monotonic() - t0 < 20


def test_bad_config_files(tmp_path: Path) -> None:
    cases = {
        "not: [valid": "not valid YAML",
        "clock_9:\n  ros__parameters: {omega: 1.0}\n": "unknown section 'clock_9'",
        "clock_1:\n  ros__parameters: {omegaa: 1.0}\n": "unknown parameter 'omegaa'",
        "clock_1:\n  ros__parameters: {omega: fast}\n": "'clock_1.omega' = 'fast' must be a float",
    }
    for text, expected in cases.items():
        path = tmp_path / "bad.yaml"
        path.write_text(text)
        r = subprocess.run([str(BIN / "huygens-rig"), "run", "--config", str(path)],
                           capture_output=True, text=True, env=env(), timeout=60)
        assert r.returncode != 0 and expected in r.stderr, (text, r.stderr)
        assert "Traceback" not in r.stderr
    r = subprocess.run([str(BIN / "huygens-rig"), "run", "--config", str(tmp_path / "nope")],
                       capture_output=True, text=True, env=env(), timeout=60)
    assert r.returncode != 0 and "does not exist" in r.stderr


def test_node_rejects_bad_parameter_on_its_own(tmp_path: Path) -> None:
    """`ros2 run huygens_ros clock` with a bad value: one line, non-zero, within seconds."""
    from huygens_ros.cli.processes import executable

    with DomainLease() as lease:
        e = {**env(), "ROS_DOMAIN_ID": str(lease.domain_id)}
        for args, name in ((["-p", "h:=-0.5"], "'h'"), (["-p", "stop_mode:=melt"],
                                                        "'stop_mode'"),
                           (["-p", "omega:=fast"], "omega")):
            r = subprocess.run([*executable("clock"), "--ros-args", "-r", "__node:=clock_1",
                                *args], capture_output=True, text=True, env=e, timeout=30)
            assert r.returncode != 0, r.stderr
            assert name in r.stderr and "Traceback" not in r.stderr, r.stderr


def _gone(pid: int) -> Callable[[], bool]:
    """The condition that process `pid` has gone."""
    return lambda: not Path(f"/proc/{pid}").exists()


def test_ctrl_c_finalises_the_bag_and_leaves_nothing_behind(
    rigs: StartRig, tmp_path: Path
) -> None:
    cfg = pair_config(tmp_path / "c.yaml", 1.5e-4)
    rig = rigs("run", "--config", str(cfg), "--periods", "0", "--record", str(tmp_path / "bag"))
    wait_for(lambda: rig.domain is not None, 20, "the rig to announce its domain")
    wait_for(lambda: "period" in rig.text and "t = 0 s" not in rig.lines[-1], 60, "progress")
    pids = rig.children()
    assert set(pids) == {"clock_1", "clock_2", "photogate", "analyzer"}
    rig.proc.send_signal(signal.SIGINT)
    assert rig.wait(60) == 130
    for pid in pids.values():
        wait_for(_gone(pid), 10, f"process {pid} to go")
    bag = open_bag(tmp_path / "bag")  # finalised: opens without repair
    assert bag.topics["/wall/impacts"].count > 100
