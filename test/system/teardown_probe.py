"""A real rclpy node, run by run_node, whose teardown can stick below Python as Fast DDS's can.

Run as a script: `teardown_probe.py MODE CODE [ros args]`; its loop hears its own latched
message over DDS, prints "loop done" and returns CODE.  MODE:
  clean        nothing sticks;
  stuck        a liveliness handler the executor holds deadlocks in its __exit__, when the
               executor lets go of it: a C mutex locked twice, through ctypes.PyDLL so
               that the GIL stays held, as it is in rclpy's own teardown;
  undelivered  stuck, and the node's on_shutdown (its delivery) fails.
When the executor lets go of the handler it prints whether the context still lived.
Only the events executor holds its waitables `in use` until it lets go (HUYGENS_EXECUTOR=events).
"""

from __future__ import annotations

import ctypes
import sys
from types import TracebackType
from typing import Any

from rclpy.event_handler import EventHandler, QoSSubscriptionEventType
from rclpy.node import Node
from rclpy.subscription import Subscription
from std_msgs.msg import Int64

from huygens_ros.nodes import common
from huygens_ros.ros import qos

BOUND = 1.0  # s: the bound of a teardown that sticks (a clean one has the nodes' own)
_HOLDING_THE_GIL = ctypes.PyDLL(None)


class StickyLiveliness(EventHandler):
    """A real liveliness handler of a subscription, held by the executor like any other:
    its __exit__ runs when the executor stops holding it, and may stick there."""

    def __init__(self, node: Node, sub: Subscription[Int64], *, stick: bool) -> None:
        super().__init__(callback_group=node.default_callback_group, callback=lambda info: None,
                         event_type=QoSSubscriptionEventType.RCL_SUBSCRIPTION_LIVELINESS_CHANGED,
                         parent_impl=sub.handle)
        self.node = node
        self.stick = stick
        self.mutex = ctypes.create_string_buffer(64)  # a pthread_mutex_t
        _HOLDING_THE_GIL.pthread_mutex_init(self.mutex, None)

    def __exit__(self, t: type[BaseException] | None, v: BaseException | None,
                 tb: TracebackType | None) -> None:
        super().__exit__(t, v, tb)
        print(f"released while the context lived: {self.node.context.ok()}", flush=True)
        if self.stick:
            _HOLDING_THE_GIL.pthread_mutex_lock(self.mutex)
            _HOLDING_THE_GIL.pthread_mutex_lock(self.mutex)


class ProbeNode(Node):
    def __init__(self, mode: str, code: int) -> None:
        super().__init__("teardown_probe")
        self.mode, self.code = mode, code
        self.heard = False
        self.pub = self.create_publisher(Int64, "/probe", qos.latched_qos())
        sub = self.create_subscription(Int64, "/probe", self._heard, qos.latched_qos())
        self.sticky = StickyLiveliness(self, sub, stick=mode != "clean")
        self.add_waitable(self.sticky)
        self.pub.publish(Int64(data=code))

    def _heard(self, msg: Int64) -> None:
        self.heard = msg.data == self.code

    def destroy_node(self) -> None:
        self.remove_waitable(self.sticky)
        self.sticky.destroy()
        super().destroy_node()

    def on_shutdown(self) -> None:
        if self.mode == "undelivered":
            raise RuntimeError("its last messages could not be delivered")


def loop(node: ProbeNode, executor: Any) -> int:
    while not node.heard:
        common.spin(executor, node, 0.05)
    print("loop done", flush=True)
    return node.code


def main() -> None:
    mode, code = sys.argv[1], int(sys.argv[2])
    if mode != "clean":  # it will stick: no need to wait the nodes' bound
        common.TEARDOWN_BOUND = BOUND
    common.run_node(lambda: ProbeNode(mode, code), loop)


if __name__ == "__main__":
    main()
