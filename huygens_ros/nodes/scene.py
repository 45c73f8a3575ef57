"""`ros2 run huygens_ros scene`: the rig as a picture, as visualization_msgs/MarkerArray.

It only listens (the clocks' motion, impacts and statuses) and draws each frame once the
exact motion covers it (huygens_ros/view/scene.py): the run is never waited for or
slowed, and the same run draws the same frames.  At a rate > 0 the frames go out at that
pace of simulated time, `lag` behind the clocks; at rate 0 as soon as they are drawn.
"""

from __future__ import annotations

import time

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray, Header, Int64MultiArray
from visualization_msgs.msg import MarkerArray

from huygens_ros.nodes.common import (
    RawTaps,
    clock_names,
    declare_parameters,
    flush_publishers,
    run_node,
    spin,
)
from huygens_ros.ros import cdr, convert, parameters, qos, topics
from huygens_ros.ros.progress import ClockProgress
from huygens_ros.view.scene import Geometry, Scene, last_frame

BATCH = 200  # frames between looks at the wire, so a long backlog never starves the taps


class SceneNode(Node):
    def __init__(self) -> None:
        super().__init__("scene")
        values = declare_parameters(self, parameters.SCENE)
        n = values.integer("clocks")
        self.names = clock_names(n)
        self.rate = values.number("rate")
        self.lag = values.number("lag")
        geometry = Geometry.make(
            n, positions=values.numbers("positions"), sound_speed=values.number("sound_speed"),
            rod=values.number("rod_length"), spacing=values.number("spacing"))
        self.scene = Scene(geometry, fps=values.number("fps"), flash=values.number("flash"))
        self.progress = ClockProgress(n, counts_impacts=False)
        self.wall0: float | None = None  # wall time of simulated 0 at the given rate
        self.taps = RawTaps(self)
        data = qos.data_qos()
        self.taps.add(Header, topics.IMPACTS, self.on_impact, data)
        for k, name in enumerate(self.names):
            self.taps.add(Float64MultiArray, topics.motion(name), self._motion_cb(k), data)
            # Default liveliness: compatible with the statuses' lease, and never watched.
            self.taps.add(Int64MultiArray, topics.lockstep(name), self._status_cb(k), data)
        self.pub = self.create_publisher(MarkerArray, topics.SCENE, qos.scene_qos())

    def on_impact(self, raw: bytes) -> None:
        name, stamp = cdr.parse_header(raw)
        if name in self.names:  # a stranger is the analyzer's to refuse
            self.scene.add_kick(self.names.index(name), stamp / 1e9)

    def _motion_cb(self, k: int):  # noqa: ANN202
        def cb(raw: bytes) -> None:
            arcs = convert.motion_from(deserialize_message(raw, Float64MultiArray))
            self.scene.add_arcs(k, arcs)
            self.progress.on_motion(k, arcs[-1][1] if arcs else None)
            if self.wall0 is None and arcs and self.rate > 0.0:
                self.wall0 = time.monotonic() - arcs[-1][1] / self.rate

        return cb

    def _status_cb(self, k: int):  # noqa: ANN202
        def cb(raw: bytes) -> None:
            self.progress.on_status(k, cdr.parse_status(raw, len(self.names)))

        return cb

    def done(self) -> list[bool]:
        return [self.progress.all_in(k) for k in range(len(self.names))]

    def due_until(self) -> float:
        """Sim time (s) up to which frames may go out now."""
        until = self.scene.ready_until(self.done())
        if self.rate > 0.0:
            if self.wall0 is None:
                return -1.0
            until = min(until, (time.monotonic() - self.wall0) * self.rate - self.lag)
        return until

    def finished(self) -> bool:
        done = self.done()
        return all(done) and self.scene.next > last_frame(self.scene.ready_until(done),
                                                          self.scene.step)

    def send(self, limit: int) -> int:
        sent = 0
        for _t_ns, raw in self.scene.frames(self.due_until(), limit=limit):
            self.pub.handle.publish_raw(raw)
            sent += 1
        return sent

    def on_shutdown(self) -> None:
        flush_publishers((self.pub,))
        self.taps.destroy()


def loop(node: SceneNode, executor) -> int:  # noqa: ANN001
    while not node.finished():
        got = node.taps.take()
        sent = node.send(BATCH)
        if not got and not sent:
            spin(executor, node, 0.0)
            node.taps.wait(0.01)
    return 0


def main() -> None:
    run_node(SceneNode, loop)


if __name__ == "__main__":
    main()
