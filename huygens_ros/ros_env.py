"""The environment every huygens_ros process starts with: loopback DDS, its own domain.

Fast DDS announces itself by multicast on every interface unless told otherwise; a
digital twin on a lab PC must not talk to the building's network, so loopback is the
default and leaving it is the user's explicit choice (set the variable yourself).
"""

from __future__ import annotations

import fcntl
import os
import sys
import tempfile
from pathlib import Path

from huygens_ros.errors import ParameterError

DOMAIN_MIN, DOMAIN_MAX = 1, 101  # ROS 2's safe range for Fast DDS's port arithmetic
_LOCK_DIR = Path(tempfile.gettempdir()) / "huygens_ros-domains"


def ros_defaults(env: dict[str, str] | None = None) -> dict[str, str]:
    """Set (without overriding the user's choices) what a ROS process here needs."""
    env = os.environ if env is None else env
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # Measured here: asynchronous publishing costs less CPU (57 against 92 us a publish)
    # but more than doubles the round trip (709 against 295 us); lockstep needs latency.
    env.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS")
    prefix = sys.prefix
    paths = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if prefix not in paths:
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([prefix, *paths])
    return env  # type: ignore[return-value]


class DomainLease:
    """Holds a ROS_DOMAIN_ID for one run, so concurrent runs never hear each other.

    The lease is an flock on a file per domain id: it vanishes with the process, so a
    killed run never leaves a domain taken.
    """

    def __init__(self, domain_id: int | None = None) -> None:
        _LOCK_DIR.mkdir(parents=True, exist_ok=True)
        self._fd: int | None = None
        if domain_id is not None:
            if not DOMAIN_MIN <= domain_id <= DOMAIN_MAX and domain_id != 0:
                raise ParameterError("domain-id", domain_id, f"{DOMAIN_MIN}..{DOMAIN_MAX}")
            if not self._try(domain_id):
                raise ParameterError("domain-id", domain_id, "a domain no other run here holds")
            self.domain_id = domain_id
            return
        start = DOMAIN_MIN + os.getpid() % (DOMAIN_MAX - DOMAIN_MIN + 1)
        for k in range(DOMAIN_MAX - DOMAIN_MIN + 1):
            d = DOMAIN_MIN + (start - DOMAIN_MIN + k) % (DOMAIN_MAX - DOMAIN_MIN + 1)
            if self._try(d):
                self.domain_id = d
                return
        raise ParameterError("domain-id", None, "free: every domain 1..101 is held by a run")

    def _try(self, d: int) -> bool:
        fd = os.open(_LOCK_DIR / f"{d}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return False
        self._fd = fd
        return True

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
