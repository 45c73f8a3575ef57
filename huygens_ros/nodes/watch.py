"""A node's watch on its peer clocks: identities, liveliness, and when a silence is death.

The policy is :class:`huygens_ros.ros.peers.PeerWatch`; this only moves ROS events to it and
says its verdicts in the node's log, one line each.  A clock that declares a peer lost
also says so on /rig/events ("declared_lost"): it runs on without that peer, so the run
is no longer the exact model's, and the analyzer, which judges the run, must know even
when its own watch saw nothing (across hosts, lapses differ from one reader to another).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from typing import TypeVar

from rclpy.event_handler import QoSLivelinessChangedInfo
from rclpy.node import Node
from std_msgs.msg import String

from huygens_ros.errors import ForeignMessageError
from huygens_ros.ros import qos, topics
from huygens_ros.ros.peers import SUSPECT, Identity, PeerWatch, Verdict, own_identity


def publish_identity(node: Node, name: str) -> object:
    """Latched, so a watcher that joins late still learns where this process runs."""
    pub = node.create_publisher(String, topics.identity(name), qos.latched_qos())
    pub.publish(String(data=own_identity().to_json()))
    return pub


class Watcher:
    """Watches `names` (all but `me`); `done(k)`: k said it finished, its silence is due;
    `spoke(k)`: a message of k was taken (before that its silence is not yet a stall)."""

    def __init__(self, node: Node, names: Sequence[str], *, me: int | None, lease: float,
                 loss_timeout: float, done: Callable[[int], bool],
                 spoke: Callable[[int], bool] = lambda k: True,
                 on_revived: Callable[[Verdict], None] | None = None) -> None:
        self.node = node
        self.spoke = spoke
        self.names = list(names)
        self.watch = PeerWatch(names, me=me, loss_timeout=loss_timeout, lease=lease)
        self.done = done
        self.on_revived = on_revived
        self._subs = [node.create_subscription(String, topics.identity(name),
                                               self._identity_cb(k), qos.latched_qos())
                      for k, name in enumerate(self.names) if k != me]
        self._verdicts = (None if me is None else
                          node.create_publisher(String, topics.EVENTS, qos.data_qos()))

    def _identity_cb(self, k: int) -> Callable[[String], None]:
        def cb(msg: String) -> None:
            self.watch.identity(k, Identity.from_json(msg.data))

        return cb

    def liveliness(self, k: int) -> Callable[[QoSLivelinessChangedInfo], None]:
        """The liveliness callback of peer k's status subscription."""
        def cb(info: QoSLivelinessChangedInfo) -> None:
            if info.alive_count == 0:
                if not self.done(k):
                    self.watch.lapsed(k, time.monotonic(), spoke=self.spoke(k))
            elif info.alive_count_change > 0:
                self.alive(k, "its liveliness came back")

        return cb

    def alive(self, k: int, how: str) -> None:
        """Evidence that k lives (a lost peer's message counts only after the loss)."""
        v = self.watch.alive(k, time.monotonic(), how)
        if v is None:
            return
        log = self.node.get_logger()
        if v.kind == "revived":
            log.error(f"{v.why}: this run is not exact")
            if self.on_revived is not None:
                self.on_revived(v)
        else:
            log.info(v.why)

    def lost(self, k: int) -> bool:
        return self.watch.lost(k)

    def check(self, drain: Callable[[], object]) -> list[Verdict]:
        """Judge the suspects; returns the peers now declared lost.

        Before a loss is declared, whatever has arrived is handed over first (`drain`): a
        finished peer's last status, or its last messages, may still wait in a queue, and a
        message from it taken after the loss must mean it lives.
        """
        lost = []
        for v in self.watch.check(time.monotonic()):
            if v.kind == "waiting":
                self.node.get_logger().warning(v.why)
                continue
            drain()
            k = v.peer
            if self.done(k):
                self.watch.finished(k)
            elif self.watch.state[k] == SUSPECT:
                self.watch.declare(k)
                lost.append(v)
                self._announce(k, v.why)
        return lost

    def _announce(self, k: int, why: str) -> None:
        if self._verdicts is None or self.watch.me is None:
            return
        self._verdicts.publish(String(data=json.dumps({
            "event": "declared_lost", "clock": self.names[k],
            "by": self.names[self.watch.me], "why": why})))

    def declare(self, k: int) -> None:
        """k is lost on another node's word (a clock that ran on without it): from now on
        a message of it means it lived."""
        self.watch.declare(k)

    def revived(self) -> list[str]:
        """Why the run is not exact: peers declared lost that turned out alive."""
        return list(self.watch.revived)

    def destroy(self) -> None:
        if self._verdicts is not None:
            self.node.destroy_publisher(self._verdicts)
            self._verdicts = None
        for s in self._subs:
            self.node.destroy_subscription(s)
        self._subs.clear()


T = TypeVar("T")


def foreign(node: Node, topic: str, what: str) -> str:
    """One line naming the topic, what no node of this run can have sent, and who
    publishes there (the stranger among them)."""
    infos = node.get_publishers_info_by_topic(topic)
    # A writer whose node's name has not reached us yet is listed by rmw as "unknown".
    names = sorted("a node not yet named" if "_UNKNOWN_" in i.node_name else
                   f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
    return f"foreign message on {topic}: {what}; its publishers: {', '.join(names) or 'gone'}"


def parsed(node: Node, topic: str, parse: Callable[[bytes], T], raw: bytes) -> T:
    """`parse(raw)`, or a ForeignMessageError naming the topic: a message no node of this
    run can have sent (a wrong length, a state no clock has) is a stranger's."""
    try:
        return parse(raw)
    except ValueError as e:
        what = f"not a message of this run ({e})"
        raise ForeignMessageError(foreign(node, topic, what)) from None


def went_back(name: str, stamp: int, last: int) -> str:
    return f"{name}'s stamps went back in time ({stamp} ns after {last} ns)"
