"""launch_testing-style fixtures: start the rig's processes, wait until they are ready,
watch what they publish while they run, stop them, then check how they exited.

Every run gets its own ROS domain from the launcher (it prints it first); the observer
joins that domain only, on loopback.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import pytest
import yaml

from huygens_ros.ros.env import ros_defaults

ros_defaults()  # this process's observer nodes stay on loopback too
BIN = Path(sys.executable).parent
RIG = str(BIN / "huygens-rig")
DOMAIN_LINE = re.compile(r"ROS_DOMAIN_ID=(\d+)")


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    e["PATH"] = f"{BIN}{os.pathsep}{e.get('PATH', '')}"
    return e


def wait_for(cond: Callable[[], bool], timeout: float, what: str, poll: float = 0.02) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(poll)


@dataclass
class Rig:
    """One `huygens-rig` process and everything it printed."""

    proc: subprocess.Popen[str]
    lines: list[str] = field(default_factory=list)
    domain: int | None = None
    pump: threading.Thread | None = None

    def _pump(self, stream: IO[str]) -> None:
        for line in iter(stream.readline, ""):
            self.lines.append(line.rstrip("\n"))
            if self.domain is None and (m := DOMAIN_LINE.search(line)):
                self.domain = int(m.group(1))

    def announced_domain(self, timeout: float = 20) -> int:
        """The ROS_DOMAIN_ID the rig prints first, waited for."""
        wait_for(lambda: self.domain is not None, timeout, "the rig to announce its domain")
        assert self.domain is not None
        return self.domain

    @property
    def text(self) -> str:
        return "\n".join(self.lines)

    def wait(self, timeout: float) -> int:
        """The exit code, once the process has ended and its last lines are in `lines`."""
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGINT)
            self.proc.wait(timeout=30)
            raise AssertionError(
                f"rig did not finish within {timeout} s:\n{self.text[-3000:]}") from None
        if self.pump is not None:
            # An exit can come before the reader has taken the last lines from the pipe;
            # its end of file comes once every writer (the nodes too) has gone.
            self.pump.join(timeout=10.0)
        return code

    def children(self) -> dict[str, int]:
        """node name -> pid of the rig's node processes."""
        pids: dict[str, int] = {}
        for d in Path("/proc").iterdir():
            if not d.name.isdigit():
                continue
            try:
                args = (d / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            names = [a[len(b"__node:="):].decode() for a in args if a.startswith(b"__node:=")]
            if names and _is_descendant(int(d.name), self.proc.pid):
                pids[names[0]] = int(d.name)
        return pids


def _is_descendant(pid: int, ancestor: int) -> bool:
    while pid > 1:
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            return False
        pid = int(stat.rsplit(")", 1)[1].split()[1])
        if pid == ancestor:
            return True
    return False


def start_rig(*args: str) -> Rig:
    proc = subprocess.Popen([RIG, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=env(), stdin=subprocess.DEVNULL)
    rig = Rig(proc)
    rig.pump = threading.Thread(target=rig._pump, args=(proc.stdout,), daemon=True)
    rig.pump.start()
    return rig


# What the `rigs` fixture gives a test: start_rig's signature, the rig reaped afterwards.
StartRig = Callable[..., Rig]


@pytest.fixture
def rigs() -> Iterator[StartRig]:
    """Start rigs; whatever a test leaves running is interrupted and reaped."""
    started: list[Rig] = []

    def start(*args: str) -> Rig:
        r = start_rig(*args)
        started.append(r)
        return r

    yield start
    for r in started:
        if r.proc.poll() is None:
            r.proc.send_signal(signal.SIGINT)
            try:
                r.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                r.proc.kill()


def write_config(path: Path, shared: dict[str, Any], **nodes: dict[str, Any]) -> Path:
    doc = {"/**": {"ros__parameters": shared}}
    doc.update({n: {"ros__parameters": v} for n, v in nodes.items()})
    path.write_text(yaml.safe_dump(doc))
    return path


def xfail_if_shared_memory_stall(code: int | None, text: str, what: str) -> None:
    """A run that a process stopped past Fast DDS's 1 s shared-memory health check left
    standing still, ended by the analyzer's stall_timeout (exit 1, "run stalled"): the
    known limit of README "Known limits" (the class of eProsima/Fast-DDS#6485), seen once
    in 10-20 runs of such a test. Any other outcome goes on to the test's own asserts."""
    if code == 1 and "run stalled" in text:
        pytest.xfail(f"{what} (Fast DDS shared memory)")


PAIR = {"mu": 2.54e-3, "h": 0.032, "alpha": 7e-4}
T0 = 0.8 * 3.141592653589793


def pair_config(path: Path, eps: float, *, noise: float = 0.0, seed: int = 1,
                timing: float = 0.0, clock_2: dict[str, Any] | None = None,
                analyzer: dict[str, Any] | None = None) -> Path:
    return write_config(
        path, {**PAIR, "noise": noise, "seed": seed},
        clock_1={"omega": 4.48799 + eps},
        clock_2={"omega": 4.48799 - eps, "initial_phase": T0, **(clock_2 or {})},
        photogate={"timing_uncertainty": timing},
        **({"analyzer": analyzer} if analyzer else {}),
    )


class Observer:
    """A node of the test's own, in the rig's domain, that records what it hears."""

    def __init__(self, domain: int, *, use_sim_time: bool = False) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import Header

        from huygens_ros.ros import qos, topics

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node(
            "observer", context=self.ctx,
            parameter_overrides=[rclpy.parameter.Parameter(
                "use_sim_time", rclpy.parameter.Parameter.Type.BOOL, use_sim_time)])
        self.impacts: list[tuple[str, int]] = []
        self.node.create_subscription(
            Header, topics.IMPACTS,
            lambda m: self.impacts.append((m.frame_id, m.stamp.sec * 10**9 + m.stamp.nanosec)),
            qos.data_qos())
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def listen(self, topic: str, msg_type: type) -> list[Any]:
        """Also record `topic`'s `data` values (volatile: from when it matched on)."""
        from huygens_ros.ros import qos

        got: list[Any] = []
        self.node.create_subscription(msg_type, topic, lambda m: got.append(m.data),
                                      qos.data_qos())
        return got

    def _spin(self) -> None:
        while not self._stop:
            self.executor.spin_once(timeout_sec=0.05)

    def count(self, clock: str) -> int:
        return sum(1 for c, _ in self.impacts if c == clock)

    def close(self) -> None:
        import rclpy

        self._stop = True
        self._thread.join(timeout=5)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
