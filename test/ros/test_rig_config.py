"""The run's config check across hosts: the hash, and what each node refuses."""

from __future__ import annotations

import pytest

from huygens_ros.ros.rig_config import (
    ENV,
    Announcement,
    ConfigCheck,
    ConfigMismatch,
    RigConfig,
    run_hash,
)

NODES = ("clock_1", "clock_2", "photogate", "analyzer")
RUN: dict[str, dict[str, object]] = {
    "clock_1": {"omega": 4.48814, "periods": 3000}, "clock_2": {"omega": 4.48784},
    "photogate": {"seed": 1}, "analyzer": {"record": "", "summary_file": "", "window": 10},
}


def check(node: str = "clock_2", digest: str = "abc") -> ConfigCheck:
    return ConfigCheck(Announcement(node, "host-b", 20, digest), NODES)


def test_the_hash_covers_every_node_but_not_what_is_one_hosts_own() -> None:
    base = run_hash(RUN)
    analyzer = {**RUN["analyzer"], "record": "runs/b", "summary_file": "s",
                "run_info": '{"config_file": "/x"}'}
    local: dict[str, dict[str, object]] = {**RUN, "analyzer": analyzer}
    assert run_hash(local) == base
    other: dict[str, dict[str, object]] = {**RUN, "clock_2": {"omega": 4.48785}}
    assert run_hash(other) != base
    assert run_hash(RUN, version="9.9.9") != base
    assert run_hash(dict(reversed(list(RUN.items())))) == base  # order is not content


def test_agreeing_nodes_are_heard_and_counted() -> None:
    c = check()
    assert c.missing() == ["clock_1", "photogate", "analyzer"]
    c.hear(Announcement("clock_2", "host-b", 20, "abc"))  # our own, heard back
    c.hear(Announcement("observer", "host-c", 9, "zzz"))  # not a node of the run
    c.hear(Announcement("clock_1", "host-a", 10, "abc"))
    c.hear(Announcement("clock_1", "host-a", 10, "abc"))  # again (a late match)
    assert c.missing() == ["photogate", "analyzer"]


def test_another_config_is_refused_naming_the_node_and_its_host() -> None:
    with pytest.raises(ConfigMismatch) as e:
        check().hear(Announcement("clock_1", "lab-a", 4242, "def"))
    text = str(e.value)
    assert "\n" not in text
    assert "clock_1 (pid 4242 on host lab-a) runs another config (hash def)" in text
    assert "clock_2 here (pid 20 on host host-b, hash abc)" in text


def test_a_node_running_twice_is_refused() -> None:
    c = check()
    c.hear(Announcement("clock_1", "lab-a", 10, "abc"))
    with pytest.raises(ConfigMismatch, match="clock_1 runs twice: pid 10 on host lab-a and "
                       "pid 11 on host lab-c"):
        c.hear(Announcement("clock_1", "lab-c", 11, "abc"))
    with pytest.raises(ConfigMismatch, match="clock_2 runs twice"):
        check().hear(Announcement("clock_2", "lab-c", 11, "abc"))


def test_the_launchers_word_round_trips_and_a_node_by_hand_has_none() -> None:
    rc = RigConfig("abc", NODES)
    assert RigConfig.from_env({ENV: rc.to_env()}) == rc
    assert RigConfig.from_env({}) is None
    with pytest.raises(ConfigMismatch, match=ENV):
        RigConfig.from_env({ENV: "{not json"})


def test_announcements_round_trip_and_garbage_is_none() -> None:
    a = Announcement("clock_1", "lab-a", 10, "abc")
    assert Announcement.from_json(a.to_json()) == a
    assert Announcement.from_json("[1, 2]") is None
    assert Announcement.from_json('{"node": "x"}') is None
