"""The lockstep protocol: N clock processes passing messages give the core's run, bit for bit."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pytest
from lockstep_harness import delayed_trio, run_in_process

from huygens_ros.errors import ParameterError
from huygens_ros.sim.lockstep import (
    NEVER,
    NO_END,
    STATUS_HEAD,
    ClockProcess,
    ClockState,
    Status,
    check_delays,
    float_bits,
)
from huygens_ros.sim.params import (
    PAPER_ALPHA,
    PAPER_OMEGA,
    PAPER_RHO,
    PAPER_T0,
    ClockParams,
    StopMode,
    WallParams,
)
from huygens_ros.sim.pendulum import INF, NOISE_CAP, TWO_PI, Pendulum
from huygens_ros.sim.wall import Wall, simulate, stamp_ns

_rng = np.random.default_rng(0)
# Which clock steps next: scrambled prefixes before the round robin (None: round robin only).
ORDERS = [None, [1], [1, 1, 0, 1], [int(x) for x in _rng.integers(0, 2, 23)]]


def orders_for(n: int) -> list[list[int] | None]:
    rng = np.random.default_rng(n)
    return [None, [n - 1], list(range(n - 1, -1, -1)) * 2,
            [int(x) for x in rng.integers(0, n, 31)]]


def core_stamps(clocks: Sequence[ClockParams], wall: WallParams, *, periods: int,
                seed: int = 0) -> list[list[int]]:
    run = simulate(clocks, wall, periods=periods, seed=seed)
    out: list[list[int]] = [[] for _ in clocks]
    for stamp, i in run.impacts:
        out[i].append(stamp)
    assert out == [[stamp_ns(t) for t in k] for k in run.kicks]
    return out


def lockstep(clocks: Sequence[ClockParams], wall: WallParams, *, periods: int, seed: int = 0,
             order: Sequence[int] | None = None) -> list[list[int]]:
    return run_in_process(clocks, wall.alpha.tolist(), wall.delay.tolist(), seed=seed,
                          periods=periods, order=order)


def paper_pair(eps: float) -> list[ClockParams]:
    return [ClockParams(omega=PAPER_OMEGA + eps, noise=PAPER_RHO),
            ClockParams(omega=PAPER_OMEGA - eps, initial_phase=PAPER_T0, noise=PAPER_RHO)]


# -- identical to the core ------------------------------------------------------------------
@pytest.mark.parametrize("eps", [1.5e-4, 3e-3])
def test_paper_pair_with_noise_equals_the_core_in_any_step_order(eps: float) -> None:
    clocks, wall = paper_pair(eps), WallParams.uniform(2, PAPER_ALPHA)
    ref = core_stamps(clocks, wall, periods=800, seed=11)
    assert len(ref[0]) == 800
    for order in ORDERS:
        assert lockstep(clocks, wall, periods=800, seed=11, order=order) == ref


def test_the_seed_matters() -> None:
    clocks, wall = paper_pair(1.5e-4), WallParams.uniform(2, PAPER_ALPHA)
    a = lockstep(clocks, wall, periods=50, seed=1)
    assert a != lockstep(clocks, wall, periods=50, seed=2)
    assert a == core_stamps(clocks, wall, periods=50, seed=1)


def test_three_clocks_with_propagation_delays_equal_the_core() -> None:
    clocks = [ClockParams(omega=PAPER_OMEGA + 1e-3, noise=PAPER_RHO),
              ClockParams(omega=PAPER_OMEGA, initial_phase=2.0, noise=PAPER_RHO),
              ClockParams(omega=PAPER_OMEGA - 1e-3, initial_phase=4.0, noise=PAPER_RHO)]
    wall = WallParams.from_positions([0.0, 0.45, 1.3], PAPER_ALPHA)
    assert wall.delay[2][0] > 0.0
    ref = core_stamps(clocks, wall, periods=300, seed=5)
    for order in orders_for(3):
        assert lockstep(clocks, wall, periods=300, seed=5, order=order) == ref


def test_a_chain_equals_the_core() -> None:
    clocks = [ClockParams(omega=PAPER_OMEGA + 1e-3 * k, initial_phase=1.3 * k) for k in range(4)]
    wall = WallParams.chain(4, 2e-3)
    ref = core_stamps(clocks, wall, periods=300)
    for order in orders_for(4):
        assert lockstep(clocks, wall, periods=300, order=order) == ref


@pytest.mark.parametrize("mode", ["hold", "run_down"])
@pytest.mark.parametrize("who", [0, 1])
def test_a_stopped_clock_equals_the_core(mode: StopMode, who: int) -> None:
    clocks = paper_pair(1.5e-4)
    clocks[who] = ClockParams(omega=clocks[who].omega, initial_phase=clocks[who].initial_phase,
                              noise=PAPER_RHO, stop_at_period=120, stop_mode=mode)
    wall = WallParams.uniform(2, PAPER_ALPHA)
    ref = core_stamps(clocks, wall, periods=300, seed=3)
    assert len(ref[who]) == 120 and len(ref[1 - who]) > 120
    for order in ORDERS:
        assert lockstep(clocks, wall, periods=300, seed=3, order=order) == ref


def test_identical_clocks_tie_exactly_and_equal_the_core() -> None:
    clocks = [ClockParams(), ClockParams()]
    wall = WallParams.uniform(2, PAPER_ALPHA)
    ref = core_stamps(clocks, wall, periods=200)
    assert ref[0] == ref[1]  # every kick is a tie
    for order in ORDERS:
        assert lockstep(clocks, wall, periods=200, order=order) == ref


@pytest.mark.parametrize("detuned", [False, True])
def test_three_clocks_without_delay_equal_the_core(detuned: bool) -> None:
    clocks = [ClockParams(omega=PAPER_OMEGA + (1e-3 * k if detuned else 0.0),
                          initial_phase=(1.0 * k if detuned else 0.0)) for k in range(3)]
    wall = WallParams.uniform(3, PAPER_ALPHA)
    assert lockstep(clocks, wall, periods=20) == core_stamps(clocks, wall, periods=20)


def test_no_clock_kicks_after_the_end_with_delays() -> None:
    clocks = [ClockParams(), ClockParams(initial_phase=1.0), ClockParams(initial_phase=-1e-3)]
    wall = WallParams.from_positions([0.0, 1.0, 3.0], PAPER_ALPHA)
    ref = core_stamps(clocks, wall, periods=10)
    assert lockstep(clocks, wall, periods=10) == ref


def _exchange(procs: list[ClockProcess], i: int, out: list[list[int]]) -> None:
    kicks, _, status = procs[i].step()
    for k in kicks:
        out[i].append(k.stamp)
        for j, q in enumerate(procs):
            if j != i:
                q.on_impact(i, k.stamp)
    if status is not None:
        for j, q in enumerate(procs):
            if j != i:
                q.on_status(status)


def test_pacing_the_first_clock_does_not_change_the_run() -> None:
    clocks = [ClockParams(), ClockParams(initial_phase=-0.01)]
    wall = WallParams.uniform(2, PAPER_ALPHA, delay=0.05)
    run = simulate(clocks, wall, periods=3)
    procs = [ClockProcess(i, 2, clocks[i], alpha=wall.alpha[i].tolist(),
                          delay=wall.delay[i].tolist(), periods=3,
                          reference_period=clocks[0].period, motion=False) for i in range(2)]
    for p in procs:
        for q in procs:
            q.on_status(p.make_status())
    out: list[list[int]] = [[], []]
    procs[0].horizon = run.kicks[0][-1] - 1e-3  # a rate-paced clock 0, just before its last kick
    for _ in range(10):
        _exchange(procs, 0, out)
        _exchange(procs, 1, out)
    procs[0].horizon = INF
    for _ in range(10):
        _exchange(procs, 0, out)
        _exchange(procs, 1, out)
    assert all(p.done for p in procs)
    assert out == [[stamp_ns(t) for t in k] for k in run.kicks]


# -- the status message ---------------------------------------------------------------------
def test_status_round_trips_through_its_numbers() -> None:
    s = Status(index=2, promise=NEVER, kicks=17, state=ClockState.STOPPED,
               end_bits=float_bits(12.5), motion=4, time=2**62, seen=(3, 0, 17, 2**40))
    data = s.encode()
    assert len(data) == STATUS_HEAD + 4
    assert Status.decode(data, 4) == s
    assert Status.decode(data, 4).end == 12.5
    assert Status.decode(np.array(data).tolist(), 4) == s  # what a message's data array holds


def test_status_without_an_end_says_so() -> None:
    s = Status(0, 5, 1, ClockState.RUNNING, NO_END, 0, 0, (1, 0))
    assert Status.decode(s.encode(), 2).end is None


@pytest.mark.parametrize("n", [1, 3])
def test_status_of_the_wrong_length_is_refused(n: int) -> None:
    data = Status(0, 5, 1, ClockState.RUNNING, NO_END, 0, 0, (1, 0)).encode()
    with pytest.raises(ValueError, match="expected"):
        Status.decode(data, n)


# -- delays ---------------------------------------------------------------------------------
def test_delays_that_take_a_shortcut_are_refused() -> None:
    delay = [[0.0, 1.0, 0.1], [1.0, 0.0, 0.1], [0.1, 0.1, 0.0]]  # 0 -> 2 -> 1 beats 0 -> 1
    with pytest.raises(ParameterError, match="delay") as e:
        check_delays(delay)
    assert e.value.name == "delay"
    with pytest.raises(ParameterError, match="delay"):
        run_in_process([ClockParams()] * 3, WallParams.uniform(3, 1e-3).alpha.tolist(), delay,
                       periods=5)


def test_delays_along_a_rail_are_accepted() -> None:
    check_delays(WallParams.from_positions([0.0, 0.3, 1.7, 0.9], 1e-3).delay.tolist())


# -- one clock process ----------------------------------------------------------------------
def lone(index: int, periods: int) -> ClockProcess:
    params = ClockParams(initial_phase=0.5 * index)
    return ClockProcess(index, 2, params, alpha=[0.0, 0.0], delay=[0.0, 0.0],
                        periods=periods, reference_period=params.period, motion=False)


@pytest.mark.parametrize("index", [0, 1])
def test_a_clock_waits_for_its_peers_statuses(index: int) -> None:
    p = lone(index, 5)
    assert not p.ready
    for _ in range(3):
        kicks, motion, _ = p.step()
        assert kicks == [] and motion == []
    assert p.pendulum.t == 0.0 and not p.done


def test_a_clock_whose_peer_is_lost_runs_alone() -> None:
    p = lone(0, 5)
    p.on_lost(1)
    assert p.ready
    kicks, _, status = p.step()
    solo = Pendulum(p.params)
    assert [k.stamp for k in kicks] == [stamp_ns(solo.kick()) for _ in range(5)]
    assert all(k.leader for k in kicks)
    assert p.done and status is not None and status.state == ClockState.DONE


def test_losing_the_first_clock_ends_the_run_at_its_reference_time() -> None:
    p = lone(1, 5)
    p.on_lost(0)
    kicks, _, _ = p.step()
    end = 5 * p.reference_period
    assert p.done and p.end == end
    assert kicks and kicks[-1].t <= end < p.pendulum.next_kick_time()
    assert kicks[0].leader  # the lowest clock still kicking keeps /clock


def test_a_clock_goes_no_further_than_its_peer_promised() -> None:
    p, peer = lone(1, 0), lone(0, 0)  # p kicks first, at 1.29 s; the peer at 1.40 s
    p.on_status(peer.make_status())
    assert p.ready
    kicks, _, status = p.step()
    promise = peer.make_status().promise / 1e9
    assert [k.t for k in kicks] == _solo_kicks(p.params, promise)
    assert len(kicks) == 1
    # Until the peer has heard that kick, its promise no longer holds.
    assert p.step()[0] == []
    peer.on_impact(1, kicks[0].stamp)
    assert status is not None
    peer.on_status(status)
    peer_kicks, _, peer_status = peer.step()
    assert [k.t for k in peer_kicks] == _solo_kicks(peer.params, 2.0)
    p.on_impact(0, peer_kicks[0].stamp)
    assert peer_status is not None
    p.on_status(peer_status)
    assert len(p.step()[0]) == 1


def _solo_kicks(params: ClockParams, until: float) -> list[float]:
    solo, out = Pendulum(params), []
    while solo.next_kick_time() <= until:
        out.append(solo.kick())
    return out


# -- implicit promises: an impact bounds its sender's next kick -----------------------------
def _counts(clocks: Sequence[ClockParams], wall: WallParams, *, periods: int, seed: int = 0,
            implicit: bool = True, order: Sequence[int] | None = None,
            ) -> tuple[list[list[int]], dict[str, int]]:
    counts: dict[str, int] = {}
    stamps = run_in_process(clocks, wall.alpha.tolist(), wall.delay.tolist(), seed=seed,
                            periods=periods, order=order, implicit=implicit, counts=counts)
    return stamps, counts


def test_the_explicit_protocol_alone_also_equals_the_core() -> None:
    clocks, wall = paper_pair(1.5e-4), WallParams.uniform(2, PAPER_ALPHA)
    ref = core_stamps(clocks, wall, periods=400, seed=2)
    for order in ORDERS:
        stamps, counts = _counts(clocks, wall, periods=400, seed=2, implicit=False, order=order)
        assert stamps == ref
        assert counts["statuses"] >= counts["impacts"]  # a status after every step


def test_clocks_half_a_period_apart_need_almost_no_status() -> None:
    clocks = [ClockParams(omega=PAPER_OMEGA + 1.5e-4),
              ClockParams(omega=PAPER_OMEGA - 1.5e-4, initial_phase=np.pi)]
    wall = WallParams.uniform(2, PAPER_ALPHA)
    ref = core_stamps(clocks, wall, periods=2000)
    stamps, counts = _counts(clocks, wall, periods=2000)
    assert stamps == ref
    assert counts["impacts"] == 4000
    assert counts["statuses"] < 20  # start and end only; explicit: one per kick
    _, explicit = _counts(clocks, wall, periods=2000, implicit=False)
    assert explicit["statuses"] >= 4000


def test_clocks_in_step_still_exchange_promises_and_equal_the_core() -> None:
    # Kicks a hair apart: each knock could in principle set the other kicking at once, so
    # the impacts alone promise nothing and statuses carry the run.
    clocks = [ClockParams(), ClockParams(initial_phase=-1e-4)]
    wall = WallParams.uniform(2, PAPER_ALPHA)
    ref = core_stamps(clocks, wall, periods=300)
    for order in ORDERS:
        stamps, counts = _counts(clocks, wall, periods=300, order=order)
        assert stamps == ref
        assert counts["statuses"] > 300


def test_noise_at_its_cap_keeps_the_lookahead_safe() -> None:
    # rho = 10 rad: most rotations are clipped at pi/2, the shortest swing the lookahead allows.
    clocks = [ClockParams(noise=10.0), ClockParams(initial_phase=2.0, noise=10.0)]
    wall = WallParams.uniform(2, PAPER_ALPHA)
    ref = core_stamps(clocks, wall, periods=400, seed=9)
    for order in ORDERS:
        assert _counts(clocks, wall, periods=400, seed=9, order=order)[0] == ref


def test_strong_knocks_across_a_delay_equal_the_core() -> None:
    # alpha 30x the paper's and 1 ms of wall between the clocks: knocks, not the free swing,
    # bound the next kick, and they arrive late.
    clocks = [ClockParams(noise=PAPER_RHO), ClockParams(initial_phase=3.0, noise=PAPER_RHO),
              ClockParams(omega=PAPER_OMEGA * 1.01, initial_phase=5.0, noise=PAPER_RHO)]
    wall = WallParams.from_positions([0.0, 6.42, 9.0], 0.02)
    assert wall.delay[1][0] == pytest.approx(1e-3)
    ref = core_stamps(clocks, wall, periods=300, seed=4)
    for order in orders_for(3):
        assert _counts(clocks, wall, periods=300, seed=4, order=order)[0] == ref


@pytest.mark.parametrize(("noise", "common"), [(0.0, 0.0), (PAPER_RHO, 0.0), (0.0, 0.5)])
def test_the_impacts_never_promise_more_than_the_next_kick_keeps(
        noise: float, common: float, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every bound a clock draws from the impacts is checked against the core's next kick.

    The bound holds unless a knock the clock has not heard of (or has yet to send) reaches
    the other first; such a knock is waited for on its own.  Strong knocks (alpha 0.02)
    at every phase: knocks, not the free swing, often come first, and a bound that
    ignored them would be too late.
    """
    clocks = [ClockParams(noise=noise, noise_common=common),
              ClockParams(initial_phase=1.7, noise=noise, noise_common=common),
              ClockParams(omega=PAPER_OMEGA * 1.003, initial_phase=4.1, noise=noise,
                          noise_common=common)]
    wall = WallParams.from_positions([0.0, 3.0, 6.42], 0.02)
    run = simulate(clocks, wall, periods=300, seed=8)
    drawn: list[tuple[int, tuple[int, ...], float]] = []
    original = ClockProcess._next_kick_floor

    def spy(self: ClockProcess, j: int) -> float:
        floor = original(self, j)
        if floor > -INF:
            drawn.append((j, tuple(self.seen), floor))
        return floor

    monkeypatch.setattr(ClockProcess, "_next_kick_floor", spy)
    assert lockstep(clocks, wall, periods=300, seed=8) == core_stamps(
        clocks, wall, periods=300, seed=8)
    checked = 0
    for j, seen, floor in drawn:
        kicks = run.kicks[j]
        if seen[j] >= len(kicks):
            continue  # j never kicked again
        last, nxt = kicks[seen[j] - 1], kicks[seen[j]]
        unheard = any(last <= t + wall.delay[j][k] <= nxt
                      for k in range(3) if k != j for t in run.kicks[k][seen[k]:])
        if not unheard:
            assert floor <= nxt, (j, seen, floor, nxt)
            checked += 1
    assert checked > 1000


def test_runs_ending_among_three_delayed_clocks_equal_the_core() -> None:
    """Clock 3 sits by clock 1, clock 2 far away: a knock from 3 reaches 1 long before
    any word of it reaches 2, yet 2 must stop exactly where the run ends (randomised)."""
    rng = np.random.default_rng(12)
    for _ in range(60):
        clocks, wall, periods, seed = delayed_trio(rng)
        ref = core_stamps(clocks, wall, periods=periods, seed=seed)
        for order in (None, [1, 1, 1, 2, 0], [2, 1, 0]):
            assert lockstep(clocks, wall, periods=periods, seed=seed, order=order) == ref


@pytest.mark.parametrize("mode", ["hold", "run_down"])
@pytest.mark.parametrize("who", [0, 1])
def test_every_knock_before_the_end_is_taken(mode: StopMode, who: int) -> None:
    """A clock whose own next event lies past the run's end still takes the knocks that
    reach it by then (the core takes every event at or before the end): a stopped clock
    is knocked until the end, and every clock ends in the core's state."""
    clocks = paper_pair(1.5e-4)
    clocks[who] = replace(clocks[who], stop_at_period=40, stop_mode=mode)
    clocks.append(ClockParams(omega=PAPER_OMEGA, initial_phase=1.0, noise=PAPER_RHO))
    wall = WallParams.from_positions([0.0, 0.3, 0.6], PAPER_ALPHA)
    core = Wall(clocks, wall, seed=3)
    core.run(periods=80)
    for order in ORDERS:
        procs: list[ClockProcess] = []
        run_in_process(clocks, wall.alpha.tolist(), wall.delay.tolist(), seed=3, periods=80,
                       order=order, processes=procs)
        for p, q in zip(procs, core.pendulums, strict=True):
            assert (p.pendulum.t, p.pendulum.position_velocity()) == (
                q.t, q.position_velocity()), order


# -- the wall's common noise ------------------------------------------------------------------
def test_common_noise_equals_the_core_in_any_step_order() -> None:
    # Every process draws the common stream itself: the same rotations in the same cycles.
    clocks = [ClockParams(omega=PAPER_OMEGA + 1e-3, noise=PAPER_RHO, noise_common=0.2),
              ClockParams(omega=PAPER_OMEGA, initial_phase=2.0, noise_common=0.2),
              ClockParams(omega=PAPER_OMEGA - 1e-3, initial_phase=4.0, noise=PAPER_RHO,
                          noise_common=0.2)]
    wall = WallParams.from_positions([0.0, 0.45, 1.3], PAPER_ALPHA)
    ref = core_stamps(clocks, wall, periods=300, seed=5)
    assert ref != core_stamps([replace(c, noise_common=0.0) for c in clocks], wall,
                              periods=300, seed=5)
    for order in orders_for(3):
        assert lockstep(clocks, wall, periods=300, seed=5, order=order) == ref


def test_common_noise_alone_shortens_the_lookahead() -> None:
    # A rotation at pi, own or common, may bring the next kick up to NOISE_CAP/omega early.
    quiet = ClockProcess(0, 2, ClockParams(), alpha=[0.0, PAPER_ALPHA], delay=[0.0, 0.0])
    common = ClockProcess(0, 2, ClockParams(noise_common=0.1), alpha=[0.0, PAPER_ALPHA],
                          delay=[0.0, 0.0])
    own = ClockProcess(0, 2, ClockParams(noise=0.1), alpha=[0.0, PAPER_ALPHA],
                       delay=[0.0, 0.0])
    assert common.lookahead == own.lookahead < quiet.lookahead
    assert common.lookahead / 1e9 <= (TWO_PI - NOISE_CAP) / PAPER_OMEGA
