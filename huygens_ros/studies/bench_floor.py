"""The graph's message floor: the same processes sending the graph's messages, no logic.

A real run's bag says what the graph carried per simulated period: every topic's count
and size.  The floor starts the same processes (the clock processes, a photogate, an
analyzer) on the same topics with the same types, QoS and readers, and has them send
that pattern with nothing computed: the clock processes send their impacts, statuses,
motion and /clock ticks period by period, each waiting for the others' impacts of the
period before (what lockstep needs at least) and for the analyzer's ack (flow control);
the photogate answers each motion message with its crossings and its statuses; the
analyzer takes everything from rcl as the real one does, writes it into a bag if the run
recorded, and acks as often as the run did.  It starts as the graph does: a volatile
reader drops what a writer sent before it matched that writer, so every process says it
has matched its writers (a status) and the clocks begin at the analyzer's first ack.
The real graph's rate against this one's is what its logic costs (`huygens-rig bench
graph`).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from huygens_ros.ros import topics

ROLE_HOST, ROLE_GATE, ROLE_ANALYZER = "host", "photogate", "analyzer"


@dataclass
class Pattern:
    """What a run carried: per topic, messages per period and bytes per message."""

    clocks: int
    periods: int
    period_ns: int
    hosts: list[list[int]]  # clock indices per clock process
    per_period: dict[str, float] = field(default_factory=dict)
    sizes: dict[str, int] = field(default_factory=dict)
    lead_periods: int = 70
    record: str = ""
    domain: int = 0

    def count(self, topic: str) -> int:
        return round(self.per_period.get(topic, 0.0) * self.periods)


def pattern_of(bag: Path, *, hosts: list[list[int]], lead: float, record: bool,
               tmp: Path) -> Pattern:
    """The pattern of a recorded run (its bag)."""
    from huygens_ros.bag.reader import open_bag

    b = open_bag(bag)
    info = b.metadata
    n, periods = int(info["clocks"]), int(info["periods"])
    sizes: dict[str, list[int]] = {}
    for topic, _type, _t, raw in b.messages(list(b.topics)):
        s = sizes.setdefault(topic, [0, 0])
        s[0] += len(raw)
        s[1] += 1
    period = _period(info)
    return Pattern(
        clocks=n, periods=periods, period_ns=int(period * 1e9), hosts=hosts,
        per_period={t: c / periods for t, (_, c) in sizes.items()},
        sizes={t: max(1, s // c) for t, (s, c) in sizes.items()},
        lead_periods=max(1, int(lead / period)),
        record=str(tmp / "floor_bag") if record else "")


def _period(info: dict[str, Any]) -> float:
    from huygens_ros.ros.clock_setup import clock_setup

    return clock_setup(info["config"]["clock_1"], index=0).core.period


class Spread:
    """`total` messages over `steps` steps, as evenly as whole messages allow (exactly
    `total` once every step is taken)."""

    def __init__(self, total: int, steps: int) -> None:
        self.total, self.steps, self.step = total, max(1, steps), 0

    def take(self) -> int:
        s = self.step
        self.step += 1
        return (s + 1) * self.total // self.steps - s * self.total // self.steps


# -- the processes --------------------------------------------------------------------------
def _ros(domain: int):  # noqa: ANN202
    import rclpy

    from huygens_ros.ros.env import ros_defaults

    ros_defaults()
    rclpy.init(domain_id=domain)
    return rclpy


def _wait(executor, cond: Callable[[], bool], timeout: float, what: str) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while not cond():
        executor.spin_once(timeout_sec=0.01)
        if time.monotonic() > deadline:
            raise RuntimeError(f"floor: {what} never came")


def _announce(executor, send: Callable[[], None], heard: Callable[[], bool],  # noqa: ANN001
              what: str) -> None:
    """Say `send` until `heard`: a reader not yet matched drops it, so it is said again
    (every 0.1 s, as the graph repeats its statuses)."""
    deadline = time.monotonic() + 60
    while True:  # said once at least, though `heard` may already hold
        send()
        again = time.monotonic() + 0.1
        while not heard() and time.monotonic() < again:
            executor.spin_once(timeout_sec=0.01)
        if heard():
            return
        if time.monotonic() > deadline:
            raise RuntimeError(f"floor: {what} never came")


def _matched(reader: tuple[Any, int]) -> bool:
    """A subscription has matched the writers it must hear (not merely seen them)."""
    sub, writers = reader
    return int(sub.get_publisher_count()) >= writers


def _motion_msg(p: Pattern, k: int):  # noqa: ANN202
    from std_msgs.msg import Float64MultiArray

    size = p.sizes.get(topics.motion(f"clock_{k + 1}"), 64)
    return Float64MultiArray(data=[0.5] * max(6, (size - 28) // 8))


def _status_msg(p: Pattern, k: int):  # noqa: ANN202
    from std_msgs.msg import Int64MultiArray

    return Int64MultiArray(data=[k] * (8 + p.clocks))


def host(p: Pattern, index: int) -> None:
    """A clock process: its clocks' messages, period by period."""
    rclpy = _ros(p.domain)
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray, Header, Int64, Int64MultiArray

    from huygens_ros.nodes.common import make_executor
    from huygens_ros.ros import qos

    mine = p.hosts[index]
    names = [f"clock_{k + 1}" for k in range(p.clocks)]
    node = rclpy.create_node(f"floor_host_{index}")
    data, status = qos.data_qos(), qos.status_qos(1.0)
    impact = {k: node.create_publisher(Header, topics.IMPACTS, data) for k in mine}
    stat = {k: node.create_publisher(Int64MultiArray, topics.lockstep(names[k]), status)
            for k in mine}
    motion = {k: node.create_publisher(Float64MultiArray, topics.motion(names[k]), data)
              for k in mine}
    tick = node.create_publisher(Clock, topics.CLOCK, qos.clock_qos()) if 0 in mine else None
    heard = [0] * p.clocks
    acked = [-1]
    remote = [k for k in range(p.clocks) if k not in mine]
    readers: list[tuple[Any, int]] = []  # (subscription, writers it must match)
    if remote:
        def on_impact(raw: bytes) -> None:
            from huygens_ros.ros import cdr

            name, _ = cdr.parse_header(raw)
            heard[names.index(name)] += 1

        readers.append((node.create_subscription(Header, topics.IMPACTS, on_impact, data,
                                                 raw=True), p.clocks))
        for k in remote:
            readers.append((node.create_subscription(
                Int64MultiArray, topics.lockstep(names[k]), lambda raw: None, status,
                raw=True), 1))
    node.create_subscription(Int64, topics.ACK, lambda m: acked.__setitem__(0, m.data),
                             qos.latched_qos())
    ex = make_executor()
    ex.add_node(node)
    others = len(p.hosts) - 1
    _wait(ex, lambda: all(x.get_subscription_count() >= others + 1 for x in impact.values())
          and all(x.get_subscription_count() >= others + 2 for x in stat.values())
          and all(x.get_subscription_count() >= 2 for x in motion.values())
          and all(_matched(r) for r in readers), 60, "readers")
    msgs = {k: Header(frame_id=names[k]) for k in mine}
    st, mo = {k: _status_msg(p, k) for k in mine}, {k: _motion_msg(p, k) for k in mine}

    def ready() -> None:
        for k in mine:
            stat[k].publish(st[k])

    _announce(ex, ready, lambda: acked[0] >= 0, "the analyzer's first ack")
    spread_s = {k: Spread(p.count(topics.lockstep(names[k])), p.periods) for k in mine}
    spread_m = {k: Spread(p.count(topics.motion(names[k])), p.periods) for k in mine}
    spread_c = Spread(p.count(topics.CLOCK), p.periods)
    print(f"FLOOR running {time.time():.6f}", flush=True)
    for period in range(p.periods):
        _wait(ex, lambda at=period: _may_send(at, heard, remote, acked[0], p), 600,  # type: ignore[misc]
              "the others")
        stamp = period * p.period_ns
        for k in mine:
            m = msgs[k]
            m.stamp.sec, m.stamp.nanosec = divmod(stamp, 10**9)
            impact[k].publish(m)
            for _ in range(spread_s[k].take()):
                stat[k].publish(st[k])
        if tick is not None:
            for _ in range(spread_c.take()):
                c = Clock()
                c.clock.sec, c.clock.nanosec = divmod(stamp, 10**9)
                tick.publish(c)
        for k in mine:
            for _ in range(spread_m[k].take()):
                motion[k].publish(mo[k])
        ex.spin_once(timeout_sec=0.0)
    for k in mine:
        stat[k].publish(st[k])  # the last word: DONE
    _linger(ex, node)


def _may_send(period: int, heard: list[int], remote: list[int], acked: int,
              p: Pattern) -> bool:
    """The others' impacts of the period before are in, and the ack lets it go on."""
    if any(heard[k] < period for k in remote):
        return False
    acked_periods = acked // max(1, p.period_ns) if acked >= 0 else 0
    return period < acked_periods + p.lead_periods


def _linger(ex, node) -> None:  # noqa: ANN001
    for pub in node.publishers:
        try:
            from rclpy.duration import Duration

            pub.wait_for_all_acked(timeout=Duration(seconds=10))
        except Exception:  # noqa: BLE001
            pass
    node.destroy_node()


def photogate(p: Pattern) -> None:
    rclpy = _ros(p.domain)
    from std_msgs.msg import Float64MultiArray, Header, Int64MultiArray, String

    from huygens_ros.nodes.common import make_executor
    from huygens_ros.ros import qos

    names = [f"clock_{k + 1}" for k in range(p.clocks)]
    node = rclpy.create_node("floor_photogate")
    data, status = qos.data_qos(), qos.status_qos(1.0)
    pub = node.create_publisher(Header, topics.CROSSINGS, data)
    pub_status = node.create_publisher(Int64MultiArray, topics.PHOTOGATE_STATUS, status)
    node.create_subscription(String, topics.EVENTS, lambda m: None, data)
    total = sum(p.count(topics.motion(n)) for n in names)
    got = [0]
    crossing = [Header(frame_id=n) for n in names]
    gate = Int64MultiArray(data=[0] * (3 + p.clocks))
    spread_x = Spread(p.count(topics.CROSSINGS), total)
    spread_g = Spread(p.count(topics.PHOTOGATE_STATUS), total)

    def on_motion(k: int) -> Callable[[Any], None]:
        def cb(msg: Any) -> None:
            got[0] += 1
            for _ in range(spread_x.take()):
                pub.publish(crossing[k])
            for _ in range(spread_g.take()):
                pub_status.publish(gate)
        return cb

    readers = []
    for k, n in enumerate(names):
        readers.append((node.create_subscription(
            Float64MultiArray, topics.motion(n), on_motion(k), data), 1))
        node.create_subscription(Int64MultiArray, topics.lockstep(n), lambda raw: None,
                                 status, raw=True)
    ex = make_executor()
    ex.add_node(node)
    _wait(ex, lambda: all(_matched(r) for r in readers), 60, "the motion writers")
    # The clocks move only once the analyzer has heard this: the first motion says so.
    _announce(ex, lambda: pub_status.publish(gate), lambda: got[0] > 0 or total == 0,
              "the first motion")
    while got[0] < total:
        ex.spin_once(timeout_sec=0.05)
    pub_status.publish(gate)
    _linger(ex, node)


def analyzer(p: Pattern) -> None:
    rclpy = _ros(p.domain)
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray, Header, Int64, Int64MultiArray, String

    from huygens_ros.nodes.common import RawTaps, make_executor
    from huygens_ros.ros import qos

    names = [f"clock_{k + 1}" for k in range(p.clocks)]
    node = rclpy.create_node("floor_analyzer")
    data, status = qos.data_qos(), qos.status_qos(1.0)
    ack = node.create_publisher(Int64, topics.ACK, qos.latched_qos())
    node.create_publisher(String, topics.EVENTS, data)
    bag = None
    if p.record:
        from huygens_ros.bag.writer import BagWriter

        bag = BagWriter(Path(p.record), metadata={})
        for t in p.per_period:
            bag.add_topic(t, topics.graph_topics(names).get(t, "std_msgs/msg/Float64"))
    counts: dict[str, int] = {}
    motion_done = [0] * p.clocks

    def tap(topic: str, k: int = -1) -> Callable[[bytes], None]:
        def cb(raw: bytes) -> None:
            counts[topic] = counts.get(topic, 0) + 1
            if k >= 0:
                motion_done[k] += 1
            if bag is not None:
                bag.write(topic, counts[topic], raw)
        return cb

    taps = RawTaps(node)
    taps.add(Header, topics.IMPACTS, tap(topics.IMPACTS), data)
    taps.add(Header, topics.CROSSINGS, tap(topics.CROSSINGS), data)
    taps.add(Clock, topics.CLOCK, tap(topics.CLOCK), qos.clock_qos())
    for k, n in enumerate(names):
        taps.add(Int64MultiArray, topics.lockstep(n), tap(topics.lockstep(n)), status)
        taps.add(Float64MultiArray, topics.motion(n), tap(topics.motion(n), k), data)
    taps.add(Int64MultiArray, topics.PHOTOGATE_STATUS, tap(topics.PHOTOGATE_STATUS), status,
             last=True)
    # What the analyzer writes of its own per period (outputs), serialised as it does.
    outputs = [t for t in p.per_period if t.startswith("/analyzer/") and t != topics.ACK]
    out_spread = {t: Spread(p.count(t), p.periods) for t in outputs}
    # One impact per clock and period is what the hosts send (the run's own count may
    # differ by a kick or two at the end, where clock_1's last kick cuts the others).
    want = {topics.IMPACTS: p.clocks * p.periods, topics.CROSSINGS: p.count(topics.CROSSINGS)}
    want |= {topics.motion(n): p.count(topics.motion(n)) for n in names}
    per_motion = p.periods / max(1, min(want[topics.motion(n)] for n in names))
    ex = make_executor()
    ex.add_node(node)
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    writers = {topics.IMPACTS: p.clocks, topics.CROSSINGS: 1, topics.CLOCK: 1,
               topics.PHOTOGATE_STATUS: 1} | {topics.lockstep(n): 1 for n in names} \
        | {topics.motion(n): 1 for n in names}
    ready = [topics.PHOTOGATE_STATUS, *(topics.lockstep(n) for n in names)]

    def everyone_ready() -> bool:
        taps.take()  # the statuses that say so
        return (all(_matched((taps.by_topic[t], c)) for t, c in writers.items())
                and all(counts.get(t, 0) > 0 for t in ready))

    _wait(ex, everyone_ready, 60, "every process's ready")
    ack.publish(Int64(data=0))  # go
    acked = 0
    seen_periods = 0
    idle_since = time.monotonic()
    while any(counts.get(t, 0) < c for t, c in want.items()):
        got = taps.take()
        if not got:
            ex.spin_once(timeout_sec=0.0)
            taps.wait(0.005)
            if time.monotonic() - idle_since > 10.0 and node.count_publishers(
                    topics.IMPACTS) == 0:
                short = {t: (counts.get(t, 0), c) for t, c in want.items()
                         if counts.get(t, 0) < c}
                print(f"FLOOR short {json.dumps(short)}", flush=True)
                raise SystemExit(1)
        else:
            idle_since = time.monotonic()
        # As the analyzer's watermark: as far as the motion and the impacts have come.
        now = min(int(min(motion_done) * per_motion), counts.get(topics.IMPACTS, 0) // p.clocks)
        for _ in range(now - seen_periods):
            for t in outputs:
                for _ in range(out_spread[t].take()):
                    if bag is not None:
                        bag.write(t, now, serialize_message(Float64(data=0.5)))
        seen_periods = max(seen_periods, now)
        if now >= acked + p.lead_periods / 4:
            acked = now
            ack.publish(Int64(data=now * p.period_ns))
    print(f"FLOOR done {time.time():.6f}", flush=True)
    if bag is not None:
        bag.close()
    _linger(ex, node)


# -- the run --------------------------------------------------------------------------------
def run_floor(p: Pattern, *, domain: int, env: dict[str, str]) -> float:
    """Start the floor's processes; seconds from the clocks' start to the analyzer's end."""
    spec = json.dumps({**asdict(p), "domain": domain})
    cmd = [sys.executable, "-m", "huygens_ros.studies.bench_floor"]
    procs = [subprocess.Popen([*cmd, ROLE_ANALYZER, spec], env=env, stdout=subprocess.PIPE,
                              text=True),
             subprocess.Popen([*cmd, ROLE_GATE, spec], env=env, stdout=subprocess.PIPE, text=True)]
    procs += [subprocess.Popen([*cmd, ROLE_HOST, spec, str(h)], env=env,
                               stdout=subprocess.PIPE, text=True) for h in range(len(p.hosts))]
    outs = []
    try:
        for proc in procs:
            try:
                out, _ = proc.communicate(timeout=900)
            except subprocess.TimeoutExpired:
                raise RuntimeError("a floor process ran for more than 900 s") from None
            if proc.returncode != 0:
                short = [line for line in out.splitlines() if line.startswith("FLOOR short")]
                raise RuntimeError(f"floor process failed ({proc.returncode}) "
                                   + " ".join(short))
            outs.append(out)
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
    text = "\n".join(outs)
    starts = [float(line.split()[2]) for line in text.splitlines()
              if line.startswith("FLOOR running")]
    ends = [float(line.split()[2]) for line in text.splitlines()
            if line.startswith("FLOOR done")]
    return max(ends) - min(starts)


def main(argv: list[str]) -> int:
    role, p = argv[0], Pattern(**json.loads(argv[1]))
    if role == ROLE_HOST:
        host(p, int(argv[2]))
    elif role == ROLE_GATE:
        photogate(p)
    else:
        analyzer(p)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
