"""How a node ends after its work: rclpy lets go of its entities while the context lives, and
a teardown stuck below Python (as Fast DDS's destruction can stick) ends within its bound,
with one warning line and the node's own exit code (teardown_probe.py is the node)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import pytest
from teardown_probe import BOUND

from huygens_ros.nodes.exit_bound import EXIT_AFTER_LINE, warning
from huygens_ros.ros.env import DomainLease, ros_defaults

PROBE = Path(__file__).with_name("teardown_probe.py")


@dataclass
class Ended:
    code: int
    out: list[tuple[float, str]] = field(default_factory=list)  # (monotonic time, line)
    err: list[str] = field(default_factory=list)
    at: float = 0.0  # when the process was seen gone

    def after_loop(self) -> float:
        """s from the loop's end to the process's."""
        return self.at - next(t for t, line in self.out if line == "loop done")

    def warnings(self) -> list[str]:
        return [line for line in self.err if "warning" in line]


def run_probe(mode: str, code: int, *, timeout: float = 60.0) -> Ended:
    with DomainLease() as lease:
        env = ros_defaults(dict(os.environ))
        env.update(ROS_DOMAIN_ID=str(lease.domain_id), HUYGENS_EXECUTOR="events",
                   PYTHONUNBUFFERED="1")
        proc = subprocess.Popen([sys.executable, str(PROBE), mode, str(code)], env=env,
                                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        ended = Ended(code=0)
        assert proc.stdout is not None and proc.stderr is not None
        pumps = [threading.Thread(target=_pump, args=(proc.stdout, ended.out, True)),
                 threading.Thread(target=_pump, args=(proc.stderr, ended.err, False))]
        for p in pumps:
            p.start()
        try:
            ended.code = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            pytest.fail(f"the probe ({mode}) still ran {timeout:.0f} s after its start; "
                        f"it printed {[line for _, line in ended.out]}")
        finally:
            ended.at = time.monotonic()
            for p in pumps:
                p.join(timeout=10)
    return ended


def _pump(stream: IO[str], into: list, stamped: bool) -> None:  # type: ignore[type-arg]
    for line in iter(stream.readline, ""):
        into.append((time.monotonic(), line.rstrip("\n")) if stamped else line.rstrip("\n"))


def test_the_executor_lets_go_of_the_entities_while_the_context_lives() -> None:
    ended = run_probe("clean", 0)
    assert ended.code == 0, ended.err
    assert [line for _, line in ended.out] == [
        "loop done", "released while the context lived: True"]
    assert ended.warnings() == []


@pytest.mark.parametrize("code", [0, 4])
def test_a_teardown_stuck_below_python_ends_within_its_bound_with_the_nodes_code(
        code: int) -> None:
    ended = run_probe("stuck", code)
    assert ended.code == code, ended.err
    assert ended.warnings() == [warning("teardown_probe", code, BOUND)]
    # It had its bound to return, and no more (a loaded machine may add a few seconds).
    assert BOUND < ended.after_loop() < BOUND + EXIT_AFTER_LINE + 10.0


def test_a_node_that_failed_to_deliver_does_not_exit_0_when_its_teardown_sticks() -> None:
    ended = run_probe("undelivered", 0)
    assert ended.code == 1
    assert ("[teardown_probe] error while shutting down: its last messages could not be "
            "delivered") in ended.err
    assert ended.warnings() == [warning("teardown_probe", 1, BOUND)]
