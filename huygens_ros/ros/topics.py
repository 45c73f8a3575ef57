"""Topic names, message types and QoS of the graph (the README's table is this file)."""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

IMPACTS = "/wall/impacts"
CROSSINGS = "/photogate/crossings"
PHOTOGATE_STATUS = "/photogate/status"
CLOCK = "/clock"
DELAY = "/analyzer/delay"
LOCKED = "/analyzer/locked"
SUMMARY = "/analyzer/summary"
ACK = "/analyzer/ack"
# What the rig decided about its processes (a clock lost, or back after its loss), one
# JSON object per message.  Recorded, and outside /analyzer/, so a replay hears it too.
EVENTS = "/rig/events"

# Deep enough for the analyzer's flow-control lead (about 70 periods in flight per
# clock); reliable so that nothing the clocks publish is ever dropped.
DEPTH = 2000


def lockstep(clock: str) -> str:
    return f"/{clock}/lockstep"


def identity(clock: str) -> str:
    """Latched: where the clock's process runs (host key, pid), for telling death from a
    stall.  Never recorded: it names processes of one run, not the run."""
    return f"/{clock}/identity"


def motion(clock: str) -> str:
    return f"/{clock}/motion"


def period(clock: str) -> str:
    return f"/analyzer/{clock}/period"


def delay(clock: str) -> str:
    """clock's delay behind clock_1; the paper's pair keeps the short name."""
    return DELAY if clock == "clock_2" else f"/analyzer/{clock}/delay"


def data_qos() -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
    )


def status_qos(lease: float) -> QoSProfile:
    """Statuses carry liveliness: a killed peer is noticed within `lease` seconds."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
        liveliness=LivelinessPolicy.AUTOMATIC,
        liveliness_lease_duration=Duration(nanoseconds=int(lease * 1e9)),
    )


def latched_qos() -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=1,
        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def clock_qos() -> QoSProfile:
    # rosgraph's /clock is usually best effort; reliable here so a bag holds every tick.
    return data_qos()


def graph_topics(clocks: list[str]) -> dict[str, str]:
    """Every topic of the graph and its type, as recorded in bags."""
    t = {
        IMPACTS: "std_msgs/msg/Header",
        CROSSINGS: "std_msgs/msg/Header",
        PHOTOGATE_STATUS: "std_msgs/msg/Int64MultiArray",
        CLOCK: "rosgraph_msgs/msg/Clock",
        DELAY: "std_msgs/msg/Float64",
        LOCKED: "std_msgs/msg/Bool",
        SUMMARY: "std_msgs/msg/String",
        ACK: "std_msgs/msg/Int64",
        EVENTS: "std_msgs/msg/String",
    }
    for c in clocks:
        t[lockstep(c)] = "std_msgs/msg/Int64MultiArray"
        t[motion(c)] = "std_msgs/msg/Float64MultiArray"
        t[period(c)] = "std_msgs/msg/Float64"
        if c != "clock_1":
            t[delay(c)] = "std_msgs/msg/Float64"
    return t


def deterministic_topics(clocks: list[str]) -> set[str]:
    """Topics whose content is fixed by the seed (not by the machine's timing)."""
    out = {IMPACTS, CROSSINGS, CLOCK, DELAY, LOCKED}
    for c in clocks:
        out |= {motion(c), period(c)} | ({delay(c)} if c != "clock_1" else set())
    return out


_FOREVER = {"sec": 9223372036, "nsec": 854775807}


def qos_record(topic: str, lease: float) -> list[dict]:
    """The QoS a topic is offered with, as rosbag2 stores it (metadata v9, string enums)."""
    status = topic.endswith("/lockstep") or topic == PHOTOGATE_STATUS
    latched = topic in (LOCKED, SUMMARY, ACK)
    lease_d = {"sec": int(lease), "nsec": int(round((lease % 1) * 1e9))}
    return [{
        "history": "keep_last",
        "depth": 1 if latched else DEPTH,
        "reliability": "reliable",
        "durability": "transient_local" if latched else "volatile",
        "deadline": dict(_FOREVER),
        "lifespan": dict(_FOREVER),
        "liveliness": "automatic",
        "liveliness_lease_duration": lease_d if status else dict(_FOREVER),
        "avoid_ros_namespace_conventions": False,
    }]
