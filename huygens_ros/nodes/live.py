"""The graph over the Foxglove WebSocket protocol, as foxglove_bridge serves a ROS 2 system.

Every topic is advertised as it appears, with its ros2msg schema (the .msg text rosbag2
records) and its CDR bytes exactly as on the wire.  A topic is subscribed only while a
viewer subscribes to it, so an unwatched live view costs the run nothing but discovery.
Log times are the time of receipt, as foxglove_bridge gives them: the wall's, or with
use_sim_time the latest /clock (simulated time, as in the bags).  The server is
foxglove-sdk's, behind a front that also accepts the protocol's older name
(huygens_ros/live/subprotocol.py).

`LiveBridge` is the server composed into a node, as foxglove_bridge is a composable node
loaded into the container of the nodes it serves: what its host already reads raw or
publishes itself goes to the viewers in-process (no second DDS reader, no publisher
woken for a viewer); everything else it subscribes to through DDS.  The analyzer hosts
it in a run; `ros2 run huygens_ros live` is the bridge in a node of its own, for a graph
without an analyzer (a playback, a host of a split run).
"""

from __future__ import annotations

import importlib
import queue
import time
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from huygens_ros.bag import schemas
from huygens_ros.errors import HuygensError
from huygens_ros.live.subprotocol import SubprotocolFront
from huygens_ros.nodes.common import RawTaps, declare_parameters, run_node, spin
from huygens_ros.ros import cdr, parameters, qos, topics

TIME_EVERY = 0.05  # s (wall) between time broadcasts to the viewers
CLOSE_DRAIN = 5.0  # s: at most, for the viewers' connections to take the last messages
QUIET = 0.2  # s of looks finding nothing going to a viewer: the server has sent all it held
# Messages the server holds for a viewer before it drops the oldest: a batch is every
# message of a poll's interval, longer when the host is held up, and none may be lost to
# a burst (the SDK's own default is a thousand or so).
BACKLOG = 1 << 16
SCAN = 0.5  # s between looks at the graph for new topics, unless told otherwise
# s (wall): how often a busy host looks at the viewers' requests and the graph, and
# hands the messages received meanwhile to the server, all at once: one wake-up of the
# server, the front and the viewer for many messages, not one each (each message keeps
# its own time of receipt).  A viewer sees a message at most this much later.
POLL_EVERY = 0.02

Raw = Callable[[bytes], None]
Log = Callable[[bytes, int], None]  # a channel's own log(bytes, log time ns)
Request = tuple[str, str, int]  # ("subscribe" or "unsubscribe", topic, channel id)


class LiveBridge:
    """A Foxglove WebSocket server inside `node`, serving the whole graph.

    The host hands over what it already has (`host`): its raw readers (their messages are
    teed to the viewers while watched, every writer's as the host receives them) and its
    publishers (it `offer`s what it publishes).  The host's loop
    calls `poll` often; everything else here runs on that thread (the SDK's callbacks only
    queue requests).  Messages wait in an outbox for the next poll (POLL_EVERY).
    """

    def __init__(self, node: Node, *, address: str, port: int, scan: float = SCAN,
                 sim_time: bool = False) -> None:
        import foxglove
        from foxglove.websocket import Capability

        self.node = node
        self.scan = scan
        self.sim_time = sim_time
        self.requests: queue.SimpleQueue[Request] = queue.SimpleQueue()
        self.server = foxglove.start_server(
            name="huygens_ros", host="127.0.0.1", port=0,
            capabilities=[Capability.Time] if sim_time else [],
            server_listener=_Listener(self.requests),  # type: ignore[arg-type]
            supported_encodings=["cdr"], message_backlog_size=BACKLOG)
        try:
            self.front = SubprotocolFront(address, port, self.server.port,
                                          on_error=self._debug)
        except OSError as e:
            self.server.stop()
            raise HuygensError(f"--live: cannot listen on {address}:{port}: "
                               f"{e.strerror or e}") from None
        node.get_logger().info(f"Foxglove WebSocket on ws://{address}:{self.front.port}")
        self.channels: dict[str, Any] = {}  # topic -> foxglove.Channel
        self.types: dict[str, str] = {}
        self.watched: dict[str, int] = {}  # topic -> viewers subscribed
        self.taps = RawTaps(node)  # the DDS readers of what the host does not have
        self.host_taps: RawTaps | None = None
        self._teed: dict[str, Any] = {}  # topic -> the host's reader
        self.teeing: set[str] = set()  # host readers whose messages go to the viewers
        self.own: dict[str, Any] = {}  # topic -> the host's publisher
        self.kept: dict[str, deque[bytes]] = {}
        self.serving: dict[str, Log] = {}  # the host's topics watched now
        self.outbox: list[tuple[Log, bytes, int]] = []
        self.clock_ns = -1
        self.next_scan = 0.0
        self.next_time = 0.0
        self.next_poll = 0.0

    def _debug(self, text: str) -> None:
        self.node.get_logger().debug(text)

    @property
    def port(self) -> int:
        return self.front.port

    def host(self, taps: RawTaps, publishers: Mapping[str, Any]) -> None:
        """What the host has already: its raw readers, and the publishers of what it alone
        publishes (a topic it also reads comes through its reader, every writer's)."""
        self.host_taps = taps
        self._teed = dict(taps.by_topic)
        self.own = {t: pub for t, pub in publishers.items() if t not in self._teed}
        # What a late subscriber to a latched topic gets, as its DDS reader would.
        self.kept = {t: deque(maxlen=max(1, pub.qos_profile.depth))
                     for t, pub in self.own.items()
                     if pub.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL}

    # -- the host's own messages ----------------------------------------------------------
    def wants(self, topic: str) -> bool:
        """A viewer watches this topic of the host's now."""
        return topic in self.serving

    def offer(self, topic: str, raw: bytes) -> None:
        """A message the host publishes, as its CDR bytes."""
        kept = self.kept.get(topic)
        if kept is not None:
            kept.append(raw)
        if topic in self.own:
            log = self.serving.get(topic)
            if log is not None:
                self.outbox.append((log, raw, self.now_ns()))

    # -- the host's loop --------------------------------------------------------------------
    def poll(self) -> int:
        """Forward what the bridge's own readers have; now and then look at the graph and
        the viewers' requests.  Returns the messages forwarded."""
        got = self.taps.take() if self.taps.taps else 0
        now = time.monotonic()
        if now >= self.next_poll:
            self.next_poll = now + POLL_EVERY
            self.send()
            self.discover(now)
            self.serve_requests()
            self.broadcast_time(now)
        return got

    def send(self) -> None:
        """Everything in the outbox to the server, in the order received."""
        out, self.outbox = self.outbox, []
        for log, raw, t_ns in out:
            log(raw, t_ns)

    def close(self) -> None:
        """The viewers get what was sent before (the server drops what it still holds when
        stopped): once the server has been quiet a moment, or CLOSE_DRAIN s at most."""
        self.send()
        self.front.wait_quiet(QUIET, within=CLOSE_DRAIN)
        self.front.close()
        self.server.stop()
        for topic in list(self.teeing):
            self._untee(topic)
        self.taps.destroy()

    # -- discovery ------------------------------------------------------------------------
    def discover(self, now: float) -> None:
        if now < self.next_scan:
            return
        self.next_scan = now + self.scan
        seen = {}
        for topic, kinds in self.node.get_topic_names_and_types():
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
        if topic == topics.CLOCK and self.sim_time:  # the viewers' time, watched or not
            if self._hosted(topic):
                self._tee(topic)
            else:
                self._subscribe(topic)

    def _unadvertise(self, topic: str) -> None:
        self.send()  # what it has received goes out before its channel closes
        self._unsubscribe(topic)
        self.channels.pop(topic).close()
        self.types.pop(topic)
        self.watched.pop(topic, None)

    # -- what the viewers watch -----------------------------------------------------------
    def serve_requests(self) -> None:
        while True:
            try:
                what, topic, channel_id = self.requests.get_nowait()
            except queue.Empty:
                return
            if topic not in self.channels or self.channels[topic].id() != channel_id:
                continue  # a closed channel's (the server also unsubscribes its viewers)
            before = self.watched.get(topic, 0)
            self.watched[topic] = max(0, before + (1 if what == "subscribe" else -1))
            if topic == topics.CLOCK and self.sim_time and not self._hosted(topic):
                continue  # read always: its reader forwards it only while watched
            if before == 0 and self.watched[topic] > 0:
                self._subscribe(topic)
            elif before > 0 and self.watched[topic] == 0:
                self._unsubscribe(topic)

    def _hosted(self, topic: str) -> bool:
        """The host has this topic's messages already."""
        return topic in self._teed or topic in self.own

    def _subscribe(self, topic: str) -> None:
        if self._hosted(topic):
            self._serve_own(topic)
            return
        if any(t == topic for t in self._tapped()):
            return
        self.taps.add(_message_class(self.types[topic]), topic, self._forward(topic),
                      self._qos(topic))

    def _serve_own(self, topic: str) -> None:
        if topic in self.serving:
            return
        log = self.serving[topic] = self.channels[topic].base.log
        if topic in self._teed:
            self._tee(topic)
        for raw in self.kept.get(topic, ()):
            self.outbox.append((log, raw, self.now_ns()))

    def _unsubscribe(self, topic: str) -> None:
        if self._hosted(topic):
            self.serving.pop(topic, None)
            if not (topic == topics.CLOCK and self.sim_time):
                self._untee(topic)
            return
        kept = []
        for entry in self.taps.taps:
            if getattr(entry[2], "topic", None) == topic:
                entry[0].destroy_when_not_in_use()
            else:
                kept.append(entry)
        self.taps.taps[:] = kept
        self.taps._wait_set = None

    # -- teeing the host's readers ----------------------------------------------------------
    def _tee(self, topic: str) -> None:
        """The host's reader of `topic` hands each message to the viewers while one
        watches, then to its own callback: the bytes as they came off the wire, whatever
        the host makes of them."""
        if topic in self.teeing or self.host_taps is None:
            return
        self.teeing.add(topic)
        serving, now_ns = self.serving, self.now_ns
        is_clock = topic == topics.CLOCK

        def teed(entry: tuple[Any, type, Raw]) -> tuple[Any, type, Raw]:
            own = entry[2]

            def cb(raw: bytes) -> None:
                if is_clock:
                    self.clock_ns = max(self.clock_ns, cdr.parse_clock(raw))
                log = serving.get(topic)
                if log is not None:
                    self.outbox.append((log, raw, now_ns()))
                own(raw)

            cb.host_callback = own  # type: ignore[attr-defined]
            return (entry[0], entry[1], cb)

        _replace(self.host_taps, self._teed[topic], teed)

    def _untee(self, topic: str) -> None:
        if topic not in self.teeing or self.host_taps is None:
            return
        self.teeing.discard(topic)

        def untee(entry: tuple[Any, type, Raw]) -> tuple[Any, type, Raw]:
            return (entry[0], entry[1], getattr(entry[2], "host_callback", entry[2]))

        _replace(self.host_taps, self._teed[topic], untee)

    # -- the bridge's own readers -----------------------------------------------------------
    def _tapped(self) -> list[str]:
        return [getattr(entry[2], "topic", "") for entry in self.taps.taps]

    def _qos(self, topic: str) -> QoSProfile:
        """What every publisher of the topic offers, as foxglove_bridge chooses it."""
        offered = self.node.get_publishers_info_by_topic(topic)
        profile = qos.data_qos()
        if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in offered):
            profile.reliability = ReliabilityPolicy.BEST_EFFORT
        if offered and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                           for i in offered):
            profile.durability = DurabilityPolicy.TRANSIENT_LOCAL
            profile.depth = max(1, max(i.qos_profile.depth for i in offered))
        return profile

    def _forward(self, topic: str) -> Raw:
        log = self.channels[topic].base.log
        is_clock = topic == topics.CLOCK

        def cb(raw: bytes) -> None:
            if is_clock:
                self.clock_ns = max(self.clock_ns, cdr.parse_clock(raw))
                if self.watched.get(topic, 0) == 0:
                    return
            self.outbox.append((log, raw, self.now_ns()))

        cb.topic = topic  # type: ignore[attr-defined]
        return cb

    # -- time -------------------------------------------------------------------------------
    def now_ns(self) -> int:
        """Simulated time with use_sim_time (once /clock has said), else the wall's."""
        return self.clock_ns if self.sim_time and self.clock_ns >= 0 else time.time_ns()

    def broadcast_time(self, now: float) -> None:
        if not self.sim_time:
            return
        if now >= self.next_time:
            self.next_time = now + TIME_EVERY
            self.server.broadcast_time(self.now_ns())


def _replace(taps: RawTaps, handle: Any,
             change: Callable[[tuple[Any, type, Raw]], tuple[Any, type, Raw]]) -> None:
    for entries in (taps.taps, taps.late):
        for i, entry in enumerate(entries):
            if entry[0] is handle:
                entries[i] = change(entry)


class _Listener:
    """The SDK calls these on its own thread: they only queue the request for the loop."""

    def __init__(self, requests: queue.SimpleQueue[Request]) -> None:
        self.requests = requests

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.requests.put(("subscribe", channel.topic, channel.id))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.requests.put(("unsubscribe", channel.topic, channel.id))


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


# -- the bridge in a node of its own ---------------------------------------------------------
class LiveNode(Node):
    def __init__(self) -> None:
        super().__init__("live")
        values = declare_parameters(self, parameters.LIVE)
        self.bridge = LiveBridge(self, address=values.text("address"),
                                 port=values.integer("port"), scan=values.number("scan"),
                                 sim_time=values.flag("use_sim_time"))

    def on_shutdown(self) -> None:
        self.bridge.close()


EVENTS_EVERY = 0.02  # s: the executor's turn (graph events, the stop signal) when busy


def loop(node: LiveNode, executor) -> int:  # noqa: ANN001
    bridge = node.bridge
    events_due = 0.0
    while True:
        got = bridge.poll()
        now = time.monotonic()
        if now >= events_due:
            spin(executor, node, 0.0)  # ends the loop on Ctrl-C or SIGTERM
            events_due = now + EVENTS_EVERY
        if not got:
            if bridge.taps.taps:
                bridge.taps.wait(EVENTS_EVERY)
            else:
                spin(executor, node, EVENTS_EVERY)


def main() -> None:
    run_node(LiveNode, loop)


if __name__ == "__main__":
    main()
