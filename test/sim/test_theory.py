"""The paper's closed forms and numbers, and the exact model's departures from them."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import numpy as np
import pytest

from huygens_ros.sim import theory
from huygens_ros.sim.fast import simulate
from huygens_ros.sim.params import (
    PAPER_H,
    PAPER_MU,
    PAPER_OMEGA,
    PAPER_T0,
    ClockParams,
    WallParams,
)
from huygens_ros.sim.pendulum import Pendulum
from huygens_ros.sim.wall import Wall
from huygens_ros.studies import lockmap, noise_demo

TWO_PI = 2.0 * math.pi


def pair_clocks(eps: float, *, phi0: float = PAPER_T0) -> list[ClockParams]:
    return [
        ClockParams(omega=PAPER_OMEGA + eps),
        ClockParams(omega=PAPER_OMEGA - eps, initial_phase=phi0),
    ]


def locked_run(eps: float, alpha: float, periods: int) -> tuple[float, float, float]:
    """(phi, v1, v2) at the end of a noise-free run of the paper's pair."""
    w = Wall(pair_clocks(eps), WallParams.uniform(2, alpha))
    run = w.run(periods=periods)
    p1, p2 = w.pendulums
    # The run ends on clock 1's kick; clock 2's last event is its own kick, half a cycle ago.
    assert p1.theta == 0.0 and p2.theta == 0.0
    return float(run.phase_difference[-1] % TWO_PI), p1.R, p2.R


# -- the paper's numbers, as we get them -------------------------------------------------


def test_paper_numbers_reproduce_within_the_papers_rounding() -> None:
    n = theory.paper_numbers()
    assert f"{n['omega (T = 1.4 s)']:.5f}" == "4.48799"
    assert f"{n['h from v_f = 0.223, mu = 2.54e-3']:.2g}" == "0.032"
    assert f"{n['h from v_f = 0.223, mu from dv']:.2g}" == "0.032"
    assert f"{n['eps from dt = 2e-4 s']:.2g}" == "0.00064"
    assert f"{n['s/day for eps = 6.4e-4']:.1f}" == "24.6"
    assert round(n["s/day for eps = 3e-3"]) == 116
    assert f"{n['alpha upper bound h^2*omega/(8mu)']:.3f}" == "0.226"


def test_paper_numbers_that_do_not_reproduce() -> None:
    n = theory.paper_numbers()
    # mu = omega*dv/4 with the printed dv = 0.0023 is 2.58e-3, not 2.54e-3 ...
    assert f"{n['mu from dv = 0.0023']:.3g}" == "0.00258"
    # ... 2.54e-3 needs dv = 0.002264, which the paper would print as 0.0023.
    assert f"{n['dv that gives mu = 2.54e-3']:.2g}" == "0.0023"
    # "2.9 s per day" for eps = 1.5e-4: the conversion that gives 116 s/day gives 5.8.
    assert f"{n['s/day for eps = 1.5e-4']:.2g}" == "5.8"
    # "28 s per day ... implies eps ~ 1e-3": 7.3e-4, the right order.
    assert f"{n['eps for 28 s/day']:.2g}" == "0.00073"
    # "would fail once in 1e4 cycles" (eps ~ 1e-3): the uncoupled pair overtakes every 2244.
    assert round(n["cycles per overtaking at eps = 1e-3"]) == 2244
    # The simulated clocks (h = 0.032 rounded) run at v_f = 0.2273, not the rig's 0.223.
    assert f"{n['v_f of the simulated clocks']:.4f}" == "0.2273"


def test_paper_first_order_condition_on_its_two_simulated_cases() -> None:
    n = theory.paper_numbers()
    assert n["sin(phi_f) at eps = 1.5e-4, alpha = 7e-4"] == pytest.approx(0.06785, abs=1e-5)
    assert n["sin(phi_f) at eps = 3e-3, alpha = 7e-4"] == pytest.approx(1.357, abs=1e-3)
    assert theory.locking_condition(1.5e-4, 7e-4)
    assert not theory.locking_condition(3e-3, 7e-4)  # the paper's own bound: no lock
    assert theory.fixed_points(3e-3, 7e-4) == (None, None)


# -- the closed forms ----------------------------------------------------------------------


def test_v_f_is_the_fixed_point_of_the_recursion() -> None:
    v = theory.v_fixed()
    assert theory.poincare(v) == pytest.approx(v, rel=1e-15)
    assert v == pytest.approx(0.227298, abs=1e-6)


def test_the_kick_is_reached_only_from_above_4mu_over_omega() -> None:
    # The paper gives the basin as (4mu/omega^2, inf); a swing must survive two friction
    # losses of 2mu/omega to reach the escapement, so it is (4mu/omega, inf).
    c = ClockParams()
    below = Pendulum(ClockParams(amplitude=0.9 * 4.0 * c.mu / c.omega))
    assert 0.9 * 4.0 * c.mu / c.omega > 4.0 * c.mu / c.omega**2
    assert below.next_kick_time() == math.inf
    above = Pendulum(ClockParams(amplitude=1.1 * 4.0 * c.mu / c.omega))
    above.kick()
    assert above.R == pytest.approx(theory.poincare(1.1 * 4.0 * c.mu / c.omega), rel=1e-14)


def test_gamma_is_the_arc_radius_on_the_limit_cycle() -> None:
    vf, loss = theory.v_fixed(), 2.0 * PAPER_MU / PAPER_OMEGA
    assert theory.gamma(0.3, PAPER_OMEGA) == pytest.approx(vf, rel=1e-14)
    assert theory.gamma(math.pi, PAPER_OMEGA) == pytest.approx(vf - loss, rel=1e-14)
    assert theory.gamma(5.0, PAPER_OMEGA) == pytest.approx(vf - 2 * loss, rel=1e-14)
    assert theory.gamma(math.pi + TWO_PI, PAPER_OMEGA) == theory.gamma(math.pi, PAPER_OMEGA)


def test_xi_has_the_papers_fixed_point_to_first_order() -> None:
    eps, alpha = 1.5e-4, 7e-4
    phi_s, phi_u = theory.fixed_points(eps, alpha)
    assert phi_s is not None and phi_u is not None
    assert phi_s == pytest.approx(math.pi - math.asin(0.06785), abs=1e-4)
    # The closed form drops eps against omega in 4pi*eps/(omega+eps): an eps^2 residue.
    assert theory.xi(phi_s, eps, alpha) - phi_s == pytest.approx(0.0, abs=5.0 * eps**2)
    phi = PAPER_T0
    for _ in range(20000):
        phi = theory.xi(phi, eps, alpha)
    assert phi == pytest.approx(phi_s, abs=1e-4)
    assert 0.0 < phi_u < 0.5 * math.pi


@pytest.mark.parametrize(
    ("eps", "alpha", "lo", "hi"),
    [
        (1.5e-4, 7e-4, 0.5 * math.pi, math.pi),
        (-1.5e-4, 7e-4, math.pi, 1.5 * math.pi),
        (1.5e-4, -7e-4, 1.5 * math.pi, TWO_PI),
        (-1.5e-4, -7e-4, 0.0, 0.5 * math.pi),
    ],
)
def test_theory_sides_of_the_stable_point(
    eps: float, alpha: float, lo: float, hi: float
) -> None:
    phi_s, _ = theory.fixed_points(eps, alpha)
    assert phi_s is not None
    assert lo < phi_s < hi
    # Stable in Xi: the derivative 1 + 2alpha*cos(phi)/gamma is inside (-1, 1).
    slope = 1.0 + 2.0 * alpha * math.cos(phi_s) / theory.gamma(phi_s, PAPER_OMEGA)
    assert abs(slope) < 1.0
    phi_sc = theory.locked_phase_selfconsistent(eps, alpha)
    assert phi_sc is not None
    assert lo < phi_sc < hi


# -- the exact model: the knocks pump the swing -----------------------------------------------


def test_knocks_near_opposition_pump_the_amplitude() -> None:
    phi, v1, v2 = locked_run(1.5e-4, 7e-4, 20000)
    # Measured: 0.0983 short of pi where the paper says 0.0679 - a factor 1.45.
    assert math.pi - phi == pytest.approx(0.09827, abs=1e-4)
    assert (math.pi - phi) / math.asin(0.06785) == pytest.approx(1.448, abs=2e-3)
    # The cause: the limit cycle moves out to (c^2 + h^2)/(2c), c = 4mu/omega + alpha*cos(phi).
    assert v1 / theory.v_fixed() == pytest.approx(1.441, abs=2e-3)
    assert theory.pumped_amplitude(phi, 7e-4, PAPER_OMEGA + 1.5e-4) == pytest.approx(v1, rel=3e-3)
    # Phase and amplitude balance solved together: within 0.3 % of the measured lag.
    sc = theory.locked_phase_selfconsistent(1.5e-4, 7e-4)
    assert sc is not None
    assert math.pi - sc == pytest.approx(math.pi - phi, rel=3e-3)
    # The exact return map: the same fixed point to round-off.
    exact = theory.locked_state_exact(theory.Pair(1.5e-4, 7e-4))
    assert exact is not None
    assert exact.phi == pytest.approx(phi, abs=1e-8)
    assert exact.v1 == pytest.approx(v1, rel=1e-9)
    assert exact.v2 == pytest.approx(v2, rel=1e-9)


def test_convergence_rate_is_the_exact_maps_multiplier() -> None:
    eps, alpha = 1.5e-4, 7e-4
    state = theory.locked_state_exact(theory.Pair(eps, alpha))
    assert state is not None
    run = simulate(pair_clocks(eps), WallParams.uniform(2, alpha), periods=8000)
    dev = np.abs(run.phase_difference % TWO_PI - state.phi)
    n = np.arange(len(dev))
    # Past the start-up, above the floor of the knocks' nanosecond stamping (~1e-10 rad).
    window = (n > 1500) & (dev > 1e-8)
    per_cycle = math.exp(np.polyfit(n[window], np.log(dev[window]), 1)[0])
    assert state.stable
    assert -1.0 / math.log(per_cycle) == pytest.approx(state.cycles_per_e_fold, rel=0.03)
    assert state.cycles_per_e_fold == pytest.approx(220.7, abs=0.5)


def test_locking_range_in_eps_exceeds_the_first_order_bound() -> None:
    alpha = 7e-4
    e_max = theory.eps_max_exact(alpha)
    assert e_max / theory.eps_max_first_order(alpha) == pytest.approx(1.0433, abs=1e-3)
    lo, hi = 0.98 * e_max, 1.02 * e_max
    assert lo > theory.eps_max_first_order(alpha)  # the paper: cannot lock
    inside = simulate(pair_clocks(lo), WallParams.uniform(2, alpha), periods=30000)
    outside = simulate(pair_clocks(hi), WallParams.uniform(2, alpha), periods=30000)
    assert abs(inside.delay_periods[-1] - inside.delay_periods[-7500]) < 1e-6
    assert outside.delay_periods[-1] - outside.delay_periods[-7500] > 1.0
    assert inside.phase_difference[-1] % TWO_PI == pytest.approx(
        theory.locked_phase_exact(lo, alpha), abs=1e-6
    )
    assert theory.locking_range_exact(alpha=alpha) == (-e_max, e_max)


@pytest.mark.parametrize("alpha", [1e-4, 7e-4, 1.5e-3, 3e-3])
def test_closed_form_locking_range_matches_the_exact_map(alpha: float) -> None:
    exact = theory.eps_max_exact(alpha)
    assert theory.eps_max_selfconsistent(alpha) == pytest.approx(exact, rel=2e-4)
    assert theory.boundary_phase_selfconsistent(alpha) < 0.5 * math.pi


def test_locking_range_in_alpha() -> None:
    a_min = theory.alpha_min_exact(1.5e-4)
    assert a_min == pytest.approx(theory.alpha_bounds(1.5e-4)[0], rel=1e-3)
    lo, hi = theory.locking_range_exact(eps=3e-3)
    assert lo == pytest.approx(8.905e-4, rel=1e-3) and hi == math.inf
    assert 7e-4 < lo  # the paper's eps = 3e-3 case cannot lock with its alpha = 7e-4
    assert theory.locking_range_exact(eps=0.0) == (0.0, theory.runaway_alpha())


def test_identical_clocks_run_away_above_4mu_over_omega() -> None:
    a_run = theory.runaway_alpha()
    assert a_run == pytest.approx(4.0 * PAPER_MU / PAPER_OMEGA)
    periods = 6000
    for alpha in (0.9 * a_run, 1.1 * a_run):
        w = Wall(pair_clocks(0.0, phi0=math.pi), WallParams.uniform(2, alpha))
        w.run(periods=periods)
        # At exact opposition every knock lands at phase pi, along the velocity: R += alpha.
        v = theory.v_fixed()
        for _ in range(periods):
            v = math.sqrt((v - a_run + alpha) ** 2 + PAPER_H**2)
        assert w.pendulums[0].R == pytest.approx(v, rel=1e-9)
    # Below 4mu/omega that recursion has the fixed point (c^2 + h^2)/(2c); above, none:
    # the swing then gains alpha - 4mu/omega per cycle without bound.
    assert theory.pumped_amplitude(math.pi, 0.9 * a_run) == pytest.approx(2.2618, abs=1e-4)
    assert theory.pumped_amplitude(math.pi, 1.1 * a_run) is None
    assert theory.locked_state_exact(theory.Pair(0.0, 1.1 * a_run)) is None


def test_detuned_clocks_still_lock_above_4mu_over_omega() -> None:
    # The lock moves towards pi/2 so that alpha*|cos(phi)| stays below 4mu/omega.
    pair = theory.Pair(1.5e-4, 3e-3)
    state = theory.locked_state_exact(pair)
    assert state is not None
    assert state.stable and 0.5 * math.pi < state.phi < math.pi
    assert pair.alpha * abs(math.cos(state.phi)) < theory.runaway_alpha()
    # Start the core on the exact map's fixed point, just after clock 1's knock on clock 2.
    w2 = PAPER_OMEGA - pair.eps
    r2 = state.v2 - 2.0 * PAPER_MU / w2
    th2, r2 = theory.knock(state.phi, r2, -pair.alpha, PAPER_MU, w2)
    clocks = [
        ClockParams(omega=PAPER_OMEGA + pair.eps, amplitude=state.v1),
        ClockParams(omega=w2, initial_phase=th2, amplitude=r2 + 2.0 * PAPER_MU / w2),
    ]
    run = simulate(clocks, WallParams.uniform(2, pair.alpha), periods=3000)
    assert np.max(np.abs(run.phase_difference % TWO_PI - state.phi)) < 1e-7


def test_the_papers_two_cases_without_noise() -> None:
    lock = simulate(pair_clocks(1.5e-4), WallParams.uniform(2, 7e-4), periods=20000)
    slip = simulate(pair_clocks(3e-3), WallParams.uniform(2, 7e-4), periods=20000)
    assert abs(lock.delay_periods[-1] - lock.delay_periods[-5000]) < 1e-9
    # Slipping: the fast clock gains a period every ~900 cycles (uncoupled: every 748).
    gained = slip.delay_periods[-1] - slip.delay_periods[-5000]
    assert 4.0 < gained < 5000 * 2 * 3e-3 / PAPER_OMEGA


def test_exact_map_agrees_with_the_mirror_pair() -> None:
    a = theory.locked_state_exact(theory.Pair(1.5e-4, 7e-4))
    b = theory.locked_state_exact(theory.Pair(-1.5e-4, 7e-4))
    assert a is not None and b is not None
    assert b.phi == pytest.approx(TWO_PI - a.phi, abs=1e-4)
    assert (b.v1, b.v2) == pytest.approx((a.v2, a.v1), rel=1e-9)


# -- the lock map and the noise demo ---------------------------------------------------------


def test_lockmap_bad_arguments_exit_2_with_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    for argv in (["--alpha", "1e-3", "1e-4", "3"], ["--eps", "0", "x", "3"],
                 ["--periods", "0"], ["--noise", "-1"], ["--workers", "0"], ["--bogus"]):
        with pytest.raises(SystemExit) as stop:
            lockmap.main(argv)
        assert stop.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "error" in err[0]


def test_lockmap_small_grid(tmp_path: Path) -> None:
    code = lockmap.main(["--alpha", "7e-4", "7e-4", "1", "--eps", "1.5e-4", "3e-3", "2",
                         "--periods", "3000", "--workers", "1", "--out", str(tmp_path)])
    assert code == 0
    rows = list(csv.DictReader(open(tmp_path / "lockmap.csv")))
    assert [r["locked"] for r in rows] == ["1", "0"]
    assert float(rows[0]["phase"]) == pytest.approx(float(rows[0]["phase_exact"]), abs=1e-4)
    assert os.path.getsize(tmp_path / "lockmap.png") > 1000


def test_classify_time_to_lock_and_drift() -> None:
    n = 4000
    delay = np.where(np.arange(n) < 1000, np.linspace(0.0, 0.5, n), 0.5)
    got = lockmap.classify(delay, np.full(n, 3.0), noisy=False)
    assert got["locked"] and got["time_to_lock"] == 1000
    got = lockmap.classify(np.linspace(0.0, 10.0, n), np.zeros(n), noisy=False)
    assert not got["locked"] and got["time_to_lock"] == -1


def test_plateau_levels_on_a_staircase() -> None:
    rng = np.random.default_rng(0)
    steps = np.repeat([0.5, 1.5, 3.5, 2.5], 5000) + 0.1 * rng.standard_normal(20000)
    lv = noise_demo.levels(steps)
    assert [p[2] for p in lv.plateaus] == [0, 1, 3, 2]
    assert lv.jumps == [1, 2, -1]
    assert (lv.escapes_forward, lv.escapes_back) == (3, 1)


def test_theory_refuses_bad_pairs() -> None:
    from huygens_ros.errors import ParameterError

    with pytest.raises(ParameterError, match="mu"):
        theory.Pair(1e-4, 7e-4, mu=0.0)
    with pytest.raises(ParameterError, match="alpha"):
        theory.Pair(1e-4, math.nan)
    with pytest.raises(ParameterError, match="alpha"):
        theory.eps_max_exact(-1e-4)
