"""What every huygens_ros node shares: parameter declaration, the spin loop, clean exit."""

from __future__ import annotations

import contextlib
import faulthandler
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from huygens_ros.errors import HuygensError, ParameterError
from huygens_ros.nodes import exit_bound
from huygens_ros.ros import parameters, rig_config
from huygens_ros.ros.env import leaves_host, ros_defaults
from huygens_ros.ros.parameters import Kind, Param, Values
from huygens_ros.ros.rig_config import Announcement, ConfigCheck, RigConfig

INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1
_ROS_TYPES: dict[Kind, int] = {
    "bool": ParameterType.PARAMETER_BOOL, "integer": ParameterType.PARAMETER_INTEGER,
    "double": ParameterType.PARAMETER_DOUBLE, "string": ParameterType.PARAMETER_STRING,
    "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "string_array": ParameterType.PARAMETER_STRING_ARRAY,
}


def clock_names(n: int) -> list[str]:
    return [f"clock_{k + 1}" for k in range(n)]


def index_of(name: str, n: int) -> int:
    """clock_3 -> 2; the node name says which pendulum this process is."""
    prefix, _, num = name.rpartition("_")
    if prefix != "clock" or not num.isdigit() or not 1 <= int(num) <= n:
        raise ParameterError("node name", name, f"clock_1 .. clock_{n}")
    return int(num) - 1


def descriptor(p: Param) -> ParameterDescriptor:
    """What `ros2 param describe` tells of a parameter: its meaning, type, range, and that
    it is read once (read-only)."""
    d = ParameterDescriptor(
        name=p.name, type=_ROS_TYPES[p.kind], description=_description(p), read_only=True)
    r = p.range
    if r is not None and r.closed and p.kind == "integer":
        d.integer_range = [IntegerRange(
            from_value=INT64_MIN if r.lo is None else int(r.lo),
            to_value=INT64_MAX if r.hi is None else int(r.hi), step=0)]
    elif r is not None and r.closed and p.kind == "double":
        d.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if r.lo is None else r.lo,
            to_value=math.inf if r.hi is None else r.hi, step=0.0)]
    ranged = bool(d.integer_range or d.floating_point_range)
    rule = "" if p.kind == "bool" or (ranged and not p.note) else p.rule
    d.additional_constraints = "; ".join(t for t in (rule, p.constraint) if t)
    return d


def _description(p: Param) -> str:
    unit = f" [{p.unit}]" if p.unit else ""
    return p.meaning + unit + (" (set by huygens-rig)" if p.launcher else "")


def declare_parameters(node: Node, table: Sequence[Param]) -> Values:
    """Declare every parameter of the node's table with its descriptor and return their
    values, each checked by the table's rule (a ParameterError names the first bad one)."""
    values: dict[str, object] = {}
    for p in table:
        if p.rclpy:  # rclpy declared it already
            values[p.name] = node.get_parameter(p.name).value
        else:
            values[p.name] = _declare(node, p)
    return parameters.check(table, values)


def _declare(node: Node, p: Param) -> object:
    try:
        return node.declare_parameter(p.name, p.default_value, descriptor(p)).value
    except InvalidParameterValueException:
        # The descriptor's range refused the value: say why as the table does (its rule
        # is at least as strict as the range, so check_value raises).
        loose = ParameterDescriptor(name=p.name, type=_ROS_TYPES[p.kind], read_only=True)
        parameters.check_value(p, node.declare_parameter(p.name, p.default_value, loose).value)
        raise


def require(name: str, value: object, ok: bool, valid: str) -> None:
    """A rule no parameter table can hold (one that needs the bag, say)."""
    if not ok:
        raise ParameterError(name, value, valid)


def make_executor() -> SingleThreadedExecutor:
    """The events executor halves DDS latency here; its spin() ran nothing in this wheel,
    so every node drives it with spin_once() in its own loop."""
    if os.environ.get("HUYGENS_EXECUTOR", "events") == "events":
        try:
            from rclpy.experimental.events_executor import EventsExecutor

            return EventsExecutor()  # type: ignore[return-value]
        except Exception:  # noqa: BLE001  (older rclpy: no experimental executor)
            pass
    return SingleThreadedExecutor()


_stop = threading.Event()


def _on_signal(signum: int, frame: object) -> None:
    _stop.set()


def spin(executor, node: Node, timeout: float) -> None:  # noqa: ANN001
    """One spin_once that ends the loop on Ctrl-C or SIGTERM.

    The signal only sets a flag: a KeyboardInterrupt raised inside a callback could stop
    the bag writer half way through a chunk.  The loop sees the flag here, within one
    timeout, and the node then shuts down in order.
    """
    if _stop.is_set() or not node.context.ok():
        raise ExternalShutdownException()
    executor.spin_once(timeout_sec=timeout)
    if _config_guard is not None:
        _config_guard.raise_if_refused()


class ConfigGuard:
    """The node's part in the run's config check (see ros/rig_config): it announces its
    hash on the latched /rig/config and checks every other node's announcement.

    Before the node's own loop starts it waits until every node of the run has announced
    itself, so no clock kicks, and nothing is recorded, until all hosts are known to agree;
    a node announcing another config later still ends this one (the next spin raises).
    """

    def __init__(self, node: Node, config: RigConfig) -> None:
        from std_msgs.msg import String

        from huygens_ros.ros import qos

        # A host of several clocks speaks for each of them (its own name is no run node's).
        names = list(getattr(node, "run_nodes", None) or [node.get_name()])
        mine = [rig_config.own(name, config.digest) for name in names]
        self.check = ConfigCheck(mine[0], config.nodes, also=mine[1:])
        self.refused: HuygensError | None = None
        # One latched writer per announcement: each keeps its one for late joiners.
        self.pubs = [node.create_publisher(String, rig_config.TOPIC, qos.latched_qos())
                     for _ in mine]
        # Each writer keeps its one announcement for late joiners; the reader must hold
        # every writer's (see roll_call_qos).
        self.sub = node.create_subscription(String, rig_config.TOPIC, self._heard,
                                            qos.roll_call_qos())
        for pub, a in zip(self.pubs, mine, strict=True):
            pub.publish(String(data=a.to_json()))
        self.started = time.monotonic()

    def _heard(self, msg) -> None:  # noqa: ANN001
        a = Announcement.from_json(msg.data)
        if a is None or self.refused is not None:
            return
        try:
            self.check.hear(a)
        except HuygensError as e:
            # Raised by the loop, not here: the executor would print a traceback of its own.
            self.refused = e

    def raise_if_refused(self) -> None:
        if self.refused is not None:
            # The other side must learn of the mismatch too: it may not have taken our
            # announcement yet, and a writer that is gone cannot deliver it any more.
            from rclpy.duration import Duration

            with contextlib.suppress(Exception):  # a context already shut down
                for pub in self.pubs:
                    pub.wait_for_all_acked(timeout=Duration(seconds=2))
            raise self.refused

    def wait(self, executor, node: Node, timeout: float | None) -> None:  # noqa: ANN001
        """Spin until every node of the run has announced the same config."""
        deadline = None if timeout is None else time.monotonic() + timeout
        said = False
        while self.check.missing():
            spin(executor, node, 0.05)  # raises on a refused config
            if deadline is not None and time.monotonic() > deadline:
                raise StartupTimeout(
                    f"never heard the run's config from {', '.join(self.check.missing())} "
                    f"within {timeout:g} s (started on their hosts with `huygens-rig run "
                    "--nodes ... --domain-id` of this version?)")
            if not said and time.monotonic() - self.started > 5.0:
                said = True
                node.get_logger().info(
                    f"waiting for {', '.join(self.check.missing())} to join the run")


class StartupTimeout(HuygensError):
    """The run's other nodes never announced themselves (exit code 3, as a clock's)."""


_config_guard: ConfigGuard | None = None


def _guard_config(node: Node, executor) -> None:  # noqa: ANN001
    """A node started by huygens-rig checks the run's config; one started by hand does not."""
    global _config_guard
    config = RigConfig.from_env()
    if config is None:
        return
    _config_guard = ConfigGuard(node, config)
    timeout = (node.get_parameter("startup_timeout").value
               if node.has_parameter("startup_timeout") else None)
    _config_guard.wait(executor, node, timeout)


class RawTaps:
    """Subscriptions the node reads from rcl itself, many messages per wake-up.

    The executor hands over one message per spin_once, most of its cost its own
    machinery; a direct take costs a fraction of that (docs/SPEED.md).  Their events
    (liveliness) still go through the executor, as the node's waitables.  The readers are
    ordinary DDS subscriptions of this node, visible in the graph like any other.
    """

    def __init__(self, node: Node) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation

        self._rclpy = rclpy_implementation
        self.node = node
        # rcl's own handles (rclpy's C extension types): Any at this boundary.
        self.taps: list[tuple[Any, type, Callable[[bytes], None]]] = []
        self.late: list[tuple[Any, type, Callable[[bytes], None]]] = []
        self.handlers: list[Any] = []
        self.by_topic: dict[str, Any] = {}
        self._wait_set: Any = None

    def add(self, msg_type: type, topic: str, callback: Callable[[bytes], None],
            qos: object, *, events: object | None = None, last: bool = False) -> None:
        """`last`: its messages are taken first in a pass and handed over at its end, so
        whatever arrived before them has been handed over first (as an executor would)."""
        from rclpy.type_support import check_is_valid_msg_type

        check_is_valid_msg_type(msg_type)  # loads its type support, as create_subscription does
        with self.node.handle:
            handle: Any = self._rclpy.Subscription(
                self.node.handle, msg_type, topic, qos.get_c_qos_profile(), None)  # type: ignore[attr-defined]
        (self.late if last else self.taps).append((handle, msg_type, callback))
        self.by_topic[topic] = handle
        self._wait_set = None
        if events is not None:  # SubscriptionEventCallbacks, handled as create_subscription does
            for h in events.create_event_handlers(  # type: ignore[attr-defined]
                    self.node.default_callback_group, handle, topic):
                self.node.add_waitable(h)
                self.handlers.append(h)

    def matched(self, topic: str) -> bool:
        """Whether this reader has matched a writer of `topic` (not merely seen one in the
        graph): a volatile reader drops what a writer sent before the match."""
        handle = self.by_topic.get(topic)
        return handle is not None and int(handle.get_publisher_count()) > 0

    def take(self, limit: int = 256) -> int:
        """Hand every waiting message to its callback, topic by topic `limit` at a time.

        All of them, not `limit` of each: a topic of one message per 8 periods (motion)
        must not run ahead of one of two per period (impacts), or the flow control that
        follows it would let the denser queue overflow.
        """
        total = 0
        while True:
            held = [(callback, raw) for handle, msg_type, callback in self.late
                    for raw in _take(handle, msg_type, limit)]
            n = len(held)
            for handle, msg_type, callback in self.taps:
                for raw in _take(handle, msg_type, limit):
                    callback(raw)
                    n += 1
            for callback, raw in held:
                callback(raw)
            total += n
            if n == 0:
                return total

    def wait(self, timeout: float) -> None:
        """Block until a tap has data or `timeout` s pass."""
        ws = self._wait_set
        if ws is None:
            context = self.node.context.handle
            assert context is not None  # a node's context lives as long as the node
            ws = self._wait_set = self._rclpy.WaitSet(
                len(self.taps) + len(self.late), 0, 0, 0, 0, 0, context)
        ws.clear_entities()
        for handle, _, _ in self.taps + self.late:
            ws.add_subscription(handle)
        ws.wait(int(timeout * 1e9))

    def destroy(self) -> None:
        for h in self.handlers:
            self.node.remove_waitable(h)
            h.destroy()
        self.handlers.clear()
        for handle, _, _ in self.taps + self.late:
            handle.destroy_when_not_in_use()
        self.taps.clear()
        self.late.clear()


def _take(handle, msg_type: type, limit: int) -> list[bytes]:  # noqa: ANN001
    out = []
    with handle:
        for _ in range(limit):
            got = handle.take_message(msg_type, True)
            if got is None:
                break
            out.append(got[0])
    return out


STOPPED_FLUSH = 0.5  # s: a stopped run's listeners are stopping too, or already gone
# s: across a network a last message lost is repaired only by a later heartbeat, and a
# writer that is gone repairs nothing: the run's other host would wait for it for ever.
FLUSH, FLUSH_OFF_HOST = 3.0, 15.0


def drain(executor, handed: Callable[[], int]) -> None:  # noqa: ANN001
    """Spin until a pass hands nothing over (`handed` counts the callbacks so far), so a
    verdict on a peer is taken on everything that has already arrived."""
    for _ in range(100000):
        before = handed()
        executor.spin_once(timeout_sec=0.0)
        if handed() == before:
            return


def flush_publishers(publishers, seconds: float | None = None) -> None:  # noqa: ANN001
    """Give reliable subscribers the last messages before the writers disappear.

    After a stop signal the wait is short: a live reader acks within milliseconds, and a
    reader that is gone would hold the node past its launcher's ~2 s (the writer waits for
    it until discovery drops it).  By default longer when DDS may leave the host.
    """
    from rclpy.duration import Duration

    if seconds is None:
        seconds = FLUSH_OFF_HOST if leaves_host(os.environ) else FLUSH
    if _stop.is_set():
        seconds = min(seconds, STOPPED_FLUSH)
    deadline = time.monotonic() + seconds
    for pub in publishers:
        left = deadline - time.monotonic()
        if left <= 0:
            return
        try:
            pub.wait_for_all_acked(timeout=Duration(nanoseconds=int(left * 1e9)))
        except Exception:  # noqa: BLE001  (context already shut down by a signal)
            return


def error_line(line: str) -> None:
    """One line on stderr in one write: a launcher's nodes share its stderr, unbuffered, and
    print's two writes (the text, then the newline) let another node's line land inside."""
    sys.stderr.write(line + "\n")


N = TypeVar("N", bound=Node)
# s: the longest a node's teardown may take once its work is delivered (see _teardown).
TEARDOWN_BOUND = 5.0


def run_node(factory: Callable[[], N], loop: Callable[[N, Any], int]) -> None:
    """`ros2 run` entry: build the node, run its loop, exit with its code; Ctrl-C is clean.

    Errors a user can cause (bad parameters) end the process with one line and code 2.
    """
    ros_defaults()
    rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _on_signal)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    node = None
    executor = None
    code = 0
    try:
        node = factory()
        executor = make_executor()
        executor.add_node(node)
        _guard_config(node, executor)
        prof_dir = os.environ.get("HUYGENS_PROFILE")
        if prof_dir:
            import cProfile

            prof = cProfile.Profile()
            try:
                code = prof.runcall(loop, node, executor)
            finally:
                prof.dump_stats(f"{prof_dir}/{node.get_name()}.prof")
        else:
            code = loop(node, executor)
    except StartupTimeout as e:
        error_line(f"[{node.get_name() if node else 'huygens_ros'}] error: {e}")
        code = 3
    except HuygensError as e:
        error_line(f"[{node.get_name() if node else 'huygens_ros'}] error: {e}")
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except ParameterException as e:
        error_line(f"[{node.get_name() if node else 'huygens_ros'}] error: {e}")
        code = 2
    finally:
        code = _deliver(node, code)
        _teardown(node, executor, code)
    sys.exit(code)


def _deliver(node: Node | None, code: int) -> int:
    """What the node owes the run before it goes (its last messages, its bag): its
    `on_shutdown`.  Returns the exit code, 1 if that failed."""
    shutdown = getattr(node, "on_shutdown", None)
    if node is None or shutdown is None:
        return code
    try:
        shutdown()
    except KeyboardInterrupt:
        pass  # a second Ctrl-C while closing: close what we can, quietly
    except Exception as e:  # noqa: BLE001  (shutdown must finish; say what broke)
        error_line(f"[{node.get_name()}] error while shutting down: {e}")
        return code or 1
    return code


def _teardown(node: Node | None, executor, code: int) -> None:  # noqa: ANN001
    """Let go of every rcl and DDS entity, in rclpy's own order: the executor first, then
    the node's entities, then the context.

    The executor shuts down first, so it lets go of the entities it holds (the events
    executor holds each one `in use`) before they are destroyed: each is destroyed here, by
    destroy_node, while the context lives (nodes destroyed while it held them, a clock
    host's clocks, go as it lets go).  Left to the executor's destructor, they would be
    destroyed during the interpreter's exit, after the context's shutdown.

    Everything the node owed is delivered by now (`_deliver`), and its exit code known, so
    a teardown that does not return within TEARDOWN_BOUND (a Fast DDS destruction that
    blocks below Python) loses nothing when it is abandoned: the process then leaves with
    one warning line and that code (see exit_bound).  Killing it from outside would tell
    the launcher it failed.
    """
    global _config_guard
    for stream in (sys.stdout, sys.stderr):  # an abandoned teardown flushes nothing
        with contextlib.suppress(Exception):
            stream.flush()
    exit_bound.arm(node.get_name() if node is not None else "huygens_ros", code,
                   TEARDOWN_BOUND)
    _config_guard = None
    if executor is not None:
        executor.shutdown()
    if node is not None:
        node.destroy_node()
    rclpy.try_shutdown()
