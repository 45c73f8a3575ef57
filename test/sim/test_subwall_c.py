"""The sub-wall stepped in C sends what the Python sub-wall sends, step for step: every kick
(its stamp and whether it ticks /clock), every motion message, every status, and leaves
every clock's process in the same state (its pendulum, noise streams, knocks on their way,
what it has heard and handed over)."""

from __future__ import annotations

import heapq
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pytest
from lockstep_harness import delayed_trio

from huygens_ros.errors import ParameterError, SimulationError
from huygens_ros.sim.lockstep import ClockProcess
from huygens_ros.sim.params import PAPER_ALPHA, PAPER_OMEGA, PAPER_RHO, ClockParams, WallParams
from huygens_ros.sim.pendulum import INF
from huygens_ros.sim.subwall import Sent, SubWall
from huygens_ros.sim.subwall_c import KERNEL_AVAILABLE, CompiledSubWall, sub_wall
from huygens_ros.sim.subwall_state import unsupported

pytestmark = pytest.mark.skipif(not KERNEL_AVAILABLE, reason="the kernel is not built")

Wall = SubWall | CompiledSubWall


@dataclass(frozen=True)
class Case:
    clocks: list[ClockParams]
    wall: WallParams
    periods: int
    seed: int
    motion_every: int = 3
    implicit: bool = True  # the clocks' impact promises (wall_delay given)
    motion: bool = True


def procs_of(case: Case) -> list[ClockProcess]:
    """The clocks' processes as a host of all of them makes them: each local to the others."""
    n = len(case.clocks)
    delay = case.wall.delay.tolist()
    procs = [ClockProcess(i, n, case.clocks[i], alpha=case.wall.alpha.tolist()[i],
                          delay=delay[i], seed=case.seed, periods=case.periods,
                          reference_period=case.clocks[0].period, motion=case.motion,
                          motion_every=case.motion_every,
                          wall_delay=delay if case.implicit else None) for i in range(n)]
    for p in procs:
        p.local = [True] * n
    return procs


def sent_of(out: list[Sent]) -> list[tuple[Any, ...]]:
    return [(s.kicks, s.motion, s.status, s.moved) for s in out]


def state_of(p: ClockProcess) -> dict[str, Any]:
    """Everything of a clock's process that its future events, messages and end depend on."""
    q = p.pendulum
    pend = {k: getattr(q, k) for k in q.__slots__ if k not in (
        "_draws", "_cdraws", "_draw_i", "_cdraw_i", "_rng", "_crng")}
    # The draws still to come, then the generators' (how the first are held is free).
    pend["draws"] = (q._draws[q._draw_i:].tolist(), q._cdraws[q._cdraw_i:].tolist())
    pend["rngs"] = (q._rng.bit_generator.state,
                    None if q._crng is None else q._crng.bit_generator.state)
    mine = {k: v for k, v in vars(p).items() if k not in (
        "pendulum", "pending", "recent", "_version", "_cached", "_bounds", "_least_bound",
        "_end_floor", "_implicits", "_limit", "waiting_on", "waiting_at")}
    # Heaps of one content may lay it out differently; they pop in one order.
    mine["pending"] = sorted(p.pending)
    mine["recent"] = [list(r) for r in p.recent]
    return {"pendulum": pend, **mine}


Stepper = Callable[[int, Wall], tuple[float, int, bool]]


def stepping(seed: int) -> Stepper:
    """Random budgets, horizons (some before the next event, some far) and quiet steps."""
    rng = np.random.default_rng(seed)

    def choose(step: int, wall: Wall) -> tuple[float, int, bool]:
        at = wall.blocked_at()
        r = rng.random()
        horizon = INF if r < 0.3 else at - 0.3 if r < 0.4 else at + float(rng.uniform(0, 4))
        return horizon, int(rng.integers(1, 40)), bool(rng.random() < 0.2)

    return choose


def drive(wall: Wall, choose: Stepper, *, steps: int | None = None) -> list[Any]:
    """Step until done (or `steps` steps): each step's blocked_at and what it sent."""
    log: list[Any] = []
    step = 0
    while not wall.done and (steps is None or step < steps):
        horizon, kicks, quiet = choose(step, wall)
        log.append((wall.blocked_at(), sent_of(wall.step(horizon=horizon, kicks=kicks,
                                                             quiet=quiet))))
        step += 1
        assert step < 200_000, "the sub-wall made no progress"
    return log


def both(case: Case, seed: int = 0) -> tuple[list[Any], list[Any], Sequence[ClockProcess],
                                               Sequence[ClockProcess]]:
    py_procs, c_procs = procs_of(case), procs_of(case)
    compiled = sub_wall(c_procs)
    assert isinstance(compiled, CompiledSubWall) and compiled.compiled
    ref = drive(SubWall(py_procs), stepping(seed))
    got = drive(compiled, stepping(seed))
    assert not compiled.compiled  # handed back once every clock is done
    return ref, got, py_procs, c_procs


def spread(n: int, *, noise: float = 0.0, common: float = 0.0,
           alpha: float = PAPER_ALPHA) -> tuple[list[ClockParams], WallParams]:
    clocks = [ClockParams(omega=PAPER_OMEGA * (1 + 1e-3 * (k % 3 - 1)),
                          initial_phase=2 * np.pi * k / n, noise=noise, noise_common=common)
              for k in range(n)]
    return clocks, WallParams.from_positions([0.3 * k for k in range(n)], alpha)


def in_step(n: int, **clock: Any) -> tuple[list[ClockParams], WallParams]:
    return [ClockParams(**clock)] * n, WallParams.uniform(n, 7e-4)


def stopping(clocks: list[ClockParams], who: int, mode: str, at: int) -> list[ClockParams]:
    out = list(clocks)
    out[who] = replace(out[who], stop_at_period=at, stop_mode=mode)  # type: ignore[arg-type]
    return out


def _case(walls: tuple[list[ClockParams], WallParams], periods: int, seed: int,
          **kw: Any) -> Case:
    return Case(walls[0], walls[1], periods, seed, **kw)


CASES = {
    "in step, 2": _case(in_step(2), 60, 1),
    "in step, 3, explicit protocol": _case(in_step(3), 40, 2, implicit=False),
    "in step, 8, noise and common noise": _case(in_step(8, noise=PAPER_RHO,
                                                        noise_common=0.1), 25, 3),
    "in step, 16": _case(in_step(16), 20, 4, motion_every=8),
    "spread, 2": _case(spread(2), 80, 5, motion_every=1),
    "spread, 3, common noise only": _case(spread(3, common=0.2), 60, 6),
    "spread, 8, noise": _case(spread(8, noise=PAPER_RHO), 25, 7),
    "spread, 8, explicit protocol, no motion": _case(spread(8), 25, 8, implicit=False,
                                                     motion=False),
    "spread, 16, noise and common noise": _case(spread(16, noise=PAPER_RHO, common=0.1),
                                                15, 9, motion_every=8),
    "uncoupled, 3": _case(spread(3, alpha=0.0), 30, 10),
}
for _who, _mode, _n in ((0, "hold", 2), (1, "run_down", 2), (0, "run_down", 3),
                        (2, "hold", 3), (5, "run_down", 8), (0, "hold", 16)):
    _clocks, _wall = spread(_n, noise=PAPER_RHO, common=0.05 * (_n == 3))
    CASES[f"{_n} clocks, clock {_who} stops ({_mode})"] = Case(
        stopping(_clocks, _who, _mode, 12), _wall, 30, 20 + _n + _who)


@pytest.mark.parametrize("name", list(CASES))
def test_the_compiled_sub_wall_sends_what_the_python_one_sends(name: str) -> None:
    ref, got, py_procs, c_procs = both(CASES[name], seed=len(name))
    assert got == ref
    assert [state_of(p) for p in c_procs] == [state_of(p) for p in py_procs]
    assert sum(len(s[0]) for _, step in ref for s in step) > 0  # it did kick


def test_ends_among_delayed_clocks() -> None:
    """The run's end decided by clock 0 while knocks of far clocks are still on the way."""
    rng = np.random.default_rng(12)
    for k in range(12):
        clocks, wall, periods, seed = delayed_trio(rng)
        ref, got, py_procs, c_procs = both(Case(clocks, wall, periods, seed), seed=k)
        assert got == ref
        assert [state_of(p) for p in c_procs] == [state_of(p) for p in py_procs]


def test_long_noisy_runs_draw_the_streams_as_the_pendulums_do() -> None:
    """Past a block of draws the kernel is handed the next, drawn as the pendulum would."""
    clocks, wall = spread(2, noise=PAPER_RHO, common=0.1)
    ref, got, py_procs, c_procs = both(Case(clocks, wall, 2100, 3, motion_every=8))
    assert got == ref
    assert [state_of(p) for p in c_procs] == [state_of(p) for p in py_procs]
    assert py_procs[0].pendulum._draw_i > 0 and py_procs[1].pendulum.cycles > 2048


def test_an_event_that_draws_past_the_streams_end() -> None:
    """An undriven clock knocked after swinging several cycles draws for each of them in
    one event: the stream runs on from the draws left into the next block."""
    fast_clock = ClockParams(noise=PAPER_RHO, noise_common=0.1, stop_at_period=3,
                             stop_mode="run_down")
    clocks = [ClockParams(omega=PAPER_OMEGA / 5, noise_common=0.1), fast_clock]
    case = Case(clocks, WallParams.uniform(2, PAPER_ALPHA), 12, 4)
    for left in range(30, 36):
        py_procs, c_procs = procs_of(case), procs_of(case)
        for p in (py_procs[1], c_procs[1]):
            # A short block (the same for both) ends the own and the common stream early.
            p.pendulum._draws = np.random.default_rng(left).standard_normal(left)
            p.pendulum._cdraws = np.random.default_rng(left).standard_normal(left + 3)
            p.pendulum._draw_i = p.pendulum._cdraw_i = 0
        ref = drive(SubWall(py_procs), _budget(3))
        assert drive(sub_wall(c_procs), _budget(3)) == ref
        assert [state_of(p) for p in c_procs] == [state_of(p) for p in py_procs]
        assert py_procs[1].pendulum.cycles > left + 3


def test_handing_the_clocks_back_mid_run_changes_nothing() -> None:
    case = _case(spread(8, noise=PAPER_RHO, common=0.1), 20, 5)
    ref = drive(SubWall(procs_of(case)), stepping(1))
    assert len(ref) > 12
    for steps in (1, 5, 12):
        procs = procs_of(case)
        wall = sub_wall(procs)
        assert isinstance(wall, CompiledSubWall)
        choose = stepping(1)
        head = drive(wall, choose, steps=steps)
        assert wall.compiled
        wall._hand_back()
        assert not wall.compiled
        assert head + drive(wall, choose) == ref


def test_taking_the_clocks_over_mid_run_changes_nothing() -> None:
    case = _case(spread(3, noise=PAPER_RHO), 40, 6)
    py_procs = procs_of(case)
    ref = drive(SubWall(py_procs), stepping(2))
    assert len(ref) > 12
    for steps in (1, 5, 12):
        procs = procs_of(case)
        python = SubWall(procs)
        choose = stepping(2)
        head = drive(python, choose, steps=steps)
        compiled = CompiledSubWall(python)
        assert head + drive(compiled, choose) == ref
        assert [state_of(p) for p in procs] == [state_of(p) for p in py_procs]


def test_an_error_is_pythons_word_for_word() -> None:
    """A knock from the past (no wall sends one): Python's SimulationError, as it gives it."""
    case = _case(spread(3), 20, 0)
    errors = []
    for compiled in (False, True):
        procs = procs_of(case)
        wall = sub_wall(procs) if compiled else SubWall(procs)
        drive(wall, _budget(4), steps=3)
        if isinstance(wall, CompiledSubWall):
            wall._hand_back()  # to set the knock where the kernel reads it from
        python = wall.python if isinstance(wall, CompiledSubWall) else wall
        heapq.heappush(procs[1].pending, (0.5, 2, -1e-3))
        python.requeue_all()
        again = CompiledSubWall(python) if compiled else python
        with pytest.raises(SimulationError) as err:
            drive(again, _budget(4))
        errors.append(str(err.value))
    assert errors[0] == errors[1] and "cannot go back in time" in errors[0]


def _budget(kicks: int) -> Stepper:
    return lambda step, wall: (INF, kicks, False)


def test_sim_times_past_the_kernels_stamps_are_left_to_python() -> None:
    """A clock of a 1e8 s period passes 8e9 s (the kernel's bound) in 80 periods."""
    omega = 2 * np.pi / 1e8
    slow = ClockParams(omega=omega, mu=0.032 * omega / 8, h=0.032)
    case = Case([slow, replace(slow, initial_phase=2.0)], WallParams.uniform(2, 1e-4), 90, 0)
    py_procs, c_procs = procs_of(case), procs_of(case)
    wall = sub_wall(c_procs)
    assert isinstance(wall, CompiledSubWall)
    assert drive(wall, _budget(2)) == drive(SubWall(py_procs), _budget(2))
    assert c_procs[0].pendulum.t > 8e9
    assert [state_of(p) for p in c_procs] == [state_of(p) for p in py_procs]


def test_what_the_kernel_does_not_step_is_left_to_python() -> None:
    case = _case(spread(3), 10, 0)
    assert unsupported(SubWall(procs_of(case)).procs) is None
    lone = procs_of(case)
    lone[2].local[0] = False  # as SubWall's own tests make them: peers elsewhere
    assert type(sub_wall(lone)) is SubWall
    assert "other processes" in str(unsupported(lone))
    traced = procs_of(case)
    traced[1].pendulum.start_trace()
    assert type(sub_wall(traced)) is SubWall
    gone = procs_of(case)
    gone[0].gone[1] = True
    assert "without a peer" in str(unsupported(SubWall(gone).procs))
    with pytest.raises(ParameterError, match="compiled sub-wall"):
        CompiledSubWall(SubWall(gone))
