"""The rclpy QoS profiles of the graph's topics (rosbag2 records them as
:func:`huygens_ros.ros.topics.qos_record` says)."""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from huygens_ros.ros import topics
from huygens_ros.ros.topics import DEPTH

ROLL_CALL_DEPTH = 64  # > the 14 nodes of 12 clocks, a photogate and an analyzer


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


def scene_qos() -> QoSProfile:
    """The scene's frames: nothing holds the scene back (it only listens), so its bursts
    (a backlog drawn at once) need a history deep enough for the recorder to catch up."""
    profile = data_qos()
    profile.depth = topics.SCENE_DEPTH
    return profile


def clock_qos() -> QoSProfile:
    # rosgraph's /clock is usually best effort; reliable here so a bag holds every tick.
    return data_qos()


def roll_call_qos() -> QoSProfile:
    """A latched topic on which every node of a run says one thing (/rig/config).

    Its samples have no key, so all writers' share one instance: a reader as deep as the
    writers (depth 1) keeps only the last that came and loses the others when several
    arrive between two takes.  Deep enough for every node of the largest run.
    """
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=ROLL_CALL_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )

