"""--scene and --live on the launcher's command line: refused in one line before anything
starts when they cannot work, and wired into the run as the nodes expect."""

from __future__ import annotations

import argparse
import socket

import pytest

from huygens_ros.cli import rig


def one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


def test_a_live_port_in_use_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with socket.create_server(("127.0.0.1", 0)) as held:
        port = held.getsockname()[1]
        assert rig.main(["run", "--periods", "5", "--live", str(port)]) == 2
    line = one_line(capsys)
    assert f"--live {port} --live-address 127.0.0.1: cannot listen there" in line


def test_a_live_address_not_of_this_machine_is_refused(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # TEST-NET-1 (RFC 5737): never an address of this host, so bind fails without traffic.
    assert rig.main(["run", "--periods", "5", "--live", "0", "--live-address",
                     "192.0.2.1"]) == 2
    assert "--live-address 192.0.2.1: cannot listen there" in one_line(capsys)


@pytest.mark.parametrize("argv, text", [
    (["--live", "70000"], "must be <= 65535"),
    (["--scene", "0"], "scene: parameter 'fps' = 0.0 is invalid: must be in (0, 1000]"),
    (["--scene", "-1"], "must be >= 0"),
])
def test_bad_view_values_are_one_line(argv: list[str], text: str,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    try:
        code = rig.main(["run", "--periods", "5", *argv])
    except SystemExit as e:  # argparse's own refusal
        code = int(e.code or 0)
    assert code == 2
    assert text in capsys.readouterr().err


def _args(*argv: str) -> argparse.Namespace:
    return rig.parser().parse_args(["run", "--periods", "5", *argv])


def test_scene_is_planned_with_the_clocks_wall_and_recorded() -> None:
    nodes, info = rig.plan(_args("--scene", "--rate", "1"))
    assert nodes["scene"] == {"clocks": 2, "fps": 20.0, "rate": 1.0, "positions": [0.0],
                              "sound_speed": 6420.0}
    assert info["scene"] == {"fps": 20.0}
    assert "scene" in nodes["analyzer"]["run_info"]  # type: ignore[operator]
    plain, plain_info = rig.plan(_args())
    assert "scene" not in plain and "scene" not in plain_info  # old bags' metadata as before


def test_live_binds_loopback_unless_asked_in_the_analyzer_where_one_runs() -> None:
    order: list[str] = ["analyzer", "photogate"]
    nodes: dict[str, dict[str, object]] = {"analyzer": {"clocks": 2}}
    exes: dict[str, str] = {}
    assert rig._live(_args("--live", "0"), nodes, order, exes) == ()
    assert nodes["analyzer"] == {"clocks": 2, "live_port": 0, "live_address": "127.0.0.1"}
    assert order == ["analyzer", "photogate"] and "live" not in nodes and not exes
    # No analyzer here (a playback, a host of a split run): a live node of its own.
    order, nodes = ["player"], {}
    assert rig._live(_args("--live", "0"), nodes, order, exes) == ("live",)
    assert nodes["live"] == {"port": 0, "address": "127.0.0.1"} and order[0] == "live"
    assert exes == {"live": "live"}
    assert rig._live(_args(), {}, [], {}) == ()
