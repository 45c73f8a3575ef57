"""The analysis gets its inputs in simulated-time order, and only once none can overtake them."""

from __future__ import annotations

import numpy as np

from huygens_ros.lab.sequencer import CROSSING, STOP, Sequencer


def released(seq: Sequencer) -> list[tuple[float, int, int, str]]:
    return list(seq.ready())


def test_nothing_is_released_before_the_gate_speaks() -> None:
    seq = Sequencer(2)
    seq.crossing(0, 1.0)
    seq.stop(1, 0.5, "hold")
    assert released(seq) == [] and seq.pending == 2


def test_inputs_come_out_in_time_then_crossings_before_stops_then_clock_order() -> None:
    seq = Sequencer(3)
    seq.stop(2, 2.0, "hold")
    seq.crossing(2, 2.0)
    seq.stop(0, 2.0, "run_down")
    seq.crossing(1, 2.0)
    seq.crossing(0, 3.0)
    seq.crossing(0, 1.0)
    seq.crossing(2, 0.5)
    seq.gate(3.0, [2, 1, 2], done=False)
    assert released(seq) == [
        (0.5, CROSSING, 2, ""), (1.0, CROSSING, 0, ""), (2.0, CROSSING, 1, ""),
        (2.0, CROSSING, 2, ""), (2.0, STOP, 0, "run_down"), (2.0, STOP, 2, "hold"),
        (3.0, CROSSING, 0, ""),
    ]
    assert seq.pending == 0


def test_only_what_is_at_or_before_the_mark_is_released() -> None:
    seq = Sequencer(2)
    for t in (4.0, 1.0, 3.0, 2.0):
        seq.crossing(0, t)
    seq.stop(1, 2.5, "hold")
    seq.gate(2.5, [4, 0], done=False)
    assert [(t, kind) for t, kind, _, _ in released(seq)] == [
        (1.0, CROSSING), (2.0, CROSSING), (2.5, STOP)]
    assert seq.pending == 2
    assert released(seq) == []  # the mark has not moved
    seq.gate(3.5, [4, 0], done=False)
    assert released(seq) == [(3.0, CROSSING, 0, "")]


def test_nothing_is_released_while_a_counted_crossing_is_missing() -> None:
    seq = Sequencer(2)
    seq.crossing(0, 1.0)
    seq.stop(1, 0.2, "hold")
    seq.gate(5.0, [1, 1], done=False)  # the gate sent clock 1's crossing too: not here yet
    assert released(seq) == []
    seq.gate(6.0, [1, 1], done=True)  # not even when the gate is done
    assert released(seq) == []
    seq.crossing(1, 0.7)
    assert released(seq) == [(0.2, STOP, 1, "hold"), (0.7, CROSSING, 1, ""),
                             (1.0, CROSSING, 0, "")]


def test_done_releases_everything() -> None:
    seq = Sequencer(2)
    seq.crossing(0, 1.0)
    seq.crossing(1, 9.0)
    seq.stop(0, 50.0, "run_down")
    seq.gate(2.0, [1, 1], done=False)
    assert len(released(seq)) == 1
    seq.gate(2.0, [1, 1], done=True)
    assert [t for t, *_ in released(seq)] == [9.0, 50.0]
    assert seq.pending == 0


def test_ungated_releases_at_once() -> None:
    seq = Sequencer(2, gated=False)
    seq.crossing(1, 5.0)
    assert released(seq) == [(5.0, CROSSING, 1, "")]
    seq.stop(0, 1.0, "hold")
    seq.crossing(0, 0.5)
    assert released(seq) == [(0.5, CROSSING, 0, ""), (1.0, STOP, 0, "hold")]


def test_a_shuffled_stream_comes_out_sorted_whatever_the_arrival_order() -> None:
    rng = np.random.default_rng(0)
    events = [(float(t), CROSSING, int(c), "") for t, c in
              zip(rng.uniform(0, 100, 300).round(1), rng.integers(0, 3, 300), strict=True)]
    events += [(float(t), STOP, int(c), "hold") for t, c in
               zip(rng.uniform(0, 100, 20).round(1), rng.integers(0, 3, 20), strict=True)]
    for _ in range(3):
        order = rng.permutation(len(events))
        seq = Sequencer(3)
        out: list[tuple[float, int, int, str]] = []
        for k, idx in enumerate(order):
            t, kind, c, how = events[idx]
            if kind == CROSSING:
                seq.crossing(c, t)
            else:
                seq.stop(c, t, how)
            if k % 7 == 0:
                # The gate's status: a mark below every input still on its way, and the
                # crossings of each clock it had sent by then.
                waiting = [events[j][0] for j in order[k + 1 :]]
                mark = min(waiting, default=100.0) - 0.05
                sent = [sum(e[1] == CROSSING and e[2] == j and e[0] <= mark for e in events)
                        for j in range(3)]
                seq.gate(mark, sent, done=False)
                out += released(seq)
        assert 0 < len(out) < len(events)
        seq.gate(100.0, [sum(e[1] == CROSSING and e[2] == j for e in events) for j in range(3)],
                 done=True)
        out += released(seq)
        assert out == sorted(events, key=lambda e: (e[0], e[1], e[2]))


def test_a_stop_the_gate_saw_first_still_falls_where_it_happened() -> None:
    """The gate's status overtook clock 1's stop on the wire: its mark is past the stop,
    but clock 1 has shown itself running only up to 2.0, so what follows waits for it."""
    seq = Sequencer(2, watch_stops=True)
    for t in (1.0, 2.0, 3.0, 4.0):
        seq.crossing(0, t)
    seq.crossing(1, 1.5)
    seq.running(0, 4.0)
    seq.running(1, 2.0)  # its last kick
    seq.gate(4.0, [4, 1], done=False)
    assert [t for t, *_ in released(seq)] == [1.0, 1.5, 2.0]
    seq.stop(1, 2.0, "hold")
    seq.settled(1)
    assert released(seq) == [(2.0, STOP, 1, "hold"), (3.0, CROSSING, 0, ""),
                             (4.0, CROSSING, 0, "")]


def test_a_clock_that_has_not_spoken_holds_everything_back() -> None:
    seq = Sequencer(2, watch_stops=True)
    seq.crossing(0, 1.0)
    seq.running(0, 1.0)
    seq.gate(2.0, [1, 0], done=False)
    assert released(seq) == []
    seq.running(1, 0.0)  # its first status, at t = 0
    assert released(seq) == []
    seq.running(1, 1.0)
    assert released(seq) == [(1.0, CROSSING, 0, "")]


def _released_by_definition(heap: list[tuple[float, int, int, str]], received: list[int],
                            sent: list[int] | None, mark: float, done: bool,
                            running_at: list[float]) -> list[tuple[float, int, int, str]]:
    """What `ready` must release, from the rule itself (no bookkeeping)."""
    if sent is None or any(r < s for r, s in zip(received, sent, strict=False)):
        return []
    limit = min(np.inf if done else mark, *running_at)
    return [e for e in sorted(heap) if e[0] <= limit]


def test_what_is_released_is_the_rule_whatever_the_order_of_calls() -> None:
    """The sequencer's counts kept as it goes agree with the rule computed afresh, over
    random streams of crossings, stops, running times and gate statuses."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        n = int(rng.integers(1, 5))
        seq = Sequencer(n, watch_stops=bool(rng.integers(2)))
        held: list[tuple[float, int, int, str]] = []
        received, sent = [0] * n, None
        for _ in range(60):
            op, k, t = int(rng.integers(5)), int(rng.integers(n)), float(rng.integers(40))
            if op == 0:
                seq.crossing(k, t)
                received[k] += 1
                held.append((t, CROSSING, k, ""))
            elif op == 1:
                seq.stop(k, t, "stopped")
                held.append((t, STOP, k, "stopped"))
            elif op == 2:
                seq.running(k, t)
            elif op == 3:
                sent = [int(x) for x in rng.integers(0, 4, size=n)]
                seq.gate(t, sent, done=bool(rng.integers(4) == 0))
            else:
                seq.settled(k)
            want = _released_by_definition(held, received, sent, seq.mark, seq.done,
                                           seq.running_at)
            got = [(t_, kind, c, how) for t_, kind, c, how in seq.ready()]
            assert sorted(got) == want
            for e in want:
                held.remove(e)
