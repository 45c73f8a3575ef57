"""The environment every huygens_ros process starts with: loopback DDS, its own domain.

Fast DDS announces itself by multicast on every interface unless told otherwise; a
digital twin on a lab PC must not talk to the building's network, so loopback is the
default and leaving it is the user's explicit choice (set the variable yourself).
"""

from __future__ import annotations

import errno
import fcntl
import os
import socket
import sys
import tempfile
from collections.abc import Mapping, MutableMapping
from pathlib import Path
from typing import TypeVar, overload

from huygens_ros.errors import HuygensError, ParameterError

# ROS 2's domain ids on Linux: the RTPS ports of 0..101 and 215..232 stay clear of the
# kernel's ephemeral range (32768..60999).  A lease picks from 1..101 by itself: 0 is
# what every ROS 2 process on the machine uses when nobody set ROS_DOMAIN_ID.
DOMAIN_MIN, DOMAIN_MAX = 1, 101
VALID_DOMAINS = (*range(0, 102), *range(215, 233))
VALID_TEXT = "0..101 or 215..232 (ROS 2's domain ids on Linux)"
_LOCK_DIR = Path(tempfile.gettempdir()) / "huygens_ros-domains"

# The RTPS well-known ports (DDSI-RTPS 9.6.1.1): PB + DG * domain + d1 + PG * participant
# is a participant's unicast metatraffic port; Fast DDS binds it on every address.
PB, DG, PG, D1 = 7400, 250, 2, 10
PROBED_PARTICIPANTS = 4
# Fast DDS's reliability timing (see the file); a user's own file wins.
FASTDDS_PROFILE = Path(__file__).with_name("fastdds_profile.xml")
PROFILE_ENV = "FASTDDS_DEFAULT_PROFILES_FILE"


class DomainInUse(HuygensError):
    """No ROS_DOMAIN_ID could be leased (held by a run here, or in use on the wire)."""


_Env = TypeVar("_Env", bound=MutableMapping[str, str])


@overload
def ros_defaults() -> MutableMapping[str, str]: ...
@overload
def ros_defaults(env: _Env) -> _Env: ...
def ros_defaults(env: MutableMapping[str, str] | None = None) -> MutableMapping[str, str]:
    """Set (without overriding the user's choices) what a ROS process here needs.

    In `env` (returned), or else in this process's own environment (os.environ).
    """
    if env is None:
        env = os.environ
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # Measured here: asynchronous publishing costs less CPU (57 against 92 us a publish)
    # but more than doubles the round trip (709 against 295 us); lockstep needs latency.
    env.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS")
    if FASTDDS_PROFILE.is_file():
        env.setdefault(PROFILE_ENV, str(FASTDDS_PROFILE))
    prefix = sys.prefix
    paths = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if prefix not in paths:
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([prefix, *paths])
    return env


def leaves_host(env: Mapping[str, str]) -> bool:
    """Whether DDS may reach other hosts (the user's choice): then packets can be lost,
    and a writer's last samples take longer to be acknowledged."""
    return (env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST") != "LOCALHOST"
            or bool(env.get("ROS_STATIC_PEERS")))


def metatraffic_port(domain: int, participant: int = 0) -> int:
    return PB + DG * domain + D1 + PG * participant


def on_the_wire(domain: int) -> bool:
    """Whether a DDS participant of `domain` already runs on this host.

    Its unicast metatraffic port is bound (participants take the lowest free id, so the
    first few are enough).  This sees runs a lease cannot: started by hand, or by a
    launcher that knows nothing of leases.
    """
    for participant in range(PROBED_PARTICIPANTS):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("0.0.0.0", metatraffic_port(domain, participant)))
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                return True
            raise
        finally:
            s.close()
    return False


class DomainLease:
    """Holds a ROS_DOMAIN_ID for one run, so concurrent runs never hear each other.

    The lease is a Unix socket bound to a name per domain in Linux's abstract namespace:
    whatever TMPDIR or the file system say, one name exists once per network namespace
    (one host, as DDS sees it), and the kernel frees it when the process dies, however it
    dies.  The flock file of earlier versions is taken too, so that runs of both kinds
    keep out of each other's way, unless a process in another network namespace holds it:
    that is another host's lease (the hosts of one run all lease its domain, and two
    namespaces of one machine must lease as two machines).  A domain some other
    participant already uses on the wire is never leased.
    """

    def __init__(self, domain_id: int | None = None) -> None:
        self._sock: socket.socket | None = None
        self._fd: int | None = None
        if domain_id is not None:
            if domain_id not in VALID_DOMAINS:
                raise ParameterError("domain-id", domain_id, VALID_TEXT)
            why = self._try(domain_id)
            if why:
                raise DomainInUse(f"ROS_DOMAIN_ID {domain_id} is taken: {why}")
            self.domain_id = domain_id
            return
        span = DOMAIN_MAX - DOMAIN_MIN + 1
        start = os.getpid() % span
        for k in range(span):
            d = DOMAIN_MIN + (start + k) % span
            if not self._try(d):
                self.domain_id = d
                return
        raise DomainInUse(
            f"no free ROS_DOMAIN_ID in {DOMAIN_MIN}..{DOMAIN_MAX}: every one is held by a "
            "run here or used by DDS participants on this host")

    def _try(self, d: int) -> str:
        """'' with the lease on `d` taken, else why not."""
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            sock.bind(f"\0huygens_ros/domain/{d}")
        except OSError:
            sock.close()
            return "another huygens_ros run on this host holds it"
        fd = _flock(d)
        if fd == -1:
            sock.close()
            return "another huygens_ros run on this host holds it"
        if on_the_wire(d):
            sock.close()
            if fd is not None:
                os.close(fd)
            return f"DDS participants on this host use it (port {metatraffic_port(d)} is bound)"
        self._sock, self._fd = sock, fd
        return ""

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _flock(d: int) -> int | None:
    """The earlier versions' lease file: its fd, -1 if held, None if it cannot be made.

    A directory that cannot be written is no reason to refuse a run: the socket is the
    lease, the file only keeps older launchers away.
    """
    try:
        _LOCK_DIR.mkdir(parents=True, exist_ok=True)
        fd = os.open(_LOCK_DIR / f"{d}.lock", os.O_CREAT | os.O_RDWR, 0o666)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        elsewhere = _held_elsewhere(fd)
        os.close(fd)
        return None if elsewhere else -1
    return fd


def _held_elsewhere(fd: int) -> bool:
    """Whether every holder of the flock on `fd` runs in another network namespace.

    /proc/locks names each holder's pid and the file (device and inode); a holder whose
    namespace cannot be seen counts as this host's.
    """
    st = os.fstat(fd)
    key = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    try:
        mine = os.stat("/proc/self/ns/net").st_ino
        lines = open("/proc/locks").read().splitlines()
    except OSError:
        return False
    holders = [int(f[4]) for f in (ln.split() for ln in lines)
               if len(f) > 5 and f[1] == "FLOCK" and f[5] == key and f[4].isdigit()]
    try:
        return bool(holders) and all(os.stat(f"/proc/{pid}/ns/net").st_ino != mine
                                     for pid in holders)
    except OSError:
        return False
