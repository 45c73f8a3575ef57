"""Clocks on one wall: lock or slip, on which side, rings and rows, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from huygens_ros.sim import theory
from huygens_ros.sim.fast import simulate
from huygens_ros.sim.params import PAPER_OMEGA, PAPER_T0, ClockParams, WallParams
from huygens_ros.sim.wall import Run

TWO_PI = 2.0 * math.pi


def pair(eps: float, alpha: float, periods: int, *, phi0: float = PAPER_T0, noise: float = 0.0,
         seed: int = 0) -> Run:
    clocks = [
        ClockParams(omega=PAPER_OMEGA + eps, noise=noise),
        ClockParams(omega=PAPER_OMEGA - eps, initial_phase=phi0, noise=noise),
    ]
    return simulate(clocks, WallParams.uniform(2, alpha), periods=periods, seed=seed)


def drift(run: Run, tail: float = 0.25) -> float:
    d = run.delay_periods
    return float(d[-1] - d[int((1.0 - tail) * len(d))])


def test_locks_near_opposition_inside_the_locking_range() -> None:
    run = pair(1.5e-4, 7e-4, 20000)
    phi = run.phase_difference % TWO_PI
    assert abs(drift(run)) < 1e-9
    assert 0.5 * math.pi < phi[-1] < math.pi
    assert abs(phi[-1] - math.pi) < 0.1  # near opposition: 0.098 rad short of pi


def test_slips_outside_the_locking_range() -> None:
    # eps = 3e-3 with alpha = 7e-4: outside the paper's condition and the exact one.
    run = pair(3e-3, 7e-4, 20000)
    assert drift(run) > 3.0  # the fast clock keeps gaining, a period every ~900 cycles


@pytest.mark.parametrize(
    ("eps", "alpha", "lo", "hi"),
    [
        (1.5e-4, 7e-4, 0.5 * math.pi, math.pi),  # clock 1 fast: clock 2 less than pi behind
        (-1.5e-4, 7e-4, math.pi, 1.5 * math.pi),  # clock 2 fast: the mirror image
        (1.5e-4, -7e-4, 1.5 * math.pi, TWO_PI),  # pulling knocks: near in phase, just below
        (-1.5e-4, -7e-4, 0.0, 0.5 * math.pi),
    ],
)
def test_the_locked_phase_is_on_the_side_theory_says(
    eps: float, alpha: float, lo: float, hi: float
) -> None:
    run = pair(eps, alpha, 15000, phi0=0.5 if alpha < 0 else PAPER_T0)
    phi = run.phase_difference[-1] % TWO_PI
    assert abs(drift(run)) < 1e-6
    assert lo < phi < hi
    assert theory.fixed_points(eps, alpha)[0] == pytest.approx(phi, abs=0.04)
    assert theory.locked_phase_exact(eps, alpha) == pytest.approx(phi, abs=1e-6)


def test_near_the_boundary_the_lock_sits_below_half_a_cycle() -> None:
    # The paper puts phi_s in [pi/2, pi]; near eps_max the exact lock is below pi/2, where
    # the knocks drain the swing and the phase response 2alpha*sin(phi)/R is largest.
    run = pair(2.29e-3, 7e-4, 30000)
    phi = run.phase_difference[-1] % TWO_PI
    assert abs(drift(run)) < 1e-6
    assert phi < 0.5 * math.pi
    assert phi == pytest.approx(theory.locked_phase_exact(2.29e-3, 7e-4), abs=1e-6)


def test_three_identical_clocks_settle_a_third_of_a_cycle_apart() -> None:
    w = PAPER_OMEGA
    for init in ((0.0, 0.3, 1.0), (0.0, 3.5, 1.2)):
        run = simulate([ClockParams(omega=w, initial_phase=p) for p in init],
                       WallParams.uniform(3, 7e-4), periods=8000)
        t0 = run.kicks[0][-1]
        period = TWO_PI / w
        lags = sorted(((k[k <= t0][-1] - t0) % period) / period for k in run.kicks[1:])
        # Equal spacing in kick times (phases read at one instant differ by the knocks).
        assert lags == pytest.approx([1 / 3, 2 / 3], abs=1e-5)


def test_three_in_a_row_settle_with_neighbours_in_opposition() -> None:
    run = simulate([ClockParams(initial_phase=p) for p in (0.0, 0.3, 1.0)],
                   WallParams.chain(3, 7e-4), periods=15000)
    ph = run.phase[-1]
    assert (ph[1] - ph[0]) % TWO_PI == pytest.approx(math.pi, abs=1e-5)
    assert math.cos(ph[2] - ph[0]) == pytest.approx(1.0, abs=1e-9)  # the ends in phase


def test_same_seed_same_events_other_seed_different() -> None:
    a = pair(1.5e-4, 7e-4, 3000, noise=0.093, seed=7)
    b = pair(1.5e-4, 7e-4, 3000, noise=0.093, seed=7)
    c = pair(1.5e-4, 7e-4, 3000, noise=0.093, seed=8)
    assert a.impacts == b.impacts
    assert all(np.array_equal(x, y) for x, y in zip(a.kicks, b.kicks, strict=True))
    assert np.array_equal(a.phase, b.phase)
    assert a.impacts != c.impacts


def test_noise_free_runs_do_not_depend_on_the_seed() -> None:
    a, b = pair(1.5e-4, 7e-4, 2000, seed=1), pair(1.5e-4, 7e-4, 2000, seed=2)
    assert a.impacts == b.impacts
