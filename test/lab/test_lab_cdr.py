"""The import writes the rig's topics, with the rig's types and QoS, and needs no rclpy.

Its bytes are the pure CDR module's (test/ros/test_cdr.py checks them against rclpy).
"""

from __future__ import annotations

import subprocess
import sys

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


def test_the_lab_package_does_not_import_rclpy() -> None:
    code = ("import sys, huygens_ros.lab.crossings_import, huygens_ros.lab.synthetic, "
            "huygens_ros.lab.report, huygens_ros.lab.recording; "
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'std_msgs', 'rosgraph_msgs', 'builtin_interfaces')]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
