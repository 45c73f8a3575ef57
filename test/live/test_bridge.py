"""The live view composed into a node (the analyzer's case): what its host reads raw and
what it publishes reach a viewer in-process, the bytes unchanged; a latched topic's last
message reaches a late viewer as its DDS reader would get it; and once nobody watches,
the host's readers are its own again.  Real rclpy, a real SDK server, a real client."""

from __future__ import annotations

import json
import os
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from closing_host import SAID, bridge_publishing, pages

from huygens_ros.live.subprotocol import SDK_NAME
from huygens_ros.live.viewer import Viewer
from huygens_ros.ros import qos
from huygens_ros.ros.env import DomainLease, ros_defaults

pytest.importorskip("foxglove")
ros_defaults()  # loopback only, as every entry point

VALUE, OTHER = "/host/value", "/other/count"


def until(what: str, check: Callable[[], bool], poll: Callable[[], object],
          timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        poll()
        time.sleep(0.01)


@pytest.fixture
def host() -> Iterator[Any]:
    import rclpy

    lease = DomainLease()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=lease.domain_id)
    node = rclpy.create_node("host", context=ctx)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        lease.release()


def test_the_hosts_messages_reach_a_viewer_in_process_and_its_readers_come_back(
        host: Any) -> None:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64, Int64, String

    from huygens_ros.nodes.common import RawTaps
    from huygens_ros.nodes.live import LiveBridge

    own = {SAID: host.create_publisher(String, SAID, qos.latched_qos()),
           VALUE: host.create_publisher(Float64, VALUE, qos.data_qos())}
    other = host.create_publisher(Int64, OTHER, qos.data_qos())  # another writer's topic
    taps = RawTaps(host)
    heard: list[bytes] = []
    taps.add(Int64, OTHER, heard.append, qos.data_qos())
    bridge = LiveBridge(host, address="127.0.0.1", port=0)
    bridge.host(taps, own)
    said = serialize_message(String(data="before any viewer watched"))
    bridge.offer(SAID, said)
    try:
        with Viewer(f"ws://127.0.0.1:{bridge.port}", keep=True, subprotocol=SDK_NAME,
                    wanted=lambda t: t in (SAID, VALUE, OTHER)) as viewer:
            until("the viewer to watch the host's topics",
                  lambda: all(bridge.wants(t) for t in (SAID, VALUE)) and OTHER in
                  bridge.serving, bridge.poll)
            until("the latched message", lambda: SAID in viewer.payloads, bridge.poll)
            assert viewer.payloads[SAID] == [said]

            value = serialize_message(Float64(data=0.25))
            bridge.offer(VALUE, value)
            until("the publisher's matching", lambda: taps.matched(OTHER), bridge.poll)
            other.publish(Int64(data=7))
            until("the other writer's message", lambda: bool(heard), taps.take)
            until("both at the viewer", lambda: VALUE in viewer.payloads
                  and OTHER in viewer.payloads, bridge.poll)
            assert viewer.payloads[VALUE] == [value]
            assert viewer.payloads[OTHER] == heard  # the bytes the host's reader took
            assert not bridge.taps.taps  # no reader of its own for what the host has
        until("the viewer to be gone", lambda: not bridge.serving, bridge.poll)
        assert not bridge.wants(VALUE)
        assert [cb for _, _, cb in taps.taps] == [heard.append]  # the host's own again
    finally:
        bridge.close()
        taps.destroy()


def test_a_late_word_on_a_closed_channel_leaves_its_successor_watched(host: Any) -> None:
    """A topic that left the graph and came back has a new channel; the server says a
    viewer left the old one (closed) on its own thread, perhaps after the viewer has
    subscribed to the new one: that word is not about the new one."""
    from std_msgs.msg import Float64

    from huygens_ros.nodes.common import RawTaps
    from huygens_ros.nodes.live import LiveBridge, _Listener
    from huygens_ros.ros import topics

    pub = host.create_publisher(Float64, VALUE, qos.data_qos())
    taps = RawTaps(host)
    bridge = LiveBridge(host, address="127.0.0.1", port=0)
    bridge.host(taps, {VALUE: pub})
    try:
        until("the topic's channel", lambda: VALUE in bridge.channels, bridge.poll)
        server = _Listener(bridge.requests)
        old = bridge.channels[VALUE]
        server.on_subscribe(None, SimpleNamespace(topic=VALUE, id=old.id()))
        bridge.serve_requests()
        assert bridge.wants(VALUE)
        bridge._unadvertise(VALUE)
        bridge._advertise(VALUE, topics.FLOAT64)
        new = bridge.channels[VALUE]
        assert new.id() != old.id()
        server.on_subscribe(None, SimpleNamespace(topic=VALUE, id=new.id()))
        server.on_unsubscribe(None, SimpleNamespace(topic=VALUE, id=old.id()))
        bridge.serve_requests()
        assert bridge.wants(VALUE)
        server.on_unsubscribe(None, SimpleNamespace(topic=VALUE, id=new.id()))
        bridge.serve_requests()
        assert not bridge.wants(VALUE)
    finally:
        bridge.close()
        taps.destroy()


def _stopped(pid: int) -> bool:
    """The process is stopped (by a signal), as /proc says."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    return stat.rpartition(")")[2].split()[0] == "T"


def _lines(proc: subprocess.Popen[str]) -> Callable[[], str]:
    """What `proc` prints, line by line, each waited for 60 s at most ("" once it ends)."""
    import queue
    import threading

    got: queue.SimpleQueue[str] = queue.SimpleQueue()

    def read() -> None:
        for line in proc.stdout or ():
            got.put(line)
        got.put("")

    threading.Thread(target=read, daemon=True).start()

    def next_line() -> str:
        try:
            return got.get(timeout=60)
        except queue.Empty:
            raise AssertionError("timed out after 60 s waiting for a line") from None

    return next_line


def _all_reach(viewer: Viewer, topic: str, sent: int) -> None:
    deadline = time.monotonic() + 30
    while viewer.counts.get(topic, 0) < sent and time.monotonic() < deadline:
        time.sleep(0.01)
    assert viewer.counts.get(topic, 0) == sent


def test_what_the_host_sent_before_closing_reaches_the_viewer_burst_and_all(
        host: Any) -> None:
    """The run's last messages (its summary) are handed over as the host ends: closing
    waits for the server and the front to pass on what they hold (bounded); and a burst
    (a host held up for a while sends it all in one batch) is not thinned."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    bridge, taps = bridge_publishing(host, Float64, VALUE)
    with Viewer(f"ws://127.0.0.1:{bridge.port}", wanted=lambda t: t == VALUE) as viewer:
        try:
            until("the viewer to watch", lambda: bridge.wants(VALUE), bridge.poll)
            sent = 5000
            for k in range(sent):
                bridge.offer(VALUE, serialize_message(Float64(data=float(k))))
        finally:
            bridge.close()
            taps.destroy()
        _all_reach(viewer, VALUE, sent)


def test_a_stall_of_the_whole_process_while_closing_is_not_taken_for_quiet() -> None:
    """The host's process frozen (as a throttled container freezes it) while its server
    still holds a batch: when it goes on, the first look finds what the server had sent
    meanwhile, so closing waits for the rest."""
    import signal
    import sys
    import threading

    sent = 5000  # 20 MB: a while in the server's queue
    with DomainLease() as lease:
        child = subprocess.Popen(
            [sys.executable, str(Path(__file__).with_name("closing_host.py")), str(sent)],
            stdout=subprocess.PIPE, text=True,
            env={**os.environ, "ROS_DOMAIN_ID": str(lease.domain_id)})
        resume = threading.Timer(0.5, child.send_signal, args=(signal.SIGCONT,))
        said = _lines(child)
        try:
            port = said().strip()
            assert port.isdigit(), f"the host printed {port!r}, not its port"
            with Viewer(f"ws://127.0.0.1:{port}", wanted=lambda t: t == SAID) as viewer:
                assert said() == "handed\n"
                until("the host to stop itself", lambda: _stopped(child.pid), lambda: None)
                resume.start()  # the stall: 0.5 s
                assert child.wait(timeout=60) == 0
                _all_reach(viewer, SAID, sent)
        finally:
            resume.cancel()
            child.send_signal(signal.SIGCONT)
            if child.poll() is None:
                child.kill()
            child.wait()


def test_a_viewer_that_stops_reading_a_while_still_gets_all_sent_before_closing(
        host: Any) -> None:
    """A viewer busy elsewhere (a browser tab drawing) reads nothing for a second while
    the host closes: the front is held up passing on the server's bytes, which is not
    quiet, so closing waits for it (within CLOSE_DRAIN)."""
    import signal
    import sys
    import threading

    from std_msgs.msg import String

    bridge, taps = bridge_publishing(host, String, SAID)
    viewer = subprocess.Popen(
        [sys.executable, "-m", "huygens_ros.live.viewer", f"ws://127.0.0.1:{bridge.port}",
         "--topics", SAID], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    resume = threading.Timer(1.0, viewer.send_signal, args=(signal.SIGCONT,))
    sent = pages(5000)  # 20 MB: more than the sockets between them hold
    try:
        try:
            until("the viewer to watch", lambda: bridge.wants(SAID), bridge.poll)
            viewer.send_signal(signal.SIGSTOP)
            resume.start()
            for raw in sent:
                bridge.offer(SAID, raw)
        finally:
            bridge.close()
            taps.destroy()
        resume.join()
        out, _ = viewer.communicate(input="", timeout=30)
        assert viewer.returncode == 0
        assert json.loads(out)["counts"] == {SAID: len(sent)}
    finally:
        resume.cancel()
        if viewer.poll() is None:  # never resumed, or stuck: it must not stay behind
            viewer.send_signal(signal.SIGCONT)
            viewer.kill()
            viewer.wait()
