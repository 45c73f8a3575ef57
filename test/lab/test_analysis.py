"""The analyzer's core against exact runs of the wall (huygens_ros.sim.wall.simulate)."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from functools import cache
from typing import Any

import numpy as np
import pytest

from huygens_ros.lab.analysis import Analyzer, Output
from huygens_ros.sim import wall
from huygens_ros.sim.params import ClockParams, WallParams

OMEGA = 4.48799
MU = 2.54e-3
H = 0.032
ALPHA = 7e-4
NAMES = ["clock_1", "clock_2"]
# The gate sees the pendulum a fixed fraction of a period after the kick.
GATE_OFFSET = 0.25 * 2.0 * math.pi / OMEGA


@cache
def run(eps: float, alpha: float = ALPHA, periods: int = 12000, rho: float = 0.0,
        stop2: int = 0, seed: int = 1) -> wall.Run:
    c1 = ClockParams(omega=OMEGA + eps, mu=MU, h=H, noise=rho)
    c2 = ClockParams(omega=OMEGA - eps, mu=MU, h=H, noise=rho, initial_phase=0.8 * math.pi,
                     stop_at_period=stop2)
    return wall.simulate([c1, c2], WallParams.uniform(2, alpha), periods=periods, seed=seed)


def events(r: wall.Run, *, jitter: float = 0.0, impacts: bool = False, stop: bool = True,
           drop: tuple[int, ...] = (), seed: int = 7) -> list[tuple[float, str, str]]:
    """Time-ordered (t, kind, clock): crossings, optionally kicks, and the stop."""
    rng = np.random.default_rng(seed)
    ev: list[tuple[float, str, str]] = []
    for i, kicks in enumerate(r.kicks):
        x = kicks + GATE_OFFSET
        if jitter:
            x = x + rng.normal(0.0, jitter, len(x))
        # A held pendulum does not reach the gate after its last kick.
        keep = kicks + GATE_OFFSET <= r.stopped[i]
        ev += [(float(t), "crossing", NAMES[i]) for j, t in enumerate(x)
               if keep[j] and not (i == 1 and j in drop)]
        if impacts:
            ev += [(float(t), "impact", NAMES[i]) for t in kicks]
        if stop and math.isfinite(r.stopped[i]):
            ev.append((r.stopped[i], "stop", NAMES[i]))
    ev.sort(key=lambda e: (e[0], e[1]))
    return ev


def feed(a: Analyzer, ev: list[tuple[float, str, str]]) -> list[Output]:
    out: list[Output] = []
    for t, kind, clock in ev:
        if kind == "crossing":
            out += a.add_crossing(clock, t)
        elif kind == "impact":
            a.add_impact(clock, t)
        else:
            out += a.clock_stopped(clock, t, how="stopped")
    return out


def analyse(
    ev: list[tuple[float, str, str]], **kw: Any
) -> tuple[dict[str, Any], list[Output]]:
    a = Analyzer(NAMES, **kw)
    out = feed(a, ev)
    return a.summary(), out


def paper_locked_delay(eps: float) -> float:
    """-(phi_s)/2pi: the paper's first-order locked phase difference, in periods."""
    phi = math.pi - math.asin(math.pi * H**2 * eps / (4.0 * ALPHA * MU))
    return -phi / (2.0 * math.pi)


def delays(out: list[Output]) -> np.ndarray:
    return np.array([o.value for o in out if o.kind == "delay"])


# -- locked, exact ------------------------------------------------------------------------
def test_locked_exact_plateau_matches_the_run() -> None:
    r = run(1.5e-4)
    s, out = analyse(events(r), predictions={
        "locked_delay_paper": paper_locked_delay(1.5e-4),
        "locked_delay_exact": float(r.delay_periods[-1]),
    })
    p = s["pairs"]["clock_2"]
    assert p["locked"] and p["ever_locked"]
    assert p["escapes"] == 0 and p["jumps"] == []
    assert p["locked_fraction"] > 0.9
    (pl,) = p["plateaus"]
    # The plateau's mean is the run's own delay over the same periods.
    lo, hi = pl["start_period"], pl["end_period"]
    assert pl["mean_delay"] == pytest.approx(r.delay_periods[lo:hi + 1].mean(), abs=2e-3)
    assert pl["mean_delay"] == pytest.approx(-0.484, abs=0.005)
    assert p["plateau_phase"]["delay_mod1"] == pytest.approx(pl["mean_delay"])
    assert p["plateau_phase"]["coherence"] == pytest.approx(1.0)
    cmp = p["predictions"]
    assert abs(cmp["locked_delay_exact"]["measured_minus_predicted"]) < 0.005
    assert cmp["locked_delay_paper"]["predicted"] == pytest.approx(-0.489, abs=1e-3)
    assert cmp["locked_delay_paper"]["measured_minus_predicted"] == pytest.approx(
        cmp["locked_delay_paper"]["measured"] - cmp["locked_delay_paper"]["predicted"])
    # Coupled: one common period.
    assert p["coupled"]["period_mean"] == pytest.approx(2 * math.pi / OMEGA, rel=1e-4)
    assert p["coupled"]["period_std"] < 1e-6
    # One "locked" change, published as it was detected.
    changes = [o for o in out if o.kind == "locked"]
    assert [o.value for o in changes] == [True]


def test_delay_definition_is_the_runs_delay_unwrapped() -> None:
    r = run(1.5e-4)
    d = delays(analyse(events(r))[1])
    # D_k pairs the k-th crossings (k >= 1): compare with the run at clock 1's k-th kick.
    n = len(d)
    assert d[0] == pytest.approx(-0.4, abs=0.01)  # clock 2 starts 0.8*pi ahead
    assert np.max(np.abs(d - r.delay_periods[1:n + 1])) < 2e-3
    # Exactly: D_k = (t_2,k - t_1,k) / T_k with T_k the mean of the two running periods.
    x1, x2 = r.kicks[0] + GATE_OFFSET, r.kicks[1] + GATE_OFFSET
    for k in (1, 7, 999, 1000, 1001, 5000):
        w = min(k, 1000)
        tk = 0.5 * ((x1[k] - x1[k - w]) / w + (x2[k] - x2[k - w]) / w)
        assert d[k - 1] == pytest.approx((x2[k] - x1[k]) / tk, rel=1e-12)
    r = run(3e-3)
    d = delays(analyse(events(r))[1])
    # Time over the mean period vs phase over 2pi: they differ by ~eps/omega relative.
    want = r.delay_periods[1:len(d) + 1]
    assert np.all(np.abs(d - want) < 2e-3 + 2e-3 * np.abs(want))
    assert d[-1] > 10.0 and np.all(np.diff(d) > -1e-3)  # grows, never wraps back


def test_running_period_is_mean_of_last_window_periods() -> None:
    r = run(1.5e-4)
    a = Analyzer(NAMES, window=100)
    x = r.kicks[0] + GATE_OFFSET
    got = [o.value for t in x[:300] for o in a.add_crossing("clock_1", t) if o.kind == "period"]
    want = [(x[k] - x[max(0, k - 100)]) / min(k, 100) for k in range(1, 300)]
    assert got == pytest.approx(want, rel=1e-12)


# -- slipping --------------------------------------------------------------------------------
def test_slipping_pair_never_locks() -> None:
    r = run(3e-3)
    s, out = analyse(events(r))
    p = s["pairs"]["clock_2"]
    assert not p["locked"] and not p["ever_locked"]
    assert p["plateaus"] == [] and p["locked_fraction"] == 0.0
    assert not [o for o in out if o.kind == "locked"]
    # Coupled slipping is slower than the free drift 2*eps/omega but not stopped.
    assert 0.3 * 2 * 3e-3 / OMEGA < p["drift_rate"] < 2 * 3e-3 / OMEGA
    assert p["last_delay"] == pytest.approx(r.delay_periods[-1], abs=0.02)


@pytest.mark.parametrize("eps", [3e-3, 1.5e-4])
def test_free_uncoupled_drift_rate(eps: float) -> None:
    r = run(eps, alpha=0.0)
    s, _ = analyse(events(r), predictions={"drift_rate_free": 2 * eps / OMEGA})
    p = s["pairs"]["clock_2"]
    # Even the slow pair (0.07 period per 1000) is no plateau: its trend is steady.
    assert not p["ever_locked"]
    assert p["drift_rate"] == pytest.approx(2 * eps / OMEGA, rel=2e-3)
    assert abs(p["predictions"]["drift_rate_free"]["measured_minus_predicted"]) < 2e-3 * eps
    t1, t2 = 2 * math.pi / (OMEGA + eps), 2 * math.pi / (OMEGA - eps)
    assert p["free"]["period_ref"] == pytest.approx(t1, rel=1e-9)
    assert p["free"]["period_other"] == pytest.approx(t2, rel=1e-9)
    assert p["drift_s_per_day"] == pytest.approx(86400 * 2 * eps / OMEGA, rel=2e-3)


# -- timing jitter ---------------------------------------------------------------------------
def test_one_ms_jitter_changes_nothing_that_matters() -> None:
    r = run(1.5e-4)
    exact = analyse(events(r))[0]["pairs"]["clock_2"]
    s, _ = analyse(events(r, jitter=1e-3))
    p = s["pairs"]["clock_2"]
    assert p["locked"] and p["escapes"] == 0 and len(p["plateaus"]) == 1
    assert p["plateaus"][0]["mean_delay"] == pytest.approx(
        exact["plateaus"][0]["mean_delay"], abs=1e-3)
    # Running averages over 1000 periods beat 1 ms down to ~1.4 us.
    assert p["coupled"]["period_mean"] == pytest.approx(exact["coupled"]["period_mean"],
                                                        abs=2e-6)
    assert p["coupled"]["period_std"] < 5e-6
    assert s["clocks"]["clock_1"]["interpolated"] == 0
    assert s["clocks"]["clock_1"]["spurious"] == 0
    slip = analyse(events(run(3e-3), jitter=1e-3))[0]["pairs"]["clock_2"]
    assert not slip["ever_locked"]
    free = analyse(events(run(1.5e-4, alpha=0.0), jitter=1e-3))[0]["pairs"]["clock_2"]
    assert not free["ever_locked"]
    assert free["drift_rate"] == pytest.approx(2 * 1.5e-4 / OMEGA, rel=0.01)


# -- the paper's noise -----------------------------------------------------------------------
def test_paper_noise_plateaus_and_jumps() -> None:
    r = run(1.5e-4, periods=30000, rho=0.093, seed=2)
    s, _ = analyse(events(r, jitter=1e-3), predictions={
        "locked_delay_paper": paper_locked_delay(1.5e-4)})
    p = s["pairs"]["clock_2"]
    # Smoothing and the wider exit band keep the ~0.1-period jitter from breaking plateaus:
    # most escapes are real jumps, not returns to the same plateau.
    assert p["ever_locked"] and p["locked_fraction"] > 0.85
    assert p["escapes"] >= 1
    assert 2 * p["jump_sizes"].get("0", 0) <= p["escapes"]
    # Escapes land one or two periods away (or back on the same plateau).
    assert all(abs(j["size"]) <= 2 for j in p["jumps"])
    assert any(abs(j["size"]) >= 1 for j in p["jumps"])
    # The locked delay jitters by ~0.1 period around phase opposition.
    stds = [pl["std_delay"] for pl in p["plateaus"]]
    assert all(0.03 < x < 0.3 for x in stds)
    assert p["plateau_phase"]["coherence"] > 0.8
    assert abs(p["predictions"]["locked_delay_paper"]["measured_minus_predicted"]) < 0.06
    for pl, nxt in zip(p["plateaus"], p["plateaus"][1:], strict=False):
        assert pl["start_period"] <= pl["end_period"] < nxt["start_period"]


# -- stops -----------------------------------------------------------------------------------
def test_stopped_clock() -> None:
    r = run(1.5e-4, stop2=6000)
    s, out = analyse(events(r, impacts=True))
    (stop,) = s["stops"]
    assert stop["clock"] == "clock_2" and stop["how"] == "stopped"
    assert stop["detected_by"] == "node"
    assert stop["t"] == r.stopped[1] and stop["periods"] == 6000
    p = s["pairs"]["clock_2"]
    assert p["stopped"] == "clock_2" and not p["locked"]
    assert p["delays"] <= 6000 and p["plateaus"][-1]["ended_by"] == "stop"
    assert p["escapes"] == 0
    assert [o.value for o in out if o.kind == "locked"] == [True, False]
    # Nothing more comes out of the pair; clock_1's periods go on.
    assert not [o for o in out if o.kind == "delay" and o.t > r.stopped[1]]
    assert any(o.kind == "period" and o.t > r.stopped[1] for o in out)
    rem = stop["remaining"]["clock_1"]
    before, after = rem["before"]["running_period"], rem["after"]["running_period"]
    assert after["n"] > 0 and after["std"] < before["std"] / 10
    # Alone, clock 1 runs at its own natural period.
    assert after["mean"] == pytest.approx(2 * math.pi / (OMEGA + 1.5e-4), rel=1e-9)
    assert s["clocks"]["clock_2"]["stopped"]


def test_kicks_before_a_stop_that_come_after_it_still_count() -> None:
    """A stop and the impacts come on different topics, in either order (a replay's lost
    event may overtake the dead clock's last impacts): the record is the same."""
    a = Analyzer(NAMES)
    a.add_impact("clock_2", 1.0)
    a.clock_stopped("clock_2", 3.0, how="lost")
    a.add_impact("clock_2", 2.0)  # before the stop, heard after it
    a.add_impact("clock_2", 4.0)  # after it: ignored
    (stop,) = a.summary()["stops"]
    assert stop["impacts"] == stop["periods"] == 2
    assert a.summary()["clocks"]["clock_2"]["ignored_after_stop"] == 1


def test_lost_clock_is_detected_from_silence_then_named_by_the_node() -> None:
    r = run(1.5e-4, stop2=6000)
    a = Analyzer(NAMES, lost_after=50)
    out = feed(a, events(r, impacts=True, stop=False))
    (stop,) = a.summary()["stops"]
    assert stop["how"] == "lost" and stop["detected_by"] == "analyzer"
    assert stop["t"] == r.stopped[1]  # its last sign of life: the last kick
    assert [o.value for o in out if o.kind == "locked"] == [True, False]
    a.clock_stopped("clock_2", r.stopped[1] + 5.0, how="lost")
    (stop,) = a.summary()["stops"]
    assert stop["detected_by"] == "node" and stop["t"] == r.stopped[1] + 5.0
    # Stray crossings after the stop are counted, not analysed.
    assert a.add_crossing("clock_2", r.stopped[1] + 10.0) == []
    assert a.summary()["clocks"]["clock_2"]["ignored_after_stop"] == 1


# -- imperfect inputs ------------------------------------------------------------------------
def test_missed_and_double_crossings() -> None:
    r = run(1.5e-4)
    ev = events(r, drop=(3000, 3001, 7000))
    i = next(j for j, e in enumerate(ev) if e[0] > 5000.0 and e[2] == "clock_2")
    ev.insert(i + 1, (ev[i][0] + 1e-4, "crossing", "clock_2"))  # a double trigger
    s, out = analyse(ev)
    c2 = s["clocks"]["clock_2"]
    assert c2["interpolated"] == 3 and c2["spurious"] == 1
    p = s["pairs"]["clock_2"]
    assert p["escapes"] == 0 and len(p["plateaus"]) == 1
    assert np.max(np.abs(np.diff(delays(out)[1000:]))) < 0.01  # no phantom cycle


def test_input_errors() -> None:
    a = Analyzer(NAMES)
    with pytest.raises(ValueError, match="unknown clock 'clock_9'"):
        a.add_crossing("clock_9", 1.0)
    with pytest.raises(ValueError, match="unknown clock"):
        a.add_impact("clock_9", 1.0)
    with pytest.raises(ValueError, match="unknown clock"):
        a.clock_stopped("clock_9", 1.0, how="stopped")
    a.add_crossing("clock_1", 2.0)
    with pytest.raises(ValueError, match="went backwards"):
        a.add_crossing("clock_1", 1.0)
    a.add_impact("clock_1", 2.0)
    with pytest.raises(ValueError, match="went backwards"):
        a.add_impact("clock_1", 1.5)
    with pytest.raises(ValueError, match="finite"):
        a.add_crossing("clock_2", math.nan)
    with pytest.raises(ValueError, match="how must be"):
        a.clock_stopped("clock_2", 3.0, how="paused")
    for kw in ({"window": 0}, {"lock_tolerance": 0.5}, {"lock_window": 2},
               {"predictions": {"locked_delay": "half"}}, {"exit_tolerance": 0.1}):
        with pytest.raises(ValueError):
            Analyzer(NAMES, **kw)
    with pytest.raises(ValueError, match="distinct"):
        Analyzer(["a", "a"])
    # Every message is one line.
    with pytest.raises(ValueError) as err:
        a.add_crossing("nope", 1.0)
    assert "\n" not in str(err.value)


def test_lenient_where_the_graph_is_untidy() -> None:
    r = run(1.5e-4, stop2=6000)
    ev = events(r, stop=False)
    # A prediction may be None (no theory value).
    preds_in = {"locked_delay_paper": None, "alpha_min": 6e-4}
    a = Analyzer(NAMES, predictions=preds_in)
    assert a.last_delay is None
    feed(a, ev[:4000])
    assert a.last_delay == pytest.approx(-0.48, abs=0.02)
    # The stop arrives after crossings stamped later than it (another topic).
    last = max(t for t, k, c in ev[:4000] if c == "clock_2")
    assert a.clock_stopped("clock_2", last - 10.0, how="stopped") == [
        Output("locked", "clock_2", last - 10.0, False)]
    (stop,) = a.summary()["stops"]
    assert stop["t"] == last - 10.0
    preds = a.summary()["pairs"]["clock_2"]["predictions"]
    assert preds["locked_delay_paper"] == {"predicted": None, "measured": None,
                                           "measured_minus_predicted": None,
                                           "measured_settled": None,
                                           "settled_minus_predicted": None}
    assert preds["alpha_min"]["predicted"] == 6e-4 and preds["alpha_min"]["measured"] is None


def test_output_is_a_small_frozen_dataclass() -> None:
    o = Output("delay", "clock_2", 1.0, -0.4)
    assert dataclasses.is_dataclass(o)
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.value = 0.0  # type: ignore[misc]


def test_summary_is_deterministic_and_json() -> None:
    ev = events(run(1.5e-4, stop2=6000), jitter=1e-3, impacts=True)
    a, b = Analyzer(NAMES), Analyzer(NAMES)
    feed(a, ev)
    feed(b, ev)
    s = a.summary()
    assert s == b.summary() == a.summary()  # and summary() changes nothing
    text = json.dumps(s, allow_nan=False)
    assert text == json.dumps(b.summary(), allow_nan=False)
    assert list(s) == ["settings", "clocks", "pairs", "stops"]


def test_three_clocks_pair_with_clock_1() -> None:
    clocks = [ClockParams(omega=OMEGA + e, mu=MU, h=H) for e in (1.5e-4, 0.0, -3e-3)]
    r = wall.simulate(clocks, WallParams.uniform(3, 0.0), periods=3000)
    names = ["a", "b", "c"]
    an = Analyzer(names)
    ev = sorted((float(t), names[i]) for i, k in enumerate(r.kicks) for t in k)
    for t, name in ev:
        an.add_crossing(name, t)
    s = an.summary()
    assert list(s["pairs"]) == ["b", "c"]
    assert s["pairs"]["b"]["reference"] == "a"
    assert s["pairs"]["b"]["drift_rate"] == pytest.approx(1.5e-4 / OMEGA, rel=1e-2)
    assert s["pairs"]["c"]["drift_rate"] == pytest.approx(3.15e-3 / OMEGA, rel=1e-2)


def test_benchmark_add_crossing(capsys: pytest.CaptureFixture[str]) -> None:
    ev = [(t, c) for t, k, c in events(run(1.5e-4), jitter=1e-3) if k == "crossing"]
    a = Analyzer(NAMES)
    add = a.add_crossing
    t0 = time.perf_counter()
    for t, c in ev:
        add(c, t)
    us = (time.perf_counter() - t0) / len(ev) * 1e6
    with capsys.disabled():
        print(f"\nadd_crossing: {us:.1f} us per call over {len(ev)} calls")
    assert a.summary()["pairs"]["clock_2"]["delays"] > 10000
