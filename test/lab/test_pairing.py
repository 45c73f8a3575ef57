"""A clock's running period, its missed and doubled crossings, and k-th crossing pairs."""

from __future__ import annotations

import pytest

from huygens_ros.lab.pairing import ClockTrack, Pair
from huygens_ros.lab.plateaus import Plateaus


def test_running_period_is_the_mean_of_the_last_window_periods() -> None:
    c = ClockTrack("clock_1", 2)
    periods = [c.cross(t, True) for t in (0.0, 1.0, 2.5, 3.0, 5.0)]
    assert periods == [None, 1.0, 1.25, 1.0, 1.25]
    assert c.full and c.k == 4 and c.last_t == 5.0
    # Single measured periods and full-window running periods, in the first segment.
    (seg,) = c.segments
    assert seg.interval.n == 4 and seg.running.n == 3


def test_filled_in_drops_double_triggers_and_fills_missed_beams() -> None:
    c = ClockTrack("clock_1", 4)
    assert c.filled_in(0.0) == []
    c.cross(0.0, True)
    assert c.filled_in(0.0) is None  # the same instant again: a double trigger
    for t in (1.0, 2.0):
        c.cross(t, True)
    assert c.filled_in(2.3) is None  # less than half a period on
    assert c.filled_in(5.0) == pytest.approx([3.0, 4.0])  # two beams missed
    assert (c.spurious, c.interpolated) == (2, 2)
    assert c.filled_in(3.2) == []  # within bounds


def pair() -> tuple[ClockTrack, ClockTrack, Pair]:
    ref, other = ClockTrack("clock_1", 10), ClockTrack("clock_2", 10)
    return ref, other, Pair(ref, other, Plateaus(smooth=2, block_size=2, tol=0.3, xtol=0.4))


def test_kth_crossings_pair_whichever_comes_first() -> None:
    ref, other, pr = pair()
    samples = []
    for c, t in ((ref, 0.0), (other, 0.5), (other, 1.7), (ref, 1.0), (ref, 2.0),
                 (other, 2.5)):
        c.cross(t, True)
        samples.append(pr.match(c))
    # Crossing 0 has no period yet; the rest pair k with k, reference first.
    assert samples == [None, None, None, (1, 1.0, 1.0, False, 1.7, pytest.approx(1.2), False),
                       None, (2, 2.0, 1.0, False, 2.5, 1.0, False)]
    first = samples[3]
    assert first is not None
    d, change = pr.add(first)
    assert d == pytest.approx(0.7 / 1.1) and change is None
    assert (pr.n, pr.k, pr.first_d) == (1, 1, d) and pr.p0 == pytest.approx(1.1)


def test_end_clears_the_queues() -> None:
    ref, other, pr = pair()
    ref.cross(0.0, True)
    pr.match(ref)
    assert pr.q_ref
    assert pr.end({"clock": "clock_2", "t": 1.0, "periods": 0, "crossings": 0, "impacts": 0,
                   "last_crossing_t": None, "how": "lost", "detected_by": "node",
                   "segments": {}}) is False
    assert not pr.active and not pr.q_ref and pr.stop is not None
