"""`ros2 run huygens_ros photogate`: the LED gates and the acquisition board.

Each clock's exact motion arrives as arcs; the gate at q = `gate` sees the pendulum pass
moving towards +q once per period, and the board stamps that moment with its own timing
error (normal, std `timing_uncertainty` s, seeded; the rig's PC was uncertain in the
millisecond range), rounded to the board's `resolution` if one is given.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, Header, Int64MultiArray, String

from huygens_ros.nodes.common import (
    clock_names,
    declare_parameters,
    flush_publishers,
    run_node,
    spin,
)
from huygens_ros.nodes.watch import Watcher
from huygens_ros.ros import cdr, convert, parameters, qos, topics
from huygens_ros.ros.gate_status import GateStatus
from huygens_ros.ros.progress import ClockProgress
from huygens_ros.sim.lockstep import ClockState
from huygens_ros.sim.motion import rising_crossings


class PhotogateNode(Node):
    def __init__(self) -> None:
        super().__init__("photogate")
        values = declare_parameters(self, parameters.PHOTOGATE)
        n = values.integer("clocks")
        self.gate = values.number("gate")
        self.sigma = values.number("timing_uncertainty")
        self.resolution = values.number("resolution")
        seed = values.integer("seed")
        lease = values.number("peer_lease")
        loss_timeout = values.number("loss_timeout")
        self.with_analyzer = values.flag("with_analyzer")
        self.startup_timeout = values.number("startup_timeout")
        self.names = clock_names(n)
        # One stream per gate, so a clock's timestamps never depend on the other's traffic.
        self.rngs = [np.random.default_rng([seed, k, 0x6A7E]) for k in range(n)]
        self.clocks = ClockProgress(n, counts_impacts=False)
        self.crossings = 0
        self.pub = self.create_publisher(Header, topics.CROSSINGS, qos.data_qos())
        self.pub_status = self.create_publisher(
            Int64MultiArray, topics.PHOTOGATE_STATUS, qos.status_qos(lease))
        self._queue: list[tuple[int, Header]] = []
        self.sent = [0] * n
        # With an analyzer, its word on a loss is the one that counts: its stop must be in
        # before this gate's progress passes the lost clock, live as in playback.
        self.watcher = None if self.with_analyzer else Watcher(
            self, self.names, me=None, lease=lease, loss_timeout=loss_timeout,
            done=self.clocks.done, spoke=self.clocks.spoke)
        if self.with_analyzer:
            self.create_subscription(String, topics.EVENTS, self.on_event, qos.data_qos())
        for k, name in enumerate(self.names):
            self.create_subscription(Float64MultiArray, topics.motion(name), self._motion_cb(k),
                                     qos.data_qos())
            events = None if self.watcher is None else SubscriptionEventCallbacks(
                liveliness=self.watcher.liveliness(k))
            self.create_subscription(
                Int64MultiArray, topics.lockstep(name), self._status_cb(k),
                qos.status_qos(lease), raw=True, event_callbacks=events)
        self.done = False
        self._next_report = 0.0
        self._last_report = 0.0
        self._reported_mark = -math.inf

    def _motion_cb(self, k: int):  # noqa: ANN202
        def cb(msg: Float64MultiArray) -> None:
            arcs = convert.motion_from(msg)
            for t in rising_crossings(arcs, self.gate):
                self._emit(k, t)
            self.clocks.on_motion(k, arcs[-1][1] if arcs else None)

        return cb

    def _emit(self, k: int, t: float) -> None:
        if self.sigma > 0.0:
            t += self.sigma * float(self.rngs[k].standard_normal())
        if self.resolution > 0.0:
            t = math.floor(t / self.resolution) * self.resolution
        self._queue.append((k, convert.crossing_msg(max(0, convert.ns_round(t)), self.names[k])))

    def _status_cb(self, k: int):  # noqa: ANN202
        n = len(self.names)

        def cb(raw: bytes) -> None:
            self.clocks.on_status(k, cdr.parse_status(raw, n))

        return cb

    def on_event(self, msg: String) -> None:
        try:
            event = json.loads(msg.data)
            k = self.names.index(event["clock"])
        except (ValueError, KeyError, TypeError):
            return  # the analyzer refuses strangers; the gate only needs its own verdicts
        if event.get("event") == "lost":
            self.clocks.lose(k)

    def watch_peers(self, executor) -> None:  # noqa: ANN001
        if self.watcher is None:
            return
        for v in self.watcher.check(lambda: [executor.spin_once(timeout_sec=0.0)
                                             for _ in range(64)]):
            self.get_logger().warning(f"lost {v.why}")
            self.clocks.lose(v.peer)

    def flush(self) -> None:
        if self._queue and (not self.with_analyzer or self.pub.get_subscription_count() > 0):
            for k, msg in self._queue:
                self.pub.publish(msg)
                self.sent[k] += 1
            self.crossings += len(self._queue)
            self._queue.clear()

    def finished(self) -> bool:
        """Every clock has finished (or died) and all its motion has been seen."""
        return self.clocks.finished() and not self._queue

    def moved(self) -> bool:
        """The mark has moved on since the last report."""
        return self.clocks.watermark(until_motion=True) > self._reported_mark

    def report(self, final: bool = False) -> None:
        """Progress for the analyzer's flow control: sim time fully processed, crossings."""
        # A stopped clock still counts until its last announced motion is processed.
        mark = self.clocks.watermark(until_motion=True)
        self._reported_mark = mark
        state = ClockState.DONE if final else ClockState.RUNNING
        self.pub_status.publish(convert.gate_status_msg(
            GateStatus(state, self.crossings, convert.ns_ceil(mark), tuple(self.sent))))


def loop(node: PhotogateNode, executor) -> int:  # noqa: ANN001
    while not node.finished():
        spin(executor, node, 0.05)
        node.watch_peers(executor)
        node.flush()
        now = time.monotonic()
        # The analyzer's acks follow this progress, and the clocks the acks: a new mark
        # goes out at once (at most every 5 ms), else ~20 times a second.
        if now >= node._next_report or (now >= node._last_report + 0.005 and node.moved()):
            node.report()
            node._last_report = now
            node._next_report = now + 0.05
    node.flush()
    node.report(final=True)
    flush_publishers((node.pub, node.pub_status))
    return 0


def main() -> None:
    run_node(PhotogateNode, loop)


if __name__ == "__main__":
    main()
