"""The scene through the graph: `run --scene --record` draws every frame of the run, the
same frames again for the same seed (bags/scene_fig4 remade), and leaves the run itself
as it is without a scene.  The live view through the graph: what a viewer gets is what
was on the wire (the bag's bytes), served from the analyzer's process where it runs."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
from pathlib import Path
from typing import Any

from conftest import BIN, Observer, StartRig, env, wait_for

from huygens_ros.bag import schemas
from huygens_ros.bag.reader import open_bag
from huygens_ros.live.viewer import Viewer
from huygens_ros.ros import rig_config, topics
from huygens_ros.view import scene

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "bags" / "scene_fig4"


def rig(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(BIN / "huygens-rig"), *args], capture_output=True, text=True,
                          env=env(), timeout=timeout, cwd=ROOT)


def decoded(path: Path, names: list[str]) -> dict[str, list[tuple[int, Any]]]:
    """Values, not bytes (rclpy leaves CDR padding unwritten), topic by topic."""
    bag = open_bag(path)
    return {t: [(ts, bag.deserialize(tp, raw)) for _, tp, ts, raw in bag.messages([t])]
            for t in names}


def test_the_scene_bag_is_remade_exactly_and_the_run_is_the_same_without_it(
        tmp_path: Path) -> None:
    args = json.loads((SHIPPED / "made_with.json").read_text())["args"]
    assert "--scene" in args
    again = rig(*args, "--record", str(tmp_path / "again"))
    assert again.returncode == 0, again.stderr[-2000:]
    plain = rig(*[a for a in args if a != "--scene"], "--record", str(tmp_path / "plain"))
    assert plain.returncode == 0, plain.stderr[-2000:]

    shipped = decoded(SHIPPED, [topics.SCENE])[topics.SCENE]
    remade = decoded(tmp_path / "again", [topics.SCENE])[topics.SCENE]
    # Every frame from 0 to the run's end, one per 1/fps of simulated time, and the same.
    fps = open_bag(SHIPPED).metadata["scene"]["fps"]
    step = scene.step_ns(fps)
    end = open_bag(SHIPPED).end_ns
    assert end is not None
    assert [t for t, _ in shipped] == [k * step for k in range(end // step + 1)]
    assert remade == shipped

    keep = sorted(topics.deterministic_topics(["clock_1", "clock_2"]))
    with_scene, without = decoded(tmp_path / "again", keep), decoded(tmp_path / "plain", keep)
    assert sum(map(len, without.values())) > 1000 and with_scene == without


# -- the live view ----------------------------------------------------------------------------
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def recorded(bag: Path) -> dict[str, set[bytes]]:
    """Every message of the bag, topic by topic, as its bytes."""
    out: dict[str, set[bytes]] = {}
    for topic, _type, _t, raw in open_bag(bag).messages():
        out.setdefault(topic, set()).add(bytes(raw))
    return out


def check_forwarded(viewer: Viewer, bag: Path) -> int:
    """Each message the viewer got of a recorded topic is one of the bag's, byte for byte,
    under the topic's ros2msg schema; returns how many were compared."""
    wire = recorded(bag)
    compared = 0
    for topic, payloads in viewer.payloads.items():
        channel = viewer.channels[topic]
        assert (channel["encoding"], channel["schemaEncoding"]) == ("cdr", "ros2msg")
        assert channel["schema"] == schemas.message_definition(channel["schemaName"])
        if topic in wire:
            strangers = [p for p in payloads if p not in wire[topic]]
            assert not strangers, f"{topic}: {len(strangers)} of {len(payloads)} not recorded"
            compared += len(payloads)
    return compared


def test_a_watched_run_is_served_from_the_analyzer_and_wakes_none_of_its_publishers(
        rigs: StartRig, tmp_path: Path) -> None:
    """run --live: the analyzer serves what it reads and publishes in-process (no live
    node, no DDS reader of its per-period outputs), the rest of the graph through DDS."""
    port, bag = free_port(), tmp_path / "bag"
    rig = rigs("run", "--periods", "0", "--rate", "20", "--live", str(port), "--record",
               str(bag))
    domain = rig.announced_domain()
    with Viewer(f"ws://127.0.0.1:{port}", keep=True) as viewer:
        wait_for(lambda: all(len(viewer.payloads.get(t, [])) >= 20 for t in (
            topics.DELAY, topics.IMPACTS, topics.period("clock_1"))), 120,
            "the viewer to get delays, periods and impacts")
        wait_for(lambda: rig_config.TOPIC in viewer.payloads, 30,
                 "a topic the analyzer does not read (/rig/config, through DDS)")
        observer = Observer(domain)
        try:
            graph = observer.node
            wait_for(lambda: graph.count_publishers(topics.DELAY) == 1
                     and "analyzer" in graph.get_node_names(), 30, "the graph to be seen")
            assert "live" not in graph.get_node_names() and "live" not in rig.children()
            # The viewer watches the delay, and no DDS reader does: the analyzer's lazy
            # publisher stays off (the viewer's bytes came in-process).
            assert graph.count_subscribers(topics.DELAY) == 0
        finally:
            observer.close()
        got = len(viewer.payloads[topics.DELAY])
        wait_for(lambda: len(viewer.payloads[topics.DELAY]) > got, 30, "the delay to go on")
    rig.proc.send_signal(signal.SIGINT)
    rig.wait(60)
    assert check_forwarded(viewer, bag) > 100


def test_a_playback_without_an_analyzer_is_served_by_a_live_node(
        rigs: StartRig, tmp_path: Path) -> None:
    port = free_port()
    rig = rigs("play", str(SHIPPED), "--rate", "50", "--live", str(port))
    with Viewer(f"ws://127.0.0.1:{port}", keep=True,
                wanted=lambda t: t in (topics.DELAY, topics.SCENE)) as viewer:
        wait_for(lambda: len(viewer.payloads.get(topics.DELAY, [])) >= 5
                 and len(viewer.payloads.get(topics.SCENE, [])) >= 5, 120,
                 "the viewer to get the replayed delay and scene")
        assert "live" in rig.children()
    rig.proc.send_signal(signal.SIGINT)
    rig.wait(60)
    assert check_forwarded(viewer, SHIPPED) >= 10
