"""One clock: the Andronov limit cycle, its exact period, dry-friction rest, the noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from huygens_ros.sim import theory
from huygens_ros.sim.fast import simulate
from huygens_ros.sim.params import ClockParams, WallParams
from huygens_ros.sim.pendulum import Pendulum
from huygens_ros.sim.wall import Wall


def test_single_clock_follows_the_poincare_recursion_to_round_off() -> None:
    c = ClockParams(amplitude=0.05)
    p = Pendulum(c)
    v = 0.05
    for _ in range(3000):
        p.kick()
        v = theory.poincare(v, c.mu, c.h, c.omega)
        assert p.R == pytest.approx(v, rel=1e-12)
    assert p.R == pytest.approx(theory.v_fixed(c.mu, c.h, c.omega), rel=1e-12)


def test_recursion_converges_to_v_f_from_above_too() -> None:
    c = ClockParams(amplitude=1.0)
    p = Pendulum(c)
    for _ in range(3000):
        p.kick()
    assert p.R == pytest.approx(c.v_f, rel=1e-10)


def test_period_is_two_pi_over_omega_exactly() -> None:
    clocks = [ClockParams(omega=4.48799 + 1e-3), ClockParams(omega=4.48799 - 1e-3, amplitude=0.1)]
    run = simulate(clocks, WallParams.uniform(2, 0.0), periods=2000)
    for c, kicks in zip(clocks, run.kicks, strict=True):
        gaps = np.diff(kicks)
        # Round-off of the kick times only: ~ulp(3000 s) = 5e-13 s.
        assert np.max(np.abs(gaps - c.period)) < 1e-11
        assert kicks[0] == pytest.approx(c.period, abs=1e-12)


def _run_down_short_swing() -> tuple[ClockParams, Pendulum]:
    loss = 2.0 * ClockParams().mu / ClockParams().omega  # radius lost per half swing
    c = ClockParams(amplitude=1.5 * loss)
    p = Pendulum(c)
    p.run_down()
    # 1.5 losses: past the first turning point, the second one is where it stops.
    p.advance(0.9 * c.period)
    return c, p


def test_undriven_swing_rests_and_stays() -> None:
    c, p = _run_down_short_swing()
    assert p.resting and p.theta == 1.5 * math.pi
    q, phase = p.q_rest, p.phase()
    p.advance(50.0 * c.period)
    assert p.resting and p.q_rest == q and p.phase() == phase
    assert p.next_kick_time() == math.inf


def test_rest_position_is_inside_the_dead_zone() -> None:
    c, p = _run_down_short_swing()
    # Here the radius left at the turning point is mu/omega: q = mu/w^2 - mu/w^2 = 0.
    assert abs(p.q_rest) <= c.mu / c.omega**2  # where friction can hold the spring force
    assert p.q_rest == pytest.approx(0.0, abs=1e-15)


def test_free_run_down_takes_v_f_over_the_friction_loss_half_swings() -> None:
    c = ClockParams()
    p = Pendulum(c)
    p.kick()
    t_stop = p.t
    p.run_down()
    step = c.period / 8.0
    k = 0
    while not p.resting and k < 2000:
        k += 1
        p.advance(t_stop + k * step)
    assert p.resting and abs(p.q_rest) <= c.mu / c.omega**2
    # Observed within one step of the rest: ~v_f/(2mu/omega) = 200.8 half swings.
    assert abs(k * step / (c.period / 2.0) - c.v_f / (2.0 * c.mu / c.omega)) < 1.0


def _expected_rest_cycles(c: ClockParams, stop: int) -> float:
    # From v_f each half swing loses 2mu/omega of radius: v_f/(2mu/omega) half swings.
    return stop + 0.5 * c.v_f / (2.0 * c.mu / c.omega)


def test_undriven_swing_comes_to_rest_by_dry_friction_and_stays() -> None:
    stop = 5
    clocks = [ClockParams(), ClockParams(stop_at_period=stop, stop_mode="run_down")]
    w = Wall(clocks, WallParams.uniform(2, 7e-4))
    p, c = w.pendulums[1], clocks[1]
    p.start_trace()
    w.run(periods=300)
    assert p.trace is not None
    assert w.kick_count[1] == stop
    t_stop = w.stopped[1]
    t_rest = next(t for t, _, r, _ in p.trace if r == 0.0)
    half_swings = (t_rest - t_stop) / (c.period / 2.0)
    # From v_f each half swing loses 2mu/omega, and the other clock's knocks pump or drain
    # at most alpha per cycle: between v_f/(2mu/w +- alpha/2) half swings (152 here).
    loss = 2.0 * c.mu / c.omega
    assert c.v_f / (loss + 7e-4 / 2.0) - 2 < half_swings < c.v_f / (loss - 7e-4 / 2.0) + 2
    # Afterwards each knock stirs it by less than one friction loss: it stays put, within
    # a few mu/omega^2 of the dead zone (the paper's phase still counts a "cycle" each time
    # the stir carries it up through q = -mu/omega^2).
    after = [(th, r) for t, th, r, _ in p.trace if t > t_rest]
    assert len(after) > 100
    assert max(r for _, r in after) < loss + 7e-4
    assert max(abs(p.centre_of(th) + r * math.sin(th) / c.omega) for th, r in after) < (
        3.0 * c.mu / c.omega**2
    )


@pytest.mark.xfail(
    strict=True,
    reason="core bug: Pendulum.phase_at (pendulum.py:269-276) looks for the rest only in the "
    "current cycle, so an undriven clock that gets no knocks keeps its phase advancing",
)
def test_undriven_clock_phase_stops_when_it_rests() -> None:
    stop = 5
    clocks = [ClockParams(), ClockParams(stop_at_period=stop, stop_mode="run_down")]
    run = simulate(clocks, WallParams.uniform(2, 0.0), periods=300)
    cycles = run.phase[-1, 1] / (2.0 * math.pi)
    assert abs(cycles - _expected_rest_cycles(clocks[1], stop)) < 1.5


def test_phase_noise_gives_the_phase_difference_rho_squared_per_cycle() -> None:
    rho = 0.093
    clocks = [ClockParams(noise=rho), ClockParams(noise=rho, initial_phase=math.pi)]
    run = simulate(clocks, WallParams.uniform(2, 0.0), periods=20000, seed=3)
    steps = np.diff(run.phase_difference)
    # 20000 samples: the variance is known to ~1 %.
    assert np.var(steps) == pytest.approx(rho**2, rel=0.04)
    assert abs(np.mean(steps)) < 4.0 * rho / math.sqrt(len(steps))


def test_noise_leaves_the_mean_frequency_alone() -> None:
    c = ClockParams(noise=0.093)
    run = simulate([c, ClockParams()], WallParams.uniform(2, 0.0), periods=20000, seed=1)
    # The rotations add up to a random walk of rho/sqrt 2 * sqrt(n) rad, not a drift.
    drift = run.kicks[0][-1] - 20000 * c.period
    assert abs(drift) < 5.0 * (0.093 / math.sqrt(2.0)) * math.sqrt(20000) / c.omega


# -- the wall's common noise -------------------------------------------------------------------
def test_common_noise_turns_identical_free_clocks_alike() -> None:
    # No coupling, no own noise: the same rotation in the same cycle keeps them in step.
    clocks = [ClockParams(noise_common=0.2), ClockParams(noise_common=0.2)]
    run = simulate(clocks, WallParams.uniform(2, 0.0), periods=3000, seed=4)
    assert np.array_equal(run.kicks[0], run.kicks[1])
    free = ClockParams().period
    # ...and the rotations are there: single periods spread by ~0.2/omega.
    assert np.std(np.diff(run.kicks[0])) == pytest.approx(0.2 / clocks[0].omega, rel=0.1)
    assert abs(np.mean(np.diff(run.kicks[0])) - free) < 1e-3


def test_common_noise_is_indexed_by_cycle_number() -> None:
    # Clock 2 starts past pi, so cycle 0 has no rotation for it; cycle n >= 1 has the same
    # rotation for both: equal periods from the second on.
    clocks = [ClockParams(noise_common=0.2), ClockParams(initial_phase=4.0, noise_common=0.2)]
    run = simulate(clocks, WallParams.uniform(2, 0.0), periods=2000, seed=6)
    d1, d2 = np.diff(run.kicks[0]), np.diff(run.kicks[1])
    assert np.max(np.abs(d1 - d2)) < 1e-11
    assert np.std(d1) > 0.01
    # The first kicks: clock 1's cycle 0 was turned, clock 2's half-cycle was not.
    assert run.kicks[1][0] == pytest.approx((2 * math.pi - 4.0) / clocks[1].omega, abs=1e-12)
    # The limit of a draw per cycle number: clock 2 passes pi in its cycle n before clock 1
    # kicks to end its cycle n - 1, so the phase difference read at clock 1's kicks holds
    # z_n - z_{n-1}.  With both pi's between the same two kicks it holds nothing.
    assert np.var(np.diff(run.phase_difference)) == pytest.approx(2 * 0.2**2, rel=0.1)
    near = simulate([clocks[0], ClockParams(initial_phase=1.0, noise_common=0.2)],
                    WallParams.uniform(2, 0.0), periods=2000, seed=6)
    assert np.var(np.diff(near.phase_difference)) < 1e-20


def test_common_noise_adds_to_each_clocks_own() -> None:
    rho, common = 0.093, 0.1
    clocks = [ClockParams(noise=rho, noise_common=common),
              ClockParams(noise=rho, noise_common=common, initial_phase=math.pi / 2)]
    run = simulate(clocks, WallParams.uniform(2, 0.0), periods=20000, seed=3)
    # Each clock's n-th period is turned by its own draw and the n-th common one: the
    # periods' spread holds both, their covariance (cycle by cycle) only the common one.
    turns = [np.diff(k) * clocks[0].omega for k in run.kicks]
    assert np.var(turns[0]) == pytest.approx(rho**2 / 2 + common**2, rel=0.04)
    n = min(len(t) for t in turns)  # clock 2 may kick once more before clock 1's last
    cov = np.cov(turns[0][:n], turns[1][:n])[0, 1]
    assert cov == pytest.approx(common**2, rel=0.1)


def test_the_common_stream_is_the_seeds_and_no_clocks_own() -> None:
    from huygens_ros.sim.pendulum import clock_rng, common_rng
    assert np.array_equal(common_rng(3).standard_normal(8), common_rng(3).standard_normal(8))
    assert not np.array_equal(common_rng(3).standard_normal(8), common_rng(4).standard_normal(8))
    for i in range(12):
        assert not np.array_equal(common_rng(3).standard_normal(8),
                                  clock_rng(3, i).standard_normal(8))


def test_negative_common_noise_is_refused() -> None:
    from huygens_ros.errors import ParameterError
    with pytest.raises(ParameterError, match="noise_common"):
        ClockParams(noise_common=-0.1)
