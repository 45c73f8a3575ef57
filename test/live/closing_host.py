"""A host whose bridge is handed a batch and then closed, in a process of its own that
stalls in between (`python closing_host.py N`, ROS_DOMAIN_ID set): it prints the bridge's
port, waits for a viewer to watch, hands the server N pages of 4 KB, prints "handed" and
stops itself (SIGSTOP: its parent resumes it), then closes the bridge and exits 0.  Also
the set-up the in-process tests share."""

from __future__ import annotations

import os
import signal
import sys
import time
from typing import Any

from huygens_ros.ros import qos

SAID = "/host/said"


def bridge_publishing(host: Any, msg_type: type, topic: str) -> tuple[Any, Any]:
    """A bridge in `host`, which publishes `topic` and reads nothing: (bridge, its taps)."""
    from huygens_ros.nodes.common import RawTaps
    from huygens_ros.nodes.live import LiveBridge

    pub = host.create_publisher(msg_type, topic, qos.data_qos())
    taps = RawTaps(host)
    bridge = LiveBridge(host, address="127.0.0.1", port=0)
    bridge.host(taps, {topic: pub})
    return bridge, taps


def pages(n: int) -> list[bytes]:
    """`n` messages of 4 KB each, numbered."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    return [serialize_message(String(data=f"{k:04096}")) for k in range(n)]


def main(n: int) -> int:
    import rclpy
    from std_msgs.msg import String

    from huygens_ros.ros.env import ros_defaults

    ros_defaults()
    rclpy.init()
    node = rclpy.create_node("closing_host")
    bridge, taps = bridge_publishing(node, String, SAID)
    print(bridge.port, flush=True)
    deadline = time.monotonic() + 30
    while not bridge.wants(SAID):
        if time.monotonic() > deadline:
            print("no viewer watched", file=sys.stderr)
            return 1
        bridge.poll()
        time.sleep(0.01)
    for raw in pages(n):
        bridge.offer(SAID, raw)
    bridge.send()
    print("handed", flush=True)
    os.kill(os.getpid(), signal.SIGSTOP)  # the stall, while the server still holds them
    bridge.close()
    taps.destroy()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1])))
