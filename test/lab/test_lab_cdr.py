"""The import writes the rig's topics, with the rig's types and QoS, and needs no rclpy.

Its bytes are the pure CDR module's (test/ros/test_cdr.py checks them against rclpy).
"""

from __future__ import annotations

from huygens_ros.lab import recording
from huygens_ros.ros import topics


def test_topic_names_and_types_are_the_rigs() -> None:
    names = ["clock_1", "clock_2", "clock_3"]
    graph = topics.graph_topics(names)
    ours = recording.topics_of(names)
    assert set(ours) == {topics.CROSSINGS, topics.DELAY, topics.delay("clock_3"),
                         topics.LOCKED, topics.SUMMARY,
                         *(topics.period(c) for c in names)}
    for topic, msgtype in ours.items():
        assert graph[topic] == msgtype, topic
