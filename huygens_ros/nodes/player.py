"""`ros2 run huygens_ros player`: a bag back onto the graph, like `ros2 bag play`.

Every topic is republished with the QoS it was recorded with, in log-time order, at a
rate factor of simulated time (0 = as fast as possible), from a start offset, with an
optional topic filter and looping.  The recorded /clock keeps use_sim_time nodes in step.
With an analyzer listening, the player honours its flow control, so nothing is dropped
however fast it plays.
"""

from __future__ import annotations

import importlib
import time
from enum import IntEnum
from typing import Any

from rclpy.duration import Duration
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from std_msgs.msg import Int64

from huygens_ros.bag.reader import open_bag
from huygens_ros.nodes.common import (
    declare_parameters,
    flush_publishers,
    require,
    run_node,
    spin,
)
from huygens_ros.ros import parameters, qos, topics
from huygens_ros.sim.pendulum import INF

_POLICIES: dict[str, tuple[type[IntEnum], dict[str, str]]] = {
    "history": (HistoryPolicy, {"keep_last": "KEEP_LAST", "keep_all": "KEEP_ALL"}),
    "reliability": (ReliabilityPolicy, {"reliable": "RELIABLE", "best_effort": "BEST_EFFORT"}),
    "durability": (DurabilityPolicy, {"volatile": "VOLATILE",
                                      "transient_local": "TRANSIENT_LOCAL"}),
    "liveliness": (LivelinessPolicy, {"automatic": "AUTOMATIC",
                                      "manual_by_topic": "MANUAL_BY_TOPIC"}),
}


def qos_of(recorded: list[dict[str, Any]]) -> QoSProfile:
    """The recorded offered QoS (rosbag2 metadata form) as a publisher profile."""
    if not recorded:
        return qos.data_qos()
    r = recorded[0]
    lease = r.get("liveliness_lease_duration")
    duration = None
    if isinstance(lease, dict) and lease.get("sec", 0) < 2**31:
        duration = Duration(seconds=lease["sec"], nanoseconds=lease.get("nsec", 0))
    # A policy not recorded (None) is the profile's default.
    return QoSProfile(
        depth=max(1, int(r.get("depth", 0)) or topics.DEPTH),
        history=_policy(r, "history"),
        reliability=_policy(r, "reliability"),
        durability=_policy(r, "durability"),
        liveliness=_policy(r, "liveliness"),
        liveliness_lease_duration=duration,
    )


def _policy(recorded: dict[str, Any], key: str) -> IntEnum | None:
    """One recorded policy, by its rosbag2 name or its number; None if not recorded."""
    enum, names = _POLICIES[key]
    value = recorded.get(key)
    if isinstance(value, str) and value in names:
        member: IntEnum = enum[names[value]]
        return member
    if isinstance(value, int):
        return enum(value)
    return None


def msg_class(msgtype: str) -> type:
    pkg, _, name = msgtype.split("/")
    cls: type = getattr(importlib.import_module(f"{pkg}.msg"), name)
    return cls


class PlayerNode(Node):
    def __init__(self) -> None:
        super().__init__("player")
        values = declare_parameters(self, parameters.PLAYER)
        self.bag = open_bag(values.text("bag"))
        self.rate = values.number("rate")
        offset = values.number("start_offset")
        wanted = [t for t in values.texts("topics") if t]
        self.loop = values.flag("loop")
        self.with_analyzer = values.flag("with_analyzer")
        self.lead = values.number("flow_lead")
        self.startup_timeout = values.number("startup_timeout")
        unknown = [t for t in wanted if t not in self.bag.topics]
        require("topics", unknown, not unknown,
                f"topics of the bag ({', '.join(self.bag.topics)})")
        names = wanted or list(self.bag.topics)
        if self.with_analyzer:
            # The analyzer makes its own outputs again; replaying them would double them.
            names = [t for t in names if not t.startswith("/analyzer/")]
        self.names = names
        self.start_ns = (self.bag.start_ns or 0) + int(offset * 1e9)
        self.pubs: dict[str, Publisher[Any]] = {
            t: self.create_publisher(msg_class(self.bag.topics[t].msgtype), t,
                                     qos_of(self.bag.topics[t].qos))
            for t in names
        }
        self.ack = -INF if self.with_analyzer else INF
        if self.with_analyzer:
            self.create_subscription(Int64, topics.ACK, self.on_ack, qos.latched_qos())
        self.published = 0

    def on_ack(self, msg: Int64) -> None:
        self.ack = msg.data / 1e9

    def ready(self) -> bool:
        return not self.with_analyzer or all(
            p.get_subscription_count() > 0 for p in self.pubs.values())


def loop(node: PlayerNode, executor: Executor) -> int:
    deadline = time.monotonic() + node.startup_timeout
    while not node.ready():
        spin(executor, node, 0.01)
        if time.monotonic() > deadline:
            node.get_logger().error("the analyzer never subscribed")
            return 3
    # The analyzer's first ack says its readers have matched all of ours: anything sent
    # before that could be dropped by a reader still matching.
    while node.with_analyzer and node.ack == -INF:
        spin(executor, node, 0.01)
        if time.monotonic() > deadline:
            node.get_logger().error("the analyzer never acknowledged the player's topics")
            return 3
    # The C publishers themselves: rclpy's publish() only checks the type again (~10 % of
    # the player's time, which bounds playback speed).
    send = {t: p.handle.publish_raw for t, p in node.pubs.items()}
    # Nothing before the start offset is sent, so the analyzer has all of it already: its
    # first ack (of what it has, nothing yet) must not hold back a playback that starts
    # more than a lead into the bag.
    floor = node.start_ns / 1e9 if node.with_analyzer else -INF
    while True:
        wall0 = time.monotonic()
        for topic, _type, t_ns, raw in node.bag.messages(node.names, start_ns=node.start_ns):
            t = t_ns / 1e9
            while t > max(node.ack, floor) + node.lead:
                spin(executor, node, 0.05)
            if node.rate > 0.0:
                due = wall0 + (t_ns - node.start_ns) / 1e9 / node.rate
                while (wait := due - time.monotonic()) > 0:
                    spin(executor, node, min(wait, 0.05))
            send[topic](raw)
            node.published += 1
            if node.published % 256 == 0:  # acks come every ~500 messages; a spin costs ~170 us
                spin(executor, node, 0.0)
        if not node.loop:
            break
    # An analyzer counts every message: wait for its reader to have them all (a stop signal
    # or its going away ends the wait early).
    flush_publishers(node.pubs.values(), seconds=node.startup_timeout if node.with_analyzer
                     else 5.0)
    return 0


def main() -> None:
    run_node(PlayerNode, loop)


if __name__ == "__main__":
    main()
