"""Every clock in one process as one sub-wall: the core's impacts, and each clock's motion
and final state exactly as the lockstep protocol gives them clock by clock."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import pytest
from lockstep_harness import delayed_trio

from huygens_ros.errors import ParameterError
from huygens_ros.sim.lockstep import ClockProcess, ClockState, Status
from huygens_ros.sim.motion import Arc
from huygens_ros.sim.params import PAPER_ALPHA, PAPER_OMEGA, PAPER_RHO, ClockParams, WallParams
from huygens_ros.sim.subwall import SubWall
from huygens_ros.sim.wall import Wall, simulate, stamp_ns


@dataclass
class Outcome:
    stamps: list[list[int]]
    leaders: list[list[bool]]
    motion: list[list[list[Arc]]]
    final: list[tuple[float, ...]]  # each pendulum's time, phase and motion at the end


def _procs(clocks: Sequence[ClockParams], wall: WallParams, *, periods: int,
           seed: int) -> list[ClockProcess]:
    n = len(clocks)
    delay = wall.delay.tolist()
    return [ClockProcess(i, n, clocks[i], alpha=wall.alpha.tolist()[i], delay=delay[i],
                         seed=seed, periods=periods, reference_period=clocks[0].period,
                         motion_every=3, wall_delay=delay) for i in range(n)]


def _final(p: ClockProcess) -> tuple[float, ...]:
    pend = p.pendulum
    return (pend.t, pend.phase_at(pend.t), *pend.position_velocity(), float(p.state))


def by_lockstep(clocks: Sequence[ClockParams], wall: WallParams, *, periods: int,
                seed: int) -> Outcome:
    """Each clock on its own, passing impacts and statuses round robin (as the nodes do)."""
    procs = _procs(clocks, wall, periods=periods, seed=seed)
    n = len(procs)
    out = Outcome([[] for _ in procs], [[] for _ in procs], [[] for _ in procs], [])
    inbox: list[list[tuple[int, int] | Status]] = [[] for _ in procs]
    for p in procs:
        for q in procs:
            q.on_status(p.make_status())
    idle = 0
    while not all(p.done for p in procs):
        for i, p in enumerate(procs):
            for msg in inbox[i]:
                p.on_status(msg) if isinstance(msg, Status) else p.on_impact(*msg)
            inbox[i].clear()
            kicks, motion, status = p.step(quiet=idle > 1)
            out.stamps[i] += [k.stamp for k in kicks]
            out.leaders[i] += [k.leader for k in kicks]
            out.motion[i] += motion
            for j in range(n):
                if j != i:
                    inbox[j] += [(i, k.stamp) for k in kicks]
                    inbox[j] += [status] if status is not None else []
            idle = 0 if kicks or status else idle + 1
        assert idle < 10 * n, "lockstep deadlock"
    out.final = [_final(p) for p in procs]
    return out


def by_subwall(clocks: Sequence[ClockParams], wall: WallParams, *, periods: int, seed: int,
               kicks: int = 1, horizons: Sequence[float] = ()) -> Outcome:
    """One sub-wall, stepped `kicks` kicks at a time, held at each of `horizons` in turn."""
    procs = _procs(clocks, wall, periods=periods, seed=seed)
    sub = SubWall(procs)
    out = Outcome([[] for _ in procs], [[] for _ in procs], [[] for _ in procs], [])
    limits = [*horizons, float("inf")]
    steps = 0
    while not sub.done:
        horizon = limits[min(steps // 3, len(limits) - 1)]
        for i, sent in enumerate(sub.step(horizon=horizon, kicks=kicks, quiet=steps % 5 == 4)):
            out.stamps[i] += [k.stamp for k in sent.kicks]
            out.leaders[i] += [k.leader for k in sent.kicks]
            out.motion[i] += sent.motion
        steps += 1
        assert steps < 100 * periods * len(clocks), "the sub-wall made no progress"
    out.final = [_final(p) for p in procs]
    return out


def core_stamps(clocks: Sequence[ClockParams], wall: WallParams, *, periods: int,
                seed: int) -> list[list[int]]:
    run = simulate(clocks, wall, periods=periods, seed=seed)
    return [[stamp_ns(t) for t in k] for k in run.kicks]


def spread(n: int, *, noise: float = 0.0, common: float = 0.0) -> tuple[list[ClockParams],
                                                                         WallParams]:
    clocks = [ClockParams(omega=PAPER_OMEGA * (1 + 1e-3 * (k % 3 - 1)),
                          initial_phase=2 * np.pi * k / n, noise=noise, noise_common=common)
              for k in range(n)]
    return clocks, WallParams.from_positions([0.3 * k for k in range(n)], PAPER_ALPHA)


def in_step(n: int) -> tuple[list[ClockParams], WallParams]:
    return [ClockParams()] * n, WallParams.uniform(n, 7e-4)


def fig6_stop(who: int, mode: str) -> tuple[list[ClockParams], WallParams]:
    clocks = [ClockParams(omega=PAPER_OMEGA + 1.5e-4, noise=PAPER_RHO),
              ClockParams(omega=PAPER_OMEGA - 1.5e-4, initial_phase=2.0, noise=PAPER_RHO)]
    clocks[who] = replace(clocks[who], stop_at_period=40, stop_mode=mode)  # type: ignore[arg-type]
    return clocks, WallParams.uniform(2, PAPER_ALPHA)


CASES = {
    "in step, 2": (in_step(2), 60),
    "in step, 8": (in_step(8), 25),
    "spread, 3": (spread(3), 60),
    "spread, 8": (spread(8), 25),
    "spread with noise and common noise, 3": (spread(3, noise=PAPER_RHO, common=0.2), 60),
    "spread with noise, 8": (spread(8, noise=PAPER_RHO), 25),
    "the first clock stops (hold)": (fig6_stop(0, "hold"), 80),
    "the second clock stops (run down)": (fig6_stop(1, "run_down"), 80),
}


@pytest.mark.parametrize("case", list(CASES))
def test_the_sub_wall_is_the_core_and_each_clock_as_alone(case: str) -> None:
    (clocks, wall), periods = CASES[case]
    ref = core_stamps(clocks, wall, periods=periods, seed=7)
    alone = by_lockstep(clocks, wall, periods=periods, seed=7)
    assert alone.stamps == ref  # the yardstick itself
    sub = by_subwall(clocks, wall, periods=periods, seed=7, kicks=len(clocks))
    assert sub.stamps == ref
    assert sub.motion == alone.motion
    assert sub.final == alone.final
    core = Wall(clocks, wall, seed=7)
    core.run(periods=periods)
    assert [f[:1] + f[2:4] for f in sub.final] == [
        (q.t, *q.position_velocity()) for q in core.pendulums]
    assert sum(map(sum, sub.leaders)) == len(ref[0]) or any(c.stop_at_period for c in clocks)


def test_how_it_is_stepped_changes_nothing() -> None:
    """Budgets of one kick or many, and flow control holding it at odd sim times."""
    clocks, wall = spread(4, noise=PAPER_RHO)
    whole = by_subwall(clocks, wall, periods=40, seed=3, kicks=10**6)
    for kicks, horizons in ((1, ()), (3, (0.0, 5.3, 5.3, 17.01)), (7, (30.0,))):
        got = by_subwall(clocks, wall, periods=40, seed=3, kicks=kicks, horizons=horizons)
        assert got == whole


def test_ends_among_delayed_clocks_are_the_core() -> None:
    """Clock 3 by clock 1, clock 2 far away: the last knocks land at or before the end."""
    rng = np.random.default_rng(12)
    for _ in range(25):
        clocks, wall, periods, seed = delayed_trio(rng)
        ref = core_stamps(clocks, wall, periods=periods, seed=seed)
        got = by_subwall(clocks, wall, periods=periods, seed=seed, kicks=2)
        assert got.stamps == ref
        core = Wall(clocks, wall, seed=seed)
        core.run(periods=periods)
        assert [f[:1] + f[2:4] for f in got.final] == [
            (q.t, *q.position_velocity()) for q in core.pendulums]


def test_the_first_clock_keeps_time_until_it_stops() -> None:
    clocks, wall = fig6_stop(0, "hold")
    got = by_subwall(clocks, wall, periods=80, seed=7, kicks=2)
    assert all(got.leaders[0]) and len(got.leaders[0]) == 40
    stop = got.stamps[0][-1]
    assert got.leaders[1] == [s > stop for s in got.stamps[1]]
    assert all(f[-1] == ClockState.DONE for f in got.final)


def test_a_sub_wall_needs_every_clock_of_the_run() -> None:
    clocks, wall = spread(3)
    procs = _procs(clocks, wall, periods=5, seed=0)
    with pytest.raises(ParameterError, match="every clock of the run"):
        SubWall(procs[:2])
