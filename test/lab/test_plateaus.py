"""Lock detection of one pair, fed delays directly: lock, escape, jumps, stop, drift."""

from __future__ import annotations

import pytest

from huygens_ros.lab.plateaus import BLOCKS, Plateaus

BLOCK = 10


def detector() -> Plateaus:
    return Plateaus(smooth=5, block_size=BLOCK, tol=0.3, xtol=0.45)


def feed(p: Plateaus, delays: list[float], k0: int = 0) -> list[tuple[int, bool]]:
    """The lock changes, as (pair index, new state)."""
    out = []
    for i, d in enumerate(delays):
        change = p.add(k0 + i, float(k0 + i), d, (0.0, 0.0, 2.0))
        if change is not None:
            out.append((k0 + i, change))
    return out


def test_a_steady_delay_locks_once_the_window_is_full_backdated_to_its_start() -> None:
    p = detector()
    assert feed(p, [-0.48] * 200) == [(BLOCKS * BLOCK - 1, True)]
    assert p.locked and p.plateaus == []
    _, coupled, (pl,) = p.so_far(199, 199.0)
    assert pl["start_period"] == 0 and pl["end_period"] == 199 and pl["periods"] == 200
    assert pl["mean_delay"] == pytest.approx(-0.48) and pl["ended_by"] is None
    assert coupled.np == 200
    # Read-only: asking again gives the same, and the state is untouched.
    assert p.so_far(199, 199.0)[2] == [pl] and p.locked and p.plateaus == []


def test_a_smooth_drift_never_locks_even_inside_the_band() -> None:
    p = detector()
    assert feed(p, [0.002 * k for k in range(150)]) == []  # 0.3 periods in all
    free, _, plateaus = p.so_far(149, 149.0)
    assert plateaus == [] and free.n == 150
    assert free.inc / free.ninc == pytest.approx(0.002)


def test_an_escape_ends_the_plateau_and_a_new_one_is_a_jump() -> None:
    p = detector()
    # The smoothed delay (over 5) is 0.45 off the plateau's mean three periods after the
    # step; the next plateau is proved a lock window after its first block.
    assert feed(p, [-0.5] * 100 + [0.5] * 100) == [(49, True), (102, False), (152, True)]
    assert p.escapes == 1
    first, second = p.so_far(199, 199.0)[2]
    # The plateau holds what came before the escape, but ends where the delay left its band.
    assert first["ended_by"] == "escape" and first["end_period"] == 99
    assert first["mean_delay"] == pytest.approx((-0.5 * 100 + 0.5 * 3) / 103)
    assert second["start_period"] == 103 and second["mean_delay"] == 0.5
    (jump,) = p.jumps
    assert jump["size"] == 1 and jump["delta"] == second["mean_delay"] - first["mean_delay"]
    assert jump["period"] == 99 and jump["transition_periods"] == 4


def test_stop_ends_a_plateau_only_if_on_one() -> None:
    p = detector()
    feed(p, [0.1] * 20)
    assert p.stop() is False and p.plateaus == []
    feed(p, [0.1] * 60, k0=20)
    assert p.locked
    assert p.stop() is True
    assert not p.locked and p.plateaus[-1]["ended_by"] == "stop"
