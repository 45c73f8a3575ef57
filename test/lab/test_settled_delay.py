"""The settled part of a plateau: the lock's tail once the approach has decayed.

The noise-free paper's case 1 started from clock 2 at phase 1.0 approaches its lock with
e-folds of ~221 cycles: a plateau's mean over the whole lock includes the approach, its
settled tail is the exact lock's delay.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np
import pytest

from huygens_ros.lab.analysis import Analyzer
from huygens_ros.lab.plateaus import SETTLE_FLOOR, Plateaus
from huygens_ros.sim import theory
from huygens_ros.sim.fast import simulate
from huygens_ros.sim.params import PAPER_H, PAPER_MU, PAPER_OMEGA, ClockParams, WallParams

EPS, ALPHA = 1.5e-4, 7e-4
NAMES = ["clock_1", "clock_2"]
GATE_OFFSET = 0.25 * 2.0 * math.pi / PAPER_OMEGA


def exact_delay() -> float:
    phi = theory.locked_phase_exact(EPS, ALPHA, PAPER_MU, PAPER_H, PAPER_OMEGA)
    assert phi is not None  # case 1 locks
    return -phi / (2 * math.pi)


@cache
def kicks(periods: int, phase: float, rho: float = 0.0, seed: int = 1) -> tuple[Any, ...]:
    clocks = [ClockParams(omega=PAPER_OMEGA + EPS, noise=rho),
              ClockParams(omega=PAPER_OMEGA - EPS, initial_phase=phase, noise=rho)]
    return tuple(simulate(clocks, WallParams.uniform(2, ALPHA), periods=periods,
                          seed=seed).kicks)


def summary(periods: int, phase: float = 1.0, *, rho: float = 0.0, jitter: float = 0.0,
            ) -> dict[str, Any]:
    rng = np.random.default_rng(5)
    ev = sorted((float(t) + GATE_OFFSET, k) for k, ks in enumerate(kicks(periods, phase, rho))
                for t in ks + jitter * rng.standard_normal(len(ks)))
    a = Analyzer(NAMES, predictions={"locked_delay_exact": exact_delay()})
    for t, k in ev:
        a.add_crossing(NAMES[k], t)
    pair: dict[str, Any] = a.summary()["pairs"]["clock_2"]
    return pair


@pytest.mark.parametrize("periods", [3000, 12000])
def test_the_settled_lock_is_the_exact_locked_delay(periods: int) -> None:
    pair = summary(periods)
    (pl,) = pair["plateaus"]
    pred = pair["predictions"]["locked_delay_exact"]
    # The whole plateau holds the approach from phase 1.0: off by a visible amount...
    assert abs(pred["measured_minus_predicted"]) > 3e-3
    # ...its settled tail is the exact lock.
    assert abs(pred["settled_minus_predicted"]) < 2e-4, pred
    assert pred["measured_settled"] == pytest.approx(pred["predicted"] + pred[
        "settled_minus_predicted"])
    # The tail starts after the approach (several e-folds of 221 cycles), ends with the plateau.
    assert 1000 < pl["settled_start_period"] < pl["end_period"]
    assert pl["settled_periods"] == pl["end_period"] - pl["settled_start_period"] + 1
    assert pl["settled_mean_delay"] == pytest.approx(pred["measured_settled"])


def test_a_plateau_started_on_the_locked_phase_still_settles_its_amplitude() -> None:
    # On the exact lock's phase but at v_f, not the pumped amplitude: the delay still moves
    # by ~3e-4 periods while the amplitude grows, and the tail is past that too.
    pair = summary(3000, phase=-2 * math.pi * exact_delay())
    pred = pair["predictions"]["locked_delay_exact"]
    assert 1e-4 < abs(pred["measured_minus_predicted"]) < 1e-3
    assert abs(pred["settled_minus_predicted"]) < 1e-4


def test_a_steady_plateau_is_settled_throughout() -> None:
    p = Plateaus(smooth=5, block_size=10, tol=0.3, xtol=0.45)
    for k in range(300):
        p.add(k, float(k), -0.48 + 0.05 * (-1) ** k, None)
    (pl,) = p.so_far(299, 299.0)[2]
    assert pl["settled_start_period"] == pl["start_period"] == 0
    assert pl["settled_periods"] == pl["periods"] == 300
    assert pl["settled_mean_delay"] == pytest.approx(pl["mean_delay"])


def test_gate_jitter_leaves_the_settled_delay_to_the_jitter() -> None:
    # 1 ms of board error: 1.4e-3 periods per delay, 1e-4 on a block mean.
    pred = summary(12000, jitter=1e-3)["predictions"]["locked_delay_exact"]
    assert abs(pred["settled_minus_predicted"]) < 1e-3, pred
    assert abs(pred["settled_minus_predicted"]) < abs(pred["measured_minus_predicted"])


def test_noise_does_not_cut_a_plateau_to_its_last_blocks() -> None:
    # At the paper's rho the block means scatter by ~0.1 period: that scatter, not a trend,
    # is what the tail is judged against, so most of each plateau counts as settled.
    pair = summary(60000, phase=0.8 * math.pi, rho=0.093)
    plateaus = pair["plateaus"]
    assert len(plateaus) >= 3
    settled = sum(p["settled_periods"] for p in plateaus)
    assert settled > 0.7 * sum(p["periods"] for p in plateaus)


def test_the_settled_tail_is_found_in_the_blocks_directly() -> None:
    # An exponential approach to -0.48 fed straight to the detector: blocks of 10 delays.
    p = Plateaus(smooth=5, block_size=10, tol=0.3, xtol=0.45)
    approach = [0.1 * math.exp(-k / 20.0) for k in range(400)]
    for k, a in enumerate(approach):
        p.add(k, float(k), -0.48 + a, None)
    (pl,) = p.so_far(399, 399.0)[2]
    start = pl["settled_start_period"]
    assert start % 10 == 0 and pl["settled_start_t"] == float(start)
    # The first block whose mean approach is below the floor (exact data) starts the tail.
    assert np.mean(approach[start:start + 10]) <= SETTLE_FLOOR
    assert np.mean(approach[start - 10:start]) > SETTLE_FLOOR
    assert pl["settled_mean_delay"] == pytest.approx(-0.48, abs=SETTLE_FLOOR)


def test_an_escape_at_its_end_does_not_unsettle_a_plateau() -> None:
    # Steady, then the way out: the tail is judged on the lock's level, not on the exit.
    p = Plateaus(smooth=5, block_size=10, tol=0.3, xtol=0.45)
    steady = [-0.48 + 0.02 * (-1) ** k for k in range(300)]
    delays = steady + [-0.48 + 0.01 * k for k in range(1, 80)]
    for k, d in enumerate(delays):
        p.add(k, float(k), d, None)
    (pl,) = p.plateaus
    assert pl["ended_by"] == "escape" and pl["settled_start_period"] == 0
