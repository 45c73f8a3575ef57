"""`ros2 run huygens_ros live`: the graph over the Foxglove WebSocket protocol, as
foxglove_bridge serves a ROS 2 system.

Every topic is advertised as it appears, with its ros2msg schema (the .msg text rosbag2
records) and its CDR bytes exactly as on the wire.  A topic is subscribed only while a
viewer subscribes to it, so an unwatched live view costs the run nothing but discovery.
Log times are the time of receipt, as foxglove_bridge gives them: the wall's, or with
use_sim_time the latest /clock (simulated time, as in the bags).  The server is
foxglove-sdk's, behind a front that also accepts the protocol's older name
(huygens_ros/live/subprotocol.py).
"""

from __future__ import annotations

import importlib
import queue
import time
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from huygens_ros.bag import schemas
from huygens_ros.errors import HuygensError
from huygens_ros.live.subprotocol import SubprotocolFront
from huygens_ros.nodes.common import RawTaps, declare_parameters, run_node, spin
from huygens_ros.ros import cdr, parameters, qos, topics

TIME_EVERY = 0.05  # s (wall) between time broadcasts to the viewers


class LiveNode(Node):
    def __init__(self) -> None:
        super().__init__("live")
        import foxglove
        from foxglove.websocket import Capability

        values = declare_parameters(self, parameters.LIVE)
        self.scan = values.number("scan")
        self.sim_time = values.flag("use_sim_time")
        self.requests: queue.SimpleQueue[tuple[str, str]] = queue.SimpleQueue()
        self.server = foxglove.start_server(
            name="huygens_ros", host="127.0.0.1", port=0,
            capabilities=[Capability.Time] if self.sim_time else [],
            server_listener=_Listener(self.requests),  # type: ignore[arg-type]
            supported_encodings=["cdr"])
        address, port = values.text("address"), values.integer("port")
        try:
            self.front = SubprotocolFront(address, port, self.server.port,
                                          on_error=self._debug)
        except OSError as e:
            self.server.stop()
            raise HuygensError(f"--live: cannot listen on {address}:{port}: "
                               f"{e.strerror or e}") from None
        self.get_logger().info(f"Foxglove WebSocket on ws://{address}:{self.front.port}")
        self.channels: dict[str, Any] = {}  # topic -> foxglove.Channel
        self.types: dict[str, str] = {}
        self.watched: dict[str, int] = {}  # topic -> viewers subscribed
        self.taps = RawTaps(self)
        self.clock_ns = -1
        self.next_scan = 0.0
        self.next_time = 0.0

    def _debug(self, text: str) -> None:
        self.get_logger().debug(text)

    # -- discovery ------------------------------------------------------------------------
    def discover(self) -> None:
        now = time.monotonic()
        if now < self.next_scan:
            return
        self.next_scan = now + self.scan
        seen = {}
        for topic, kinds in self.get_topic_names_and_types():
            if len(kinds) == 1 and _importable(kinds[0]):
                seen[topic] = kinds[0]
        for topic, msgtype in seen.items():
            if topic not in self.channels:
                self._advertise(topic, msgtype)
        for topic in [t for t in self.channels if t not in seen]:
            self._unadvertise(topic)

    def _advertise(self, topic: str, msgtype: str) -> None:
        import foxglove

        try:
            text = schemas.message_definition(msgtype)
        except HuygensError:
            return  # no .msg text to describe it with: a viewer could not decode it
        schema = foxglove.Schema(name=msgtype, encoding=schemas.SCHEMA_ENCODING,
                                 data=text.encode())
        self.channels[topic] = foxglove.Channel(
            topic, schema=schema, message_encoding=schemas.MESSAGE_ENCODING)
        self.types[topic] = msgtype
        if topic == topics.CLOCK and self.sim_time:
            self._subscribe(topic)  # the viewers' time, watched or not

    def _unadvertise(self, topic: str) -> None:
        self._unsubscribe(topic)
        self.channels.pop(topic).close()
        self.types.pop(topic)
        self.watched.pop(topic, None)

    # -- what the viewers watch -----------------------------------------------------------
    def serve_requests(self) -> None:
        while True:
            try:
                what, topic = self.requests.get_nowait()
            except queue.Empty:
                return
            if topic not in self.channels:
                continue
            before = self.watched.get(topic, 0)
            self.watched[topic] = max(0, before + (1 if what == "subscribe" else -1))
            if topic == topics.CLOCK and self.sim_time:
                continue
            if before == 0 and self.watched[topic] > 0:
                self._subscribe(topic)
            elif before > 0 and self.watched[topic] == 0:
                self._unsubscribe(topic)

    def _subscribe(self, topic: str) -> None:
        if any(t == topic for t in self._tapped()):
            return
        self.taps.add(_message_class(self.types[topic]), topic, self._forward(topic),
                      self._qos(topic))

    def _unsubscribe(self, topic: str) -> None:
        kept = []
        for entry in self.taps.taps:
            if getattr(entry[2], "topic", None) == topic:
                entry[0].destroy_when_not_in_use()
            else:
                kept.append(entry)
        self.taps.taps[:] = kept
        self.taps._wait_set = None

    def _tapped(self) -> list[str]:
        return [getattr(entry[2], "topic", "") for entry in self.taps.taps]

    def _qos(self, topic: str) -> QoSProfile:
        """What every publisher of the topic offers, as foxglove_bridge chooses it."""
        offered = self.get_publishers_info_by_topic(topic)
        profile = qos.data_qos()
        if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in offered):
            profile.reliability = ReliabilityPolicy.BEST_EFFORT
        if offered and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                           for i in offered):
            profile.durability = DurabilityPolicy.TRANSIENT_LOCAL
            profile.depth = max(1, max(i.qos_profile.depth for i in offered))
        return profile

    def _forward(self, topic: str):  # noqa: ANN202
        channel = self.channels[topic]
        is_clock = topic == topics.CLOCK

        def cb(raw: bytes) -> None:
            if is_clock:
                self.clock_ns = max(self.clock_ns, cdr.parse_clock(raw))
                if self.watched.get(topic, 0) == 0:
                    return
            channel.log(raw, log_time=self.now_ns())

        cb.topic = topic  # type: ignore[attr-defined]
        return cb

    def now_ns(self) -> int:
        """Simulated time with use_sim_time (once /clock has said), else the wall's."""
        return self.clock_ns if self.sim_time and self.clock_ns >= 0 else time.time_ns()

    def broadcast_time(self) -> None:
        if not self.sim_time:
            return
        now = time.monotonic()
        if now >= self.next_time:
            self.next_time = now + TIME_EVERY
            self.server.broadcast_time(self.now_ns())

    def on_shutdown(self) -> None:
        self.front.close()
        self.server.stop()
        self.taps.destroy()


class _Listener:
    """The SDK calls these on its own thread: they only queue the request for the loop."""

    def __init__(self, requests: queue.SimpleQueue[tuple[str, str]]) -> None:
        self.requests = requests

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.requests.put(("subscribe", channel.topic))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.requests.put(("unsubscribe", channel.topic))


def _message_class(msgtype: str) -> type:
    pkg, _, name = msgtype.split("/")
    cls: type = getattr(importlib.import_module(f"{pkg}.msg"), name)
    return cls


def _importable(msgtype: str) -> bool:
    try:
        _message_class(msgtype)
    except (ImportError, AttributeError, ValueError):
        return False
    return True


EVENTS_EVERY = 0.02  # s: the executor's turn (graph events, the stop signal) when busy


def loop(node: LiveNode, executor) -> int:  # noqa: ANN001
    events_due = 0.0
    while True:
        node.discover()
        node.serve_requests()
        got = node.taps.take()
        node.broadcast_time()
        now = time.monotonic()
        if now >= events_due:
            spin(executor, node, 0.0)  # ends the loop on Ctrl-C or SIGTERM
            events_due = now + EVENTS_EVERY
        if not got:
            if node.taps.taps:
                node.taps.wait(EVENTS_EVERY)
            else:
                spin(executor, node, EVENTS_EVERY)


def main() -> None:
    run_node(LiveNode, loop)


if __name__ == "__main__":
    main()
