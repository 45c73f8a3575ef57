"""When a silent peer is dead: liveliness makes it suspect, only evidence makes it lost.

A DDS liveliness lease lapses for a dead process, but also for a stopped one (SIGSTOP, a
debugger, a suspended laptop, a swap storm) and for the watcher's own stall: a clock
dropped on a lapse alone runs on free while its peer is still alive, and the run is no
longer the exact model's.  So a lapse only makes a peer *suspect*, and the others keep
waiting for it (the lockstep protocol blocks until it hears from it).  A suspect peer is
declared *lost* only

- at once, when it runs on this host (same boot, network and pid namespaces) and its
  process is gone or a zombie: certain death, the rig runs on as the paper's clock 1 did;
- after `loss_timeout` more seconds of silence when it runs elsewhere (or its identity
  never arrived): a lease can lapse across a network, so this is a judgement, and said
  loudly.

A peer declared lost that shows life again (liveliness regained, a message from it) was
not dead: the run went on without it, so it is no longer exact, and that must be reported.
Pure: the nodes feed it events and wall times (s, monotonic) and act on what it returns.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass

HOST_KEY_ENV = "HUYGENS_HOST_KEY"  # tests only: makes a process look as if on another host
LOSS_TIMEOUT = 10.0  # s; see README "Trust": a LAN's longest stalls, not a dead host's wait
ALIVE, SUSPECT, LOST, FINISHED = "alive", "suspect", "lost", "finished"


@dataclass(frozen=True, slots=True)
class Identity:
    """Where a process runs: a host key and its pid with the pid's start time."""

    host: str
    pid: int
    start: int  # /proc/<pid>/stat field 22 (clock ticks since boot): tells a reused pid

    def to_json(self) -> str:
        return json.dumps({"host": self.host, "pid": self.pid, "start": self.start})

    @classmethod
    def from_json(cls, text: str) -> Identity | None:
        try:
            d = json.loads(text)
            return cls(str(d["host"]), int(d["pid"]), int(d["start"]))
        except (ValueError, KeyError, TypeError):
            return None


def host_key() -> str:
    """Same key, same kernel view of pids: boot id plus network and pid namespaces."""
    override = os.environ.get(HOST_KEY_ENV)
    if override:
        return override
    try:
        boot = open("/proc/sys/kernel/random/boot_id").read().strip()
        net = os.stat("/proc/self/ns/net").st_ino
        pid = os.stat("/proc/self/ns/pid").st_ino
    except OSError:
        return f"unknown-{os.getpid()}"  # no /proc: never take another process for ours
    return f"{boot}/{net}/{pid}"


def _stat(pid: int) -> tuple[str, int] | None:
    """(state letter, start time) of a process, None if there is none."""
    try:
        text = open(f"/proc/{pid}/stat").read()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[1].split()
    return fields[0], int(fields[19])


def own_identity() -> Identity:
    st = _stat(os.getpid())
    return Identity(host_key(), os.getpid(), st[1] if st else 0)


def process_state(ident: Identity) -> str:
    """'dead', 'stopped' (T/t: SIGSTOP, a debugger) or 'alive', for a process on this host."""
    st = _stat(ident.pid)
    if st is None or st[1] != ident.start or st[0] in "ZXx":
        return "dead"
    return "stopped" if st[0] in "Tt" else "alive"


@dataclass(frozen=True, slots=True)
class Verdict:
    """Something the node must act on: a peer lost, back, or still waited for."""

    kind: str  # "lost", "revived", "waiting", "resumed"
    peer: int
    why: str


class PeerWatch:
    """The watcher's view of its peers (indices into `names`; `me` is never watched)."""

    def __init__(self, names: Sequence[str], *, me: int | None = None, loss_timeout: float,
                 lease: float, host: str | None = None,
                 probe: Callable[[Identity], str] = process_state) -> None:
        self.names = list(names)
        self.me = me
        self.loss_timeout = float(loss_timeout)
        self.lease = float(lease)
        self.host = host_key() if host is None else host
        self.probe = probe
        n = len(self.names)
        self.state = [ALIVE] * n
        self.ident: list[Identity | None] = [None] * n
        self.since = [0.0] * n  # when it became suspect
        self._next_word = [0.0] * n  # when to say again that we wait for it
        self._last_check: float | None = None
        self.revived: list[str] = []  # why the run is not exact, one line per revival

    def identity(self, k: int, ident: Identity | None) -> None:
        self.ident[k] = ident

    def local(self, k: int) -> bool:
        ident = self.ident[k]
        return ident is not None and ident.host == self.host

    def lapsed(self, k: int, now: float, *, spoke: bool = True) -> None:
        """Its liveliness lease lapsed: suspect, nothing more.

        Not before it has spoken (`spoke`: a message of it was taken): while processes
        start, a lease lapses for want of CPU, and a peer never heard is not yet part of
        the run (the nodes' startup_timeout covers one that never comes).
        """
        if k != self.me and self.state[k] == ALIVE and spoke:
            self.state[k] = SUSPECT
            self.since[k] = self._next_word[k] = now

    def finished(self, k: int) -> None:
        """It said it is done: its going quiet from now on is expected."""
        if self.state[k] in (ALIVE, SUSPECT):
            self.state[k] = FINISHED

    def lost(self, k: int) -> bool:
        return self.state[k] == LOST

    def alive(self, k: int, now: float, how: str) -> Verdict | None:
        """Evidence of life: liveliness regained, or a message taken after the loss."""
        if self.state[k] == SUSPECT:
            self.state[k] = ALIVE
            return Verdict("resumed", k, f"{self.names[k]} is back after "
                           f"{now - self.since[k] + self.lease:.1f} s of silence")
        if self.state[k] == LOST and not any(r.startswith(self.names[k] + " ")
                                             for r in self.revived):
            why = (f"{self.names[k]} was declared lost but is alive ({how}): "
                   "the others ran on without it")
            self.revived.append(why)
            return Verdict("revived", k, why)
        return None

    def check(self, now: float) -> list[Verdict]:
        """Suspects now lost, or still waited for (said once, and every 10 s on this host)."""
        if self._last_check is not None and now - self._last_check > self.lease:
            # We were stalled ourselves: nobody's silence can be judged over our own.
            for k, s in enumerate(self.state):
                if s == SUSPECT:
                    self.since[k] = now
        self._last_check = now
        out = []
        for k, s in enumerate(self.state):
            if s == SUSPECT and (v := self._judge(k, now)) is not None:
                out.append(v)
        return out

    def _judge(self, k: int, now: float) -> Verdict | None:
        name, ident, silent = self.names[k], self.ident[k], now - self.since[k] + self.lease
        if ident is not None and self.local(k):
            state = self.probe(ident)
            if state == "dead":
                return Verdict("lost", k, f"{name}'s process {ident.pid} is gone")
            if now < self._next_word[k]:
                return None
            self._next_word[k] = now + 10.0
            return Verdict("waiting", k, f"{name} silent for {silent:.1f} s (process "
                           f"{ident.pid} {state} on this host): waiting for it")
        where = "another host" if ident is not None else "a host that never said who it is"
        if now - self.since[k] >= self.loss_timeout:
            return Verdict("lost", k, f"{name} silent for {silent:.1f} s on {where} "
                           f"(loss_timeout {self.loss_timeout:g} s)")
        if now < self._next_word[k]:
            return None
        self._next_word[k] = float("inf")
        return Verdict("waiting", k, f"{name} silent on {where}: waiting up to "
                       f"{self.loss_timeout:g} s more before declaring it lost")

    def declare(self, k: int) -> None:
        self.state[k] = LOST
