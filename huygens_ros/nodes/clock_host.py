"""`ros2 run huygens_ros clock_host clock_1 .. clock_K`: several clock nodes in one process.

ROS 2's composition: each clock is still its own node (its name, its parameters, its
publishers on the wire: every impact, status, motion and /clock tick goes out as before,
for the recorder and any outside listener).  What the process shares is the way in.
rclpy has no intra-process path, so the host hands each clock's impacts and statuses to
the other clocks of the process itself, and reads the wire once for all of them: one
subscription per topic of the clocks of other processes (none when every clock is
here), one watch on their liveliness, one ack.  Clocks of one process cannot die apart,
so they do not watch each other.

A host that holds every clock of the run steps them as one wall in the core's event order
(sim/subwall.py): no protocol among them, flow control and pacing as for each clock.
A host of some of them steps each by the lockstep protocol, handing each the others'
current status between the passes (a snapshot costs nothing in process), which is what
the protocol asks of the wire only when a peer waits.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from std_msgs.msg import Header, Int64, Int64MultiArray

from huygens_ros.errors import ForeignMessageError, ParameterError
from huygens_ros.nodes.clock import ClockNode, Placement
from huygens_ros.nodes.common import drain, error_line, flush_publishers, run_node, spin
from huygens_ros.nodes.watch import Watcher, foreign, went_back
from huygens_ros.ros import cdr, qos, topics
from huygens_ros.sim.lockstep import ClockState, Kick, Status
from huygens_ros.sim.subwall import SubWall
from huygens_ros.sim.subwall_c import CompiledSubWall, sub_wall

HOST_PREFIX = "clock_host_"
SPIN_EVERY = 0.005  # s of wall time: a sub-wall free to run looks for callbacks this often


def host_name(clocks: Sequence[str]) -> str:
    """The host's own node (and process) name: after its first clock."""
    return HOST_PREFIX + clocks[0].rpartition("_")[2]


def parse_args(argv: Sequence[str]) -> tuple[list[str], int]:
    """The clocks this process hosts and the run's clock processes, from its non-ROS
    arguments: `[--processes P] clock_3 clock_4 ...` (P: every clock process of the run,
    this one included; without it every clock not here is taken to run alone)."""
    rest = list(argv)
    processes = 0
    if rest[:1] == ["--processes"]:
        if len(rest) < 2 or not rest[1].isdigit() or int(rest[1]) < 1:
            raise ParameterError("clock_host --processes", " ".join(rest[1:2]),
                                 "an integer >= 1")
        processes, rest = int(rest[1]), rest[2:]
    if not rest:
        raise ParameterError("clock_host arguments", "", "the names of the clocks to host")
    for name in rest:
        prefix, _, num = name.rpartition("_")
        if prefix != "clock" or not num.isdigit() or int(num) < 1:
            raise ParameterError("clock_host argument", name, "clock_1, clock_2, ...")
    if len(set(rest)) != len(rest):
        raise ParameterError("clock_host arguments", " ".join(rest), "each clock once")
    return rest, processes


class ClockHost(Node):
    """The host: its clocks, and the one reader of the wire for all of them."""

    def __init__(self, clocks: Sequence[str], *, processes: int) -> None:
        super().__init__(host_name(clocks))
        self.clocks: list[ClockNode] = []
        try:
            placement = Placement(hosted=True, processes=processes, local=len(clocks))
            for name in clocks:
                self.clocks.append(ClockNode(name, placement=placement))
        except BaseException:
            for c in self.clocks:
                c.destroy_node()
            raise
        first = self.clocks[0]
        self.run_nodes = [c.get_name() for c in self.clocks]  # for the run's config check
        self.names = first.names
        n = len(self.names)
        if any(c.me >= n for c in self.clocks):
            raise ParameterError("clock_host arguments", " ".join(clocks), f"clocks of {n}")
        self.here = {c.me: c for c in self.clocks}
        for c in self.clocks:
            for j in self.here:
                c.proc.local[j] = True
        self.quiet = first.quiet
        self.startup_timeout = first.startup_timeout
        self.last_stamp = [-1] * n
        self.refused: str | None = None
        self.callbacks = 0
        # The latest state of each clock here, and which of them each has been handed.
        self._local = sorted(self.here)
        self._latest: list[Status | None] = [None] * n
        self._given: dict[int, list[Status | None]] = {j: [None] * n for j in self.here}
        self._waiters: dict[int, set[int]] = {}  # clock here -> the clocks waiting on it
        self._touched: set[int] = set()
        self._stale: set[int] = set()  # clocks whose latest state misses impacts they heard
        self._worked_at = -1
        self.remote = [j for j in range(n) if j not in self.here]
        self.subwall: SubWall | CompiledSubWall | None = None  # every clock here: see start
        self._by_index: list[ClockNode] = []
        self.watcher = Watcher(self, self.names, me=None, lease=first.lease,
                               loss_timeout=first.loss_timeout, done=self._peer_done,
                               spoke=self._peer_spoke)
        data, status = qos.data_qos(), qos.status_qos(first.lease)
        if self.remote:
            self.create_subscription(Header, topics.IMPACTS, self.on_impact, data, raw=True)
        for j in self.remote:
            self.create_subscription(
                Int64MultiArray, topics.lockstep(self.names[j]), self._status_cb(j), status,
                raw=True, event_callbacks=SubscriptionEventCallbacks(
                    liveliness=self.watcher.liveliness(j)))
        if first.with_analyzer:
            self.create_subscription(Int64, topics.ACK, self.on_ack, qos.latched_qos())

    # -- the wire, read once for every clock here ----------------------------------------
    def on_impact(self, raw: bytes) -> None:
        self.callbacks += 1
        name, stamp = cdr.parse_header(raw)
        if name not in self.names:
            self._refuse(f"frame_id '{name}' is not a clock of this run")
            return
        j = self.names.index(name)
        if j in self.here:
            return  # ours: handed over in process already
        if stamp < self.last_stamp[j]:
            self._refuse(went_back(name, stamp, self.last_stamp[j]))
            return
        self.last_stamp[j] = stamp
        if self.clocks[0].proc.gone[j]:
            self.watcher.alive(j, "an impact of it arrived after the loss")
        for c in self.clocks:
            c.proc.on_impact(j, stamp)
        self._stale.update(self.here)

    def _refuse(self, what: str) -> None:
        if self.refused is None:
            self.refused = foreign(self, topics.IMPACTS, what)

    def _status_cb(self, j: int):  # noqa: ANN202
        n = len(self.names)

        def cb(raw: bytes) -> None:
            self.callbacks += 1
            if self.clocks[0].proc.gone[j]:
                self.watcher.alive(j, "a status of it arrived after the loss")
            s = cdr.parse_status(raw, n)
            for c in self.clocks:
                c.proc.on_status(s)

        return cb

    def on_ack(self, msg: Int64) -> None:
        self.callbacks += 1
        for c in self.clocks:
            c.ack = msg.data / 1e9

    def _peer_done(self, j: int) -> bool:
        s = self.clocks[0].proc.status[j]
        return s is not None and s.state == ClockState.DONE

    def _peer_spoke(self, j: int) -> bool:
        return self.clocks[0].proc.status[j] is not None

    def watch_peers(self, executor) -> None:  # noqa: ANN001
        """As a lone clock does (see peers), once for all of them."""
        for v in self.watcher.check(lambda: drain(executor, lambda: self.callbacks)):
            t = self.clocks[0].proc.pendulum.t
            self.get_logger().warning(f"lost {v.why} at t = {t:.3f} s: running on without it")
            for c in self.clocks:
                c.proc.on_lost(v.peer)

    # -- in process ------------------------------------------------------------------------
    def _hand_over(self, sender: ClockNode, kicks: list[Kick]) -> None:
        """Its kicks to every other clock here, and its state to whichever it changed for."""
        me = sender.me
        if kicks:
            first = kicks[0].stamp / 1e9
            for c in self.clocks:
                if c is not sender:
                    proc = c.proc
                    for k in kicks:
                        proc.on_impact(me, k.stamp)
                    self._stale.add(c.me)
                    # A clock stopped for another's word moves on this knock only if it
                    # comes before the event it stopped at.
                    if proc.waiting_on < 0 or first + proc.delay[me] <= proc.waiting_at:
                        self._touched.add(c.me)
        self._snapshot(sender)

    def _snapshot(self, sender: ClockNode) -> None:
        me = sender.me
        self._stale.discard(me)
        state = sender.proc.make_status()
        if state != self._latest[me]:
            self._latest[me] = state
            # Only a clock that stopped for this one's word can move on it: its check
            # reads nothing else that changed (the quiet rule covers the rest).
            waiting = self._waiters.pop(me, None)
            if waiting:
                self._touched.update(waiting)

    def _catch_up(self, c: ClockNode) -> None:
        """Hand `c` the present state of every other clock here that it has not had: a
        snapshot is what a status on the wire would carry, at no cost in process."""
        me = c.me
        if self._stale:
            for j in list(self._stale):
                if j != me:
                    self._snapshot(self.here[j])  # it has heard impacts since its last one
        given, latest, on_status = self._given[me], self._latest, c.proc.on_status
        for j in self._local:
            state = latest[j]
            if j != me and given[j] is not state and state is not None:
                on_status(state)
                given[j] = state

    def _step(self, c: ClockNode, wall_start: float, quiet: bool) -> None:
        self._catch_up(c)
        kicks, _status = c.work(c.horizon(wall_start), quiet=quiet)
        self._hand_over(c, kicks)
        w = c.proc.waiting_on
        if w in self.here:
            self._waiters.setdefault(w, set()).add(c.me)

    def work(self, wall_start: float, *, quiet: bool) -> None:
        """Step the clocks until none can move without word from outside the process.

        Only a clock that something new has reached is stepped again: its own inputs, or
        the state of a clock here.  `quiet`: nothing came from the wire for a while."""
        if quiet or self.callbacks != self._worked_at:
            self._touched.update(self.here)  # the wire (or the quiet rule) reached them all
        self._worked_at = self.callbacks
        while self._touched:
            for j in sorted(self._touched):
                self._touched.discard(j)
                c = self.here[j]
                if c.proc.done:
                    continue
                self._step(c, wall_start, quiet)
            quiet = False

    # -- every clock here: one wall ----------------------------------------------------------
    def start(self) -> None:
        """Every clock has spoken: with all of the run's here, they run as one wall."""
        if not self.remote:
            self.subwall = sub_wall([c.proc for c in self.clocks])
            self._by_index = [self.here[j] for j in range(len(self.names))]

    def work_wall(self, wall_start: float, *, quiet: bool) -> bool:
        """About a period of the wall (a kick per clock), published clock by clock;
        True if more could be taken at once (flow control and pacing allow it)."""
        assert self.subwall is not None
        horizon = min(c.horizon(wall_start) for c in self.clocks)
        sent = self.subwall.step(horizon=horizon, kicks=len(self.clocks), quiet=quiet)
        for c, s in zip(self._by_index, sent, strict=True):
            if s.moved or s.status is not None:
                c.send(s.kicks, s.motion, s.status)
        return not self.subwall.done and self.subwall.blocked_at() <= horizon

    @property
    def done(self) -> bool:
        return all(c.proc.done for c in self.clocks)

    def listeners_ready(self) -> bool:
        return all(c.listeners_ready() for c in self.clocks)

    def on_shutdown(self) -> None:
        pubs = [p for c in self.clocks
                for p in (c.pub_impact, c.pub_status, c.pub_motion, c.pub_clock)]
        flush_publishers(pubs)
        for c in self.clocks:
            c.destroy_node()
        self.clocks.clear()


def loop(host: ClockHost, executor) -> int:  # noqa: ANN001
    for c in host.clocks:
        executor.add_node(c)  # their parameter services answer as a lone clock's do
    deadline = time.monotonic() + host.startup_timeout
    log = host.get_logger()
    while not host.listeners_ready():
        spin(executor, host, 0.01)
        if time.monotonic() > deadline:
            log.error("listeners did not appear: " + ", ".join(
                f"{p.topic_name} has {p.get_subscription_count()}/{k}"
                for c in host.clocks for p, k in c.expected.items()
                if p.get_subscription_count() < k))
            return 3
    for c in host.clocks:
        c.publish_status(c.proc.make_status())
        host._hand_over(c, [])
    for c in host.clocks:
        host._catch_up(c)
    while not all(c.proc.ready for c in host.clocks):
        spin(executor, host, 0.01)
        for c in host.clocks:
            c.refresh_status(time.monotonic())
        if time.monotonic() > deadline:
            proc = host.clocks[0].proc
            missing = [host.names[j] for j in host.remote if proc.status[j] is None]
            log.error(f"peers never spoke: {', '.join(missing)}")
            return 3
    host.start()
    wall_start = time.monotonic()
    log.info(f"{', '.join(host.names[c.me] for c in host.clocks)} running")
    for c in host.clocks:
        c.get_logger().info(f"{host.names[c.me]} running: omega = {c.params.omega:.6g} rad/s")
    paced = host.clocks[0].rate > 0.0
    quiet = False
    next_spin = 0.0
    while not host.done:
        before = host.callbacks
        host.watch_peers(executor)
        if host.refused is not None:
            raise ForeignMessageError(host.refused)
        if host.subwall is not None and host.work_wall(wall_start, quiet=quiet):
            quiet = False
            now = time.monotonic()
            if now >= next_spin:
                # An ack or a service call, if one waits: not after every step, since on a
                # busy machine even an empty spin may cost the process its time slice.
                spin(executor, host, 0.0)
                next_spin = now + SPIN_EVERY
            continue
        if host.subwall is None:
            host.work(wall_start, quiet=quiet)
        if host.done:
            break
        spin(executor, host, host.quiet if not quiet or paced else 0.05)
        quiet = host.callbacks == before
        if quiet:
            for c in host.clocks:
                c.refresh_status(time.monotonic())
    # It ran on without a peer that was alive: not the exact model's run (as a clock's 4).
    return 4 if host.watcher.revived() else 0


def main() -> None:
    try:
        names, processes = parse_args(rclpy.utilities.remove_ros_args(sys.argv)[1:])
    except ParameterError as e:
        error_line(f"[clock_host] error: {e}")
        sys.exit(2)
    run_node(lambda: ClockHost(names, processes=processes), loop)


if __name__ == "__main__":
    main()
