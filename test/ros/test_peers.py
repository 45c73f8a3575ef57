"""When a silent peer counts as dead: the policy, without ROS."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from huygens_ros.ros.peers import (
    ALIVE,
    LOST,
    SUSPECT,
    Identity,
    PeerWatch,
    Verdict,
    host_key,
    own_identity,
    process_state,
)

NAMES = ["clock_1", "clock_2", "clock_3"]


def watch(states: dict[int, str]) -> PeerWatch:
    return PeerWatch(NAMES, me=0, loss_timeout=10.0, lease=1.0, host="here",
                     probe=lambda ident: states[ident.pid])


def checks(w: PeerWatch, t0: float, t1: float) -> list[Verdict]:
    """Verdicts of a watcher that checks every 0.1 s from t0 to t1, as a node's loop does."""
    out: list[Verdict] = []
    for i in range(round((t1 - t0) / 0.1) + 1):
        out += w.check(t0 + 0.1 * i)
    return out


def test_a_lapse_alone_never_loses_a_live_local_peer() -> None:
    w = watch({2: "stopped"})
    w.identity(1, Identity("here", 2, 0))
    w.lapsed(1, 0.0)
    assert w.state[1] == SUSPECT
    said = [v.kind for v in checks(w, 0.0, 60.0)]
    assert set(said) == {"waiting"} and len(said) == 7  # at once, then every 10 s to 60
    back = w.alive(1, 61.0, "liveliness")
    assert back is not None and back.kind == "resumed"
    assert w.state[1] == ALIVE and not w.revived


def test_a_dead_local_peer_is_lost_at_once() -> None:
    states = {2: "stopped"}
    w = watch(states)
    w.identity(1, Identity("here", 2, 0))
    w.lapsed(1, 0.0)
    assert [v.kind for v in w.check(0.1)] == ["waiting"]
    states[2] = "dead"
    (v,) = w.check(0.2)
    assert v.kind == "lost" and v.peer == 1 and "process 2 is gone" in v.why


def test_a_peer_elsewhere_is_lost_after_the_timeout_and_a_return_is_reported() -> None:
    w = watch({})
    w.identity(2, Identity("there", 7, 0))
    w.lapsed(2, 0.0)
    assert [v.kind for v in checks(w, 0.0, 9.8)] == ["waiting"]
    (v,) = checks(w, 9.9, 10.0)
    assert v.kind == "lost" and "another host" in v.why
    w.declare(2)
    assert w.lost(2) and w.state[2] == LOST
    back = w.alive(2, 12.0, "an impact of it arrived after the loss")
    assert back is not None and back.kind == "revived" and "clock_3" in back.why
    assert w.alive(2, 13.0, "again") is None  # said once
    assert w.revived == [back.why] and w.lost(2)


def test_unknown_identity_counts_as_elsewhere() -> None:
    w = watch({})
    w.lapsed(1, 0.0)
    (v,) = [v for v in checks(w, 0.0, 10.0) if v.kind == "lost"]
    assert "never said who it is" in v.why


def test_the_watchers_own_stall_restarts_every_silence() -> None:
    w = watch({})
    w.identity(1, Identity("there", 7, 0))
    w.check(0.0)
    w.lapsed(1, 0.1)
    w.check(0.2)
    # The watcher itself was stopped for 30 s: the peer's silence is not judged over it.
    assert all(v.kind != "lost" for v in checks(w, 30.0, 39.9))
    assert [v.kind for v in checks(w, 40.0, 40.0)] == ["lost"]


def test_a_finished_peer_is_never_suspect() -> None:
    w = watch({})
    w.finished(1)
    w.lapsed(1, 0.0)
    assert w.check(100.0) == [] and w.alive(1, 100.0, "x") is None


def test_identity_round_trip_and_this_process() -> None:
    me = own_identity()
    assert Identity.from_json(me.to_json()) == me
    assert Identity.from_json("{not json") is None
    assert me.pid == os.getpid() and me.host == host_key()
    assert process_state(me) == "alive"
    assert process_state(Identity(me.host, me.pid, me.start + 1)) == "dead"  # a reused pid


def test_process_state_sees_stopped_and_gone_children() -> None:
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        from huygens_ros.ros.peers import _stat

        st = _stat(child.pid)
        assert st is not None
        ident = Identity(host_key(), child.pid, st[1])
        child.send_signal(19)  # SIGSTOP
        deadline = 0
        while process_state(ident) != "stopped" and deadline < 1000:
            deadline += 1
            os.sched_yield()
        assert process_state(ident) == "stopped"
        child.kill()
        child.wait()
        assert process_state(ident) == "dead"
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()


def test_the_host_key_override_is_for_tests(monkeypatch: pytest.MonkeyPatch) -> None:
    real = host_key()
    assert real.count("/") == 2  # boot id / net ns / pid ns
    monkeypatch.setenv("HUYGENS_HOST_KEY", "elsewhere")
    assert host_key() == "elsewhere" != real


def test_a_lapse_before_the_peer_spoke_is_no_suspicion() -> None:
    """While many processes start on few cores, leases lapse for want of CPU: a peer not
    yet heard from is not yet in the run, so its lapse is no stall (nor, later, a loss)."""
    w = watch({})
    w.lapsed(1, 0.0, spoke=False)
    assert w.state[1] == ALIVE
    assert all(v.kind != "lost" for v in checks(w, 0.0, 30.0))
    w.lapsed(1, 31.0, spoke=True)  # once it has spoken, a lapse counts as before
    assert w.state[1] == SUSPECT
