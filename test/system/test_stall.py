"""Trust: a stalled process is waited for, a dead one is lost, a loss that was not a death
is never passed off as an exact run; strangers on the domain are refused."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import (
    BIN,
    Observer,
    Rig,
    StartRig,
    env,
    pair_config,
    wait_for,
    write_config,
    xfail_if_shared_memory_stall,
)
from test_rig import bag_impacts, core_impacts

from huygens_ros.cli.processes import Node, Processes
from huygens_ros.cli.rig import parser, plan
from huygens_ros.ros import config, convert, qos, topics
from huygens_ros.ros.env import DomainLease, ros_defaults

EPS = 1.5e-4
PERIODS = 1500


def paced_run(rigs: StartRig, tmp_path: Path, *extra: str) -> tuple[Rig, Observer]:
    """A recorded run paced at 200x real time (~10 s), and an observer of its impacts.

    Its stall_timeout (20 s) outlasts every stall these tests make and ends a run left
    standing by the known shared-memory limit well before the tests' own waits."""
    cfg = pair_config(tmp_path / "c.yaml", EPS, analyzer={"stall_timeout": 20.0})
    rig, obs, heard = _observed(rigs, tmp_path, cfg, extra)
    if not heard and "clock_2 running" in rig.text:
        # Rarely (3 times in ~40 fresh-clone runs) the test process's observer heard
        # nothing of a run whose clocks said they ran: the test's own DDS, not the rig's.
        # Such a run is started once more; a run that never ran fails at once.
        shutil.rmtree(tmp_path / "bag", ignore_errors=True)
        (tmp_path / "s.json").unlink(missing_ok=True)
        rig, obs, heard = _observed(rigs, tmp_path, cfg, extra)
    if not heard:
        raise AssertionError(f"the observer heard {obs.count('clock_2')} impacts of "
                             f"clock_2 in 40 s:\n{rig.text[-3000:]}")
    return rig, obs


def _observed(rigs: StartRig, tmp_path: Path, cfg: Path, extra: tuple[str, ...]
              ) -> tuple[Rig, Observer, bool]:
    """The run and its observer, and whether it heard clock_2 knock (else both stopped)."""
    rig = rigs("run", "--config", str(cfg), "--periods", str(PERIODS), "--rate", "200",
               "--record", str(tmp_path / "bag"), "--summary", str(tmp_path / "s.json"),
               *extra)
    obs = Observer(rig.announced_domain())
    try:
        wait_for(lambda: obs.count("clock_2") >= 200, 40, "clock_2 knocking")
    except AssertionError:
        obs.close()
        rig.proc.send_signal(signal.SIGINT)
        rig.wait(60)
        return rig, obs, False
    return rig, obs, True


def passed(deadline: float) -> Callable[[], bool]:
    return lambda: time.monotonic() >= deadline


def stall(pid: int, seconds: float, *, noticed: Callable[[], object] | None = None) -> None:
    """SIGSTOP for `seconds` (the stall under test), SIGCONT even if the check fails."""
    os.kill(pid, signal.SIGSTOP)
    t0 = time.monotonic()
    try:
        if noticed is not None:
            noticed()
        wait_for(lambda: time.monotonic() - t0 >= seconds, seconds + 1, "the stall's end")
    finally:
        os.kill(pid, signal.SIGCONT)


def test_a_stalled_clock_is_waited_for_and_the_run_stays_exact(
    rigs: StartRig, tmp_path: Path
) -> None:
    rig, obs = paced_run(rigs, tmp_path)
    try:
        pid = rig.children()["clock_2"]
        seen: list[int] = []

        def during() -> None:
            # A second into the stall what was in flight has arrived; from then on, until
            # clock_2 resumes, clock_1 cannot run on (it waits in lockstep).
            t0 = time.monotonic()
            for at in (1.0, 2.3):
                wait_for(passed(t0 + at), at + 1, "the stall to go on")
                seen.append(obs.count("clock_1"))

        stall(pid, 2.5, noticed=during)  # past its 1 s liveliness lease
        assert seen[1] == seen[0], seen
        code = rig.wait(120)
    finally:
        obs.close()
    xfail_if_shared_memory_stall(code, rig.text, "data to the stopped clock never resumed")
    assert code == 0, rig.text[-2000:]
    assert "lost clock_2" not in rig.text
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["stops"] == []
    assert bag_impacts(tmp_path / "bag") == core_impacts(EPS, PERIODS)
    assert summary["complete"] is True and summary["exact"] is True, summary["reason"]
    assert "clock_2 silent for" in rig.text  # the others noticed, and said they wait


def test_a_stalled_analyzer_declares_no_live_clock_lost(rigs: StartRig, tmp_path: Path) -> None:
    rig, obs = paced_run(rigs, tmp_path)
    try:
        stall(rig.children()["analyzer"], 5.0)
        code = rig.wait(120)
    finally:
        obs.close()
    xfail_if_shared_memory_stall(code, rig.text, "data to the stopped analyzer never resumed")
    assert code == 0, rig.text[-2000:]
    assert "lost clock" not in rig.text
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["complete"] is True and summary["exact"] is True, summary["reason"]
    assert summary["stops"] == []
    assert bag_impacts(tmp_path / "bag") == core_impacts(EPS, PERIODS)


def test_a_run_that_stops_moving_ends_saying_what_it_waits_for(
    rigs: StartRig, tmp_path: Path
) -> None:
    """A stall past stall_timeout ends the run (never a hang); while it lasts, the others
    send their latest state again, so that one message lost could not have held it."""
    cfg = pair_config(tmp_path / "c.yaml", EPS, analyzer={"stall_timeout": 4.0})
    rig = rigs("run", "--config", str(cfg), "--periods", str(PERIODS), "--rate", "200",
               "--record", str(tmp_path / "bag"), "--summary", str(tmp_path / "s.json"))
    obs = Observer(rig.announced_domain())
    pid = None
    try:
        wait_for(lambda: obs.count("clock_2") >= 200, 60, "clock_2 knocking")
        pid = rig.children()["clock_2"]
        os.kill(pid, signal.SIGSTOP)  # for good: alive, never dead, never moving
        assert rig.wait(60) == 1, rig.text[-2000:]
    finally:
        if pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGCONT)
        obs.close()
    stalled = [ln for ln in rig.lines if "run stalled" in ln]
    assert len(stalled) == 1 and "clock_2 (running; impacts to t = " in stalled[0], rig.lines
    assert "no new data for" in rig.text  # the warning before the end
    assert "lost clock_2" not in rig.text
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["complete"] is False
    # What came before the stall is the core's, and the bag is whole (it was closed).
    got = bag_impacts(tmp_path / "bag")
    want = core_impacts(EPS, PERIODS)
    assert all(got[c] == want[c][: len(got[c])] for c in got) and len(got["clock_2"]) >= 200
    # The states sent again while nothing moved: the last ack, clock_1's last status.
    from huygens_ros.bag.reader import open_bag

    tail: dict[str, list[bytes]] = {topics.ACK: [], topics.lockstep("clock_1"): []}
    for topic, _, _, raw in open_bag(tmp_path / "bag").messages(list(tail)):
        tail[topic].append(raw)
    for topic, raws in tail.items():
        assert raws[-1] == raws[-2] == raws[-3], topic


def test_a_wall_in_one_process_repeats_only_the_statuses_it_sent(
    rigs: StartRig, tmp_path: Path
) -> None:
    """Three clocks in one host (the sub-wall) wait while the analyzer is stopped: what
    they send again is the last status each sent, never an older state (a compiled
    sub-wall leaves the Python clocks behind while it steps); the run stays the core's."""
    from std_msgs.msg import Int64MultiArray

    from huygens_ros.sim.lockstep import Status
    from huygens_ros.studies.exactness import same_as_core

    bag = tmp_path / "bag"
    cfg = write_config(tmp_path / "c.yaml", {}, analyzer={"stall_timeout": 20.0})
    rig = rigs("run", "--config", str(cfg), "--clocks", "3", "--periods", str(PERIODS),
               "--rate", "200", "--record", str(bag), "--summary", str(tmp_path / "s.json"))
    obs = Observer(rig.announced_domain())
    heard = {c: obs.listen(topics.lockstep(c), Int64MultiArray)
             for c in ("clock_1", "clock_2", "clock_3")}
    try:
        wait_for(lambda: obs.count("clock_2") >= 200, 60, "clock_2 knocking")
        stall(rig.children()["analyzer"], 3.0)  # the host waits for acks meanwhile
        code = rig.wait(120)
    finally:
        obs.close()
    for c, got in heard.items():
        statuses = [Status.decode(list(d), 3) for d in got]
        seen = [(s.time, s.kicks) for s in statuses]  # as they came, one writer each
        assert seen == sorted(seen) and len(seen) > 10, c
        # Sent again: the same numbers twice in a row.
        assert any(list(a) == list(b) for a, b in zip(got, got[1:], strict=False)), c
    xfail_if_shared_memory_stall(code, rig.text, "data to the stopped analyzer never resumed")
    assert code == 0, rig.text[-2000:]
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["complete"] is True and summary["exact"] is True, summary["reason"]
    assert same_as_core(bag)


@contextlib.contextmanager
def by_hand(
    tmp_path: Path, cfg: Path, *run_args: str, env_of: dict[str, dict[str, str]] | None = None
) -> Iterator[tuple[dict[str, Node], Observer]]:
    """The run's nodes started as `ros2 run` would start them on their hosts, without the
    launcher (which ends a run as soon as a node dies): {name: node}, and an observer."""
    nodes, _ = plan(parser().parse_args(["run", "--config", str(cfg), *run_args]))
    params = tmp_path / "params.yaml"
    config.write(params, nodes)
    with DomainLease() as lease:
        procs = Processes({**ros_defaults(env()), "ROS_DOMAIN_ID": str(lease.domain_id)})
        obs = None
        try:
            started = {name: procs.start(exe, name, params, env=(env_of or {}).get(name))
                       for exe, name in (("analyzer", "analyzer"), ("photogate", "photogate"),
                                         ("clock", "clock_1"), ("clock", "clock_2"))}
            obs = Observer(lease.domain_id)
            wait_for(lambda: obs.count("clock_2") >= 200, 60, "clock_2 knocking")
            yield started, obs
        finally:
            if obs is not None:
                obs.close()
            procs.stop()


def test_a_killed_clock_is_lost_and_the_replay_reports_the_same_loss(tmp_path: Path) -> None:
    cfg = pair_config(tmp_path / "c.yaml", EPS)
    summary, bag = tmp_path / "s.json", tmp_path / "bag"
    with by_hand(tmp_path, cfg, "--periods", str(PERIODS), "--rate", "200",
                 "--record", str(bag), "--summary", str(summary)) as (nodes, _obs):
        os.kill(nodes["clock_2"].proc.pid, signal.SIGKILL)
        wait_for(lambda: nodes["analyzer"].code is not None, 120, "the analyzer to end")
    # Not the exact model's run any more: the analyzer says so and fails.
    assert nodes["analyzer"].code == 4 and nodes["clock_1"].code == 0
    live = json.loads(summary.read_text())
    (stop,) = live["stops"]
    assert stop["clock"] == "clock_2" and stop["how"] == "lost"
    assert live["exact"] is False and "clock_2" in live["reason"] and "gone" in live["reason"]
    assert live["complete"] is True  # the run reached its end, without clock_2
    r = subprocess.run([str(BIN / "huygens-rig"), "play", str(bag), "--analyze",
                        "--summary", str(tmp_path / "played.json")],
                       capture_output=True, text=True, env=env(), timeout=120)
    assert r.returncode != 0 and "not the exact model's" in r.stderr, r.stderr[-2000:]
    played = json.loads((tmp_path / "played.json").read_text())
    assert played == live


def test_a_loss_elsewhere_that_comes_back_fails_the_run(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """clock_2 on "another host" (a host key of its own): a lapse there cannot be checked
    against its pid, so after loss_timeout it is lost; when it comes back the run is not
    exact, says why, and the analyzer exits non-zero."""
    cfg = write_config(tmp_path / "c.yaml", {"mu": 2.54e-3, "h": 0.032, "alpha": 7e-4,
                                             "loss_timeout": 1.0},
                       clock_1={"omega": 4.48799 + EPS},
                       clock_2={"omega": 4.48799 - EPS, "initial_phase": 0.8 * 3.14159265},
                       analyzer={"stall_timeout": 20.0})
    summary = tmp_path / "s.json"
    with by_hand(tmp_path, cfg, "--periods", "2000", "--rate", "200", "--summary", str(summary),
                 env_of={"clock_2": {"HUYGENS_HOST_KEY": "another-host"}}) as (nodes, obs):
        n1 = obs.count("clock_1")
        # Stopped past lease + loss_timeout: clock_1 declares it lost and runs on.
        stall(nodes["clock_2"].proc.pid, 0.0, noticed=lambda: wait_for(
            lambda: obs.count("clock_1") >= n1 + 50, 30, "clock_1 to run on without it"))
        wait_for(lambda: nodes["analyzer"].code is not None, 60, "the analyzer to end")
    err = capfd.readouterr().err
    assert "this run is not exact" in err
    out = json.loads(summary.read_text())
    assert out["exact"] is False and out["complete"] is False
    # Seen once in ~20 runs: clock_1 stood still soon after clock_2 came back.
    xfail_if_shared_memory_stall(nodes["analyzer"].code, err,
                                 "clock_1 stood still after its peer's return")
    assert nodes["analyzer"].code == 4
    assert "another host" in out["reason"] and "declared lost but is alive" in out["reason"]


def test_a_bad_analyzer_parameter_ends_the_node_at_once() -> None:
    """The node itself, started as `ros2 run` would (the launcher refuses the value first)."""
    from huygens_ros.cli.processes import executable

    lease = DomainLease(None)
    try:
        t0 = time.monotonic()
        r = subprocess.run([*executable("analyzer"), "--ros-args", "-r", "__node:=analyzer",
                            "-p", "window:=0"], capture_output=True, text=True, timeout=60,
                           env={**env(), "ROS_DOMAIN_ID": str(lease.domain_id)},
                           stdin=subprocess.DEVNULL)
        took = time.monotonic() - t0
    finally:
        lease.release()
    assert r.returncode == 2 and "'window'" in r.stderr and "Traceback" not in r.stderr
    # A process start with rclpy costs ~0.5 s; nothing waits on peers before the check.
    assert took < 3.0, f"{took:.1f} s"


def test_a_bad_analyzer_parameter_ends_the_run_at_once(tmp_path: Path) -> None:
    cfg = write_config(tmp_path / "c.yaml", {}, analyzer={"window": 0})
    t0 = time.monotonic()
    r = subprocess.run([str(BIN / "huygens-rig"), "run", "--config", str(cfg)],
                       capture_output=True, text=True, env=env(), timeout=60)
    took = time.monotonic() - t0
    assert r.returncode != 0 and "analyzer.window" in r.stderr and "Traceback" not in r.stderr
    assert took < 6.0, f"{took:.1f} s"


def refused(rig: Rig, pub: Any, msg: object) -> int:
    """Publish `msg` until the rig ends, and its exit code. Sent once, a message can reach
    a reader before the reader knows its writer, and a volatile reader drops it."""
    def sent_and_ended() -> bool:
        pub.publish(msg)
        return rig.proc.poll() is not None

    wait_for(sent_and_ended, 60, "the rig to refuse the stranger", poll=0.25)
    return rig.wait(30)


def test_a_stranger_on_the_impacts_topic_is_refused(rigs: StartRig, tmp_path: Path) -> None:
    from std_msgs.msg import Header

    rig, obs = paced_run(rigs, tmp_path)
    try:
        pub = obs.node.create_publisher(Header, topics.IMPACTS, qos.data_qos())
        wait_for(lambda: pub.get_subscription_count() >= 3, 20, "the rig to hear the stranger")
        code = refused(rig, pub, convert.impact_msg(0, "clock_1"))  # another rig's, t = 0
    finally:
        obs.close()
    assert code != 0
    lines = [ln for ln in rig.lines if "foreign message" in ln]
    assert lines and all("/wall/impacts" in ln for ln in lines), rig.text
    # The stranger is named once the graph has its node's name, which DDS discovery may
    # bring after the writer itself.
    assert all("/observer" in ln or "a node not yet named" in ln for ln in lines), rig.text
    assert all(len(ln) < 300 and "_UNKNOWN_" not in ln for ln in lines), rig.text
    assert "Traceback" not in rig.text


def test_a_stranger_on_the_crossings_topic_is_refused(rigs: StartRig, tmp_path: Path) -> None:
    from std_msgs.msg import Header

    rig, obs = paced_run(rigs, tmp_path)
    try:
        pub = obs.node.create_publisher(Header, topics.CROSSINGS, qos.data_qos())
        wait_for(lambda: pub.get_subscription_count() >= 1, 20, "the analyzer to hear it")
        code = refused(rig, pub, convert.crossing_msg(10**9, "gate_7"))  # another lab's
    finally:
        obs.close()
    assert code != 0
    (line,) = [ln for ln in rig.lines if "foreign message" in ln]
    assert "[analyzer]" in line and "/photogate/crossings" in line and "'gate_7'" in line
    assert ("/observer" in line or "a node not yet named" in line) and "Traceback" not in rig.text


def test_a_malformed_status_is_refused_in_one_line(rigs: StartRig, tmp_path: Path) -> None:
    from std_msgs.msg import Int64MultiArray

    rig, obs = paced_run(rigs, tmp_path)
    try:
        pub = obs.node.create_publisher(Int64MultiArray, topics.PHOTOGATE_STATUS,
                                        qos.status_qos(1.0))
        wait_for(lambda: pub.get_subscription_count() >= 1, 20, "the analyzer to hear it")
        # No run's photogate sends two numbers.
        code = refused(rig, pub, Int64MultiArray(data=[0, 1]))
    finally:
        obs.close()
    assert code != 0
    (line,) = [ln for ln in rig.lines if "foreign message" in ln]
    assert "[analyzer]" in line and "/photogate/status" in line and "not a message" in line
    assert "Traceback" not in rig.text
