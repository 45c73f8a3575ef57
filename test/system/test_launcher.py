"""The launcher's promises: no node outlives it, any node failing ends the run at once,
every signal ends it in order, and a playback of part of a bag completes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import BIN, Rig, StartRig, env, pair_config, wait_for

from huygens_ros.bag.reader import open_bag
from huygens_ros.nodes.common import STOPPED_FLUSH, TEARDOWN_BOUND

REPO = Path(__file__).resolve().parents[2]
BAG = REPO / "bags" / "fig4_eps1.5e-4"
NODES = {"clock_1", "clock_2", "photogate", "analyzer"}


def rig_run(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    """`huygens-rig ARGS` to its end; one that overruns is interrupted (so its nodes stop)."""
    proc = subprocess.Popen([str(BIN / "huygens-rig"), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env(),
                            stdin=subprocess.DEVNULL)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        raise AssertionError(f"huygens-rig {' '.join(args)} ran over {timeout} s:\n"
                             f"{err[-2000:]}") from None
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def alive(pid: int) -> bool:
    try:
        return "zombie" not in Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False


def catches(pid: int, sig: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = next(int(ln.split()[1], 16) for ln in status.splitlines() if ln.startswith("SigCgt"))
    return bool(mask >> (sig - 1) & 1)


def running(rig: Rig, tmp_path: Path) -> dict[str, int]:
    """Wait until the rig's nodes all run and the analyzer reports progress."""
    wait_for(lambda: set(rig.children()) == NODES, 60, "every node to start")
    wait_for(lambda: any(ln.startswith("[INFO]") and "[analyzer]: period" in ln
                         and " t = 0 s" not in ln for ln in rig.lines), 60, "progress")
    return rig.children()


def test_nodes_end_with_a_sigkilled_launcher(rigs: StartRig, tmp_path: Path) -> None:
    cfg = pair_config(tmp_path / "c.yaml", 1.5e-4)
    rig = rigs("run", "--config", str(cfg), "--periods", "0", "--rate", "50",
               "--record", str(tmp_path / "bag"))
    pids = running(rig, tmp_path)
    rig.proc.kill()
    t0 = time.monotonic()
    # A node stopped flushes for STOPPED_FLUSH, finishes its work (the analyzer its bag),
    # then its teardown is bounded (exit_bound leaves half a second past TEARDOWN_BOUND).
    bound = STOPPED_FLUSH + TEARDOWN_BOUND + 0.5 + 2.0
    wait_for(lambda: not any(alive(p) for p in pids.values()), bound + 5,
             "every node to end after its launcher's SIGKILL")
    took = time.monotonic() - t0
    assert took < bound, f"nodes outlived their launcher by {took:.1f} s"
    # They ended through SIGTERM's clean path: the analyzer finalised the bag.
    bag = open_bag(tmp_path / "bag")
    assert bag.topics["/wall/impacts"].count > 20
    summary = json.loads((tmp_path / "bag" / "summary.json").read_text())
    assert summary["complete"] is False


def test_sighup_stops_every_node_in_order(rigs: StartRig, tmp_path: Path) -> None:
    cfg = pair_config(tmp_path / "c.yaml", 1.5e-4)
    rig = rigs("run", "--config", str(cfg), "--periods", "0", "--rate", "50",
               "--record", str(tmp_path / "bag"))
    pids = running(rig, tmp_path)
    args = Path(f"/proc/{pids['analyzer']}/cmdline").read_bytes().split(b"\0")
    params = Path(args[args.index(b"--params-file") + 1].decode())
    assert params.exists()
    rig.proc.send_signal(signal.SIGHUP)
    assert rig.wait(60) == 129, rig.text[-2000:]
    assert not any(alive(p) for p in pids.values())
    said = [ln for ln in rig.lines if ln.startswith("huygens-rig:")][1:]
    assert said == ["huygens-rig: hangup (the terminal closed); every node stopped"], said
    assert open_bag(tmp_path / "bag").topics["/wall/impacts"].count > 20
    assert not params.parent.exists()  # the run's temporary directory is gone
    # Its lease is free again at once.
    from huygens_ros.ros.env import DomainLease

    with DomainLease(rig.domain) as lease:
        assert lease.domain_id == rig.domain


@pytest.mark.parametrize("sig, how", [(signal.SIGKILL, "node failed: photogate (signal 9)"),
                                      (signal.SIGTERM, "node ended while the run goes on: "
                                                       "photogate (exit code 0)")])
def test_any_node_ending_mid_run_ends_it(
    rigs: StartRig, tmp_path: Path, sig: int, how: str
) -> None:
    cfg = pair_config(tmp_path / "c.yaml", 1.5e-4)
    rig = rigs("run", "--config", str(cfg), "--periods", "0", "--rate", "50")
    pids = running(rig, tmp_path)
    os.kill(pids["photogate"], sig)
    t0 = time.monotonic()
    code = rig.wait(30)
    assert code == 1, rig.text[-2000:]
    # The launcher noticed at once; the rest is the other nodes' orderly stop.
    assert time.monotonic() - t0 < 15
    assert any(how in ln for ln in rig.lines), rig.text[-2000:]
    assert not any(alive(p) for p in pids.values())


def test_ctrl_c_while_the_launcher_imports_is_quiet(rigs: StartRig) -> None:
    rig = rigs("run", "--periods", "0")
    # The entry point's handler is in place (it takes SIGHUP with SIGINT and SIGTERM:
    # Python itself handles only SIGINT) before the launcher's own imports begin.
    wait_for(lambda: catches(rig.proc.pid, signal.SIGHUP), 30, "the entry point's handler")
    rig.proc.send_signal(signal.SIGINT)
    assert rig.wait(60) == 130, rig.text[-2000:]
    assert "Traceback" not in rig.text and "failed" not in rig.text, rig.text[-3000:]


def interpreters_started(rig: Rig) -> Callable[[], bool]:
    """Each of the four nodes' interpreters handles SIGINT (its imports are under way)."""
    return lambda: len(rig.children()) == 4 and all(
        catches(pid, signal.SIGINT) for pid in rig.children().values())


def test_ctrl_c_while_nodes_start_is_quiet(rigs: StartRig, tmp_path: Path) -> None:
    cfg = pair_config(tmp_path / "c.yaml", 1.5e-4)
    # The window (the nodes' imports) is 0.7-1.6 s here; a test descheduled past it caught
    # no node starting, so it tries again: every Ctrl-C must be quiet, one must be early.
    for _ in range(3):
        rig = rigs("run", "--config", str(cfg), "--periods", "0")
        wait_for(interpreters_started(rig), 30, "the nodes' interpreters to start")
        early = not any("running" in ln for ln in rig.lines)  # no node past its imports
        rig.proc.send_signal(signal.SIGINT)
        assert rig.wait(60) == 130, rig.text[-2000:]
        assert "Traceback" not in rig.text and "failed" not in rig.text, rig.text[-3000:]
        if early:
            return
    pytest.fail("no Ctrl-C of three came before the nodes were past their imports")


@pytest.mark.parametrize("option, value, name", [
    ("photogate", {"timing_uncertainty": -1.0}, "timing_uncertainty'"),
    ("/**", {"alpha": float("nan")}, "alpha'"),
    ("/**", {"sound_speed": 0.0}, "sound_speed'"),
    ("/**", {"coupling": [0.0, 1e-3]}, "coupling'"),
    ("/**", {"mu": 0.0}, "mu'"),
    ("analyzer", {"window": 0}, "window'"),
    ("clock_2", {"mu": 1e10}, "mu'"),  # no kick ever: the lockstep would wait for ever
    ("clock_2", {"mu": 0.05}, "mu'"),
])
def test_bad_values_are_refused_before_anything_starts(tmp_path: Path, option: str,
                                                       value: dict[str, Any], name: str) -> None:
    from conftest import write_config

    cfg = write_config(tmp_path / "c.yaml", {}, **{option: value}) if option != "/**" \
        else write_config(tmp_path / "c.yaml", value)
    r = rig_run("run", "--config", str(cfg), "--periods", "200")
    assert r.returncode == 2, r.stderr[-2000:]
    lines = r.stderr.strip().splitlines()
    # The line names the node's parameter, e.g. 'photogate.timing_uncertainty'.
    assert len(lines) == 1 and name in lines[0] and "must be" in lines[0], r.stderr[-2000:]
    assert "ROS_DOMAIN_ID" not in r.stderr  # nothing was started


@pytest.mark.parametrize("args, says", [
    (["--clocks", "50"], "--clocks"),
    (["--periods", "10" * 13], "--periods"),
])
def test_bad_options_are_refused_before_anything_starts(args: list[str], says: str) -> None:
    r = rig_run("run", *args)
    assert r.returncode == 2, r.stderr[-2000:]
    assert says in r.stderr and "ROS_DOMAIN_ID" not in r.stderr, r.stderr[-2000:]
    assert "Traceback" not in r.stderr


def _play(tmp_path: Path, *args: str) -> tuple[subprocess.CompletedProcess[str], dict[str, Any]]:
    summary = tmp_path / "s.json"
    r = rig_run("play", str(BAG), "--analyze", "--summary", str(summary), *args, timeout=90)
    return r, json.loads(summary.read_text()) if summary.exists() else {}


def test_playback_from_an_offset_completes(tmp_path: Path) -> None:
    r, summary = _play(tmp_path, "--start-offset", "1400")
    assert r.returncode == 0, r.stderr[-2000:]
    assert summary["complete"] is True
    full = open_bag(BAG).topics["/wall/impacts"].count
    got = summary["messages"]["/wall/impacts"]
    assert 0.3 * full < got < 0.7 * full  # about the second half of 2800 s
    for clock in ("clock_1", "clock_2"):
        c = summary["clocks"][clock]
        assert c["first_crossing_t"] >= 1400 and 400 < c["crossings"] < 1100, c
        assert c["period"] == pytest.approx(1.4, rel=1e-3)


def test_playback_of_some_topics_completes(tmp_path: Path) -> None:
    r, summary = _play(tmp_path, "--topics", "/wall/impacts", "/photogate/crossings")
    assert r.returncode == 0, r.stderr[-2000:]
    assert summary["complete"] is True
    counts = open_bag(BAG).topics
    assert summary["messages"]["/wall/impacts"] == counts["/wall/impacts"].count
    assert summary["messages"]["/photogate/crossings"] == counts["/photogate/crossings"].count
    assert "missing" not in r.stderr
