"""`--per-process K`: which clocks share a process, and what a host is told."""

from __future__ import annotations

import pytest

from huygens_ros.cli import rig
from huygens_ros.errors import ParameterError
from huygens_ros.ros.topics import DEPTH

NAMES = [f"clock_{k + 1}" for k in range(10)]


def test_clocks_are_grouped_k_at_a_time_in_order() -> None:
    hosts = rig.clock_processes(NAMES, 4)
    assert hosts == {"clock_host_1": NAMES[0:4], "clock_host_5": NAMES[4:8],
                     "clock_host_9": NAMES[8:10]}
    assert rig.clock_processes(NAMES, 1) == {n: [n] for n in NAMES}
    # A group of one is a lone clock's process, named for it.
    assert rig.clock_processes(NAMES, 3)["clock_10"] == ["clock_10"]


def test_the_launcher_names_a_host_as_the_host_names_itself() -> None:
    from huygens_ros.nodes import clock_host as composed

    for group in rig.clock_processes(NAMES, 4).values():
        assert rig.host_name(group) == composed.host_name(group)


def test_a_host_refuses_bad_arguments_in_one_line() -> None:
    from huygens_ros.nodes.clock_host import parse_args

    assert parse_args(["--processes", "3", "clock_1", "clock_2"]) == (["clock_1", "clock_2"], 3)
    assert parse_args(["clock_4"]) == (["clock_4"], 0)
    for bad in ([], ["--processes"], ["--processes", "0", "clock_1"], ["clock_0"],
                ["clock_1", "clock_1"], ["photogate"]):
        with pytest.raises(ParameterError):
            parse_args(bad)


def test_many_clocks_shrink_the_flow_lead_to_what_the_queues_hold() -> None:
    period = 1.4
    assert rig.in_flight_lead(2, period) > 100.0  # the default stands
    lead = rig.in_flight_lead(32, period)
    # 5/4 of the lead in flight, every clock's impacts in one reader's queue of DEPTH.
    assert 1.25 * lead * 32 / period <= 0.8 * DEPTH + 1e-9
    args = rig.parser().parse_args(["run", "--clocks", "32", "--per-process", "32"])
    nodes, _ = rig.plan(args)
    lead_7, lead_a = nodes["clock_7"]["flow_lead"], nodes["analyzer"]["flow_lead"]
    assert isinstance(lead_7, float) and lead_7 == lead_a and lead_7 < 100.0


def test_the_clock_cap_is_32() -> None:
    with pytest.raises(SystemExit):
        rig.parser().parse_args(["run", "--clocks", "33"])
    args = rig.parser().parse_args(["run", "--clocks", "32"])
    assert args.clocks == 32 and rig.per_process(args) == 32


def _per_process(*argv: str) -> int:
    return rig.per_process(rig.parser().parse_args(["run", *argv]))


def test_by_default_the_pair_runs_apart_and_more_clocks_together() -> None:
    """The paper's pair: each clock its own process (a clock can be stopped or killed on
    its own); from three clocks on, every clock in one process (one exact sub-wall)."""
    assert _per_process() == 1
    assert _per_process("--clocks", "2", "--per-process", "auto") == 1
    assert _per_process("--clocks", "3") == 3
    assert _per_process("--clocks", "16") == 16
    assert _per_process("--clocks", "16", "--per-process", "1") == 1
    assert _per_process("--clocks", "16", "--per-process", "5") == 5
    # Over several hosts each clock is its own process (a host knows only its own).
    assert _per_process("--clocks", "4", "--nodes", "clock_1", "--domain-id", "7") == 1


@pytest.mark.parametrize("bad", ["0", "33", "all", "-1", ""])
def test_a_bad_per_process_is_refused(bad: str) -> None:
    with pytest.raises(SystemExit):
        rig.parser().parse_args(["run", "--per-process", bad])
