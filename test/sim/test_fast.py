"""The C kernel against the Python reference: every bit of every run must agree."""

from __future__ import annotations

import ctypes
import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from huygens_ros.errors import HuygensError, ParameterError, SimulationError
from huygens_ros.sim import fast, pendulum, wall
from huygens_ros.sim.params import (
    PAPER_ALPHA,
    PAPER_H,
    PAPER_MU,
    PAPER_OMEGA,
    PAPER_RHO,
    PAPER_T0,
    ClockParams,
    WallParams,
    detuned_pair,
)


@pytest.fixture(autouse=True)
def _kernel_built() -> None:
    # Without the kernel fast.simulate is the reference and every comparison is vacuous.
    assert fast.KERNEL_AVAILABLE, "build it: python setup.py build_ext --inplace"


def paper_pair(eps: float, rho: float = 0.0, **second: Any) -> list[ClockParams]:
    one, two = detuned_pair(PAPER_OMEGA, eps, mu=PAPER_MU, h=PAPER_H, noise=rho)
    kw: dict[str, Any] = {"omega": two.omega, "mu": PAPER_MU, "h": PAPER_H, "noise": rho}
    return [one, ClockParams(initial_phase=PAPER_T0, **{**kw, **second})]


def bits(a: np.ndarray) -> np.ndarray:
    """The float64 bit patterns: == would let -0.0 pass for 0.0."""
    assert a.dtype == np.float64
    return np.ascontiguousarray(a).view(np.uint64)


def assert_same_run(ref: wall.Run, got: wall.Run) -> None:
    assert len(got.kicks) == len(ref.kicks)
    for r, g in zip(ref.kicks, got.kicks, strict=True):
        assert_array_equal(bits(g), bits(r))
    assert got.impacts == ref.impacts
    assert got.phase.shape == ref.phase.shape
    assert_array_equal(bits(got.phase), bits(ref.phase))
    assert type(got.end_time) is type(ref.end_time) and got.end_time == ref.end_time
    assert got.stopped == ref.stopped


def same(
    clocks: list[ClockParams],
    wp: WallParams,
    *,
    periods: int | None = None,
    until: float | None = None,
    seed: int = 0,
    empty: bool = False,
) -> wall.Run:
    w = wall.Wall(clocks, wp, seed=seed)
    ref = w.run(periods=periods, until=until)
    assert (len(ref.impacts) == 0) == empty
    # The kernel itself must give it: fast.simulate would hide a kernel error behind Python.
    final = np.full((len(clocks), 9), np.nan)
    rc, got = fast._kernel_run(wall.Wall(clocks, wp, seed=seed), seed, periods, until, final)
    assert rc == fast._OK and got is not None
    assert_same_run(ref, got)
    # The end states too: a Run hides last-bit differences in R, erased at every kick.
    fields = ("t", "theta", "R", "q_rest", "noise", "cycles", "resting", "held", "driven")
    want = np.array([[float(getattr(p, f)) for f in fields] for p in w.pendulums])
    assert_array_equal(bits(final), bits(want))
    assert_same_run(ref, fast.simulate(clocks, wp, periods=periods, until=until, seed=seed))
    return got


UNIFORM = WallParams.uniform(2, PAPER_ALPHA)


@pytest.mark.parametrize("eps", [1.5e-4, 3e-3])
@pytest.mark.parametrize("rho", [0.0, PAPER_RHO])
def test_paper_pair(eps: float, rho: float) -> None:
    run = same(paper_pair(eps, rho), UNIFORM, periods=3000, seed=3)
    assert len(run.kicks[0]) == 3000


def test_noise_depends_on_seed() -> None:
    # Guards the comparison above: with noise on, the seed must reach the kernel.
    a = fast.simulate(paper_pair(1.5e-4, PAPER_RHO), UNIFORM, periods=200, seed=3)
    b = fast.simulate(paper_pair(1.5e-4, PAPER_RHO), UNIFORM, periods=200, seed=4)
    assert not np.array_equal(a.kicks[1], b.kicks[1])


@pytest.mark.parametrize("delay", [0.05, 2.0])  # shorter and longer than a period
def test_propagation_delay(delay: float) -> None:
    wp = WallParams.uniform(2, PAPER_ALPHA, delay=delay)
    same(paper_pair(1.5e-4, PAPER_RHO), wp, periods=2000, seed=3)


def test_asymmetric_delays_and_negative_alpha() -> None:
    wp = WallParams(
        alpha=np.array([[0.0, -PAPER_ALPHA], [-2e-3, 0.0]]),
        delay=np.array([[0.0, 0.3], [0.01, 0.0]]),
    )
    same(paper_pair(3e-3), wp, periods=2000)


@pytest.mark.parametrize("layout", ["uniform", "chain"])
def test_three_clocks(layout: str) -> None:
    clocks = [
        ClockParams(omega=PAPER_OMEGA + d, initial_phase=p, noise=PAPER_RHO)
        for d, p in [(2e-4, 0.0), (0.0, 2.0), (-3e-4, 4.0)]
    ]
    wp = WallParams.uniform(3, PAPER_ALPHA) if layout == "uniform" else WallParams.chain(3, 1e-3)
    same(clocks, wp, periods=2000, seed=5)


def test_stop_with_hold() -> None:
    run = same(paper_pair(1.5e-4, stop_at_period=700), UNIFORM, periods=1500)
    assert len(run.kicks[1]) == 700 and math.isfinite(run.stopped[1])


def test_first_clock_held_ends_at_fallback_time() -> None:
    clocks = paper_pair(1.5e-4)
    clocks[0] = ClockParams(omega=clocks[0].omega, stop_at_period=300)
    run = same(clocks, UNIFORM, periods=1000)
    assert run.end_time == wall.end_time_fallback(clocks[0], 1000)


def test_run_down_coasting() -> None:
    # Clock 0 is not knocked, so after its escapement stops nothing advances it.
    clocks = paper_pair(1.5e-4)
    clocks[0] = ClockParams(omega=clocks[0].omega, stop_at_period=200, stop_mode="run_down")
    wp = WallParams(alpha=np.array([[0.0, 0.0], [PAPER_ALPHA, 0.0]]))
    run = same(clocks, wp, periods=1000)
    assert len(run.kicks[0]) == 200


def test_run_down_unknocked_second_clock() -> None:
    # phase_at samples clock 1 far past its last event (Wall.run never advances it).
    clocks = paper_pair(1.5e-4, stop_at_period=100, stop_mode="run_down")
    run = same(clocks, WallParams(alpha=np.array([[0.0, PAPER_ALPHA], [0.0, 0.0]])), periods=400)
    assert len(run.kicks[1]) == 100 and run.stopped[1] == run.kicks[1][-1]


def test_resting_clock_knocked() -> None:
    # Too little amplitude: clock 1 rests in its first swing until a knock starts it off
    # from its resting position, and the knocks then keep it going.
    run = same(paper_pair(1.5e-4, amplitude=0.002), UNIFORM, periods=300)
    assert run.phase[0, 1] == run.phase[1, 1] == 1.5 * math.pi and len(run.kicks[1]) > 0


def test_simultaneous_events() -> None:
    # Clocks 0 and 1 are twins that only knock clock 2: every kick of theirs is a tie
    # (taken by clock index) and every pair of knocks too (taken by sender, unequal dv).
    clocks = [ClockParams(initial_phase=1.0)] * 2 + [ClockParams(initial_phase=3.0)]
    alpha = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [7e-4, 1.3e-3, 0.0]])
    run = same(clocks, WallParams(alpha=alpha), periods=1000)
    assert_array_equal(run.kicks[0], run.kicks[1])


@pytest.mark.parametrize("rho", [0.0, PAPER_RHO])
def test_run_down_knocked(rho: float) -> None:
    # The knocks carry the undriven clock 1 through hundreds of wraps of its kick point.
    clocks = paper_pair(1.5e-4, rho, stop_at_period=100, stop_mode="run_down")
    run = same(clocks, UNIFORM, periods=400, seed=3)
    assert len(run.kicks[1]) == 100 and run.phase[-1, 1] > 2.0 * math.pi * 300


def test_simulation_error_is_seen_by_the_kernel() -> None:
    # No valid run raises, so put clock 1 ahead in time: clock 0's first kick samples it
    # in its past.  The kernel must detect that itself, not hand over to Python.
    def tampered() -> wall.Wall:
        w = wall.Wall(paper_pair(1.5e-4), UNIFORM)
        w.pendulums[1].t = 50.0
        w.next_kick[1] = w.pendulums[1].next_kick_time()
        return w

    with pytest.raises(SimulationError):
        tampered().run(periods=100)
    assert fast._kernel_run(tampered(), 0, 100, None) == (fast._SIM_ERROR, None)


def test_kernel_failure_hands_over_to_python(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fast, "_kernel_run", lambda *a: (fast._SIM_ERROR, None))
    clocks = paper_pair(3e-3, PAPER_RHO)
    ref = wall.simulate(clocks, UNIFORM, periods=100, seed=2)
    assert_same_run(ref, fast.simulate(clocks, UNIFORM, periods=100, seed=2))


@pytest.mark.parametrize(
    "run", [{"until": 500.0}, {"until": 500}, {"periods": 1000, "until": 700.0}, {"periods": 1}]
)
def test_end_rules(run: dict[str, Any]) -> None:
    same(paper_pair(3e-3, PAPER_RHO), UNIFORM, seed=1, **run)


@pytest.mark.parametrize("until", [0.5, 1.0])  # before any kick, before clock 0's first
def test_runs_without_kicks(until: float) -> None:
    run = same(paper_pair(1.5e-4), UNIFORM, until=until, empty=until < 0.8)
    assert run.phase.shape == (0, 2)


def test_short_buffers_are_retried(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[int] = []

    class Counting:
        def __init__(self, lib: ctypes.CDLL) -> None:
            self._lib = lib

        def hk_run(self, *args: object) -> int:
            calls.append(self._lib.hk_run(*args))
            return calls[-1]

    # Estimates far too small: impacts, phase rows and noise all run out at least once.
    monkeypatch.setattr(fast, "_SLACK", 0.05)
    assert fast._LIB is not None
    monkeypatch.setattr(fast, "_LIB", Counting(fast._LIB))
    same(paper_pair(1.5e-4, PAPER_RHO), UNIFORM, periods=3000, seed=3)
    assert {fast._FULL_IMPACTS, fast._FULL_PHASE, fast._NOISE} <= set(calls)
    assert calls[-1] == fast._OK


def test_kernel_gives_up_on_a_run_that_never_ends() -> None:
    # Clock 0 rests by friction and nobody knocks it: Wall.run(periods=...) would loop forever.
    clocks = [ClockParams(amplitude=0.002), ClockParams(initial_phase=PAPER_T0)]
    w = wall.Wall(clocks, WallParams(alpha=np.array([[0.0, 0.0], [PAPER_ALPHA, 0.0]])))
    rc, run = fast._kernel_run(w, 0, 10, None)
    assert rc == fast._FULL_IMPACTS and run is None


@pytest.mark.parametrize(
    "bad",
    [
        {"periods": 0},
        {"periods": 2.5},
        {"until": -1.0},
        {"until": math.inf},
        {},
        {"periods": 10, "seed": -1},
    ],
)
def test_parameter_errors_match(bad: dict[str, Any]) -> None:
    with pytest.raises(ParameterError) as ref:
        wall.simulate(paper_pair(1.5e-4), UNIFORM, **bad)
    with pytest.raises(ParameterError) as got:
        fast.simulate(paper_pair(1.5e-4), UNIFORM, **bad)
    assert str(got.value) == str(ref.value)


def test_wall_errors_match() -> None:
    three = WallParams.uniform(3, PAPER_ALPHA)
    tiny = [ClockParams(amplitude=1e-3, initial_phase=4.0), ClockParams()]
    for clocks, wp in [(paper_pair(1.5e-4), three), (tiny, UNIFORM)]:
        with pytest.raises(HuygensError) as ref:
            wall.simulate(clocks, wp, periods=10)
        with pytest.raises(HuygensError) as got:
            fast.simulate(clocks, wp, periods=10)
        assert type(got.value) is type(ref.value) and str(got.value) == str(ref.value)


def test_without_kernel_falls_back(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fast, "_LIB", None)
    monkeypatch.setattr(fast, "_kernel_run", None)  # must not be reached
    clocks = paper_pair(1.5e-4, PAPER_RHO)
    ref = wall.simulate(clocks, UNIFORM, periods=100, seed=2)
    assert_same_run(ref, fast.simulate(clocks, UNIFORM, periods=100, seed=2))


def test_constants_match() -> None:
    out = np.empty(5)
    assert fast._LIB is not None
    fast._LIB.hk_constants(out.ctypes.data)
    want = [
        pendulum.PI,
        pendulum.HALF_PI,
        pendulum.TWO_PI,
        pendulum.THREE_HALF_PI,
        pendulum.NOISE_CAP,
    ]
    assert out.tolist() == want


def test_math_is_pythons() -> None:
    # CPython's math.hypot is its own algorithm, not libm's: the kernel carries a port.
    g = np.random.default_rng(7)
    n = 100_000
    scale = 10.0 ** g.uniform(-12, 2, (2, n))
    a, b = g.choice([-1.0, 1.0], (2, n)) * g.random((2, n)) * scale
    a[:50], b[50:100] = 0.0, 0.0
    a[100:150] = 5e-324 * g.integers(1, 1000, 50)
    # Times a few ulps from whole nanoseconds, where ceil alone can round below t.
    t = g.integers(1, 2**47, n // 2) / 1e9
    a[n // 2 :] = np.nextafter(t, t + g.choice([-1.0, 0.0, 1.0], n // 2))
    hyp, at2, stamp = np.empty(n), np.empty(n), np.empty(n, dtype=np.int64)
    assert fast._LIB is not None
    fast._LIB.hk_math(
        n, a.ctypes.data, b.ctypes.data, hyp.ctypes.data, at2.ctypes.data, stamp.ctypes.data
    )
    pairs = list(zip(a.tolist(), b.tolist(), strict=True))
    assert_array_equal(bits(hyp), bits(np.array([math.hypot(x, y) for x, y in pairs])))
    assert_array_equal(bits(at2), bits(np.array([math.atan2(x, y) for x, y in pairs])))
    assert stamp.tolist() == [wall.stamp_ns(x) if x > 0.0 else 0 for x in a.tolist()]
    assert sum(math.ceil(x * 1e9) / 1e9 < x for x in a[n // 2 :].tolist()) > 100


def test_noise_blocks_are_one_stream() -> None:
    # fast.py draws the stream in one go; Pendulum draws it 1024 at a time.
    one = pendulum.clock_rng(3, 1).standard_normal(4 * 1024)
    rng = pendulum.clock_rng(3, 1)
    blocks = np.concatenate([rng.standard_normal(1024) for _ in range(4)])
    assert_array_equal(bits(one), bits(blocks))


# -- the wall's common noise -----------------------------------------------------------------
@pytest.mark.parametrize("rho", [0.0, PAPER_RHO])
@pytest.mark.parametrize("eps", [1.5e-4, 3e-3])
def test_common_noise_pair(eps: float, rho: float) -> None:
    clocks = [replace(c, noise_common=0.2) for c in paper_pair(eps, rho)]
    same(clocks, UNIFORM, periods=3000, seed=3)


def test_common_noise_three_clocks_one_starting_past_pi() -> None:
    # Clock 3 starts past pi: its cycle 0 takes no rotation, yet its cycle n the n-th draw.
    clocks = [
        ClockParams(omega=PAPER_OMEGA + d, initial_phase=p, noise=r, noise_common=0.15)
        for d, p, r in [(2e-4, 0.0, PAPER_RHO), (0.0, 2.0, 0.0), (-3e-4, 4.0, PAPER_RHO)]
    ]
    same(clocks, WallParams.from_positions([0.0, 0.5, 1.3], PAPER_ALPHA), periods=2000, seed=5)


def test_common_noise_with_a_stop_and_a_run_down() -> None:
    clocks = [replace(c, noise_common=0.1) for c in
              paper_pair(1.5e-4, PAPER_RHO, stop_at_period=700, stop_mode="run_down")]
    same(clocks, UNIFORM, periods=1500, seed=2)


def test_common_noise_reaches_the_kernel() -> None:
    # Guards the comparisons above: the common stream must change the run, by its seed.
    base = paper_pair(1.5e-4)
    on = [replace(c, noise_common=0.1) for c in base]
    a = fast.simulate(on, UNIFORM, periods=200, seed=3)
    assert not np.array_equal(a.kicks[0], fast.simulate(base, UNIFORM, periods=200).kicks[0])
    b = fast.simulate(on, UNIFORM, periods=200, seed=4)
    assert not np.array_equal(a.kicks[0], b.kicks[0])


def test_short_common_streams_are_retried(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[int] = []
    starved: list[int] = []

    class Counting:
        def __init__(self, lib: ctypes.CDLL) -> None:
            self._lib = lib

        def hk_run(self, *args: object) -> int:
            calls.append(self._lib.hk_run(*args))
            counts = args[20]
            assert isinstance(counts, int)
            starved.append(int(np.ctypeslib.as_array(
                ctypes.cast(counts, ctypes.POINTER(ctypes.c_int64)), (3,))[2]))
            return calls[-1]

    monkeypatch.setattr(fast, "_SLACK", 0.05)
    assert fast._LIB is not None
    monkeypatch.setattr(fast, "_LIB", Counting(fast._LIB))
    clocks = [replace(c, noise_common=0.1) for c in paper_pair(1.5e-4)]
    same(clocks, UNIFORM, periods=3000, seed=3)
    # Only common streams (indices n..2n-1) can run short here: no clock has its own noise.
    assert fast._NOISE in calls and calls[-1] == fast._OK
    assert {s for s, c in zip(starved, calls, strict=True) if c == fast._NOISE} <= {2, 3}
