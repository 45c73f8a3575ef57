"""`ros2 run huygens_ros clock`: one pendulum clock, its escapement knocking on the wall."""

from __future__ import annotations

import time
from dataclasses import dataclass

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Header, Int64, Int64MultiArray

from huygens_ros.errors import ForeignMessageError
from huygens_ros.nodes.common import (
    clock_names,
    declare_parameters,
    drain,
    flush_publishers,
    index_of,
    run_node,
    spin,
)
from huygens_ros.nodes.watch import Watcher, foreign, publish_identity, went_back
from huygens_ros.ros import cdr, convert, parameters, qos, topics
from huygens_ros.ros.clock_setup import clock_setup
from huygens_ros.ros.progress import REFRESH, Refresh
from huygens_ros.sim.lockstep import ClockProcess, ClockState, Kick, Status
from huygens_ros.sim.motion import Arc
from huygens_ros.sim.pendulum import INF


@dataclass(frozen=True)
class Placement:
    """Where a clock's peers run.  Alone (its own process), it reads the wire itself; in a
    host (composition, nodes/clock_host.py) the host reads it once for all its clocks and
    hands each the others' messages in process."""

    hosted: bool = False
    processes: int = 0  # clock processes in the run (0: unknown, every other clock alone)
    local: int = 1  # clocks in this process

    def other_processes(self, clocks: int) -> int:
        """Clock processes other than this one: each reads this clock's impacts once."""
        return self.processes - 1 if self.processes else clocks - self.local


class ClockNode(Node):
    def __init__(self, name: str = "clock", *, placement: Placement = Placement()) -> None:
        super().__init__(name)
        values = declare_parameters(self, parameters.CLOCK)
        n = values.integer("clocks")
        setup = clock_setup(values, index=index_of(self.get_name(), n))
        self.names = clock_names(n)
        self.me = setup.index
        self.params = setup.core
        self.periods = setup.periods
        self.rate = setup.rate
        self.lead = setup.flow_lead
        self.startup_timeout = setup.startup_timeout
        self.quiet = setup.quiet_time
        lease, loss_timeout = setup.peer_lease, setup.loss_timeout
        with_photogate, with_analyzer = setup.with_photogate, setup.with_analyzer
        self.proc = ClockProcess(
            self.me, n, self.params, alpha=setup.alpha, delay=setup.delay[self.me],
            seed=setup.seed, periods=self.periods, reference_period=setup.reference_period,
            motion_every=setup.motion_every,
            wall_delay=setup.delay if setup.impact_promises else None,
        )

        me = self.names[self.me]
        self.pub_identity = publish_identity(self, me)
        self.last_stamp = [-1] * n
        self.refused: str | None = None  # a stranger's message, refused
        self.lease, self.loss_timeout = lease, loss_timeout
        data, status = qos.data_qos(), qos.status_qos(lease)
        self.pub_impact = self.create_publisher(Header, topics.IMPACTS, data)
        self.pub_status = self.create_publisher(Int64MultiArray, topics.lockstep(me), status)
        self.pub_motion = self.create_publisher(Float64MultiArray, topics.motion(me), data)
        self.pub_clock = self.create_publisher(Clock, topics.CLOCK, qos.clock_qos())
        # Who must be listening before the first kick, or it would be lost (volatile QoS):
        # every other clock process (one reader each), the photogate, the analyzer, a scene.
        a, g, s = int(with_analyzer), int(with_photogate), int(setup.with_scene)
        others = placement.other_processes(n)
        self.expected = {
            self.pub_impact: others + a + s, self.pub_status: others + g + a + s,
            self.pub_motion: g + a + s, self.pub_clock: a,
        }
        self.with_analyzer = with_analyzer
        self.ack = -INF if with_analyzer else INF
        self.kicks_sent = 0
        self.motion_sent = 0
        self.callbacks = 0
        self.status_refresh = Refresh(REFRESH, now=time.monotonic())
        self.last_status: Status | None = None
        self.watcher: Watcher | None = None
        if not placement.hosted:
            self._subscribe(data, status)

    def _subscribe(self, data: QoSProfile, status: QoSProfile) -> None:
        """Alone in its process: the wire is the only way in."""
        self.watcher = Watcher(self, self.names, me=self.me, lease=self.lease,
                               loss_timeout=self.loss_timeout, done=self._peer_done,
                               spoke=self._peer_spoke)
        # Raw: the stamps are read straight from the CDR bytes (see ros/cdr.py), on the
        # critical path of every kick.
        self.create_subscription(Header, topics.IMPACTS, self.on_impact, data, raw=True)
        for j, name in enumerate(self.names):
            if j == self.me:
                continue
            self.create_subscription(
                Int64MultiArray, topics.lockstep(name), self._status_cb(j), status, raw=True,
                event_callbacks=SubscriptionEventCallbacks(
                    liveliness=self.watcher.liveliness(j)),
            )
        if self.with_analyzer:
            self.create_subscription(Int64, topics.ACK, self.on_ack, qos.latched_qos())

    # -- callbacks: only hand values to the protocol ----------------------------------------
    def on_impact(self, raw: bytes) -> None:
        self.callbacks += 1
        name, stamp = cdr.parse_header(raw)
        if name not in self.names:
            self._refuse(f"frame_id '{name}' is not a clock of this run")
            return
        j = self.names.index(name)
        if j == self.me:
            return  # our own, heard back
        if stamp < self.last_stamp[j]:
            self._refuse(went_back(name, stamp, self.last_stamp[j]))
            return
        self.last_stamp[j] = stamp
        if self.proc.gone[j] and self.watcher is not None:
            self.watcher.alive(j, "an impact of it arrived after the loss")
        self.proc.on_impact(j, stamp)

    def _refuse(self, what: str) -> None:
        # Raised by the loop, not here: the executor would print a traceback of its own.
        if self.refused is None:
            self.refused = foreign(self, topics.IMPACTS, what)

    def _status_cb(self, j: int):  # noqa: ANN202
        n = len(self.names)

        def cb(raw: bytes) -> None:
            self.callbacks += 1
            if self.proc.gone[j] and self.watcher is not None:
                self.watcher.alive(j, "a status of it arrived after the loss")
            self.proc.on_status(cdr.parse_status(raw, n))

        return cb

    def _peer_done(self, j: int) -> bool:
        s = self.proc.status[j]
        return s is not None and s.state == ClockState.DONE

    def _peer_spoke(self, j: int) -> bool:
        return self.proc.status[j] is not None

    def watch_peers(self, executor) -> None:  # noqa: ANN001
        """Run on without a peer only once it is known dead (see peers)."""
        assert self.watcher is not None  # a hosted clock's host watches for it

        for v in self.watcher.check(lambda: drain(executor, lambda: self.callbacks)):
            self.get_logger().warning(
                f"lost {v.why} at t = {self.proc.pendulum.t:.3f} s: running on without it")
            self.proc.on_lost(v.peer)

    def on_ack(self, msg: Int64) -> None:
        self.callbacks += 1
        self.ack = msg.data / 1e9

    # -- the work ---------------------------------------------------------------------------
    def listeners_ready(self) -> bool:
        return all(p.get_subscription_count() >= k for p, k in self.expected.items())

    def horizon(self, wall_start: float) -> float:
        h = self.ack + self.lead
        if self.rate > 0.0:
            h = min(h, (time.monotonic() - wall_start) * self.rate)
        return h

    def work(self, horizon: float, *, quiet: bool = False) -> tuple[list[Kick], Status | None]:
        """Take what is safe, publish it; returns the kicks and the status it sent."""
        self.proc.horizon = horizon
        kicks, motion, status = self.proc.step(quiet=quiet)
        self.send(kicks, motion, status)
        return kicks, status

    def send(self, kicks: list[Kick], motion: list[list[Arc]], status: Status | None) -> None:
        """Publish what a step of this clock's process produced."""
        me = self.names[self.me]
        # The peers wait for the impact and the status; the rest is off their critical path.
        for k in kicks:
            self.pub_impact.publish(convert.impact_msg(k.stamp, me))
        if status is not None:
            self.publish_status(status)
        for k in kicks:
            if k.leader:
                self.pub_clock.publish(convert.clock_msg(k.stamp))
        for arcs in motion:
            self.pub_motion.publish(convert.motion_msg(arcs))
        self.kicks_sent += len(kicks)
        self.motion_sent += len(motion)

    def publish_status(self, status: Status) -> None:
        self.pub_status.publish(convert.status_msg(status))
        self.last_status = status
        self.status_refresh.sent(time.monotonic())

    def refresh_status(self, now: float) -> None:
        """Quiet for a while: the last status sent, again, in case it was lost.  The one
        sent, not one made now: a compiled sub-wall leaves `proc` behind while it steps."""
        if self.last_status is not None and self.status_refresh.due(now):
            self.pub_status.publish(convert.status_msg(self.last_status))

    def on_shutdown(self) -> None:
        flush_publishers((self.pub_impact, self.pub_status, self.pub_motion, self.pub_clock))


def loop(node: ClockNode, executor) -> int:  # noqa: ANN001
    deadline = time.monotonic() + node.startup_timeout
    log = node.get_logger()
    while not node.listeners_ready():
        spin(executor, node, 0.01)
        if time.monotonic() > deadline:
            log.error("listeners did not appear: " + ", ".join(
                f"{p.topic_name} has {p.get_subscription_count()}/{k}"
                for p, k in node.expected.items() if p.get_subscription_count() < k))
            return 3
    node.publish_status(node.proc.make_status())
    while not node.proc.ready:
        spin(executor, node, 0.01)
        node.refresh_status(time.monotonic())
        if time.monotonic() > deadline:
            missing = [node.names[j] for j, s in enumerate(node.proc.status)
                       if s is None and j != node.me]
            log.error(f"peers never spoke: {', '.join(missing)}")
            return 3
    wall_start = time.monotonic()
    log.info(f"{node.names[node.me]} running: omega = {node.params.omega:.6g} rad/s")
    quiet = False
    while not node.proc.done:
        before = node.callbacks
        node.watch_peers(executor)
        if node.refused is not None:
            raise ForeignMessageError(node.refused)
        node.work(node.horizon(wall_start), quiet=quiet)
        if node.proc.done:
            break
        # A short wait first: a peer's impact usually frees the next kick by itself; only
        # if nothing comes does the status go out (see lockstep).
        spin(executor, node, node.quiet if not quiet or node.rate > 0.0 else 0.05)
        quiet = node.callbacks == before
        if quiet:
            node.refresh_status(time.monotonic())
    # It ran on without a peer that was alive: not the exact model's run (as the analyzer's 4).
    return 4 if node.watcher is not None and node.watcher.revived() else 0


def main() -> None:
    run_node(ClockNode, loop)


if __name__ == "__main__":
    main()
