"""Bags of real runs: complete, readable by both libraries, replayable to the same answers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path
from typing import Any

import pytest
from conftest import BIN, env, pair_config, wait_for

from huygens_ros.bag.reader import open_bag
from huygens_ros.ros import cdr, topics
from huygens_ros.sim.lockstep import ClockState

ROOT = Path(__file__).resolve().parents[2]


def rig(*args: str, timeout: float = 180) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(BIN / "huygens-rig"), *args], capture_output=True, text=True,
                          env=env(), timeout=timeout, cwd=ROOT)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One recorded run with noise, jitter and a clock stopped, shared by the tests here."""
    d = tmp_path_factory.mktemp("rec")
    cfg = pair_config(d / "c.yaml", 1.5e-4, noise=0.093, seed=3, timing=1e-3,
                      clock_2={"stop_at_period": 700, "stop_mode": "run_down"})
    r = rig("run", "--config", str(cfg), "--periods", "1200", "--record", str(d / "bag"),
            "--summary", str(d / "live.json"))
    assert r.returncode == 0, r.stderr[-2000:]
    return d


def test_every_message_published_is_in_the_bag(recorded: Path) -> None:
    bag = open_bag(recorded / "bag")
    counts = {t: info.count for t, info in bag.topics.items()}
    last: dict[str, bytes] = {}
    for topic, _, _, raw in bag.messages([topics.lockstep("clock_1"), topics.lockstep("clock_2"),
                                          topics.PHOTOGATE_STATUS]):
        last[topic] = raw
    # The publishers' own counts, from their final statuses.
    kicks = {}
    for c in ("clock_1", "clock_2"):
        final = cdr.parse_status(last[topics.lockstep(c)], 2)
        assert final.state == ClockState.DONE
        kicks[c] = final.kicks
        assert counts[topics.motion(c)] == final.motion
    impacts = {"clock_1": 0, "clock_2": 0}
    for *_, raw in bag.messages([topics.IMPACTS]):
        impacts[cdr.parse_header(raw)[0]] += 1
    assert impacts == kicks == {"clock_1": 1200, "clock_2": 700}
    gate = cdr.parse_gate_status(last[topics.PHOTOGATE_STATUS], 2)
    assert gate.done and counts[topics.CROSSINGS] == gate.crossings > 1500
    assert counts[topics.CLOCK] == 1200  # clock_1 leads /clock at each of its kicks
    # The analyzer's own outputs: as many in the bag as it says it published.
    live = json.loads((recorded / "live.json").read_text())
    for t, n in live["messages"].items():
        assert counts[t] == n, t


def test_both_readers_agree_on_every_message(recorded: Path) -> None:
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    bag_dir = recorded / "bag"
    ours = [(t, ts, raw) for t, _, ts, raw in open_bag(bag_dir).messages()]
    with AnyReader([bag_dir]) as reader:
        theirs = [(c.topic, ts, raw) for c, ts, raw in reader.messages()]
    (mcap_file,) = bag_dir.glob("*.mcap")
    with mcap_file.open("rb") as fh:
        r = make_reader(fh)
        profile = r.get_header().profile
        raw_mcap = [(ch.topic, m.log_time, m.data) for _, ch, m in r.iter_messages(
            log_time_order=True)]
        summary = r.get_summary()
    assert summary is not None
    schemas = {s.encoding for s in summary.schemas.values()}
    encodings = {c.message_encoding for c in summary.channels.values()}
    assert profile == "ros2" and schemas == {"ros2msg"} and encodings == {"cdr"}

    def key(x: tuple[str, int, bytes]) -> tuple[int, str, bytes]:
        return x[1], x[0], x[2]  # ties in log time: any stable order

    assert sorted(ours, key=key) == sorted(theirs, key=key) == sorted(raw_mcap, key=key)
    assert len(ours) > 5000
    # rosbags decodes our CDR to the same values rclpy does.
    with AnyReader([bag_dir]) as reader:
        conns = [c for c in reader.connections if c.topic == topics.IMPACTS]
        for c, _ts, raw in reader.messages(connections=conns):
            msg: Any = reader.deserialize(raw, c.msgtype)  # a std_msgs/Header
            assert (msg.frame_id, msg.stamp.sec * 10**9 + msg.stamp.nanosec) == \
                cdr.parse_header(raw)
            break


def test_playback_gives_the_live_summary(recorded: Path) -> None:
    r = rig("play", str(recorded / "bag"), "--analyze", "--summary",
            str(recorded / "played.json"))
    assert r.returncode == 0, r.stderr[-2000:]
    live = json.loads((recorded / "live.json").read_text())
    played = json.loads((recorded / "played.json").read_text())
    assert played == live
    assert live["stops"][0]["clock"] == "clock_2"


def test_a_playback_short_of_its_count_ends_instead_of_waiting(tmp_path: Path,
                                                               recorded: Path) -> None:
    """If the player ever left messages undelivered, the analyzer says so and exits."""
    from huygens_ros.cli.processes import Processes
    from huygens_ros.ros import config
    from huygens_ros.ros.env import DomainLease, ros_defaults

    summary = tmp_path / "s.json"
    nodes = {
        "player": {"bag": str(recorded / "bag"), "with_analyzer": True},
        "analyzer": {"clocks": 2, "photogate_paces": False, "summary_file": str(summary),
                     "expect_counts": json.dumps({topics.IMPACTS: 10**9})},  # never met
    }
    params = tmp_path / "params.yaml"
    config.write(params, nodes)
    with DomainLease() as lease:
        procs = Processes({**ros_defaults(env()), "ROS_DOMAIN_ID": str(lease.domain_id)})
        try:
            analyzer = procs.start("analyzer", "analyzer", params)
            player = procs.start("player", "player", params)
            wait_for(lambda: player.proc.poll() is not None, 60, "the player to finish")
            assert player.proc.returncode == 0
            wait_for(lambda: analyzer.proc.poll() is not None, 30, "the analyzer to give up")
            assert analyzer.proc.returncode == 1
        finally:
            procs.stop()
    assert json.loads(summary.read_text())["complete"] is False


def test_bad_bags_get_one_clear_line(tmp_path: Path, recorded: Path) -> None:
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    text = tmp_path / "notes.txt"
    text.write_text("not a bag\n")
    cut = tmp_path / "cut"
    cut.mkdir()
    (mcap,) = (recorded / "bag").glob("*.mcap")
    (cut / mcap.name).write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    for path, words in ((tmp_path / "nope", "does not exist"), (junk, "metadata.yaml"),
                        (text, "not"), (cut / mcap.name, "truncated")):
        r = rig("play", str(path), timeout=60)
        assert r.returncode != 0, path
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and words in lines[0], (path, r.stderr)


def test_killed_recorder_leaves_a_repairable_bag(tmp_path: Path) -> None:
    from conftest import start_rig

    cfg = pair_config(tmp_path / "c.yaml", 1.5e-4)
    run = start_rig("run", "--config", str(cfg), "--periods", "0", "--rate", "200",
                    "--record", str(tmp_path / "bag"))
    try:
        wait_for(lambda: any("t = " in ln and "t = 0 s" not in ln for ln in run.lines), 60,
                 "the run to record a while")
        wait_for(lambda: len(list((tmp_path / "bag").glob("*.mcap"))) == 1, 10, "the bag file")
        (mcap,) = (tmp_path / "bag").glob("*.mcap")
        wait_for(lambda: mcap.stat().st_size > 20000, 60, "a few chunks on disk")
        os.kill(run.children()["analyzer"], signal.SIGKILL)
    finally:
        run.proc.send_signal(signal.SIGINT)
        run.wait(60)
    r = rig("repair", str(tmp_path / "bag"), timeout=60)
    assert r.returncode == 0, r.stderr
    bag = open_bag(tmp_path / "bag")
    stamps = [cdr.parse_header(raw)[1] for *_, raw in bag.messages([topics.IMPACTS])]
    assert len(stamps) > 50
    # What survived is the start of the run, exactly: the core's first kicks.
    from test_rig import core_impacts

    want = core_impacts(1.5e-4, len(stamps))
    got: dict[str, list[int]] = {"clock_1": [], "clock_2": []}
    for *_, raw in bag.messages([topics.IMPACTS]):
        name, s = cdr.parse_header(raw)
        got[name].append(s)
    for c in got:
        assert got[c] == want[c][: len(got[c])]


def test_shipped_example_bag_is_remade_exactly(tmp_path: Path) -> None:
    """bags/fig4_eps1.5e-4 is `make bags`' first bag; making it again gives the same data."""
    shipped = ROOT / "bags" / "fig4_eps1.5e-4"
    if not shipped.exists():
        pytest.fail("bags/fig4_eps1.5e-4 is missing: run `make bags`")
    info = json.loads((shipped / "made_with.json").read_text())
    r = rig(*info["args"], "--record", str(tmp_path / "again"), timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    keep = sorted(topics.deterministic_topics(["clock_1", "clock_2"]))

    def decoded(path: Path) -> dict[str, list[tuple[int, Any]]]:
        # Values, not bytes: rclpy leaves CDR alignment padding uninitialised.  Topic by
        # topic: messages of different topics at one log time may come in either order.
        bag = open_bag(path)
        return {t: [(ts, bag.deserialize(tp, raw)) for _, tp, ts, raw in bag.messages([t])]
                for t in keep}

    a, b = decoded(shipped), decoded(tmp_path / "again")
    assert sum(map(len, a.values())) > 1000 and a == b
