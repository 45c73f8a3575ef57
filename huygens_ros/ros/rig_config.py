"""One run's config, as every host of it must have it: a hash, and who checks it.

A run split over hosts (`huygens-rig run --nodes ...` on each) is one exact model only if
every host starts its nodes from the same parameters: a clock_2 started with another omega
than its peers think it has, or another --periods, gives a run that is no one's.  So the
launcher hashes the effective parameters of the whole run (every node's, not only the
ones it starts) and gives the hash to its nodes; each node announces it on the latched
`/rig/config` with who and where it is, and refuses to go on, in one line, when another
node of the run announces another hash (or the same node runs twice).  What only one host
has (where the analyzer records, where its summary goes) is not part of the hash.  Pure:
the nodes move the announcements (nodes/common.py).
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from huygens_ros import __version__
from huygens_ros.errors import HuygensError

TOPIC = "/rig/config"
ENV = "HUYGENS_RIG_CONFIG"  # what the launcher gives its nodes (JSON: hash and run nodes)
# The host's own, or derived from what is hashed: the bag's description names the config
# file by its path, and the predictions follow from the clocks' parameters.
HOST_LOCAL = frozenset({"record", "summary_file", "run_info", "predictions"})


class ConfigMismatch(HuygensError):
    """Another node of the run was started with another config, or a node runs twice."""


def run_hash(nodes: Mapping[str, Mapping[str, object]], version: str = __version__) -> str:
    """The hash of every node's effective parameters (and of the version that runs them)."""
    shared = {name: {k: v for k, v in values.items() if k not in HOST_LOCAL}
              for name, values in nodes.items()}
    text = json.dumps({"version": version, "nodes": shared}, sort_keys=True,
                      separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True, slots=True)
class RigConfig:
    """What a launched node knows of the run: its config hash and every node's name."""

    digest: str
    nodes: tuple[str, ...]

    def to_env(self) -> str:
        return json.dumps({"hash": self.digest, "nodes": list(self.nodes)})

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> RigConfig | None:
        """The launcher's word, or None for a node started by hand (nothing to check)."""
        text = (os.environ if environ is None else environ).get(ENV, "")
        if not text:
            return None
        try:
            d = json.loads(text)
            return cls(str(d["hash"]), tuple(str(n) for n in d["nodes"]))
        except (ValueError, KeyError, TypeError):
            raise ConfigMismatch(f"{ENV} is not a run's config: {text[:60]!r}") from None


@dataclass(frozen=True, slots=True)
class Announcement:
    """One node's word on /rig/config: who, where, with which config."""

    node: str
    host: str
    pid: int
    digest: str

    def to_json(self) -> str:
        return json.dumps({"node": self.node, "host": self.host, "pid": self.pid,
                           "hash": self.digest})

    @classmethod
    def from_json(cls, text: str) -> Announcement | None:
        try:
            d = json.loads(text)
            return cls(str(d["node"]), str(d["host"]), int(d["pid"]), str(d["hash"]))
        except (ValueError, KeyError, TypeError):
            return None

    @property
    def where(self) -> str:
        return f"pid {self.pid} on host {self.host}"


def own(node: str, digest: str) -> Announcement:
    return Announcement(node, socket.gethostname(), os.getpid(), digest)


class ConfigCheck:
    """A node's check of the others' announcements against its own."""

    def __init__(self, me: Announcement, nodes: Iterable[str], *,
                 also: Iterable[Announcement] = ()) -> None:
        """`also`: the other nodes of this process (a host of several clocks) beside `me`."""
        self.me = me
        self.mine = {a.node: a for a in (me, *also)}
        self.nodes = tuple(nodes)
        self.heard: dict[str, Announcement] = {}

    def hear(self, a: Announcement) -> None:
        """Take one announcement; a ConfigMismatch names the node and host that differ."""
        if self.mine.get(a.node) == a:
            return  # our own, heard back
        if a.node not in self.nodes:
            return  # not a node of this run (a player, an observer): none of our business
        if a.digest != self.me.digest:
            raise ConfigMismatch(
                f"{a.node} ({a.where}) runs another config (hash {a.digest}) than "
                f"{self.me.node} here ({self.me.where}, hash {self.me.digest}): every host "
                "must run the same version with the same --config, --clocks, --periods, "
                "--seed and --rate")
        first = self.mine.get(a.node) or self.heard.get(a.node)
        if first is not None and first != a:
            raise ConfigMismatch(f"{a.node} runs twice: {first.where} and {a.where} (give "
                                 "each node to one host's --nodes only)")
        self.heard[a.node] = a

    def missing(self) -> list[str]:
        """The run's nodes not heard from yet."""
        return [n for n in self.nodes if n not in self.mine and n not in self.heard]
