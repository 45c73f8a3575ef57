"""How the launcher judges its children's ends, and what ties them to it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

from huygens_ros.cli.processes import Node, Processes, child_setup

# Ends by the signal itself, as a node still importing would (no handler yet).
SLEEPER = [sys.executable, "-c", "import signal, time; signal.signal(signal.SIGINT, "
           "signal.SIG_DFL); print('ready', flush=True); time.sleep(60)"]


def _sleeper() -> subprocess.Popen[bytes]:
    proc = subprocess.Popen(SLEEPER, start_new_session=True, stdout=subprocess.PIPE)
    assert proc.stdout is not None and proc.stdout.readline().strip() == b"ready"
    return proc


def _wait(proc: subprocess.Popen[bytes] | subprocess.Popen[str], timeout: float = 20) -> int:
    return proc.wait(timeout=timeout)


def test_a_node_stopped_by_us_is_interrupted_not_failed() -> None:
    procs = Processes(dict(os.environ))
    ours, other = Node("ours", _sleeper()), Node("other", _sleeper())
    procs.nodes += [ours, other]
    os.kill(other.proc.pid, signal.SIGKILL)  # died on its own, as far as we know
    _wait(other.proc)
    procs.signal_all(signal.SIGINT)
    assert _wait(ours.proc) == -signal.SIGINT
    assert procs.failures() == ["other (signal 9)"]


_PARENT = textwrap.dedent("""
    import subprocess, sys, time
    from huygens_ros.cli.processes import child_setup
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"],
                             preexec_fn=child_setup())
    print(child.pid, flush=True)
    time.sleep(60)
""")


def test_a_child_gets_sigterm_when_its_launcher_is_killed() -> None:
    parent = subprocess.Popen([sys.executable, "-c", _PARENT], stdout=subprocess.PIPE,
                              text=True)
    assert parent.stdout is not None
    child = int(parent.stdout.readline())
    parent.kill()
    _wait(parent)
    deadline = time.monotonic() + 10
    while os.path.exists(f"/proc/{child}") and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not os.path.exists(f"/proc/{child}")


def test_a_child_ignores_sigint_until_it_catches_it() -> None:
    r = subprocess.run([sys.executable, "-c",
                        "import signal; print(signal.getsignal(signal.SIGINT) == signal.SIG_IGN)"],
                       preexec_fn=child_setup(), capture_output=True, text=True, timeout=20)
    assert r.stdout.strip() == "True"
