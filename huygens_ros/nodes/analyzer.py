"""`ros2 run huygens_ros analyzer`: periods, delay, locking, theory, and the bag.

It listens to every topic of the graph with raw subscriptions: the bytes go to the bag
untouched (so a bag holds exactly what was on the wire) and only the stamps the analysis
needs are read from them.  Its own outputs are recorded as it publishes them.  Log
times are simulated time, so a bag replays the run, not the machine's timing.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from rclpy.event_handler import (
    PublisherEventCallbacks,
    SubscriptionEventCallbacks,
    UnsupportedEventTypeError,
)
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import (
    Bool,
    Float64,
    Float64MultiArray,
    Header,
    Int64,
    Int64MultiArray,
    String,
)

from huygens_ros.errors import ForeignMessageError
from huygens_ros.lab.analysis import Analyzer
from huygens_ros.lab.sequencer import CROSSING, Sequencer
from huygens_ros.nodes.common import (
    RawTaps,
    clock_names,
    declare_parameters,
    flush_publishers,
    run_node,
    spin,
)
from huygens_ros.nodes.watch import Watcher, foreign, went_back
from huygens_ros.ros import convert, parameters, topics
from huygens_ros.ros.peers import Verdict
from huygens_ros.sim.lockstep import DONE, RETIRED, RUNNING, Status

NOT_EXACT = 4  # exit code: the run ended, but it is not the exact model's (see "reason")


class AnalyzerNode(Node):
    def __init__(self) -> None:
        super().__init__("analyzer")
        values = declare_parameters(self, parameters.ANALYZER)
        n = values.integer("clocks")
        self.names = clock_names(n)
        self.window = values.integer("window")
        self.record = values.text("record")
        self.summary_path = values.text("summary_file")
        self.with_photogate = values.flag("with_photogate")
        # Live, a slow photogate must hold the clocks back; in playback its statuses are
        # only as dense as they were recorded, and the player is the only producer.
        self.photogate_paces = values.flag("photogate_paces")
        lease = values.number("peer_lease")
        loss_timeout = values.number("loss_timeout")
        self.lead = values.number("flow_lead")
        self.run_info = values.text("run_info")
        predictions = parameters.json_object(values.text("predictions")) or {}
        # Playback: the messages the player will send, topic by topic ({} when live).
        self.expect = parameters.json_object(values.text("expect_counts")) or {}
        # In playback the bag's /rig/events say who was lost, where: the player's writers
        # are not the clocks, and their silence means nothing.
        self.playback = bool(self.expect)
        self.analysis = Analyzer(self.names, window=self.window, predictions=predictions)
        self.bag = None
        self.counts: dict[str, int] = {}
        self.types = topics.graph_topics(self.names)
        self.deterministic = topics.deterministic_topics(self.names)
        if self.record:
            self._open_bag(lease)

        data, status = topics.data_qos(), topics.status_qos(lease)
        self.pubs = {
            topics.LOCKED: self.create_publisher(Bool, topics.LOCKED, topics.latched_qos()),
            topics.SUMMARY: self.create_publisher(String, topics.SUMMARY, topics.latched_qos()),
            topics.ACK: self.create_publisher(Int64, topics.ACK, topics.latched_qos()),
            topics.EVENTS: self.create_publisher(String, topics.EVENTS, data),
        }
        # Per-period outputs go on the wire only while someone listens (as image_transport
        # does; the matched event says when): three publishes a period are a sixth of the
        # analyzer's time in playback.  The bag and the summary count every one.
        self.listeners: dict[str, int] = {}
        for name in self.names:
            self._lazy_publisher(topics.period(name), data)
            if name != self.names[0]:
                self._lazy_publisher(topics.delay(name), data)
        self.status: list[Status | None] = [None] * n
        self.lost = [False] * n
        self.untrusted: list[str] = []  # why the run is not the exact model's, in order
        self.revived = False
        self.last_impact = [-1] * n  # ns
        self.released = [-1] * n  # ns: the latest crossing handed to the analysis
        self.watcher = None if self.playback else Watcher(
            self, self.names, me=None, lease=lease, loss_timeout=loss_timeout,
            done=self._done, on_revived=self._revived)
        self.impacts = [0] * n
        self.motion = [0] * n
        self.motion_t = [0.0] * n
        self.crossings = 0
        self.gate: list[int] | None = None
        self.clock_ns = 0
        self.latest_ns = 0  # the latest log time of anything received

        # Everything is read in batches; only events (liveliness, matching) take the executor.
        self.taps = RawTaps(self)
        self.taps.add(Header, topics.IMPACTS, self.on_impact, data)
        self.taps.add(Header, topics.CROSSINGS, self.on_crossing, data)
        self.taps.add(Clock, topics.CLOCK, self.on_clock, topics.clock_qos())
        for k, name in enumerate(self.names):
            events = None if self.watcher is None else SubscriptionEventCallbacks(
                liveliness=self.watcher.liveliness(k))
            self.taps.add(Int64MultiArray, topics.lockstep(name), self._status_cb(k), status,
                          events=events)
            self.taps.add(Float64MultiArray, topics.motion(name), self._motion_cb(k), data)
        if self.playback:
            self.taps.add(String, topics.EVENTS, self.on_event, data)
        # The gate's progress releases crossings, so a stop that came before it (a status
        # already here) must be in the sequencer first.
        self.taps.add(Int64MultiArray, topics.PHOTOGATE_STATUS, self.on_gate, status, last=True)
        self.order = Sequencer(n, gated=self.with_photogate)
        self.acked = -math.inf
        self._moved = True  # motion or photogate progress since the last tick
        self.reported = False
        self.started = time.monotonic()
        self._next_progress = self.started + 2.0

    # -- recording --------------------------------------------------------------------------
    def _open_bag(self, lease: float) -> None:
        from huygens_ros.bag.writer import BagWriter

        info = json.loads(self.run_info)
        self.bag = BagWriter(Path(self.record), metadata=info)
        for topic, msgtype in self.types.items():
            self.bag.add_topic(topic, msgtype, qos=topics.qos_record(topic, lease))

    def _write(self, topic: str, t_ns: int, raw: bytes) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if t_ns > self.latest_ns:
            self.latest_ns = t_ns
            self._moved = True
        if self.bag is not None:
            self.bag.write(topic, t_ns, raw)

    def _lazy_publisher(self, topic: str, qos: object) -> None:
        def matched(info) -> None:  # noqa: ANN001
            self.listeners[topic] = info.current_count

        try:
            pub = self.create_publisher(Float64, topic, qos, event_callbacks=(
                PublisherEventCallbacks(matched=matched)))
            self.listeners[topic] = pub.get_subscription_count()
        except UnsupportedEventTypeError:  # an rmw without matched events: always publish
            pub = self.create_publisher(Float64, topic, qos)
        self.pubs[topic] = pub

    def _publish(self, topic: str, msg: object, t_ns: int) -> None:
        if self.listeners.get(topic, 1):
            self.pubs[topic].publish(msg)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if self.bag is not None:
            self.bag.write(topic, t_ns, serialize_message(msg))

    # -- inputs -----------------------------------------------------------------------------
    def _sender(self, topic: str, name: str, stamp: int, last: list[int]) -> int:
        """Which clock a stamped message is of; a stranger's is refused, not analysed.

        `last[k]`: no message of clock k stamped earlier can still come from the run.
        """
        if name not in self.names:
            raise ForeignMessageError(
                foreign(self, topic, f"frame_id '{name}' is not a clock of this run"))
        k = self.names.index(name)
        if stamp < last[k]:
            raise ForeignMessageError(foreign(self, topic, went_back(name, stamp, last[k])))
        return k

    def on_impact(self, raw: bytes) -> None:
        name, stamp = convert.parse_header_cdr(raw)
        k = self._sender(topics.IMPACTS, name, stamp, self.last_impact)
        self.last_impact[k] = stamp  # a clock publishes its kicks in time order
        self._write(topics.IMPACTS, stamp, raw)
        self._heard(k, "an impact of it arrived after the loss")
        self.impacts[k] += 1
        self.analysis.add_impact(name, stamp / 1e9)

    def on_crossing(self, raw: bytes) -> None:
        name, stamp = convert.parse_header_cdr(raw)
        # The board's timing error may swap two crossings on the wire; the sequencer puts
        # them back in order.  One earlier than what it has already released, though, the
        # photogate said was no longer on its way.
        k = self._sender(topics.CROSSINGS, name, stamp, self.released)
        self._write(topics.CROSSINGS, stamp, raw)
        self.crossings += 1
        self.order.crossing(k, stamp / 1e9)
        self._advance()

    def _advance(self) -> None:
        for t, kind, k, how in self.order.ready():
            if kind == CROSSING:
                self.released[k] = max(self.released[k], convert.ns_round(t))
                self._emit(self.analysis.add_crossing(self.names[k], t))
            else:
                self._emit(self.analysis.clock_stopped(self.names[k], t, how=how))

    def _emit(self, outputs: list) -> None:  # noqa: ANN001
        for out in outputs:
            if out.kind == "locked":
                self._publish(topics.LOCKED, convert.bool_msg(out.value), convert.ns_round(out.t))
                continue
            topic = topics.period(out.clock) if out.kind == "period" else topics.delay(out.clock)
            if self.bag is None and not self.listeners.get(topic, 1):
                self.counts[topic] = self.counts.get(topic, 0) + 1  # no one to hear or keep it
                continue
            self._publish(topic, convert.float_msg(out.value), convert.ns_round(out.t))

    def on_clock(self, raw: bytes) -> None:
        self.clock_ns = convert.parse_clock_cdr(raw)
        self._write(topics.CLOCK, self.clock_ns, raw)

    def on_gate(self, raw: bytes) -> None:
        msg = deserialize_message(raw, Int64MultiArray)
        self.gate = list(msg.data)
        self._moved = True
        self._write(topics.PHOTOGATE_STATUS, int(self.gate[2]), raw)
        self.order.gate(self.gate[2] / 1e9, self.gate[3:], done=self.gate[0] == 2)
        self._advance()

    def _status_cb(self, k: int):  # noqa: ANN202
        n = len(self.names)

        def cb(raw: bytes) -> None:
            s = convert.parse_status_cdr(raw, n)
            self._heard(k, "a status of it arrived after the loss")
            before = self.status[k]
            self.status[k] = s
            self._write(topics.lockstep(self.names[k]), s.time, raw)
            if s.state == RETIRED and (before is None or before.state == RUNNING):
                self.order.stop(k, s.time / 1e9, "stopped")
                self._advance()

        return cb

    # -- trust: losses, and clocks that come back after one ------------------------------
    def _done(self, k: int) -> bool:
        s = self.status[k]
        return s is not None and s.state == DONE

    def _heard(self, k: int, how: str) -> None:
        if self.lost[k] and self.watcher is not None:
            self.watcher.alive(k, how)

    def watch_peers(self) -> None:
        if self.watcher is None:
            return
        for v in self.watcher.check(lambda: self.taps.take()):
            # Where its record ends: its last motion or impact, all of which are in (a
            # dead process sends nothing more, and the queues were emptied first).
            t = max(self.motion_t[v.peer], self.last_impact[v.peer] / 1e9)
            self._lose(v.peer, t, v.why)
            self._event({"event": "lost", "clock": self.names[v.peer], "t": t, "why": v.why},
                        t)

    def _lose(self, k: int, t: float, why: str) -> None:
        self.lost[k] = True
        self.untrusted.append(f"{self.names[k]} lost at t = {t:.3f} s: {why}")
        self.get_logger().warning(f"lost {self.names[k]} at t = {t:.3f} s ({why})")
        self.order.stop(k, t, "lost")
        self._advance()

    def _revived(self, v: Verdict) -> None:
        self.revived = True
        self.untrusted.append(v.why)
        self._event({"event": "revived", "clock": self.names[v.peer], "why": v.why},
                    max(self.motion_t))

    def _event(self, event: dict, t: float) -> None:
        # Logged just after t: a replay hands it over after everything stamped up to t.
        self._publish(topics.EVENTS, convert.string_msg(json.dumps(event)),
                      convert.ns_ceil(t) + 1)

    def on_event(self, raw: bytes) -> None:
        """Playback: the live analyzer's verdicts, at the same place in the stream."""
        msg = deserialize_message(raw, String)
        self.counts[topics.EVENTS] = self.counts.get(topics.EVENTS, 0) + 1
        try:
            event = json.loads(msg.data)
            k = self.names.index(event["clock"])
            kind, why = event["event"], str(event["why"])
        except (ValueError, KeyError, TypeError):
            raise ForeignMessageError(
                foreign(self, topics.EVENTS, f"not a rig event: {msg.data[:60]!r}")) from None
        if kind == "lost" and not self.lost[k]:
            self._lose(k, float(event["t"]), why)
        elif kind == "revived":
            self.revived = True
            self.untrusted.append(why)
            self.get_logger().error(f"{why}: this run is not exact")

    def _motion_cb(self, k: int):  # noqa: ANN202
        def cb(raw: bytes) -> None:
            self._heard(k, "its motion arrived after the loss")
            self.motion[k] += 1
            self.motion_t[k] = convert.parse_motion_end_cdr(raw)
            self._moved = True
            self._write(topics.motion(self.names[k]), convert.ns_ceil(self.motion_t[k]), raw)

        return cb

    # -- flow control, progress, the end ---------------------------------------------------
    def watermark(self) -> float:
        if self.expect:
            # Playback: the player sends in log-time order, whichever topics it plays (a
            # subset may have no motion or gate status to measure progress by).
            return self.latest_ns / 1e9
        live = [self.motion_t[k] for k, s in enumerate(self.status)
                if not self.lost[k] and (s is None or s.state == RUNNING)]
        mark = min(live) if live else max(self.motion_t)
        if self.with_photogate and self.photogate_paces:
            mark = min(mark, self.gate[2] / 1e9) if self.gate is not None else 0.0
        return mark

    def tick(self) -> None:
        now = time.monotonic()
        if now >= self._next_progress:
            self._next_progress = now + 2.0
            self.get_logger().info(self.progress(now))
        if not self._moved:
            return
        self._moved = False
        mark = self.watermark()
        if mark >= self.acked + self.lead / 4:
            self.acked = mark
            ns = convert.ns_ceil(mark)
            self._publish(topics.ACK, convert.int_msg(ns), ns)

    def progress(self, now: float) -> str:
        sim = max(self.motion_t)
        kicks = self.impacts[0]
        ratio = sim / max(now - self.started, 1e-9)
        d = self.analysis.last_delay
        delay = "n/a" if d is None else f"{d:+.3f}"
        return f"period {kicks}  t = {sim:.0f} s  sim/real = {ratio:.0f}x  delay = {delay} periods"

    def missing(self) -> dict[str, tuple[int, int]]:
        """Playback: topics still short of what the player said it would send (got, of)."""
        return {t: (self.counts.get(t, 0), n) for t, n in self.expect.items()
                if self.counts.get(t, 0) < n}

    def player_gone(self) -> bool:
        return all(self.count_publishers(t) == 0 for t in self.expect)

    def finished(self) -> bool:
        if self.missing():
            return False
        if self.expect:
            # Playback: all the player said it would send is here, so nothing can overtake
            # what the sequencer holds.  The statuses' own counts do not apply: they count
            # from the run's start, the playback perhaps from an offset or without a topic.
            self.order.gated = False
            self._advance()
            return True
        for k, s in enumerate(self.status):
            if self.lost[k]:
                continue
            if s is None or s.state != DONE:
                return False
            if self.impacts[k] < s.kicks or self.motion[k] < s.motion:
                return False
        if self.with_photogate:
            done = self.gate is not None and self.gate[0] == 2 and self.crossings >= self.gate[1]
            return done and self.order.pending == 0
        return True

    def finish(self, *, complete: bool = True) -> dict:
        """The summary: published, printed, written (atomically) where asked."""
        self.reported = True
        summary = self.analysis.summary()
        # complete False: interrupted before the run's end, or a lost clock came back (its
        # impacts after the loss were heard by no one).  exact False: some clock's events
        # were not all taken into account by the others; "reason" says which and why.
        summary["complete"] = complete and not self.revived
        summary["exact"] = not self.untrusted
        summary["reason"] = "; ".join(self.untrusted) or None
        summary["run"] = json.loads(self.run_info)
        # Protocol chatter (statuses, acks) depends on timing; the physics' topics do not.
        summary["messages"] = {t: c for t, c in sorted(self.counts.items())
                               if t in self.deterministic}
        text = json.dumps(summary, sort_keys=False)
        end_ns = convert.ns_ceil(max(self.motion_t))
        self._publish(topics.SUMMARY, convert.string_msg(text), end_ns)
        pretty = json.dumps(summary, indent=2)
        print(pretty, flush=True)
        targets = [Path(self.summary_path)] if self.summary_path else []
        if self.record:
            targets.append(Path(self.record) / "summary.json")
        for path in targets:
            tmp = path.with_suffix(path.suffix + ".tmp")
            tmp.write_text(pretty + "\n")
            tmp.replace(path)
        return summary

    def on_shutdown(self) -> None:
        # Ctrl-C: what was analysed so far is still reported, and the bag is finalised.
        if not self.reported:
            self.finish(complete=False)
        if self.bag is not None:
            self.bag.close()
            self.bag = None
        self.taps.destroy()


def loop(node: AnalyzerNode, executor) -> int:  # noqa: ANN001
    events_due = 0.0
    idle_since = None
    while not node.finished():
        got = node.taps.take()
        # Events (a lost clock, a new listener) come through the executor: when idle, or
        # every 10 ms when busy (an empty spin_once costs ~60 us here).  Neither waits
        # long for the other; flow control gives the analyzer 100 s of slack.
        now = time.monotonic()
        if not got or now >= events_due:
            spin(executor, node, 0.0 if got else 0.001)
            node.watch_peers()
            events_due = now + 0.01
        if not got:
            node.taps.wait(0.005)
            idle_since = idle_since or now
            if node.expect and now - idle_since > 3.0 and node.player_gone():
                # Never wait for ever on a playback that lost messages: say what is short.
                short = ", ".join(f"{t} {g} of {n}" for t, (g, n) in node.missing().items())
                node.get_logger().error(f"the player is gone with messages missing: {short}")
                node.finish(complete=False)
                return 1
        else:
            idle_since = None
        node.tick()
    node.taps.take()  # a tick that overtook the last status on the wire still counts
    summary = node.finish()
    flush_publishers(node.pubs.values(), seconds=1.0)
    if not summary["exact"]:
        node.get_logger().error(f"this run is not the exact model's: {summary['reason']}")
        return NOT_EXACT
    return 0


def main() -> None:
    run_node(AnalyzerNode, loop)


if __name__ == "__main__":
    main()
