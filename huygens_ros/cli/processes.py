"""Starting nodes the way `ros2 run` does, and stopping every one of them cleanly."""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from huygens_ros.errors import HuygensError

PACKAGE = "huygens_ros"
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def executable(exe: str) -> list[str]:
    """The command `ros2 run huygens_ros <exe>` would run.

    With a ROS 2 install the real `ros2 run` is used.  Without one, the same lookup:
    the package's prefix from the ament index, then <prefix>/lib/huygens_ros/<exe>.
    """
    if shutil.which("ros2"):
        return ["ros2", "run", PACKAGE, exe]
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = get_package_prefix(PACKAGE)
    except PackageNotFoundError:
        raise HuygensError(
            f"package '{PACKAGE}' is not in the ament index (AMENT_PREFIX_PATH): "
            "install it with `make install`") from None
    path = Path(prefix) / "lib" / PACKAGE / exe
    if not os.access(path, os.X_OK):
        raise HuygensError(f"no executable '{exe}' in {path.parent}")
    return [str(path)]


def _libc() -> ctypes.CDLL | None:
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name or "libc.so.6", use_errno=True)
    except OSError:
        return None


_LIBC = _libc() if sys.platform.startswith("linux") else None


def child_setup(*, nice: int = 0) -> Callable[[], None]:
    """What a node's process runs between fork and exec.

    The node gets SIGTERM when the launcher dies, however it dies (SIGKILL included): its
    own session keeps the terminal's Ctrl-C away from it, so without this nothing would
    ever stop it.  SIGTERM is the clean path (the analyzer still finalises its bag).  The
    signal is armed in the child, so a launcher that died between fork and prctl would
    not be noticed: the parent's pid is compared afterwards.  A node started by hand
    never runs this and is not tied to anything.

    SIGINT is ignored until the node's script catches it on its first line (an ignored
    SIGINT makes Python leave it so): a Ctrl-C forwarded while the interpreter is still
    starting can then not end in a KeyboardInterrupt traceback.
    """
    parent = os.getpid()
    libc = _LIBC

    def setup() -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if libc is not None:
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
            if os.getppid() != parent:
                os._exit(128 + signal.SIGTERM)
        if nice:
            os.nice(nice)

    return setup


@dataclass
class Node:
    name: str
    proc: subprocess.Popen[bytes]
    started: float = field(default_factory=time.monotonic)
    interrupted: bool = False  # the launcher sent it a stop signal

    @property
    def code(self) -> int | None:
        return self.proc.poll()


# How a node that was told to stop may end without having failed: its clean exit, or the
# signal itself (a node still importing has no handler yet).
STOPPED_CODES = {0, -signal.SIGINT, -signal.SIGTERM, 128 + signal.SIGINT, 128 + signal.SIGTERM}


class Processes:
    """Children in their own sessions: Ctrl-C reaches them only through us, once."""

    def __init__(self, env: dict[str, str]) -> None:
        # The interpreter's bin/ first, so scripts' `#!/usr/bin/env python3` is this venv's.
        path = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
        self.env = {**env, "PATH": path, "PYTHONUNBUFFERED": "1"}
        self.nodes: list[Node] = []

    def start(self, exe: str, name: str, params_file: Path, *extra: str,
              nice: int = 0, env: dict[str, str] | None = None,
              args: Sequence[str] = (), rename: bool = True) -> Node:
        """`name`: the node's (remapped with __node:=), or with `rename` off the process's
        only (a host of several nodes, each named by its code; `args` name them)."""
        remap = ["-r", f"__node:={name}"] if rename else []
        cmd = [*executable(exe), *args, "--ros-args", *remap,
               "--params-file", str(params_file), *extra]
        proc = subprocess.Popen(cmd, env={**self.env, **(env or {})}, start_new_session=True,
                                stdin=subprocess.DEVNULL, preexec_fn=child_setup(nice=nice))
        node = Node(name, proc)
        self.nodes.append(node)
        return node

    def signal_all(self, sig: int) -> None:
        for n in self.nodes:
            if n.proc.poll() is None:
                n.interrupted = True
                try:
                    os.killpg(n.proc.pid, sig)
                except ProcessLookupError:
                    pass

    def stop(self, *, grace: float = 10.0) -> None:
        """SIGINT (as Ctrl-C would), then SIGTERM, then SIGKILL: nothing is left behind."""
        steps = ((signal.SIGINT, grace), (signal.SIGTERM, 3.0), (signal.SIGUSR1, 0.5),
                 (signal.SIGKILL, 3.0))
        for sig, wait in steps:
            if all(n.proc.poll() is not None for n in self.nodes):
                return
            # SIGUSR1: a node deaf to SIGTERM is stuck below Python; it prints where
            # (faulthandler) before it is killed.
            self.signal_all(sig)
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(n.proc.poll() is None for n in self.nodes):
                time.sleep(0.05)

    def wait_all(self, *, timeout: float, stop: Callable[[], bool] = lambda: False) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(n.proc.poll() is None for n in self.nodes):
            if stop():
                return
            time.sleep(0.05)

    def failures(self) -> list[str]:
        """Nodes that ended badly: an error code, or a signal nobody here sent them."""
        out = []
        for n in self.nodes:
            code = n.proc.poll()
            if code in (0, None) or (n.interrupted and code in STOPPED_CODES):
                continue
            out.append(f"{n.name} ({describe(code)})")
        return out


def describe(code: int) -> str:
    """How a process ended, as the launcher reports it: 'exit code 2', 'signal 9'."""
    return f"signal {-code}" if code < 0 else f"exit code {code}"
