"""Recording the graph into rosbag2 bags (MCAP storage) and reading them back."""

from __future__ import annotations

from huygens_ros.bag import repair  # the module: repair.repair(path), repair.main(argv)
from huygens_ros.bag.reader import BagReader, TopicInfo, deserialize, open_bag
from huygens_ros.bag.schemas import DEFAULT_QOS, qos_from_profile
from huygens_ros.bag.writer import BagWriter

__all__ = [
    "DEFAULT_QOS",
    "BagReader",
    "BagWriter",
    "TopicInfo",
    "deserialize",
    "open_bag",
    "qos_from_profile",
    "repair",
]
