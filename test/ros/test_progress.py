"""The clocks' progress as a node sees it: done, all in, lost, the watermark; acks, the
progress line, playback's shortfall; states sent again, stalls.  Pure: no ROS."""

from __future__ import annotations

import math

import pytest

from huygens_ros.ros.progress import (
    Acks,
    ClockProgress,
    Every,
    Refresh,
    Stall,
    missing,
    progress_line,
    shortfall,
)
from huygens_ros.sim.lockstep import NEVER, NO_END, ClockState, Status


def status(state: ClockState, *, kicks: int = 0, motion: int = 0, index: int = 0) -> Status:
    return Status(index, NEVER, kicks, state, NO_END, motion, 0, (0, 0, 0))


def test_a_clock_is_all_in_when_done_and_its_messages_are_taken() -> None:
    c = ClockProgress(3, counts_impacts=True)
    assert not c.done(0) and not c.all_in(0)
    assert c.on_status(0, status(ClockState.DONE, kicks=2, motion=1)) is None
    assert c.done(0) and not c.all_in(0)  # nothing of it taken yet
    c.on_motion(0, 5.0)
    c.on_impact(0)
    assert not c.all_in(0)  # one kick short
    c.on_impact(0)
    assert c.all_in(0)
    before = status(ClockState.DONE, kicks=2, motion=1)
    c.on_status(1, before)
    assert c.on_status(1, status(ClockState.RUNNING)) is before
    assert not c.done(1)


def test_impacts_count_only_for_a_node_that_hears_them() -> None:
    gate = ClockProgress(2, counts_impacts=False)
    gate.on_status(0, status(ClockState.DONE, kicks=40, motion=1))
    gate.on_motion(0, 1.0)
    assert gate.all_in(0)


def test_finished_when_every_clock_is_all_in_or_lost() -> None:
    c = ClockProgress(2, counts_impacts=False)
    c.on_status(0, status(ClockState.DONE, motion=1))
    c.on_motion(0, 3.0)
    assert not c.finished()  # clock_2 has said nothing
    c.lose(1)
    assert c.finished()
    c.on_status(0, status(ClockState.DONE, motion=2))  # it announced one more motion message
    assert not c.finished()


def test_the_watermark_waits_for_a_running_clocks_impacts() -> None:
    """Its motion in but its impacts behind (lost on the way, to be repaired): acking the
    motion would let the clocks run on, and the repair would come as one burst, more than
    a reader that keeps the last DEPTH holds (16 clocks in one process lost 6,000 so)."""
    c = ClockProgress(2, counts_impacts=True)
    for k in range(2):
        c.on_status(k, status(ClockState.RUNNING, index=k))
        c.on_motion(k, 10.0)
        c.on_impact(k, 10.0)
    assert c.watermark(until_motion=False) == 10.0
    c.on_motion(1, 20.0)
    c.on_impact(1, 12.0)
    c.on_motion(0, 20.0)
    assert c.watermark(until_motion=False) == 10.0  # clock_1's impacts stop at 10 s
    c.on_impact(0, 20.0)
    assert c.watermark(until_motion=False) == 12.0
    # A stopped clock kicks no more, its motion runs on: its impacts hold nothing back.
    c.on_status(0, status(ClockState.STOPPED, motion=2))
    c.on_motion(0, 30.0)
    c.on_impact(1, 20.0)
    assert c.watermark(until_motion=True) == 20.0
    # Nor for a node that does not hear them (the photogate).
    gate = ClockProgress(1, counts_impacts=False)
    gate.on_motion(0, 5.0)
    assert gate.watermark(until_motion=False) == 5.0


def test_watermark_is_the_least_of_the_clocks_still_going() -> None:
    c = ClockProgress(3, counts_impacts=False)
    for k, end in enumerate((7.0, 4.0, 9.0)):
        c.on_motion(k, end)
    assert c.watermark(until_motion=False) == 4.0
    c.on_motion(1, None)  # an empty motion message moves nothing
    assert c.motion[1] == 2 and c.watermark(until_motion=False) == 4.0
    c.lose(1)
    assert c.watermark(until_motion=False) == 7.0
    # A stopped clock whose announced motion is not all in holds back only the photogate.
    c.on_status(0, status(ClockState.STOPPED, motion=3))
    assert c.watermark(until_motion=False) == 9.0
    assert c.watermark(until_motion=True) == 7.0
    c.on_motion(0, 7.5)
    assert c.watermark(until_motion=True) == 7.5  # one message of its three still to come
    c.on_motion(0, 8.0)
    assert c.watermark(until_motion=True) == 9.0
    # None going: the latest motion of all, lost or not.
    c.on_status(2, status(ClockState.DONE))
    assert c.watermark(until_motion=True) == 9.0 == c.end


def test_acks_come_each_quarter_of_the_lead() -> None:
    a = Acks(100.0)
    assert a.due(0.0) and a.acked == 0.0
    assert not a.due(24.9)
    assert a.due(25.0) and a.acked == 25.0
    assert not a.due(49.0)
    assert a.due(80.0) and not a.due(100.0)
    assert Acks(100.0).acked == -math.inf


def test_every_is_due_once_per_interval() -> None:
    e = Every(2.0, first=10.0)
    assert [e.due(t) for t in (9.9, 10.0, 11.9, 12.0, 13.5, 14.0)] == [
        False, True, False, True, False, True]


def test_progress_line() -> None:
    assert progress_line(kicks=120, sim=240.4, elapsed=2.0, delay=-0.4841) == (
        "period 120  t = 240 s  sim/real = 120x  delay = -0.484 periods")
    assert progress_line(kicks=0, sim=0.0, elapsed=0.0, delay=None).endswith("delay = n/a periods")


@pytest.mark.parametrize(("counts", "short"), [
    ({"/a": 3, "/b": 1}, {"/b": (1, 2)}),
    ({"/a": 3, "/b": 2}, {}),
    ({}, {"/a": (0, 3), "/b": (0, 2)}),
])
def test_missing_says_what_playback_still_lacks(counts: dict[str, int],
                                                 short: dict[str, tuple[int, int]]) -> None:
    assert missing({"/a": 3, "/b": 2}, counts) == short


def test_shortfall_in_words() -> None:
    assert shortfall({"/wall/impacts": (10, 12), "/clock": (0, 1)}) == (
        "/wall/impacts 10 of 12, /clock 0 of 1")


def test_a_state_is_sent_again_only_after_a_silence() -> None:
    r = Refresh(1.0, now=0.0)
    assert not r.due(0.5)
    r.sent(1.0)  # a send of its own restarts the silence
    assert not r.due(1.5)
    assert r.due(2.0) and not r.due(2.5) and r.due(3.0)


def test_a_stall_warns_once_then_ends_and_new_data_restarts_it() -> None:
    s = Stall(limit=30.0, warn=10.0, now=0.0)
    s.saw(0, 0.0)
    s.saw(0, 9.0)  # the same stamp again (a state sent again) is no progress
    assert s.idle(9.0) == 9.0 and not s.warn_due(9.0)
    assert s.warn_due(10.0) and not s.warn_due(11.0) and not s.over(29.0)
    s.saw(5, 29.0)
    assert s.idle(30.0) == 1.0 and not s.over(58.0) and s.over(59.0)
    assert s.warn_due(40.0)  # a new stall warns again
    assert Stall(limit=3.0, now=0.0).warn_due(3.0)  # never warned later than it ends


def test_behind_names_what_each_clock_has_sent() -> None:
    c = ClockProgress(3, counts_impacts=True)
    c.on_status(0, status(ClockState.RUNNING))
    c.on_motion(0, 2.5)
    c.on_impact(0, 2.0)
    c.on_status(1, status(ClockState.DONE, kicks=4, motion=2, index=1))
    c.on_motion(1, 3.0)
    assert c.behind(["a", "b", "c"]) == [
        "a (running; impacts to t = 2.000 s, motion to t = 2.500 s)",
        "b (done, 1 of 2 motion messages and 0 of 4 impacts in; impacts to t = 0.000 s, "
        "motion to t = 3.000 s)",
        "c (no status yet; impacts to t = 0.000 s, motion to t = 0.000 s)",
    ]
    c.lose(2)
    assert len(c.behind(["a", "b", "c"])) == 2
