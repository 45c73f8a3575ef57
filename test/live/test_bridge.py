"""The live view composed into a node (the analyzer's case): what its host reads raw and
what it publishes reach a viewer in-process, the bytes unchanged; a latched topic's last
message reaches a late viewer as its DDS reader would get it; and once nobody watches,
the host's readers are its own again.  Real rclpy, a real SDK server, a real client."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from huygens_ros.live.subprotocol import SDK_NAME
from huygens_ros.live.viewer import Viewer
from huygens_ros.ros import qos
from huygens_ros.ros.env import DomainLease, ros_defaults

pytest.importorskip("foxglove")
ros_defaults()  # loopback only, as every entry point

SAID, VALUE, OTHER = "/host/said", "/host/value", "/other/count"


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
