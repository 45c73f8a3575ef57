"""`ros2 run huygens_ros clock`: one pendulum clock, its escapement knocking on the wall."""

from __future__ import annotations

import math
import time

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Header, Int64, Int64MultiArray

from huygens_ros.errors import ForeignMessageError, ParameterError
from huygens_ros.nodes.common import (
    clock_names,
    flush_publishers,
    index_of,
    param,
    require,
    run_node,
    spin,
)
from huygens_ros.nodes.watch import Watcher, foreign, publish_identity, went_back
from huygens_ros.ros import cdr, convert, qos, topics
from huygens_ros.ros.peers import LOSS_TIMEOUT
from huygens_ros.sim.lockstep import ClockProcess, ClockState, check_delays
from huygens_ros.sim.params import SOUND_SPEED_ALUMINIUM, ClockParams
from huygens_ros.sim.pendulum import INF


class ClockNode(Node):
    def __init__(self) -> None:
        super().__init__("clock")
        n = int(param(self, "clocks", 2))
        require("clocks", n, n >= 2, "an integer >= 2")
        self.names = clock_names(n)
        self.me = index_of(self.get_name(), n)
        amplitude = float(param(self, "amplitude", 0.0))
        self.params = ClockParams(
            omega=param(self, "omega", 4.48799),
            mu=param(self, "mu", 2.54e-3),
            h=param(self, "h", 0.032),
            initial_phase=param(self, "initial_phase", 0.0),
            amplitude=amplitude if amplitude > 0.0 else None,
            noise=param(self, "noise", 0.0),
            stop_at_period=param(self, "stop_at_period", 0),
            stop_mode=param(self, "stop_mode", "hold"),
        )
        alpha = float(param(self, "alpha", 7e-4))
        coupling = list(param(self, "coupling", [0.0]))
        positions = list(param(self, "positions", [0.0]))
        sound = float(param(self, "sound_speed", SOUND_SPEED_ALUMINIUM))
        seed = int(param(self, "seed", 0))
        self.periods = int(param(self, "periods", 0))
        reference = float(param(self, "reference_period", 0.0))
        self.rate = float(param(self, "rate", 0.0))
        self.lead = float(param(self, "flow_lead", 100.0))
        lease = float(param(self, "peer_lease", 1.0))
        loss_timeout = float(param(self, "loss_timeout", LOSS_TIMEOUT))
        self.startup_timeout = float(param(self, "startup_timeout", 30.0))
        self.quiet = float(param(self, "quiet_time", 0.002))
        implicit = bool(param(self, "impact_promises", True))
        motion_every = int(param(self, "motion_every", 8))
        require("motion_every", motion_every, motion_every >= 1, "an integer >= 1 (kicks)")
        with_photogate = bool(param(self, "with_photogate", False))
        with_analyzer = bool(param(self, "with_analyzer", False))

        require("alpha", alpha, math.isfinite(alpha), "a finite number")
        require("seed", seed, seed >= 0, "an integer >= 0")
        require("periods", self.periods, self.periods >= 0, "an integer >= 0 (0 = run on)")
        require("rate", self.rate, self.rate >= 0.0, ">= 0 (0 = as fast as possible)")
        require("peer_lease", lease, lease > 0.0, "> 0 s")
        require("loss_timeout", loss_timeout, loss_timeout > 0.0, "> 0 s")
        require("quiet_time", self.quiet, 0.0 < self.quiet <= 1.0, "in (0, 1] s")
        require("sound_speed", sound, sound > 0.0, "> 0 m/s")
        if coupling != [0.0]:
            if len(coupling) != n * n or not all(math.isfinite(a) for a in coupling):
                raise ParameterError("coupling", coupling, f"{n * n} finite numbers (row-major)")
            row = coupling[self.me * n : (self.me + 1) * n]
        else:
            row = [0.0 if j == self.me else alpha for j in range(n)]
        if positions == [0.0]:
            positions = [0.0] * n
        if len(positions) != n or not all(math.isfinite(x) for x in positions):
            raise ParameterError("positions", positions, f"{n} finite positions on the wall (m)")
        delay = [[abs(a - b) / sound for b in positions] for a in positions]
        check_delays(delay)
        if self.periods and reference <= 0.0:
            reference = self.params.period if self.me == 0 else 0.0
        self.proc = ClockProcess(
            self.me, n, self.params, alpha=row, delay=delay[self.me], seed=seed,
            periods=self.periods, reference_period=reference, motion_every=motion_every,
            wall_delay=delay if implicit else None,
        )

        me = self.names[self.me]
        self.pub_identity = publish_identity(self, me)
        self.watcher = Watcher(self, self.names, me=self.me, lease=lease,
                               loss_timeout=loss_timeout, done=self._peer_done)
        self.last_stamp = [-1] * n
        self.refused: str | None = None  # a stranger's message, refused
        data, status = qos.data_qos(), qos.status_qos(lease)
        self.pub_impact = self.create_publisher(Header, topics.IMPACTS, data)
        self.pub_status = self.create_publisher(Int64MultiArray, topics.lockstep(me), status)
        self.pub_motion = self.create_publisher(Float64MultiArray, topics.motion(me), data)
        self.pub_clock = self.create_publisher(Clock, topics.CLOCK, qos.clock_qos())
        # Who must be listening before the first kick, or it would be lost (volatile QoS).
        a, g = int(with_analyzer), int(with_photogate)
        self.expected = {
            self.pub_impact: n - 1 + a, self.pub_status: n - 1 + g + a,
            self.pub_motion: g + a, self.pub_clock: a,
        }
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
        self.ack = -INF if with_analyzer else INF
        if with_analyzer:
            self.create_subscription(Int64, topics.ACK, self.on_ack, qos.latched_qos())
        self.kicks_sent = 0
        self.motion_sent = 0
        self.callbacks = 0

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
        if self.proc.gone[j]:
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
            if self.proc.gone[j]:
                self.watcher.alive(j, "a status of it arrived after the loss")
            self.proc.on_status(cdr.parse_status(raw, n))

        return cb

    def _peer_done(self, j: int) -> bool:
        s = self.proc.status[j]
        return s is not None and s.state == ClockState.DONE

    def watch_peers(self, executor) -> None:  # noqa: ANN001
        """Run on without a peer only once it is known dead (see peers)."""
        def drain() -> None:
            for _ in range(100000):
                before = self.callbacks
                executor.spin_once(timeout_sec=0.0)
                if self.callbacks == before:
                    return

        for v in self.watcher.check(drain):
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

    def work(self, horizon: float, *, quiet: bool = False) -> None:
        self.proc.horizon = horizon
        kicks, motion, status = self.proc.step(quiet=quiet)
        me = self.names[self.me]
        # The peers wait for the impact and the status; the rest is off their critical path.
        for k in kicks:
            self.pub_impact.publish(convert.impact_msg(k.stamp, me))
        if status is not None:
            self.pub_status.publish(convert.status_msg(status))
        for k in kicks:
            if k.leader:
                self.pub_clock.publish(convert.clock_msg(k.stamp))
        for arcs in motion:
            self.pub_motion.publish(convert.motion_msg(arcs))
        self.kicks_sent += len(kicks)
        self.motion_sent += len(motion)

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
    node.pub_status.publish(convert.status_msg(node.proc.make_status()))
    while not node.proc.ready:
        spin(executor, node, 0.01)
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
    return 0


def main() -> None:
    run_node(ClockNode, loop)


if __name__ == "__main__":
    main()
